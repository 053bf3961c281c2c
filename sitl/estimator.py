"""State estimate for the built-in flight stacks, from the sensor models.

What this estimator does (and does not):

* Attitude is the vehicle's true attitude (no AHRS is modelled): both families get the same,
  perfect attitude, so their differences come from their control designs.
* Angular rate and specific force come from the IMU model (`Sensors.imu`): seeded noise and
  whatever bias the sensor model applies, every step.
* Position and velocity come from a third-order complementary filter (after ArduPilot's former
  libraries/AP_InertialNav/AP_InertialNav.cpp, ArduPilot 3.x; neither 90700977 nor PX4 02e73e3b
  runs one: they run EKF3 and EKF2, which are not modelled): the IMU's specific force, rotated to NED with the attitude and corrected for
  gravity, propagates velocity and position every step; GPS fixes (`Sensors.gps`, 10 Hz by default)
  correct horizontal position and velocity, the barometer (`Sensors.baro`) corrects altitude.
  Time constants: 2.5 s horizontally, 3 s vertically. Deterministic for a given sensor seed.
* Without a `Sensors` object it passes the truth through (mode "truth"), which tests use to
  separate estimation from control.

Usage: ``est = Estimator(home, sensors); e = est.update(vehicle_state)`` once per physics step;
``est.last_gps`` is the latest GPS sample (for GPS_RAW_INT), None before the first fix.

Where `make setup` built sitl/_estimator.c, the update with sensors runs there (`compiled`;
aircraft/native.py): the same operations in the same order and the same sensor calls, the same
Estimate bit for bit (tests/test_flight_stacks.py compares both).
"""
from __future__ import annotations

import math

from aircraft import native
from aircraft.geo import Home, ned_from_geodetic
from sitl.core import Estimate

_estimator = native.load("sitl._estimator")     # Estimator.update in C (setup.py; optional: else Python)

G = 9.80665


def predict(p: float, v: float, c: float, ac: float, e: float, k1: float, k2: float, k3: float, acc: float,
            dt: float, hdt2: float) -> tuple[float, float, float, float]:
    """One axis of the filter's step: the last fix's error e corrects the acceleration ac, the velocity and
    the position correction c (gains k1..k3), then position and velocity integrate acc + ac over dt
    (hdt2 = dt^2 / 2). Returns (p, v, c, ac)."""
    ac += e * k3
    v += e * k2
    c += e * k1
    a = acc + ac
    p += v * dt + a * hdt2
    v += a * dt
    return p, v, c, ac


class Estimator:
    """Builds an `Estimate` per physics step from a vehicle state and the sensor models."""

    def __init__(self, home: Home, sensors=None, *, tc_xy: float = 2.5, tc_z: float = 3.0,
                 compiled: bool | None = None):
        self.home = home
        self.sensors = sensors
        self._use_c = native.use(_estimator, compiled)    # None: unless CPSDIFF_PURE_PYTHON=1
        self.tc_xy = tc_xy              # time constants (s); a change takes effect at reset()
        self.tc_z = tc_z
        self.reset()

    def reset(self) -> None:
        self._init = False
        self._t = 0.0
        # filter state, per axis north, east, down: position, velocity, position correction,
        # acceleration correction, position error of the last fix (kept as one tuple: one load per step)
        self._x = (0.0,) * 15
        self._gps_vel_err = (0.0, 0.0)
        self._baro_ref = None
        self._gdt = -1.0
        self._g = ()
        # filter gains per second (3/tc, 3/tc^2, 1/tc^3), horizontal then vertical; per step they are
        # these times dt, recomputed whenever dt changes (it does by rounding at almost every step)
        self._k = self._gains(self.tc_xy) + self._gains(self.tc_z)
        self._last_gps = None
        sens = self.sensors
        # the sensor readings as bare tuples when the sensor model offers them (aircraft.sensors.Sensors)
        self._imu_raw = getattr(sens, "imu_raw", None) or self._imu_sample
        self._baro_alt = getattr(sens, "baro_alt_m", None) or self._baro_sample
        self._gps_due = hasattr(sens, "gps_due_s")     # the sensor model says when the next fix is due
        self._c = (_estimator.Filter(self._k, self._imu_raw, self._baro_alt, sens, self._gps_due, self.home,
                                     ned_from_geodetic, Estimate)
                   if self._use_c and sens is not None else None)
        if self._c is not None:
            self.update = self._c.update       # the instance's own: one call per step, no wrapper
        else:
            self.__dict__.pop("update", None)

    @property
    def compiled(self) -> bool:
        """True if `update` runs in C (sitl/_estimator.c)."""
        return self._c is not None

    @property
    def last_gps(self):
        """The latest GPS sample (for GPS_RAW_INT), None before the first fix."""
        return self._c.last_gps if self._c is not None else self._last_gps

    def _imu_sample(self, state):
        imu = self.sensors.imu(state)
        return tuple(imu.accel_body), tuple(imu.gyro)

    def _baro_sample(self, state) -> float:
        return self.sensors.baro(state).alt_m

    def _gains(self, tc: float) -> tuple[float, float, float]:
        return 3.0 / tc, 3.0 / (tc * tc), 1.0 / (tc * tc * tc)

    def update(self, state) -> Estimate:
        q = tuple(state.quat)
        sens = self.sensors
        if sens is None:
            return Estimate(state.time_s, tuple(state.pos_ned), tuple(state.vel_ned), q,
                            tuple(state.euler), tuple(state.gyro), tuple(state.accel_body))
        acc, gyro = self._imu_raw(state)
        t = state.time_s
        if not self._init:
            self._init = True
            self._t = t
            p0, v0 = state.pos_ned, state.vel_ned
            self._x = (p0[0], p0[1], p0[2], v0[0], v0[1], v0[2]) + (0.0,) * 9
            self._baro_ref = self._baro_alt(state) + state.pos_ned[2]   # baro altitude of home
        dt = t - self._t
        self._t = t
        (pn, pe, pd, vn, ve, vd, cn, ce, cd, an_c, ae_c, ad_c, en, ee, ed) = self._x
        if dt > 0.0:
            # specific force rotated to NED with the attitude, plus gravity
            w, x, y, z = q
            fx, fy, fz = acc
            an = (1.0 - 2.0 * (y * y + z * z)) * fx + 2.0 * (x * y - w * z) * fy + 2.0 * (x * z + w * y) * fz
            ae = 2.0 * (x * y + w * z) * fx + (1.0 - 2.0 * (x * x + z * z)) * fy + 2.0 * (y * z - w * x) * fz
            ad = 2.0 * (x * z - w * y) * fx + 2.0 * (y * z + w * x) * fy + (1.0 - 2.0 * (x * x + y * y)) * fz + G
            if dt != self._gdt:
                self._gdt = dt
                k1, k2, k3, z1, z2, z3 = self._k
                self._g = (k1 * dt, k2 * dt, k3 * dt, z1 * dt, z2 * dt, z3 * dt)
            g1, g2, g3, h1, h2, h3 = self._g
            hdt2 = 0.5 * dt * dt
            # third-order complementary filter, each axis: corrections from the last error, then propagation
            pn, vn, cn, an_c = predict(pn, vn, cn, an_c, en, g1, g2, g3, an, dt, hdt2)
            pe, ve, ce, ae_c = predict(pe, ve, ce, ae_c, ee, g1, g2, g3, ae, dt, hdt2)
            pd, vd, cd, ad_c = predict(pd, vd, cd, ad_c, ed, h1, h2, h3, ad, dt, hdt2)
            gve0, gve1 = self._gps_vel_err
            # (gps() returns None until the next fix is due: skip the call when the model says so)
            gps = sens.gps(state) if not self._gps_due or t + 1e-9 >= sens.gps_due_s else None
            if gps is not None:
                self._last_gps = gps
                if getattr(gps, "fix_type", 3) >= 3:
                    n, e_, _d = ned_from_geodetic(self.home, gps.lat_deg, gps.lon_deg, gps.alt_m)
                    en = n - (pn + cn)
                    ee = e_ - (pe + ce)
                    gv = gps.vel_ned
                    gve0 = gv[0] - vn
                    gve1 = gv[1] - ve
            # GPS velocity error blended in smoothly (time constant 0.5 s, 20 % per fix interval)
            k = dt * 2.0 * 0.2
            vn += gve0 * k
            ve += gve1 * k
            self._gps_vel_err = (gve0 - gve0 * k, gve1 - gve1 * k)
            ed = (self._baro_ref - self._baro_alt(state)) - (pd + cd)
            self._x = (pn, pe, pd, vn, ve, vd, cn, ce, cd, an_c, ae_c, ad_c, en, ee, ed)
        return Estimate(t, (pn + cn, pe + ce, pd + cd), (vn, ve, vd), q, tuple(state.euler), gyro, acc)
