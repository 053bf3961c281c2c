"""Paired runs through real SITL processes and real MAVLink: energy, faults, lossy links, no orphans."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from harness.config import load_scenario
from harness.flying.launch import InstancePool, parse_spec
from harness.model import Input, Mission, MissionItem, Status
from harness.flying.run import RunOptions, fly_one, fly_pair
from harness.station.telemetry import load_trace
from tests.support import LossyRelay, sitl_processes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIG3 = load_scenario(os.path.join(ROOT, "scenarios", "fig3.yaml"))
SMOKE = load_scenario(os.path.join(ROOT, "scenarios", "smoke.yaml"))
A = parse_spec("builtin:arducopter")
B = parse_spec("builtin:px4")
POOL = InstancePool(start=300, count=60)


def options(scenario, mission, **kw) -> RunOptions:
    return RunOptions(budgets=scenario.budgets.to_watchdog(mission, scenario.home), energy=scenario.energy,
                      fence=scenario.fence.to_watchdog(), seed=scenario.seed, **kw)


@pytest.fixture(autouse=True)
def no_orphans(tmp_path):
    yield
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and sitl_processes(str(tmp_path)):
        time.sleep(0.1)
    assert sitl_processes(str(tmp_path)) == [], "SITL processes left behind"


def test_fig3_missions_paired(tmp_path):
    """The paper's Fig. 3 missions on both built-ins; energy integrated from SERVO_OUTPUT_RAW over MAVLink."""
    table = []
    diffs = []
    for name, length in (("horizontal", 1040), ("zigzag", 860)):
        mission = FIG3.mission(name)
        ev, fa, fb = fly_pair(Input(mission), FIG3.home, A, B, options(FIG3, mission), str(tmp_path / name), POOL)
        for r, f in ((ev.a, fa), (ev.b, fb)):
            assert r.status is Status.OK, r.reason
            assert 60 < r.flight_time_s < 300, r.flight_time_s
            # the paper's model: 50 A at full duty, an IRIS+ hovers near 55 % -> mean current 20-35 A
            assert 20 < r.mean_current_a < 35, r.mean_current_a
            assert r.consumed_mah == pytest.approx(r.mean_current_a * r.flight_time_s / 3.6, rel=0.02)
            assert r.distance_m == pytest.approx(length, rel=0.12), r.distance_m
            assert sum(r.per_item_mah) == pytest.approx(r.consumed_mah, rel=1e-12)
            assert len(r.per_item_mah) >= len(mission) - 1
            assert r.sample_gaps == 0
            assert r.peak_current_a > r.mean_current_a
            trace = load_trace(os.path.join(r.log_dir, "trace.npz"))
            assert len(trace) == r.samples
            # flight time: the motors' on-time (a motor above PWM 1000), each interval after such a sample
            on = trace.pwm.max(axis=1) > 1000
            assert r.flight_time_s == pytest.approx(float(np.diff(trace.t_s)[on[:-1]].sum()), abs=1e-6)
            assert r.flight_time_s <= float(trace.t_s[-1] - trace.t_s[0]) + 1e-9
            assert os.path.getsize(os.path.join(r.log_dir, "flight.tlog")) > 10_000
            table.append(f"{name:<10} {r.controller:<20} {r.consumed_mah:8.1f} mAh {r.flight_time_s:7.1f} s "
                         f"{r.distance_m:6.0f} m")
        assert ev.diff is not None
        diffs.append(ev.diff)
        table.append(f"{name:<10} Diff {ev.diff:.1%}   (wall {ev.wall_s:.1f} s)")
    print("\n" + "\n".join(table))
    assert max(diffs) > 0.05


def test_tlog_is_readable_by_mavlogdump_and_telemetry_batched(tmp_path):
    mission = SMOKE.mission(sorted(SMOKE.missions)[0])
    flight = fly_one(A, Input(mission), SMOKE.home, options(SMOKE, mission), str(tmp_path), POOL.take())
    assert flight.result.status is Status.OK, flight.result.reason
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "SERVO_OUTPUT_RAW",
                          os.path.join(str(tmp_path), "flight.tlog")], capture_output=True, text=True, timeout=120)
    if out.returncode != 0 and "No module named" in out.stderr:
        mavlogdump = os.path.join(os.path.dirname(sys.executable), "mavlogdump.py")
        out = subprocess.run([sys.executable, mavlogdump, "--types", "SERVO_OUTPUT_RAW",
                              os.path.join(str(tmp_path), "flight.tlog")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("SERVO_OUTPUT_RAW") >= flight.result.samples * 0.9
    # the SITL batches its telemetry, several frames a datagram (sitl/mavlink/server.py flush), and loses none
    with open(os.path.join(str(tmp_path), "sitl.stderr.log")) as f:
        exit_line = [ln for ln in f if ln.startswith("cpsdiff-sitl: exit")][-1]
    counts = dict(kv.split("=") for kv in exit_line.split() if kv.split("=")[0] in ("tx", "datagrams"))
    assert 0 < int(counts["datagrams"]) * 3 < int(counts["tx"]), exit_line
    stamps = [int(ln.split("time_usec : ")[1].split(",")[0]) for ln in out.stdout.splitlines() if "time_usec" in ln]
    assert stamps == sorted(stamps)          # in the order they were emitted


def test_same_seed_same_energy(tmp_path):
    mission = SMOKE.mission(sorted(SMOKE.missions)[0])
    results = []
    for i in range(2):
        ev, _, _ = fly_pair(Input(mission), SMOKE.home, A, B, options(SMOKE, mission), str(tmp_path / str(i)), POOL)
        assert ev.a.status is Status.OK and ev.b.status is Status.OK
        results.append((ev.a.consumed_mah, ev.b.consumed_mah))
    assert results[0][0] == pytest.approx(results[1][0], abs=1e-9)
    assert results[0][1] == pytest.approx(results[1][1], abs=1e-9)


def test_lossy_link_upload_and_energy(tmp_path):
    mission = SMOKE.mission(sorted(SMOKE.missions)[0])
    clean = fly_one(B, Input(mission), SMOKE.home, options(SMOKE, mission), str(tmp_path / "clean"), POOL.take())
    relays = []

    def via(port):
        relay = LossyRelay(port, drop=0.10, seed=7)
        relays.append(relay)
        return relay.vehicle_side_port
    try:
        lossy = fly_one(B, Input(mission), SMOKE.home, options(SMOKE, mission), str(tmp_path / "lossy"),
                        POOL.take(), via=via)
    finally:
        for r in relays:
            r.close()
    assert relays[0].dropped[0] > 10 and relays[0].dropped[1] > 0
    assert lossy.result.status is Status.OK, lossy.result.reason
    assert lossy.result.consumed_mah == pytest.approx(clean.result.consumed_mah, rel=0.01)


def _fly_in_thread(spec, mission, tmp_path, opts):
    out = {}
    t = threading.Thread(target=lambda: out.update(f=fly_one(spec, Input(mission), FIG3.home, opts, str(tmp_path),
                                                             POOL.take())))
    t.start()
    return t, out


def _wait_flying(log_dir: str, timeout=120.0) -> int:
    """PID of the SITL of a run once it has started flying (its tlog is growing)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(os.path.join(log_dir, "sitl.stdout.log")) as f:
                banner = f.read()
            if "pid=" in banner and os.path.getsize(os.path.join(log_dir, "flight.tlog")) > 200_000:
                return int(banner.split("pid=")[1].split()[0])
        except (OSError, ValueError, IndexError):
            pass
        time.sleep(0.05)
    raise AssertionError("the run never got going")


def test_sigkill_mid_flight_is_died_and_other_finishes(tmp_path):
    mission = FIG3.mission("horizontal")
    opts = options(FIG3, mission)
    t1, o1 = _fly_in_thread(A, mission, tmp_path / "a", opts)
    t2, o2 = _fly_in_thread(B, mission, tmp_path / "b", opts)
    pid = _wait_flying(str(tmp_path / "a"))
    os.kill(pid, signal.SIGKILL)
    t1.join(120)
    t2.join(300)
    assert o1["f"].result.status is Status.DIED, o1["f"].result.reason
    assert "signal 9" in o1["f"].result.reason
    assert o2["f"].result.status is Status.OK, o2["f"].result.reason


def test_sigstop_is_stuck(tmp_path):
    mission = FIG3.mission("horizontal")
    opts = options(FIG3, mission)
    opts = replace(opts, budgets=replace(opts.budgets, stall_s=2.0))
    t, o = _fly_in_thread(A, mission, tmp_path, opts)
    pid = _wait_flying(str(tmp_path))
    os.kill(pid, signal.SIGSTOP)
    t0 = time.monotonic()
    t.join(60)
    assert o["f"].result.status is Status.STUCK, o["f"].result.reason
    assert time.monotonic() - t0 < 10


def test_refused_item_is_rejected(tmp_path):
    mission = SMOKE.mission(sorted(SMOKE.missions)[0])
    bad = Mission(mission.items[:1] + (MissionItem(183, 0, 0, 0, 1, 1500),) + mission.items[1:])   # DO_SET_SERVO
    for spec in (A, B):
        f = fly_one(spec, Input(bad), SMOKE.home, options(SMOKE, bad), str(tmp_path / spec.target), POOL.take())
        assert f.result.status is Status.REJECTED, f.result.reason
        assert "MAV_MISSION_UNSUPPORTED" in f.result.reason


def test_small_sim_budget_is_timeout(tmp_path):
    mission = FIG3.mission("horizontal")
    opts = options(FIG3, mission)
    opts = replace(opts, budgets=replace(opts.budgets, sim_time_s=20.0))
    f = fly_one(B, Input(mission), FIG3.home, opts, str(tmp_path), POOL.take())
    assert f.result.status is Status.TIMEOUT, f.result.reason
    assert 20.0 <= f.result.sim_time_s < 30.0


def test_cli_fly_json_and_bad_input(tmp_path):
    cmd = [sys.executable, "-m", "harness.cli", "fly", "--scenario", os.path.join(ROOT, "scenarios", "smoke.yaml"),
           "--json", "--out", str(tmp_path / "run")]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    for side in ("a", "b"):
        assert doc[side]["status"] == "ok"
        assert doc[side]["consumed_mah"] > 0 and doc[side]["flight_time_s"] > 0 and doc[side]["distance_m"] > 0
    assert doc["diff"] is not None and os.path.isdir(doc["logs"])

    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nhome: {lat: 40.4, lon: -86.9, alt: 180}\nfence:\n  lat_deg: [40.5, 40.4]\n")
    out = subprocess.run([sys.executable, "-m", "harness.cli", "fly", "--scenario", str(bad),
                          "--out", str(tmp_path / "never")], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.yaml" in lines[0] and "fence.lat_deg" in lines[0], out.stderr
    assert not (tmp_path / "never").exists()

    wp = tmp_path / "broken.waypoints"
    wp.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.4222\t-86.9322\tx\t1\n")
    out = subprocess.run([sys.executable, "-m", "harness.cli", "fly", "--scenario", os.path.join(ROOT, "scenarios", "smoke.yaml"),
                          "--mission-file", str(wp)], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 2 and "broken.waypoints" in out.stderr and len(out.stderr.strip().splitlines()) == 1
