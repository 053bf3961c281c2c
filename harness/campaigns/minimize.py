"""The critical mission (the paper's section 6.4 future work): delta-debug a finding to its smallest sub-mission.

`cpsdiff minimize DB --evaluation ID [--share 0.9]` takes a stored evaluation with a Diff D and
looks for the smallest sub-mission that still makes the two autopilots differ by at least
`share x D`. It runs ddmin (Zeller and Hildebrandt's delta debugging, minimising) over the
mission's *middle* items: the first item (TAKEOFF) and the last (LAND / RTL) always stay, so every
candidate is still a flyable TAKEOFF ... LAND mission. Each candidate is made valid before flying:
TAKEOFF and LAND carry the position the vehicle is at when they start (as the input space builds
them), so dropping the waypoint before a LAND moves the landing to where the vehicle then is.
A candidate that is not a valid sequence (e.g. a second flight's TAKEOFF kept without the LAND
before it) fails without being flown. Candidates are flown with `fly_pair` (real autopilot
processes, the campaign's scenario: controllers, budgets, energy, simulation seed); a candidate
"keeps" the finding when both runs end ok and its Diff >= share x D. Results are cached by subset,
so no candidate is flown twice.

The result is stored as evaluation 0 of a new campaign `minimize-<campaign id>.<idx>` (algorithm
"minimize"; params: the source, share, target, every step) in the same store, with its flight's
files; and exported as `.waypoints` and `.plan` (default into `<db>.runs/<new campaign id>/`).

ddmin finds a 1-minimal subset (removing any single remaining item loses the finding), not
necessarily the globally smallest one; the number of flights is O(n^2) in the worst case and
about 2 log2(n) when one item carries the difference.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from harness.errors import InputError
from harness.model import Command, Evaluation, Home, Input, Mission, MissionItem
from harness.outcome import words_exit_status
from harness.paths import absolute


# -- ddmin ---------------------------------------------------------------------------------------
def _split(units: list[int], n: int) -> list[list[int]]:
    """`units` in n contiguous chunks of nearly equal size (the first ones one longer)."""
    k, r = divmod(len(units), n)
    out, i = [], 0
    for j in range(n):
        size = k + (1 if j < r else 0)
        out.append(units[i:i + size])
        i += size
    return [c for c in out if c]


def ddmin(units: Sequence[int], test: Callable[[tuple[int, ...]], bool]) -> tuple[int, ...]:
    """A 1-minimal subset of `units` (order kept) for which `test(subset)` holds; `test(units)` is assumed.

    Zeller's ddmin: split into n chunks; keep a chunk if it passes (n = 2), else keep a complement
    if it passes (n = n - 1), else refine (n = 2n) until chunks are single items. Finally the
    empty subset is tried too (a bare TAKEOFF + LAND can be the critical mission).
    """
    cur = list(units)
    n = 2
    while len(cur) >= 2:
        chunks = _split(cur, n)
        reduced = False
        for c in chunks:
            if test(tuple(c)):
                cur, n, reduced = c, 2, True
                break
        if not reduced and len(chunks) > 2:
            for c in chunks:
                comp = [u for u in cur if u not in c]
                if test(tuple(comp)):
                    cur, n, reduced = comp, max(n - 1, 2), True
                    break
        if not reduced:
            if n >= len(cur):
                break
            n = min(2 * n, len(cur))
    if len(cur) == 1 and test(()):
        cur = []
    return tuple(cur)


# -- sub-missions --------------------------------------------------------------------------------
def rebuild(items: Sequence[MissionItem], home: Home) -> tuple[MissionItem, ...] | None:
    """The items as a flyable mission, or None if they are not a valid TAKEOFF ... LAND sequence.

    TAKEOFF and LAND get the position the vehicle is at (home, or the last position / landing spot);
    WAYPOINT / LOITER_TIME only in the air; TAKEOFF only on the ground; it must end on the ground.
    """
    lat, lon = home.lat_deg, home.lon_deg
    airborne = False
    out: list[MissionItem] = []
    for it in items:
        c = it.command
        if c == Command.TAKEOFF:
            if airborne:
                return None
            out.append(MissionItem(c, lat, lon, it.alt_m, it.param1, it.param2, it.param3, it.param4))
            airborne = True
        elif c in (Command.WAYPOINT, Command.LOITER_TIME):
            if not airborne:
                return None
            out.append(it)
            lat, lon = it.lat_deg, it.lon_deg
        elif c == Command.LAND:
            if not airborne:
                return None
            out.append(MissionItem(c, lat, lon, 0.0, it.param1, it.param2, it.param3, it.param4))
            airborne = False
        elif c == Command.RETURN_TO_LAUNCH:
            if not airborne:
                return None
            out.append(it)
            lat, lon, airborne = home.lat_deg, home.lon_deg, False
        else:
            out.append(it)
    if airborne or not out or out[0].command != Command.TAKEOFF:
        return None
    return tuple(out)


def sub_mission(mission: Mission, keep: Sequence[int], home: Home) -> Mission | None:
    """The mission with its first and last item and the middle items `keep` (indices into mission.items)."""
    items = mission.items
    chosen = [items[0]] + [items[i] for i in sorted(keep)] + [items[-1]]
    built = rebuild(chosen, home)
    return None if built is None else Mission(built, name=mission.name)


# -- evaluation IDs ------------------------------------------------------------------------------
def resolve_evaluation(store, text: str, campaign: str | None = None):
    """The stored evaluation an ID names: `IDX` (with --campaign, or the store's only search campaign),
    `CAMPAIGN:IDX` (campaign id or name), or `best` / `CAMPAIGN:best`. InputError naming --evaluation."""
    from harness.campaigns.confirm import MINIMIZE_ALGORITHM

    text = str(text).strip()
    camp_key, sep, idx_text = text.rpartition(":")
    if not sep:
        camp_key = campaign
    elif campaign is not None:
        raise InputError(f"--evaluation: {text!r} names a campaign; do not give --campaign as well")

    def find(key: str):
        c = store.find_campaign(key)
        if c is None and key.isdigit():
            try:
                c = store.campaign(int(key))
            except InputError:
                c = None
        if c is None:
            raise InputError(f"--evaluation: {store.path}: no campaign {key!r} "
                             f"(stored: {', '.join(f'{x.id} {x.name}' for x in store.campaigns()) or 'none'})")
        return c

    if camp_key:
        camp = find(camp_key)
    else:
        camps = [c for c in store.campaigns() if c.algorithm != MINIMIZE_ALGORITHM]
        if len(camps) != 1:
            raise InputError(f"--evaluation: {store.path} holds {len(camps)} search campaigns: "
                             f"write CAMPAIGN:IDX (e.g. {camps[0].id if camps else 1}:0) or give --campaign")
        camp = camps[0]
    if idx_text.lower() == "best":
        rows = store.best(camp.id, 1)
        if not rows:
            raise InputError(f"--evaluation: campaign {camp.name!r} has no evaluation with a Diff")
        return camp, rows[0]
    try:
        idx = int(idx_text)
    except ValueError:
        raise InputError(f"--evaluation: {text!r} is not IDX, CAMPAIGN:IDX or CAMPAIGN:best") from None
    se = store.evaluation(camp.id, idx)
    if se is None:
        raise InputError(f"--evaluation: campaign {camp.name!r} in {store.path} has no evaluation {idx} "
                         f"({store.count(camp.id)} stored)")
    return camp, se


# -- the minimisation ----------------------------------------------------------------------------
@dataclass
class Step:
    """One candidate: the middle items kept, its mission length, its Diff (None: failed / not flown), verdict."""

    n: int
    keep: tuple[int, ...]
    items: int
    diff: float | None
    keeps: bool
    flown: bool
    status: str

    def to_json(self) -> dict[str, Any]:
        return {"step": self.n, "keep": list(self.keep), "items": self.items,
                "diff": None if self.diff is None or not math.isfinite(self.diff) else self.diff,
                "keeps": self.keeps, "flown": self.flown, "status": self.status}


@dataclass
class MinimizeResult:
    """What `minimize` found: the source, target, the minimal mission and its evaluation, every step."""

    db: Path
    source_campaign: str
    source_idx: int
    original: Evaluation
    original_diff: float
    share: float
    target: float
    keep: tuple[int, ...]
    mission: Mission
    evaluation: Evaluation
    steps: list[Step] = field(default_factory=list)
    campaign: str = ""
    campaign_id: int = 0
    files: list[Path] = field(default_factory=list)

    @property
    def flights(self) -> int:
        return sum(1 for s in self.steps if s.flown)

    def to_json(self) -> dict[str, Any]:
        from harness.codec import input_to_dict

        d = self.evaluation.diff
        return {"db": str(self.db), "source": f"{self.source_campaign}:{self.source_idx}",
                "original_diff": self.original_diff, "share": self.share, "target": self.target,
                "original_items": len(self.original.input.mission), "items": len(self.mission),
                "keep": list(self.keep), "diff": d, "flights": self.flights, "campaign": self.campaign,
                "campaign_id": self.campaign_id, "input": input_to_dict(self.evaluation.input),
                "files": [str(p) for p in self.files], "steps": [s.to_json() for s in self.steps]}


def _unique_name(store, base: str) -> str:
    name, k = base, 2
    while store.find_campaign(name) is not None:
        name, k = f"{base}-{k}", k + 1
    return name


def minimize(db, evaluation: str, share: float = 0.9, *, campaign: str | None = None, instance_base: int = 0,
             out: str | Path | None = None, log: Callable[[str], None] | None = None,
             fly: Callable[[Input, str], Evaluation] | None = None) -> MinimizeResult:
    """Delta-debug a stored evaluation's mission to its smallest sub-mission keeping >= share of its Diff.

    `evaluation`: an ID as `resolve_evaluation` reads it. `fly(input, log_dir) -> Evaluation`
    (default: fly_pair with the campaign's scenario). The result is stored and exported (see module doc).
    """
    from harness.campaigns.confirm import MINIMIZE_ALGORITHM, check_store_path, scenario_of
    from harness.flying.executor import FlightSetup, Job
    from harness.flying.launch import InstancePool
    from harness.station.missionfile import save_plan, save_waypoints
    from harness.campaigns.store import Store

    log = log or (lambda msg: None)
    if not (isinstance(share, (int, float)) and 0.0 < share <= 1.0 and math.isfinite(share)):
        raise InputError(f"--share: must be in (0, 1], got {share}")
    if instance_base < 0:
        raise InputError(f"--instance-base: must be 0 or more, got {instance_base}")
    db = Path(db)
    check_store_path(db)
    with Store(db) as store:
        camp, se = resolve_evaluation(store, evaluation, campaign)
        ev0 = se.evaluation
        d0 = se.diff
        if d0 is None or not math.isfinite(d0) or d0 <= 0:
            why = "both runs ok" if d0 is not None else f"runs {se.status_a} / {se.status_b}"
            raise InputError(f"--evaluation: evaluation {camp.id}:{se.idx} has no positive finite Diff "
                             f"({why}): nothing to minimise")
        scenario = scenario_of(camp, str(db))
        home = scenario.home
        mission = ev0.input.mission
        if len(mission) < 2 or rebuild(mission.items, home) is None:
            raise InputError(f"--evaluation: evaluation {camp.id}:{se.idx}'s mission is not a TAKEOFF ... LAND "
                             "sequence")
        target = share * d0
        name = _unique_name(store, f"minimize-{camp.id}.{se.idx}")
        new = store.create_campaign(name, camp.scenario_yaml, MINIMIZE_ALGORITHM, camp.seed, params={
            "source_campaign": camp.name, "source_campaign_id": camp.id, "source_idx": se.idx,
            "share": share, "original_diff": d0, "target": target, "original_items": len(mission)})
        base = Path(f"{db}.runs") / str(new.id)
        if fly is None:
            setup = FlightSetup.from_scenario(scenario)
            pool = InstancePool(start=instance_base, count=40)

            def fly(inp: Input, log_dir: str) -> Evaluation:
                return setup.fly(Job(0, inp, log_dir), pool)

        middle = list(range(1, len(mission) - 1))
        log(f"minimize {camp.name}:{se.idx}: {len(mission)} items, Diff {d0 * 100:.2f} %; "
            f"keeping >= {share * 100:g} % of it ({target * 100:.2f} %); ddmin over items {middle}")
        cache: dict[tuple[int, ...], tuple[bool, Evaluation | None, Path | None]] = {tuple(middle): (True, ev0, None)}
        steps: list[Step] = []

        def test(keep: tuple[int, ...]) -> bool:
            keep = tuple(sorted(keep))
            if keep in cache:
                return cache[keep][0]
            cand = sub_mission(mission, keep, home)
            n = len(steps) + 1
            if cand is None:
                steps.append(Step(n, keep, len(keep) + 2, None, False, False, "invalid sequence"))
                cache[keep] = (False, None, None)
                log(f"  step {n}: keep {list(keep)}: not a valid TAKEOFF ... LAND sequence, not flown")
                return False
            d = base / "candidates" / str(n)
            if d.exists():
                shutil.rmtree(d, ignore_errors=True)
            ev = fly(Input(cand, ev0.input.wind), str(d))
            diff = ev.diff
            ok = diff is not None and math.isfinite(diff) and diff >= target
            from harness.model import pair_status

            status = pair_status(ev)
            steps.append(Step(n, keep, len(cand), diff, ok, True, status))
            cache[keep] = (ok, ev, d)
            got = f"Diff {diff * 100:.2f} %" if diff is not None else f"no Diff ({status})"
            log(f"  step {n}: keep {list(keep)} ({len(cand)} items): {got} -> "
                f"{'keeps the finding' if ok else 'loses it'}")
            return ok

        try:
            keep = ddmin(middle, test)
        except BaseException:
            store.set_status(new.id, "interrupted")
            raise
        ok, ev, folder = cache[tuple(sorted(keep))]
        assert ok and ev is not None
        final_mission = ev.input.mission
        store.add_evaluation(new.id, 0, ev)
        store.set_status(new.id, "done")
        out_dir = Path(out) if out is not None else base
        out_dir.mkdir(parents=True, exist_ok=True)
        files = [out_dir / f"{name}.waypoints", out_dir / f"{name}.plan"]
        save_waypoints(files[0], final_mission, home)
        save_plan(files[1], final_mission, home)
        res = MinimizeResult(db, camp.name, se.idx, ev0, d0, share, target, keep, final_mission, ev, steps,
                             name, new.id, files)
        base.mkdir(parents=True, exist_ok=True)
        (base / "minimize.json").write_text(json.dumps(res.to_json(), indent=2) + "\n", encoding="utf-8")
        return res


def format_result(r: MinimizeResult) -> str:
    """The result as text: lengths, Diffs, the minimal mission's items with both sides' per-item mAh."""
    ev = r.evaluation
    lines = [f"minimized {r.source_campaign}:{r.source_idx} in {r.db}: {len(r.original.input.mission)} -> "
             f"{len(r.mission)} items (kept middle items {list(r.keep)}), Diff {r.original_diff * 100:.2f} % -> "
             f"{ev.diff * 100:.2f} % (>= {r.target * 100:.2f} % required), {r.flights} flights",
             f"  stored as campaign {r.campaign!r} (id {r.campaign_id}), evaluation {r.campaign_id}:0",
             f"  A {ev.a.consumed_mah:.1f} mAh ({ev.a.controller or 'a'}), B {ev.b.consumed_mah:.1f} mAh "
             f"({ev.b.controller or 'b'})"]
    for i, it in enumerate(r.mission.items):
        am = f"{ev.a.per_item_mah[i]:.1f}" if i < len(ev.a.per_item_mah) else "-"
        bm = f"{ev.b.per_item_mah[i]:.1f}" if i < len(ev.b.per_item_mah) else "-"
        hold = f" hold {it.param1:.2f} s" if it.command in (Command.WAYPOINT, Command.LOITER_TIME) else ""
        lines.append(f"  {i}  {it.name:<11} {it.lat_deg:.7f} {it.lon_deg:.7f} {it.alt_m:6.2f} m{hold:<14} "
                     f"A {am:>6} mAh  B {bm:>6} mAh")
    lines += [f"  exported: {p}" for p in r.files]
    return "\n".join(lines)


# -- the command line ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", type=absolute, help="results store (SQLite) written by cpsdiff search")
    p.add_argument("--evaluation", required=True, metavar="ID",
                   help="the evaluation to minimise: CAMPAIGN:IDX (campaign id or name), IDX with --campaign "
                        "or when the store holds one campaign, or CAMPAIGN:best")
    p.add_argument("--campaign", help="campaign name or id for a bare IDX")
    p.add_argument("--share", type=float, default=0.9, help="share of the Diff to keep, in (0, 1] (default 0.9)")
    p.add_argument("--out", type=absolute, help="folder for the .waypoints / .plan files (default <db>.runs/<new campaign id>/)")
    p.add_argument("--instance-base", type=int, default=0, help="first SITL instance number (ports)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff minimize`."""
    from aircraft.cli_args import MAX_INSTANCE
    from harness.errors import check_counts

    check_counts(args, {"instance_base": (0, MAX_INSTANCE)})

    def log(msg: str) -> None:
        print(msg, file=sys.stderr if args.json else sys.stdout, flush=True)

    r = minimize(args.db, args.evaluation, args.share, campaign=args.campaign, instance_base=args.instance_base,
                 out=args.out, log=log)
    if args.json:
        print(json.dumps(r.to_json()))
    else:
        print(format_result(r))
    return words_exit_status(step.status for step in r.steps if step.flown)
