"""RTL of the ArduCopter-like: climb, return home, loiter, land.

Follows ArduCopter/mode_rtl.cpp at ArduPilot 90700977: the return altitude max(RTL_ALT, current +
RTL_CLIMB_MIN) limited by RTL_CONE_SLOPE near home, the return at RTL_SPEED (0: WPNAV_SPEED),
RTL_LOIT_TIME over home, then LAND. RTL holds its yaw.
"""
from __future__ import annotations

import math

from sitl.arducopter.copter import Copter
from sitl.arducopter.mode_land import ModeLand
from sitl.core import Estimate


class ModeRTL:
    """The four stages of a return: climb, return, loiter, land."""

    def __init__(self, copter: Copter, land: ModeLand) -> None:
        self.copter = copter
        self.land = land
        self.state = ""            # climb, return, loiter, land
        self.alt = 0.0
        self.t0 = 0.0

    def start(self) -> None:
        """Start a return from where the vehicle is (on the ground: land where it is)."""
        c = self.copter
        est = c.est
        if est is None:
            self.state = "land"
            return
        cur_alt = -est.pos_ned[2]
        dist = math.hypot(est.pos_ned[0], est.pos_ned[1])
        p = c.params
        ret = max(p["RTL_ALT"] * 0.01, cur_alt + p["RTL_CLIMB_MIN"] * 0.01)
        if p["RTL_CONE_SLOPE"] > 0.0:
            ret = max(cur_alt, min(ret, max(dist * p["RTL_CONE_SLOPE"], 2.0, cur_alt + p["RTL_CLIMB_MIN"] * 0.01)))
        self.alt = max(ret, cur_alt)
        if c.land.landed:
            self.state = "land"
            self.land.start(None)
            return
        c.wp.reset()
        c.wp.set_destination((c.pos.pd[0], c.pos.pd[1], -self.alt))
        self.state = "climb"
        c.pos.yaw = est.euler[2]

    def run(self, est: Estimate, dt: float) -> None:
        """One step of the stage it is in."""
        c = self.copter
        wp = c.wp
        s = self.state
        if s == "climb":
            wp.update(est, dt, yaw=False)
            if wp.reached:
                spd = c.params["RTL_SPEED"] * 0.01
                if spd > 0:
                    wp.set_speed_xy(spd)
                wp.set_destination((0.0, 0.0, -self.alt))
                self.state = "return"
        elif s == "return":
            wp.update(est, dt, yaw=False)
            if wp.reached:
                self.state = "loiter"
                self.t0 = c.t
        elif s == "loiter":
            wp.update(est, dt, yaw=False)
            if c.t - self.t0 >= c.params["RTL_LOIT_TIME"] * 0.001:
                self.state = "land"
                self.land.start((0.0, 0.0))
        else:
            self.land.run(est, dt)
