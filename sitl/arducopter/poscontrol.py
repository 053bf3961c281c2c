"""The position controller of the ArduCopter-like (100 Hz): the desired state and how the vehicle follows it.

Follows libraries/AC_AttitudeControl/AC_PosControl.cpp at ArduPilot 90700977: the desired position,
velocity and acceleration (moved by the modes, by AC_WPNav or by the kinematic input shaping of
libraries/AP_Math/control.cpp: sitl/control/shaping.py), square-root position controllers (PSC_POSXY_P,
PSC_POSZ_P), the horizontal velocity PID (PSC_VELXY_*) with acceleration feed-forward, limited to
ANGLE_MAX lean and turned into roll and pitch in the heading frame (accel_to_lean_angles), the vertical
velocity P (PSC_VELZ_P) and acceleration PID (PSC_ACCZ_*, cm/s/s in and x0.001 out as upstream) around
the hover throttle. The speed and acceleration limits are AC_WPNav's (WPNAV_*), as it sets them.
Simplification (sitl/README.md): the accel-z PID runs at this 100 Hz rate (400 Hz upstream).
"""
from __future__ import annotations

import math

from sitl.control.mathutil import GRAVITY, sqrt_controller, sqrt_controller_2d
from sitl.control.pid import PID
from sitl.control.shaping import shape_pos_vel_accel, shape_pos_vel_accel_2d
from sitl.core import Estimate
from sitl.arducopter.motors import Limits


class PosControl:
    """The desired state (position, velocity, acceleration NED, yaw) and the lean angles and throttle that follow it."""

    def __init__(self, params: dict[str, float], pid_cls: type = PID) -> None:
        self.vel_n = pid_cls(0, 0, 0, 0)      # PSC_VELXY_*, north and east
        self.vel_e = pid_cls(0, 0, 0, 0)
        self.accel_z = pid_cls(0, 0, 0, 0)    # PSC_ACCZ_*
        self.configure(params)
        self.acc_up = 0.0          # vertical acceleration (up), filtered at the loop rate
        self.reset_targets()

    def configure(self, p: dict[str, float]) -> None:
        """Read PSC_*, ANGLE_MAX, LOIT_* and the WPNAV_* limits (every parameter change)."""
        for pid in (self.vel_n, self.vel_e):
            pid.kp = p["PSC_VELXY_P"]
            pid.ki = p["PSC_VELXY_I"]
            pid.kd = p["PSC_VELXY_D"]
            pid.imax = p["PSC_VELXY_IMAX"] * 0.01
            pid.set_filters(0.0, p["PSC_VELXY_FLTE"], p["PSC_VELXY_FLTD"])
        # AC_PosControl's accel-z PID works in cm/s/s and scales its output by 0.001
        a = self.accel_z
        a.kp = p["PSC_ACCZ_P"] * 0.1
        a.ki = p["PSC_ACCZ_I"] * 0.1
        a.kd = p["PSC_ACCZ_D"] * 0.1
        a.imax = p["PSC_ACCZ_IMAX"] * 0.001
        a.set_filters(0.0, p["PSC_ACCZ_FLTE"], 0.0)
        self.speed_up = max(0.1, p["WPNAV_SPEED_UP"] * 0.01)
        self.speed_dn = max(0.1, p["WPNAV_SPEED_DN"] * 0.01)
        self.accel = max(0.5, p["WPNAV_ACCEL"] * 0.01)
        self.accel_zmax = max(0.5, p["WPNAV_ACCEL_Z"] * 0.01)
        self.jerk_xy = p["PSC_JERK_XY"]
        self.jerk_z = p["PSC_JERK_Z"]
        self.angle_max = math.radians(p["ANGLE_MAX"] * 0.01)
        self.accel_lean = GRAVITY * math.tan(self.angle_max)
        self.posxy_p = p["PSC_POSXY_P"]
        self.posz_p = p["PSC_POSZ_P"]
        self.velz_p = p["PSC_VELZ_P"]
        self.loit_speed = p["LOIT_SPEED"] * 0.01
        self.brake_accel = p["LOIT_BRK_ACCEL"] * 0.01

    def reset_targets(self) -> None:
        """Everything desired at zero, both axes controlled."""
        self.pd = [0.0, 0.0, 0.0]      # desired position NED
        self.vd = [0.0, 0.0, 0.0]
        self.ad = [0.0, 0.0, 0.0]
        self.yaw = 0.0                 # desired heading and its rate (auto yaw)
        self.yaw_rate = 0.0
        self.roll = 0.0                # the lean angles and the throttle the controller asks for
        self.pitch = 0.0
        self.thr_out = 0.0
        self.hold_xy = (0.0, 0.0)      # where a hold shapes the desired state to
        self.hold_z = 0.0
        self.xy_lim = False
        self.xy_active = True
        self.z_active = True

    def reset_xy(self) -> None:
        """Forget the horizontal velocity PIDs."""
        self.vel_n.reset()
        self.vel_e.reset()

    def update_accel(self, quat: tuple[float, float, float, float], accel_body: tuple[float, float, float]) -> None:
        """The vertical acceleration (up) from the specific force, low-passed at about 20 Hz (400 Hz)."""
        w, x, y, z = quat
        fx, fy, fz = accel_body
        acc_d = 2.0 * (x * z - w * y) * fx + 2.0 * (y * z + w * x) * fy + (1.0 - 2.0 * (x * x + y * y)) * fz + GRAVITY
        self.acc_up += (-acc_d - self.acc_up) * 0.27

    def hold_here(self, est: Estimate | None, landed: bool) -> None:
        """Desired state from the estimate; hold at the stopping point (AC_Loiter::init_target)."""
        if est is None:
            return
        pn, pe, pdn = est.pos_ned
        vn, ve, vdn = est.vel_ned
        if landed:
            vn = ve = vdn = 0.0
        self.pd = [pn, pe, pdn]
        self.vd = [vn, ve, vdn]
        self.ad = [0.0, 0.0, 0.0]
        a = self.brake_accel
        sp = math.sqrt(vn * vn + ve * ve)
        k = sp / (2.0 * a) if a > 0 else 0.0
        self.hold_xy = (pn + vn * k, pe + ve * k)
        self.hold_z = pdn + vdn * abs(vdn) / (2.0 * self.accel_zmax)
        self.yaw = est.euler[2]

    def hold_desired(self) -> None:
        """Hold where the desired state is (a mission that ends in the air)."""
        self.hold_xy = (self.pd[0], self.pd[1])
        self.hold_z = self.pd[2]

    def ground_targets(self, est: Estimate) -> None:
        """On the ground: the desired state is the vehicle's, at rest, level, no throttle."""
        self.pd = list(est.pos_ned)
        self.vd = [0.0, 0.0, 0.0]
        self.ad = [0.0, 0.0, 0.0]
        self.roll = 0.0
        self.pitch = 0.0
        self.thr_out = 0.0
        self.yaw = est.euler[2]

    def shape_z(self, target_d: float, dt: float) -> None:
        """Jerk-limited vertical move of the desired state toward a down position (input_pos_z)."""
        pd, vd, ad = self.pd, self.vd, self.ad
        # ArduPilot works in up coordinates: vel_min is -speed_down
        pu, vu, au = -pd[2], -vd[2], -ad[2]
        au = shape_pos_vel_accel(-target_d, 0.0, 0.0, pu, vu, au, -self.speed_dn, self.speed_up,
                                 -self.accel_zmax, self.accel_zmax, self.jerk_z, dt)
        pu += vu * dt + 0.5 * au * dt * dt
        vu += au * dt
        pd[2], vd[2], ad[2] = -pu, -vu, -au

    def hold_xy_run(self, dt: float, shaped: bool = True) -> None:
        """Move the horizontal desired state toward the hold point (shaped: LOIT_SPEED, LOIT_BRK_ACCEL), or put it there."""
        hx, hy = self.hold_xy
        pd, vd, ad = self.pd, self.vd, self.ad
        if shaped:
            ax, ay = shape_pos_vel_accel_2d(hx, hy, pd[0], pd[1], vd[0], vd[1], ad[0], ad[1],
                                            self.loit_speed, self.brake_accel, self.jerk_xy, dt)
            pd[0] += vd[0] * dt + 0.5 * ax * dt * dt
            pd[1] += vd[1] * dt + 0.5 * ay * dt * dt
            vd[0] += ax * dt
            vd[1] += ay * dt
            ad[0], ad[1] = ax, ay
        else:
            pd[0], pd[1] = hx, hy
            vd[0] = vd[1] = ad[0] = ad[1] = 0.0

    def run_hold(self, dt: float) -> None:
        """Hold: both axes shaped toward the hold point."""
        self.hold_xy_run(dt)
        self.shape_z(self.hold_z, dt)

    def update(self, est: Estimate, dt: float, limits: Limits, thr_hover: float) -> float:
        """Lean angles (self.roll, self.pitch) and the throttle (returned, before the angle boost) of one step."""
        pn, pe, pdn = est.pos_ned
        vn, ve, vdn = est.vel_ned
        pd, vd, ad = self.pd, self.vd, self.ad
        if self.xy_active:
            cx, cy = sqrt_controller_2d(pd[0] - pn, pd[1] - pe, self.posxy_p, self.accel, dt)
            lim = self.xy_lim
            ax = self.vel_n.update(cx + vd[0], vn, dt, lim) + ad[0]
            ay = self.vel_e.update(cy + vd[1], ve, dt, lim) + ad[1]
            am = math.sqrt(ax * ax + ay * ay)
            amax = self.accel_lean
            self.xy_lim = am > amax
            if am > amax:
                ax *= amax / am
                ay *= amax / am
            self.roll, self.pitch = self._lean_angles(ax, ay, est.euler[2])
        else:
            self.roll = 0.0
            self.pitch = 0.0
        if not self.z_active:
            return thr_hover       # STABILIZE: throttle stick centred = hover throttle
        ez = pdn - pd[2]                      # up error = desired up - actual up
        corr = sqrt_controller(ez, self.posz_p, self.accel_zmax, dt)
        lo = -self.speed_dn
        hi = self.speed_up
        corr = lo if corr < lo else (hi if corr > hi else corr)
        az_t = (corr - vd[2] - (-vdn)) * self.velz_p - ad[2]
        acc_up = self.acc_up
        limz = (limits[2] and az_t < acc_up) or (limits[3] and az_t > acc_up)
        return self.accel_z.update(az_t, acc_up, dt, limz) + thr_hover

    def _lean_angles(self, ax: float, ay: float, yaw: float) -> tuple[float, float]:
        """Roll and pitch for a horizontal acceleration in the heading frame, within ANGLE_MAX (accel_to_lean_angles)."""
        cyw = math.cos(yaw)
        syw = math.sin(yaw)
        fwd = ax * cyw + ay * syw
        rgt = -ax * syw + ay * cyw
        pitch = math.atan(-fwd / GRAVITY)
        roll = math.atan(rgt * math.cos(pitch) / GRAVITY)
        amx = self.angle_max
        return (-amx if roll < -amx else (amx if roll > amx else roll),
                -amx if pitch < -amx else (amx if pitch > amx else pitch))
