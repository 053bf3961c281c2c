"""Benchmark group `physics`: speed of the JSBSim vehicle and its two headline flight figures.

`cpsdiff bench --only physics` prints:

* physics.steps_per_s      Vehicle.step calls per second (JSBSim run + state), hovering
* physics.realtime_factor  simulated seconds per wall second at the vehicle's physics rate
* physics.hover_throttle   ESC command holding altitude (measured with an altitude-hold loop)
* physics.thrust_to_weight static thrust at full throttle over weight (thrust stand)

The helpers `hover_throttle` and `fly_altitude_hold` are also used by the tests.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Iterator

from aircraft.geo import Home

if TYPE_CHECKING:  # pragma: no cover
    from harness.benchmarks.registry import Figure
    from aircraft.vehicle import Vehicle

# PX4's default SITL home (Zurich), 488 m AMSL: a typical field elevation, not sea level.
BENCH_HOME = Home(47.397742, 8.545594, 488.0)


def fly_altitude_hold(v: "Vehicle", alt_m: float, seconds: float, *, base: float | None = None,
                      diff: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> float:
    """Fly `seconds` with equal collective from a PI altitude hold (relative to home), plus `diff`.

    Returns the last collective command. Uses the true state (this is a test pilot, not an
    autopilot). `base` is the feed-forward collective (default: the vehicle's hover estimate).
    """
    u0 = v.hover_throttle_estimate if base is None else base
    integ = 0.0
    dt = v.dt
    c = u0
    d0, d1, d2, d3 = diff
    for _ in range(int(round(seconds / dt))):
        s = v.state
        err = alt_m + s.pos_ned[2]
        integ = min(2.0, max(-2.0, integ + err * dt))
        c = u0 + 0.10 * err + 0.15 * s.vel_ned[2] + 0.05 * integ
        v.step((c + d0, c + d1, c + d2, c + d3))
    return c


def hover_throttle(v: "Vehicle", alt_m: float = 5.0, climb_s: float = 8.0, average_s: float = 4.0) -> float:
    """Collective that holds `alt_m` in still air: mean command of the last `average_s` seconds."""
    fly_altitude_hold(v, alt_m, climb_s)
    total = 0.0
    n = int(round(average_s / v.dt))
    for _ in range(n):
        total += fly_altitude_hold(v, alt_m, v.dt)
    return total / n


def physics() -> Iterator["Figure"]:
    from harness.benchmarks.registry import Figure
    from aircraft.vehicle import Vehicle

    v = Vehicle(BENCH_HOME)
    hover = hover_throttle(v)
    cmd = (hover, hover, hover, hover)
    step = v.step
    n = 20000
    best = float("inf")
    for _ in range(3):
        v.reset()
        fly_altitude_hold(v, 5.0, 4.0, base=hover)     # airborne, so the timing is of flight, not rest
        t0 = time.perf_counter()
        for _ in range(n):
            step(cmd)
        best = min(best, time.perf_counter() - t0)
    steps_per_s = n / best
    yield Figure("physics.steps_per_s", steps_per_s, "steps/s")
    yield Figure("physics.realtime_factor", steps_per_s * v.dt, "x")
    yield Figure("physics.hover_throttle", hover, "0..1")
    yield Figure("physics.thrust_to_weight", Vehicle(BENCH_HOME).thrust_to_weight, "ratio")
