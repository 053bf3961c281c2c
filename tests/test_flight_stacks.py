"""Closed-loop tests of the two built-in flight stacks, in process: Vehicle + Sensors + Estimator + stack.

No MAVLink: missions are given to the stacks as NavItems (ArduPilot numbering from 1, PX4 from 0),
and the battery figure is the paper's model applied to the stacks' own outputs (5100 mAh pack,
50 A at 100 % duty, duty = mean over motors of (pwm - 1000) / 1000, mAh = sum I dt / 3.6).
"""
from __future__ import annotations

import math
import time

import pytest

from aircraft.geo import Home
from aircraft.sensors import Sensors
from aircraft.vehicle import Vehicle
from sitl.arducopter.motors import ardupilot_mix
from sitl.arducopter.stack import ArduCopterStack
from sitl.control.mathutil import sqrt_controller
from sitl.control.scurve import SCurve, advance_legs
from sitl.control.velsmooth import VelocitySmoothing
from sitl.core import Estimate, LandedState, MissionState, NavItem
from sitl.estimator import Estimator
from sitl.px4.control_allocator import Px4Allocator
from sitl.px4.stack import Px4Stack

HOME = Home(47.397742, 8.545594, 488.0)
TAKEOFF, WAYPOINT, LOITER_TIME, RTL, LAND, CHANGE_SPEED = 22, 16, 19, 20, 21, 178


def make_stack(family: str):
    return ArduCopterStack() if family == "arducopter" else Px4Stack()


def mission(family: str, spec: list[tuple]) -> list[NavItem]:
    """spec: (command, north, east, up, param1[, param2]); north/east None = no position."""
    base = 1 if family == "arducopter" else 0
    out = []
    for i, s in enumerate(spec):
        cmd, n, e, up, p1 = s[:5]
        p2 = s[5] if len(s) > 5 else 0.0
        has = n is not None
        out.append(NavItem(base + i, cmd, n or 0.0, e or 0.0, up, has, p1, p2))
    return out


def fly(family: str, spec: list[tuple], *, seed: int = 1, t_max: float = 600.0, params=None) -> dict:
    """Fly a mission from the ground to disarm (or t_max); returns figures of the flight."""
    stack = make_stack(family)
    for k, v in (params or {}).items():
        assert stack.set_param(k, v)
    veh = Vehicle(HOME)
    est = Estimator(HOME, Sensors(seed))
    dt = veh.dt
    state = veh.state
    stack.update(est.update(state), dt)
    stack.set_mission(mission(family, spec))
    if family == "arducopter":
        assert stack.set_mode("GUIDED")[0]
        assert stack.arm()[0]
        assert stack.start_mission(0)[0]
    else:
        assert stack.start_mission(0)[0]
    motors = (0.0, 0.0, 0.0, 0.0)
    mah = 0.0
    t = 0.0
    max_tilt = 0.0
    reached: list[int] = []
    texts: list[str] = []
    touchdowns = 0
    was_air = False
    air_s = 0.0
    max_sink_at_touch = 0.0
    arm_t = None
    disarm_t = None
    k_mah = 50.0 * dt / 3.6
    stack_s = 0.0
    n = 0
    while t < t_max:
        state = veh.step(motors)
        e = est.update(state)
        c0 = time.perf_counter()
        motors = stack.update(e, dt)
        stack_s += time.perf_counter() - c0
        n += 1
        t = state.time_s
        pwm_duty = 0.0
        for m in motors:
            pwm = 1000.0 + 1000.0 * m
            pwm_duty += (pwm - 1000.0) / 1000.0
        mah += k_mah * pwm_duty * 0.25
        if stack.armed and arm_t is None:
            arm_t = t
        if not state.on_ground:
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(state.euler[0]) * math.cos(state.euler[1])))))
            max_tilt = max(max_tilt, tilt)
            air_s += dt
            if air_s > 0.5:                # a flight, not the legs' rebound of a few mm at touchdown
                was_air = True
            max_sink = state.vel_ned[2]
        else:
            air_s = 0.0
        if state.on_ground and was_air:
            touchdowns += 1
            was_air = False
            max_sink_at_touch = max(max_sink_at_touch, max_sink)
        ev = stack.events
        if ev.reached or ev.texts:
            reached.extend(ev.reached)
            texts.extend(x for _, x in ev.texts)
            ev.clear()
        if arm_t is not None and not stack.armed:
            disarm_t = t
            break
    return {"mah": mah, "time": (disarm_t or t) - (arm_t or 0.0), "max_tilt": max_tilt, "reached": reached,
            "texts": texts, "state": state, "stack": stack, "touchdowns": touchdowns,
            "sink": max_sink_at_touch, "disarmed": disarm_t is not None, "us_per_update": stack_s / n * 1e6}


def check_normal_flight(r: dict) -> None:
    st = r["state"]
    assert r["disarmed"], f"still armed at the end: {r['texts'][-5:]}"
    assert r["max_tilt"] < 35.0, r["max_tilt"]
    assert st.on_ground
    assert abs(math.degrees(st.euler[0])) < 10 and abs(math.degrees(st.euler[1])) < 10, "tipped over"
    assert r["sink"] < 2.0, f"hard touchdown {r['sink']:.2f} m/s"
    assert r["stack"].mission_state == MissionState.COMPLETE


# ---------------------------------------------------------------------------------------- building blocks

def test_sqrt_controller_matches_linear_then_sqrt():
    assert sqrt_controller(0.1, 2.0, 4.0, 0.0) == pytest.approx(0.2)
    # beyond the linear region: sqrt(2 a (e - a / (2 p^2)))
    assert sqrt_controller(10.0, 2.0, 4.0, 0.0) == pytest.approx(math.sqrt(2 * 4.0 * (10.0 - 0.5)))
    # never overshoots the error within one step
    assert sqrt_controller(0.01, 100.0, 0.0, 0.01) == pytest.approx(1.0)


def test_scurve_leg_reaches_destination_within_limits():
    leg = SCurve()
    leg.calculate_track((0, 0, -20), (1000, 0, -20), 10.0, 2.5, 1.5, 2.5, 1.0, 1.0)
    assert leg.speed_max == pytest.approx(10.0)
    peak_a = 0.0
    t = 0.0
    while t < leg.t_end:
        p, v, a = leg.eval(t)
        assert v <= 10.0 + 1e-9
        peak_a = max(peak_a, abs(a))
        t += 0.05
    assert peak_a <= 2.5 + 1e-9
    assert leg.eval(leg.t_end)[0] == pytest.approx(1000.0)
    # a short leg never reaches cruise speed but still ends at rest at its end
    leg.calculate_track((0, 0, 0), (3, 0, 0), 10.0, 2.5, 1.5, 2.5, 1.0, 1.0)
    assert leg.speed_max < 2.0
    assert leg.eval(leg.t_end - 1e-9)[0] == pytest.approx(3.0, abs=1e-6)


def test_scurve_ramps_jerk_as_raised_cosines_within_the_snap():
    snap = 1.0 * math.pi / (2.0 * 0.15) * 0.5        # WPNAV_JERK 1, ATC_INPUT_TC 0.15 (calc_scurve_jerk_and_snap)
    for length in (0.05, 3.0, 20.0, 100.0):
        plain, cos = SCurve(), SCurve()
        plain.calculate_track((0, 0, -20), (length, 0, -20), 10.0, 2.5, 1.5, 2.5, 1.0, 1.0)
        cos.calculate_track((0, 0, -20), (length, 0, -20), 10.0, 2.5, 1.5, 2.5, 1.0, 1.0, snap)
        assert cos.t_end > plain.t_end                # the ramps cost time on every leg
        dt = 1e-3
        t, prev_a, prev_j = dt, 0.0, 0.0
        while t < cos.t_end:
            p, v, a = cos.eval(t)
            j = (a - prev_a) / dt
            assert abs(j) <= 1.0 + 1e-6 and v <= 10.0 + 1e-9 and abs(a) <= 2.5 + 1e-9
            if t > 2 * dt:
                assert abs(j - prev_j) <= snap * dt * 1.01 + 1e-9    # no step in jerk
            prev_a, prev_j = a, j
            t += dt
        end = cos.eval(cos.t_end - 1e-9)
        assert end[0] == pytest.approx(length, abs=1e-6) and abs(end[1]) < 1e-6
    # a 20 m leg from rest to rest as ArduCopter plans it: top speed 4.43 m/s, 9.04 s
    cos.calculate_track((0, 0, 0), (20, 0, 0), 10.0, 2.5, 1.5, 2.5, 1.0, 1.0, snap)
    assert cos.speed_max == pytest.approx(4.426, abs=1e-3) and cos.t_end == pytest.approx(9.037, abs=1e-3)


def test_scurve_blends_straight_waypoints_without_slowing_and_slows_at_corners():
    def min_speed(turn):
        a, b, p = SCurve(), SCurve(), SCurve()
        a.calculate_track((0, 0, -20), (100, 0, -20), 10, 2.5, 1.5, 2.5, 1.0, 1.0)
        b.calculate_track((100, 0, -20), (100 + 100 * math.cos(turn), 100 * math.sin(turn), -20), 10, 2.5, 1.5,
                          2.5, 1.0, 1.0)
        vmin = 99.0
        while True:
            acc, done = advance_legs(p, a, b, 2.0, 5.0, True, 0.01)
            if a.time > a.t_decel_start:
                vmin = min(vmin, math.hypot(acc[3], acc[4]))
            if done:
                return vmin
    assert min_speed(0.0) == pytest.approx(10.0, abs=1e-6)
    v90 = min_speed(math.pi / 2)
    assert 0.5 < v90 < 6.0


def test_velocity_smoothing_reaches_setpoint_without_overshoot():
    ax = VelocitySmoothing()
    ax.max_jerk, ax.max_accel, ax.max_vel = 4.0, 3.0, 12.0
    top = 0.0
    for _ in range(400):
        ax.update_traj(0.02)
        ax.update_durations(5.0)
        top = max(top, ax.v)
        assert abs(ax.a) <= 3.0 + 1e-9
    assert ax.v == pytest.approx(5.0, abs=1e-6)
    assert top <= 5.0 + 1e-3


def test_mixers_keep_outputs_in_range_and_prioritise_attitude():
    out = [0.0] * 4
    ardupilot_mix(0.95, 0.8, 0.0, 0.5, 0.95, 0.2, out)
    assert all(-1e-9 <= m <= 1.0 + 1e-9 for m in out)
    assert out[1] - out[0] > 0.3            # roll still commanded at full throttle
    alloc = Px4Allocator((0.1515, -0.1515, 0.1515, -0.1515), (0.245, -0.1875, -0.245, 0.1875),
                         (0.05, 0.05, -0.05, -0.05))
    alloc.allocate(0.0, 0.9, 0.3, 0.95, out)
    assert all(0.0 <= m <= 1.0 for m in out)
    assert out[0] + out[2] > out[1] + out[3]     # nose up: front motors higher


# ---------------------------------------------------------------------------------------- commands

def test_arducopter_arming_rules_and_params():
    s = ArduCopterStack()
    s.set_mission(mission("arducopter", [(TAKEOFF, None, None, 10, 0)]))
    assert s.set_mode("AUTO")[0]
    ok, why = s.arm()
    assert not ok and "armable" in why
    assert s.set_mode("GUIDED")[0] and s.arm()[0]
    assert not s.active                       # armed idle on the ground waiting
    assert s.set_param("WPNAV_SPEED", 500.0) and s.copter.wp.wp_speed == pytest.approx(5.0)
    assert not s.set_param("NOPE", 1.0)
    assert s.disarm()[0] and not s.armed


def test_px4_mission_start_arms_and_numbering():
    s = Px4Stack()
    assert not s.start_mission(0)[0]          # no mission
    s.set_mission(mission("px4", [(TAKEOFF, None, None, 10, 0), (LAND, None, None, 0, 0)]))
    assert s.mission_state == MissionState.NOT_STARTED and s.mission_seq == 0
    assert s.start_mission(0)[0]
    assert s.armed and s.mode == "AUTO.MISSION" and s.active
    assert s.set_param("MPC_XY_CRUISE", 8.0) and s.m.triplet.cruise == 8.0


# ---------------------------------------------------------------------------------------- flights

SQUARE = [(TAKEOFF, None, None, 10, 0), (WAYPOINT, 40, 0, 10, 0), (WAYPOINT, 40, 40, 10, 0),
          (WAYPOINT, 0, 40, 10, 0), (WAYPOINT, 0, 0, 10, 0), (LOITER_TIME, 0, 0, 10, 5), (LAND, None, None, 0, 0)]


@pytest.mark.parametrize("family", ["arducopter", "px4"])
def test_square_loiter_land_disarm(family):
    r = fly(family, SQUARE, t_max=200)
    check_normal_flight(r)
    base = 1 if family == "arducopter" else 0
    expected = list(range(base, base + 6)) + ([base + 6] if family == "px4" else [])
    assert r["reached"] == expected          # ArduCopter disarms in the final LAND without a reached
    st = r["state"]
    assert math.hypot(st.pos_ned[0], st.pos_ned[1]) < 4.0
    assert r["stack"].landed_state == LandedState.ON_GROUND and not r["stack"].active


@pytest.mark.parametrize("family", ["arducopter", "px4"])
def test_land_then_takeoff_in_one_mission(family):
    spec = [(TAKEOFF, None, None, 8, 0), (WAYPOINT, 25, 0, 8, 0), (LAND, None, None, 0, 0),
            (TAKEOFF, None, None, 8, 0), (WAYPOINT, 0, 0, 8, 0), (LAND, None, None, 0, 0)]
    r = fly(family, spec, t_max=200)
    check_normal_flight(r)
    base = 1 if family == "arducopter" else 0
    assert base + 2 in r["reached"] and base + 4 in r["reached"]   # the first LAND and the second WP
    assert r["touchdowns"] == 2
    st = r["state"]
    # a LAND without position lands where the vehicle is when the item starts: ArduCopter reaches a
    # stopping waypoint within WPNAV_RADIUS (2 m), PX4 within NAV_ACC_RAD (10 m)
    limit = 4.0 if family == "arducopter" else 12.0
    assert math.hypot(st.pos_ned[0], st.pos_ned[1]) < limit


@pytest.mark.parametrize("family", ["arducopter", "px4"])
def test_same_seed_same_energy(family):
    spec = [(TAKEOFF, None, None, 5, 0), (WAYPOINT, 10, 5, 5, 0), (LAND, None, None, 0, 0)]
    a = fly(family, spec, seed=7, t_max=80)
    b = fly(family, spec, seed=7, t_max=80)
    assert a["disarmed"]
    assert abs(a["mah"] - b["mah"]) < 1e-9
    c = fly(family, spec, seed=8, t_max=80)
    assert c["mah"] != a["mah"]                   # the seed does reach the flight


FIG3 = {
    "horizontal": [(TAKEOFF, None, None, 20, 0), (WAYPOINT, 1000, 0, 20, 0), (LAND, None, None, 0, 0)],
    "zigzag": [(TAKEOFF, None, None, 20, 0)] + [(WAYPOINT, 100.0 * k, 60.0 if k % 2 else 0.0, 20, 0)
                                               for k in range(1, 7)] + [(LAND, None, None, 0, 0)],
}


@pytest.fixture(scope="module")
def fig3():
    return {(name, fam): fly(fam, spec, t_max=600) for name, spec in FIG3.items()
            for fam in ("arducopter", "px4")}


def test_fig3_missions_complete_and_differ(fig3):
    print("\nFig. 3 missions (paper energy model from the stacks' PWM):")
    print(f"{'mission':<12}{'stack':<12}{'mAh':>10}{'time s':>9}{'max tilt':>10}{'us/update':>11}")
    for (name, fam), r in sorted(fig3.items()):
        print(f"{name:<12}{fam:<12}{r['mah']:>10.1f}{r['time']:>9.1f}{r['max_tilt']:>10.1f}{r['us_per_update']:>11.1f}")
        check_normal_flight(r)
    diffs = {}
    for name in FIG3:
        a, b = fig3[(name, "arducopter")]["mah"], fig3[(name, "px4")]["mah"]
        diffs[name] = abs(a - b) / min(a, b)
        print(f"{name}: diff {100 * diffs[name]:.1f} %")
    assert max(diffs.values()) > 0.05
    # both flew the whole way out: the far end of the horizontal mission is 1 km north
    for fam in ("arducopter", "px4"):
        st = fig3[("horizontal", fam)]["state"]
        assert st.pos_ned[0] > 985.0


def _run_until(stack, veh, est, until, t_max):
    motors = (0.0, 0.0, 0.0, 0.0)
    state = veh.state
    top = 0.0
    while state.time_s < t_max:
        state = veh.step(motors)
        motors = stack.update(est.update(state), veh.dt)
        top = max(top, -state.pos_ned[2])
        if until(state):
            break
    stack.events.clear()
    return state, top


@pytest.mark.parametrize("family", ["arducopter", "px4"])
def test_rtl_climbs_returns_and_lands(family):
    stack = make_stack(family)
    veh = Vehicle(HOME)
    est = Estimator(HOME, Sensors(3))
    stack.update(est.update(veh.state), veh.dt)
    stack.set_mission(mission(family, [(TAKEOFF, None, None, 10, 0), (WAYPOINT, 60, 30, 10, 0),
                                       (LOITER_TIME, 60, 30, 10, 100)]))
    if family == "arducopter":
        stack.set_mode("GUIDED")
        stack.arm()
    assert stack.start_mission(0)[0]
    _run_until(stack, veh, est, lambda s: s.time_s > 30.0, 40.0)
    assert stack.rtl()[0]
    assert stack.mission_state == MissionState.PAUSED or family == "px4"
    state, top = _run_until(stack, veh, est, lambda s: not stack.armed, 200.0)
    assert not stack.armed and state.on_ground
    assert math.hypot(state.pos_ned[0], state.pos_ned[1]) < 3.0
    # RTL_ALT 15 m (ArduCopter) vs RTL_RETURN_ALT 30 m (PX4's multicopter default, rc.mc_defaults)
    assert top == pytest.approx(15.0 if family == "arducopter" else 30.0, abs=1.0)


@pytest.mark.parametrize("family", ["arducopter", "px4"])
def test_takeoff_command_hold_then_land(family):
    stack = make_stack(family)
    veh = Vehicle(HOME)
    est = Estimator(HOME, Sensors(4))
    stack.update(est.update(veh.state), veh.dt)
    if family == "arducopter":
        assert stack.set_mode("GUIDED")[0] and stack.arm()[0] and stack.takeoff(6.0)[0]
    else:
        assert stack.takeoff(6.0)[0] and stack.arm()[0]
    state, _ = _run_until(stack, veh, est, lambda s: False, 20.0)
    assert -state.pos_ned[2] == pytest.approx(6.0, abs=0.7)
    assert stack.landed_state == LandedState.IN_AIR and stack.active
    assert stack.set_mode("BRAKE" if family == "arducopter" else "POSCTL")[0]
    state, _ = _run_until(stack, veh, est, lambda s: False, 25.0)
    assert stack.land()[0]
    state, _ = _run_until(stack, veh, est, lambda s: not stack.armed, 60.0)
    assert not stack.armed and state.on_ground


class _PlainSensors:
    """A sensor model without the bare-tuple readings or gps_due_s, whose GPS sometimes has no 3D fix."""

    def __init__(self, seed: int) -> None:
        self._s = Sensors(seed)
        self.fixes = 0

    def imu(self, state):
        return self._s.imu(state)

    def baro(self, state):
        return self._s.baro(state)

    def gps(self, state):
        g = self._s.gps(state)
        if g is not None:
            self.fixes += 1
            if self.fixes % 3 == 0:
                g.fix_type = 2
        return g


def test_px4_flies_a_climbing_leg_as_a_straight_line():
    """One 3D direction within both speed limits: the climb and the distance progress together."""
    stack = Px4Stack()
    veh = Vehicle(HOME)
    est = Estimator(HOME, Sensors(1))
    dt = veh.dt
    stack.update(est.update(veh.state), dt)
    stack.set_mission(mission("px4", [(TAKEOFF, None, None, 10.0, 0.0), (WAYPOINT, 30.0, 0.0, 20.0, 1.0),
                                      (LAND, None, None, 0.0, 0.0)]))
    assert stack.start_mission(0)[0]
    motors = (0.0, 0.0, 0.0, 0.0)
    start = None
    worst = 0.0
    while veh.state.time_s < 120.0:
        motors = stack.update(est.update(veh.step(motors)), dt)
        ev = stack.events
        if 0 in ev.reached and start is None:
            start = veh.state.pos_ned
        if 1 in ev.reached:
            break
        ev.clear()
        if start is not None:
            n, _, d = veh.state.pos_ned
            fn = (n - start[0]) / (30.0 - start[0])
            fz = (start[2] - d) / (20.0 + start[2])
            if 0.1 < fn < 0.9:
                worst = max(worst, abs(fn - fz))
    assert start is not None and worst < 0.15, worst


def test_px4_reports_pwm_1001_while_spooling_up_only():
    """Armed at zero thrust for COM_SPOOLUP_TIME: 0.001 (PWM 1001) as PX4 SITL reports; 0 disarmed."""
    stack = Px4Stack()
    veh = Vehicle(HOME)
    est = Estimator(HOME, Sensors(1))
    dt = veh.dt
    assert stack.update(est.update(veh.state), dt) == (0.0, 0.0, 0.0, 0.0)
    stack.set_mission(mission("px4", [(TAKEOFF, None, None, 5.0, 0.0), (LAND, None, None, 0.0, 0.0)]))
    assert stack.start_mission(0)[0]
    motors = (0.0, 0.0, 0.0, 0.0)
    seen = []
    while veh.state.time_s < 0.9:                       # COM_SPOOLUP_TIME 1 s
        motors = stack.update(est.update(veh.step(motors)), dt)
        seen.append(motors)
    assert all(m == (0.001, 0.001, 0.001, 0.001) for m in seen[1:])
    while veh.state.time_s < 3.0:                       # then the ramp: thrust rises
        motors = stack.update(est.update(veh.step(motors)), dt)
    assert min(motors) > 0.05


def test_px4_hover_thrust_update_moves_the_integrator_not_the_thrust():
    """A new hover thrust estimate does not step the thrust (PositionControl::updateHoverThrust)."""
    stack = Px4Stack()
    veh = Vehicle(HOME)
    est = Estimator(HOME, Sensors(1))
    dt = veh.dt
    stack.update(est.update(veh.state), dt)
    stack.set_mission(mission("px4", [(TAKEOFF, None, None, 10.0, 0.0), (LOITER_TIME, 0.0, 0.0, 10.0, 30.0),
                                      (LAND, None, None, 0.0, 0.0)]))
    assert stack.start_mission(0)[0]
    motors = (0.0, 0.0, 0.0, 0.0)
    while veh.state.time_s < 25.0:                      # hovering at 10 m
        motors = stack.update(est.update(veh.step(motors)), dt)
    pc, hte = stack.m.pos_control, stack.m.hover
    update = hte.update

    def jump(*args):
        update(*args)
        hte.hover += 0.05                               # the estimate moves by 0.05 in one step
    hte.update = jump
    thrust, hover, vi = pc.thrust, hte.hover, pc.vel_int[2]
    ticks = stack.nav_ticks
    while stack.nav_ticks == ticks:
        motors = stack.update(est.update(veh.step(motors)), dt)
    assert hte.hover == pytest.approx(hover + 0.05, abs=0.01)
    assert abs(pc.thrust - thrust) < 0.01               # not 0.05: the integrator took the change
    assert pc.vel_int[2] > vi + 0.5                      # down: less acceleration from the larger hover thrust


def test_the_c_estimator_is_the_python_one_bit_for_bit() -> None:
    """sitl/_estimator.c against Estimator.update's Python on flown states: GPS fixes, a reset, the sensor
    model's bare readings or its sample objects (no gps_due_s, 2D fixes); every field's bits."""
    import random

    from sitl import estimator as estimator_module
    if estimator_module._estimator is None:
        pytest.skip("sitl/_estimator.c not built (make setup builds it where a C compiler is)")
    veh = Vehicle(HOME)
    rnd = random.Random(2)
    states = [veh.step((0.0,) * 4 if i < 100 else tuple(0.6 + rnd.uniform(-0.05, 0.08) for _ in range(4)))
              for i in range(2400)]
    states.insert(500, states[499])                        # a repeated state: dt 0

    def bits(e) -> list:
        return [tuple(y.hex() for y in x) if isinstance(x, tuple) else x.hex()
                for x in (e.time_s, e.pos_ned, e.vel_ned, e.quat, e.euler, e.gyro, e.accel_body)]

    for make in (Sensors, _PlainSensors):
        c, py = Estimator(HOME, make(5), compiled=True), Estimator(HOME, make(5), compiled=False)
        assert c.compiled and not py.compiled
        for i, s in enumerate(states):
            if i == 1500:
                c.reset()
                py.reset()
            assert bits(c.update(s)) == bits(py.update(s)), (make.__name__, i)
            assert repr(c.last_gps) == repr(py.last_gps)
        assert c.last_gps is not None
    truth = Estimator(HOME)                                # no sensors: the truth, in Python
    assert not truth.compiled and truth.update(states[-1]).pos_ned == states[-1].pos_ned


def _closed_loop(stack, family: str, steps: int = 16000) -> tuple[list, object, Estimate]:
    """A take-off, two legs and a landing flown by `stack` against the Python vehicle and estimator:
    every motor command's bits, the stack, the last estimate (for the C-against-Python tests)."""
    spec = [(TAKEOFF, None, None, 10.0, 0.0), (WAYPOINT, 40.0, 0.0, 10.0, 0.0), (WAYPOINT, 40.0, 30.0, 15.0, 0.0),
            (LAND, None, None, 0.0, 0.0)]
    veh, est = Vehicle(HOME, compiled=False), Estimator(HOME, Sensors(3), compiled=False)
    stack.update(est.update(veh.state), veh.dt)
    stack.set_mission(mission(family, spec))
    if family == "arducopter":
        assert stack.set_mode("GUIDED")[0]
    assert stack.arm()[0] and stack.start_mission(0)[0]
    motors, out, up = (0.0,) * 4, [], 0.0
    for _ in range(steps):
        state = veh.step(motors)
        e = est.update(state)
        motors = stack.update(e, veh.dt)
        out.append(tuple(m.hex() for m in motors))
        up = max(up, -state.pos_ned[2])
    assert up > 9.0                                        # it flew the mission's legs
    return out, stack, e


def test_the_c_px4_rate_loop_is_the_python_one_bit_for_bit() -> None:
    """sitl/px4/_px4rate.c against sitl/px4/mc_rate_control.py with control_allocator.py, and against
    mc_att_control.py: a whole closed-loop flight with every motor command compared, then random rate
    setpoints and thrusts that saturate the allocation (the integrators and saturation flags compared
    after each step), then random attitudes, setpoints (opposite thrust axes among them) and yaw rates
    through the attitude controller."""
    import random

    from sitl.px4 import stack as stack_module
    if stack_module._px4rate is None:
        pytest.skip("sitl/px4/_px4rate.c not built (make setup builds it where a C compiler is)")
    (motors_c, c, _), (motors_py, py, _) = (_closed_loop(Px4Stack(compiled=k), "px4") for k in (True, False))
    assert c._c_rate is not None and py._c_rate is None and motors_c == motors_py
    assert c.m.att_control._c is not None and py.m.att_control._c is None
    rnd = random.Random(4)
    c.m.land.landed = py.m.land.landed = False
    c.m.takeoff.airborne = py.m.takeoff.airborne = True
    saturated = 0
    for i in range(3000):
        sp = tuple(rnd.uniform(-8.0, 8.0) for _ in range(3))
        gyro = tuple(rnd.uniform(-6.0, 6.0) for _ in range(3))
        thrust = rnd.choice((rnd.uniform(0.0, 1.0), rnd.uniform(0.9, 1.0), rnd.uniform(0.0, 0.05)))
        for s in (c, py):
            s.m.att_control.rate_sp, s.m.rate_control.gyro, s.m.pos_control.thrust = sp, gyro, thrust
        a, b = c._rate_and_allocate(0.0025), py._rate_and_allocate(0.0025)
        assert [x.hex() for x in a] == [x.hex() for x in b], i
        assert [x.hex() for x in c.m.rate_control.integral] == [x.hex() for x in py.m.rate_control.integral], i
        ca, pa = c.m.allocator, py.m.allocator
        assert ca.sat_pos == pa.sat_pos and ca.sat_neg == pa.sat_neg, i
        saturated += any(ca.sat_pos) or any(ca.sat_neg)
    assert saturated > 100

    def unit_quat() -> tuple[float, float, float, float]:
        q = [rnd.gauss(0.0, 1.0) for _ in range(4)]
        n = math.sqrt(sum(x * x for x in q))
        return tuple(x / n for x in q)

    for i in range(3000):                                  # the 200 Hz attitude controller
        q, q_sp = unit_quat(), unit_quat() if i % 50 else (1.0, 0.0, 0.0, 0.0)
        if i % 7 == 0:
            q_sp = (q[0], -q[1], -q[2], q[3])                # near-opposite thrust axes
        ys = rnd.choice((0.0, rnd.uniform(-3.0, 3.0)))
        c.m.att_control.update(q, q_sp, ys)
        py.m.att_control.update(q, q_sp, ys)
        assert [x.hex() for x in c.m.att_control.rate_sp] == [x.hex() for x in py.m.att_control.rate_sp], i


def test_the_c_arducopter_attitude_is_the_python_one_bit_for_bit() -> None:
    """sitl/arducopter/_acatt.c against sitl/arducopter/attitude.py's and motors.py's Python: a whole
    closed-loop flight with every motor command compared, then random attitude targets, yaw errors
    beyond +-pi (the wrap) and rates that saturate the square-root controllers (the rate targets, the
    rate controller's outputs and the shaped attitude compared), then saturating roll, pitch, yaw and
    throttle demands through the mixer, with and without thrust linearisation (the motors, the limit
    flags, the mixer's outputs)."""
    import random

    from sitl.arducopter import attitude as attitude_module
    if attitude_module._acatt is None:
        pytest.skip("sitl/arducopter/_acatt.c not built (make setup builds it where a C compiler is)")
    (motors_c, c, e), (motors_py, py, _) = (_closed_loop(ArduCopterStack(compiled=k), "arducopter")
                                             for k in (True, False))
    c, py = c.copter, py.copter
    assert c.att._c is not None and py.att._c is None and c.motors._c is not None and py.motors._c is None
    assert motors_c == motors_py
    rnd = random.Random(6)
    for i in range(3000):
        roll, pitch = rnd.uniform(-0.8, 0.8), rnd.uniform(-0.8, 0.8)
        yaw = rnd.uniform(-3.0 * math.pi, 3.0 * math.pi)
        rate = rnd.uniform(-2.0, 2.0)
        a, b = (s.att.update(roll, pitch, yaw, rate, e.quat, 0.0025) for s in (c, py))
        assert [x.hex() for x in a] == [x.hex() for x in b], i
        assert [x.hex() for x in c.att.euler + c.att.rate] == [x.hex() for x in py.att.euler + py.att.rate], i
        a, b = (s.rate.update(t, e.gyro, False, i % 3 == 0, 0.0025) for s, t in ((c, a), (py, b)))
        assert [x.hex() for x in a] == [x.hex() for x in b], i
    # the motor output (ardupilot_mix, the clip, the thrust linearisation) on saturating demands
    limited = 0
    for i in range(4000):
        demand = tuple(rnd.uniform(-1.0, 1.0) for _ in range(3))
        thr, mix, hover = rnd.uniform(-0.1, 1.1), rnd.uniform(0.1, 0.9), rnd.uniform(0.2, 0.6)
        for s in (c, py):
            s.motors.thr_hover = hover
            if i == 2000:                                  # no thrust linearisation (MOT_THST_EXPO 0)
                s.motors.expo_k = None
        a, b = (s.motors.output(thr, *demand, mix) for s in (c, py))
        assert [x.hex() for x in a] == [x.hex() for x in b], i
        assert c.motors.limits == py.motors.limits, i
        assert [x.hex() for x in c.motors.out] == [x.hex() for x in py.motors.out], i
        limited += any(c.motors.limits)
    assert limited > 500


def test_the_c_pid_is_the_python_one_bit_for_bit() -> None:
    """sitl/control/_pid.c against sitl/control/pid.py: random targets, measurements and limit flags through
    every filter and gain setting (no I, IMAX, int gains), dt changes and dt 0, resets with and without
    an integrator; the output and every attribute compared by bits."""
    import random

    from sitl.arducopter import copter as copter_module
    from sitl.control import pid as pid_module
    from sitl.control.pid import PID
    if copter_module._pid is None:
        pytest.skip("sitl/control/_pid.c not built (make setup builds it where a C compiler is)")
    CPID = copter_module._pid.PID
    assert CPID is not PID
    assert ArduCopterStack().copter.pid_cls is CPID and ArduCopterStack(compiled=False).copter.pid_cls is PID
    names = list(PID.__slots__)
    rnd = random.Random(8)

    def bits(p) -> list:                                   # the Python class keeps int gains as given
        return [(n, v if isinstance(v, bool) else float(v).hex()) for n in names for v in (getattr(p, n),)]

    settings = [dict(kp=0, ki=0, kd=0, imax=0), dict(kp=0.135, ki=0.135, kd=0.0036, imax=0.5, ff=0.02,
                flt_t_hz=20.0, flt_e_hz=0.0, flt_d_hz=20.0), dict(kp=2.0, ki=1.0, kd=0.5, imax=0.0, flt_e_hz=5.0)]
    for kw in settings:
        c, py = CPID(**kw), PID(**kw)
        for i in range(4000):
            if i % 997 == 0:
                k = rnd.choice((None, 0.3, -0.2))
                (c.reset(), py.reset()) if k is None else (c.reset(k), py.reset(k))
            if i % 1500 == 0:
                c.set_filters(10.0, 2.0, 40.0)
                py.set_filters(10.0, 2.0, 40.0)
            dt = rnd.choice((0.0025, 0.0025, 0.0025, 0.01, 0.0))
            args = (rnd.uniform(-3.0, 3.0), rnd.uniform(-3.0, 3.0), dt)
            limit = rnd.random() < 0.3
            a, b = (c.update(*args, limit), py.update(*args, limit)) if i % 2 else (c.update(*args), py.update(*args))
            assert a.hex() == float(b).hex() and bits(c) == bits(py), (kw, i)
    assert pid_module.PID is PID


@pytest.mark.parametrize("family", ["px4", "arducopter"])
def test_bench_loop_times_a_flight_of_the_built_in(family):
    """The `loop` bench group's flight takes off and times every step's three parts."""
    from harness.benchmarks.loop import RATE_HZ, time_parts

    phys, est, ctl, n = time_parts(family, 15.0)
    assert n == int(15.0 * RATE_HZ)          # still flying the square at 15 s: no early stop
    assert phys > 0.0 and est > 0.0 and ctl > 0.0
