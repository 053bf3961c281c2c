"""RTL of the PX4-like: climb to the return altitude, return, descend, loiter, land (RTL_TYPE 0).

Follows src/modules/navigator/rtl.cpp and rtl_direct.cpp at PX4 02e73e3b: RTL_RETURN_ALT (twice the
distance within NAV_ACC_RAD of home; the cone RTL_CONE_ANG within RTL_MIN_DIST), RTL_DESCEND_ALT,
RTL_LAND_DELAY. Simplification (sitl/README.md): only the RTL_TYPE 0 pattern.
"""
from __future__ import annotations

import math

from sitl.control.mathutil import constrain
from sitl.core import Estimate
from sitl.px4.mission_block import MissionBlock
from sitl.px4.modules import Px4Modules


class Rtl:
    """The stages of a return: climb, return, descend, loiter, land ("landed": it began on the ground)."""

    def __init__(self, m: Px4Modules, block: MissionBlock) -> None:
        self.m = m
        self.block = block
        self.state = ""
        self.alt = 0.0
        self.t0 = 0.0

    def start(self) -> None:
        """Start a return from where the vehicle is."""
        m = self.m
        m.triplet.yaw = None
        p = m.pos()
        if m.land.landed:
            m.triplet.task = "idle"
            self.state = "landed"
            return
        dist = math.hypot(p[0], p[1])
        prm = m.params
        acc = prm["NAV_ACC_RAD"]
        ret = prm["RTL_RETURN_ALT"]
        if dist <= acc:
            ret = 2.0 * dist
        else:
            cone = prm["RTL_CONE_ANG"]
            if cone > 0.0 and dist <= prm["RTL_MIN_DIST"]:
                ret = min(dist / math.tan(math.radians(constrain(cone, 1.0, 89.0))), ret)
            ret = max(ret, 2.0 * acc)
        self.alt = max(ret, -p[2])
        self.block.set_position_target((p[0], p[1], -self.alt), None, prev=(p[0], p[1], p[2]))
        self.state = "climb"

    def run(self, est: Estimate) -> None:
        """One step (50 Hz): on to the next stage when this one's setpoint is reached."""
        m = self.m
        s = self.state
        p = est.pos_ned
        prm = m.params
        if s == "climb":
            if abs(-p[2] - self.alt) < prm["NAV_MC_ALT_RAD"]:
                self.block.set_position_target((0.0, 0.0, -self.alt), None)
                self.state = "return"
        elif s == "return":
            if math.hypot(p[0], p[1]) < prm["NAV_ACC_RAD"]:
                desc = min(self.alt, prm["RTL_DESCEND_ALT"])
                self.block.set_position_target((0.0, 0.0, -desc), None)
                self.state = "descend"
        elif s == "descend":
            if abs(p[2] - m.triplet.target[2]) < prm["NAV_MC_ALT_RAD"]:
                self.state = "loiter"
                self.t0 = m.t
        elif s == "loiter":
            delay = prm["RTL_LAND_DELAY"]
            if delay >= 0.0 and m.t - self.t0 >= delay:
                self.block.start_land((0.0, 0.0))
                self.state = "land"
