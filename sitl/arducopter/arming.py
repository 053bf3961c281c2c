"""Arming and disarming of the ArduCopter-like, and its two auto-disarms.

Follows ArduCopter/AP_Arming_Copter.cpp (arm: the mode check, AUTO only with AUTO_OPTIONS bit 0;
disarm refused in flight) and ArduCopter/motors.cpp (Copter::auto_disarm_check: DISARM_DELAY at
ground idle with nothing to do; the disarm at the end of a landing) at ArduPilot 90700977. The only
pre-arm check modelled is the mode's (ARMING_CHECK).
"""
from __future__ import annotations

from sitl.arducopter.copter import Copter
from sitl.arducopter.mode_auto import ModeAuto
from sitl.arducopter.mode_rtl import ModeRTL
from sitl.arducopter.modes import ARMABLE
from sitl.arducopter.motors import GROUND_IDLE, SPOOLING_DOWN, THROTTLE_UNLIMITED
from sitl.control.mathutil import constrain
from sitl.core import MissionState


class Arming:
    """Arms and disarms the vehicle; the DISARM_DELAY timer."""

    def __init__(self, copter: Copter, mode_auto: ModeAuto, mode_rtl: ModeRTL) -> None:
        self.copter = copter
        self.mode_auto = mode_auto
        self.mode_rtl = mode_rtl
        self._disarm_timer = 0.0

    def arm(self, force: bool = False) -> tuple[bool, str]:
        """Arm (in an armable mode unless forced): ground idle, the controllers reset, AUTO's mission started."""
        c = self.copter
        if c.armed:
            return True, ""
        if not force:
            if c.mode == "AUTO" and not (int(c.params["AUTO_OPTIONS"]) & 1):
                return False, "Arm: Mode not armable"
            if c.mode not in ARMABLE and c.mode != "AUTO":
                return False, "Arm: Mode not armable"
        c.armed = True
        c.land.landed = True
        c.motors.arm()
        self._disarm_timer = 0.0
        c.reset_controllers()
        c.hold_here()
        c.text(6, "Arming motors")
        if c.mode == "AUTO":
            self.mode_auto.start_or_resume()
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        """Disarm (on the ground unless forced)."""
        c = self.copter
        if not c.armed:
            return True, ""
        if not force and not c.landed:
            return False, "Disarm: vehicle is flying"
        c.disarm("Disarming motors")
        return True, ""

    def auto_disarm_idle(self, dt: float, active: bool) -> None:
        """DISARM_DELAY (Copter auto_disarm_check): disarm after that long armed on the ground at idle with nothing to do.

        The timer runs only while the vehicle is landed, at ground idle and not about to take off
        (no spool-up, no running mission, no takeoff: not `active`): a harness-driven run never sits
        there with its clock running, so its flights are unchanged.
        """
        c = self.copter
        delay = constrain(c.params["DISARM_DELAY"], 0.0, 127.0)
        if delay <= 0 or not c.armed or not c.landed or c.motors.spool != GROUND_IDLE or active:
            self._disarm_timer = 0.0
            return
        self._disarm_timer += dt
        if self._disarm_timer >= delay - 1e-9:
            self._disarm_timer = 0.0
            c.disarm("Disarming motors")

    def auto_disarm_on_land(self) -> None:
        """Landed in LAND or RTL: spool down, then disarm at ground idle."""
        c = self.copter
        if c.motors.spool == THROTTLE_UNLIMITED:
            c.motors.spool = SPOOLING_DOWN
        elif c.motors.spool == GROUND_IDLE and c.armed and (c.mode == "LAND" or self.mode_rtl.state == "land"):
            c.disarm("Disarming motors (landed)")
            if c.mode == "AUTO":
                self.mode_auto.state = MissionState.COMPLETE
