"""The vehicle side of the MAVLink mission protocol: upload, download, clear, set-current.

Follows libraries/GCS_MAVLink/MissionItemProtocol.cpp and MissionItemProtocol_Waypoints.cpp with
AP_Mission's storage (libraries/AP_Mission/AP_Mission.cpp) at ArduPilot 90700977, and
src/modules/mavlink/mavlink_mission.cpp at PX4 02e73e3b.

Mimics each family's quirks (sitl/mavlink/family.py): ArduPilot keeps home as item 0 and asks with
MISSION_REQUEST; PX4 counts from 0 and asks with MISSION_REQUEST_INT. Items not received are
re-requested on a wall-clock timer (the link is wall-time, not simulation time), and a stalled
upload is cancelled, as the real autopilots do.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from aircraft.geo import Home, ned_from_geodetic
from sitl.core import (CMD_CHANGE_SPEED, CMD_LAND, CMD_LOITER_TIME, CMD_TAKEOFF, CMD_WAYPOINT, NAV_CMDS,
                       NavItem)
from sitl.mavlink.family import Family

FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
_ABSOLUTE_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_INT)
_RELATIVE_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)

SUPPORTED_COMMANDS = NAV_CMDS + (CMD_CHANGE_SPEED,)
MAX_ITEMS = 700


@dataclass(frozen=True)
class StoredItem:
    """A mission item as stored on the vehicle: lat/lon in degrees, z as given in its frame."""

    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    lat_deg: float
    lon_deg: float
    z: float
    autocontinue: int = 1


@dataclass
class _Upload:
    count: int
    peer: tuple[str, int]
    sysid: int
    compid: int
    items: list[StoredItem] = field(default_factory=list)
    last_rx_wall: float = 0.0
    last_request_wall: float = 0.0
    requests: int = 0


Send = Callable[[object, tuple[str, int] | None], None]


class MissionServer:
    """Holds the vehicle's mission and runs the mission protocol against one ground station at a time."""

    def __init__(self, family: Family, home: Home, send: Send, on_mission: Callable[[list[NavItem]], None]):
        self.family = family
        self.home = home
        self._send = send
        self._on_mission = on_mission
        self.items: list[StoredItem] = []      # in family numbering (ArduPilot: [0] is home)
        self._upload: _Upload | None = None
        self._last_done: tuple[int, tuple[str, int]] | None = None  # (count, peer) of the last upload
        self.uploads_accepted = 0
        self.rerequests = 0

    # ------------------------------------------------------------------ helpers
    def _ack(self, peer, sysid: int, compid: int, result: int, mission_type: int = 0) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(sysid, compid, result, mission_type), peer)

    def _request(self, up: _Upload, seq: int, now_wall: float) -> None:
        if self.family.request_int:
            msg = mavlink.MAVLink_mission_request_int_message(up.sysid, up.compid, seq, 0)
        else:
            msg = mavlink.MAVLink_mission_request_message(up.sysid, up.compid, seq, 0)
        self._send(msg, up.peer)
        up.last_request_wall = now_wall
        up.requests += 1

    def home_item(self) -> StoredItem:
        """ArduPilot's item 0: the vehicle's home, in an absolute frame."""
        return StoredItem(0, FRAME_GLOBAL, CMD_WAYPOINT, 0, 0, 0, 0,
                          self.home.lat_deg, self.home.lon_deg, self.home.alt_m)

    @property
    def count(self) -> int:
        """MISSION_COUNT the vehicle reports (ArduPilot includes home)."""
        if self.family.home_is_item0:
            return max(1, len(self.items))
        return len(self.items)

    # ------------------------------------------------------------------ upload
    def handle_count(self, msg, peer, now_wall: float) -> None:
        mission_type = getattr(msg, "mission_type", 0)
        if mission_type != 0:
            # Fences and rally points are not implemented: an empty list is fine, anything else is refused.
            self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(),
                      mavlink.MAV_MISSION_ACCEPTED if msg.count == 0 else mavlink.MAV_MISSION_UNSUPPORTED,
                      mission_type)
            return
        if msg.count > MAX_ITEMS:
            self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_NO_SPACE)
            return
        if msg.count == 0:
            self._upload = None
            self._commit([])
            self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED)
            return
        self._upload = _Upload(msg.count, peer, msg.get_srcSystem(), msg.get_srcComponent(),
                               last_rx_wall=now_wall)
        self._request(self._upload, 0, now_wall)

    def handle_item(self, msg, peer, now_wall: float) -> None:
        """MISSION_ITEM_INT or MISSION_ITEM from the ground station."""
        if getattr(msg, "mission_type", 0) != 0:
            return
        up = self._upload
        if up is None:
            # The ground station did not get our final ACK and re-sent the last item: ACK again.
            if self._last_done and msg.seq == self._last_done[0] - 1:
                self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED)
            return
        expected = len(up.items)
        if msg.seq != expected:
            if msg.seq > expected and not self.family.request_int:
                # ArduPilot answers an item out of order with INVALID_SEQUENCE and keeps the transfer.
                self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_INVALID_SEQUENCE)
            self._request(up, expected, now_wall)
            self.rerequests += 1
            return
        up.last_rx_wall = now_wall
        item = _stored_from_msg(msg)
        if not (self.family.home_is_item0 and msg.seq == 0):
            error = validate_item(item)
            if error is not None:
                self._upload = None
                self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), error)
                return
        up.items.append(stored_as(self.family, item))
        if len(up.items) < up.count:
            self._request(up, len(up.items), now_wall)
            return
        self._upload = None
        self._last_done = (up.count, peer)
        self._commit(up.items)
        self.uploads_accepted += 1
        self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED)

    def poll_timeouts(self, now_wall: float) -> None:
        """Re-request a missing item, or cancel an upload that went silent."""
        up = self._upload
        if up is None:
            return
        if now_wall - up.last_rx_wall > self.family.upload_abort_s:
            self._upload = None
            self._ack(up.peer, up.sysid, up.compid, mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return
        if now_wall - up.last_request_wall > self.family.upload_item_timeout_s:
            self._request(up, len(up.items), now_wall)
            self.rerequests += 1

    def _commit(self, items: list[StoredItem]) -> None:
        if self.family.home_is_item0:
            items = [self.home_item()] + list(items[1:]) if items else [self.home_item()]
        self.items = list(items)
        self._on_mission(self.nav_items())

    # ------------------------------------------------------------------ download
    def handle_request_list(self, msg, peer) -> None:
        if getattr(msg, "mission_type", 0) != 0:
            self._send(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                             msg.mission_type), peer)
            return
        self._send(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                         self.count, 0), peer)

    def handle_request(self, msg, peer, as_int: bool) -> None:
        """MISSION_REQUEST(_INT) outside an upload: the ground station downloads item seq."""
        if getattr(msg, "mission_type", 0) != 0:
            return
        items = self.items
        if not items and self.family.home_is_item0:
            items = [self.home_item()]
        if not 0 <= msg.seq < len(items):
            self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_INVALID_SEQUENCE)
            return
        it = items[msg.seq]
        args = (msg.get_srcSystem(), msg.get_srcComponent(), it.seq, it.frame, it.command, 0, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4)
        if as_int:
            out = mavlink.MAVLink_mission_item_int_message(*args, int(round(it.lat_deg * 1e7)),
                                                           int(round(it.lon_deg * 1e7)), it.z, 0)
        else:
            out = mavlink.MAVLink_mission_item_message(*args, it.lat_deg, it.lon_deg, it.z, 0)
        self._send(out, peer)

    def handle_clear(self, msg, peer) -> None:
        if getattr(msg, "mission_type", 0) not in (0, 255):
            self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED,
                      msg.mission_type)
            return
        self._upload = None
        self._commit([])
        self._ack(peer, msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED)

    # ------------------------------------------------------------------ conversion
    def nav_items(self) -> list[NavItem]:
        """The stored mission as the flight stack executes it (family numbering, local metres)."""
        out = []
        for it in self.items:
            if self.family.home_is_item0 and it.seq == 0:
                continue
            has_pos = not (it.lat_deg == 0.0 and it.lon_deg == 0.0)
            north = east = 0.0
            if has_pos:
                north, east, _ = ned_from_geodetic(self.home, it.lat_deg, it.lon_deg, self.home.alt_m)
            up = it.z - self.home.alt_m if it.frame in _ABSOLUTE_FRAMES else it.z
            out.append(NavItem(it.seq, it.command, north, east, up, has_pos,
                               it.param1, it.param2, it.param3, it.param4))
        return out


def _stored_from_msg(msg) -> StoredItem:
    if msg.get_type() == "MISSION_ITEM_INT":
        lat, lon = msg.x / 1e7, msg.y / 1e7
    else:
        lat, lon = float(msg.x), float(msg.y)
    return StoredItem(msg.seq, msg.frame, msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
                      lat, lon, float(msg.z), msg.autocontinue)


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def stored_as(family: Family, it: StoredItem) -> StoredItem:
    """The item as the family keeps it in its mission storage: what it flies and what a download returns.

    ArduPilot (AP_Mission, checked against ArduCopter master SITL): the altitude as whole
    centimetres, truncated from float(z) * 100 in single precision, read back as cm * 0.01f in
    GLOBAL_RELATIVE_ALT (3) or GLOBAL (0); the hold of WAYPOINT and the time of LOITER_TIME
    (param1) as whole seconds in a uint16, truncated; a WAYPOINT keeps none of param2..4.
    PX4 (checked against PX4 main SITL): single-precision params and z; a WAYPOINT drops its
    param3 (pass radius) and a LAND its param1 (abort altitude). Items are validated before.
    """
    if family.home_is_item0:            # ArduPilot
        cm = math.trunc(_f32(_f32(it.z) * _f32(100.0)))
        z = _f32(_f32(float(cm)) * _f32(0.01))
        frame = {FRAME_GLOBAL_RELATIVE_ALT_INT: FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT: FRAME_GLOBAL}.get(
            it.frame, it.frame)
        p1, p2, p3, p4 = it.param1, it.param2, it.param3, it.param4
        if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME):
            p1 = float(min(65535, max(0, math.trunc(p1))))
        if it.command == CMD_WAYPOINT:
            p2 = p3 = p4 = 0.0
        if it.command not in NAV_CMDS:
            z, frame = it.z, it.frame
        return StoredItem(it.seq, frame, it.command, p1, p2, p3, p4, it.lat_deg, it.lon_deg, z, it.autocontinue)
    p1, p2, p3, p4 = (_f32(v) for v in (it.param1, it.param2, it.param3, it.param4))
    if it.command == CMD_WAYPOINT:
        p3 = 0.0
    if it.command == CMD_LAND:
        p1 = 0.0
    return StoredItem(it.seq, it.frame, it.command, p1, p2, p3, p4, it.lat_deg, it.lon_deg, _f32(it.z),
                      it.autocontinue)


def validate_item(it: StoredItem) -> int | None:
    """MAV_MISSION error code for an item the vehicle cannot fly, or None if it is acceptable."""
    if it.command not in SUPPORTED_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if it.command in NAV_CMDS and it.frame not in _RELATIVE_FRAMES + _ABSOLUTE_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if it.command == CMD_CHANGE_SPEED:
        if not (math.isfinite(it.param2) and it.param2 >= -2):   # -1 / -2 mean "no change" in MAVLink
            return mavlink.MAV_MISSION_INVALID_PARAM2
        return None
    if not math.isfinite(it.param1) or it.param1 < 0:
        if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME):
            return mavlink.MAV_MISSION_INVALID_PARAM1
    if not (math.isfinite(it.lat_deg) and -90.0 <= it.lat_deg <= 90.0):
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if not (math.isfinite(it.lon_deg) and -180.0 <= it.lon_deg <= 180.0):
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if not math.isfinite(it.z) or (it.command == CMD_TAKEOFF and it.frame in _RELATIVE_FRAMES and it.z <= 0):
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return None
