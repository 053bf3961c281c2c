"""Faults that must end as findings, and a harness that never leaves a process behind, however it ends."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from urllib.parse import parse_qsl

import pytest

from harness.config import load_scenario
from harness.errors import InputError
from harness.flying.launch import ControllerSpec, InstancePool, parse_spec
from harness.model import Input, Mission, MissionItem, Status
from harness.flying.run import RunOptions, fly_one
from harness.flying.watchdog import Fence
from tests.support import sitl_processes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = load_scenario(os.path.join(ROOT, "scenarios", "smoke.yaml"))
MISSION = SMOKE.mission("smoke")
POOL = InstancePool(start=380, count=20)


def fly(spec: str | ControllerSpec, tmp_path, fence=None, mission=MISSION):
    opts = RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=fence or SMOKE.fence.to_watchdog())
    spec = parse_spec(spec) if isinstance(spec, str) else spec
    return fly_one(spec, Input(mission), SMOKE.home, opts, str(tmp_path), POOL.take()).result


def fault(text: str) -> ControllerSpec:
    """A built-in with a tuning its real counterpart would refuse (so parse_spec refuses it too): a fault
    injected on purpose, past the SPEC check; the built-in's process takes any value PARAM_SET could."""
    body, _, query = text.partition("?")
    with pytest.raises(InputError, match="is outside its range"):
        parse_spec(text)
    return replace(parse_spec(body), params=tuple((k, float(v)) for k, v in parse_qsl(query)), text=text)


def test_unstable_tuning_flips_and_is_crashed(tmp_path):
    r = fly(fault("builtin:arducopter?ATC_RAT_RLL_P=-0.2&ATC_RAT_RLL_I=0&ATC_RAT_RLL_D=0"), tmp_path)
    assert r.status is Status.CRASHED and "tilt" in r.reason, r.reason


def test_hard_landing_is_crashed(tmp_path):
    r = fly(fault("builtin:px4?MPC_LAND_SPEED=6&MPC_Z_VEL_MAX_DN=6&MPC_LAND_ALT1=2&MPC_LAND_ALT2=1"), tmp_path)
    assert r.status is Status.CRASHED and "impact" in r.reason, r.reason


def test_leaving_the_fence_is_crashed(tmp_path):
    h = SMOKE.home
    tight = Fence(lat_deg=(h.lat_deg - 1e-4, h.lat_deg + 1e-4), lon_deg=(h.lon_deg - 1e-4, h.lon_deg + 1e-4),
                  alt_m=(0.0, 20.0))
    opts_fence_margin = SMOKE.budgets.to_watchdog(MISSION, h).fence_margin_m
    far = Mission((MISSION.items[0], MissionItem(16, h.lat_deg + 0.0009 + opts_fence_margin / 111_000, h.lon_deg, 10.0),
                   MISSION.items[-1]))
    r = fly("builtin:px4", tmp_path, fence=tight, mission=far)
    assert r.status is Status.CRASHED and "fence" in r.reason, r.reason


def test_land_then_takeoff_in_one_mission(tmp_path):
    h = SMOKE.home
    items = MISSION.items
    mission = Mission((items[0], items[1], MissionItem(21), MissionItem(22, 0, 0, 8.0),
                       MissionItem(16, h.lat_deg, h.lon_deg, 8.0), MissionItem(21)))
    for family in ("arducopter", "px4"):
        r = fly(f"builtin:{family}", tmp_path / family, mission=mission)
        assert r.status is Status.OK, r.reason
        assert len(r.per_item_mah) >= 5 and r.distance_m > 55


def _interruptible() -> None:
    """Ctrl-C as in a terminal: a test run started in the background (`make test &`) passes SIGINT on
    ignored, and a Python started with SIGINT ignored never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli_fly(out: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "harness.cli", "fly", "--scenario",
                             os.path.join(ROOT, "scenarios", "fig3.yaml"), "--mission", "horizontal", "--out", out,
                             *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=_interruptible)


def _wait_airborne(out: str, timeout: float = 60.0) -> None:
    tlog = os.path.join(out, "a", "flight.tlog")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if os.path.exists(tlog) and os.path.getsize(tlog) > 150_000:
            return
        time.sleep(0.05)
    raise AssertionError("the flight never got going")


def _gone(out: str, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not sitl_processes(out):
            return True
        time.sleep(0.1)
    return False


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 130)])
def test_interrupted_harness_stops_every_process(tmp_path, sig, code):
    out = str(tmp_path / "run")
    p = _cli_fly(out)
    _wait_airborne(out)
    assert len(sitl_processes(out)) == 2
    p.send_signal(sig)
    assert p.wait(30) == code, p.stderr.read().decode()
    assert _gone(out), "SITL processes outlived the harness"


def test_killed_harness_leaves_no_orphans(tmp_path):
    out = str(tmp_path / "run")
    p = _cli_fly(out)
    _wait_airborne(out)
    assert len(sitl_processes(out)) == 2
    p.kill()
    p.wait(10)
    assert _gone(out), "SITL processes outlived a SIGKILLed harness"
