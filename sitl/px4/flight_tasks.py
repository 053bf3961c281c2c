"""The flight task of the PX4-like (50 Hz): trajectory setpoints toward the navigator's triplet, and the yaw.

Follows src/modules/flight_mode_manager/tasks/Auto/FlightTaskAuto.cpp (the triplet, the L1-style
crossing point while turning, _updateTrajConstraints, the yaw toward the waypoint for MPC_YAW_MODE 0
rate-limited by MPC_YAWRAUTO_MAX, reActivate on the ground) with src/lib/motion_planning/
PositionSmoothing.cpp (_generateVelocitySetpoint: one 3D direction scaled to the horizontal and
vertical speed limits; the time stretch when the vehicle lags more than MPC_XY_ERR_MAX),
VelocitySmoothing.cpp (sitl/control/velsmooth.py) and TrajMath.hpp (computeMaxSpeedFromDistance,
computeMaxSpeedInWaypoint, clampToXYNorm, clampToZNorm) at PX4 02e73e3b. Simplification
(sitl/README.md): the vertical time stretch of PX4 main is not included.
"""
from __future__ import annotations

import math

from sitl.control.mathutil import constrain, wrap_pi
from sitl.control.velsmooth import VelocitySmoothing, time_synchronize
from sitl.core import Estimate
from sitl.px4.takeoff import RAMPUP
from sitl.px4.topics import Point, Triplet


def max_speed_from_distance(jerk: float, accel: float, dist: float, final_speed: float) -> float:
    """The largest speed that can still brake to final_speed within dist (TrajMath::computeMaxSpeedFromDistance)."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * dist - final_speed * final_speed
    v = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    return v if v > final_speed else final_speed


def max_speed_in_waypoint(alpha: float, accel: float, d: float) -> float:
    """TrajMath::computeMaxSpeedInWaypoint: tangent circle of two legs of length d at angle alpha."""
    return math.sqrt(max(0.0, accel * d * math.tan(alpha / 2.0)))


class FlightTask:
    """trajectory_setpoint: the smoothed position, velocity and acceleration per axis, the yaw and its rate."""

    def __init__(self) -> None:
        self.traj = (VelocitySmoothing(), VelocitySmoothing(), VelocitySmoothing())
        self.yaw_sp = 0.0            # the heading asked for
        self.yaw_sp_prev = 0.0       # the rate-limited heading setpoint
        self.yawspeed_sp = 0.0
        self._yawspeed_f = 0.0
        self._max_speed_prev = 0.0
        self.land_speed_sp = 0.0     # the landing's descent speed (the position controller's limit too)

    def reset_to_ground(self, pos: Point) -> None:
        """FlightTaskAuto::reActivate on the ground: zero acceleration, 0.7 m/s *down*, at the vehicle.

        PX4 re-activates the task until the takeoff ramp starts, so a climb begins by decelerating
        that downward velocity at the ramp's acceleration (MPC_TKO_SPEED / MPC_TKO_RAMP_T).
        """
        self.traj[0].reset(0.0, 0.0, pos[0])
        self.traj[1].reset(0.0, 0.0, pos[1])
        self.traj[2].reset(0.0, 0.7, pos[2])
        self._max_speed_prev = 0.0

    def update(self, est: Estimate, dt: float, triplet: Triplet, landed: bool, takeoff_state: int,
               prm: dict[str, float]) -> None:
        """One step: the trajectory toward the triplet's target (or at the vehicle when idle), the yaw setpoint."""
        task = triplet.task
        if task in ("idle", "manual", "altitude") or landed and task != "takeoff":
            p = est.pos_ned
            v = est.vel_ned
            if landed:
                v = (0.0, 0.0, 0.0)
            for i, ax in enumerate(self.traj):
                ax.reset(0.0, v[i], p[i])
            self.yaw_sp = self.yaw_sp_prev = est.euler[2]
            self.yawspeed_sp = 0.0
            return
        if task == "takeoff" and takeoff_state < RAMPUP:
            self.reset_to_ground(est.pos_ned)
        tx, ty, tz = self.traj
        pos_traj = (tx.x, ty.x, tz.x)
        vel_traj = (tx.v, ty.v, tz.v)
        low_takeoff = task == "takeoff" and -est.pos_ned[2] < prm["MPC_LAND_ALT1"]
        if task == "land":
            vsp = self._land_velocity(est, pos_traj, triplet, prm)
        else:
            self.land_speed_sp = 0.0
            vsp = self._velocity(pos_traj, vel_traj, triplet, low_takeoff, prm)
        # integrate the trajectory (time stretch when the vehicle lags behind it)
        stretch = 1.0
        emax = prm["MPC_XY_ERR_MAX"]
        ex = pos_traj[0] - est.pos_ned[0]
        ey = pos_traj[1] - est.pos_ned[1]
        if emax > 1e-6 and ex * vel_traj[0] + ey * vel_traj[1] >= 0.0:
            stretch = 1.0 - constrain(math.sqrt(ex * ex + ey * ey) / emax, 0.0, 1.0)
        self._limits(vsp[2], low_takeoff, est.pos_ned[2], prm)
        for ax in self.traj:
            ax.update_traj(dt, stretch)
        for i, ax in enumerate(self.traj):
            ax.update_durations(vsp[i])
        time_synchronize(self.traj)
        self._yaw(est, dt, triplet, prm)

    def _land_velocity(self, est: Estimate, pos_traj: Point, triplet: Triplet, prm: dict[str, float]) -> Point:
        """A landing: down at MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below ALT2, toward the target."""
        alt = -est.pos_ned[2]
        a1, a2 = prm["MPC_LAND_ALT1"], prm["MPC_LAND_ALT2"]
        vmax_dn = prm["MPC_Z_VEL_MAX_DN"]
        ls = prm["MPC_LAND_SPEED"]
        if alt <= a2:
            vz = ls
        elif alt >= a1:
            vz = vmax_dn
        else:
            vz = ls + (vmax_dn - ls) * (alt - a2) / (a1 - a2)
        self.land_speed_sp = vz
        target = triplet.target
        ex = target[0] - pos_traj[0]
        ey = target[1] - pos_traj[1]
        dxy = math.sqrt(ex * ex + ey * ey)
        sxy = max_speed_from_distance(prm["MPC_JERK_AUTO"], prm["MPC_ACC_HOR"], dxy, 0.0)
        sxy = min(sxy, triplet.cruise)
        if dxy > 1e-3:
            return (ex / dxy * sxy, ey / dxy * sxy, vz)
        return (0.0, 0.0, vz)

    def _velocity(self, pos_traj: Point, vel_traj: Point, triplet: Triplet, low_takeoff: bool,
                  prm: dict[str, float]) -> Point:
        """PositionSmoothing::_generateVelocitySetpoint: toward the target (or the crossing point), braking in time."""
        target = triplet.target
        nxt = triplet.next if triplet.next is not None else target
        acc_rad = prm["NAV_ACC_RAD"]
        turning = self._is_turning(pos_traj, vel_traj, target, acc_rad)
        cross = self._l1_point(pos_traj, triplet.prev, target, acc_rad) if (
            turning and triplet.next is not None or turning and triplet.prev != target) else target
        xy_speed = self._max_xy_speed(pos_traj, target, nxt, acc_rad, triplet.cruise, prm)
        z_speed = self._max_z_speed(pos_traj, target, nxt, low_takeoff, prm)
        if turning:
            xy_speed = min(self._max_speed_prev, xy_speed)
        else:
            self._max_speed_prev = xy_speed
        # one 3D direction scaled to fit both limits: the slower axis limits the other, so a leg that
        # changes altitude is flown as a straight line (clampToXYNorm / clampToZNorm, accuracy 0.5)
        dx = cross[0] - pos_traj[0]
        dy = cross[1] - pos_traj[1]
        dz = cross[2] - pos_traj[2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d <= 1e-6:
            return (0.0, 0.0, 0.0)
        k = math.sqrt(xy_speed * xy_speed + z_speed * z_speed) / d
        vx, vy, vz = dx * k, dy * k, dz * k
        vxy = math.sqrt(vx * vx + vy * vy)
        if vxy > 1e-6 and xy_speed < vxy:
            f = xy_speed / vxy
            if xy_speed < 0.5 and vxy < 0.5:
                vx, vy = vx * f, vy * f
            else:
                vx, vy, vz = vx * f, vy * f, vz * f
        az = abs(vz)
        if az > 1e-6 and z_speed < az:
            f = z_speed / az
            if z_speed < 0.5 and az < 0.5:
                vz *= f
            else:
                vx, vy, vz = vx * f, vy * f, vz * f
        return (vx, vy, vz)

    def _limits(self, vz_sp: float, low_takeoff: bool, z: float, p: dict[str, float]) -> None:
        """The smoothing's limits (_updateTrajConstraints); below MPC_LAND_ALT1 a takeoff climbs at MPC_TKO_SPEED."""
        tx, ty, tz = self.traj
        for ax in (tx, ty):
            ax.max_jerk = p["MPC_JERK_AUTO"]
            ax.max_accel = p["MPC_ACC_HOR"]
            ax.max_vel = p["MPC_XY_VEL_MAX"]
        tz.max_jerk = p["MPC_JERK_AUTO"]
        if low_takeoff:
            # the takeoff speed and the ramp's acceleration apply below MPC_LAND_ALT1 only, and the
            # trajectory is held at the vehicle's altitude
            tz.max_vel = p["MPC_TKO_SPEED"]
            tz.max_accel = min(p["MPC_ACC_UP_MAX"], p["MPC_TKO_SPEED"] / max(p["MPC_TKO_RAMP_T"], 1e-3))
            tz.x = z
        elif vz_sp < 0.0:
            tz.max_vel = p["MPC_Z_V_AUTO_UP"]
            tz.max_accel = p["MPC_ACC_UP_MAX"]
        else:
            tz.max_vel = max(p["MPC_Z_V_AUTO_DN"], self.land_speed_sp)
            tz.max_accel = p["MPC_ACC_DOWN_MAX"]

    def _yaw(self, est: Estimate, dt: float, triplet: Triplet, prm: dict[str, float]) -> None:
        """Yaw toward the waypoint (MPC_YAW_MODE 0) or the item's own, rate limited (MPC_YAWRAUTO_MAX)."""
        if triplet.task == "position":
            p = est.pos_ned
            target = triplet.target
            d = math.hypot(target[0] - p[0], target[1] - p[1])
            if triplet.yaw is not None:
                self.yaw_sp = triplet.yaw
            elif d > max(prm["NAV_ACC_RAD"], 1.0) and prm["MPC_YAW_MODE"] == 0:
                self.yaw_sp = math.atan2(target[1] - p[1], target[0] - p[0])
        yrm = math.radians(prm["MPC_YAWRAUTO_MAX"])
        dyaw = wrap_pi(self.yaw_sp - self.yaw_sp_prev)
        lim = yrm * dt
        dyaw = constrain(dyaw, -lim, lim)
        ysp = wrap_pi(self.yaw_sp_prev + dyaw)
        a = dt / (dt + 0.2)
        self._yawspeed_f += (dyaw / dt - self._yawspeed_f) * a
        self.yawspeed_sp = constrain(self._yawspeed_f, -yrm, yrm)
        self.yaw_sp_prev = ysp

    @staticmethod
    def _is_turning(pos_traj: Point, vel_traj: Point, target: Point, acc_rad: float) -> bool:
        vx, vy = vel_traj[0], vel_traj[1]
        vn = math.sqrt(vx * vx + vy * vy)
        px = target[0] - pos_traj[0]
        py = target[1] - pos_traj[1]
        pn = math.sqrt(px * px + py * py)
        if vn <= 0.2 or pn <= acc_rad:
            return False
        return (vx * px + vy * py) / (vn * pn) < 0.98

    @staticmethod
    def _l1_point(pos_traj: Point, prev: Point, target: Point, acc_rad: float) -> Point:
        """The point max(NAV_ACC_RAD, 5 m) ahead on the leg from prev to target, from the trajectory's position."""
        ux, uy, uz = target[0] - prev[0], target[1] - prev[1], target[2] - prev[2]
        n = math.sqrt(ux * ux + uy * uy + uz * uz)
        if n < 1e-6:
            return target
        ux, uy, uz = ux / n, uy / n, uz / n
        rx, ry, rz = pos_traj[0] - prev[0], pos_traj[1] - prev[1], pos_traj[2] - prev[2]
        s = rx * ux + ry * uy + rz * uz
        cx, cy, cz = prev[0] + ux * s, prev[1] + uy * s, prev[2] + uz * s
        ex, ey, ez = cx - pos_traj[0], cy - pos_traj[1], cz - pos_traj[2]
        xt = math.sqrt(ex * ex + ey * ey + ez * ez)
        l1 = max(acc_rad, 5.0)
        at = math.sqrt(l1 * l1 - xt * xt) if l1 > xt else 0.0
        return (cx + at * ux, cy + at * uy, cz + at * uz)

    @staticmethod
    def _start_xy_speed(start: Point, target: Point, nxt: Point, exit_speed: float, acc_rad: float,
                        cruise: float, prm: dict[str, float]) -> float:
        dtn = math.hypot(target[0] - nxt[0], target[1] - nxt[1])
        speed_at_target = 0.0
        if dtn > 0.001 and dtn >= acc_rad:
            ax, ay = target[0] - start[0], target[1] - start[1]
            bx, by = target[0] - nxt[0], target[1] - nxt[1]
            na = math.sqrt(ax * ax + ay * ay)
            nb = math.sqrt(bx * bx + by * by)
            if na > 1e-6 and nb > 1e-6:
                c = constrain((ax * bx + ay * by) / (na * nb), -1.0, 1.0)
                alpha = constrain(math.acos(c), 0.0, math.pi - 1e-6)
                v_turn = max_speed_in_waypoint(alpha, prm["MPC_XY_TRAJ_P"] * prm["MPC_ACC_HOR"], acc_rad)
                speed_at_target = min(v_turn, exit_speed, cruise)
        d = math.hypot(start[0] - target[0], start[1] - target[1])
        v = max_speed_from_distance(prm["MPC_JERK_AUTO"], prm["MPC_ACC_HOR"], d, speed_at_target)
        return min(cruise, v)

    def _max_xy_speed(self, pos_traj: Point, target: Point, nxt: Point, acc_rad: float, cruise: float,
                      prm: dict[str, float]) -> float:
        # computeXYSpeedFromWaypoints<3>: backwards from the next waypoint
        v = self._start_xy_speed(target, nxt, nxt, 0.0, acc_rad, cruise, prm)
        return self._start_xy_speed(pos_traj, target, nxt, v, acc_rad, cruise, prm)

    def _max_z_speed(self, pos_traj: Point, target: Point, nxt: Point, low_takeoff: bool,
                     prm: dict[str, float]) -> float:
        vmax = prm["MPC_TKO_SPEED"] if low_takeoff else (
            prm["MPC_Z_V_AUTO_UP"] if target[2] < pos_traj[2] else prm["MPC_Z_V_AUTO_DN"])
        amax = prm["MPC_ACC_UP_MAX"] if target[2] < pos_traj[2] else prm["MPC_ACC_DOWN_MAX"]
        if low_takeoff:
            amax = min(amax, prm["MPC_TKO_SPEED"] / max(prm["MPC_TKO_RAMP_T"], 1e-3))
        arrival = 0.0
        if abs(target[2] - nxt[2]) > 0.001:
            sxy = math.hypot(pos_traj[0], pos_traj[1])
            txy = math.hypot(target[0], target[1])
            nxy = math.hypot(nxt[0], nxt[1])
            ax, az = txy - sxy, target[2] - pos_traj[2]
            bx, bz = txy - nxy, target[2] - nxt[2]
            na = math.sqrt(ax * ax + az * az)
            nb = math.sqrt(bx * bx + bz * bz)
            if na > 1e-6 and nb > 1e-6:
                alpha = constrain(math.acos(constrain((ax * bx + az * bz) / (na * nb), -1.0, 1.0)), 0.0, math.pi - 1e-6)
                arrival = min(max_speed_in_waypoint(alpha, amax, prm["NAV_MC_ALT_RAD"]), vmax)
        d = abs(target[2] - pos_traj[2])
        return min(vmax, max_speed_from_distance(prm["MPC_JERK_AUTO"], amax, d, arrival))
