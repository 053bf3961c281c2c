"""Takeoff of the ArduCopter-like: spool up, then a shaped vertical climb with the horizontal position held.

Follows ArduCopter/takeoff.cpp (Mode::_TakeOff, Mode::auto_takeoff_run) at ArduPilot 90700977: the
climb at WPNAV_SPEED_UP within WPNAV_ACCEL_Z and PSC_JERK_Z, complete when the shaped target reaches
the altitude.
"""
from __future__ import annotations

from sitl.arducopter.copter import Copter
from sitl.arducopter.motors import THROTTLE_UNLIMITED
from sitl.core import Estimate


class Takeoff:
    """A vertical climb to `alt` metres above home, from wherever the vehicle is."""

    def __init__(self, copter: Copter) -> None:
        self.copter = copter
        self.alt = 0.0

    def start(self, alt_m: float) -> None:
        """Start a takeoff: no longer landed, the motors spool up, the desired state at the vehicle."""
        c = self.copter
        pos = c.pos
        est = c.est
        self.alt = alt_m
        c.land.landed = False
        c.land.count = 0.0
        c.motors.spool_up()
        if est is not None:
            pos.pd = [est.pos_ned[0], est.pos_ned[1], est.pos_ned[2]]
            pos.hold_xy = (est.pos_ned[0], est.pos_ned[1])
        pos.vd = [0.0, 0.0, 0.0]
        pos.ad = [0.0, 0.0, 0.0]
        pos.accel_z.reset(0.0)
        pos.reset_xy()
        c.wp.reset()

    def run(self, est: Estimate, dt: float) -> bool:
        """One step of the climb (xy held); True when it is complete."""
        c = self.copter
        pos = c.pos
        pd, vd, ad = pos.pd, pos.vd, pos.ad
        target_d = -self.alt
        if c.motors.spool != THROTTLE_UNLIMITED:
            pd[2] = est.pos_ned[2]
            vd[2] = 0.0
            ad[2] = 0.0
            pos.hold_xy_run(dt, shaped=False)
            return False
        pos.shape_z(target_d, dt)
        pos.hold_xy_run(dt, shaped=False)
        if abs(pd[2] - target_d) < 0.01 and abs(vd[2]) < 0.05:
            pd[2] = target_d
            vd[2] = 0.0
            ad[2] = 0.0
            c.guided_takeoff = False
            pos.hold_z = target_d
            pos.hold_xy = (pd[0], pd[1])
            return True
        return False
