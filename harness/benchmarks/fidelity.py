"""Bench group `fidelity`: how close the built-ins are to the real autopilots, and what promotion buys.

Runs where the real binaries are (harness.flying.launch.real_autopilot: the shared builds or
CPSDIFF_ARDUCOPTER / CPSDIFF_PX4; without them the group prints nothing). The budget is modest
(about a quarter of an hour on a 2-core machine):

* `fidelity.{a,b}.*_energy_err_pct`, `fidelity.{a,b}.median_flight_time_err_pct`, `fidelity.diff_spearman`:
  a fidelity study (harness/campaigns/fidelity.py) of FIDELITY_INPUTS paper-space inputs (`--sample`, seed 1),
  one real flight each: the medians and the rank correlation of `cpsdiff fidelity`, on few inputs
  (`cpsdiff fidelity --sample 30` for the real figure);
* the same budget of REAL_EVALUATIONS real paired flights spent two ways, on the paper's space:
  (a) `fidelity.real_campaign.*`: a random campaign on the real pair alone, REAL_EVALUATIONS
  evaluations; its best finding's real Diff is the search's own (one flight, picked by the maximum:
  if anything flattering to it);
  (b) `fidelity.promoted.*`: a random campaign of BUILTIN_EVALUATIONS evaluations on the built-in
  pair, then its top PROMOTE_TOP findings promoted PROMOTE_REPEATS times each to the real pair
  (PROMOTE_TOP x PROMOTE_REPEATS = REAL_EVALUATIONS); its best finding's real Diff is the best mean
  over a finding's real flights. Wall time includes the built-in campaign.
  For each: `best_real_diff` (%), `wall_min`, `best_real_diff_per_min` (% per wall minute) and
  `best_real_diff_at_common_min`: the best real Diff each had reached when the quicker of the two
  finished (from the flights' stored times), the same-wall-time comparison.
"""
from __future__ import annotations

import math
import os
import tempfile
import time
from datetime import datetime
from typing import Iterator

FIDELITY_INPUTS = 3
REAL_EVALUATIONS = 4
BUILTIN_EVALUATIONS = 20
PROMOTE_TOP, PROMOTE_REPEATS = 2, 2
WORKERS = 2
INSTANCE_BASE = 170         # real ArduCopter takes instance numbers up to 255; 2 workers x 10 from here
SEED = 2


def _scenario(name: str):
    from harness.config import load_scenario

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return load_scenario(os.path.join(root, "scenarios", name))


def _t(text: str) -> float:
    return datetime.fromisoformat(text).timestamp()


def best_by(events: list[tuple[float, float]], t: float) -> float | None:
    """The largest value among (time, value) events at or before time t (None before the first)."""
    vals = [v for at, v in events if at <= t]
    return max(vals) if vals else None


def _campaign_events(db: str) -> list[tuple[float, float]]:
    """(stored time, Diff) of every evaluation with a finite Diff of the store's first campaign."""
    from harness.campaigns.store import Store

    with Store(db) as store:
        return [(_t(se.created), se.diff) for se in store.evaluations(1) if se.diff is not None and math.isfinite(se.diff)]


def _promoted_events(db: str, a: str, b: str) -> list[tuple[float, float]]:
    """(time, a finding's mean real Diff over its flights stored so far) after each promoted flight."""
    from harness.campaigns.store import Store

    with Store(db) as store:
        flights = [sp for sp in store.promotions(1) if (sp.spec_a, sp.spec_b) == (a, b)]
    flights.sort(key=lambda sp: sp.created)
    seen: dict[int, list[float]] = {}
    out = []
    for sp in flights:
        if sp.diff is None or not math.isfinite(sp.diff):
            continue
        seen.setdefault(sp.idx, []).append(sp.diff)
        out.append((_t(sp.created), sum(seen[sp.idx]) / len(seen[sp.idx])))
    return out


def fidelity() -> Iterator:
    """The fidelity medians and correlation, and real Diff per wall minute: real campaign vs promotion."""
    from harness.benchmarks.registry import Figure
    from harness.campaigns.campaign import run_campaign
    from harness.config import absolute_spec
    from harness.flying.executor import FlightSetup, LocalExecutor
    from harness.campaigns.fidelity import INSTANCES_PER_WORKER, run_study, sample_inputs
    from harness.flying.launch import parse_spec, real_autopilot
    from harness.campaigns.promote import promote_campaign

    ac, px4 = real_autopilot("arducopter"), real_autopilot("px4")
    if not (ac and px4):
        return
    real_a, real_b = absolute_spec(f"arducopter:{ac}"), absolute_spec(f"px4:{px4}")
    paper = _scenario("paper.yaml")
    with tempfile.TemporaryDirectory(prefix="cpsdiff-bench-fidelity-") as tmp:
        t0 = time.monotonic()
        s = run_study(paper, sample_inputs(paper, FIDELITY_INPUTS, 1), real_a, real_b, os.path.join(tmp, "f.db"),
                      repeats=1, workers=WORKERS, instance_base=INSTANCE_BASE)
        study_min = (time.monotonic() - t0) / 60.0
        for side, f in (("a", s.a), ("b", s.b)):
            j = f.to_json()
            for k in ("median_abs_energy_err_pct", "p90_abs_energy_err_pct", "max_abs_energy_err_pct",
                      "mean_energy_err_pct", "median_flight_time_err_pct"):
                if j[k] is not None:
                    yield Figure(f"fidelity.{side}.{k.removesuffix('_pct')}", j[k], "%")
            yield Figure(f"fidelity.{side}.n", f.n, "inputs")
        if s.diff_spearman is not None:
            yield Figure("fidelity.diff_spearman", s.diff_spearman, "rho")
        yield Figure("fidelity.study_wall_min", study_min, "min")

        # (a) the real pair alone, REAL_EVALUATIONS evaluations
        real_sc = _scenario("paper-real.yaml")
        setup = FlightSetup(real_sc.home, parse_spec(real_a), parse_spec(real_b), real_sc.budgets, real_sc.energy,
                            real_sc.fence, real_sc.seed)
        db_a = os.path.join(tmp, "real.db")
        t0 = time.monotonic()
        start_a = time.time()
        run_campaign(real_sc, "random", REAL_EVALUATIONS, SEED, db_a, workers=WORKERS,
                     executor=LocalExecutor(WORKERS, setup, instance_base=INSTANCE_BASE,
                                            per_worker=INSTANCES_PER_WORKER))
        wall_a = (time.monotonic() - t0) / 60.0
        events_a = _campaign_events(db_a)

        # (b) the built-ins, then their best findings on the real pair
        db_b = os.path.join(tmp, "promoted.db")
        t0 = time.monotonic()
        start_b = time.time()
        run_campaign(paper, "random", BUILTIN_EVALUATIONS, SEED, db_b, workers=WORKERS,
                     executor=LocalExecutor(WORKERS, FlightSetup.from_scenario(paper), instance_base=INSTANCE_BASE,
                                            per_worker=INSTANCES_PER_WORKER))
        promote_campaign(db_b, 1, real_a, real_b, PROMOTE_TOP, PROMOTE_REPEATS, workers=WORKERS,
                         instance_base=INSTANCE_BASE)
        wall_b = (time.monotonic() - t0) / 60.0
        events_b = _promoted_events(db_b, real_a, real_b)

    common = min(wall_a, wall_b) * 60.0
    for name, events, wall, start in (("real_campaign", events_a, wall_a, start_a),
                                      ("promoted", events_b, wall_b, start_b)):
        best = best_by(events, math.inf)
        if best is None:
            continue
        yield Figure(f"fidelity.{name}.best_real_diff", 100.0 * best, "%")
        yield Figure(f"fidelity.{name}.wall_min", wall, "min")
        yield Figure(f"fidelity.{name}.best_real_diff_per_min", 100.0 * best / wall, "% per min")
        at = best_by(events, start + common + 1.0)          # stored times have whole seconds
        yield Figure(f"fidelity.{name}.best_real_diff_at_common_min", 100.0 * (at or 0.0), "%")
    yield Figure("fidelity.common_min", common / 60.0, "min")
