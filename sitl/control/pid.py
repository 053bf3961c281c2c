"""PID building block with an integrator limit and filtered target, error and derivative.

Follows libraries/AC_PID/AC_PID.cpp at ArduPilot 90700977: the structure of AC_PID (target filter FLTT, error filter FLTE, derivative
filter FLTD, IMAX, feed-forward, integrator frozen while the output is limited), written for speed:
filter coefficients are cached per dt and the state is plain floats.
"""
from __future__ import annotations

from .mathutil import lp_alpha


class PID:
    __slots__ = ("kp", "ki", "kd", "ff", "imax", "flt_t", "flt_e", "flt_d",
                 "target", "error", "deriv", "integrator", "_reset", "_dt", "_at", "_ae", "_ad",
                 "p_out", "d_out")

    def __init__(self, kp: float, ki: float = 0.0, kd: float = 0.0, imax: float = 0.0, *,
                 ff: float = 0.0, flt_t_hz: float = 0.0, flt_e_hz: float = 0.0, flt_d_hz: float = 0.0):
        self.kp = kp
        self.ki = ki
        self.kd = kd
        self.ff = ff
        self.imax = imax
        self.flt_t = flt_t_hz
        self.flt_e = flt_e_hz
        self.flt_d = flt_d_hz
        self._dt = -1.0
        self._at = self._ae = self._ad = 1.0
        self.reset()

    def reset(self, integrator: float = 0.0) -> None:
        self.target = 0.0
        self.error = 0.0
        self.deriv = 0.0
        self.integrator = integrator
        self._reset = True
        self.p_out = 0.0
        self.d_out = 0.0

    def set_filters(self, flt_t_hz: float, flt_e_hz: float, flt_d_hz: float) -> None:
        self.flt_t, self.flt_e, self.flt_d = flt_t_hz, flt_e_hz, flt_d_hz
        self._dt = -1.0

    def update(self, target: float, measurement: float, dt: float, limit: bool = False) -> float:
        """One step: returns P + I + D + FF*target. `limit` freezes integrator growth (anti-windup)."""
        if dt != self._dt:
            self._dt = dt
            self._at = lp_alpha(self.flt_t, dt)
            self._ae = lp_alpha(self.flt_e, dt)
            self._ad = lp_alpha(self.flt_d, dt)
        if self._reset:
            self._reset = False
            tgt = target
            err = target - measurement
            deriv = 0.0
            self.deriv = 0.0
        else:
            tgt = self.target
            tgt += (target - tgt) * self._at
            err_prev = self.error
            err = err_prev + ((tgt - measurement) - err_prev) * self._ae
            deriv = self.deriv
            if dt > 0.0:
                deriv += ((err - err_prev) / dt - deriv) * self._ad
                self.deriv = deriv
        self.target = tgt
        self.error = err
        ki = self.ki
        integ = self.integrator
        if ki != 0.0 and dt > 0.0:
            if not limit or (integ > 0.0 and err < 0.0) or (integ < 0.0 and err > 0.0):
                integ += err * ki * dt
                imax = self.imax
                if imax > 0.0:
                    integ = imax if integ > imax else (-imax if integ < -imax else integ)
                self.integrator = integ
        elif ki == 0.0:
            integ = 0.0
            self.integrator = 0.0
        p = err * self.kp
        d = deriv * self.kd
        self.p_out = p
        self.d_out = d
        return p + integ + d + tgt * self.ff
