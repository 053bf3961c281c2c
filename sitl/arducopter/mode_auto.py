"""AUTO of the ArduCopter-like: the mission, one navigation command at a time, with the DO commands that follow it.

Follows ArduCopter/mode_auto.cpp (start_command, verify_command, the takeoff / waypoint / loiter-time /
land / RTL runs; set_next_wp's "fast" waypoints) and libraries/AP_Mission/AP_Mission.cpp (DO commands
run when the navigation command before them starts, MISSION_ITEM_REACHED for every verified command,
MIS_OPTIONS bit 2 "continue after land") at ArduPilot 90700977. A LAND that is not followed by a
TAKEOFF disarms on touchdown and sends no reached for that item (verify_land is false there).
"""
from __future__ import annotations

from typing import Sequence

from sitl.arducopter.copter import Copter
from sitl.arducopter.mode_land import ModeLand
from sitl.arducopter.mode_rtl import ModeRTL
from sitl.arducopter.motors import GROUND_IDLE
from sitl.arducopter.takeoff import Takeoff
from sitl.core import (CMD_CHANGE_SPEED, CMD_LAND, CMD_LOITER_TIME, CMD_RTL, CMD_TAKEOFF, CMD_WAYPOINT, NAV_CMDS,
                       Estimate, MissionState, NavItem)

_NAMES = {CMD_TAKEOFF: "Takeoff", CMD_WAYPOINT: "WP", CMD_LOITER_TIME: "LoitTime", CMD_LAND: "Land", CMD_RTL: "RTL"}
Point = tuple[float, float, float]


class ModeAuto:
    """The mission (ArduPilot numbering: item 0 is home, the first item is 1) and the command running."""

    def __init__(self, copter: Copter, takeoff: Takeoff, land: ModeLand, rtl: ModeRTL) -> None:
        self.copter = copter
        self.takeoff = takeoff
        self.land = land
        self.rtl = rtl
        self.items: list[NavItem] = []
        self.state = MissionState.NO_MISSION
        self.idx = -1                  # index into items of the running navigation command
        self.seq = 0                   # its number, as MISSION_CURRENT reports it
        self.cmd = ""                  # what it is doing: takeoff, wp, wp_hold, land_fly, land_descend, rtl, done, complete
        self.cmd_t0 = 0.0

    def set_mission(self, items: Sequence[NavItem]) -> None:
        """A new mission (not started)."""
        self.items = sorted(items, key=lambda it: it.seq)
        self.idx = -1
        self.seq = 0
        self.state = MissionState.NOT_STARTED if self.items else MissionState.NO_MISSION

    def set_current(self, seq: int) -> bool:
        """Item `seq` next (at once if the mission runs); False if there is none."""
        for i, it in enumerate(self.items):
            if it.seq == seq:
                if self.copter.mode == "AUTO" and self.state == MissionState.ACTIVE:
                    self.start_cmd(i)
                else:
                    self.idx = i
                    self.seq = seq
                    if self.state == MissionState.COMPLETE:
                        self.state = MissionState.NOT_STARTED
                return True
        return False

    def starts_with_takeoff(self) -> bool:
        """True if the first navigation command to run (from a paused one) is a TAKEOFF."""
        i = self.idx if self.idx >= 0 and self.state == MissionState.PAUSED else 0
        for it in self.items[i:]:
            if it.command in NAV_CMDS:
                return it.command == CMD_TAKEOFF
        return False

    def start_or_resume(self) -> None:
        """Run the mission from its start, or from where it was paused or set."""
        if not self.items:
            return
        if self.state in (MissionState.PAUSED, MissionState.NOT_STARTED) and self.idx >= 0:
            i = self.idx
        else:
            i = 0
        self.state = MissionState.ACTIVE
        wp = self.copter.wp
        wp.reset()
        wp.speed = wp.wp_speed
        self.start_cmd(i)

    def next_nav_index(self, i: int) -> int:
        """The index of the first navigation command at or after i, -1 if there is none."""
        while i < len(self.items):
            if self.items[i].command in NAV_CMDS:
                return i
            i += 1
        return -1

    def start_cmd(self, i: int) -> None:
        """Start the nav command at or after index i, running the DO commands that follow it."""
        items = self.items
        # DO commands before the first nav command run immediately
        while i < len(items) and items[i].command not in NAV_CMDS:
            self.do_cmd(items[i])
            i += 1
        if i >= len(items):
            self.complete()
            return
        c = self.copter
        self.idx = i
        it = items[i]
        self.seq = it.seq
        self.cmd_t0 = c.t
        c.text(6, f"Mission: {it.seq} {_NAMES[it.command]}")
        # DO commands between this nav command and the next run while this one executes
        j = i + 1
        while j < len(items) and items[j].command not in NAV_CMDS:
            self.do_cmd(items[j])
            j += 1
        self._start(it, i)

    def _start(self, it: NavItem, i: int) -> None:
        c = self.copter
        cmd = it.command
        if cmd == CMD_TAKEOFF:
            est = c.est
            alt = max(it.up_m, 0.0)
            cur_alt = -est.pos_ned[2] if est else 0.0
            if not c.land.landed and alt <= cur_alt:
                self.cmd = "done"
            else:
                self.takeoff.start(alt)
                self.cmd = "takeoff"
        elif cmd in (CMD_WAYPOINT, CMD_LOITER_TIME):
            c.wp.set_destination(self._dest(it))
            nxt = self._fast_next(i) if (cmd == CMD_WAYPOINT and it.param1 <= 0.0) else None
            if nxt is not None:
                c.wp.set_destination_next(nxt)
            self.cmd = "wp"
        elif cmd == CMD_LAND:
            if it.has_position:
                est = c.est
                c.wp.set_destination((it.north_m, it.east_m, est.pos_ned[2] if est else c.pos.pd[2]))
                self.cmd = "land_fly"
            else:
                self.land.start(None)
                self.cmd = "land_descend"
        elif cmd == CMD_RTL:
            self.rtl.start()
            self.cmd = "rtl"

    def do_cmd(self, it: NavItem) -> None:
        """A DO command: DO_CHANGE_SPEED changes the speed of the running leg and the next ones."""
        if it.command == CMD_CHANGE_SPEED and it.param2 > 0.0:
            self.copter.wp.set_speed_xy(it.param2)
        self.copter.events.reached.append(it.seq)

    def _dest(self, it: NavItem) -> Point:
        if it.has_position:
            return (it.north_m, it.east_m, -it.up_m)
        est = self.copter.est
        pd = self.copter.pos.pd
        n, e = (est.pos_ned[0], est.pos_ned[1]) if est else (pd[0], pd[1])
        return (n, e, -it.up_m)

    def _fast_next(self, i: int) -> Point | None:
        """Destination of the next nav command if the vehicle may pass through waypoint i."""
        j = self.next_nav_index(i + 1)
        if j < 0:
            return None
        it = self.items[j]
        if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME) and it.has_position:
            return (it.north_m, it.east_m, -it.up_m)
        return None          # ArduCopter stops before LAND, RTL and TAKEOFF (ModeAuto::set_next_wp)

    def cmd_done(self) -> None:
        """The running command is verified: reached, and the next one starts."""
        it = self.items[self.idx]
        self.copter.events.reached.append(it.seq)
        self.copter.text(6, f"Reached command #{it.seq}")
        self.start_cmd(self.idx + 1)

    def complete(self) -> None:
        """No command left: disarm if on the ground, else hold where the mission ended."""
        c = self.copter
        self.state = MissionState.COMPLETE
        self.cmd = "complete"
        c.text(6, "Mission complete")
        if c.land.landed and c.armed:
            c.disarm("Disarming motors")
        else:
            c.pos.hold_desired()

    def run(self, est: Estimate, dt: float) -> None:
        """One step of the running command (100 Hz)."""
        c = self.copter
        st = self.cmd
        if self.state != MissionState.ACTIVE:
            c.pos.run_hold(dt)
            return
        it = self.items[self.idx]
        if st == "takeoff":
            if self.takeoff.run(est, dt):
                self.cmd = "done"
                self.cmd_done()
        elif st == "wp":
            c.wp.update(est, dt)
            if c.wp.reached:
                hold = it.param1 if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME) else 0.0
                self.cmd = "wp_hold"
                self.cmd_t0 = c.t
                if hold <= 0.0:
                    self.cmd_done()
        elif st == "wp_hold":
            c.wp.update(est, dt)
            if c.t - self.cmd_t0 >= it.param1:
                self.cmd_done()
        elif st == "land_fly":
            c.wp.update(est, dt)
            if c.wp.reached:
                self.land.start((it.north_m, it.east_m))
                self.cmd = "land_descend"
        elif st == "land_descend":
            self._run_land(est, dt)
        elif st == "rtl":
            self.rtl.run(est, dt)
            if self.rtl.state == "land" and c.land.landed and c.motors.spool == GROUND_IDLE:
                self.cmd_done()
        elif st == "done":
            self.cmd_done()
        else:  # complete
            c.pos.run_hold(dt)

    def _run_land(self, est: Estimate, dt: float) -> None:
        """The mission's LAND: descend; on the ground go on to a TAKEOFF that follows (MIS_OPTIONS bit 2) or disarm."""
        c = self.copter
        self.land.run(est, dt)
        if c.land.landed and c.motors.spool == GROUND_IDLE:
            nxt = self.next_nav_index(self.idx + 1)
            cont = (int(c.params["MIS_OPTIONS"]) & 4) and nxt >= 0 and self.items[nxt].command == CMD_TAKEOFF
            if cont:
                self.cmd_done()
            else:
                self.state = MissionState.COMPLETE
                self.cmd = "complete"
                c.disarm("Disarming motors (landed)")
