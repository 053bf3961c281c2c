"""The navigator of the PX4-like: the mission as a triplet of setpoints, loiter, takeoff and land items.

Follows src/modules/navigator/ at PX4 02e73e3b: mission.cpp and mission_block.cpp (the (previous,
current, next) triplet; a waypoint reached within NAV_ACC_RAD horizontally and NAV_MC_ALT_RAD
vertically, then its hold time; "next" only for a waypoint without hold followed by a positioned
item; DO_CHANGE_SPEED; MISSION_ITEM_REACHED for every item), takeoff.cpp (MIS_TAKEOFF_ALT),
land.cpp (set_land_item: a LAND without position lands where the vehicle is) and loiter.cpp. The
current item's finite yaw (param4) is its heading (FlightTaskAuto takes the triplet's yaw).
"""
from __future__ import annotations

import math
from typing import Sequence

from sitl.core import (CMD_CHANGE_SPEED, CMD_LAND, CMD_LOITER_TIME, CMD_RTL, CMD_TAKEOFF, CMD_WAYPOINT, NAV_CMDS,
                       Estimate, MissionState, NavItem)
from sitl.px4.modules import Px4Modules
from sitl.px4.mission_block import MissionBlock
from sitl.px4.rtl import Rtl
from sitl.px4.topics import Point


class Navigator:
    """The mission (PX4 numbering from 0), the item running, and the setpoints it publishes."""

    def __init__(self, m: Px4Modules) -> None:
        self.m = m
        self.block = MissionBlock(m)
        self.rtl = Rtl(m, self.block)
        self.items: list[NavItem] = []
        self.state = MissionState.NO_MISSION
        self.idx = 0
        self.seq = 0
        self.item_state = ""          # takeoff, wp, land_move, land, done, complete (or takeoff_mode)
        self._inside_t: float | None = None

    # ------------------------------------------------------------------ AUTO.TAKEOFF
    def start_takeoff_mode(self, alt: float) -> None:
        """AUTO.TAKEOFF: climb where the vehicle is to `alt` (at least 0.5 m)."""
        p = self.m.pos()
        self.block.start_takeoff((p[0], p[1]), max(alt, 0.5))
        self.item_state = "takeoff_mode"

    def run_takeoff_mode(self, est: Estimate) -> None:
        """AUTO.TAKEOFF: at the altitude, go on to AUTO.LOITER there."""
        m = self.m
        tr = m.triplet
        if abs(est.pos_ned[2] - tr.target[2]) < m.params["NAV_MC_ALT_RAD"] and not m.land.landed:
            m.mode = "AUTO.LOITER"
            m.text(6, "Mode AUTO.LOITER")
            tgt = tr.target
            self.block.hold_here()
            tr.target = tr.prev = tgt

    # ------------------------------------------------------------------ the mission
    def set_mission(self, items: Sequence[NavItem]) -> None:
        """A new mission (not started)."""
        self.items = sorted(items, key=lambda it: it.seq)
        self.idx = 0
        self.seq = self.items[0].seq if self.items else 0
        self.state = MissionState.NOT_STARTED if self.items else MissionState.NO_MISSION

    def set_current(self, seq: int) -> bool:
        """Item `seq` next (at once if the mission runs); False if there is none."""
        m = self.m
        for i, it in enumerate(self.items):
            if it.seq == seq:
                self.idx = i
                self.seq = seq
                if m.mode == "AUTO.MISSION" and self.state == MissionState.ACTIVE and m.armed:
                    self.start_item(i)
                elif self.state == MissionState.COMPLETE:
                    self.state = MissionState.NOT_STARTED
                return True
        return False

    def start_or_resume(self, start: int | None) -> None:
        """Run the mission from item index `start` (None: where it was paused or set, else the first)."""
        if not self.items or not self.m.armed:
            return
        if start is None:
            start = self.idx if self.state in (MissionState.PAUSED, MissionState.NOT_STARTED) else 0
        self.state = MissionState.ACTIVE
        self.m.text(6, "Executing mission")
        self.start_item(start)

    def _item_xy(self, it: NavItem) -> tuple[float, float]:
        if it.has_position:
            return it.north_m, it.east_m
        p = self.m.pos()
        return p[0], p[1]

    def start_item(self, i: int) -> None:
        """Start the item at index i (DO items are done and skipped; past the end the mission is finished)."""
        m = self.m
        items = self.items
        while True:
            if i >= len(items):
                self._finished()
                return
            it = items[i]
            self.idx = i
            self.seq = it.seq
            if it.command == CMD_CHANGE_SPEED:
                if it.param2 > 0.0:
                    m.triplet.cruise = min(it.param2, m.params["MPC_XY_VEL_MAX"])
                m.events.reached.append(it.seq)
                i += 1
                continue
            if it.command not in NAV_CMDS:
                m.events.reached.append(it.seq)
                i += 1
                continue
            break
        self._inside_t = None
        p = m.pos()
        c = it.command
        # a finite yaw (param4, degrees) in a waypoint is the heading PX4 flies it with; NaN: MPC_YAW_MODE
        m.triplet.yaw = (math.radians(it.param4) if c in (CMD_WAYPOINT, CMD_LOITER_TIME) and
                         math.isfinite(it.param4) else None)
        if c == CMD_TAKEOFF:
            alt = max(it.up_m, m.params["MIS_TAKEOFF_ALT"])
            if not m.land.landed and -p[2] >= alt - m.params["NAV_MC_ALT_RAD"]:
                self.item_state = "done"
                return
            target = m.triplet.target
            self.block.start_takeoff((target[0], target[1]) if not m.land.landed else (p[0], p[1]), alt)
            self.item_state = "takeoff"
        elif c in (CMD_WAYPOINT, CMD_LOITER_TIME):
            n, e = self._item_xy(it)
            nxt = self._next_position(i) if (c == CMD_WAYPOINT and it.param1 <= 0.0) else None
            self.block.set_position_target((n, e, -it.up_m), nxt)
            self.item_state = "wp"
        elif c == CMD_LAND:
            if it.has_position and math.hypot(it.north_m - p[0], it.east_m - p[1]) > m.params["NAV_ACC_RAD"]:
                self.block.set_position_target((it.north_m, it.east_m, p[2]), None)
                self.item_state = "land_move"
            else:
                self.block.start_land(self._item_xy(it) if it.has_position else None)
                self.item_state = "land"
        elif c == CMD_RTL:
            m.events.reached.append(it.seq)
            self.state = MissionState.COMPLETE
            m.mode = "AUTO.RTL"
            m.text(6, "Mode AUTO.RTL")
            self.rtl.start()

    def _next_position(self, i: int) -> Point | None:
        """Where the item after waypoint i is, if the vehicle may fly through the waypoint toward it."""
        items = self.items
        j = i + 1
        while j < len(items) and items[j].command not in NAV_CMDS:
            j += 1
        if j >= len(items):
            return None
        it = items[j]
        if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME) and it.has_position:
            return (it.north_m, it.east_m, -it.up_m)
        if it.command == CMD_LAND and it.has_position:
            return (it.north_m, it.east_m, -items[i].up_m)
        return None

    def _reached(self) -> None:
        self.m.events.reached.append(self.items[self.idx].seq)
        self.start_item(self.idx + 1)

    def _finished(self) -> None:
        m = self.m
        tr = m.triplet
        tr.yaw = None
        self.state = MissionState.COMPLETE
        m.text(6, "Mission finished" + (", landed" if m.land.landed else ", loitering"))
        if not m.land.landed:
            tr.target = (tr.target[0], tr.target[1], tr.target[2])
            tr.prev = tr.target
            tr.next = None
            tr.task = "position"
        self.item_state = "complete"

    def run_mission(self, est: Estimate) -> None:
        """One step (50 Hz): is the item reached (and its hold over)?"""
        if self.state != MissionState.ACTIVE:
            return
        m = self.m
        prm = m.params
        it = self.items[self.idx]
        st = self.item_state
        p = est.pos_ned
        t = m.triplet.target
        if st == "takeoff":
            if abs(p[2] - t[2]) < prm["NAV_MC_ALT_RAD"] and not m.land.landed:
                self._reached()
        elif st == "wp":
            if math.hypot(p[0] - t[0], p[1] - t[1]) < prm["NAV_ACC_RAD"] and abs(p[2] - t[2]) < prm["NAV_MC_ALT_RAD"]:
                if self._inside_t is None:
                    self._inside_t = m.t
                if m.t - self._inside_t >= it.param1:
                    self._reached()
        elif st == "land_move":
            if math.hypot(p[0] - t[0], p[1] - t[1]) < prm["NAV_ACC_RAD"]:
                self.block.start_land((it.north_m, it.east_m))
                self.item_state = "land"
        elif st == "land":
            if m.land.landed:
                self._reached()
        elif st == "done":
            self._reached()
