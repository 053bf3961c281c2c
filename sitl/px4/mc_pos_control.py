"""The position controller of the PX4-like (50 Hz): trajectory setpoints to a thrust vector and an attitude setpoint.

Follows src/modules/mc_pos_control/PositionControl/PositionControl.cpp at PX4 02e73e3b: P position
(MPC_XY_P, MPC_Z_P) with the velocity feed-forward, constrainXY's priority to the position correction
within MPC_XY_VEL_MAX, the velocity PID in acceleration units (MPC_*_VEL_*_ACC, the D term on the
filtered acceleration, MPC_VELD_LP), acceleration to thrust with horizontal/vertical decoupling, the
tilt limit (MPC_TILTMAX_AIR, MPC_TILTMAX_LND until flying), thrust limits with vertical priority and
MPC_THR_XY_MARG, vertical and horizontal anti-windup; the attitude setpoint from the thrust direction
and the yaw (ControlMath.cpp bodyzToAttitude); the takeoff ramp's climb limit of
MulticopterPositionControl.cpp (Takeoff::updateRamp); a new hover thrust estimate taken in
without a thrust step (updateHoverThrust moves the vertical integrator by the difference).
"""
from __future__ import annotations

import math

from sitl.control.mathutil import GRAVITY, constrain, lp_alpha
from sitl.core import Estimate
from sitl.px4.flight_tasks import FlightTask
from sitl.px4.hover_thrust_estimator import HoverThrustEstimator
from sitl.px4.land_detector import LandDetector
from sitl.px4.takeoff import FLIGHT, RAMPUP, READY, SPOOLUP, Takeoff
from sitl.px4.topics import Triplet

Quat = tuple[float, float, float, float]
Vector = tuple[float, float, float]


def quat_from_columns(xx: float, xy: float, xz: float, yx: float, yy: float, yz: float,
                      zx: float, zy: float, zz: float) -> Quat:
    """Quaternion of the rotation matrix with columns (body x, body y, body z) in NED."""
    # matrix elements R[row][col]: R00=xx R10=xy R20=xz, R01=yx ..., R02=zx ...
    tr = xx + yy + zz
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        return (0.25 * s, (yz - zy) / s, (zx - xz) / s, (xy - yx) / s)
    if xx > yy and xx > zz:
        s = math.sqrt(1.0 + xx - yy - zz) * 2.0
        return ((yz - zy) / s, 0.25 * s, (yx + xy) / s, (zx + xz) / s)
    if yy > zz:
        s = math.sqrt(1.0 + yy - xx - zz) * 2.0
        return ((zx - xz) / s, (yx + xy) / s, 0.25 * s, (zy + yz) / s)
    s = math.sqrt(1.0 + zz - xx - yy) * 2.0
    return ((xy - yx) / s, (zx + xz) / s, (zy + yz) / s, 0.25 * s)


def body_z_to_attitude(thr: Vector, yaw: float) -> Quat:
    """The attitude whose body z is along -thrust, heading yaw (ControlMath::bodyzToAttitude)."""
    tn = math.sqrt(thr[0] * thr[0] + thr[1] * thr[1] + thr[2] * thr[2])
    zx, zy, zz = (-thr[0] / tn, -thr[1] / tn, -thr[2] / tn) if tn > 1e-6 else (0.0, 0.0, 1.0)
    ycx, ycy = -math.sin(yaw), math.cos(yaw)
    # body x = y_C x body_z
    bxx = ycy * zz
    bxy = -ycx * zz
    bxz = ycx * zy - ycy * zx
    if zz < 0.0:
        bxx, bxy, bxz = -bxx, -bxy, -bxz
    n = math.sqrt(bxx * bxx + bxy * bxy + bxz * bxz)
    bxx, bxy, bxz = bxx / n, bxy / n, bxz / n
    # body y = body_z x body_x
    byx = zy * bxz - zz * bxy
    byy = zz * bxx - zx * bxz
    byz = zx * bxy - zy * bxx
    return quat_from_columns(bxx, bxy, bxz, byx, byy, byz, zx, zy, zz)


class PositionControl:
    """vehicle_attitude_setpoint (q_sp, thrust) from the trajectory setpoint; the velocity integrators."""

    def __init__(self, params: dict[str, float], dt: float) -> None:
        self.dt = dt                          # the loop's period (MPC_VELD_LP's filter)
        self.vel_dot = [0.0, 0.0, 0.0]        # the kinematic acceleration NED, low-passed (D term, hover estimator)
        self.vel_int = [0.0, 0.0, 0.0]
        self.q_sp: Quat = (1.0, 0.0, 0.0, 0.0)
        self.thrust = 0.0
        self.acc_z = 0.0                      # the last vertical acceleration setpoint (updateHoverThrust)
        self.configure(params)

    def configure(self, p: dict[str, float]) -> None:
        """Read MPC_* (every parameter change)."""
        self.a_veld = lp_alpha(p["MPC_VELD_LP"], self.dt)
        self.tilt_max = math.radians(p["MPC_TILTMAX_AIR"])
        self.tilt_lnd = math.radians(p["MPC_TILTMAX_LND"])
        # velocity PID gains (acceleration units): P, I, D, each (x, y, z)
        self.vel_gains = ((p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"]),
                          (p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"]),
                          (p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"]))

    def update_vel_dot(self, est: Estimate) -> None:
        """The earth-frame kinematic acceleration from the specific force, low-passed at MPC_VELD_LP."""
        w, x, y, z = est.quat
        fx, fy, fz = est.accel_body
        an = (1.0 - 2.0 * (y * y + z * z)) * fx + 2.0 * (x * y - w * z) * fy + 2.0 * (x * z + w * y) * fz
        ae = 2.0 * (x * y + w * z) * fx + (1.0 - 2.0 * (x * x + z * z)) * fy + 2.0 * (y * z - w * x) * fz
        adn = 2.0 * (x * z - w * y) * fx + 2.0 * (y * z + w * x) * fy + (1.0 - 2.0 * (x * x + y * y)) * fz + GRAVITY
        a = self.a_veld
        vd = self.vel_dot
        vd[0] += (an - vd[0]) * a
        vd[1] += (ae - vd[1]) * a
        vd[2] += (adn - vd[2]) * a

    def update(self, est: Estimate, dt: float, triplet: Triplet, task: FlightTask, takeoff: Takeoff,
               land: LandDetector, hte: HoverThrustEstimator, params: dict[str, float]) -> None:
        """One step: self.q_sp and self.thrust (idle on the ground: zero thrust at the vehicle's attitude)."""
        kind = triplet.task
        if land.landed and kind != "takeoff" or takeoff.state in (SPOOLUP, READY) or kind == "idle":
            self.thrust = 0.0
            self.q_sp = est.quat
            self.vel_int = [0.0, 0.0, 0.0]
            return
        hover = hte.hover
        if kind == "manual":
            thr = (0.0, 0.0, -hover)          # stabilized with centred sticks: level, hover thrust
        else:
            thr = self._thrust(est, dt, triplet, task, takeoff, land, hover, params)
            if params["MPC_USE_HTE"] and not land.landed and takeoff.state == FLIGHT:
                hte.update(self.thrust, est.euler, self.vel_dot[2], dt)
                if hte.hover != hover:
                    # updateHoverThrust: the integrator absorbs the change, so the thrust does not jump
                    # (a = (a - g) x old / new + g keeps (a - g) x hover / g)
                    az = self.acc_z
                    self.vel_int[2] += (az - GRAVITY) * hover / hte.hover + GRAVITY - az
        self.thrust = math.sqrt(thr[0] * thr[0] + thr[1] * thr[1] + thr[2] * thr[2])
        self.q_sp = body_z_to_attitude(thr, task.yaw_sp_prev)

    def _velocity_setpoint(self, est: Estimate, triplet: Triplet, task: FlightTask, takeoff: Takeoff,
                           land: LandDetector, prm: dict[str, float]) -> tuple[Vector, Vector, bool]:
        """(velocity setpoint, acceleration feed-forward, horizontal control on) from P position plus feed-forward."""
        p = est.pos_ned
        tx, ty, tz = task.traj
        if triplet.task == "altitude":
            psp_z = triplet.target[2]
            vff = (0.0, 0.0, 0.0)
            aff = (0.0, 0.0, 0.0)
            vsx = vsy = 0.0
            xy = False
        else:
            psp_z = tz.x
            vff = (tx.v, ty.v, tz.v)
            aff = (tx.a, ty.a, tz.a)
            kp_xy = prm["MPC_XY_P"]
            vsx, vsy = _constrain_xy((tx.x - p[0]) * kp_xy, (ty.x - p[1]) * kp_xy, vff, prm["MPC_XY_VEL_MAX"])
            xy = True
        vsz = (psp_z - p[2]) * prm["MPC_Z_P"] + vff[2]
        # the flight task's constraint (1.2 x MPC_Z_V_AUTO_UP) within MPC_Z_VEL_MAX_UP
        up_lim = min(prm["MPC_Z_VEL_MAX_UP"], 1.2 * prm["MPC_Z_V_AUTO_UP"])
        if takeoff.state == RAMPUP:
            # takeoff ramp (Takeoff::updateRamp): the allowed climb rate rises from "descend to zero
            # thrust" to that constraint
            vz_init = -GRAVITY / max(prm["MPC_Z_VEL_P_ACC"], 0.1)
            up_lim = vz_init + (up_lim - vz_init) * takeoff.progress
        vsz = constrain(vsz, -up_lim, max(prm["MPC_Z_VEL_MAX_DN"], task.land_speed_sp))
        if land.ground_contact and triplet.task == "land":
            vsx = vsy = 0.0
            aff = (0.0, 0.0, aff[2])
        return (vsx, vsy, vsz), aff, xy

    def _thrust(self, est: Estimate, dt: float, triplet: Triplet, task: FlightTask, takeoff: Takeoff,
                land: LandDetector, hover: float, prm: dict[str, float]) -> Vector:
        """The thrust vector (NED, normalised) of the velocity PID; the integrators step."""
        (vsx, vsy, vsz), aff, xy = self._velocity_setpoint(est, triplet, task, takeoff, land, prm)
        v = est.vel_ned
        kv, ki, kd = self.vel_gains
        vi = self.vel_int
        vi[2] = constrain(vi[2], -GRAVITY, GRAVITY)
        ve = (vsx - v[0], vsy - v[1], vsz - v[2])
        vdot = self.vel_dot
        acc = [ve[0] * kv[0] + vi[0] - vdot[0] * kd[0] + aff[0],
               ve[1] * kv[1] + vi[1] - vdot[1] * kd[1] + aff[1],
               ve[2] * kv[2] + vi[2] - vdot[2] * kd[2] + aff[2]]
        if not xy:
            acc[0] = acc[1] = 0.0
        self.acc_z = acc[2]
        # acceleration -> thrust (ACC_DECOUPLE: tilt from horizontal acceleration only)
        bx, by, bz = -acc[0], -acc[1], GRAVITY
        bn = math.sqrt(bx * bx + by * by + bz * bz)
        bx, by, bz = bx / bn, by / bn, bz / bn
        # limit tilt
        tilt_max = self.tilt_max if takeoff.state == FLIGHT else self.tilt_lnd
        if bz < math.cos(tilt_max):
            hn = math.sqrt(bx * bx + by * by)
            s = math.sin(tilt_max) / hn if hn > 1e-9 else 0.0
            bx, by, bz = bx * s, by * s, math.cos(tilt_max)
        thr_z = acc[2] * (hover / GRAVITY) - hover
        thr_min = prm["MPC_THR_MIN"]
        thr_max = prm["MPC_THR_MAX"]
        coll = min(thr_z / bz, -thr_min)
        thr = [bx * coll, by * coll, bz * coll]
        # anti-windup (vertical)
        vez = ve[2]
        if (thr[2] >= -thr_min and vez >= 0.0) or (thr[2] <= -thr_max and vez <= 0.0):
            vez = 0.0
        # vertical priority with horizontal margin
        txy = math.sqrt(thr[0] * thr[0] + thr[1] * thr[1])
        alloc_h = min(txy, prm["MPC_THR_XY_MARG"])
        tzmax2 = thr_max * thr_max - alloc_h * alloc_h
        thr[2] = max(thr[2], -math.sqrt(max(tzmax2, 0.0)))
        txymax2 = thr_max * thr_max - thr[2] * thr[2]
        txymax = math.sqrt(txymax2) if txymax2 > 0.0 else 0.0
        if txy > txymax:
            thr[0] = thr[0] / txy * txymax
            thr[1] = thr[1] / txy * txymax
        # horizontal tracking anti-windup
        px_ = thr[0] * (GRAVITY / hover)
        py_ = thr[1] * (GRAVITY / hover)
        arw = 2.0 / kv[0]
        if acc[0] * acc[0] + acc[1] * acc[1] > px_ * px_ + py_ * py_:
            lx, ly = px_, py_
        else:
            lx, ly = acc[0], acc[1]
        vex = ve[0] - arw * (acc[0] - lx)
        vey = ve[1] - arw * (acc[1] - ly)
        vi[0] += vex * ki[0] * dt
        vi[1] += vey * ki[1] * dt
        vi[2] += vez * ki[2] * dt
        return (thr[0], thr[1], thr[2])


def _constrain_xy(cvx: float, cvy: float, vff: Vector, vmax: float) -> tuple[float, float]:
    """The horizontal velocity setpoint: the correction plus the feed-forward, the correction first within vmax."""
    vsx, vsy = cvx + vff[0], cvy + vff[1]
    sp = math.sqrt(vsx * vsx + vsy * vsy)
    if sp > vmax:
        cn = math.sqrt(cvx * cvx + cvy * cvy)
        if cn >= vmax:
            vsx, vsy = cvx / cn * vmax, cvy / cn * vmax
        else:
            fx, fy = vff[0], vff[1]
            # scale the feed-forward so the sum has length vmax
            a2 = fx * fx + fy * fy
            b2 = 2.0 * (cvx * fx + cvy * fy)
            c2 = cn * cn - vmax * vmax
            k = (-b2 + math.sqrt(max(0.0, b2 * b2 - 4 * a2 * c2))) / (2 * a2) if a2 > 1e-9 else 0.0
            vsx, vsy = cvx + k * fx, cvy + k * fy
    return vsx, vsy
