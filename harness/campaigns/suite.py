"""Check suites: the missions an energy regression check flies (`cpsdiff check --suite FILE`), and `cpsdiff suite`.

A suite is a YAML file (docs/suites.md):

    name: gate                       # names the default store results/check-gate.db (default: the file's stem)
    threshold: 0.5                   # optional defaults for --threshold (%), --repeats, --max-repeats
    scenarios:                       # what entries are flown in: home, fence, budgets, energy model, seed
      fig3: ../fig3.yaml             # a scenario file, relative to the suite's folder
      paper: {name: paper, ...}      # or a scenario written inline (cpsdiff suite does this)
    entries:
      - {name: horizontal, scenario: fig3, mission: horizontal}          # a named mission of the scenario
      - {name: square, scenario: fig3, mission_file: ../square.plan}    # a .plan / .waypoints file
      - {name: zigzag-wind, scenario: fig3, mission: zigzag, wind: [270, 5], gust: [300, 4, 3, 40]}
      - {name: ar-17, scenario: paper, input: {mission: {items: [...]}, wind: {...}}}   # an input as stored

Every path in a suite is read against the suite file's folder, as a scenario's are. `load_suite`
checks the whole file before anything is flown: every problem is one InputError naming the file
and the dotted field (`suite.yaml: entries[2].mission: scenario fig3 has no mission 'zig'`).

`suite_from_store(db, ...)` writes the suite of a campaign's confirmed findings (ranked by their
re-flown mean Diff; with `minimized`, each finding's minimised mission too), each flown in the
campaign's own scenario (written inline, without its controllers: a check names its own), so
what a search found becomes a regression test.
"""
from __future__ import annotations

import argparse
import os
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from harness.codec import input_to_dict
from harness.errors import InputError, read_input_text
from harness.model import Gust, Input, Mission, MissionItem, Wind
from harness.paths import absolute

MAX_ENTRIES = 1000
_ENTRY_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.:+-]{0,99}")
_SCENARIO_SECTIONS_KEPT = ("name", "seed", "home", "energy", "budgets", "fence")   # what a suite's inline scenario needs


# -- the file's shape (decoded and checked by harness/config.py's decoder) --------------------------
def _field_error(name: str, problem: str) -> Exception:
    from harness.config import FieldError
    return FieldError(name, problem)


@dataclass(frozen=True)
class MissionYaml:
    items: tuple[MissionItem, ...]           # as harness/codec.py writes them (MAV_CMD number, position, params)
    name: str = ""


@dataclass(frozen=True)
class GustYaml:
    direction_deg: float
    speed_mps: float
    duration_s: float
    start_s: float


@dataclass(frozen=True)
class WindYaml:
    direction_deg: float = 0.0
    speed_mps: float = 0.0
    gust: GustYaml | None = None


@dataclass(frozen=True)
class InputYaml:
    """An input as the results store keeps it (harness.codec.input_to_dict)."""

    mission: MissionYaml
    wind: WindYaml = field(default_factory=WindYaml)


@dataclass(frozen=True)
class EntryYaml:
    """One entry: a name, the scenario it is flown in, and one of mission / mission_file / input (none: the
    scenario's only mission); wind and gust as `cpsdiff fly --wind DIR,SPEED --gust DIR,SPEED,DURATION,START`."""

    name: str
    scenario: str
    mission: str | None = None
    mission_file: str | None = None
    input: InputYaml | None = None
    wind: tuple[float, float] | None = None
    gust: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        from aircraft.cli_args import gust_problem, wind_problem

        if not _ENTRY_NAME.fullmatch(self.name):
            raise _field_error("name", f"{self.name!r} is not an entry name: letters, digits and _ . : + - "
                                       "(not first), at most 100 characters")
        given = [k for k in ("mission", "mission_file", "input") if getattr(self, k) is not None]
        if len(given) > 1:
            raise _field_error(given[1], f"give one of mission, mission_file and input, not {' and '.join(given)}")
        if self.input is not None and (self.wind is not None or self.gust is not None):
            raise _field_error("wind" if self.wind is not None else "gust", "an input carries its own wind")
        if self.wind is not None and (why := wind_problem(*self.wind)):
            raise _field_error("wind", why)
        if self.gust is not None and (why := gust_problem(*self.gust)):
            raise _field_error("gust", why)


@dataclass(frozen=True)
class SuiteYaml:
    """A whole suite file; `threshold`, `repeats`, `max_repeats` are defaults the command line overrides."""

    entries: tuple[EntryYaml, ...]
    scenarios: dict[str, str | dict[str, Any]] = field(default_factory=dict)
    name: str = ""
    threshold: float | None = None
    repeats: int | None = None
    max_repeats: int | None = None

    def __post_init__(self) -> None:
        from harness.config import name_problem

        if why := name_problem(self.name):
            raise _field_error("name", why.replace("results/<name>-<algorithm>.db", "results/check-<name>.db"))
        if not self.entries:
            raise _field_error("entries", "a suite needs at least one entry")
        if len(self.entries) > MAX_ENTRIES:
            raise _field_error("entries", f"{len(self.entries)} entries: at most {MAX_ENTRIES}")
        seen: set[str] = set()
        for i, e in enumerate(self.entries):
            if e.name in seen:
                raise _field_error(f"entries[{i}].name", f"{e.name!r} is the name of an earlier entry: names are unique")
            seen.add(e.name)
            if e.scenario not in self.scenarios:
                known = ", ".join(self.scenarios) or "none: add a scenarios section"
                raise _field_error(f"entries[{i}].scenario", f"{e.scenario!r} is not one of the suite's scenarios "
                                                             f"(known: {known})")
        if self.threshold is not None and not (0.0 <= self.threshold <= 100.0):
            raise _field_error("threshold", f"a percentage in 0..100, got {self.threshold}")
        if self.repeats is not None and self.repeats < 1:
            raise _field_error("repeats", f"must be at least 1, got {self.repeats}")
        if self.max_repeats is not None and self.max_repeats < (self.repeats or 1):
            raise _field_error("max_repeats", f"must be at least repeats ({self.repeats or 1}), got {self.max_repeats}")


# -- the suite, resolved -----------------------------------------------------------------------------
@dataclass(frozen=True)
class SuiteEntry:
    """One entry, ready to fly: its name, the input, and the scenario it is flown in (setup: its text)."""

    name: str
    input: Input
    scenario: Any          # harness.config.Scenario
    scenario_key: str

    @property
    def setup(self) -> str:
        """The scenario text the entry is flown with (stored with a check, so a resume flies the same)."""
        return self.scenario.text

    def to_json(self) -> dict[str, Any]:
        """The entry as a check stores it: name, input, the scenario's key and text."""
        return {"name": self.name, "input": input_to_dict(self.input), "scenario_key": self.scenario_key,
                "scenario": self.setup}


@dataclass(frozen=True)
class Suite:
    """A loaded suite: its name, file, entries and its defaults for the check's settings."""

    name: str
    path: str
    entries: tuple[SuiteEntry, ...]
    threshold: float | None = None
    repeats: int | None = None
    max_repeats: int | None = None


def _input_of(y: InputYaml) -> Input:
    items = tuple(y.mission.items)
    w = y.wind
    gust = None if w.gust is None else Gust(w.gust.direction_deg, w.gust.speed_mps, w.gust.duration_s, w.gust.start_s)
    return Input(Mission(items, y.mission.name), Wind(w.direction_deg, w.speed_mps, gust))


def _scenario_of(path: str, key: str, value: str | dict[str, Any], folder: str):
    """A suite's scenario: a file (relative to the suite's folder) or an inline mapping."""
    import yaml

    from harness.config import load_scenario, load_scenario_text

    if isinstance(value, str):
        target = value if os.path.isabs(os.path.expanduser(value)) else os.path.join(folder, value)
        try:
            return load_scenario(absolute(target))
        except InputError as exc:
            raise InputError(f"{path}: scenarios.{key}: {exc}") from None
    text = yaml.safe_dump(value, sort_keys=False, default_flow_style=None, width=110)
    return load_scenario_text(text, f"{path}: scenarios.{key}")


def _entry_of(path: str, i: int, e: EntryYaml, scenario, folder: str) -> SuiteEntry:
    from harness.config import mission_problem
    from harness.station.missionfile import load_mission

    where = f"entries[{i}]"
    if e.input is not None:
        inp = _input_of(e.input)
        if problem := mission_problem(inp.mission, scenario.mission_alt_limit):
            at = f".items[{problem.index}]" + (f".{problem.field}" if problem.field else "") \
                if problem.index is not None else ""
            raise InputError.at(path, f"{where}.input.mission{at}", problem.problem)
        from aircraft.cli_args import gust_problem, wind_problem
        w = inp.wind
        if why := wind_problem(w.direction_deg, w.speed_mps) or (w.gust and gust_problem(
                w.gust.direction_deg, w.gust.speed_mps, w.gust.duration_s, w.gust.start_s)):
            raise InputError.at(path, f"{where}.input.wind", why)
        mission = inp.mission
    else:
        if e.mission_file is not None:
            mf = e.mission_file if os.path.isabs(os.path.expanduser(e.mission_file)) else os.path.join(folder, e.mission_file)
            try:
                mission, _home = load_mission(absolute(mf), scenario.mission_alt_limit)
            except InputError as exc:
                raise InputError(f"{path}: {where}.mission_file: {exc}") from None
            mission = Mission(mission.items, Path(mf).stem)
        else:
            names = sorted(scenario.missions)
            name = e.mission
            if name is None:
                if len(names) != 1:
                    raise InputError.at(path, f"{where}.mission", f"required: scenario {e.scenario} has "
                                        f"{len(names)} missions ({', '.join(names) or 'none'})")
                name = names[0]
            if name not in scenario.missions:
                raise InputError.at(path, f"{where}.mission", f"scenario {e.scenario} ({scenario.source}) has no "
                                    f"mission {name!r} (known: {', '.join(names) or 'none'})")
            mission = scenario.mission(name)
        wind = Wind() if e.wind is None else Wind(*e.wind)
        if e.gust is not None:
            wind = Wind(wind.direction_deg, wind.speed_mps, Gust(*e.gust))
        inp = Input(mission, wind)
    if why := scenario.fence_contains(mission):
        raise InputError.at(path, where, f"{why} (the fence of scenario {e.scenario})")
    return SuiteEntry(e.name, inp, scenario, e.scenario)


def load_suite(path: str | os.PathLike[str]) -> Suite:
    """Read and check a suite file (every entry resolved: its scenario, mission, wind, fence); InputError otherwise."""
    from harness.config import decode_as, default_name, load_yaml_text

    path = absolute(os.fspath(path))
    data = load_yaml_text(read_input_text(path), path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InputError.at(path, "", "a suite file must be a mapping (name, scenarios, entries)")
    data = dict(data)
    data.setdefault("name", default_name(path))
    spec: SuiteYaml = decode_as(SuiteYaml, data, path)
    folder = os.path.dirname(path)
    used = {e.scenario for e in spec.entries}
    scenarios = {k: _scenario_of(path, k, v, folder) for k, v in spec.scenarios.items() if k in used}
    entries = tuple(_entry_of(path, i, e, scenarios[e.scenario], folder) for i, e in enumerate(spec.entries))
    return Suite(spec.name, path, entries, spec.threshold, spec.repeats, spec.max_repeats)


# -- a suite from a campaign's findings ---------------------------------------------------------------
def _plain(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "-", text).strip(".-") or "x"


def compact_input(inp: Input) -> dict[str, Any]:
    """An input as a suite writes it: harness.codec's form without the zero fields, the empty name and calm air."""
    d = input_to_dict(inp)
    items = [{k: v for k, v in it.items() if k == "command" or v != 0.0} for it in d["mission"]["items"]]
    out: dict[str, Any] = {"mission": {"items": items}}
    if d["mission"]["name"]:
        out["mission"]["name"] = d["mission"]["name"]
    w = d["wind"]
    if w["speed_mps"] or w["gust"] or w["direction_deg"]:
        out["wind"] = {k: v for k, v in w.items() if v is not None}
    return out


def _inline_scenario(text: str, where: str) -> dict[str, Any]:
    """The sections of a stored scenario text a suite's entry needs (no controllers, space or search)."""
    from harness.config import load_yaml_text

    data = load_yaml_text(text, where)
    if not isinstance(data, dict):
        raise InputError(f"{where}: the stored scenario is not a mapping")
    return {k: data[k] for k in _SCENARIO_SECTIONS_KEPT if k in data}


@dataclass(frozen=True)
class SuiteFromStore:
    """What `suite_from_store` wrote: the suite's text and how many findings and minimised missions it holds."""

    text: str
    findings: int
    minimized: int


def suite_from_store(db: str | os.PathLike[str], top: int = 3, minimized: bool = False, *,
                     campaign: str | None = None, name: str | None = None) -> SuiteFromStore:
    """The suite of a store's confirmed findings: the `top` best by re-flown mean Diff over its search
    campaigns (or `campaign`), each with its minimised mission when `minimized` (where one is stored)."""
    import yaml

    from harness.campaigns.confirm import MINIMIZE_ALGORITHM, check_store_path, findings, search_campaigns
    from harness.campaigns.store import Store

    db = Path(db)
    check_store_path(db)
    with Store(db) as store:
        camps = search_campaigns(store, campaign)
        if not camps:
            raise InputError.at(db, "campaigns", "no search campaign stored")
        found = [(c, f) for c in camps for f in findings(store, c.id) if f.confirmed and f.mean is not None]
        if not found:
            raise InputError.at(db, "confirmations", "no confirmed finding (every re-flight ok): run "
                                                     "`cpsdiff confirm DB` first")
        found.sort(key=lambda cf: (-cf[1].mean, cf[0].id, cf[1].idx))
        found = found[:top]
        minis = [c for c in store.campaigns() if c.algorithm == MINIMIZE_ALGORITHM] if minimized else []
        scenarios: dict[str, dict[str, Any]] = {}
        entries: list[dict[str, Any]] = []
        n_min = 0
        for camp, f in found:
            key = _plain(camp.name)
            if key not in scenarios:
                scenarios[key] = _inline_scenario(camp.scenario_yaml, f"{db}: campaign {camp.name}")
            se = store.evaluation(camp.id, f.idx)
            base = f"{_plain(camp.name)}-{f.idx}"
            entries.append({"name": base, "scenario": key, "input": compact_input(se.evaluation.input)})
            for m in minis:
                p = m.params
                if p.get("source_campaign_id") == camp.id and p.get("source_idx") == f.idx:
                    me = store.evaluation(m.id, 0)
                    if me is not None:
                        entries.append({"name": f"{base}-min", "scenario": key,
                                        "input": compact_input(me.evaluation.input)})
                        n_min += 1
                        break
    suite_name = _plain(name or db.stem)[:64]
    head = (f"# cpsdiff suite: the {len(found)} best confirmed findings of {db.name}"
            f"{' and their minimised missions' if minimized else ''}, written "
            f"{datetime.now(timezone.utc).isoformat(timespec='seconds')}\n"
            "# each flown in its campaign's scenario (inline, without controllers: cpsdiff check names them)\n")
    body = yaml.safe_dump({"name": suite_name, "scenarios": scenarios, "entries": entries}, sort_keys=False,
                          default_flow_style=None, width=110)
    return SuiteFromStore(head + body, len(found), n_min)


# -- the command line -----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", type=absolute, help="results store (SQLite) of a search campaign with confirmed findings")
    p.add_argument("--out", required=True, type=absolute, metavar="FILE", help="the suite file to write (YAML)")
    p.add_argument("--top", type=int, default=3, metavar="K", help="how many of the best confirmed findings (default 3)")
    p.add_argument("--minimized", action="store_true",
                   help="add each finding's minimised mission (cpsdiff minimize) where one is stored")
    p.add_argument("--campaign", help="campaign name or id (default: every search campaign in the store)")
    p.add_argument("--name", help="the suite's name (default: the store's file name)")


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff suite`."""
    from harness.errors import check_counts, path_problem

    check_counts(args, {"top": (1, MAX_ENTRIES)})
    if why := path_problem(args.out, folder=False):
        raise InputError(f"--out {args.out}: {why}")
    made = suite_from_store(args.db, args.top, args.minimized, campaign=args.campaign, name=args.name)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    Path(args.out).write_text(made.text, encoding="utf-8")
    suite = load_suite(args.out)                 # what check will read: checked now
    print(f"suite {suite.name}: {len(suite.entries)} entries ({made.findings} findings"
          f"{f', {made.minimized} minimised missions' if args.minimized else ''}) written to {args.out}")
    return 0
