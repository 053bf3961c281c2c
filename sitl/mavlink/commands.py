"""COMMAND_LONG / COMMAND_INT: each command run once, acknowledged, and a retransmission acknowledged again.

Follows the command handling of libraries/GCS_MAVLink/GCS_Common.cpp (handle_command_long_packet and
its handle_command_* at ArduPilot 90700977) and of PX4 02e73e3b (src/modules/mavlink/mavlink_receiver.cpp
and src/modules/commander/Commander.cpp handle_command): arming (with the force magic), modes, mission
start, takeoff, land, RTL, the message interval, message requests and the mission's current item.
"""
from __future__ import annotations

import math
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.core import FlightStack
from sitl.mavlink.family import Family
from sitl.mavlink.streams import MODE_FLAG_CUSTOM, NAMES_BY_ID, Messages, Streams

FORCE_MAGIC = 21196
RETRANSMIT_WINDOW_S = 6.0        # a COMMAND_LONG retry (confirmation > 0) within this of the original is a duplicate

Send = Callable[[object, tuple[str, int] | None], None]


def _ok_or_denied(r: tuple[bool, str]) -> tuple[int, str]:
    """A stack's (accepted, reason) as (MAV_RESULT, reason)."""
    return (mavlink.MAV_RESULT_ACCEPTED, "") if r[0] else (mavlink.MAV_RESULT_DENIED, r[1])


class Commands:
    """Runs commands on the stack and the streams; remembers the last one to recognise its retransmission."""

    def __init__(self, family: Family, stack: FlightStack, streams: Streams, messages: Messages, send: Send,
                 text: Callable[[int, str], None], wall: Callable[[], float]) -> None:
        self.family = family
        self.stack = stack
        self.streams = streams
        self.messages = messages
        self._send = send
        self._text = text
        self._wall = wall
        self._last: tuple[object, int, float] = (None, 0, 0.0)   # (command+params, result, wall time)

    def handle(self, msg, addr) -> None:
        """Run (or recognise as a retransmission) one command message, then COMMAND_ACK it."""
        cmd = msg.command
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            p7 = msg.z
        else:
            p7 = msg.param7
        key = (cmd, p, p7)
        now = self._wall()
        last_key, last_result, last_wall = self._last
        if (msg.get_type() == "COMMAND_LONG" and msg.confirmation > 0 and last_key == key
                and now - last_wall < RETRANSMIT_WINDOW_S):
            # A retransmission (its ACK was lost or late): acknowledge again, never execute twice.
            result, why = last_result, ""
        else:
            result, why = self.run(cmd, p, p7, addr)
            self._last = (key, result, now)
        self._send(mavlink.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()), addr)
        if why:
            self._text(4, why)

    def run(self, cmd: int, p: tuple[float, ...], p7: float, addr) -> tuple[int, str]:
        """(MAV_RESULT, reason) of running command `cmd` with params p1..p4 and p7."""
        st = self.stack
        # MAVLink: NaN means "unset" for many params (MAVSDK sends it); read it as 0.
        p = tuple(0.0 if not math.isfinite(x) else x for x in p)
        p7 = 0.0 if not math.isfinite(p7) else p7
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = int(round(p[1])) == FORCE_MAGIC
            return _ok_or_denied(st.arm(force) if p[0] >= 0.5 else st.disarm(force))
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not (int(p[0]) & MODE_FLAG_CUSTOM):
                return mavlink.MAV_RESULT_DENIED, "DO_SET_MODE without custom mode flag"
            name = self.family.mode_from_main_sub(int(p[1]), int(p[2]))
            if name is None:
                return mavlink.MAV_RESULT_DENIED, f"unknown mode {int(p[1])}/{int(p[2])}"
            return _ok_or_denied(st.set_mode(name))
        if cmd == mavlink.MAV_CMD_MISSION_START:
            if not self.family.mission_start_any_params and (p[0] != 0 or p[1] != 0):
                return mavlink.MAV_RESULT_DENIED, "MISSION_START takes no items"
            return _ok_or_denied(st.start_mission(int(p[0])))
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            return _ok_or_denied(st.takeoff(float(p7)))
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            return _ok_or_denied(st.land())
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return _ok_or_denied(st.rtl())
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.streams.set_interval(int(p[0]), p[1])
        return self._request(cmd, p, addr)

    def _request(self, cmd: int, p: tuple[float, ...], addr) -> tuple[int, str]:
        """The commands that ask for a message, and the mission's current item."""
        build = self.messages.build
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            name = NAMES_BY_ID.get(int(p[0]))
            if name is None:
                return mavlink.MAV_RESULT_DENIED, ""
            self._send(build[name](), addr)
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(build["AUTOPILOT_VERSION"](), addr)
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            self._send(build["HOME_POSITION"](), addr)
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return _ok_or_denied((self.stack.set_current(int(p[0])), "no such item"))
        return mavlink.MAV_RESULT_UNSUPPORTED, ""
