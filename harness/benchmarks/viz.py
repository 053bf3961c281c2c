"""Bench group `viz`: what the Rerun sink costs (registered in harness/benchmarks/registry.py as "harness.benchmarks.viz:viz").

Figures:
* `viz.sink_us_per_msg`: CPU time of the sink per MAVLink message, from a synthetic two-vehicle
  telemetry stream with the rates the harness asks for (SERVO_OUTPUT_RAW 50 Hz, ATTITUDE and
  GLOBAL_POSITION_INT 10 Hz, HEARTBEAT 1 Hz, ...) written to an .rrd (`--viz save`);
* `viz.sink_ms_per_sim_min`: the same per minute of simulated flight of one vehicle;
* `viz.process_us_per_msg`: CPU time of the whole process per message, Rerun's own encoder and
  file-writer threads included (opening and closing the recording too);
* `viz.rrd_kb_per_sim_min`: size of the recording per minute of flight of both vehicles;
* `viz.fly_wall_s` / `viz.fly_wall_s_save` / `viz.save_slowdown_pct`: wall time of the paired run
  (`wall_s` of `--json`; `viz.fly_command_s*` and `viz.save_command_slowdown_pct`: of the whole command,
  including starting Python and importing Rerun) of
  `cpsdiff fly --scenario scenarios/smoke.yaml` without and with `--viz save` (best of
  CPSDIFF_VIZ_BENCH_REPEATS runs each, default 2, alternating), and the slowdown in %. Wall times
  move with whatever else the machine runs, so also `viz.fly_cpu_s*` / `viz.save_cpu_overhead_pct`:
  CPU seconds of the command and all its processes (SITLs included), which do not. Skipped (with a
  note on stderr) if a plain flight fails, e.g. while the built-in flight stacks are missing.
"""
from __future__ import annotations

import math
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from aircraft.geo import Home, geodetic_from_ned
from harness.benchmarks.registry import Figure

REPO = Path(__file__).resolve().parents[2]


def synthetic_flight(home: Home, duration_s: float = 60.0, autopilot: int = 3, north_m: float = 30.0,
                     alt_m: float = 10.0, seed: int = 0, t0_s: float = 5.0) -> list:
    """Telemetry of one vehicle flying take off / north / land, as pymavlink messages in time order.

    Rates as the harness requests them: SERVO_OUTPUT_RAW 50 Hz; ATTITUDE, GLOBAL_POSITION_INT 10 Hz;
    HEARTBEAT, SYS_STATUS-like filler (VFR_HUD) 1 Hz / 4 Hz; MISSION_CURRENT on each change and 1 Hz.
    Messages are packed (header source 1/1) so they look like a decoded stream.
    """
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out: list = []
    home_off = 1 if autopilot == 3 else 0

    def add(msg) -> None:
        msg.pack(mav)
        out.append(msg)

    steps = int(duration_s * 50)
    for k in range(steps + 1):
        t = t0_s + k / 50.0
        f = k / steps                                  # phase of the flight 0..1
        climb, cruise = 0.15, 0.75
        if f < climb:
            n, z, item = 0.0, alt_m * f / climb, 0
        elif f < cruise:
            n, z, item = north_m * (f - climb) / (cruise - climb), alt_m, 1
        else:
            n, z, item = north_m, alt_m * (1 - (f - cruise) / (1 - cruise)), 2
        wobble = 15 * math.sin(0.7 * t + seed)
        base = 1500 + (60 if item == 1 else 0)
        pwm = [int(base + wobble + 10 * j) for j in range(4)]
        add(mavlink.MAVLink_servo_output_raw_message(round(t * 1e6) & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0))
        if k % 5 == 0:
            ms = round(t * 1e3)
            add(mavlink.MAVLink_attitude_message(ms, 0.02 * math.sin(t), 0.1 if item == 1 else 0.0, 0.0, 0, 0, 0))
            lat, lon, _ = geodetic_from_ned(home, n, 0.0, -z)
            add(mavlink.MAVLink_global_position_int_message(ms, int(lat * 1e7), int(lon * 1e7),
                                                            int((home.alt_m + z) * 1e3), int(z * 1e3), 300 if item == 1 else 0,
                                                            0, 0, 0))
        if k % 12 == 0:
            add(mavlink.MAVLink_vfr_hud_message(0, 3.0, 0, 50, z, 0))
        if k % 50 == 0:
            add(mavlink.MAVLink_heartbeat_message(2, autopilot, 128 | 1, 3, 4, 3))
            add(mavlink.MAVLink_mission_current_message(item + home_off, 3 + home_off))
    return out


def _feed_pair(viz, msgs_a: list, msgs_b: list) -> float:
    """Feed both listeners from two threads (like the two ground stations); CPU seconds spent."""
    la, lb = viz.listeners()
    cpu = [0.0, 0.0]

    def run(i, f, msgs):
        c0 = time.thread_time()
        for m in msgs:
            f(m)
        cpu[i] = time.thread_time() - c0
    ts = [threading.Thread(target=run, args=(0, la, msgs_a)), threading.Thread(target=run, args=(1, lb, msgs_b))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    return cpu[0] + cpu[1]


def sink_figures(duration_s: float = 120.0) -> Iterator[Figure]:
    """Sink cost on a synthetic stream written to an .rrd."""
    from harness.config import load_scenario
    from harness.flying.fly import resolve_input
    from harness.viz import open_viz

    scenario = load_scenario(REPO / "scenarios" / "smoke.yaml")

    class _Args:
        mission = None
        mission_file = None
        wind = None
        gust = None
    inp, _ = resolve_input(_Args(), scenario)
    msgs_a = synthetic_flight(scenario.home, duration_s, autopilot=3, seed=0)
    msgs_b = synthetic_flight(scenario.home, duration_s * 1.05, autopilot=12, seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.rrd")
        p0 = time.process_time()
        viz = open_viz(["save", path], scenario, inp, "builtin:arducopter", "builtin:px4")
        cpu = _feed_pair(viz, msgs_a, msgs_b)
        viz.close()
        process = time.process_time() - p0
        size = os.path.getsize(path)
    n = len(msgs_a) + len(msgs_b)
    sim_min = (duration_s + duration_s * 1.05) / 60.0
    yield Figure("viz.sink_us_per_msg", 1e6 * cpu / n, "us")
    yield Figure("viz.sink_ms_per_sim_min", 1e3 * cpu / sim_min, "ms")
    yield Figure("viz.process_us_per_msg", 1e6 * process / n, "us")
    yield Figure("viz.rrd_kb_per_sim_min", size / 1024 / (sim_min / 2), "kB")


def _fly(args: list[str]) -> tuple[float, float, float] | None:
    """(wall time of the paired run as `fly --json` reports it, wall time of the whole command,
    CPU seconds of the command and every process it started: harness, SITLs, Rerun's threads)."""
    exe = Path(sys.executable).with_name("cpsdiff")
    cmd = [str(exe) if exe.exists() else sys.executable, *([] if exe.exists() else ["-m", "harness.cli"]), "fly",
           "--scenario", str(REPO / "scenarios" / "smoke.yaml"), "--json", *args]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
    if p.returncode != 0:
        tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or ["(no output)"]
        print(f"viz bench: cpsdiff fly failed ({p.returncode}): {tail[0]}", file=sys.stderr)
        return None
    import json
    return float(json.loads(p.stdout)["wall_s"]), wall, cpu


def fly_figures(repeats: int | None = None) -> Iterator[Figure]:
    """End-to-end slowdown of --viz save on the smoke mission (best of `repeats` each, alternating)."""
    repeats = repeats or int(os.environ.get("CPSDIFF_VIZ_BENCH_REPEATS", "2"))
    plain: list[tuple[float, float, float]] = []
    saved: list[tuple[float, float, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            w = _fly(["--out", os.path.join(tmp, f"plain{i}")])
            if w is None:
                print("viz bench: end-to-end figures skipped", file=sys.stderr)
                return
            plain.append(w)
            w = _fly(["--out", os.path.join(tmp, f"viz{i}"), "--viz", "save", os.path.join(tmp, f"viz{i}.rrd")])
            if w is None:
                return
            saved.append(w)
    a, b = min(r[0] for r in plain), min(r[0] for r in saved)
    ca, cb = min(r[1] for r in plain), min(r[1] for r in saved)
    yield Figure("viz.fly_wall_s", a, "s")
    yield Figure("viz.fly_wall_s_save", b, "s")
    yield Figure("viz.save_slowdown_pct", 100.0 * (b - a) / a, "%")
    yield Figure("viz.fly_command_s", ca, "s")
    yield Figure("viz.fly_command_s_save", cb, "s")
    yield Figure("viz.save_command_slowdown_pct", 100.0 * (cb - ca) / ca, "%")
    pa, pb = min(r[2] for r in plain), min(r[2] for r in saved)
    yield Figure("viz.fly_cpu_s", pa, "s")
    yield Figure("viz.fly_cpu_s_save", pb, "s")
    yield Figure("viz.save_cpu_overhead_pct", 100.0 * (pb - pa) / pa, "%")


def viz() -> Iterator[Figure]:
    """The `viz` bench group."""
    yield from sink_figures()
    yield from fly_figures()
