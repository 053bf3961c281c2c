"""The Rerun view (harness/viz): geometry, the sink fed like the ground stations feed it, the search
timeline, `--viz serve`, and a real paired flight recorded with `--viz save` and read back with
Rerun's own API (rerun.server.Server + its catalog client; needs the rerun-sdk[catalog] extra)."""
from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from aircraft.geo import Home
from harness.errors import InputError
from harness.viz import parse_viz
from harness.viz import scene

REPO = Path(__file__).resolve().parent.parent
SMOKE = REPO / "scenarios" / "smoke.yaml"


def _smoke():
    from harness.config import load_scenario
    from harness.flying.fly import resolve_input

    sc = load_scenario(SMOKE)

    class Args:
        mission = mission_file = wind = gust = None
    inp, _ = resolve_input(Args(), sc)
    return sc, inp


def _readback():
    pytest.importorskip("datafusion", reason="reading an .rrd back needs rerun-sdk[catalog] (datafusion)")
    from harness.viz.readback import read_recording
    return read_recording


# ---------------------------------------------------------------------------- geometry
def test_enu_from_ned_and_attitude_conventions():
    assert np.allclose(scene.enu_from_ned([1.0, 2.0, -3.0]), [2.0, 1.0, 3.0])
    assert np.allclose(scene.enu_from_ned(np.array([[1.0, 2.0, 3.0], [0, 0, 0]])), [[2, 1, -3], [0, 0, 0]])
    fwd, left, up = [1, 0, 0], [0, 1, 0], [0, 0, 1]
    q = scene.quat_enu_from_flu(0.0, 0.0, 0.0)                 # level, nose north
    assert np.allclose(scene.rotate(q, fwd), [0, 1, 0]) and np.allclose(scene.rotate(q, up), up)
    assert np.allclose(scene.rotate(q, left), [-1, 0, 0])        # left of north is west
    q = scene.quat_enu_from_flu(0.0, 0.0, math.pi / 2)         # yaw 90: nose east
    assert np.allclose(scene.rotate(q, fwd), [1, 0, 0])
    q = scene.quat_enu_from_flu(0.0, 0.3, 0.0)                 # pitch up: nose rises
    assert scene.rotate(q, fwd)[2] > 0.29
    q = scene.quat_enu_from_flu(0.3, 0.0, 0.0)                 # roll right: right side (-left) goes down
    assert scene.rotate(q, left)[2] > 0.29
    qs = scene.quat_enu_from_flu(np.array([0.1, -0.2]), np.array([0.3, 0.0]), np.array([1.0, -2.0]))
    assert qs.shape == (2, 4) and np.allclose(np.linalg.norm(qs, axis=1), 1.0)


def test_mission_points_and_fence_box():
    sc, inp = _smoke()
    pts, labels = scene.mission_points(inp.mission.items, sc.home)
    # home on the ground, TAKEOFF to 10 m, 30 m north, LAND
    assert labels == ["home", "0 TAKEOFF", "1 WAYPOINT", "2 LAND"]
    assert np.allclose(pts, [[0, 0, 0], [0, 0, 10], [0, 30, 10], [0, 30, 0]], atol=1e-6)
    center, half = scene.fence_box(sc.fence, sc.home)
    lo, hi = center - half, center + half
    assert lo[2] == pytest.approx(5.0) and hi[2] == pytest.approx(20.0)
    assert lo[1] < -20 and hi[1] > 40 and lo[0] < -20 and hi[0] > 20     # 0.0006 deg ~ 67 m N-S, 51 m E-W
    assert scene.fence_box(type("F", (), {"complete": False})(), sc.home) is None
    strips = scene.quad_shape()
    assert len(strips) == 9 and all(s.shape[1] == 3 for s in strips)


def test_parse_viz():
    assert parse_viz(["live"]) == ("live", None, None)
    assert parse_viz(["save", "x.rrd"]) == ("save", "x.rrd", None)
    assert parse_viz(["serve"]) == ("serve", None, None)
    assert parse_viz(["serve", "2.5"]) == ("serve", None, 2.5)
    for bad in (["show"], ["save"], ["save", "x.txt"], ["serve", "soon"], ["serve", "-1"], ["live", "x"], []):
        with pytest.raises(InputError, match="--viz"):
            parse_viz(bad)


def test_no_rerun_without_viz():
    code = ("import sys; from harness.cli import build_parser; import harness.flying.fly, harness.flying.run; "
            "build_parser().parse_args(['fly', '--scenario', 'x.yaml']); "
            "import harness.viz.scene; print('rerun' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ---------------------------------------------------------------------------- the sink
def test_diff_tracker_pairs_ticks_whatever_the_order():
    from harness.viz.sink import DiffTracker

    d = DiffTracker(step_s=1.0, min_mah=1.0)
    for t in range(0, 6):                   # A runs ahead
        d.update("a", t + 0.01, 10.0 * t)
    assert d.take() == []
    for t in range(0, 4):
        d.update("b", t + 0.02, 5.0 * t)
    rows = d.take()
    assert [r[0] for r in rows] == [1.0, 2.0, 3.0]           # tick 0: both 0 mAh, no Diff
    assert all(r[1] == pytest.approx(100.0) for r in rows)   # A draws twice as much
    d.finish({"a": 50.0, "b": 15.0})                         # B landed: A's ticks 4, 5 pair with B's final
    assert d.take() == [(4.0, pytest.approx(100 * (40 - 15) / 15)), (5.0, pytest.approx(100 * (50 - 15) / 15))]


def test_sink_from_two_threads_reads_back(tmp_path):
    read_recording = _readback()
    from harness.station.energy import EnergyIntegrator
    from harness.viz import open_viz
    from harness.benchmarks.viz import _feed_pair, synthetic_flight

    sc, inp = _smoke()
    msgs_a = synthetic_flight(sc.home, 30.0, autopilot=3, seed=0)
    msgs_b = synthetic_flight(sc.home, 36.0, autopilot=12, seed=1)
    path = tmp_path / "synthetic.rrd"
    viz = open_viz(["save", str(path)], sc, inp, "builtin:arducopter", "builtin:px4")
    _feed_pair(viz, msgs_a, msgs_b)
    # the exact integer integrator of the harness, on the same samples
    exact = {}
    for side, msgs in (("a", msgs_a), ("b", msgs_b)):
        en = EnergyIntegrator(sc.energy)
        for m in msgs:
            if m.get_type() == "SERVO_OUTPUT_RAW":
                en.add(m.time_usec, [getattr(m, f"servo{i}_raw") for i in range(1, 9)])
        exact[side] = en.consumed_mah
        assert viz.sinks[side].consumed_mah == pytest.approx(exact[side], rel=1e-9)
    viz.close()
    rec = read_recording(path)
    for s, dur in (("a", 30.0), ("b", 36.0)):
        for e in ("trajectory", "vehicle", "vehicle/shape"):
            assert f"/world/{s}/{e}" in rec.entities
        traj = rec.times(f"/world/{s}/trajectory", "strips")
        assert traj[0] == pytest.approx(5.0) and traj[-1] == pytest.approx(5.0 + dur, abs=0.11)
        assert np.max(np.diff(traj)) <= 0.1 + 2e-3                       # GLOBAL_POSITION_INT at 10 Hz, ms clock
        assert len(rec.times(f"/world/{s}/vehicle", "translation")) == len(traj)
        for k in range(1, 5):
            t = rec.times(f"/plots/{s}/pwm/m{k}", "scalars")
            assert t[0] == pytest.approx(5.0) and t[-1] == pytest.approx(5.0 + dur)
            assert np.min(np.diff(t[:-1])) >= 0.04 - 2e-6    # decimated: <= 25 Hz of 50 Hz (+ the very last sample)
            assert len(t) >= dur * 25 * 0.95
        assert len(rec.times(f"/plots/{s}/mission_item")) == 3
    diff = rec.times("/plots/diff")
    assert 5.0 < diff[0] < 8.0 and diff[-1] == pytest.approx(35.0, abs=0.21)  # both have flown past 35 s


def test_listener_never_raises(capsys, tmp_path):
    from harness.viz import open_viz

    sc, inp = _smoke()
    viz = open_viz(["save", str(tmp_path / "x.rrd")], sc, inp, "a", "b")
    la, _ = viz.listeners()

    class Broken:
        def get_type(self):
            return "SERVO_OUTPUT_RAW"
    la(Broken())
    la(Broken())
    assert not viz.sinks["a"].enabled and viz.sinks["b"].enabled
    assert capsys.readouterr().err.count("sink disabled") == 1
    viz.close()


def test_search_timeline(tmp_path):
    read_recording = _readback()
    from harness.model import Evaluation, RunResult, Status
    from harness.station.telemetry import Trace
    from harness.viz import open_search_viz

    sc, inp = _smoke()
    path = tmp_path / "search.rrd"
    sviz = open_search_viz(["save", str(path)], sc)
    diffs = [0.10, 0.30, None, 0.20, 0.50]
    tr = Trace(np.linspace(0, 10, 50), np.column_stack([np.linspace(0, 30, 50), np.zeros(50), -np.full(50, 10.0)]),
               np.full((50, 4), 1500), np.full(50, 20.0), np.linspace(0, 50, 50), np.zeros(50))
    for i, d in enumerate(diffs):
        a = RunResult(Status.OK, consumed_mah=100.0)
        b = (RunResult(Status.OK, consumed_mah=100.0 * (1 + d)) if d is not None
             else RunResult(Status.CRASHED, reason="tilt 80 deg"))
        sviz.evaluation(i, Evaluation(inp, a, b), trace_a=tr, trace_b=tr)
    assert sviz.best == pytest.approx(0.5) and sviz.best_idx == 4
    from harness.benchmarks.viz import _feed_pair, synthetic_flight   # a flight flown live during the search, as #5
    fv = sviz.flight(5, inp, "A", "B")
    _feed_pair(fv, synthetic_flight(sc.home, 5.0), synthetic_flight(sc.home, 5.0, autopilot=12))
    fv.close()
    sviz.close()
    rec = read_recording(path, index="iteration")
    assert list(rec.times("/search/diff")) == [0, 1, 3, 4]
    assert list(rec.times("/search/best")) == [0, 1, 2, 3, 4]
    assert list(rec.times("/log/search", "text")) == [0, 1, 2, 3, 4]
    assert list(rec.times("/world/eval/a/path")) == [0, 1, 2, 3, 4]
    assert "/world/eval/mission/waypoints" in rec.entities
    assert set(rec.times("/plots/b/pwm/m4")) == {5} and set(rec.times("/world/a/trajectory")) == {5}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serve_prints_a_working_url(monkeypatch, capsys):
    from harness.viz import open_viz

    grpc, web = _free_port(), _free_port()
    monkeypatch.setenv("CPSDIFF_VIZ_GRPC_PORT", str(grpc))
    monkeypatch.setenv("CPSDIFF_VIZ_WEB_PORT", str(web))
    sc, inp = _smoke()
    viz = open_viz(["serve", "0"], sc, inp, "a", "b")
    err = capsys.readouterr().err
    assert f":{web}/?url=rerun%2Bhttp%3A%2F%2F" in err and f"%3A{grpc}%2Fproxy" in err
    page = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10).read().decode(errors="replace")
    assert "rerun" in page.lower()
    with socket.create_connection(("127.0.0.1", grpc), timeout=5):
        pass
    viz.close()
    t0 = time.monotonic()
    viz.hold()                               # KEEP_S = 0: returns at once
    assert time.monotonic() - t0 < 2.0


# ---------------------------------------------------------------------------- a real paired flight
def test_fly_viz_save_reads_back(tmp_path):
    read_recording = _readback()
    from harness.station.telemetry import load_trace

    rrd = tmp_path / "flight.rrd"
    out = tmp_path / "logs"
    exe = Path(sys.executable).with_name("cpsdiff")
    p = subprocess.run([str(exe), "fly", "--scenario", str(SMOKE), "--viz", "save", str(rrd), "--json",
                        "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["a"]["status"] == "ok" and result["b"]["status"] == "ok", result
    rec = read_recording(rrd)
    assert "sim_time" in rec.timelines
    for s in ("a", "b"):
        trace = load_trace(out / s / "trace.npz")
        t0, t1 = float(trace.t_s[0]), float(trace.t_s[-1])
        assert t1 - t0 > 10.0
        for e in ("trajectory", "vehicle", "vehicle/shape", "vehicle/label"):
            assert f"/world/{s}/{e}" in rec.entities
        for e in ("trajectory", "vehicle"):       # samples span the flight, no holes longer than 0.25 s
            t = rec.times(f"/world/{s}/{e}")
            assert t[0] <= t0 + 0.2 and t[-1] >= t1 - 0.2, (s, e, t[0], t[-1], t0, t1)
            inside = t[(t >= t0) & (t <= t1)]
            assert np.max(np.diff(inside)) < 0.25
        for k in range(1, 5):                     # 4 motors x 2 vehicles
            t = rec.times(f"/plots/{s}/pwm/m{k}", "scalars")
            assert t[0] <= t0 + 0.05 and t[-1] >= t1 - 0.05
            assert len(t[(t >= t0) & (t <= t1)]) >= (t1 - t0) * 25 * 0.9
        assert len(rec.times(f"/plots/{s}/consumed")) > 0 and len(rec.times(f"/plots/{s}/current")) > 0
    assert {"/world/fence", "/world/mission/path", "/world/mission/waypoints", "/plots/diff"} <= rec.entities
    assert len(rec.times("/plots/diff")) > 10


def test_search_viz_save_reads_back(tmp_path):
    read_recording = _readback()
    rrd = tmp_path / "search.rrd"
    exe = Path(sys.executable).with_name("cpsdiff")
    p = subprocess.run([str(exe), "search", "--scenario", str(REPO / "scenarios" / "paper.yaml"), "--algorithm", "random",
                        "--iterations", "2", "--workers", "1", "--db", str(tmp_path / "s.db"), "--json",
                        "--viz", "save", str(rrd)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    rec = read_recording(rrd, index="iteration")
    assert list(rec.times("/log/search", "text")) == [0, 1]
    diffs = list(rec.times("/search/diff"))            # evaluations with a Diff (both runs ok)
    assert set(diffs) <= {0, 1} and (len(diffs) > 0) == (summary["best_diff"] is not None)
    if diffs:
        assert list(rec.times("/search/best")) == list(range(int(diffs[0]), 2))
    for s in ("a", "b"):                         # each evaluation's flown paths, from the runs' trace.npz
        assert list(rec.times(f"/world/eval/{s}/path")) == [0, 1]


def test_bench_sink_figures():
    from harness.benchmarks.registry import Figure
    from harness.benchmarks.viz import sink_figures

    figs = {f.name: f for f in sink_figures(10.0)}
    assert set(figs) == {"viz.sink_us_per_msg", "viz.sink_ms_per_sim_min", "viz.process_us_per_msg",
                         "viz.rrd_kb_per_sim_min"}
    assert all(isinstance(f, Figure) and f.value > 0 for f in figs.values())
