"""The commander of the PX4-like: arming, the navigation modes, the commands of a ground station, auto-disarm.

Follows src/modules/commander/Commander.cpp at PX4 02e73e3b: arming denied outside the armable
modes and without a valid mission in AUTO.MISSION, MISSION_START (p1 the first item) switching to
AUTO.MISSION and arming, MAV_CMD_NAV_TAKEOFF to AUTO.TAKEOFF (MIS_TAKEOFF_ALT without an altitude),
LAND, RTL; the auto-disarm after landing (COM_DISARM_LAND) and when no takeoff follows arming
(COM_DISARM_PRFLT). No RC: MANUAL in the air holds level at the hover thrust, ALTCTL holds altitude,
POSCTL position.
"""
from __future__ import annotations

from sitl.core import MissionState
from sitl.px4.modules import Px4Modules
from sitl.px4.navigator import Navigator
from sitl.px4.takeoff import DISARMED, SPOOLUP

MODES = ("MANUAL", "ALTCTL", "POSCTL", "AUTO.MISSION", "AUTO.LOITER", "AUTO.RTL", "AUTO.LAND",
         "AUTO.TAKEOFF", "AUTO.READY")
ARMABLE = ("MANUAL", "ALTCTL", "POSCTL", "AUTO.MISSION", "AUTO.LOITER", "AUTO.TAKEOFF", "AUTO.READY")


class Commander:
    """Arming state and navigation mode; each command returns (accepted, reason-if-not)."""

    def __init__(self, m: Px4Modules, nav: Navigator) -> None:
        self.m = m
        self.nav = nav
        self._takeoff_req: float | None = None     # AUTO.TAKEOFF's altitude, asked for before arming

    def set_mode(self, mode: str) -> tuple[bool, str]:
        if mode not in MODES:
            return False, f"mode {mode} not supported"
        if mode == "AUTO.MISSION" and not self.nav.items:
            return False, "Mission rejected: no mission"
        self._enter_mode(mode)
        return True, ""

    def _enter_mode(self, mode: str) -> None:
        m, nav = self.m, self.nav
        prev = m.mode
        if prev == "AUTO.MISSION" and mode != "AUTO.MISSION" and nav.state == MissionState.ACTIVE:
            nav.state = MissionState.PAUSED
        m.mode = mode
        m.text(6, f"Mode {mode}")
        if not m.armed:
            m.triplet.task = "idle"
            return
        if mode == "AUTO.MISSION":
            nav.start_or_resume(None)
        elif mode in ("AUTO.LOITER", "POSCTL", "AUTO.READY"):
            nav.block.hold_here()
        elif mode == "AUTO.TAKEOFF":
            nav.start_takeoff_mode(m.params["MIS_TAKEOFF_ALT"])
        elif mode == "AUTO.LAND":
            nav.block.start_land(None)
        elif mode == "AUTO.RTL":
            nav.rtl.start()
        elif mode == "ALTCTL":
            nav.block.hold_here()
            m.triplet.task = "altitude" if not m.land.landed else "idle"
        elif mode == "MANUAL":
            m.triplet.task = "manual" if not m.land.landed else "idle"

    def arm(self, force: bool = False) -> tuple[bool, str]:
        m, nav = self.m, self.nav
        if m.armed:
            return True, ""
        if not force and m.mode not in ARMABLE:
            return False, "Arming denied: not in an armable mode"
        if m.mode == "AUTO.MISSION" and not nav.items:
            return False, "Arming denied: no valid mission"
        m.armed = True
        m.arm_t = m.t
        m.land.arm()
        m.takeoff.arm(m.t)
        m.rate_control.reset()
        m.pos_control.vel_int = [0.0, 0.0, 0.0]
        m.triplet.task = "idle"
        nav.block.hold_here()
        m.text(6, "Armed by external command")
        if m.mode == "AUTO.MISSION":
            nav.start_or_resume(None)
        elif m.mode == "AUTO.TAKEOFF":
            nav.start_takeoff_mode(self._takeoff_req if self._takeoff_req is not None else m.params["MIS_TAKEOFF_ALT"])
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.m.armed:
            return True, ""
        if not force and not self.m.land.landed:
            return False, "Disarming denied: not landed"
        self._disarm("Disarmed by external command")
        return True, ""

    def _disarm(self, why: str) -> None:
        m = self.m
        m.armed = False
        m.takeoff.state = DISARMED
        m.triplet.task = "idle"
        m.text(6, why)

    def start_mission(self, first: int = 0) -> tuple[bool, str]:
        """MISSION_START: from item `first` (the first if there is none such), arming if needed."""
        m, nav = self.m, self.nav
        if not nav.items:
            return False, "Mission rejected: no mission"
        start = None
        for i, it in enumerate(nav.items):
            if it.seq == first:
                start = i
        if start is None:
            start = 0
        nav.idx = start
        nav.seq = nav.items[start].seq
        nav.state = MissionState.NOT_STARTED
        m.mode = "AUTO.MISSION"
        m.text(6, "Mode AUTO.MISSION")
        if not m.armed:
            ok, why = self.arm()
            if not ok:
                return False, why
        else:
            nav.start_or_resume(start)
        return True, ""

    def takeoff(self, alt_m: float) -> tuple[bool, str]:
        """MAV_CMD_NAV_TAKEOFF: AUTO.TAKEOFF to alt_m (MIS_TAKEOFF_ALT if not given), at once if armed."""
        m = self.m
        if not m.land.landed and m.armed:
            return False, "Takeoff denied: already flying"
        alt = alt_m if alt_m == alt_m and alt_m > 0 else m.params["MIS_TAKEOFF_ALT"]
        self._takeoff_req = alt
        m.mode = "AUTO.TAKEOFF"
        m.text(6, "Mode AUTO.TAKEOFF")
        if m.armed:
            self.nav.start_takeoff_mode(alt)
        return True, ""

    def auto_disarm(self) -> bool:
        """Disarm after COM_DISARM_LAND landed, or COM_DISARM_PRFLT after arming without a takeoff; True if it did."""
        m = self.m
        if not m.land.landed:
            return False
        prm = m.params
        taking_off = m.triplet.task == "takeoff"
        flew = m.takeoff.flew
        if m.t - m.land.landed_since >= prm["COM_DISARM_LAND"] > 0 and m.takeoff.state != SPOOLUP \
                and not taking_off and flew:
            self._disarm("Disarmed by landing")
            return True
        if not flew and not taking_off and prm["COM_DISARM_PRFLT"] > 0 and m.t - m.arm_t >= prm["COM_DISARM_PRFLT"]:
            self._disarm("Disarmed: no takeoff")
            return True
        return False
