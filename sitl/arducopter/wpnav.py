"""Waypoint navigation of the ArduCopter-like: S-curve legs, corner blending, the track and speed scalers, auto yaw.

Follows libraries/AC_WPNav/AC_WPNav.cpp at ArduPilot 90700977 (set_wp_destination, the legs' snap of
calc_scurve_jerk_and_snap,
set_wp_destination_next, advance_wp_target_along_track with its track scaler, set_speed_xy's shaped
speed offset, WPNAV_RADIUS and WPNAV_ACCEL_C for a "fast" waypoint), the legs of
libraries/AP_Math/SCurve.cpp (sitl/control/scurve.py) and the yaw of
AC_PosControl::calculate_yaw_and_rate_yaw (WP_YAW_BEHAVIOR 2: along the desired velocity, with its
turn-rate feed-forward).
"""
from __future__ import annotations

import math

from sitl.arducopter.poscontrol import PosControl
from sitl.control.scurve import SCurve, advance_legs
from sitl.control.shaping import shape_vel_accel
from sitl.core import Estimate

Point = tuple[float, float, float]


def _same(a: Point, b: Point) -> bool:
    return abs(a[0] - b[0]) < 1e-6 and abs(a[1] - b[1]) < 1e-6 and abs(a[2] - b[2]) < 1e-6


class WpNav:
    """Moves the position controller's desired state along straight legs between destinations (NED)."""

    def __init__(self, pos: PosControl, params: dict[str, float]) -> None:
        self.pos = pos
        self.prev = SCurve()
        self.this = SCurve()
        self.next = SCurve()
        self.configure(params)
        self.speed = self.wp_speed
        self.reset()

    def configure(self, p: dict[str, float]) -> None:
        """Read WPNAV_* and WP_YAW_BEHAVIOR (every parameter change; the vertical limits are the position controller's)."""
        self.wp_speed = max(0.2, p["WPNAV_SPEED"] * 0.01)
        self.radius = max(0.05, p["WPNAV_RADIUS"] * 0.01)
        accel = max(0.5, p["WPNAV_ACCEL"] * 0.01)
        self.accel_c = p["WPNAV_ACCEL_C"] * 0.01 if p["WPNAV_ACCEL_C"] > 0 else 2.0 * accel
        self.jerk = max(0.1, p["WPNAV_JERK"]) if p["WPNAV_JERK"] > 0 else accel
        # the legs' snap (calc_scurve_jerk_and_snap): a lean follows ATC_INPUT_TC, so a change of
        # acceleration ramps its jerk over 2 x ATC_INPUT_TC, within the roll/pitch acceleration
        # limits, then halved
        snap = self.jerk * math.pi / (2.0 * max(p["ATC_INPUT_TC"], 0.1))
        ang_acc = min(p["ATC_ACCEL_R_MAX"], p["ATC_ACCEL_P_MAX"]) * 0.01 * math.pi / 180.0 * 9.80665
        if ang_acc > 0.0:
            snap = min(snap, ang_acc)
        self.snap = 0.5 * snap
        self.yaw_along = int(p["WP_YAW_BEHAVIOR"]) in (1, 2, 3)

    def reset(self) -> None:
        """Forget the legs (the next destination starts from the desired position); keep the speed."""
        self.prev.init()
        self.this.init()
        self.next.init()
        self.fast = False
        self.reached = True
        self.active = False
        self.dest: Point | None = None
        self.next_dest: Point | None = None
        self.track_scaler = 1.0
        self.offset_vel = self.speed
        self.offset_acc = 0.0
        self.leg_speed = self.speed

    def _plan(self, leg: SCurve, origin: Point, dest: Point) -> None:
        pos = self.pos
        leg.calculate_track(origin, dest, self.speed, pos.speed_up, pos.speed_dn, pos.accel, pos.accel_zmax, self.jerk,
                          self.snap)

    def set_speed_xy(self, speed: float) -> None:
        """The horizontal speed from now on (DO_CHANGE_SPEED, RTL_SPEED), reached through the shaped offset."""
        self.speed = max(0.2, speed)
        if self.fast and self.dest is not None and self.next_dest is not None and self.next.time <= 0.0:
            self._plan(self.next, self.dest, self.next_dest)

    def set_destination(self, dest: Point) -> None:
        """Fly to `dest` next: from the last destination if one was reached, else from the desired position."""
        if self.active and self.reached and self.dest is not None:
            origin = self.dest
            self.prev, self.this = self.this, self.prev
            if self.fast and self.next.segs and self.next_dest is not None and _same(self.next_dest, dest):
                self.this, self.next = self.next, self.this
            else:
                self._plan(self.this, origin, dest)
        else:
            # start from the current desired position (stopping point of the position controller)
            pd = self.pos.pd
            origin = (pd[0], pd[1], pd[2])
            self.prev.init()
            self._plan(self.this, origin, dest)
            self.track_scaler = 1.0
            self.offset_vel = self.speed
            self.offset_acc = 0.0
        self.next.init()
        self.next_dest = None
        self.dest = tuple(dest)
        self.fast = False
        self.reached = False
        self.active = True
        self.leg_speed = self.speed

    def set_destination_next(self, nxt: Point) -> None:
        """The destination after this one: a "fast" waypoint, passed through with the corner cut, if it can be."""
        self.next_dest = tuple(nxt)
        self._plan(self.next, self.dest, self.next_dest)
        self.fast = self.next.segs != []

    def update(self, est: Estimate, dt: float, yaw: bool = True) -> None:
        """Advance the desired state along the legs (slowed while the vehicle lags), the yaw along it."""
        pos = self.pos
        pd, vd, ad = pos.pd, pos.vd, pos.ad
        f = dt / (pos.accel / self.jerk)          # the scaler's time constant: WPNAV_ACCEL / WPNAV_JERK
        self.track_scaler += (self._track_scale(est) - self.track_scaler) * (f if f < 1.0 else 1.0)
        # speed offset shaping (DO_CHANGE_SPEED)
        self.offset_vel += self.offset_acc * dt
        self.offset_acc = shape_vel_accel(self.speed, 0.0, self.offset_vel, self.offset_acc, -pos.accel, pos.accel,
                                          self.jerk, dt)
        vs = self.offset_vel / self.leg_speed if self.leg_speed > 0 else 1.0
        k = self.track_scaler * vs
        acc, finished = advance_legs(self.prev, self.this, self.next, self.radius, self.accel_c, self.fast, k * dt)
        pd[0], pd[1], pd[2] = acc[0], acc[1], acc[2]
        vd[0], vd[1], vd[2] = acc[3] * vs, acc[4] * vs, acc[5] * vs
        vs2 = vs * vs
        ad[0], ad[1], ad[2] = acc[6] * vs2, acc[7] * vs2, acc[8] * vs2
        if not self.reached and finished:
            if self.fast:
                self.reached = True
            else:
                pn, pe, pdn = est.pos_ned
                d = self.dest
                dn = pn - d[0]
                de = pe - d[1]
                dd = pdn - d[2]
                if dn * dn + de * de + dd * dd <= self.radius * self.radius:
                    self.reached = True
        # (a consumed leg holds its destination: advance_legs keeps returning its end)
        if yaw and self.yaw_along:
            self._yaw_along_velocity()
        else:
            pos.yaw_rate = 0.0

    def _track_scale(self, est: Estimate) -> float:
        """How fast the trajectory may go on, 0..1: slower when the vehicle lags behind it along the track."""
        pos = self.pos
        pd, vd = pos.pd, pos.vd
        vx, vy, vz = vd
        vl = math.sqrt(vx * vx + vy * vy + vz * vz)
        if not vl > 1e-6:
            return 1.0
        pn, pe, pdn = est.pos_ned
        ux, uy, uz = vx / vl, vy / vl, vz / vl
        err = (pd[0] - pn) * ux + (pd[1] - pe) * uy + (pd[2] - pdn) * uz
        evn, eve, evd = est.vel_ned
        tv = evn * ux + eve * uy + evd * uz
        ts = 0.05 + (tv - pos.posxy_p * err) / vl
        return 0.0 if ts < 0.0 else (1.0 if ts > 1.0 else ts)

    def _yaw_along_velocity(self) -> None:
        """Yaw along the desired horizontal velocity, with the rate of its turn (calculate_yaw_and_rate_yaw)."""
        pos = self.pos
        hx, hy = pos.vd[0], pos.vd[1]
        hs = math.sqrt(hx * hx + hy * hy)
        if hs > 0.05 * self.speed:
            axd, ayd = pos.ad[0], pos.ad[1]
            fwd = (axd * hx + ayd * hy) / hs
            tx = axd - hx * fwd / hs
            ty = ayd - hy * fwd / hs
            rate = math.sqrt(tx * tx + ty * ty) / hs
            if ty * hx - tx * hy < 0.0:
                rate = -rate
            pos.yaw = math.atan2(hy, hx)
            pos.yaw_rate = rate
        else:
            pos.yaw_rate = 0.0
