"""Sensors: seeded noise, rates, ISA barometer, magnetometer frames, and reproducibility with the physics."""
from __future__ import annotations

import math
import statistics
from types import SimpleNamespace

import pytest

from harness.benchmarks.aircraft import BENCH_HOME, fly_altitude_hold
from aircraft.sensors import (BaroSample, GpsSample, ImuSample, MagSample, Sensors, isa_altitude_m,
                              isa_pressure_hpa, isa_temperature_c)
from aircraft.vehicle import Vehicle
from aircraft.wind import Gust, Wind


def fly_and_read(seed: int, seconds: float = 10.0):
    """10 s of a scripted flight (take-off, climb, a yaw and a tilt) in gusty wind, all sensors read."""
    wind = Wind(direction_deg=200.0, speed_mps=3.0, gust=Gust(direction_deg=250.0, speed_mps=3.0,
                                                              duration_s=2.0, start_s=4.0))
    v = Vehicle(BENCH_HOME, wind=wind)
    sensors = Sensors(seed)
    readings = []
    u = v.hover_throttle_estimate
    for k in range(int(seconds / v.dt)):
        s = v.state
        err = 8.0 + s.pos_ned[2]
        c = u + 0.1 * err + 0.15 * s.vel_ned[2]
        d = 0.01 if 5.0 < s.time_s < 6.0 else 0.0
        s = v.step((c + d, c, c - d, c))
        readings.append((sensors.imu(s), sensors.gps(s), sensors.baro(s), sensors.mag(s)))
    return v.state, readings


def test_same_seed_is_bit_identical_and_another_seed_changes_only_the_sensors() -> None:
    state_a, read_a = fly_and_read(7)
    state_b, read_b = fly_and_read(7)
    state_c, read_c = fly_and_read(8)
    assert state_a.time_s == pytest.approx(10.0)
    assert -state_a.pos_ned[2] > 5.0                        # it really flew
    assert state_a == state_b and read_a == read_b          # bit-identical, physics and sensors
    assert state_c == state_a                               # the seed never reaches the physics
    assert read_c != read_a
    imu_a, imu_c = read_a[-1][0], read_c[-1][0]
    assert imu_a.accel_body != imu_c.accel_body
    # ... and differs by noise only: both are close to the same truth
    for x, y in zip(imu_a.accel_body, imu_c.accel_body):
        assert abs(x - y) < 0.6
    gps_a = [g for _, g, _, _ in read_a if g is not None]
    gps_c = [g for _, g, _, _ in read_c if g is not None]
    assert len(gps_a) == len(gps_c) == 101                  # t = 0.0025 (first reading), 0.1, ..., 10.0
    assert abs(gps_a[-1].alt_m - gps_c[-1].alt_m) < 5.0


def test_gps_fixes_come_at_the_configured_rate() -> None:
    for rate, expected in ((10.0, 100), (5.0, 50)):
        s = Sensors(1, gps_rate_hz=rate)
        times = []
        for k in range(4000):                                   # 10 s at 400 Hz
            st = SimpleNamespace(time_s=k * 0.0025, lat_deg=47.0, lon_deg=8.0, alt_m=500.0,
                                 vel_ned=(1.0, 2.0, -0.5))
            fix = s.gps(st)
            if fix is not None:
                times.append(st.time_s)
                assert isinstance(fix, GpsSample) and fix.fix_type == 3 and fix.satellites >= 6
                assert 0.0 < fix.eph_m < 5.0 and 0.0 < fix.epv_m < 5.0
                assert abs(fix.lat_deg - 47.0) < 2e-5 and abs(fix.lon_deg - 8.0) < 3e-5
                assert abs(fix.alt_m - 500.0) < 3.0
                assert fix.vel_ned == pytest.approx((1.0, 2.0, -0.5), abs=0.5)
        assert len(times) == expected and times[0] == 0.0
        gaps = {round(b - a, 6) for a, b in zip(times, times[1:])}
        assert gaps == {round(1.0 / rate, 6)}
    with pytest.raises(ValueError):
        Sensors(1, gps_rate_hz=0.0)


def test_gps_error_wanders_slowly_not_white() -> None:
    s = Sensors(3, gps_pos_white=0.0)
    st = SimpleNamespace(time_s=0.0, lat_deg=47.0, lon_deg=8.0, alt_m=500.0, vel_ned=(0.0, 0.0, 0.0))
    north = []
    for k in range(3000):                                       # 300 s of fixes at 10 Hz
        st.time_s = k * 0.1
        north.append((s.gps(st).lat_deg - 47.0) * 111_000.0)
    steps = [b - a for a, b in zip(north, north[1:])]
    assert statistics.pstdev(north) > 5 * statistics.pstdev(steps)   # correlated, not white
    assert statistics.pstdev(north) < 1.0


def test_imu_noise_and_bias_at_rest() -> None:
    v = Vehicle(BENCH_HOME)
    s = v.state
    sensors = Sensors(11)
    samples = [sensors.imu(s) for _ in range(4000)]
    assert all(isinstance(x, ImuSample) for x in samples)
    for axis in range(3):
        acc = [x.accel_body[axis] for x in samples]
        gyr = [x.gyro[axis] for x in samples]
        assert statistics.fmean(acc) == pytest.approx(s.accel_body[axis] + sensors.accel_bias[axis], abs=0.005)
        assert statistics.pstdev(acc) == pytest.approx(sensors.accel_noise, rel=0.1)
        assert statistics.fmean(gyr) == pytest.approx(s.gyro[axis] + sensors.gyro_bias[axis], abs=3e-4)
        assert statistics.pstdev(gyr) == pytest.approx(sensors.gyro_noise, rel=0.1)
    assert statistics.fmean(x.accel_body[2] for x in samples) == pytest.approx(-9.81, abs=0.15)
    assert max(abs(b) for b in sensors.accel_bias) < 0.2 and max(abs(b) for b in sensors.gyro_bias) < 0.01
    quiet = Sensors(1, accel_noise=0.0, gyro_noise=0.0, accel_bias_sigma=0.0, gyro_bias_sigma=0.0)
    assert quiet.imu(s) == ImuSample(s.accel_body, s.gyro)


def test_baro_follows_the_isa() -> None:
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert isa_pressure_hpa(1000.0) == pytest.approx(898.76, abs=0.05)        # ISA table
    assert isa_pressure_hpa(3000.0) == pytest.approx(701.12, abs=0.05)
    assert isa_temperature_c(1000.0) == pytest.approx(8.5)
    assert isa_altitude_m(isa_pressure_hpa(2345.6)) == pytest.approx(2345.6, abs=1e-6)
    sensors = Sensors(5)
    st = SimpleNamespace(alt_m=488.07)
    b = [sensors.baro(st) for _ in range(2000)]
    assert all(isinstance(x, BaroSample) for x in b)
    assert statistics.fmean(x.pressure_hpa for x in b) == pytest.approx(isa_pressure_hpa(488.07), abs=0.002)
    assert statistics.fmean(x.alt_m for x in b) == pytest.approx(488.07, abs=0.02)
    assert statistics.pstdev(x.alt_m for x in b) == pytest.approx(0.01 / 0.116, rel=0.15)   # ~8.6 m/hPa here
    assert all(x.temperature_c == pytest.approx(15.0 - 6.5 * 0.48807) for x in b)
    for x in b[:20]:
        assert isa_altitude_m(x.pressure_hpa) == pytest.approx(x.alt_m, abs=1e-9)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def test_mag_rotates_the_earth_field_into_the_body() -> None:
    field = (0.2, 0.05, 0.4)
    m = Sensors(2, mag_noise_gauss=0.0, mag_field_ned_gauss=field)
    st = SimpleNamespace(lat_deg=47.0, quat=quat_from_euler(0.0, 0.0, 0.0))
    assert m.mag(st).field_body_gauss == pytest.approx(field)
    st.quat = quat_from_euler(0.0, 0.0, math.pi / 2)            # nose east: north is on the left (-y)
    assert m.mag(st).field_body_gauss == pytest.approx((0.05, -0.2, 0.4))
    st.quat = quat_from_euler(0.0, math.pi / 2, 0.0)            # nose straight up: down is aft... x = -down
    assert m.mag(st).field_body_gauss == pytest.approx((-0.4, 0.05, 0.2), abs=1e-12)
    st.quat = quat_from_euler(math.pi / 2, 0.0, 0.0)            # rolled right 90: down is on the right (+y)
    assert m.mag(st).field_body_gauss == pytest.approx((0.2, 0.4, -0.05), abs=1e-12)
    # the magnitude is kept whatever the attitude
    st.quat = quat_from_euler(0.3, -0.7, 2.5)
    assert math.dist((0, 0, 0), m.mag(st).field_body_gauss) == pytest.approx(math.dist((0, 0, 0), field))
    # default field: a dipole at the first reading's latitude, northern hemisphere points down
    d = Sensors(2, mag_noise_gauss=0.0)
    assert isinstance(d.mag(SimpleNamespace(lat_deg=47.0, quat=(1.0, 0.0, 0.0, 0.0))), MagSample)
    n, e, dn = d.field_ned(47.0)
    assert 0.15 < n < 0.3 and e == 0.0 and 0.35 < dn < 0.55
    assert math.degrees(math.atan2(dn, n)) == pytest.approx(65.0, abs=2.0)     # inclination at 47 deg N
    s = Sensors(2, mag_noise_gauss=0.0)
    assert s.field_ned(-35.0)[2] < 0.0                                          # southern hemisphere: up
    dec = Sensors(2, mag_noise_gauss=0.0, mag_declination_deg=10.0).field_ned(47.0)
    assert math.degrees(math.atan2(dec[1], dec[0])) == pytest.approx(10.0)


def test_sensor_streams_are_independent_of_each_other() -> None:
    st = SimpleNamespace(time_s=0.0, lat_deg=47.0, lon_deg=8.0, alt_m=500.0, vel_ned=(0.0, 0.0, 0.0),
                         accel_body=(0.0, 0.0, -9.81), gyro=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0))
    a, b = Sensors(9), Sensors(9)
    for _ in range(500):
        b.baro(st)                                             # b reads its barometer a lot more
        b.mag(st)
    assert [a.imu(st) for _ in range(3000)] == [b.imu(st) for _ in range(3000)]   # past a block refill too


def test_the_c_readings_are_the_python_ones_bit_for_bit() -> None:
    """aircraft/_sensors.c against Sensors' Python methods on flown states: imu_raw, baro_raw, baro_alt_m
    and mag_raw interleaved past several refills of the noise blocks, the magnetometer's field fixed at
    the first call or given, a barometer above 30 km (handed to the Python); every value's bits and
    the draws' positions compared."""
    import random
    from dataclasses import replace

    from aircraft import sensors as sensors_module
    from aircraft.geo import Home
    from aircraft.vehicle import Vehicle

    if sensors_module._sensors is None:
        pytest.skip("aircraft/_sensors.c not built (make setup builds it where a C compiler is)")
    veh = Vehicle(Home(40.4222, -86.9322, 180.0), compiled=False)
    rnd = random.Random(3)
    states = [veh.step((0.0,) * 4 if i < 50 else tuple(0.6 + rnd.uniform(-0.05, 0.08) for _ in range(4)))
              for i in range(1500)]
    states += [replace(states[-1], alt_m=31000.0), replace(states[-1], alt_m=-50.0)]
    states += [replace(states[-1], alt_m=rnd.uniform(-100.0, 8000.0)) for _ in range(3000)]   # the ISA powers

    for kw in ({}, {"mag_field_ned_gauss": (0.21, -0.01, 0.45)}):
        c, py = Sensors(7, compiled=True, **kw), Sensors(7, compiled=False, **kw)
        assert c.compiled and not py.compiled
        for i, s in enumerate(states * 3):
            for name in ("imu_raw", "baro_alt_m", "mag_raw", "baro_raw", "imu_raw"):
                # repr writes every double exactly (-0.0 apart from 0.0)
                assert repr(getattr(c, name)(s)) == repr(getattr(py, name)(s)), (kw, i, name)
            for nz in ("_imu", "_baro", "_mag"):
                assert getattr(c, nz)._i == getattr(py, nz)._i
        assert c._imu._buf == py._imu._buf and c._mag_field == py._mag_field
