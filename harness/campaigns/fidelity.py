"""Fidelity: how far the built-in autopilots are from the real ones they stand for, on the same inputs.

A study flies a set of inputs twice: on the scenario's controllers (the built-in pair, one flight
each: the built-ins are deterministic) and on a real pair (`--real-a`, `--real-b`: real ArduCopter
and PX4 SITL, flown `repeats` times each, because they are not bit-reproducible). Per family
(A: the built-in A against real A, B likewise) it reports, over the inputs where both ended ok:

* the energy error, 100 x (built-in mAh - real mean mAh) / real mean mAh, signed (negative: the
  built-in draws less), as |error| median / p90 / max plus the signed mean and median;
* the flight-time error (arming to disarming), the same way;
* the per-mission-item energy error (each item's segment, harness/campaigns/phases.py; items whose real
  segment drew less than ITEM_FLOOR_MAH are left out, their percentage says nothing);
* the real runs' own spread (sample standard deviation over the repeats, % of their mean), to
  read the error against;
* a per-phase breakdown (takeoff, transit, turn, hold, landing; harness/campaigns/phases.py): each phase's
  energy on both sides, its error, and its share of the whole gap, so the cause of a gap shows;

and for the pair, the built-in Diff against the real Diff (mean over the repeats) per input with
their Spearman rank correlation: whether the built-in pair ranks missions as the real pair does,
which is what a search on the built-ins relies on.

Inputs: named missions of `--scenario` (all by default, or `--mission NAME ...`), `--sample N`
inputs drawn from the input space of `--space FILE` (default: `--scenario`'s) with `--seed K`
(the first N inputs a `random` campaign with that seed flies), and the evaluations of a campaign
database (`--from-db DB [--campaign ID]`), each flown with the scenario it came from (home,
budgets, fence, energy model, simulation seed). Stored in the results store (harness/campaigns/store.py:
fidelity_studies, fidelity_inputs, fidelity_runs); `--resume` flies only what is not stored (new
inputs, more repeats) and never a stored flight again.

    cpsdiff fidelity --scenario scenarios/fig3.yaml --sample 30 --seed 1 --space scenarios/paper.yaml \\
        --real-a arducopter:$AC --real-b px4:$PX4 --repeats 2 --workers 2 --db fidelity.db --json
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from harness.codec import input_to_dict, item_from_dict
from harness.errors import InputError
from harness.model import Evaluation, Input, RunResult, Status
from harness.campaigns.phases import PHASES, RunPhases
from harness.campaigns.stats import ErrorSummary, mean_std, median, spearman
from harness.outcome import exit_status
from harness.paths import absolute

ITEM_FLOOR_MAH = 1.0          # a mission item whose real segment drew less is left out of the per-item error
INSTANCES_PER_WORKER = 10     # SITL instances per worker: worker w flies with instance_base + 10 w ...
DEFAULT_REPEATS = 2
SIDES = ("a", "b")


# -- the inputs ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class StudyInput:
    """An input a study is asked to fly: a stable key, a label, the input, and the scenario text it is flown with."""

    key: str
    label: str
    input: Input
    setup: str


def mission_inputs(scenario, names: Sequence[str] | None = None) -> list[StudyInput]:
    """The scenario's named missions (all of them when `names` is None), in calm air unless the mission says."""
    chosen = sorted(scenario.missions) if names is None else list(dict.fromkeys(names))
    out = []
    for name in chosen:
        mission = scenario.mission(name)                  # InputError naming the scenario and the known ones
        inp = Input(mission)
        if why := scenario.fence_contains(mission):
            raise InputError(f"{scenario.source}: missions.{name}: {why}")
        out.append(StudyInput(f"mission:{scenario.name}:{name}", name, inp, scenario.text))
    return out


def sample_inputs(space_scenario, n: int, seed: int) -> list[StudyInput]:
    """`n` inputs drawn from the scenario's input space with `seed`: the first n a `random` campaign draws."""
    import numpy as np

    from harness.campaigns.space import InputSpace

    if space_scenario.space is None:
        raise InputError.at(space_scenario.source, "space", "missing: --sample needs an input space "
                                                            "(give --space FILE with one)")
    space = InputSpace.from_scenario(space_scenario)
    rng = np.random.default_rng(int(seed))
    out: list[StudyInput] = []
    drawn = 0
    while len(out) < n:
        inp = space.decode(space.sample_vector(rng))
        drawn += 1
        if space.check(inp) is not None:                  # what a campaign would reject before flying
            if drawn > 1000 * (n + 1):
                raise InputError.at(space_scenario.source, "space", "cannot draw inputs that can be flown")
            continue
        k = len(out)
        out.append(StudyInput(f"sample:{space_scenario.name}:{seed}:{k}", f"{space_scenario.name} sample {k}",
                              inp, space_scenario.text))
    return out


def campaign_inputs(db: str | Path, campaign: str | None = None) -> list[StudyInput]:
    """Every stored evaluation of a campaign (or of every search campaign) of a results store, in index order."""
    from harness.campaigns.confirm import check_store_path, search_campaigns
    from harness.campaigns.store import Store

    db = Path(db)
    check_store_path(db)
    out: list[StudyInput] = []
    with Store(db) as store:
        camps = search_campaigns(store, campaign)
        if not camps:
            raise InputError.at(db, "campaigns", "no search campaign stored")
        for camp in camps:
            if not camp.scenario_yaml.strip():
                raise InputError(f"{db}: campaign {camp.name!r} has no scenario text stored")
            for se in store.iter_evaluations(camp.id):
                out.append(StudyInput(f"eval:{db.name}:{camp.name}:{se.idx}", f"{camp.name} #{se.idx}",
                                      se.evaluation.input, camp.scenario_yaml))
    return out


# -- flying ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Todo:
    idx: int
    pair: str
    repeat: int
    input: Input
    setup: str
    log_dir: str


def _scenario_of_text(text: str, cache: dict[str, Any], where: str):
    from harness.config import load_scenario_text

    if text not in cache:
        cache[text] = load_scenario_text(text, where)
    return cache[text]


def _flight_setup(setup_scenario, spec_a, spec_b):
    """The FlightSetup of a setup scenario (home, budgets, energy, fence, seed) with the given pair."""
    from harness.flying.executor import FlightSetup

    return FlightSetup(setup_scenario.home, spec_a, spec_b, setup_scenario.budgets, setup_scenario.energy,
                       setup_scenario.fence, setup_scenario.seed)


def run_phases_of(ev: Evaluation, home) -> dict[str, Any]:
    """Each ok side's phase split (harness/campaigns/phases.py) from its trace and the mission as it held it."""
    from harness.campaigns.phases import run_phases

    out: dict[str, Any] = {}
    for side in SIDES:
        r: RunResult = getattr(ev, side)
        if r.status is not Status.OK:
            continue
        items = [item_from_dict(d) for d in r.held_items] if len(r.held_items) == len(ev.input.mission.items) \
            else list(ev.input.mission.items)
        p = run_phases(r.log_dir, items, home)
        if p is not None:
            out[side] = p.to_json()
    return out


def check_pair(builtin, real, flag: str) -> None:
    """InputError (naming the flag) unless the real controller is of the built-in's family."""
    if builtin.family != real.family:
        raise InputError(f"{flag}: {real.label} is of family {real.family}, not {builtin.family} like the "
                         f"built-in it is measured against ({builtin.label})")


def run_study(scenario, inputs: Sequence[StudyInput], real_a: str, real_b: str, db: str | Path, *,
              name: str | None = None, repeats: int = DEFAULT_REPEATS, workers: int = 1, resume: bool = False,
              instance_base: int = 0, progress: Callable[[str], None] | None = None,
              params: dict[str, Any] | None = None) -> "StudySummary":
    """Fly what is not stored yet of a study (create it, or with `resume` continue it) and return its summary.

    The built-in pair is `scenario`'s controllers (one flight per input); the real pair is flown
    `repeats` times per input. Raises InputError for bad input before anything is stored or flown.
    """
    from harness.campaigns.lock import CampaignLock
    from harness.config import absolute_spec
    from harness.flying.executor import MAX_INSTANCE, Job, LocalExecutor
    from harness.flying.launch import instance_limit, parse_spec
    from harness.campaigns.store import DuplicateEvaluation, Store, store_path_problem

    src = scenario.source or scenario.name
    builtin_a = parse_spec(scenario.controllers.a, f"{src}: controllers.a")
    builtin_b = parse_spec(scenario.controllers.b, f"{src}: controllers.b")
    real_a, real_b = absolute_spec(real_a), absolute_spec(real_b)
    spec_ra, spec_rb = parse_spec(real_a, "--real-a"), parse_spec(real_b, "--real-b")
    check_pair(builtin_a, spec_ra, "--real-a")
    check_pair(builtin_b, spec_rb, "--real-b")
    if repeats < 1:
        raise InputError(f"--repeats: must be at least 1, got {repeats}")
    if workers < 1:
        raise InputError(f"--workers: must be at least 1, got {workers}")
    top = instance_limit((spec_ra, spec_rb), MAX_INSTANCE)
    if instance_base < 0 or instance_base + INSTANCES_PER_WORKER - 1 > top:
        raise InputError(f"--instance-base: must be in 0..{top - INSTANCES_PER_WORKER + 1}, got {instance_base}")
    workers = max(1, min(workers, (top + 1 - instance_base) // INSTANCES_PER_WORKER))
    if not inputs:
        raise InputError(f"{src}: no inputs: name missions (--mission), draw some (--sample N) or give --from-db")
    keys = [si.key for si in inputs]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise InputError(f"inputs: {dup} is asked for twice")
    db = Path(db)
    if why := store_path_problem(db):
        raise InputError(f"--db {db}: {why}")
    db.parent.mkdir(parents=True, exist_ok=True)
    name = name or f"{scenario.name or 'scenario'}-fidelity"
    cache: dict[str, Any] = {scenario.text: scenario}
    for si in inputs:                                     # every setup parses before anything is stored
        _scenario_of_text(si.setup, cache, f"input {si.key}: scenario")
    t0 = time.monotonic()
    with Store(db) as store:
        st = store.find_study(name)
        if st is not None and not resume:
            raise InputError(f"{db}: fidelity study {name!r} already exists ({len(store.study_inputs(st.id))} inputs): "
                             "add --resume to continue it, or give another --name or --db")
        if st is not None:
            if (st.real_a, st.real_b) != (real_a, real_b):
                flag = "--real-a" if st.real_a != real_a else "--real-b"
                raise InputError(f"{flag}: study {name!r} in {db} flies the real pair {st.real_a} / {st.real_b}; "
                                 "it cannot change on resume (start another study with --name)")
            from harness.config import same_scenario

            if not same_scenario(st.scenario_yaml, scenario):
                raise InputError(f"{src}: the scenario differs from the one study {name!r} in {db} started with; "
                                 "resume with the same file (or start another study with --name)")
            stored = {fi.key: fi for fi in store.study_inputs(st.id)}
            for si in inputs:
                fi = stored.get(si.key)
                if fi is not None and (input_to_dict(fi.input) != input_to_dict(si.input) or fi.setup != si.setup):
                    raise InputError(f"inputs: {si.key} differs from the input study {name!r} in {db} stored "
                                     "under that name; start another study with --name")
        else:
            st = store.create_study(name, scenario.text, builtin_a.label, builtin_b.label, real_a, real_b,
                                    params=dict(params or {}))
        store.add_study_inputs(st.id, [(si.key, si.label, si.input, si.setup) for si in inputs])
        stored_inputs = store.study_inputs(st.id)
        have = {(r.idx, r.pair, r.repeat) for r in store.fidelity_runs(st.id)}
        todo: list[_Todo] = []
        for pair, n_rep in (("builtin", 1), ("real", repeats)):
            for fi in stored_inputs:
                for r in range(n_rep):
                    if (fi.idx, pair, r) not in have:
                        todo.append(_Todo(fi.idx, pair, r, fi.input, fi.setup,
                                          str(store.fidelity_dir(st.id, fi.idx, pair, r))))
        lock = CampaignLock(Path(f"{db}.runs") / "fidelity" / str(st.id) / ".lock", f"{db}: fidelity study {name!r}")
        status = "failed"
        try:
            store.set_study_status(st.id, "running")
            groups: dict[tuple[str, str], list[_Todo]] = {}
            for td in todo:
                groups.setdefault((td.pair, td.setup), []).append(td)
            done = 0
            for (pair, setup_text), tds in groups.items():
                setup_sc = _scenario_of_text(setup_text, cache, f"{db}: study {name!r}: an input's scenario")
                pa, pb = (builtin_a, builtin_b) if pair == "builtin" else (spec_ra, spec_rb)
                setup = _flight_setup(setup_sc, pa, pb)
                jobs, where = [], {}
                for n, td in enumerate(tds):
                    if Path(td.log_dir).exists():
                        shutil.rmtree(td.log_dir, ignore_errors=True)   # left by a study killed mid-flight
                    jobs.append(Job(n, td.input, td.log_dir))
                    where[n] = td
                with LocalExecutor(max(1, min(workers, len(jobs))), setup, instance_base=instance_base,
                                   per_worker=INSTANCES_PER_WORKER) as ex, \
                        contextlib.closing(ex.map(jobs)) as finished:
                    for job, ev in finished:
                        td = where[job.idx]
                        with contextlib.suppress(DuplicateEvaluation):
                            store.add_fidelity_run(st.id, td.idx, td.pair, td.repeat, ev,
                                                   run_phases_of(ev, setup_sc.home))
                        done += 1
                        if progress is not None:
                            progress(_progress_line(done, len(todo), td, ev, repeats, time.monotonic() - t0))
            status = "done"
        except KeyboardInterrupt:
            status = "interrupted"
            raise
        finally:
            with contextlib.suppress(Exception):
                store.set_study_status(st.id, status)
            lock.release()
        return summarize(store, st.id)


def _progress_line(done: int, total: int, td: _Todo, ev: Evaluation, repeats: int, elapsed: float) -> str:
    def side(r: RunResult) -> str:
        return f"{r.status.value} {r.consumed_mah:.1f} mAh" if r.status is Status.OK else r.status.value
    d = "-" if ev.diff is None else f"{ev.diff * 100:.2f} %"
    what = "built-in" if td.pair == "builtin" else f"real {td.repeat + 1}/{repeats}"
    return (f"[fidelity {done}/{total}] input {td.idx} {what}: A {side(ev.a)}, B {side(ev.b)}, Diff {d} "
            f"({elapsed / 60:.1f} min)")


# -- the figures ----------------------------------------------------------------------------------
@dataclass
class SideRow:
    """One family's figures on one input: the built-in flight against the real flights' mean."""

    builtin: RunResult | None
    real: list[RunResult]                       # every real repeat (any status)
    builtin_phases: RunPhases | None = None
    real_phases: list[RunPhases] = field(default_factory=list)

    @property
    def real_ok(self) -> list[RunResult]:
        return [r for r in self.real if r.status is Status.OK]

    @property
    def comparable(self) -> bool:
        """The built-in flight and at least one real flight ended ok."""
        return self.builtin is not None and self.builtin.status is Status.OK and bool(self.real_ok)

    def _err(self, fig: str) -> float | None:
        if not self.comparable:
            return None
        real, _ = mean_std([getattr(r, fig) for r in self.real_ok])
        if not real:
            return None
        return 100.0 * (getattr(self.builtin, fig) - real) / real

    @property
    def energy_err_pct(self) -> float | None:
        return self._err("consumed_mah")

    @property
    def flight_time_err_pct(self) -> float | None:
        return self._err("flight_time_s")

    @property
    def real_spread_pct(self) -> float | None:
        """Sample standard deviation of the real flights' mAh, % of their mean (None for fewer than 2)."""
        m, s = mean_std([r.consumed_mah for r in self.real_ok])
        return None if s is None or not m else 100.0 * s / m

    def item_errs_pct(self) -> list[float]:
        """Per mission item: 100 x (built-in - real mean) / real mean of the item's segment energy."""
        if not self.comparable or self.builtin_phases is None or not self.real_phases:
            return []
        n = len(self.builtin_phases.items)
        if any(len(p.items) != n for p in self.real_phases):
            return []
        out = []
        for i in range(n):
            real = math.fsum(p.items[i].mah for p in self.real_phases) / len(self.real_phases)
            if real >= ITEM_FLOOR_MAH:
                out.append(100.0 * (self.builtin_phases.items[i].mah - real) / real)
        return out

    def phase_means(self) -> tuple[dict[str, tuple[float, float]], dict[str, tuple[float, float]]] | None:
        """({phase: (mAh, s)} of the built-in, the same averaged over the real flights), or None."""
        if not self.comparable or self.builtin_phases is None or not self.real_phases:
            return None
        b = {p: (s.mah, s.s) for p, s in self.builtin_phases.phases.items()}
        k = len(self.real_phases)
        r = {p: (math.fsum(x.phases[p].mah for x in self.real_phases) / k,
                 math.fsum(x.phases[p].s for x in self.real_phases) / k) for p in PHASES}
        return b, r

    def to_json(self) -> dict[str, Any]:
        rm, rs = mean_std([r.consumed_mah for r in self.real_ok])
        tm, _ = mean_std([r.flight_time_s for r in self.real_ok])
        b = self.builtin
        return {"builtin_status": None if b is None else b.status.value,
                "real_statuses": [r.status.value for r in self.real],
                "builtin_mah": None if b is None or b.status is not Status.OK else b.consumed_mah,
                "real_mah_mean": rm, "real_mah_std": rs,
                "builtin_flight_time_s": None if b is None or b.status is not Status.OK else b.flight_time_s,
                "real_flight_time_s_mean": tm,
                "energy_err_pct": self.energy_err_pct, "flight_time_err_pct": self.flight_time_err_pct,
                "real_spread_pct": self.real_spread_pct, "item_energy_err_pct": self.item_errs_pct()}


@dataclass
class InputRow:
    """One input of a study: both families' figures and both pairs' Diffs."""

    idx: int
    key: str
    label: str
    items: int
    a: SideRow
    b: SideRow
    builtin_diff: float | None
    real_diffs: list[float]

    @property
    def real_diff(self) -> float | None:
        """Mean of the real pair's Diffs over the repeats where both ended ok."""
        return mean_std(self.real_diffs)[0]

    @property
    def real_diff_std(self) -> float | None:
        return mean_std(self.real_diffs)[1]

    def to_json(self) -> dict[str, Any]:
        return {"idx": self.idx, "key": self.key, "label": self.label, "items": self.items,
                "builtin_diff": _num(self.builtin_diff), "real_diff_mean": _num(self.real_diff),
                "real_diff_std": _num(self.real_diff_std), "real_diff_n": len(self.real_diffs),
                "a": self.a.to_json(), "b": self.b.to_json()}


def _num(x: float | None) -> float | str | None:
    if x is None or math.isfinite(x):
        return x
    return "inf" if x > 0 else "-inf"


@dataclass
class PhaseFigure:
    """One phase of one family over a study: energy on both sides, the error and its share of the gap."""

    phase: str
    n: int                      # inputs where the phase drew energy on the real side
    builtin_mah: float
    real_mah: float
    builtin_s: float
    real_s: float
    energy_err_pct: float | None        # 100 x (sum built-in - sum real) / sum real over the inputs
    time_err_pct: float | None
    median_abs_energy_err_pct: float | None   # per input, inputs where the real phase drew >= ITEM_FLOOR_MAH
    share_of_gap_pct: float | None      # 100 x (sum built-in - sum real) / (sum of the real flights' energy)

    def to_json(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class FamilyFigures:
    """One family's fidelity over a study: energy, flight time, per-item and per-phase errors."""

    side: str
    builtin: str
    real: str
    n: int
    energy: ErrorSummary
    flight_time: ErrorSummary
    item_energy: ErrorSummary
    real_spread_median_pct: float | None
    real_spread_max_pct: float | None
    phases: list[PhaseFigure]
    not_comparable: int

    def to_json(self) -> dict[str, Any]:
        e, t, it = self.energy, self.flight_time, self.item_energy
        return {"builtin": self.builtin, "real": self.real, "n": self.n, "not_comparable": self.not_comparable,
                "median_abs_energy_err_pct": e.median_abs, "p90_abs_energy_err_pct": e.p90_abs,
                "max_abs_energy_err_pct": e.max_abs, "mean_energy_err_pct": e.mean,
                "median_energy_err_pct": e.median,
                "median_flight_time_err_pct": t.median, "mean_flight_time_err_pct": t.mean,
                "median_abs_flight_time_err_pct": t.median_abs, "p90_abs_flight_time_err_pct": t.p90_abs,
                "max_abs_flight_time_err_pct": t.max_abs,
                "item_n": it.n, "median_abs_item_energy_err_pct": it.median_abs,
                "p90_abs_item_energy_err_pct": it.p90_abs, "max_abs_item_energy_err_pct": it.max_abs,
                "mean_item_energy_err_pct": it.mean, "median_item_energy_err_pct": it.median,
                "real_spread_median_pct": self.real_spread_median_pct,
                "real_spread_max_pct": self.real_spread_max_pct,
                "phases": {p.phase: p.to_json() for p in self.phases}}


def family_figures(rows: Sequence[InputRow], side: str, builtin: str, real: str) -> FamilyFigures:
    """The figures of family `side` ("a" or "b") over the rows where it is comparable."""
    sides = [getattr(r, side) for r in rows]
    ok = [s for s in sides if s.comparable]
    energy = ErrorSummary.of([s.energy_err_pct for s in ok if s.energy_err_pct is not None])
    flight = ErrorSummary.of([s.flight_time_err_pct for s in ok if s.flight_time_err_pct is not None])
    items = ErrorSummary.of([e for s in ok for e in s.item_errs_pct()])
    spreads = [s.real_spread_pct for s in ok if s.real_spread_pct is not None]
    means = [m for m in (s.phase_means() for s in ok) if m is not None]
    real_total = math.fsum(r[p][0] for _b, r in means for p in PHASES)
    phases = []
    for p in PHASES:
        bm = math.fsum(b[p][0] for b, _r in means)
        rm = math.fsum(r[p][0] for _b, r in means)
        bs = math.fsum(b[p][1] for b, _r in means)
        rs = math.fsum(r[p][1] for _b, r in means)
        per = [100.0 * (b[p][0] - r[p][0]) / r[p][0] for b, r in means if r[p][0] >= ITEM_FLOOR_MAH]
        phases.append(PhaseFigure(p, sum(1 for _b, r in means if r[p][0] > 0.0), bm, rm, bs, rs,
                                  100.0 * (bm - rm) / rm if rm > 0 else None,
                                  100.0 * (bs - rs) / rs if rs > 0 else None,
                                  median([abs(x) for x in per]),
                                  100.0 * (bm - rm) / real_total if real_total > 0 else None))
    return FamilyFigures(side, builtin, real, len(ok), energy, flight, items, median(spreads),
                         max(spreads) if spreads else None, phases, len(sides) - len(ok))


@dataclass
class StudySummary:
    """A study's figures: per input rows, per family figures, and the pair's Diff rank correlation."""

    name: str
    db: Path
    study_id: int
    builtin_a: str
    builtin_b: str
    real_a: str
    real_b: str
    status: str
    rows: list[InputRow]
    a: FamilyFigures
    b: FamilyFigures
    real_flights: int
    builtin_flights: int

    def diff_pairs(self) -> list[InputRow]:
        """Rows with a finite built-in Diff and at least one finite real Diff."""
        return [r for r in self.rows if r.builtin_diff is not None and math.isfinite(r.builtin_diff)
                and r.real_diff is not None and math.isfinite(r.real_diff)]

    @property
    def diff_spearman(self) -> float | None:
        rows = self.diff_pairs()
        return spearman([r.builtin_diff for r in rows], [r.real_diff for r in rows])

    def best(self, by: str) -> dict[str, Any] | None:
        """The input with the largest Diff by `by` ("builtin" or "real") and its rank on the other pair."""
        rows = self.diff_pairs()
        if not rows:
            return None
        key = (lambda r: r.builtin_diff) if by == "builtin" else (lambda r: r.real_diff)
        other = (lambda r: r.real_diff) if by == "builtin" else (lambda r: r.builtin_diff)
        top = max(rows, key=key)
        rank = 1 + sum(1 for r in rows if other(r) > other(top))
        return {"idx": top.idx, "label": top.label, "builtin_diff": top.builtin_diff, "real_diff": top.real_diff,
                "real_diff_std": top.real_diff_std, "rank_on_other_pair": rank, "of": len(rows)}

    def to_json(self) -> dict[str, Any]:
        pairs = self.diff_pairs()
        return {"study": self.name, "db": str(self.db), "study_id": self.study_id, "status": self.status,
                "builtin": {"a": self.builtin_a, "b": self.builtin_b}, "real": {"a": self.real_a, "b": self.real_b},
                "inputs": len(self.rows), "builtin_flights": self.builtin_flights, "real_flights": self.real_flights,
                "a": self.a.to_json(), "b": self.b.to_json(),
                "diff_spearman": self.diff_spearman, "diff_n": len(pairs),
                "builtin_diff_median": median([r.builtin_diff for r in pairs]),
                "real_diff_median": median([r.real_diff for r in pairs]),
                "best_builtin": self.best("builtin"), "best_real": self.best("real"),
                "rows": [r.to_json() for r in self.rows]}


def study_pairs(s: StudySummary) -> list[tuple[Status, Status]]:
    """(A, B) statuses of every paired flight of a study: each input's built-in pair and each real repeat."""
    pairs = []
    for r in s.rows:
        if r.a.builtin is not None and r.b.builtin is not None:
            pairs.append((r.a.builtin.status, r.b.builtin.status))
        pairs += [(x.status, y.status) for x, y in zip(r.a.real, r.b.real)]
    return pairs


def summarize(store, study_id: int) -> StudySummary:
    """The summary of a stored study (every stored flight of it)."""
    st = store.study(int(study_id))
    runs = store.fidelity_runs(st.id)
    by: dict[int, dict[str, list]] = {}
    for r in runs:
        by.setdefault(r.idx, {"builtin": [], "real": []})[r.pair].append(r)
    rows = []
    for fi in store.study_inputs(st.id):
        got = by.get(fi.idx, {"builtin": [], "real": []})
        b0 = got["builtin"][0] if got["builtin"] else None
        sides = {}
        for side in SIDES:
            bp = None if b0 is None else b0.phases.get(side)
            sides[side] = SideRow(None if b0 is None else getattr(b0, side), [getattr(x, side) for x in got["real"]],
                                  None if bp is None else RunPhases.from_json(bp),
                                  [RunPhases.from_json(x.phases[side]) for x in got["real"]
                                   if getattr(x, side).status is Status.OK and side in x.phases])
        real_diffs = [x.diff for x in got["real"] if x.diff is not None and math.isfinite(x.diff)]
        rows.append(InputRow(fi.idx, fi.key, fi.label, len(fi.input.mission.items), sides["a"], sides["b"],
                             None if b0 is None else b0.diff, real_diffs))
    return StudySummary(st.name, store.path, st.id, st.builtin_a, st.builtin_b, st.real_a, st.real_b, st.status,
                        rows, family_figures(rows, "a", st.builtin_a, st.real_a),
                        family_figures(rows, "b", st.builtin_b, st.real_b),
                        sum(1 for r in runs if r.pair == "real"), sum(1 for r in runs if r.pair == "builtin"))


# -- text -----------------------------------------------------------------------------------------
def _p(x: float | None, digits: int = 2, sign: bool = False) -> str:
    if x is None:
        return "-"
    return f"{x:+.{digits}f} %" if sign else f"{x:.{digits}f} %"


def _table(rows: list[list[str]]) -> list[str]:
    w = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    return ["  " + "  ".join(v.ljust(w[c]) if c == 0 else v.rjust(w[c]) for c, v in enumerate(r)) for r in rows]


def format_summary(s: StudySummary) -> str:
    """The study as text: per family, per phase, the Diff correlation, then every input."""
    lines = [f"fidelity study {s.name} in {s.db}: {len(s.rows)} inputs, {s.builtin_flights} built-in and "
             f"{s.real_flights} real paired flights ({s.status})",
             f"  built-in pair {s.builtin_a} / {s.builtin_b}; real pair {s.real_a} / {s.real_b}",
             "  energy and flight-time error = (built-in - real mean) / real mean; |error| median, p90, max; "
             "signed mean:"]
    rows = [["family", "n", "|E err| med", "p90", "max", "E err mean", "|item E err| med", "p90",
             "T err med", "|T err| med", "real spread med"]]
    for f in (s.a, s.b):
        rows.append([f"{f.side.upper()} {f.builtin} vs {f.real}", str(f.n), _p(f.energy.median_abs),
                     _p(f.energy.p90_abs), _p(f.energy.max_abs), _p(f.energy.mean, sign=True),
                     _p(f.item_energy.median_abs), _p(f.item_energy.p90_abs), _p(f.flight_time.median, sign=True),
                     _p(f.flight_time.median_abs), _p(f.real_spread_median_pct)])
    lines += _table(rows)
    for f in (s.a, s.b):
        lines.append(f"  phases of {f.side.upper()} (sums over the {f.n} comparable inputs; share = phase gap / "
                     "real energy):")
        pr = [["phase", "inputs", "real mAh", "built-in mAh", "E err", "|E err| med", "real s", "built-in s",
               "T err", "share of gap"]]
        for p in f.phases:
            pr.append([p.phase, str(p.n), f"{p.real_mah:.1f}", f"{p.builtin_mah:.1f}", _p(p.energy_err_pct, sign=True),
                       _p(p.median_abs_energy_err_pct), f"{p.real_s:.1f}", f"{p.builtin_s:.1f}",
                       _p(p.time_err_pct, sign=True), _p(p.share_of_gap_pct, sign=True)])
        lines += ["  " + x for x in _table(pr)]
    rho = s.diff_spearman
    lines.append(f"  Diff: Spearman rank correlation built-in vs real = "
                 f"{'-' if rho is None else f'{rho:.3f}'} over {len(s.diff_pairs())} inputs")
    for by, what in (("builtin", "built-in pair's"), ("real", "real pair's")):
        b = s.best(by)
        if b is not None:
            lines.append(f"  the {what} best input: #{b['idx']} {b['label']}: built-in Diff {_pct(b['builtin_diff'])}, "
                         f"real Diff {_pct(b['real_diff'])}; rank {b['rank_on_other_pair']} of {b['of']} on the other pair")
    ir = [["#", "input", "A built-in", "A real", "A err", "B built-in", "B real", "B err", "Diff built-in",
           "Diff real"]]
    for r in s.rows:
        cells = [str(r.idx), r.label]
        for sd in (r.a, r.b):
            j = sd.to_json()
            cells += [f"{j['builtin_mah']:.1f}" if j["builtin_mah"] is not None else (j["builtin_status"] or "-"),
                      (f"{j['real_mah_mean']:.1f}" + (f" ± {j['real_mah_std']:.1f}" if j["real_mah_std"] is not None
                                                      else "")) if j["real_mah_mean"] is not None
                      else ",".join(j["real_statuses"]) or "-",
                      _p(j["energy_err_pct"], 1, sign=True)]
        cells += [_pct(r.builtin_diff), _pct(r.real_diff) + (f" ± {_pct(r.real_diff_std)}"
                                                             if r.real_diff_std is not None else "")]
        ir.append(cells)
    lines.append("  inputs (mAh; real: mean ± sd over the repeats):")
    lines += ["  " + x for x in _table(ir)]
    return "\n".join(lines)


def _pct(x: float | None) -> str:
    if x is None:
        return "-"
    if not math.isfinite(x):
        return "inf"
    return f"{x * 100:.2f} %"


# -- the command line ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", type=absolute, help="scenario YAML: its controllers are the built-in pair, its missions and "
                                      "space the inputs (optional with --from-db: the campaign's scenario)")
    p.add_argument("--mission", action="append", metavar="NAME",
                   help="a named mission of the scenario (repeatable; default: every one of them)")
    p.add_argument("--sample", type=int, default=0, metavar="N",
                   help="N inputs drawn from the input space (the first N of a random campaign with --seed)")
    p.add_argument("--seed", type=int, help="seed of --sample (default: the space scenario's search seed)")
    p.add_argument("--space", metavar="FILE", type=absolute, help="draw --sample from this scenario's space and fly them with its "
                                                   "home, budgets and fence (default: --scenario's)")
    p.add_argument("--from-db", metavar="DB", type=absolute, help="also fly the evaluations of a campaign database")
    p.add_argument("--campaign", help="with --from-db: campaign name or id (default: every search campaign)")
    p.add_argument("--real-a", required=True, metavar="SPEC", help="the real counterpart of controller A "
                                                                   "(e.g. arducopter:PATH)")
    p.add_argument("--real-b", required=True, metavar="SPEC", help="the real counterpart of controller B "
                                                                   "(e.g. px4:PATH)")
    p.add_argument("--repeats", type=int, default=DEFAULT_REPEATS,
                   help=f"flights of each input on the real pair (default {DEFAULT_REPEATS}); the built-ins fly once")
    p.add_argument("--workers", type=int, help="paired runs in parallel (default: half the cores)")
    p.add_argument("--db", type=absolute, help="results store (default results/<scenario>-fidelity.db)")
    p.add_argument("--name", help="study name (default <scenario>-fidelity)")
    p.add_argument("--resume", action="store_true", help="continue the study: fly only what is not stored")
    p.add_argument("--instance-base", type=int, default=0,
                   help=f"first SITL instance number (ports); worker w uses base + {INSTANCES_PER_WORKER} w ...")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def collect_inputs(args: argparse.Namespace):
    """(the scenario of the built-in pair, the inputs) the command line asks for; InputError for bad input."""
    from aircraft.cli_args import seed_problem
    from harness.config import load_scenario, load_scenario_text

    if args.sample < 0:
        raise InputError(f"--sample: must be 0 or more, got {args.sample}")
    if args.seed is not None and (why := seed_problem(args.seed)):
        raise InputError(f"--seed: {why}")
    if args.campaign and not args.from_db:
        raise InputError("--campaign: only with --from-db")
    from_db = campaign_inputs(args.from_db, args.campaign) if args.from_db else []
    if args.scenario:
        scenario = load_scenario(args.scenario)
    elif from_db:
        scenario = load_scenario_text(from_db[0].setup, f"{args.from_db}: {from_db[0].label.rsplit(' #', 1)[0]} scenario")
    else:
        raise InputError("--scenario: missing (give a scenario, or --from-db DB)")
    inputs: list[StudyInput] = []
    if args.mission or args.scenario:
        inputs += mission_inputs(scenario, args.mission)
    if args.sample:
        space_sc = load_scenario(args.space) if args.space else scenario
        seed = space_sc.search_seed if args.seed is None else args.seed
        inputs += sample_inputs(space_sc, args.sample, seed)
    elif args.space or args.seed is not None:
        raise InputError(f"{'--space' if args.space else '--seed'}: only with --sample N")
    return scenario, inputs + from_db


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff fidelity`."""
    from aircraft.cli_args import MAX_INSTANCE
    from harness.campaigns.campaign import auto_workers
    from harness.campaigns.store import default_store
    from harness.errors import check_counts

    check_counts(args, {"sample": (0, None), "repeats": (1, None), "workers": (1, None),
                        "instance_base": (0, MAX_INSTANCE)})
    scenario, inputs = collect_inputs(args)
    workers = auto_workers(scenario) if args.workers is None else args.workers
    db = args.db or default_store(scenario.name, "fidelity")
    params = {"missions": args.mission, "sample": args.sample, "seed": args.seed, "space": args.space,
              "from_db": args.from_db, "campaign": args.campaign, "repeats": args.repeats}
    try:
        s = run_study(scenario, inputs, args.real_a, args.real_b, db, name=args.name, repeats=args.repeats,
                      workers=workers, resume=args.resume, instance_base=args.instance_base,
                      progress=lambda m: print(m, file=sys.stderr, flush=True), params=params)
    except KeyboardInterrupt:
        print("cpsdiff fidelity: interrupted; every finished flight is stored (continue with --resume)",
              file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(s.to_json()))
    else:
        print(format_summary(s))
    return exit_status(study_pairs(s), every=False)
