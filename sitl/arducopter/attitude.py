"""The attitude controller of the ArduCopter-like (400 Hz): Euler input shaping, the attitude error
through square-root angle controllers, the rate feed-forward; and the throttle it passes on.

Follows libraries/AC_AttitudeControl/AC_AttitudeControl.cpp (input_euler_angle_roll_pitch_yaw,
attitude_controller_run_quat, input_shaping_angle, euler_rate_to_ang_vel, the angle P with
sqrt_controller) and AC_AttitudeControl_Multi.cpp (get_throttle_boosted, update_throttle_rpy_mix) at
ArduPilot 90700977. Simplification (sitl/README.md): the thrust/heading split of the attitude error
is a plain 3-axis axis-angle error.

The angle loop also runs in C where `make setup` built sitl/arducopter/_acatt.c (`attitude`, for
positive gains and limits), bit for bit this Python (tests/test_flight_stacks.py compares both).
"""
from __future__ import annotations

import math

from aircraft import native
from sitl.control.mathutil import q_conj, q_from_euler, q_mul, sqrt_controller, wrap_pi

_acatt = native.load("sitl.arducopter._acatt")    # the angle loop in C (setup.py; optional)
Vector = tuple[float, float, float]


def slew(d: float, r: float, dv: float) -> float:
    """d limited to r +- dv (a rate target moved by at most an acceleration times dt)."""
    return r + dv if d > r + dv else (r - dv if d < r - dv else d)


def rotation_vector(q: tuple[float, float, float, float]) -> Vector:
    """The rotation of a quaternion as a vector (axis times angle), the short way round."""
    ew, ex, ey, ez = q
    if ew < 0.0:
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    vn = math.sqrt(ex * ex + ey * ey + ez * ez)
    k = 2.0 * math.atan2(vn, ew) / vn if vn > 1e-9 else 2.0
    return ex * k, ey * k, ez * k


def euler_rate_to_body(euler: Vector, rate: Vector) -> Vector:
    """Euler angle rates at an attitude as body rates (euler_rate_to_ang_vel)."""
    sr, cr = math.sin(euler[0]), math.cos(euler[0])
    sp, cp = math.sin(euler[1]), math.cos(euler[1])
    return (rate[0] - sp * rate[2], cr * rate[1] + sr * cp * rate[2], -sr * rate[1] + cr * cp * rate[2])


class AttitudeControl:
    """Shapes the Euler attitude target, turns the attitude error into body-rate targets, passes the throttle on."""

    def __init__(self, params: dict[str, float], compiled: bool | None = None) -> None:
        self._c = _acatt.attitude if native.use(_acatt, compiled) else None   # None: unless CPSDIFF_PURE_PYTHON=1
        self.euler = [0.0, 0.0, 0.0]       # the shaped attitude target (roll, pitch, yaw)
        self.rate = [0.0, 0.0, 0.0]        # and its Euler rates
        self.configure(params)
        self.thr_mix = self.mix_min         # the throttle/attitude priority (throttle_rpy_mix)

    def configure(self, p: dict[str, float]) -> None:
        """Read ATC_* (every parameter change)."""
        self.ang_p = (p["ATC_ANG_RLL_P"], p["ATC_ANG_PIT_P"], p["ATC_ANG_YAW_P"])
        self.acc_max = (math.radians(p["ATC_ACCEL_R_MAX"] * 0.01), math.radians(p["ATC_ACCEL_P_MAX"] * 0.01),
                        math.radians(p["ATC_ACCEL_Y_MAX"] * 0.01))
        self.tc_p = 1.0 / max(0.01, p["ATC_INPUT_TC"])      # the input shaping's gain, 1 / ATC_INPUT_TC
        self.slew_yaw = math.radians(p["ATC_SLEW_YAW"] * 0.01)
        self.mix_min = p["ATC_THR_MIX_MIN"]
        self.mix_max = p["ATC_THR_MIX_MAX"]
        self.angle_boost = p["ATC_ANGLE_BOOST"] > 0
        # the C loop's six square-root controllers, (linear range, half of it, 2 x limit): the input
        # shaping's three then the angle P's (ATC_ANG_*_P); only where every gain and limit is positive
        gains = (self.tc_p,) * 3 + self.ang_p
        if all(a > 0.0 for a in self.acc_max) and all(k > 0.0 for k in self.ang_p):
            lims = [(lim / (k * k), lim) for k, lim in zip(gains, self.acc_max * 2)]
            self._sq = tuple((lin, 0.5 * lin, 2.0 * lim) for lin, lim in lims)
        else:
            self._sq = None

    def relax(self, euler: Vector) -> None:
        """The target at the vehicle's attitude, at rest (motors not spooled up, or a reset)."""
        self.euler = [euler[0], euler[1], euler[2]]
        self.rate = [0.0, 0.0, 0.0]

    def update(self, roll: float, pitch: float, yaw: float, yaw_rate: float, quat: tuple[float, float, float, float],
               dt: float) -> Vector:
        """Body-rate targets (rad/s) toward the roll, pitch, yaw targets (with a yaw-rate feed-forward)."""
        c = self._c
        if c is not None and self._sq is not None and dt > 0.0:      # the same in C (sitl/arducopter/_acatt.c)
            return c(self._sq, self.euler, self.rate, self.tc_p, self.acc_max, roll, pitch, yaw, yaw_rate,
                     self.slew_yaw, quat, self.ang_p, dt)
        return self._update(roll, pitch, yaw, yaw_rate, quat, dt)

    def _update(self, roll: float, pitch: float, yaw: float, yaw_rate: float, quat: tuple[float, float, float, float],
                dt: float) -> Vector:
        # input shaping toward the Euler targets (input_euler_angle_roll_pitch_yaw): a square-root
        # approach at 1 / ATC_INPUT_TC within ATC_ACCEL_*_MAX, the yaw also within ATC_SLEW_YAW
        ae, ar = self.euler, self.rate
        tc_p = self.tc_p
        amr, amp, amy = self.acc_max
        ar[0] = d = slew(sqrt_controller(roll - ae[0], tc_p, amr, dt), ar[0], amr * dt)
        ae[0] += d * dt
        ar[1] = d = slew(sqrt_controller(pitch - ae[1], tc_p, amp, dt), ar[1], amp * dt)
        ae[1] += d * dt
        d = sqrt_controller(wrap_pi(yaw - ae[2]), tc_p, amy, dt) + yaw_rate
        sl = self.slew_yaw
        d = sl if d > sl else (-sl if d < -sl else d)
        ar[2] = d = slew(d, ar[2], amy * dt)
        ae[2] = wrap_pi(ae[2] + d * dt)
        # the attitude error to the shaped target, through the angle P, plus the target's own rates
        ex, ey, ez = rotation_vector(q_mul(q_conj(quat), q_from_euler(ae[0], ae[1], ae[2])))
        ff = euler_rate_to_body(ae, ar)
        kp = self.ang_p
        return (sqrt_controller(ex, kp[0], amr, dt) + ff[0], sqrt_controller(ey, kp[1], amp, dt) + ff[1],
                sqrt_controller(ez, kp[2], amy, dt) + ff[2])

    def throttle_boosted(self, thr: float, euler: Vector) -> float:
        """The throttle with the angle boost (ATC_ANGLE_BOOST: more throttle as the vehicle tilts), within 0..1."""
        cos_tilt = math.cos(euler[0]) * math.cos(euler[1])
        if self.angle_boost:
            inv = 10.0 * cos_tilt
            inv = 0.0 if inv < 0.0 else (1.0 if inv > 1.0 else inv)
            thr = thr * inv / (0.5 if cos_tilt < 0.5 else (1.0 if cos_tilt > 1.0 else cos_tilt))
        return 0.0 if thr < 0.0 else (1.0 if thr > 1.0 else thr)

    def update_throttle_mix(self, prefer_throttle: bool, dt: float) -> None:
        """Slew the throttle/attitude mix toward ATC_THR_MIX_MIN (prefer_throttle) or ATC_THR_MIX_MAX."""
        target = self.mix_min if prefer_throttle else self.mix_max
        m = self.thr_mix
        d = target - m
        lo = -0.5 * dt
        hi = 2.0 * dt
        m += lo if d < lo else (hi if d > hi else d)
        self.thr_mix = m
