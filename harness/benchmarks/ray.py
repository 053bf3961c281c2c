"""Bench group `ray`: evaluations per minute, local executor against Ray on this machine, and Ray's cost.

* `ray.<local|ray>.workers<W>.evaluations_per_min`: a short random campaign on paper.yaml
  (CPSDIFF_BENCH_RAY_ITER evaluations, default 6) at W = 1 and 2 paired runs in parallel, through
  LocalExecutor and through RayExecutor on a local Ray instance (`ray.init(num_cpus=2)`, one CPU
  per task so that both executors put two paired runs = four autopilots on the two cores);
  `...scaling_1_to_2`: the rate at 2 over the rate at 1;
* `ray.init_s`: starting the local Ray instance (paid once per campaign process, not per task);
* `ray.task_round_trip_ms`: one trivial task submitted and its result fetched (mean of 100, warm);
  `ray.task_round_trip_650kB_ms`: the same returning 650 kB (a paired run's logs, as shipped back);
* `ray.executor_setup_s`: RayExecutor set-up and close on a running instance (the code check and the
  orphan sweep on every node: per campaign);
* `ray.<local|ray>.workers1.non_flight_s_per_evaluation`: (campaign wall - the evaluations' own
  fly_pair wall) / evaluations at one worker: everything an executor adds per evaluation (start-up,
  scheduling, transfer, the store), the clean per-evaluation figure;
* `ray.overhead_per_evaluation_s.workers<W>`: (Ray campaign wall - local campaign wall) / evaluations,
  executor set-up and tear-down included on both sides. It can come out negative: LocalExecutor
  spawns (and imports into) a fresh process pool per campaign, while Ray's workers are warm.

Without ray installed the local figures are still measured and the Ray ones are skipped (one line
on stderr).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from typing import Iterator

BASE = 100            # SITL instances: local 100..179, ray 100..139


def _campaign(sc, workers: int, n: int, kind: str) -> tuple[float, float]:
    """(campaign wall, sum of the evaluations' own paired-run wall) of a short random campaign."""
    from harness.campaigns.campaign import run_campaign
    from harness.campaigns.store import Store

    with tempfile.TemporaryDirectory() as tmp:
        kw = {}
        if kind == "ray":
            kw = {"executor_kind": "ray", "ray_options": {"cpus_per_task": 1, "instances": 40}}
        t0 = time.perf_counter()
        s = run_campaign(sc, "random", n, 1, os.path.join(tmp, "bench.db"), workers=workers, instance_base=BASE,
                         progress=lambda p: None, warn=lambda m: None, **kw)
        wall = time.perf_counter() - t0
        with Store(s.db) as st:
            flying = sum(se.wall_s for se in st.iter_evaluations(s.campaign_id))
    if s.evaluations != n or s.status_counts.get("pair", {}).get("ok", 0) != n:
        raise RuntimeError(f"bench campaign ({kind}, {workers} workers) did not fly: {s.status_counts}")
    return wall, flying


def _trivial() -> int:
    return 1


def _payload(n: int) -> bytes:
    return os.urandom(n)


def ray() -> Iterator:
    """Local executor vs Ray at 1 and 2 workers (back to back at each count), Ray's start-up and round trip."""
    from harness.benchmarks.registry import Figure
    from harness.config import load_scenario

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sc = load_scenario(os.path.join(root, "scenarios", "paper.yaml"))
    n = int(os.environ.get("CPSDIFF_BENCH_RAY_ITER", "6"))
    try:
        import ray as _ray
    except ImportError:
        _ray = None
        print("bench ray: ray is not installed (pip install '.[ray]'); Ray figures skipped", file=sys.stderr)
    owned = _ray is not None and not _ray.is_initialized()
    if owned:
        t0 = time.perf_counter()
        _ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
        yield Figure("ray.init_s", time.perf_counter() - t0, "s")
    try:
        if _ray is not None:
            trivial = _ray.remote(_trivial).options(num_cpus=1)
            _ray.get([trivial.remote() for _ in range(4)])            # warm the workers
            t0 = time.perf_counter()
            for _ in range(100):
                _ray.get(trivial.remote())
            yield Figure("ray.task_round_trip_ms", (time.perf_counter() - t0) / 100 * 1e3, "ms")
            payload = _ray.remote(_payload).options(num_cpus=1)
            _ray.get(payload.remote(650_000))
            t0 = time.perf_counter()
            for _ in range(20):
                _ray.get(payload.remote(650_000))
            yield Figure("ray.task_round_trip_650kB_ms", (time.perf_counter() - t0) / 20 * 1e3, "ms")

            from harness.flying.executor import FlightSetup
            from harness.flying.executor_ray import RayExecutor

            t0 = time.perf_counter()
            RayExecutor(None, 2, FlightSetup.from_scenario(sc), cpus_per_task=1, instance_base=BASE,
                        instances=40).close()
            yield Figure("ray.executor_setup_s", time.perf_counter() - t0, "s")
        local, remote = {}, {}
        for w in (1, 2):                  # back to back, so a change in the machine's load hits both alike
            for kind, out in (("local", local), ("ray", remote)):
                if kind == "ray" and _ray is None:
                    continue
                wall, flying = _campaign(sc, w, n, kind)
                out[w] = wall
                yield Figure(f"ray.{kind}.workers{w}.evaluations_per_min", 60.0 * n / wall, "eval/min")
                if w == 1:                # one at a time: what the campaign spends beside the flights
                    yield Figure(f"ray.{kind}.workers1.non_flight_s_per_evaluation", (wall - flying) / n, "s")
            if w in remote:
                yield Figure(f"ray.overhead_per_evaluation_s.workers{w}", (remote[w] - local[w]) / n, "s")
        yield Figure("ray.local.scaling_1_to_2", local[1] / local[2], "x")
        if remote:
            yield Figure("ray.ray.scaling_1_to_2", remote[1] / remote[2], "x")
    finally:
        if owned:
            _ray.shutdown()
