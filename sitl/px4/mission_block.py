"""The setpoints a PX4-like navigator mode publishes: loiter here, fly to a point, take off, land.

Follows src/modules/navigator/mission_block.cpp at PX4 02e73e3b (MissionBlock, the base of the
navigator's modes: the position setpoint triplet from a mission item, set_takeoff_item,
set_land_item, loiter at the current position) with loiter.cpp.
"""
from __future__ import annotations

from sitl.px4.modules import Px4Modules
from sitl.px4.topics import Point


class MissionBlock:
    """Writes the triplet: the setpoints of a hold, a position, a takeoff or a landing."""

    def __init__(self, m: Px4Modules) -> None:
        self.m = m

    def hold_here(self) -> None:
        """Loiter at the current position (AUTO.LOITER / POSCTL with centred sticks)."""
        m = self.m
        tr = m.triplet
        tr.yaw = None
        p = m.pos()
        tr.task = "idle" if m.land.landed else "position"
        tr.target = (p[0], p[1], p[2])
        tr.prev = tr.target
        tr.next = None
        if m.est is not None:
            m.flight_task.yaw_sp = m.est.euler[2]

    def set_position_target(self, target: Point, next_wp: Point | None = None, prev: Point | None = None) -> None:
        """Fly to `target` (through it toward `next_wp`), from `prev` or the last target."""
        tr = self.m.triplet
        tr.prev = prev if prev is not None else tr.target
        tr.target = target
        tr.next = next_wp
        tr.task = "position"

    def start_takeoff(self, xy: tuple[float, float], alt: float) -> None:
        """Climb at xy to `alt` metres above home (from the ground: the trajectory re-activated there)."""
        m = self.m
        p = m.pos()
        tr = m.triplet
        tr.prev = (xy[0], xy[1], p[2])
        tr.target = (xy[0], xy[1], -alt)
        tr.next = None
        tr.task = "takeoff"
        if m.land.landed:
            m.flight_task.reset_to_ground(m.pos())
            m.takeoff.spool_up(m.t)

    def start_land(self, xy: tuple[float, float] | None) -> None:
        """Land at xy, or where the vehicle is when the item starts (set_land_item)."""
        m = self.m
        if xy is None:
            p = m.pos()
            xy = (p[0], p[1])
        tr = m.triplet
        tr.target = (xy[0], xy[1], m.pos()[2])
        tr.prev = tr.target
        tr.next = None
        tr.task = "land"
