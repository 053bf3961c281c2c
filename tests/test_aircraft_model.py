"""The JSBSim IRIS+ through the real model: hover, thrust, rest, fall, rotations, wind, gust, reset."""
from __future__ import annotations

import math

import pytest

from harness.benchmarks.aircraft import BENCH_HOME, fly_altitude_hold, hover_throttle
from aircraft.geo import Home
from aircraft.vehicle import Vehicle
from aircraft.wind import Gust, Wind, from_direction_to_ned

G = 9.80665
FT = 0.3048
OFF = (0.0, 0.0, 0.0, 0.0)

# Asymmetric ("wide", front arms wider than rear) IRIS+ frame: lateral arms of the motors.
Y_FRONT, Y_REAR = 0.255, 0.195


@pytest.fixture
def vehicle() -> Vehicle:
    return Vehicle(BENCH_HOME)


def airborne(alt_m: float = 5.0) -> Vehicle:
    v = Vehicle(BENCH_HOME)
    fly_altitude_hold(v, alt_m, 8.0)
    return v


def test_hover_throttle_and_thrust_to_weight(vehicle: Vehicle) -> None:
    hover = hover_throttle(vehicle, alt_m=5.0)
    s = vehicle.state
    assert abs(-s.pos_ned[2] - 5.0) < 0.05 and abs(s.vel_ned[2]) < 0.02
    tw = vehicle.thrust_to_weight
    est = vehicle.hover_throttle_estimate
    print(f"\nIRIS+ at {BENCH_HOME.alt_m:.0f} m AMSL: hover throttle {hover:.4f} (analytic estimate {est:.4f}), "
          f"thrust-to-weight {tw:.3f}, hover current {sum(s.motor_current_a):.1f} A, "
          f"hover rpm {s.motor_rpm[0]:.0f}")
    assert 0.35 <= hover <= 0.65
    assert 1.8 <= tw <= 3.0
    assert abs(est - hover) < 0.01
    # the static thrust at the measured hover command carries the weight
    assert vehicle.static_thrust_n(hover) == pytest.approx(vehicle.mass_kg * G, rel=0.01)
    # a plausible electrical hover point for a 1.3 kg quad on 3S: ~5-6 A per motor, 4000-5000 rpm
    assert all(4.0 < i < 7.5 for i in s.motor_current_a)
    assert all(4000 < r < 5000 for r in s.motor_rpm)
    # the pack sees command x motor current (ideal ESCs): ~12 A, about 20 min on 80 % of 5100 mAh,
    # inside the 16-22 min 3DR quotes for the IRIS+
    pack = vehicle.battery_current_a
    minutes = 0.8 * 5.1 / pack * 60.0
    print(f"hover pack current {pack:.1f} A at {vehicle.battery_voltage_v:.1f} V: "
          f"{minutes:.0f} min on 80 % of 5100 mAh")
    assert pack == pytest.approx(sum(c * i for c, i in zip((hover,) * 4, s.motor_current_a)), rel=0.01)
    assert 16.0 <= minutes <= 22.0


def test_rests_on_the_ground_for_60_s_with_motors_off(vehicle: Vehicle) -> None:
    s0 = vehicle.state
    assert s0.time_s == 0.0 and s0.on_ground
    assert s0.pos_ned[0] == pytest.approx(0.0, abs=1e-6) and s0.pos_ned[1] == pytest.approx(0.0, abs=1e-6)
    assert -s0.pos_ned[2] == pytest.approx(vehicle.cg_height_m, abs=0.005)
    worst_pos = worst_vel = worst_att = 0.0
    for _ in range(int(60.0 / vehicle.dt)):
        s = vehicle.step(OFF)
        assert s.on_ground
        worst_pos = max(worst_pos, *(abs(a - b) for a, b in zip(s.pos_ned, s0.pos_ned)))
        worst_vel = max(worst_vel, *(abs(x) for x in s.vel_ned))
        worst_att = max(worst_att, abs(s.euler[0]), abs(s.euler[1]), abs(s.euler[2]))
    assert vehicle.time_s == pytest.approx(60.0)
    assert worst_pos < 1e-4          # no drift, no bounce (m)
    assert worst_vel < 1e-4
    assert worst_att < 1e-5
    ax, ay, az = s.accel_body
    assert abs(ax) < 0.01 and abs(ay) < 0.01 and az == pytest.approx(-G, abs=0.02)
    assert s.motor_rpm == OFF and s.motor_current_a == OFF


def test_falls_with_about_g_when_the_motors_stop() -> None:
    v = airborne(20.0)
    vz = []
    rpm = []
    for _ in range(int(1.0 / v.dt)):
        s = v.step(OFF)
        vz.append(s.vel_ned[2])
        rpm.append(s.motor_rpm[0])
    per_s = int(1.0 / v.dt)
    i25, i75 = per_s // 4, 3 * per_s // 4
    accel = (vz[i75] - vz[i25]) / 0.5
    print(f"\nfree fall: mean downward acceleration 0.25..0.75 s after cut-off {accel / G:.3f} g, "
          f"rpm {rpm[0]:.0f} -> {rpm[i25]:.0f} (0.25 s) -> {rpm[-1]:.0f} (1 s)")
    assert 0.85 * G < accel <= 1.0 * G
    assert rpm[i25] < 0.5 * rpm[0]                      # the propellers spin down
    assert abs(s.euler[0]) < 1e-4 and abs(s.euler[1]) < 1e-4
    assert not s.on_ground


def test_each_esc_input_drives_only_its_own_motor(vehicle: Vehicle) -> None:
    for i in range(4):
        vehicle.reset()
        cmd = [0.0] * 4
        cmd[i] = 0.3
        for _ in range(200):
            s = vehicle.step(cmd)
        for j in range(4):
            if j == i:
                assert s.motor_rpm[j] > 1500 and s.motor_current_a[j] > 0.5
            else:
                assert s.motor_rpm[j] == 0.0 and s.motor_current_a[j] == 0.0
    # out-of-range and NaN commands are clipped (NaN -> off)
    vehicle.reset()
    for _ in range(200):
        s = vehicle.step((2.0, -1.0, float("nan"), 1.0))
    assert s.motor_rpm[0] > 5000 and s.motor_rpm[3] > 5000
    assert s.motor_rpm[1] == 0.0 and s.motor_rpm[2] == 0.0
    vehicle.reset()
    for _ in range(200):
        clipped = vehicle.step((1.0, 0.0, 0.0, 1.0))
    assert clipped == s


def test_equal_commands_do_not_rotate(vehicle: Vehicle) -> None:
    for _ in range(int(3.0 / vehicle.dt)):
        s = vehicle.step((0.6, 0.6, 0.6, 0.6))
    assert -s.pos_ned[2] > 2.0                          # it took off
    assert max(abs(a) for a in s.euler) < 1e-5
    # the gyro sees only the earth's rotation (< 7.3e-5 rad/s)
    assert max(abs(w) for w in s.gyro) < 1e-4
    assert abs(s.pos_ned[0]) < 0.01 and abs(s.pos_ned[1]) < 0.01


def yaw_diff(a: float) -> tuple[float, float, float, float]:
    """Pure yaw on the wide frame: CCW motors (0 FR, 1 RL) +, CW motors (2 FL, 3 RR) -, with the
    rear pair scaled by Y_FRONT / Y_REAR so the roll moments of the unequal arms cancel."""
    r = a * Y_FRONT / Y_REAR
    return (a, r, -a, -r)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_yaw_differential_yaws_the_documented_way(sign: float) -> None:
    v = airborne()
    fly_altitude_hold(v, 5.0, 1.0, diff=yaw_diff(sign * 0.02))
    s = v.state
    # CCW propellers faster -> their reaction torque turns the body clockwise seen from above:
    # positive r (FRD), yaw to the right, heading increasing
    assert sign * s.gyro[2] > 0.2
    assert sign * s.euler[2] > 0.05
    assert abs(s.euler[0]) < 0.02 and abs(s.euler[1]) < 0.02


@pytest.mark.parametrize("axis,diff,index,sign", [
    ("roll", (-0.015, 0.015, 0.015, -0.015), 0, 1.0),    # left motors up: roll right (+)
    ("roll", (0.015, -0.015, -0.015, 0.015), 0, -1.0),   # right motors up: roll left
    ("pitch", (0.015, -0.015, 0.015, -0.015), 1, 1.0),   # front motors up: nose up (+)
    ("pitch", (-0.015, 0.015, -0.015, 0.015), 1, -1.0),  # rear motors up: nose down
])
def test_roll_and_pitch_differentials_tilt_the_documented_way(axis, diff, index, sign) -> None:
    v = airborne()
    fly_altitude_hold(v, 5.0, 0.3, diff=diff)
    s = v.state
    other = 1 - index
    assert sign * s.euler[index] > 0.03, axis
    assert sign * s.gyro[index] > 0.2, axis
    assert abs(s.euler[other]) < 0.1 * abs(s.euler[index])
    assert abs(s.euler[2]) < 0.01


def test_steady_wind_drifts_a_hovering_vehicle_downwind() -> None:
    wind = Wind(direction_deg=45.0, speed_mps=5.0)          # from the north-east: air goes south-west
    v = Vehicle(BENCH_HOME, wind=wind)
    wn, we = from_direction_to_ned(45.0, 5.0)
    assert v.state.wind_ned == pytest.approx((wn, we, 0.0))
    assert v.state.on_ground and abs(v.state.pos_ned[0]) < 1e-4   # friction holds it on the ground
    fly_altitude_hold(v, 10.0, 20.0)
    s = v.state
    assert s.wind_ned == pytest.approx((wn, we, 0.0))
    assert v.fdm["atmosphere/total-wind-north-fps"] * FT == pytest.approx(wn)
    assert v.fdm["atmosphere/total-wind-east-fps"] * FT == pytest.approx(we)
    vn, ve, _ = s.vel_ned
    print(f"\n5 m/s wind from 045: after 20 s ground speed {math.hypot(vn, ve):.2f} m/s "
          f"towards {math.degrees(math.atan2(ve, vn)) % 360:.0f} deg, {math.hypot(*s.pos_ned[:2]):.1f} m away")
    assert vn < -2.5 and ve < -2.5                          # moving south-west
    assert abs(vn - ve) < 0.05 * abs(vn)                    # along the wind
    assert math.hypot(vn, ve) < 5.0 + 1e-6                  # never faster than the air
    assert s.pos_ned[0] < -20.0 and s.pos_ned[1] < -20.0
    # no wind: no drift
    calm = airborne(10.0)
    assert math.hypot(*calm.state.pos_ned[:2]) < 0.05


def test_gust_changes_the_wind_during_its_window_only() -> None:
    gust = Gust(direction_deg=90.0, speed_mps=4.0, duration_s=2.0, start_s=1.0)   # from the east
    v = Vehicle(BENCH_HOME, wind=Wind(direction_deg=0.0, speed_mps=2.0, gust=gust))
    steady = (-2.0, 0.0, 0.0)
    assert v.state.wind_ned == pytest.approx(steady)
    seen_peak = 0.0
    for _ in range(int(4.0 / v.dt)):
        t0 = v.time_s                                   # the wind of a step is the one at its start
        s = v.step(OFF)
        n, e, d = s.wind_ned
        assert v.fdm["atmosphere/total-wind-east-fps"] * FT == pytest.approx(e, abs=1e-9)
        assert v.fdm["atmosphere/total-wind-north-fps"] * FT == pytest.approx(n, abs=1e-9)
        assert n == pytest.approx(-2.0) and d == 0.0
        if t0 < 1.0 or t0 > 3.0:
            assert e == pytest.approx(0.0, abs=1e-12)
        else:
            expected = -0.5 * 4.0 * (1.0 - math.cos(2.0 * math.pi * (t0 - 1.0) / 2.0))
            assert e == pytest.approx(expected, abs=1e-9)
            seen_peak = min(seen_peak, e)
    assert seen_peak == pytest.approx(-4.0, abs=1e-3)           # peak 4 m/s westwards at mid-window
    assert v.state.wind_ned == pytest.approx(steady)
    # set_wind replaces the wind (and its gust) from now on
    v.set_wind(None)
    assert v.state.wind_ned == (0.0, 0.0, 0.0)
    v.step(OFF)
    assert v.fdm["atmosphere/total-wind-north-fps"] == 0.0


def test_reset_returns_to_the_same_rest_state_at_time_zero() -> None:
    fresh = Vehicle(BENCH_HOME)
    v = airborne()
    assert v.time_s > 7.0
    v.reset()
    assert v.time_s == 0.0 and v.state == fresh.state
    for _ in range(400):
        a = v.step((0.6, 0.5, 0.6, 0.5))
        b = fresh.step((0.6, 0.5, 0.6, 0.5))
    assert a == b


def test_other_rates_and_homes() -> None:
    v = Vehicle(Home(-35.363261, 149.165230, 584.0), rate_hz=250.0)
    assert v.dt == pytest.approx(0.004)
    s0 = v.state
    for _ in range(250):
        s = v.step(OFF)
    assert s.time_s == pytest.approx(1.0)
    assert s.lat_deg == pytest.approx(-35.363261, abs=1e-8) and s.lon_deg == pytest.approx(149.165230, abs=1e-8)
    assert s.alt_m == pytest.approx(584.0 + v.cg_height_m, abs=0.005)
    assert s.pos_ned == pytest.approx(s0.pos_ned, abs=1e-5)
    hover = hover_throttle(v, alt_m=3.0, climb_s=6.0, average_s=2.0)
    assert abs(hover - v.hover_throttle_estimate) < 0.01
    with pytest.raises(ValueError, match="unknown vehicle model"):
        Vehicle(BENCH_HOME, model="no_such_copter")
    with pytest.raises(ValueError, match="rate_hz"):
        Vehicle(BENCH_HOME, rate_hz=0.0)


def test_state_frames_are_consistent() -> None:
    v = airborne()
    fly_altitude_hold(v, 5.0, 0.5, diff=yaw_diff(0.02))
    fly_altitude_hold(v, 5.0, 0.3, diff=(0.01, -0.01, 0.01, -0.01))
    s = v.state
    w, x, y, z = s.quat
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0, abs=1e-12)
    roll, pitch, yaw = s.euler
    # Euler angles recovered from the quaternion (ZYX)
    assert math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)) == pytest.approx(roll, abs=1e-9)
    assert math.asin(2 * (w * y - z * x)) == pytest.approx(pitch, abs=1e-9)
    assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(yaw, abs=1e-9)
    # pos_ned agrees with lat/lon/alt through aircraft.geo
    from aircraft.geo import ned_from_geodetic
    assert ned_from_geodetic(BENCH_HOME, s.lat_deg, s.lon_deg, s.alt_m) == pytest.approx(s.pos_ned, abs=1e-6)


def test_a_crash_ends_at_rest_on_the_airframe_not_below_the_ground() -> None:
    v = airborne(10.0)
    for _ in range(int(0.6 / v.dt)):                    # roll hard (left pair up), then cut everything
        v.step((0.4, 0.7, 0.7, 0.4))
    for _ in range(int(6.0 / v.dt)):
        s = v.step(OFF)
    assert s.on_ground
    assert abs(s.euler[0]) > 0.5 or abs(s.euler[1]) > 0.5     # it did tip over
    assert -s.pos_ned[2] > 0.02                                 # CG above the ground, on arms/legs
    assert max(abs(x) for x in s.vel_ned) < 1e-3
    assert all(math.isfinite(x) for x in (*s.pos_ned, *s.vel_ned, *s.quat))


def _bits(state) -> list:
    """Every field of a VehicleState, floats as their bits (so -0.0 and 0.0 differ, NaN equals NaN)."""
    out = []
    for name in state.__slots__:
        x = getattr(state, name)
        for y in (x if isinstance(x, tuple) else (x,)):
            out.append((type(y).__name__, y.hex() if isinstance(y, float) else y))
    return out


@pytest.mark.parametrize("rate_hz", [400.0, 800.0])
def test_the_c_step_is_the_python_step_bit_for_bit(rate_hz: float) -> None:
    """aircraft/_vehicle.c against Vehicle.step's Python: motors off, random flight, NaN and out-of-range
    commands, a gust, a reset; every state field's bits, the clipped commands and the pack current."""
    import random

    from aircraft import vehicle as vehicle_module
    if vehicle_module._vehicle is None:
        pytest.skip("aircraft/_vehicle.c not built (make setup builds it where a C compiler is)")
    wind = Wind(30.0, 4.0, Gust(120.0, 3.0, 1.0, 0.5))
    home = Home(40.4222, -86.9322, 180.0)
    c = Vehicle(home, rate_hz=rate_hz, wind=wind, compiled=True)
    py = Vehicle(home, rate_hz=rate_hz, wind=wind, compiled=False)
    assert c.compiled and not py.compiled
    rnd = random.Random(7)
    for i in range(2400):
        if i == 1200:
            c.reset()
            py.reset()
        if i % 1200 < 100:
            m = OFF
        elif rnd.random() < 0.02:
            m = (float("nan"), 1.5, -0.2, 1.0)
        else:
            m = tuple(0.55 + rnd.uniform(-0.1, 0.25) for _ in range(4))
        a, b = c.step(m), py.step(m)
        assert _bits(a) == _bits(b), f"step {i}"
        assert a.wind_ned is c._wind_ned
        assert c._cmd == py._cmd and c.battery_current_a.hex() == py.battery_current_a.hex()
    assert c.time_s == py.time_s and c.state.time_s > 0.0
    # anything but four floats goes through the Python step: the same state again
    m = [0.6, 0.6, 0.6, 1]
    assert _bits(c.step(m)) == _bits(py.step(m))


def test_pure_python_switch_reaches_every_compiled_part(monkeypatch) -> None:
    """CPSDIFF_PURE_PYTHON=1 makes the vehicle, the estimator, the bridge's encoder and servo reader run
    their Python code (aircraft/native.py); unset, each uses its C module where it was built."""
    from aircraft import native, vehicle as vehicle_module
    from aircraft.links import ardupilot_json as J
    from aircraft.sensors import Sensors
    from sitl import estimator as estimator_module
    from sitl.estimator import Estimator

    def parts() -> list[bool]:
        return [Vehicle(BENCH_HOME).compiled, Estimator(BENCH_HOME, Sensors(1)).compiled,
                J.ReplyEncoder("float32").compiled, J.servo_reader() is not J.servo_motors]

    built = [vehicle_module._vehicle is not None, estimator_module._estimator is not None,
             J._json32 is not None, J._json32 is not None]
    monkeypatch.delenv(native.ENV, raising=False)
    assert native.enabled() and parts() == built
    monkeypatch.setenv(native.ENV, "1")
    assert not native.enabled() and parts() == [False] * 4
    assert Vehicle(BENCH_HOME, compiled=True).compiled == built[0]      # asked for explicitly: the C, where built
    with native.python_only(False):                                     # the bench's switch, restored after
        assert native.enabled() and parts() == built
    assert not native.enabled()
