"""`cpsdiff check`: does a change to an autopilot cost energy, and where? A suite flown on a baseline and a candidate.

    cpsdiff check --baseline SPEC --candidate SPEC --suite SUITE [--repeats N] [--max-repeats M]
                  [--threshold PCT] [--calibrate] [--workers W] [--db DB] [--resume]
                  [--json] [--junit FILE] [--markdown FILE]

Every entry of the suite (harness/campaigns/suite.py) is flown as paired runs, A the baseline and B
the candidate, each in the entry's scenario (home, fence, budgets, energy model, simulation seed).
Per entry, over the flights that ended ok, each side's energy and flight time (mean, sd, n), the
candidate's change in percent with its 95 % confidence interval (Fieller's, harness/campaigns/stats/
change.py), Welch's p and Vargha-Delaney's A12; then one verdict (`judge`):

* `error`: a run ended error (the harness's or the machine's fault): no verdict, exit 3;
* `regression` by status: the candidate failed (crashed, timeout, stuck, aborted, rejected, died)
  in more of the entry's flights than the baseline did, whatever the energy;
* `baseline-failed`: the baseline never flew the entry ok (and the candidate failed no more
  often): nothing to compare the candidate's energy with, and nothing it made worse;
* else by energy, with T the threshold: `regression` (the interval lies above +T), `improvement`
  (below -T), `same` (inside [-T, +T]) or `inconclusive` (it crosses +T or -T, or there is no
  interval: fewer than 2 ok flights on a side).

Repeats: real autopilots are flown `--repeats` times per side (default 3); `--max-repeats M` adds
flights only to entries still inconclusive, a round at a time (each such entry gets
max(1, ceil(workers / how many are inconclusive)) more, up to M), as racing does (SMAC's
intensifier, optuna's Wilcoxon pruner). The built-in autopilots are deterministic: each entry is
flown once per side and its change is exact (the interval is the value itself).

The noise floor: `--calibrate` flies the baseline against itself on the suite too (role `null`) and
stores it; an entry's floor is the largest |bound| of its null change's interval, the smallest
change the check can tell from the baseline's own noise at that many flights. A threshold below an
entry's floor is flagged on the entry (`below_floor`) and in every output; a later check on the same
store with the same baseline shows the floor stored by the last calibration.

Storage (harness/campaigns/store.py: checks, check_flights): one transaction per paired flight;
`--resume` continues the latest check of the store with the same suite, baseline and candidate,
flying only what is missing (a flight killed mid-air is flown again, a stored one never).
Exit status (harness/outcome.py check_exit_status): 0 no regression, 1 a regression, 2 bad input,
3 a run ended error, 4 inconclusive.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import shutil
import statistics
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from harness.errors import InputError
from harness.flying.executor import FlightSetup, Job
from harness.model import Evaluation, RunResult, Status
from harness.campaigns.stats import LEVEL, Change, percent_change
from harness.paths import absolute

DEFAULT_THRESHOLD_PCT = 0.5       # the energy change that counts, % of the baseline's
DEFAULT_REPEATS = 3               # flights per side of a real autopilot
INSTANCES_PER_WORKER = 10         # worker w flies with SITL instances instance_base + 10 w ...
ROLES = ("check", "null")         # A baseline, B candidate; the baseline against itself (--calibrate)
VERDICTS = ("regression", "error", "inconclusive", "baseline-failed", "improvement", "same")
CALIBRATED = "calibrated"         # an entry of a calibration without a candidate (--calibrate alone)


# -- what a worker flies ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class CheckJob(Job):
    """A paired flight of a check: a Job with the index of its FlightSetup in the SuiteSetup."""

    setup: int = 0


@dataclass(frozen=True)
class SuiteSetup:
    """Every FlightSetup of a check (one per entry and role), picklable: LocalExecutor's workers fly `fly(job)`."""

    spec_a: Any
    spec_b: Any
    setups: tuple[FlightSetup, ...]
    seed: int = 0
    warm: bool = True

    def fly(self, job: CheckJob, pool=None, warm=None) -> Evaluation:
        """Fly the job with its entry's setup."""
        return self.setups[job.setup].fly(job, pool, warm)


# -- settings and results ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Settings:
    """How a check decides: threshold (%), flights per side at first and at most, the interval's level."""

    threshold: float = DEFAULT_THRESHOLD_PCT
    repeats: int = DEFAULT_REPEATS
    max_repeats: int = DEFAULT_REPEATS
    level: float = LEVEL
    calibrate: bool = False
    deterministic: bool = False

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _mean_sd(xs: Sequence[float]) -> dict[str, Any]:
    return {"mean": statistics.fmean(xs) if xs else None, "sd": statistics.stdev(xs) if len(xs) > 1 else None,
            "n": len(xs)}


@dataclass(frozen=True)
class Side:
    """One side's flights of an entry: every status, the ok flights' energies and flight times, the failures' reasons."""

    statuses: tuple[str, ...]
    energies: tuple[float, ...]
    flight_times: tuple[float, ...]
    reasons: tuple[str, ...]

    @classmethod
    def of(cls, runs: Sequence[RunResult]) -> "Side":
        ok = [r for r in runs if r.status is Status.OK]
        return cls(tuple(r.status.value for r in runs), tuple(r.consumed_mah for r in ok),
                   tuple(r.flight_time_s for r in ok),
                   tuple(f"{r.status.value}: {r.reason}" if r.reason else r.status.value for r in runs
                         if r.status is not Status.OK))

    @property
    def n(self) -> int:
        return len(self.statuses)

    @property
    def failed(self) -> int:
        return self.n - len(self.energies)

    def failures(self) -> str:
        """The failed statuses counted, e.g. `crashed 2, timeout 1`."""
        counts: dict[str, int] = {}
        for s in self.statuses:
            if s != "ok":
                counts[s] = counts.get(s, 0) + 1
        return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))

    def to_json(self) -> dict[str, Any]:
        return {"flights": self.n, "ok": len(self.energies), "statuses": list(self.statuses),
                "energy_mah": _mean_sd(self.energies), "flight_time_s": _mean_sd(self.flight_times),
                "energies_mah": list(self.energies), "failures": list(self.reasons)}


def judge(base: Side, cand: Side, threshold: float, exact: bool, level: float = LEVEL) -> tuple[str, str, Change | None]:
    """An entry's verdict, why, and the energy change it rests on (None when there is none) (module doc)."""
    if "error" in base.statuses or "error" in cand.statuses:
        why = next(r for r in base.reasons + cand.reasons if r.startswith("error"))
        return "error", f"a run ended error (the harness's or the machine's fault): {why}", None
    change = None
    if base.energies and cand.energies and statistics.fmean(base.energies) > 0:
        change = percent_change(base.energies, cand.energies, exact=exact, level=level)
    if cand.failed > base.failed:
        return ("regression", f"the candidate failed in {cand.failed} of {cand.n} flights ({cand.failures()}), "
                f"the baseline in {base.failed} of {base.n}", change)
    if not base.energies:
        return "baseline-failed", (f"the baseline never flew ok ({base.failures()}); the candidate flew ok in "
                                   f"{len(cand.energies)} of {cand.n}"), None
    if change is None:
        return "inconclusive", "no energy to compare", None
    note = f"; the baseline failed in {base.failed} of {base.n} flights ({base.failures()})" if base.failed else ""
    if not change.has_interval:
        return "inconclusive", f"no confidence interval ({change.method}: {len(base.energies)} and " \
                               f"{len(cand.energies)} ok flights){note}", change
    pc = f"{int(round(level * 100))} %"
    span = (f"{change.pct:+.2f} % (exact: the built-ins are deterministic)" if change.method == "exact" else
            f"{change.pct:+.2f} % ({pc} interval {change.lo:+.2f} .. {change.hi:+.2f} %)")
    if change.lo > threshold:
        return "regression", f"energy {span} lies above +{threshold:g} %{note}", change
    if change.hi < -threshold:
        return "improvement", f"energy {span} lies below -{threshold:g} %{note}", change
    if change.lo >= -threshold and change.hi <= threshold:
        return "same", f"energy {span} lies within +-{threshold:g} %{note}", change
    return "inconclusive", f"energy {span} crosses {'+' if change.hi > threshold else '-'}{threshold:g} %{note}", change


def noise_floor(a: Side, b: Side, exact: bool, level: float = LEVEL) -> tuple[float | None, Change | None]:
    """The baseline-against-itself change's largest |bound| (the floor), and the change; None without one."""
    if not a.energies or not b.energies or statistics.fmean(a.energies) <= 0:
        return None, None
    ch = percent_change(a.energies, b.energies, exact=exact, level=level)
    if not ch.has_interval:
        return None, ch
    return max(abs(ch.lo), abs(ch.hi)), ch


@dataclass
class EntryResult:
    """One entry of a check: its verdict and why, both sides, the change, the noise floor."""

    index: int
    name: str
    verdict: str
    reason: str
    baseline: Side
    candidate: Side | None
    change: Change | None
    floor: float | None = None
    floor_flights: int = 0
    floor_source: str = ""            # the check whose calibration gave the floor
    below_floor: bool = False
    wall_s: float = 0.0

    @property
    def pairs(self) -> int:
        return self.baseline.n

    def to_json(self) -> dict[str, Any]:
        c = self.change
        return {"name": self.name, "verdict": self.verdict, "reason": self.reason, "flights": self.pairs,
                "baseline": self.baseline.to_json(), "candidate": None if self.candidate is None else self.candidate.to_json(),
                "change_pct": None if c is None else c.pct,
                "ci_pct": None if c is None or not c.has_interval else [c.lo, c.hi],
                "p": None if c is None else c.p, "a12": None if c is None else c.a12,
                "method": None if c is None else c.method, "noise_floor_pct": self.floor,
                "noise_floor_flights": self.floor_flights, "noise_floor_from": self.floor_source or None,
                "below_floor": self.below_floor, "wall_s": self.wall_s}


@dataclass
class CheckResult:
    """A check's outcome: where it is stored, what was compared, the settings, each entry, the exit code."""

    db: str
    check_id: int
    name: str
    suite: str
    suite_path: str
    baseline: str
    candidate: str
    settings: Settings
    entries: list[EntryResult]
    exit_code: int
    flown: int = 0                    # paired flights flown by this run (the rest were stored)
    wall_s: float = 0.0
    created: str = ""
    status: str = ""

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for e in self.entries:
            out[e.verdict] = out.get(e.verdict, 0) + 1
        return out

    def to_json(self) -> dict[str, Any]:
        return {"db": self.db, "check": self.name, "check_id": self.check_id, "suite": self.suite,
                "suite_path": self.suite_path, "baseline": self.baseline, "candidate": self.candidate or None,
                **self.settings.to_json(), "entries": [e.to_json() for e in self.entries], "counts": self.counts(),
                "exit": self.exit_code, "flown": self.flown, "wall_s": self.wall_s, "status": self.status}


# -- from stored flights to results ----------------------------------------------------------------------
def _same_entry(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return (a.get("name"), a.get("input"), a.get("scenario")) == (b.get("name"), b.get("input"), b.get("scenario"))


def _flights_by(flights) -> dict[tuple[int, str], dict[int, Evaluation]]:
    out: dict[tuple[int, str], dict[int, Evaluation]] = {}
    for f in flights:
        out.setdefault((f.entry, f.role), {})[f.repeat] = f.evaluation
    return out


def _floors(store, rec, by: dict[tuple[int, str], dict[int, Evaluation]], exact: bool, level: float):
    """Each entry's noise floor: from this check's null flights, else the latest calibration of the same entry
    and baseline stored in the store by another check. {entry index: (floor, flights, check name)}."""
    out: dict[int, tuple[float | None, int, str]] = {}
    for i, _e in enumerate(rec.entries):
        null = by.get((i, "null"))
        if null:
            evs = [null[r] for r in sorted(null)]
            out[i] = (noise_floor(Side.of([e.a for e in evs]), Side.of([e.b for e in evs]), exact, level)[0],
                      len(evs), rec.name)
    missing = [i for i in range(len(rec.entries)) if i not in out]
    if not missing:
        return out
    for other in reversed(store.checks()):
        if other.id == rec.id or other.baseline != rec.baseline:
            continue
        oby = None
        for i in list(missing):
            for j, oe in enumerate(other.entries):
                if _same_entry(oe, rec.entries[i]):
                    oby = oby if oby is not None else _flights_by(store.check_flights(other.id))
                    null = oby.get((j, "null"))
                    if null:
                        evs = [null[r] for r in sorted(null)]
                        out[i] = (noise_floor(Side.of([e.a for e in evs]), Side.of([e.b for e in evs]), exact,
                                              level)[0], len(evs), other.name)
                        missing.remove(i)
                    break
        if not missing:
            break
    return out


def results_of(store, rec, settings: Settings) -> list[EntryResult]:
    """Every entry's result from a stored check's flights (what a run, a resume and `cpsdiff report` show)."""
    by = _flights_by(store.check_flights(rec.id))
    floors = _floors(store, rec, by, settings.deterministic, settings.level)
    out = []
    for i, e in enumerate(rec.entries):
        got = by.get((i, "check"), {})
        evs = [got[r] for r in sorted(got)]
        base = Side.of([ev.a for ev in evs])
        wall = sum(ev.wall_s for ev in evs)
        if rec.candidate:
            cand = Side.of([ev.b for ev in evs])
            if evs:
                verdict, reason, change = judge(base, cand, settings.threshold, settings.deterministic, settings.level)
            else:
                verdict, reason, change = "inconclusive", "not flown", None
        else:                                       # a calibration only: the null flights are the result
            null = by.get((i, "null"), {})
            nevs = [null[r] for r in sorted(null)]
            base, cand = Side.of([ev.a for ev in nevs]), Side.of([ev.b for ev in nevs])
            wall = sum(ev.wall_s for ev in nevs)
            _f, change = noise_floor(base, cand, settings.deterministic, settings.level)
            if "error" in base.statuses or "error" in cand.statuses:
                verdict, reason = "error", "a run ended error (the harness's or the machine's fault)"
            else:
                verdict, reason = CALIBRATED, "the baseline against itself"
            cand = cand if nevs else None
        fl, nfl, src = floors.get(i, (None, 0, ""))
        out.append(EntryResult(i, e["name"], verdict, reason, base, cand, change, fl, nfl,
                               src if src != rec.name else "", fl is not None and settings.threshold < fl, wall))
    return out


# -- planning the flights ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Todo:
    """One paired flight to fly: entry, role, repeat."""

    entry: int
    role: str
    repeat: int


def plan(store, rec, settings: Settings, workers: int) -> tuple[list[Todo], list[str]]:
    """The flights still to fly now (the first `repeats` of each entry, then a racing round for the entries
    still inconclusive), and a line for each racing round."""
    by = _flights_by(store.check_flights(rec.id))
    todo: list[Todo] = []
    first = settings.repeats
    for i in range(len(rec.entries)):
        for role in ROLES:
            if role == "check" and not rec.candidate or role == "null" and not settings.calibrate:
                continue
            have = by.get((i, role), {})
            todo += [Todo(i, role, r) for r in range(first) if r not in have]
    if todo or not rec.candidate or settings.max_repeats <= first:
        return todo, []
    racing = []
    for e in results_of(store, rec, settings):
        have = by.get((e.index, "check"), {})
        if e.verdict == "inconclusive" and len(have) < settings.max_repeats:
            racing.append((e, have))
    if not racing:
        return [], []
    step = max(1, math.ceil(workers / len(racing)))
    lines = []
    for e, have in racing:
        nxt = max(have) + 1 if have else 0
        add = min(step, settings.max_repeats - len(have))
        todo += [Todo(e.index, "check", nxt + k) for k in range(add)]
        lines.append(f"racing {e.name}: inconclusive after {len(have)} flights ({e.reason}): {add} more "
                     f"(up to {settings.max_repeats})")
    return todo, lines


# -- running it ---------------------------------------------------------------------------------------------------
def _setups(rec, spec_base, spec_cand, native_logs: bool) -> tuple[tuple[FlightSetup, ...], dict[tuple[int, str], int]]:
    from harness.config import load_scenario_text

    setups: list[FlightSetup] = []
    index: dict[tuple[int, str], int] = {}
    cache: dict[str, Any] = {}
    for i, e in enumerate(rec.entries):
        text = e["scenario"]
        if text not in cache:
            cache[text] = load_scenario_text(text, f"check {rec.name}: entry {e['name']}: scenario")
        sc = cache[text]
        for role, other in (("check", spec_cand), ("null", spec_base)):
            if other is None:
                continue
            index[(i, role)] = len(setups)
            setups.append(FlightSetup(sc.home, spec_base, other, sc.budgets, sc.energy, sc.fence, sc.seed,
                                      native_logs=native_logs))
    return tuple(setups), index


def _find_check(store, suite, baseline: str, candidate: str, resume: bool, entries: list[dict[str, Any]], db):
    """The check to continue (--resume: the latest with this suite, baseline and candidate) or None for a new one."""
    if not resume:
        return None
    for rec in reversed(store.checks()):
        if (rec.suite, rec.baseline, rec.candidate) == (suite.name, baseline, candidate):
            if len(rec.entries) != len(entries) or not all(_same_entry(a, b) for a, b in zip(rec.entries, entries)):
                raise InputError(f"{suite.path}: the suite's entries differ from those check {rec.name!r} in {db} "
                                 "was started with: run it without --resume to start a new check")
            return rec
    return None


def _side_text(r: RunResult) -> str:
    return f"{r.consumed_mah:.1f} mAh" if r.status is Status.OK else r.status.value


def run_check(suite, baseline: str, candidate: str | None, db: str | Path, settings: Settings, *, workers: int = 1,
              resume: bool = False, instance_base: int = 0, native_logs: bool = False,
              progress: Callable[[str], None] | None = None) -> CheckResult:
    """Fly what is missing of a check (a new one, or with `resume` the latest matching one) and judge every entry.

    `suite`: a harness.campaigns.suite.Suite. Bad input raises InputError before anything is stored or started.
    """
    from harness.campaigns.lock import CampaignLock
    from harness.campaigns.store import DuplicateEvaluation, Store, store_path_problem
    from harness.config import absolute_spec
    from harness.flying.executor import LocalExecutor, MAX_INSTANCE
    from harness.flying.launch import instance_limit, parse_spec
    from harness.outcome import HARNESS, OK, check_exit_status

    progress = progress or (lambda msg: None)
    baseline = absolute_spec(baseline)
    candidate = absolute_spec(candidate) if candidate else ""
    spec_base = parse_spec(baseline, "--baseline")
    spec_cand = parse_spec(candidate, "--candidate") if candidate else None
    specs = [spec_base] + ([spec_cand] if spec_cand else [])
    deterministic = all(s.kind == "builtin" for s in specs)
    if deterministic:
        settings = replace(settings, repeats=1, max_repeats=1, deterministic=True)
    elif settings.repeats < 2:
        raise InputError(f"--repeats: a real autopilot is flown at least twice per side (one flight measures no "
                         f"noise), got {settings.repeats}")
    if settings.max_repeats < settings.repeats:
        raise InputError(f"--max-repeats: must be at least --repeats ({settings.repeats}), got {settings.max_repeats}")
    top = instance_limit(specs, MAX_INSTANCE)
    if instance_base + INSTANCES_PER_WORKER - 1 > top:
        raise InputError(f"--instance-base: must be in 0..{top - INSTANCES_PER_WORKER + 1} for these autopilots, "
                         f"got {instance_base}")
    workers = max(1, min(workers, (top + 1 - instance_base) // INSTANCES_PER_WORKER))
    db = Path(db)
    if why := store_path_problem(db):
        raise InputError(f"--db {db}: {why}")
    entries = [e.to_json() for e in suite.entries]
    t0 = time.monotonic()
    db.parent.mkdir(parents=True, exist_ok=True)
    with Store(db) as store:
        rec = _find_check(store, suite, baseline, candidate, resume, entries, db)
        if rec is None:
            n = 1
            names = {c.name for c in store.checks()}
            while f"{suite.name}-{n}" in names:
                n += 1
            rec = store.create_check(f"{suite.name}-{n}", suite.name, suite.path, baseline, candidate, entries,
                                     settings.to_json())
        lock = CampaignLock(Path(f"{db}.runs") / "check" / str(rec.id) / ".lock", f"{db}: check {rec.name!r}")
        status, flown, executor = "failed", 0, None
        try:
            store.set_check(rec.id, "running", settings.to_json())
            setups, index = _setups(rec, spec_base, spec_cand, native_logs)
            suite_setup = SuiteSetup(spec_base, spec_cand or spec_base, setups)
            if deterministic:
                progress("the built-in autopilots are deterministic: every entry is flown once per side and its "
                         "change is exact")
            serial = 0
            while True:
                todo, lines = plan(store, rec, settings, workers)
                if not todo:
                    break
                for line in lines:
                    progress(line)
                if executor is None:
                    try:
                        executor = LocalExecutor(workers, suite_setup, instance_base=instance_base,
                                                 per_worker=INSTANCES_PER_WORKER)
                    except ValueError as exc:
                        raise InputError(f"--workers: {exc}") from None
                jobs, where = [], {}
                for td in todo:
                    d = store.check_dir(rec.id, td.entry, td.role, td.repeat)
                    if d.exists():
                        shutil.rmtree(d, ignore_errors=True)     # left by a check killed mid-flight
                    jobs.append(CheckJob(serial, suite.entries[td.entry].input, str(d), index[(td.entry, td.role)]))
                    where[serial] = td
                    serial += 1
                with contextlib.closing(executor.map(jobs)) as finished:
                    for job, ev in finished:
                        td = where[job.idx]
                        with contextlib.suppress(DuplicateEvaluation):
                            store.add_check_flight(rec.id, td.entry, td.role, td.repeat, ev)
                        flown += 1
                        who = "candidate" if td.role == "check" else "baseline"
                        progress(f"[check {flown}] {rec.entries[td.entry]['name']} {'' if td.role == 'check' else 'null '}"
                                 f"flight {td.repeat + 1}: baseline {_side_text(ev.a)}, {who} {_side_text(ev.b)} "
                                 f"({ev.wall_s:.0f} s, {time.monotonic() - t0:.0f} s in)")
            status = "done"
        except KeyboardInterrupt:
            status = "interrupted"
            raise
        finally:
            if executor is not None:
                executor.close()
            with contextlib.suppress(Exception):
                store.set_check(rec.id, status)
            lock.release()
        entries_out = results_of(store, rec, settings)
        rec = store.check(rec.id)
    if candidate:
        code = check_exit_status(e.verdict for e in entries_out)
    else:
        code = HARNESS if any(e.verdict == "error" for e in entries_out) else OK
    return CheckResult(str(db), rec.id, rec.name, rec.suite, rec.suite_path, baseline, candidate, settings, entries_out,
                       code, flown, time.monotonic() - t0, rec.created, rec.status)


def stored_check(store, rec) -> CheckResult:
    """A stored check judged with the settings its last run used (what `cpsdiff report` shows)."""
    from harness.outcome import HARNESS, OK, check_exit_status

    p = rec.params
    settings = Settings(**{k: p[k] for k in Settings.__dataclass_fields__ if k in p})
    entries = results_of(store, rec, settings)
    if rec.candidate:
        code = check_exit_status(e.verdict for e in entries)
    else:
        code = HARNESS if any(e.verdict == "error" for e in entries) else OK
    flights = store.check_flights(rec.id)
    return CheckResult(str(store.path), rec.id, rec.name, rec.suite, rec.suite_path, rec.baseline, rec.candidate,
                       settings, entries, code, len(flights), sum(f.wall_s for f in flights), rec.created, rec.status)


# -- the command line ----------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--baseline", required=True, metavar="SPEC", help="the autopilot as it was (a SPEC: builtin:px4, "
                                                                     "px4:PATH, arducopter:PATH?NAME=value)")
    p.add_argument("--candidate", metavar="SPEC", help="the autopilot with the change (required unless --calibrate)")
    p.add_argument("--suite", required=True, type=absolute, help="the suite file (YAML: docs/suites.md)")
    p.add_argument("--repeats", type=int, metavar="N", help=f"flights per side of a real autopilot (default: the suite's, else "
                                               f"{DEFAULT_REPEATS}; the built-ins fly once: they are deterministic)")
    p.add_argument("--max-repeats", type=int, metavar="M", help="add flights to the entries still inconclusive, up to this many per "
                                                   "side (default: --repeats, no racing)")
    p.add_argument("--threshold", type=float, metavar="PCT", help=f"the energy change that counts, in %% of the baseline's (default: "
                                                   f"the suite's, else {DEFAULT_THRESHOLD_PCT})")
    p.add_argument("--calibrate", action="store_true", help="fly the baseline against itself too and store each "
                                                            "entry's noise floor")
    p.add_argument("--workers", type=int, default=1, metavar="W", help="paired flights in parallel (default 1)")
    p.add_argument("--db", type=absolute, help="results store (default results/check-<suite name>.db)")
    p.add_argument("--resume", action="store_true", help="continue the store's latest check of this suite, baseline "
                                                         "and candidate: fly only what is missing")
    p.add_argument("--instance-base", type=int, default=0, metavar="I", help="first SITL instance number (ports)")
    p.add_argument("--native-logs", action="store_true", help="keep the autopilots' own logs (PX4 ULog, ArduCopter .BIN)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--junit", type=absolute, metavar="FILE", help="write JUnit XML (one test case per entry)")
    p.add_argument("--markdown", type=absolute, metavar="FILE", help="write a Markdown summary (one row per entry)")


def settings_of(args: argparse.Namespace, suite) -> Settings:
    """The settings of a check from the command line, else the suite's defaults, else cpsdiff's (checked)."""
    threshold = args.threshold if args.threshold is not None else (
        suite.threshold if suite.threshold is not None else DEFAULT_THRESHOLD_PCT)
    if not (math.isfinite(threshold) and 0.0 <= threshold <= 100.0):
        raise InputError(f"--threshold: a percentage in 0..100, got {threshold}")
    repeats = args.repeats or suite.repeats or DEFAULT_REPEATS
    max_repeats = args.max_repeats or max(repeats, suite.max_repeats or repeats)
    if max_repeats < repeats:
        raise InputError(f"--max-repeats: must be at least --repeats ({repeats}), got {max_repeats}")
    return Settings(threshold, repeats, max_repeats, calibrate=bool(args.calibrate))


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff check`."""
    from aircraft.cli_args import MAX_INSTANCE
    from harness.campaigns.check_outputs import format_text, junit_xml, markdown
    from harness.campaigns.store import default_store
    from harness.campaigns.suite import load_suite
    from harness.errors import check_counts, disk_full_names, path_problem

    check_counts(args, {"repeats": (1, None), "max_repeats": (1, None), "workers": (1, None),
                        "instance_base": (0, MAX_INSTANCE)})
    if args.threshold is not None and not (math.isfinite(args.threshold) and 0.0 <= args.threshold <= 100.0):
        raise InputError(f"--threshold: a percentage in 0..100, got {args.threshold}")
    if not args.candidate and not args.calibrate:
        raise InputError("--candidate: required (or --calibrate alone, to measure the baseline's noise floor)")
    for flag in ("junit", "markdown"):
        out = getattr(args, flag)
        if out and (why := path_problem(out, folder=False)):
            raise InputError(f"--{flag} {out}: {why}")
    suite = load_suite(args.suite)
    settings = settings_of(args, suite)
    db = args.db or default_store("check", suite.name)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    with disk_full_names(db):
        r = run_check(suite, args.baseline, args.candidate, db, settings, workers=args.workers, resume=args.resume,
                      instance_base=args.instance_base, native_logs=args.native_logs, progress=log)
    for flag, write in (("junit", junit_xml), ("markdown", markdown)):
        out = getattr(args, flag)
        if out:
            Path(out).parent.mkdir(parents=True, exist_ok=True)
            Path(out).write_text(write(r), encoding="utf-8")
    if args.json:
        print(json.dumps(r.to_json()))
    else:
        print(format_text(r, junit=args.junit, markdown=args.markdown))
    return r.exit_code

