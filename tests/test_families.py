"""The family extension point is real: a toy family registered from this test module flies smoke.yaml.

The toy's launcher starts the built-in ArduCopter under another name (SPEC kind `toy`, family
`toycopter`); nothing in harness/ knows it. Its flight must be the built-in's to the bit, since the
same process flies the same input with the same seed.
"""
from __future__ import annotations

import os
import time

import pytest

from harness import families
from harness.config import load_scenario
from harness.errors import InputError
from harness.families.base import ControllerSpec, Family, Starter, builtin_command
from harness.flying.launch import InstancePool, instance_limit, parse_spec
from harness.flying.run import RunOptions, fly_one
from harness.model import Input, Status
from tests.support import sitl_processes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = load_scenario(os.path.join(ROOT, "scenarios", "smoke.yaml"))
POOL = InstancePool(start=250, count=10)      # 250..259: no other test file uses these


class ToyCopter(Family):
    """A toy family: SPEC `toy:NAME` starts the built-in NAME as if it were a binary of its own."""

    name = "toycopter"
    dialect = families.family("arducopter").dialect     # it answers as ArduPilot (HEARTBEAT autopilot 3)
    kind = "toy"
    options = ("settle",)
    path_target = False                                  # the target names a built-in, not a path
    max_instance = 499

    def check_target(self, target: str, opts: dict[str, str], params, where: str) -> str:
        """Only the built-in ArduCopter is a toy copter."""
        if target != "arducopter":
            raise InputError(f"{where}: a toy copter is the built-in arducopter, not {target!r}")
        return target

    def gated(self, spec: ControllerSpec) -> bool:
        """The built-in freezes its physics at rest: nothing for a clock gate to hold."""
        return False

    def launch(self, run: Starter) -> None:
        """One process: `python -m sitl --autopilot arducopter`, named as the toy's."""
        cmd = builtin_command(run.spec, run.instance, run.gcs_port, run.seed, run.home, run.wind, run.speedup,
                              autopilot=run.spec.target)
        run.started(run.start(cmd, "toy"), "toycopter SITL", True)


@pytest.fixture
def toy():
    fam = families.register(ToyCopter())
    try:
        yield fam
    finally:
        families.unregister(fam.name)


def options(mission) -> RunOptions:
    return RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog(), seed=SMOKE.seed)


def test_registered_family_is_known_by_spec_and_left_when_unregistered(toy):
    spec = parse_spec("toy:arducopter?settle=0&WPNAV_SPEED=800", "a")
    assert (spec.kind, spec.target, spec.family, spec.physics) == ("toy", "arducopter", "toycopter", "inprocess")
    assert "toy" in families.kinds() and families.by_kind("toy") is toy
    assert instance_limit([spec], 10_000) == 499
    with pytest.raises(InputError, match="a toy copter is the built-in arducopter"):
        parse_spec("toy:px4", "a")
    with pytest.raises(InputError, match="unknown option 'rate' for toy"):
        parse_spec("toy:arducopter?rate=5", "a")
    with pytest.raises(ValueError, match="registered already"):
        families.register(ToyCopter())
    families.unregister(toy.name)
    with pytest.raises(InputError, match="unknown controller kind 'toy'"):
        parse_spec("toy:arducopter", "a")
    families.register(toy)


def test_toy_family_flies_smoke_like_the_builtin_it_starts(toy, tmp_path):
    mission = SMOKE.mission(sorted(SMOKE.missions)[0])
    flights = {}
    for text in ("toy:arducopter", "builtin:arducopter"):
        d = tmp_path / text.split(":")[0]
        flights[text] = fly_one(parse_spec(text), Input(mission), SMOKE.home, options(mission), str(d), POOL.take())
    toy_run, builtin_run = flights["toy:arducopter"].result, flights["builtin:arducopter"].result
    assert toy_run.status is Status.OK, toy_run.reason
    assert toy_run.controller == "toy:arducopter"
    assert os.path.isfile(tmp_path / "toy" / "toy.stdout.log")          # started by the toy's launcher
    # the same built-in process, input and seed: the same flight to the bit
    assert toy_run.consumed_mah == builtin_run.consumed_mah
    assert toy_run.flight_time_s == builtin_run.flight_time_s
    assert toy_run.per_item_mah == builtin_run.per_item_mah
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and sitl_processes(str(tmp_path)):
        time.sleep(0.1)
    assert sitl_processes(str(tmp_path)) == [], "SITL processes left behind"
