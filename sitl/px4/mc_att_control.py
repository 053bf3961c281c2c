"""The attitude controller of the PX4-like (200 Hz): the thrust direction first, the heading mixed in, P to rates.

Follows src/modules/mc_att_control/AttitudeControl/AttitudeControl.cpp at PX4 02e73e3b: the reduced
attitude (the shortest rotation of the thrust axis), the full attitude mixed in with MC_YAW_WEIGHT,
the error quaternion's 2 x imaginary part times MC_ROLL_P, MC_PITCH_P, MC_YAW_P (given in full: the
weight only de-prioritises the yaw correction), the yaw-rate feed-forward about world z, the limits
MC_*RATE_MAX. Simplification (sitl/README.md): the newer reference model (MC_REF_*) is not modelled.

It also runs in C where `make setup` built sitl/px4/_px4rate.c (`attitude`), bit for bit this Python
(tests/test_flight_stacks.py compares both).
"""
from __future__ import annotations

import math

from aircraft import native
from sitl.control.mathutil import constrain, q_conj, q_dcm_z, q_from_two_vectors, q_mul

_px4rate = native.load("sitl.px4._px4rate")       # the attitude controller in C (setup.py; optional)
Quat = tuple[float, float, float, float]
Vector = tuple[float, float, float]


class AttitudeControl:
    """Body-rate setpoints toward an attitude setpoint, with a yaw-rate feed-forward."""

    def __init__(self, params: dict[str, float], compiled: bool | None = None) -> None:
        self._c = _px4rate.attitude if native.use(_px4rate, compiled) else None   # None: unless CPSDIFF_PURE_PYTHON=1
        self.rate_sp: Vector = (0.0, 0.0, 0.0)
        self.configure(params)

    def configure(self, p: dict[str, float]) -> None:
        """Read MC_*_P, MC_YAW_WEIGHT, MC_*RATE_MAX (every parameter change)."""
        self.yaw_w = constrain(p["MC_YAW_WEIGHT"], 0.0, 1.0)
        self.gain = (p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"])
        # the yaw gain is given in full, the weight only de-prioritises the yaw correction
        if self.yaw_w > 1e-4:
            self.gain = (self.gain[0], self.gain[1], self.gain[2] / self.yaw_w)
        self.rate_max = (math.radians(p["MC_ROLLRATE_MAX"]), math.radians(p["MC_PITCHRATE_MAX"]),
                         math.radians(p["MC_YAWRATE_MAX"]))

    def update(self, q: Quat, q_sp: Quat, yawspeed_sp: float) -> None:
        """self.rate_sp for the attitude q, the setpoint q_sp and the yaw-rate feed-forward (rad/s)."""
        c = self._c
        if c is not None:                    # the same in C (sitl/px4/_px4rate.c)
            self.rate_sp = c(q, q_sp, self.yaw_w, self.gain, yawspeed_sp, self.rate_max)
            return
        # the reduced attitude: the shortest rotation of the body z axis onto the setpoint's
        qr = q_from_two_vectors(*q_dcm_z(q), *q_dcm_z(q_sp))
        qd_red = q_sp if abs(qr[1]) > 1.0 - 1e-5 or abs(qr[2]) > 1.0 - 1e-5 else q_mul(qr, q)
        # the full attitude mixed in with the yaw weight: the yaw part of conj(qd_red) * q_sp, scaled
        w0, _, _, w3 = q_mul(q_conj(qd_red), q_sp)
        if w0 < 0.0:
            w0, w3 = -w0, -w3
        w0 = constrain(w0, -1.0, 1.0)
        w3 = constrain(w3, -1.0, 1.0)
        yw = self.yaw_w
        qd = q_mul(qd_red, (math.cos(yw * math.acos(w0)), 0.0, 0.0, math.sin(yw * math.asin(w3))))
        # the attitude error, its imaginary part through the gains
        e0, e1, e2, e3 = q_mul(q_conj(q), qd)
        if e0 < 0.0:
            e1, e2, e3 = -e1, -e2, -e3
        kp0, kp1, kp2 = self.gain
        r0 = 2.0 * e1 * kp0
        r1 = 2.0 * e2 * kp1
        r2 = 2.0 * e3 * kp2
        ys = yawspeed_sp
        if ys:
            # the yaw-rate feed-forward about world z, in the body frame
            z0, z1, z2 = q_dcm_z(q_conj(q))
            r0 += z0 * ys
            r1 += z1 * ys
            r2 += z2 * ys
        rm0, rm1, rm2 = self.rate_max
        self.rate_sp = (constrain(r0, -rm0, rm0), constrain(r1, -rm1, rm1), constrain(r2, -rm2, rm2))
