"""Motors of the ArduCopter-like: spool states, the quad-X mix with its priorities, thrust linearisation.

Follows libraries/AP_Motors/AP_MotorsMulticopter.cpp (output_logic, the spool states, the throttle
hover learning, thr_lin's thrust curve MOT_THST_EXPO between MOT_SPIN_MIN and MOT_SPIN_MAX) and
AP_MotorsMatrix.cpp (output_armed_stabilizing: factors normalised to +-0.5, roll and pitch always fit,
yaw limited to the room left, at least MOT_YAW_HEADROOM, everything scaled when it cannot fit, and
throttle giving way, "best throttle for attitude") at ArduPilot 90700977.

Canonical motor order: 0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW; body
axes FRD (positive roll lowers the right side, positive pitch raises the nose, positive yaw turns
the nose right; a CCW propeller's drag yaws the body clockwise).

The mix and the thrust curve also run in C where `make setup` built sitl/arducopter/_acatt.c
(`motors`), bit for bit the same (tests/test_flight_stacks.py compares both).
"""
from __future__ import annotations

import math

from aircraft import native
from sitl.control.mathutil import constrain

_acatt = native.load("sitl.arducopter._acatt")    # the mix and the thrust curve in C (setup.py; optional)

# spool states (AP_Motors::SpoolState)
SHUT_DOWN, GROUND_IDLE, SPOOLING_UP, THROTTLE_UNLIMITED, SPOOLING_DOWN = range(5)
Limits = tuple[bool, bool, bool, bool]        # roll/pitch, yaw, throttle lower, throttle upper


def _min4(a: float, b: float, c: float, d: float) -> float:
    """min(a, b, c, d), the first of equal values kept (as _acatt.c's min4)."""
    m = b if b < a else a
    if c < m:
        m = c
    return d if d < m else m


def _max4(a: float, b: float, c: float, d: float) -> float:
    """max(a, b, c, d), the first of equal values kept (as _acatt.c's max4)."""
    m = b if b > a else a
    if c > m:
        m = c
    return d if d > m else m


def ardupilot_mix(throttle: float, roll: float, pitch: float, yaw: float, throttle_avg_max: float,
                  yaw_headroom: float, out: list) -> Limits:
    """Mix into `out` (4 thrusts 0..1) as output_armed_stabilizing; the limit flags (rp, yaw, throttle lower, upper)."""
    lim_rp = lim_yaw = lim_lo = lim_hi = False
    if throttle <= 0.0:
        throttle = 0.0
        lim_lo = True
    if throttle >= 1.0:
        throttle = 1.0
        lim_hi = True
    tam = throttle_avg_max
    if tam < throttle:
        tam = throttle
    elif tam > 1.0:
        tam = 1.0
    # roll + pitch (factors +-0.5)
    r = 0.5 * roll
    p = 0.5 * pitch
    m0 = -r + p
    m1 = r - p
    m2 = r + p
    m3 = -r - p
    rp_low = _min4(m0, m1, m2, m3)
    rp_high = _max4(m0, m1, m2, m3)
    if rp_high - rp_low > 1.0 or tam < -rp_low:
        lim_rp = True
    best = 0.5 if tam > 0.5 else tam
    yaw_allowed = yaw_headroom
    room = best + rp_low
    r2 = 1.0 - (best + rp_high)
    if r2 < room:
        room = r2
    if room > yaw_allowed:
        yaw_allowed = room
    y = 0.5 * yaw
    if y > yaw_allowed:
        y = yaw_allowed
        lim_yaw = True
    elif y < -yaw_allowed:
        y = -yaw_allowed
        lim_yaw = True
    m0 += y
    m1 += y
    m2 -= y
    m3 -= y
    lo = _min4(m0, m1, m2, m3)
    hi = _max4(m0, m1, m2, m3)
    scale = 1.0
    if hi - lo > 1.0:
        scale = 1.0 / (hi - lo)
    if tam + lo < 0.0:
        s2 = -tam / lo
        if s2 < scale:
            scale = s2
    hi *= scale
    lo *= scale
    best = -lo
    adj = throttle - best
    if scale < 1.0:
        lim_rp = lim_yaw = True
        if adj > 0.0:
            lim_hi = True
        adj = 0.0
    elif adj < 0.0:
        adj = 0.0
    elif adj > 1.0 - (best + hi):
        adj = 1.0 - (best + hi)
        lim_hi = True
    base = best + adj
    out[0] = base + scale * m0
    out[1] = base + scale * m1
    out[2] = base + scale * m2
    out[3] = base + scale * m3
    return lim_rp, lim_yaw, lim_lo, lim_hi


class Motors:
    """The spool state machine, the hover throttle it learns, and the output of four motors 0..1."""

    def __init__(self, params: dict[str, float], compiled: bool | None = None) -> None:
        self._c = _acatt.motors if native.use(_acatt, compiled) else None   # None: unless CPSDIFF_PURE_PYTHON=1
        self.spool = SHUT_DOWN
        self.spool_ratio = 0.0
        self.limits: Limits = (False, False, True, False)
        self.out = [0.0, 0.0, 0.0, 0.0]         # the mix's thrusts before the curve
        self.configure(params)
        self.thr_hover = params["MOT_THST_HOVER"]   # AP_Motors::_throttle_hover

    def configure(self, p: dict[str, float]) -> None:
        """Read MOT_* (every parameter change)."""
        self.spin_arm = p["MOT_SPIN_ARM"]
        self.spin_min = p["MOT_SPIN_MIN"]
        self.spin_max = p["MOT_SPIN_MAX"]
        e = p["MOT_THST_EXPO"]
        # thrust linearisation constants: actuator = spin_min + (a + sqrt(b + c * thrust)) * k
        self.expo_k = ((e - 1.0, (1.0 - e) * (1.0 - e), 4.0 * e, 0.5 * (p["MOT_SPIN_MAX"] - p["MOT_SPIN_MIN"]) / e)
                       if e > 0.0 else None)
        self.headroom = p["MOT_YAW_HEADROOM"] * 0.001
        self.spool_time = max(0.05, p["MOT_SPOOL_TIME"])
        self.hover_learn = p["MOT_HOVER_LEARN"]

    def set_hover(self, value: float) -> None:
        """MOT_THST_HOVER set by a ground station: the learned hover throttle starts again there."""
        self.thr_hover = constrain(float(value), 0.125, 0.6875)

    def arm(self) -> None:
        """Armed: at ground idle (MOT_SPIN_ARM)."""
        self.spool = GROUND_IDLE
        self.spool_ratio = 0.0

    def shut_down(self) -> None:
        """Disarmed: no output."""
        self.spool = SHUT_DOWN
        self.spool_ratio = 0.0

    def spool_up(self) -> None:
        """A takeoff: spool from idle toward full throttle range over MOT_SPOOL_TIME."""
        if self.spool in (SHUT_DOWN, GROUND_IDLE):
            self.spool = SPOOLING_UP
            self.spool_ratio = 0.0

    def spool_down(self) -> None:
        """Landed: spool down to ground idle (from the full range only)."""
        if self.spool == THROTTLE_UNLIMITED:
            self.spool = SPOOLING_DOWN

    def output_logic(self, dt: float, landed: bool, taking_off: bool) -> bool:
        """One step of the spool state machine (100 Hz); True when it has just reached the full range."""
        s = self.spool
        step = dt / self.spool_time
        if s == SPOOLING_UP:
            self.spool_ratio += step
            if self.spool_ratio >= 1.0:
                self.spool_ratio = 1.0
                self.spool = THROTTLE_UNLIMITED
                return True
        elif s == SPOOLING_DOWN:
            self.spool_ratio -= step
            if self.spool_ratio <= 0.0:
                self.spool_ratio = 0.0
                self.spool = GROUND_IDLE
        elif s == GROUND_IDLE:
            self.spool_ratio = 0.0
        elif s == THROTTLE_UNLIMITED:
            self.spool_ratio = 1.0
            # a landed vehicle with nothing to do spools down (make_safe_ground_handling)
            if landed and not taking_off:
                self.spool = SPOOLING_DOWN
        return False

    def output_spooling(self) -> tuple[float, float, float, float]:
        """The output below the full range: MOT_SPIN_ARM at idle, blended toward MOT_SPIN_MIN while spooling."""
        spin_arm = self.spin_arm
        if self.spool == GROUND_IDLE:
            return (spin_arm, spin_arm, spin_arm, spin_arm)
        v = spin_arm + (self.spin_min - spin_arm) * self.spool_ratio
        return (v, v, v, v)

    def output(self, thr: float, roll: float, pitch: float, yaw: float,
               mix: float) -> tuple[float, float, float, float]:
        """The four motor commands of a throttle, roll, pitch and yaw demand and the throttle/attitude mix."""
        tam = thr * (1.0 - mix) + self.thr_hover * mix
        if tam < thr:
            tam = thr
        out = self.out
        spin_min = self.spin_min
        c = self._c
        if c is not None:                    # the same in C (sitl/arducopter/_acatt.c)
            self.limits, m = c(thr, roll, pitch, yaw, tam, self.headroom, out, self.expo_k, spin_min, self.spin_max)
            return m
        self.limits = ardupilot_mix(thr, roll, pitch, yaw, tam, self.headroom, out)
        t0, t1, t2, t3 = (constrain(t, 0.0, 1.0) for t in out)
        ex = self.expo_k
        if ex is not None:                   # thrust linearisation (MOT_THST_EXPO)
            a, b, c, k = ex
            return (spin_min + (a + math.sqrt(b + c * t0)) * k, spin_min + (a + math.sqrt(b + c * t1)) * k,
                    spin_min + (a + math.sqrt(b + c * t2)) * k, spin_min + (a + math.sqrt(b + c * t3)) * k)
        span = self.spin_max - spin_min
        return (spin_min + span * t0, spin_min + span * t1, spin_min + span * t2, spin_min + span * t3)

    def update_throttle_hover(self, thr_out: float, dt: float, params: dict[str, float]) -> None:
        """Learn the hover throttle in a steady hover (MOT_HOVER_LEARN 1; 2 also stores it in MOT_THST_HOVER)."""
        th = self.thr_hover + (dt / (dt + 10.0)) * (thr_out - self.thr_hover)
        self.thr_hover = 0.125 if th < 0.125 else (0.6875 if th > 0.6875 else th)
        if self.hover_learn >= 2:
            params["MOT_THST_HOVER"] = self.thr_hover
