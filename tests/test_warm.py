"""The warm pool (harness/flying/warm.py, sitl/forkserver.py): forked built-ins fly bit for bit like fresh ones.

Real processes and real MAVLink throughout: a forked SITL must give the same energy, per-item
split, flight time and trace as a freshly started one, a campaign through warm workers the same
evaluations as one through fresh processes, and a fork server that dies (before or during a
flight) costs no evaluation and leaves no process behind.
"""
from __future__ import annotations

import json
import os
import signal
import sqlite3
import sys
import time

import numpy as np

from harness.campaigns.campaign import run_campaign
from harness.config import load_scenario
from harness.flying.launch import BUILTIN_MAVLINK_BASE, STRIDE, InstancePool, parse_spec
from harness.model import Input, Status
from harness.flying.run import RunOptions, fly_one
from harness.flying.warm import WarmPool, served_module

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = load_scenario(os.path.join(ROOT, "scenarios", "smoke.yaml"))
POOL = InstancePool(start=490, count=10)
SAME = ("status", "reason", "consumed_mah", "pack_pct", "flight_time_s", "distance_m", "mean_current_a",
        "peak_current_a", "per_item_mah", "sample_gaps", "samples", "sim_time_s", "armed_sim_s", "held_items")


def _opts() -> RunOptions:
    m = SMOKE.mission("smoke")
    return RunOptions(budgets=SMOKE.budgets.to_watchdog(m, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog(), seed=SMOKE.seed, native_logs=False)


def _fly(family: str, tmp_path, name: str, warm=None, listener=None):
    return fly_one(parse_spec(f"builtin:{family}"), Input(SMOKE.mission("smoke")), SMOKE.home, _opts(),
                   str(tmp_path / name), POOL.take(), listener=listener, warm=warm)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _same(a, b) -> None:
    for name in SAME:
        assert getattr(a.result, name) == getattr(b.result, name), name
    # the trace from the first step of the flight (whether an idle sample at the window's opening
    # is recorded too depends on wall-clock timing, warm or not)
    ka, kb = a.trace.t_s > a.result.armed_sim_s, b.trace.t_s > b.result.armed_sim_s
    assert ka.sum() > 100
    for name in ("t_s", "pos_ned", "pwm", "current_a", "mission_seq"):
        assert np.array_equal(getattr(a.trace, name)[ka], getattr(b.trace, name)[kb]), name


def test_a_forked_flight_is_bit_identical_to_a_fresh_one(tmp_path):
    with WarmPool(str(tmp_path / "pool")) as pool:
        for family in ("arducopter", "px4"):
            fresh = _fly(family, tmp_path, f"{family}-fresh")
            warm1 = _fly(family, tmp_path, f"{family}-warm1", pool)
            warm2 = _fly(family, tmp_path, f"{family}-warm2", pool)      # a second child of the same server
            assert fresh.result.status is Status.OK, fresh.result.reason
            _same(fresh, warm1)
            _same(fresh, warm2)
        assert pool.spawned == 4 and pool.starts == 1
        # the forked SITL wrote its own logs, as a fresh one does
        assert "cpsdiff-sitl: autopilot=px4" in (tmp_path / "px4-warm2" / "sitl.stdout.log").read_text()
        server = pool.server_pid
    deadline = time.monotonic() + 5.0
    while _alive(server) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(server), "the fork server outlived its pool"


def test_a_dead_fork_server_costs_no_flight_and_leaves_no_process(tmp_path):
    fresh = _fly("arducopter", tmp_path, "fresh")
    with WarmPool(str(tmp_path / "pool")) as pool:
        _fly("arducopter", tmp_path, "first", pool)
        os.kill(pool.server_pid, signal.SIGKILL)                      # between flights: started again
        again = _fly("arducopter", tmp_path, "again", pool)
        _same(fresh, again)
        assert pool.starts == 2
        victims: list[int] = []

        def kill_server(m) -> None:                                   # mid-flight: flown again fresh
            if not victims and m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 5000:
                victims.append(pool.server_pid)
                os.kill(pool.server_pid, signal.SIGKILL)
        inst = POOL.take()
        mid = fly_one(parse_spec("builtin:arducopter"), Input(SMOKE.mission("smoke")), SMOKE.home, _opts(),
                      str(tmp_path / "mid"), inst, listener=kill_server, warm=pool)
        assert victims, "the flight never climbed above 5 m"
        assert mid.result.status is Status.OK, (mid.result.status, mid.result.reason)
        _same(fresh, mid)
        # the killed server's SITL (its child) went with it: nothing listens on that instance's port
        port = BUILTIN_MAVLINK_BASE + STRIDE * inst
        out = os.popen(f"ss -Hunlp 'sport = :{port}' 2>/dev/null").read()
        assert "python" not in out, out


def test_only_our_own_modules_are_forked(tmp_path):
    assert served_module([sys.executable, "-m", "sitl", "--autopilot", "px4"]) == "sitl"
    assert served_module([sys.executable, "-m", "aircraft.bridge", "--link", "px4-hil"]) == "aircraft.bridge"
    assert served_module(["/opt/px4/bin/px4", "-i", "3"]) is None
    assert served_module([sys.executable, "-c", "print(1)"]) is None
    with WarmPool(str(tmp_path / "pool")) as pool:
        assert pool.spawn(["/bin/true"], str(tmp_path), "x") is None
        assert pool.spawned == 0 and not pool.alive          # nothing started for a command it does not serve
        bad = pool.spawn([sys.executable, "-m", "sitl", "--autopilot", "nosuch"], str(tmp_path / "bad"), "sitl")
        assert bad.wait(10.0) != 0                            # argparse's refusal, exit code and all
        assert "nosuch" in (tmp_path / "bad" / "sitl.stderr.log").read_text()


def _rows(db: str) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        rows = con.execute("SELECT idx, input, seed, a, b, status_a, status_b, diff FROM evaluations "
                           "ORDER BY idx").fetchall()
    finally:
        con.close()
    def strip(side: str) -> dict:
        d = json.loads(side)
        d.pop("wall_s", None)
        d.pop("log_dir", None)
        return d
    return [(i, inp, seed, strip(a), strip(b), sa, sb, diff) for i, inp, seed, a, b, sa, sb, diff in rows]


def test_a_warm_campaign_gives_the_evaluations_of_a_fresh_one(tmp_path):
    sc = load_scenario(os.path.join(ROOT, "scenarios", "paper.yaml"))
    dbs = {}
    for warm in (True, False):
        db = str(tmp_path / f"{'warm' if warm else 'fresh'}.db")
        s = run_campaign(sc, "random", 4, 3, db, workers=2, instance_base=0, progress=lambda p: None,
                         warm=warm, instances_per_worker=4)
        assert s.new == 4
        dbs[warm] = _rows(db)
    assert all(r[5] == "ok" and r[6] == "ok" for r in dbs[True])
    assert dbs[True] == dbs[False]
