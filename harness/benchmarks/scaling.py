"""Bench group `scaling`: does a campaign's own cost grow linearly with its evaluations?

Everything but the flights: the search's proposals (AR's distance computations, TPE's and CMA-ES's
model fits), the store's writes, the campaign's accounting. Flights are replaced by a synthetic,
deterministic objective (a smooth function of the mission's shape) through a SerialExecutor, so the
figure is the harness's own cost. One campaign of the largest N per algorithm; for each N in SIZES:

* ``scaling.<alg>.at<N>.ms_per_evaluation``: the marginal cost, wall milliseconds per evaluation over
  the WINDOW evaluations ending at the N-th (what the N-th evaluation costs, proposal to stored row);
* ``scaling.<alg>.total_s``: the whole campaign of the largest N;
* ``scaling.<alg>.growth``: marginal cost at the largest N over that at the smallest (1.0: the total
  grows linearly; AR's nearest-neighbour distance and TPE's model fit look at every earlier
  evaluation, so theirs grow, and the figure says by how much).

A real paired evaluation takes seconds, so a few ms per evaluation is noise next to it; AR's
proposal (about 0.2 s, most of it the k x k partial decodes, not the distances) is not. The
surrogate's model is fitted from running sums (O(F^3) per proposal however long the campaign), so its
cost per evaluation stays flat after its first `init` random ones.
CPSDIFF_BENCH_SCALING_MAX caps N (default 1000; AR's campaign of 1000 takes a few minutes).
"""
from __future__ import annotations

import math
import os
import tempfile
import time
from typing import Iterator

SIZES = (10, 100, 1000)
WINDOW = 10
ALGORITHMS = ("random", "hcrr", "ar", "tpe", "cmaes", "surrogate")


def _objective(inp) -> tuple[float, float]:
    """Two made-up energies from a mission's shape (deterministic, smooth, different per controller)."""
    items = inp.mission.items
    path = sum(math.hypot(b.lat_deg - a.lat_deg, b.lon_deg - a.lon_deg) for a, b in zip(items, items[1:])) * 1e5
    climb = sum(abs(b.alt_m - a.alt_m) for a, b in zip(items, items[1:]))
    hold = sum(getattr(it, "param1", 0.0) for it in items)
    return 200.0 + 3.0 * path + 5.0 * climb, 180.0 + 3.4 * path + 4.0 * climb + 2.0 * math.sin(hold)


def scaling() -> Iterator:
    """ms per evaluation at 10, 100, 1000 evaluations, per algorithm, with flights replaced by a formula."""
    from harness.benchmarks.registry import Figure
    from harness.campaigns.campaign import run_campaign
    from harness.config import load_scenario
    from harness.flying.executor import SerialExecutor
    from harness.model import Evaluation, RunResult, Status

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sc = load_scenario(os.path.join(root, "scenarios", "paper.yaml"))
    top = int(os.environ.get("CPSDIFF_BENCH_SCALING_MAX", str(SIZES[-1])))
    sizes = [n for n in SIZES if n <= top]

    def evaluate(job) -> Evaluation:
        ea, eb = _objective(job.input)
        return Evaluation(job.input, RunResult(Status.OK, consumed_mah=ea, controller="formula:a"),
                          RunResult(Status.OK, consumed_mah=eb, controller="formula:b"))

    for alg in ALGORITHMS:
        marks: list[float] = []
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_campaign(sc, alg, sizes[-1], 1, os.path.join(tmp, "scaling.db"), executor=SerialExecutor(evaluate),
                         warn=lambda m: None, progress=lambda p: marks.append(time.perf_counter()))
            total = time.perf_counter() - t0
        stamps = [t0, *marks]                # stamps[i]: when the i-th evaluation was accounted
        per = {}
        for n in sizes:
            lo = max(0, n - WINDOW)
            per[n] = (stamps[n] - stamps[lo]) / (n - lo) * 1e3
            yield Figure(f"scaling.{alg}.at{n}.ms_per_evaluation", per[n], "ms")
        yield Figure(f"scaling.{alg}.total_s", total, "s")
        if len(per) > 1:
            yield Figure(f"scaling.{alg}.growth", per[sizes[-1]] / per[sizes[0]], "x")
