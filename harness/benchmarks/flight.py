"""Bench groups `sitl` and `pair`: how fast the built-in autopilots fly, alone and as a paired evaluation.

* `sitl.<name>.realtime_factor`: simulated flight seconds per wall second of one built-in flying the
  Fig. 3 horizontal mission with nobody pacing it, measured from mission start to disarm (start-up
  excluded), through the real process and real MAVLink; `sitl.<name>.realtime_factor_cpu` the same
  flight's simulated seconds per CPU second of the SITL process (every thread, from /proc), which
  a shared machine's load disturbs much less than the wall figure; `..._python` the same flights
  with the C modules off (CPSDIFF_PURE_PYTHON=1, aircraft/native.py: the Python code they replace,
  the same results), flown alternately with the default, best of ROUNDS each;
  `sitl.<name>.cpu_us_per_step` the same CPU per 400 Hz step (to set against the `loop` group's parts);
* `pair.horizontal_wall_s`: wall time of one paired evaluation of the same mission (both processes
  started, flown, stopped), and its ratio to the paper's 2-3 minutes per iteration (150 s);
* `pair.smoke_wall_s` / `pair.smoke_wall_s_fresh`: the smoke pair (32-41 s simulated) through a warm
  pool and with fresh processes, best of ROUNDS, alternating;
* `fixed.<name>.launch_to_armed_s`, `fixed.<name>.disarm_to_end_s`, `fixed.<name>.per_run_s` (their
  sum) with a `_fresh` twin: the part of one built-in run that is not flight, warm against fresh;
* `campaign.paper_ar.workers<W>.evaluations_per_min` (warm pool, the default) next to `..._fresh`,
  and for 2 workers `..._python` (warm, CPSDIFF_PURE_PYTHON=1: the C modules off).
"""
from __future__ import annotations

import os
import tempfile
import time
from typing import Iterator

PAPER_ITERATION_S = 150.0
ROUNDS = 3


def _scenario():
    from harness.config import load_scenario

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return load_scenario(os.path.join(root, "scenarios", "fig3.yaml"))


def _fly_builtin(name: str, sc, pool, pure_python: bool) -> tuple[float, float, float]:
    """(simulated s, wall s, SITL CPU s) of one built-in flying Fig. 3 horizontal, mission start to disarm."""
    from aircraft import native
    from harness.benchmarks.measure import process_cpu_s as cpu_s
    from harness.station.gcs import GroundStation
    from harness.flying.launch import launch, parse_spec
    from harness.station.link import Link

    mission = sc.mission("horizontal")
    with tempfile.TemporaryDirectory() as tmp:
        link = Link()
        with native.python_only(pure_python):                      # the SITL process reads it at start
            proc = launch(parse_spec(f"builtin:{name}"), pool.take(), link.address[1], 0, sc.home, None, tmp)
        try:
            gcs = GroundStation(link, sc.energy)
            gcs.connect()
            gcs.request_streams()
            gcs.wait_ready()
            gcs.upload(mission.items, sc.home)
            pid = proc.procs[0].pid
            t0, c0 = time.perf_counter(), cpu_s(pid)
            gcs.start_mission()
            sim0 = gcs.view.sim_s
            gcs.watch()
            wall = time.perf_counter() - t0
            cpu = cpu_s(pid) - c0
            sim = gcs.view.sim_s - sim0
        finally:
            proc.stop()
            link.close()
    return sim, wall, cpu


def sitl() -> Iterator:
    """Real-time factor of each built-in on the horizontal mission, with the C modules and without."""
    from sitl.process import SitlOptions
    from harness.benchmarks.registry import Figure
    from harness.flying.launch import InstancePool

    sc = _scenario()
    pool = InstancePool(start=450, count=40)
    for name in ("arducopter", "px4"):
        best: dict[bool, tuple[float, float, float]] = {}
        for _ in range(ROUNDS - 1):
            for pure in (False, True):
                sim, wall, cpu = _fly_builtin(name, sc, pool, pure)
                b = best.get(pure)
                best[pure] = (sim, min(wall, b[1]) if b else wall, min(cpu, b[2]) if b else cpu)
        for pure, suffix in ((False, ""), (True, "_python")):
            sim, wall, cpu = best[pure]
            yield Figure(f"sitl.{name}.realtime_factor{suffix}", sim / wall, "x")
            yield Figure(f"sitl.{name}.realtime_factor_cpu{suffix}", sim / cpu, "x")
            yield Figure(f"sitl.{name}.cpu_us_per_step{suffix}", cpu / (sim * SitlOptions.rate_hz) * 1e6, "us/step")
        yield Figure(f"sitl.{name}.flight_sim_s", best[False][0], "s")


def pair() -> Iterator:
    """Wall time of one paired evaluation of the horizontal mission."""
    from harness.benchmarks.registry import Figure
    from harness.flying.launch import parse_spec
    from harness.model import Input
    from harness.flying.run import RunOptions, fly_pair

    sc = _scenario()
    mission = sc.mission("horizontal")
    opts = RunOptions(budgets=sc.budgets.to_watchdog(mission, sc.home), energy=sc.energy,
                      fence=sc.fence.to_watchdog())
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ev, _, _ = fly_pair(Input(mission), sc.home, parse_spec(sc.controllers.a), parse_spec(sc.controllers.b),
                            opts, tmp)
        wall = time.perf_counter() - t0
    if ev.diff is None:
        raise RuntimeError(f"paired evaluation failed: {ev.a.status.value} / {ev.b.status.value}")
    yield Figure("pair.horizontal_wall_s", wall, "s")
    yield Figure("pair.speedup_vs_paper_iteration", PAPER_ITERATION_S / wall, "x")
    yield from _smoke_pair(Figure)
    yield from _fixed_cost(Figure)


def _smoke_opts():
    from harness.config import load_scenario
    from harness.flying.run import RunOptions

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sc = load_scenario(os.path.join(root, "scenarios", "smoke.yaml"))
    mission = sc.mission("smoke")
    return sc, mission, RunOptions(budgets=sc.budgets.to_watchdog(mission, sc.home), energy=sc.energy,
                                   fence=sc.fence.to_watchdog(), seed=sc.seed, native_logs=False)


def _smoke_pair(Figure) -> Iterator:
    """The smoke pair's wall time through a warm pool and fresh, alternating, best of ROUNDS."""
    from harness.flying.launch import InstancePool, parse_spec
    from harness.model import Input
    from harness.flying.run import fly_pair
    from harness.flying.warm import WarmPool

    sc, mission, opts = _smoke_opts()
    pool = InstancePool(start=450, count=40)
    walls: dict[str, list[float]] = {"warm": [], "fresh": []}
    with WarmPool() as warm, tempfile.TemporaryDirectory() as tmp:
        fly_pair(Input(mission), sc.home, parse_spec(sc.controllers.a), parse_spec(sc.controllers.b), opts,
                 os.path.join(tmp, "start"), pool=pool, warm=warm)          # the server's own start-up
        for i in range(ROUNDS):
            for kind in walls:
                t0 = time.perf_counter()
                ev, _, _ = fly_pair(Input(mission), sc.home, parse_spec(sc.controllers.a),
                                    parse_spec(sc.controllers.b), opts, os.path.join(tmp, f"{kind}{i}"), pool=pool,
                                    warm=warm if kind == "warm" else None)
                walls[kind].append(time.perf_counter() - t0)
                if ev.diff is None:
                    raise RuntimeError(f"smoke pair failed: {ev.a.status.value} / {ev.b.status.value}")
    yield Figure("pair.smoke_wall_s", min(walls["warm"]), "s")
    yield Figure("pair.smoke_wall_s_fresh", min(walls["fresh"]), "s")


def smoke_fixed_cost(spec_text: str, log_dir: str, instance: int, warm=None) -> tuple[float, float]:
    """(launch -> armed, disarm -> every process ended) in wall s, flying smoke.yaml once (`warm`: a WarmPool)."""
    from harness.flying.launch import parse_spec
    from harness.flying.run import fly_one
    from harness.model import Input, Status

    sc, mission, opts = _smoke_opts()
    marks: dict[str, float] = {}
    armed = [False]

    def listener(m) -> None:
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and m.type not in (6, 18):
            now = bool(m.base_mode & 128)
            if now and "armed" not in marks:
                marks["armed"] = time.perf_counter()
            if armed[0] and not now and "disarmed" not in marks:
                marks["disarmed"] = time.perf_counter()
            armed[0] = now
    t0 = time.perf_counter()
    flight = fly_one(parse_spec(spec_text), Input(mission), sc.home, opts, log_dir, instance, listener=listener,
                     warm=warm)
    t_end = time.perf_counter()
    if flight.result.status is not Status.OK or "armed" not in marks or "disarmed" not in marks:
        raise RuntimeError(f"{spec_text}: the smoke flight ended {flight.result.status.value}: {flight.result.reason}")
    return marks["armed"] - t0, t_end - marks["disarmed"]


def _fixed_cost(Figure) -> Iterator:
    """Per built-in: launch -> armed and disarm -> every process ended, warm and fresh, best of ROUNDS."""
    from harness.flying.launch import InstancePool
    from harness.flying.warm import WarmPool

    pool = InstancePool(start=450, count=40)

    def one(name: str, warm, log_dir: str) -> tuple[float, float]:
        return smoke_fixed_cost(f"builtin:{name}", log_dir, pool.take(), warm)

    with WarmPool() as warm, tempfile.TemporaryDirectory() as tmp:
        one("arducopter", warm, os.path.join(tmp, "start"))
        for name in ("arducopter", "px4"):
            got: dict[str, list[tuple[float, float]]] = {"": [], "_fresh": []}
            for i in range(ROUNDS):
                for kind in got:
                    got[kind].append(one(name, None if kind else warm, os.path.join(tmp, f"{name}{kind}{i}")))
            for kind, runs in got.items():
                start, end = min(r[0] for r in runs), min(r[1] for r in runs)
                yield Figure(f"fixed.{name}.launch_to_armed_s{kind}", start, "s")
                yield Figure(f"fixed.{name}.disarm_to_end_s{kind}", end, "s")
                yield Figure(f"fixed.{name}.per_run_s{kind}", start + end, "s")


def campaign() -> Iterator:
    """Evaluations per minute of a short AR campaign on the paper scenario (one worker, then the default):
    through the warm pool, with fresh processes, and (2 workers) with the C modules off."""
    from aircraft import native
    from harness.benchmarks.measure import require_flown
    from harness.benchmarks.registry import Figure
    from harness.campaigns.campaign import run_campaign
    from harness.config import load_scenario

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sc = load_scenario(os.path.join(root, "scenarios", "paper.yaml"))
    iterations = int(os.environ.get("CPSDIFF_BENCH_CAMPAIGN_ITER", "8"))
    for workers in (1, 2):
        kinds = ((True, "", False), (False, "_fresh", False)) + (((True, "_python", True),) if workers == 2 else ())
        for warm, kind, pure in kinds:
            # the workers and their processes inherit the switch
            with native.python_only(pure), tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                summary = run_campaign(sc, "ar", iterations, 1, os.path.join(tmp, "bench.db"), workers=workers,
                                       instance_base=150, progress=lambda p: None, warm=warm)
                wall = time.perf_counter() - t0
            require_flown(summary, "campaign bench")
            per_min = summary.evaluations / wall * 60.0
            yield Figure(f"campaign.paper_ar.workers{workers}.evaluations_per_min{kind}", per_min, "eval/min")
            yield Figure(f"campaign.paper_ar.workers{workers}.minutes_per_100{kind}", 100.0 / per_min, "min")
