"""Bench group `loop`: where a built-in's 400 Hz step goes, measured in process (no MAVLink, no shell).

Each built-in flies a 60 m square at 20 m (take-off, three legs, RTL) with the same objects a SITL
process makes (JSBSim vehicle at 400 Hz, sensors, estimator, flight stack), timing each part of
every step:

* `loop.<name>.physics_us`: Vehicle.step (ESC commands, JSBSim's run, the state read), per step;
* `loop.<name>.estimator_us`: the sensors and the estimator, per step;
* `loop.<name>.control_us`: the flight stack's update (its 50/100 Hz navigation averaged in), per step;
* `loop.<name>.bound_x`: the real-time factor these three allow (1 / (rate x their sum)): what a
  SITL process would reach if its lockstep shell, MAVLink streams and socket cost nothing;
* `loop.<name>.physics_bound_x`: the factor JSBSim alone allows (1 / (rate x physics_us)).

Set against `sitl.<name>.realtime_factor_cpu` (the whole process, in situ) they show which part
bounds the SITL's speed. Best of ROUNDS flights.
"""
from __future__ import annotations

import time
from typing import Iterator

from sitl.process import SitlOptions

RATE_HZ = SitlOptions.rate_hz       # the SITL process's step rate (400 Hz)
ROUNDS = 3
FLIGHT_S = 120.0
TAKEOFF, WAYPOINT, RTL = 22, 16, 20
SQUARE = ((TAKEOFF, None, None), (WAYPOINT, 60.0, 0.0), (WAYPOINT, 60.0, 60.0), (WAYPOINT, 0.0, 60.0),
          (RTL, None, None))


def _square(base: int) -> list:
    """The square as NavItems in a family's numbering (ArduPilot from 1, PX4 from 0)."""
    from sitl.core import NavItem

    out = []
    for i, (cmd, n, e) in enumerate(SQUARE):
        up = 0.0 if cmd == RTL else 20.0
        out.append(NavItem(base + i, cmd, n or 0.0, e or 0.0, up, n is not None, 0.0, 0.0))
    return out


def time_parts(name: str, seconds: float = FLIGHT_S) -> tuple[float, float, float, int]:
    """(physics, estimator, control) seconds summed over the steps of one flight (to disarm), and the step count."""
    from aircraft.sensors import Sensors
    from aircraft.vehicle import Vehicle
    from harness.benchmarks.aircraft import BENCH_HOME
    from sitl.estimator import Estimator
    from sitl.mavlink.family import FAMILIES
    from sitl.process import make_stack

    stack = make_stack(FAMILIES[name], BENCH_HOME, 0)
    vehicle = Vehicle(BENCH_HOME, rate_hz=RATE_HZ)
    estimator = Estimator(BENCH_HOME, Sensors(0))
    dt = vehicle.dt
    stack.update(estimator.update(vehicle.state), dt)
    stack.set_mission(_square(1 if name == "arducopter" else 0))
    if name == "arducopter":
        stack.set_mode("GUIDED")
        stack.arm()
    ok, why = stack.start_mission(0)
    if not ok:
        raise RuntimeError(f"bench loop: {name} refused the mission start: {why}")
    clock = time.perf_counter_ns
    motors = (0.0, 0.0, 0.0, 0.0)
    t_phys = t_est = t_ctl = 0
    n_max = int(round(seconds * RATE_HZ))
    step, update, control = vehicle.step, estimator.update, stack.update
    flew = False
    n = 0
    while n < n_max:
        n += 1
        a = clock()
        state = step(motors)
        b = clock()
        est = update(state)
        c = clock()
        motors = control(est, dt)
        d = clock()
        t_phys += b - a
        t_est += c - b
        t_ctl += d - c
        if not state.on_ground:
            flew = True
        elif flew and not stack.armed:
            break                        # landed and disarmed: a SITL's physics stops here too
    if not flew:
        raise RuntimeError(f"bench loop: {name} never took off")
    return t_phys / 1e9, t_est / 1e9, t_ctl / 1e9, n


def loop() -> Iterator:
    """Per-step cost of physics, estimator and control of each built-in, and the factors they allow."""
    from harness.benchmarks.registry import Figure

    for name in ("arducopter", "px4"):
        best = None
        for _ in range(ROUNDS):
            phys, est, ctl, n = time_parts(name)
            if best is None or phys + est + ctl < sum(best[:3]):
                best = (phys, est, ctl, n)
        phys, est, ctl, n = best
        yield Figure(f"loop.{name}.physics_us", phys / n * 1e6, "us/step")
        yield Figure(f"loop.{name}.estimator_us", est / n * 1e6, "us/step")
        yield Figure(f"loop.{name}.control_us", ctl / n * 1e6, "us/step")
        yield Figure(f"loop.{name}.bound_x", n / RATE_HZ / (phys + est + ctl), "x")
        yield Figure(f"loop.{name}.physics_bound_x", n / RATE_HZ / phys, "x")
