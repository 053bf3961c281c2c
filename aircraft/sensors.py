"""Sensor readings an autopilot needs (IMU, GPS, barometer, magnetometer) made from a VehicleState.

All randomness comes from numpy Generators seeded by `seed` (one independent stream per
sensor, so how often one sensor is read never changes another's noise); the physics never
sees the seed. Noise is drawn in blocks and handed out as Python floats, so a reading costs
a few microseconds even at 400 Hz.

    sensors = Sensors(seed=1)
    imu = sensors.imu(state)          # every step
    fix = sensors.gps(state)          # None unless a fix is due (gps_rate_hz)
    baro = sensors.baro(state)
    mag = sensors.mag(state)

Models (defaults in the constructor):

* IMU: ``reading = truth + bias + white noise``; the biases are drawn once per seed
  (normal, `accel_bias_sigma`, `gyro_bias_sigma`). The gyro truth is the inertial body rate
  (it includes the earth's rotation, ~7e-5 rad/s, like a real gyro).
* GPS: a 3D fix every 1 / `gps_rate_hz` s of simulation time (first at t = 0). Position error
  = first-order Gauss-Markov process (`gps_pos_sigma_h`, `gps_pos_sigma_v`, correlation time
  `gps_tau_s`) plus small white noise; velocity error white. Reported eph/epv are the 1-sigma
  horizontal/vertical figures of that model.
* Barometer: ISA (International Standard Atmosphere, troposphere) pressure and temperature at
  the true AMSL altitude, white noise on the pressure; `alt_m` is the ISA altitude of the noisy
  pressure (so the three fields agree).
* Magnetometer: a fixed earth field (NED, gauss) rotated into the body frame, plus white noise.
  Default field: a centred dipole of 0.31 G equatorial strength at the latitude of the first
  reading (north = 0.31 cos(lat), down = 0.62 sin(lat); e.g. 0.21 / 0.45 G at 47 deg N), with
  `mag_declination_deg` (default 0) rotating its horizontal part. Give `mag_field_ned_gauss`
  to use a surveyed field instead (an autopilot that looks up declination from its own world
  magnetic model will want the real declination of the home here).
"""
from __future__ import annotations

import math
import types
from dataclasses import dataclass

import numpy as np

from aircraft import native

_sensors = native.load("aircraft._sensors")     # the per-step readings in C (setup.py; optional: else Python)

__all__ = ["Sensors", "ImuSample", "GpsSample", "BaroSample", "MagSample",
           "isa_pressure_hpa", "isa_temperature_c", "isa_altitude_m"]

# ISA troposphere (ICAO Doc 7488): sea-level pressure, temperature, lapse rate, exponent g M / (R L).
_P0_HPA = 1013.25
_T0_K = 288.15
_LAPSE = 0.0065
_EXP = 5.255876113278518
_INV_EXP = 1.0 / _EXP
_T0_OVER_LAPSE = _T0_K / _LAPSE
_BLOCK = 2048


def isa_pressure_hpa(alt_m: float) -> float:
    """Static pressure (hPa) of the ISA troposphere at geopotential altitude `alt_m`."""
    return _P0_HPA * (1.0 - _LAPSE * alt_m / _T0_K) ** _EXP


def isa_temperature_c(alt_m: float) -> float:
    """ISA troposphere temperature (degrees C) at `alt_m`."""
    return _T0_K - _LAPSE * alt_m - 273.15


def isa_altitude_m(pressure_hpa: float) -> float:
    """Altitude (m) at which the ISA troposphere has `pressure_hpa` (inverse of isa_pressure_hpa)."""
    return _T0_K / _LAPSE * (1.0 - (pressure_hpa / _P0_HPA) ** (1.0 / _EXP))


@dataclass(slots=True)
class ImuSample:
    accel_body: tuple[float, float, float]    # specific force, m/s^2, body FRD
    gyro: tuple[float, float, float]          # rad/s, body FRD


@dataclass(slots=True)
class GpsSample:
    lat_deg: float
    lon_deg: float
    alt_m: float                              # AMSL
    vel_ned: tuple[float, float, float]       # m/s
    fix_type: int = 3                         # 3 = 3D fix
    eph_m: float = 1.0                        # horizontal position accuracy (1 sigma), m
    epv_m: float = 1.5                        # vertical position accuracy (1 sigma), m
    satellites: int = 12


@dataclass(slots=True)
class BaroSample:
    pressure_hpa: float
    temperature_c: float
    alt_m: float                              # ISA altitude of pressure_hpa


@dataclass(slots=True)
class MagSample:
    field_body_gauss: tuple[float, float, float]


class _Normals:
    """Standard normal draws from one Generator, handed out as Python floats in blocks."""

    __slots__ = ("_rng", "_buf", "_i", "_n", "_len")

    def __init__(self, rng: np.random.Generator, n: int) -> None:
        self._rng = rng
        self._n = n
        self._buf: list[float] = []
        self._len = 0                 # len(self._buf)
        self._i = 0

    def take(self) -> int:
        """Index of the next `n` consecutive draws in `self._buf` (refilled when needed)."""
        i = self._i
        if i + self._n > self._len:
            self._buf = self._rng.standard_normal(self._n * _BLOCK).tolist()
            self._len = len(self._buf)
            i = 0
        self._i = i + self._n
        return i


class Sensors:
    """Noisy IMU, GPS, barometer and magnetometer readings of a vehicle's true state."""

    def __init__(self, seed: int, *, gps_rate_hz: float = 10.0,
                 accel_noise: float = 0.05, gyro_noise: float = 0.003,
                 accel_bias_sigma: float = 0.03, gyro_bias_sigma: float = 0.001,
                 gps_pos_sigma_h: float = 0.3, gps_pos_sigma_v: float = 0.5, gps_tau_s: float = 30.0,
                 gps_pos_white: float = 0.05, gps_vel_noise: float = 0.05,
                 gps_satellites: int = 12,
                 baro_noise_hpa: float = 0.01,
                 mag_noise_gauss: float = 0.003,
                 mag_field_ned_gauss: tuple[float, float, float] | None = None,
                 mag_declination_deg: float = 0.0, compiled: bool | None = None) -> None:
        if not gps_rate_hz > 0.0:
            raise ValueError(f"gps_rate_hz must be positive, got {gps_rate_hz!r}")
        self.seed = int(seed)
        streams = np.random.SeedSequence(self.seed).spawn(5)
        gens = [np.random.Generator(np.random.PCG64(s)) for s in streams]
        bias = gens[0].standard_normal(6).tolist()
        self.accel_bias = (bias[0] * accel_bias_sigma, bias[1] * accel_bias_sigma, bias[2] * accel_bias_sigma)
        self.gyro_bias = (bias[3] * gyro_bias_sigma, bias[4] * gyro_bias_sigma, bias[5] * gyro_bias_sigma)
        self._imu = _Normals(gens[1], 6)
        self._gps = _Normals(gens[2], 9)
        self._baro = _Normals(gens[3], 1)
        self._mag = _Normals(gens[4], 3)
        self.accel_noise = accel_noise
        self.gyro_noise = gyro_noise
        self.gps_rate_hz = float(gps_rate_hz)
        self._gps_period = 1.0 / self.gps_rate_hz
        self._gps_count = 0                  # fixes delivered; the next one is due at count * period
        self.gps_due_s = 0.0                 # = count * period: gps() returns None while time_s + 1e-9 < this
        self._gps_sh, self._gps_sv, self._gps_tau = gps_pos_sigma_h, gps_pos_sigma_v, gps_tau_s
        self._gps_err = (0.0, 0.0, 0.0)      # Gauss-Markov state (north, east, down), m
        self._gps_err_started = False
        self._gps_white = gps_pos_white
        self._gps_vel = gps_vel_noise
        self._gps_sats = int(gps_satellites)
        self._eph = math.hypot(gps_pos_sigma_h, gps_pos_white)
        self._epv = math.hypot(gps_pos_sigma_v, gps_pos_white)
        self.baro_noise_hpa = baro_noise_hpa
        self.mag_noise = mag_noise_gauss
        self._mag_field = mag_field_ned_gauss
        self._mag_decl = math.radians(mag_declination_deg)
        # imu_raw, baro_raw, baro_alt_m, mag_raw in C where built (None: unless CPSDIFF_PURE_PYTHON=1):
        # the same draws and values (aircraft/_sensors.c)
        self.compiled = native.use(_sensors, compiled)
        if self.compiled:
            for name in ("imu_raw", "baro_raw", "baro_alt_m", "mag_raw"):
                setattr(self, name, types.MethodType(getattr(_sensors, name), self))

    # ------------------------------------------------------------------ IMU
    def imu(self, state) -> ImuSample:
        """Accelerometer (specific force) and gyro, body FRD, with bias and white noise."""
        nz = self._imu
        i = nz.take()
        b = nz._buf
        a, g = state.accel_body, state.gyro
        ab, gb = self.accel_bias, self.gyro_bias
        sa, sg = self.accel_noise, self.gyro_noise
        return ImuSample(
            (a[0] + ab[0] + sa * b[i], a[1] + ab[1] + sa * b[i + 1], a[2] + ab[2] + sa * b[i + 2]),
            (g[0] + gb[0] + sg * b[i + 3], g[1] + gb[1] + sg * b[i + 4], g[2] + gb[2] + sg * b[i + 5]),
        )

    def imu_raw(self, state) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(accel_body, gyro) of :meth:`imu` as bare tuples: the same draws and values, no sample object."""
        nz = self._imu
        i = nz._i
        if i + 6 > nz._len:
            i = nz.take()
        else:
            nz._i = i + 6
        b = nz._buf
        a, g = state.accel_body, state.gyro
        ab, gb = self.accel_bias, self.gyro_bias
        sa, sg = self.accel_noise, self.gyro_noise
        return ((a[0] + ab[0] + sa * b[i], a[1] + ab[1] + sa * b[i + 1], a[2] + ab[2] + sa * b[i + 2]),
                (g[0] + gb[0] + sg * b[i + 3], g[1] + gb[1] + sg * b[i + 4], g[2] + gb[2] + sg * b[i + 5]))

    # ------------------------------------------------------------------ GPS
    def gps(self, state) -> GpsSample | None:
        """A 3D fix if one is due at `state.time_s` (every 1 / gps_rate_hz s), else None."""
        t = state.time_s
        due = self._gps_count * self._gps_period
        if t + 1e-9 < due:
            return None
        self._gps_count = n = int((t + 1e-9) / self._gps_period) + 1
        self.gps_due_s = n * self._gps_period
        nz = self._gps
        i = nz.take()
        b = nz._buf
        sh, sv = self._gps_sh, self._gps_sv
        if not self._gps_err_started:
            en, ee, ed = sh * b[i], sh * b[i + 1], sv * b[i + 2]
            self._gps_err_started = True
        else:
            k = math.exp(-self._gps_period / self._gps_tau) if self._gps_tau > 0 else 0.0
            w = math.sqrt(max(0.0, 1.0 - k * k))
            en, ee, ed = self._gps_err
            en = k * en + w * sh * b[i]
            ee = k * ee + w * sh * b[i + 1]
            ed = k * ed + w * sv * b[i + 2]
        self._gps_err = (en, ee, ed)
        pw, vw = self._gps_white, self._gps_vel
        dn = en + pw * b[i + 3]
        de = ee + pw * b[i + 4]
        dd = ed + pw * b[i + 5]
        lat = state.lat_deg
        # metres -> degrees with a spherical earth of the WGS-84 mean radius (errors of ~1 m)
        dlat = math.degrees(dn / 6371008.8)
        dlon = math.degrees(de / (6371008.8 * max(1e-6, math.cos(math.radians(lat)))))
        v = state.vel_ned
        return GpsSample(
            lat + dlat, state.lon_deg + dlon, state.alt_m - dd,
            (v[0] + vw * b[i + 6], v[1] + vw * b[i + 7], v[2] + 1.5 * vw * b[i + 8]),
            3, self._eph, self._epv, self._gps_sats,
        )

    # ------------------------------------------------------------------ barometer
    def baro(self, state) -> BaroSample:
        """ISA static pressure (hPa) and temperature (C) at the true altitude, noisy pressure."""
        return BaroSample(*self.baro_raw(state))

    def baro_raw(self, state) -> tuple[float, float, float]:
        """(pressure_hpa, temperature_c, alt_m) of :meth:`baro` as a bare tuple: the same draw and values."""
        nz = self._baro
        i = nz._i
        if i + 1 > nz._len:
            i = nz.take()
        else:
            nz._i = i + 1
        h = state.alt_m
        p = _P0_HPA * (1.0 - _LAPSE * h / _T0_K) ** _EXP + self.baro_noise_hpa * nz._buf[i]
        return p, _T0_K - _LAPSE * h - 273.15, _T0_OVER_LAPSE * (1.0 - (p / _P0_HPA) ** _INV_EXP)

    def baro_alt_m(self, state) -> float:
        """`alt_m` of :meth:`baro` alone: the same draw and value, without the temperature and sample object."""
        nz = self._baro
        i = nz._i
        if i + 1 > nz._len:
            i = nz.take()
        else:
            nz._i = i + 1
        p = _P0_HPA * (1.0 - _LAPSE * state.alt_m / _T0_K) ** _EXP + self.baro_noise_hpa * nz._buf[i]
        return _T0_OVER_LAPSE * (1.0 - (p / _P0_HPA) ** _INV_EXP)

    # ------------------------------------------------------------------ magnetometer
    def field_ned(self, lat_deg: float) -> tuple[float, float, float]:
        """The earth field used (NED, gauss); fixed at the first call."""
        if self._mag_field is None:
            lat = math.radians(lat_deg)
            h = 0.31 * math.cos(lat)
            self._mag_field = (h * math.cos(self._mag_decl), h * math.sin(self._mag_decl), 0.62 * math.sin(lat))
        return self._mag_field

    def mag(self, state) -> MagSample:
        """The earth field rotated into body FRD (gauss), with white noise."""
        return MagSample(self.mag_raw(state))

    def mag_raw(self, state) -> tuple[float, float, float]:
        """`field_body_gauss` of :meth:`mag` as a bare tuple: the same draws and values."""
        fn, fe, fd = self._mag_field if self._mag_field is not None else self.field_ned(state.lat_deg)
        w, x, y, z = state.quat
        # v_body = R^T v_ned, R = rotation body -> NED of the unit quaternion [w, x, y, z]
        # (each product once: the same IEEE operations as writing them out in every term)
        xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
        bx = (1 - 2 * (yy + zz)) * fn + 2 * (xy + wz) * fe + 2 * (xz - wy) * fd
        by = 2 * (xy - wz) * fn + (1 - 2 * (xx + zz)) * fe + 2 * (yz + wx) * fd
        bz = 2 * (xz + wy) * fn + 2 * (yz - wx) * fe + (1 - 2 * (xx + yy)) * fd
        nz = self._mag
        i = nz.take()
        b = nz._buf
        s = self.mag_noise
        return bx + s * b[i], by + s * b[i + 1], bz + s * b[i + 2]
