"""LAND of the ArduCopter-like: hold the landing point, descend at LAND_SPEED_HIGH then LAND_SPEED, touch down.

Follows ArduCopter/mode_land.cpp and Mode::land_run_vertical_control / land_run_horizontal_control of
ArduCopter/mode.cpp at ArduPilot 90700977: above LAND_ALT_LOW at LAND_SPEED_HIGH (0: WPNAV_SPEED_DN),
slowing with a square-root profile to LAND_SPEED below it; the horizontal hold stops shaping once the
land detector says "maybe landed".
"""
from __future__ import annotations

from sitl.arducopter.copter import Copter
from sitl.control.mathutil import constrain, sqrt_controller
from sitl.control.shaping import shape_vel_accel
from sitl.core import Estimate


class ModeLand:
    """The landing descent at a point (the vehicle's, or a mission item's)."""

    def __init__(self, copter: Copter) -> None:
        self.copter = copter
        self.configure(copter.params)

    def configure(self, p: dict[str, float]) -> None:
        """Read LAND_* (every parameter change)."""
        self.speed = abs(p["LAND_SPEED"]) * 0.01
        self.speed_high = p["LAND_SPEED_HIGH"] * 0.01 if p["LAND_SPEED_HIGH"] > 0 else self.copter.pos.speed_dn
        self.alt_low = max(1.0, p["LAND_ALT_LOW"] * 0.01)

    def start(self, xy: tuple[float, float] | None) -> None:
        """Land at `xy`, or where the vehicle is (its desired position if it is nearly still)."""
        c = self.copter
        pos = c.pos
        est = c.est
        if xy is None:
            xy = (pos.pd[0], pos.pd[1]) if est is None else (est.pos_ned[0], est.pos_ned[1])
            if est is not None and abs(pos.vd[0]) + abs(pos.vd[1]) < 0.5:
                xy = (pos.pd[0], pos.pd[1])
        pos.hold_xy = (xy[0], xy[1])
        c.wp.reset()

    def climb_rate(self, est: Estimate, dt: float) -> float:
        """Descent demand (up positive) as land_run_vertical_control."""
        alt = -est.pos_ned[2]
        vmax = max(self.speed_high, self.speed)
        rate = sqrt_controller(max(self.alt_low, 1.0) - alt, self.copter.params["PSC_POSZ_P"],
                               self.copter.pos.accel_zmax, dt)
        return constrain(rate, -vmax, -self.speed)

    def run(self, est: Estimate, dt: float) -> None:
        """One step of the descent; on the ground, spool down and hold."""
        c = self.copter
        pos = c.pos
        if c.land.landed:
            c.motors.spool_down()
            pos.hold_xy_run(dt, shaped=False)
            return
        pos.hold_xy_run(dt, shaped=not c.land.maybe)
        rate_up = self.climb_rate(est, dt)
        vd, ad, pd = pos.vd, pos.ad, pos.pd
        au = shape_vel_accel(rate_up, 0.0, -vd[2], -ad[2], -pos.accel_zmax, pos.accel_zmax, pos.jerk_z, dt)
        vu = -vd[2] + au * dt
        pd[2] -= (-vd[2]) * dt + 0.5 * au * dt * dt
        # do not let the target run far below the vehicle (it keeps the throttle at its minimum)
        pd[2] = min(pd[2], est.pos_ned[2] + 1.5)
        vd[2] = -vu
        ad[2] = -au
