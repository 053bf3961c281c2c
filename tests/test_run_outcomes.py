"""How a run ends: only a vehicle that disarmed on the ground after its mission is `ok`.

A second, independent MAVLink client talks to the built-in's own port mid-flight, as a person
with a second ground station (or a failsafe) would: a force-disarm in the air must end the run
`crashed` with the altitude in the reason, never `ok` with a tiny consumption (a false top
finding); a switch to LAND before the last item must end it `aborted`.
"""
from __future__ import annotations

import os
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from harness.config import load_scenario
from harness.flying.launch import BUILTIN_MAVLINK_BASE, STRIDE, InstancePool, parse_spec
from harness.model import Input, Mission, MissionItem, Status
from harness.flying.run import RunOptions, fly_one

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = load_scenario(os.path.join(ROOT, "scenarios", "smoke.yaml"))
POOL = InstancePool(start=440, count=20)


class SecondStation:
    """A bare MAVLink client on the built-in's own UDP port (system 254, not the harness' 255)."""

    def __init__(self, instance: int):
        self.addr = ("127.0.0.1", BUILTIN_MAVLINK_BASE + STRIDE * instance)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.mav = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
        self.sent = False

    def command(self, cmd: int, *params: float, component: int = 1) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.sock.sendto(mavlink.MAVLink_command_long_message(1, component, cmd, 0, *p).pack(self.mav), self.addr)

    def close(self) -> None:
        self.sock.close()


def _fly(spec: str, tmp_path, act, mission: Mission | None = None):
    mission = mission or SMOKE.mission("smoke")
    inst = POOL.take()
    other = SecondStation(inst)

    def listener(m) -> None:
        if not other.sent and act(m, other):
            other.sent = True
    opts = RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog())
    try:
        return fly_one(parse_spec(spec), Input(mission), SMOKE.home, opts, str(tmp_path), inst,
                       listener=listener).result, other.sent
    finally:
        other.close()


def _force_disarm_above_8m(m, other: SecondStation) -> bool:
    if m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 8000:
        other.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
        return True
    return False


def test_a_disarm_in_mid_air_is_crashed_with_its_altitude(tmp_path):
    for family in ("arducopter", "px4"):
        r, sent = _fly(f"builtin:{family}", tmp_path / family, _force_disarm_above_8m)
        assert sent, "the vehicle never climbed above 8 m"
        assert r.status is Status.CRASHED, (family, r.status, r.reason, r.consumed_mah)
        assert "disarmed in the air at" in r.reason and " m above home" in r.reason, r.reason
        alt = float(r.reason.split("disarmed in the air at ")[1].split(" m")[0])
        assert 7.0 < alt < 11.0, r.reason


def test_landing_before_the_last_item_is_aborted(tmp_path):
    h = SMOKE.home
    longer = Mission((MissionItem(22, alt_m=10.0), MissionItem(16, h.lat_deg + 0.00027, h.lon_deg, 10.0),
                      MissionItem(16, h.lat_deg + 0.00027, h.lon_deg + 0.0002, 10.0), MissionItem(21)))

    def land_now(m, other: SecondStation) -> bool:
        if m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 9000:
            other.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 9, 0)         # ArduCopter LAND
            return True
        return False
    r, sent = _fly("builtin:arducopter", tmp_path, land_now, longer)
    assert sent
    assert r.status is Status.ABORTED, (r.status, r.reason)
    assert "before the mission's last item" in r.reason, r.reason


def test_a_normal_flight_is_still_ok(tmp_path):
    r, _ = _fly("builtin:arducopter", tmp_path, lambda m, o: False)
    assert r.status is Status.OK, r.reason


def test_two_campaigns_at_once_on_the_same_instances_lose_nothing(tmp_path):
    """Two `cpsdiff search` on one machine with the same --instance-base: every evaluation of both
    completes; none is stored as the autopilot's `died` because the other took its ports."""
    import subprocess
    import sys

    from harness.campaigns.store import Store

    def start(name: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "harness.cli", "search", "--scenario", "scenarios/paper.yaml",
                                 "--algorithm", "random", "--iterations", "4", "--seed", "3", "--workers", "2",
                                 "--instance-base", "100", "--no-confirm", "--db", str(tmp_path / f"{name}.db")],
                                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    procs = [start("one"), start("two")]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-2000:]
    for name in ("one", "two"):
        with Store(tmp_path / f"{name}.db") as st:
            rows = [se for c in st.campaigns() for se in st.evaluations(c.id)]
        assert [se.idx for se in rows] == [0, 1, 2, 3]
        assert all(se.status_a == "ok" and se.status_b == "ok" for se in rows), \
            [(se.status_a, se.evaluation.a.reason, se.status_b, se.evaluation.b.reason) for se in rows]


def test_a_port_taken_meanwhile_is_retried_elsewhere_or_an_error_never_died(tmp_path):
    """A controller that cannot bind its port (someone took it after the pool's check) is the machine's
    fault: started again on another instance, and if there is none, `error`, never `died`."""
    inst = POOL.take()
    squatter = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    squatter.bind(("127.0.0.1", BUILTIN_MAVLINK_BASE + STRIDE * inst))     # the built-in's own MAVLink port
    mission = SMOKE.mission("smoke")
    opts = RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog())
    try:
        alone = fly_one(parse_spec("builtin:arducopter"), Input(mission), SMOKE.home, opts, str(tmp_path / "alone"),
                        inst).result
        retried = fly_one(parse_spec("builtin:arducopter"), Input(mission), SMOKE.home, opts,
                          str(tmp_path / "retried"), inst, pool=POOL).result
    finally:
        squatter.close()
    assert alone.status is Status.ERROR and "could not start" in alone.reason and "in use" in alone.reason, \
        (alone.status, alone.reason)
    assert retried.status is Status.OK, (retried.status, retried.reason)


def test_a_launch_waits_out_a_probe_of_its_instance_but_not_a_holder():
    """InstancePool.take locks an instance for a moment to see that it is free (in any run on the
    machine); a launch that meets such a probe waits it out, one that meets a run holding it does not."""
    import threading
    import time

    from harness.flying.launch import PROBE_WAIT_S, lock_instance

    inst = 459
    held = lock_instance(inst)
    assert held is not None
    threading.Timer(0.05, os.close, args=(held,)).start()       # a probe: released 50 ms later
    t0 = time.monotonic()
    mine = lock_instance(inst, wait_s=PROBE_WAIT_S)
    assert mine is not None and time.monotonic() - t0 < PROBE_WAIT_S
    try:
        t0 = time.monotonic()
        assert lock_instance(inst, wait_s=PROBE_WAIT_S) is None            # held for a flight: given up after PROBE_WAIT_S
        assert time.monotonic() - t0 >= PROBE_WAIT_S
    finally:
        os.close(mine)


def test_exit_statuses_say_how_the_runs_ended(tmp_path):
    """`cpsdiff fly` exits 0 when every flight ended ok, 1 when one did not (a finding: here a timeout);
    `cpsdiff search` exits 0 when it found a Diff, 1 when no paired run ended ok (harness/outcome.py)."""
    import subprocess
    import sys

    from harness.outcome import counts_exit_status, exit_status, words_exit_status

    assert exit_status([("ok", "ok")], every=True) == 0
    assert exit_status([("ok", "ok"), ("ok", "crashed")], every=True) == 1
    assert exit_status([("ok", "ok"), ("crashed", "ok")], every=False) == 0
    assert exit_status([("timeout", "ok")], every=False) == 1
    assert exit_status([("ok", "ok"), ("died", "error")], every=False) == 3
    assert words_exit_status(["ok", "error"]) == 3 and words_exit_status(["stuck"]) == 1
    assert counts_exit_status({"a": {"ok": 2}, "b": {"ok": 1, "error": 1}, "pair": {"ok": 1, "error": 1}}) == 3
    assert counts_exit_status({"a": {"timeout": 2}, "b": {"ok": 2}, "pair": {"timeout": 2}}) == 1

    short = (open(os.path.join(ROOT, "scenarios", "smoke.yaml")).read()
             .replace("budgets:\n  wall_time_s: 120", "budgets:\n  wall_time_s: 120\n  sim_time_s: 3"))
    assert "sim_time_s: 3" in short
    (tmp_path / "short.yaml").write_text(short)

    def cpsdiff(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "harness.cli", *args], cwd=tmp_path, capture_output=True,
                              text=True, timeout=300)
    ok = cpsdiff("fly", "--scenario", os.path.join(ROOT, "scenarios", "smoke.yaml"), "--out", "ok")
    assert ok.returncode == 0, ok.stderr[-2000:]
    late = cpsdiff("fly", "--scenario", "short.yaml", "--out", "late")
    assert late.returncode == 1 and "timeout" in late.stdout, (late.returncode, late.stdout[-1500:])
