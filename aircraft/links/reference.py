"""The links' original encoders, kept as the reference the fast ones must match byte for byte.

* :func:`pymavlink_batch`: px4-hil's step batch built with pymavlink message objects, as the bridge
  did before :mod:`aircraft.links.mavlink_frames`; a drop-in for ``HilServer.batch`` (the same
  sensor draws, interval bookkeeping and counters);
* the ardupilot-json reference is :func:`aircraft.links.ardupilot_json.encode_state` itself (every
  number with 17 significant digits), which the built-ins' client reads.

tests/test_bridges.py compares the fast encoders with these over whole flights, and
``cpsdiff bench --only real`` measures the bridge with each (old / new figures of one run).
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["pymavlink_batch"]


def _i16(x: float) -> int:
    return max(-32767, min(32767, int(round(x))))


def pymavlink_batch(server, state) -> bytes:
    """The messages of one step, HIL_SENSOR last, packed with pymavlink (the px4-hil reference encoder)."""
    from aircraft.links.px4_hil import (FIELDS_ALL, GPS_EPOCH_US, MSG_BATTERY_STATUS, MSG_EXTENDED_SYS_STATE,
                                        MSG_HIL_STATE_QUATERNION, _MG, hil_batch_time)

    mav = server.mav
    core = server.core
    t_us = hil_batch_time(state.time_s)
    out = []
    iv = server.intervals
    sens = server.sensors
    fix = sens.gps(state)
    if fix is not None:
        vn, ve, vd = fix.vel_ned
        ground = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000 if ground > 0.2 else 65535
        out.append(mavlink.MAVLink_hil_gps_message(
            GPS_EPOCH_US + int(round(state.time_s * 1e6)), fix.fix_type,
            int(round(fix.lat_deg * 1e7)), int(round(fix.lon_deg * 1e7)), int(round(fix.alt_m * 1000.0)),
            min(65534, int(round(fix.eph_m * 100.0))), min(65534, int(round(fix.epv_m * 100.0))),
            min(65534, int(round(ground * 100.0))), _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),
            cog, fix.satellites, 0, 0).pack(mav))
    if iv.due(MSG_HIL_STATE_QUATERNION, t_us):
        v, w, a = state.vel_ned, state.wind_ned, state.accel_body
        air = math.sqrt((v[0] - w[0]) ** 2 + (v[1] - w[1]) ** 2 + (v[2] - w[2]) ** 2)
        g = state.gyro
        out.append(mavlink.MAVLink_hil_state_quaternion_message(
            t_us, list(state.quat), g[0], g[1], g[2],
            int(round(state.lat_deg * 1e7)), int(round(state.lon_deg * 1e7)), int(round(state.alt_m * 1000.0)),
            _i16(v[0] * 100.0), _i16(v[1] * 100.0), _i16(v[2] * 100.0),
            min(65535, int(round(air * 100.0))), min(65535, int(round(air * 100.0))),
            _i16(a[0] * _MG), _i16(a[1] * _MG), _i16(a[2] * _MG)).pack(mav))
    if iv.due(MSG_BATTERY_STATUS, t_us):
        mv = min(65534, int(round(core.battery_voltage_v * 1000.0)))
        out.append(mavlink.MAVLink_battery_status_message(
            0, 1, 2, 32767, [mv] + [65535] * 9, _i16(core.battery_current_a * 100.0), -1, -1, -1).pack(mav))
    if iv.due(MSG_EXTENDED_SYS_STATE, t_us):
        out.append(mavlink.MAVLink_extended_sys_state_message(0, 1 if state.on_ground else 2).pack(mav))
    imu = sens.imu(state)
    mag = sens.mag(state).field_body_gauss
    baro = sens.baro(state)
    acc, gyr = imu.accel_body, imu.gyro
    out.append(mavlink.MAVLink_hil_sensor_message(
        t_us, acc[0], acc[1], acc[2], gyr[0], gyr[1], gyr[2], mag[0], mag[1], mag[2],
        baro.pressure_hpa, 0.0, baro.alt_m, baro.temperature_c, FIELDS_ALL, 0).pack(mav))
    server.batches += 1
    server.last_batch_us = t_us
    return b"".join(out)
