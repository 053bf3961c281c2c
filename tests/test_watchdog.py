"""The watchdog's set-up rule: late only when late on both the wall clock and the vehicle's clock."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

from harness.model import Status
from harness.flying.watchdog import Budgets, FlightError, Watchdog


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _gcs(sim_s: float, heard: float) -> SimpleNamespace:
    return SimpleNamespace(flight_started=False, view=SimpleNamespace(last_rx_wall=heard, sim_s=sim_s))


def test_setup_on_a_slow_vehicle_clock_is_not_late():
    wall = Clock()
    dog = Watchdog(Budgets(setup_s=60.0, stall_s=10.0, wall_time_s=600.0), 100.0, None, lambda: None, wall,
                   lambda: False)
    dog(_gcs(0.0, 0.0))                      # nothing heard yet
    for k in range(1, 30):                   # 290 wall seconds, the vehicle clock at a fifth of that
        wall.t = 10.0 * k
        dog(_gcs(2.0 * k, wall.t))
    wall.t = 300.0
    with pytest.raises(FlightError) as late:  # now over on both clocks
        dog(_gcs(63.0, wall.t))
    assert late.value.status is Status.TIMEOUT and "vehicle's clock" in late.value.reason


def test_a_vehicle_that_never_speaks_meets_the_wall_budget_not_stall():
    wall = Clock()
    dog = Watchdog(Budgets(setup_s=60.0, stall_s=2.0, wall_time_s=120.0), 100.0, None, lambda: None, wall,
                   lambda: False)
    wall.t = 100.0
    dog(_gcs(0.0, 0.0))                      # silent for 100 s while starting: neither stuck nor late
    wall.t = 121.0
    with pytest.raises(FlightError) as late:
        dog(_gcs(0.0, 0.0))
    assert late.value.status is Status.TIMEOUT and "wall-time" in late.value.reason


def test_silence_after_speaking_is_stuck():
    wall = Clock()
    dog = Watchdog(Budgets(setup_s=60.0, stall_s=2.0, wall_time_s=600.0), 100.0, None, lambda: None, wall,
                   lambda: False)
    dog(_gcs(1.0, 0.5))
    wall.t = 3.0
    with pytest.raises(FlightError) as stuck:
        dog(_gcs(1.0, 0.5))
    assert stuck.value.status is Status.STUCK
