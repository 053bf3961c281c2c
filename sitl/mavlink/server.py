"""One UDP MAVLink endpoint of a built-in autopilot: what arrives is dispatched, what is due is sent.

A ground station sees what it sees on a real ArduCopter or PX4: the family's HEARTBEAT identity
and mode encoding, its SYS_STATUS sensor bits, its mission quirks, its default stream rates (and
REQUEST_DATA_STREAM on the ArduCopter-like), its MAVLink routing (target system and component) and
its answer to MAVFTP (the ArduCopter-like serves @PARAM/param.pck; the PX4-like refuses at once).
Every timestamp is simulation time. Malformed or hostile packets are counted and dropped, never fatal.

Follows the shape of a GCS link in both families (ArduPilot 90700977: libraries/GCS_MAVLink/GCS_Common.cpp
GCS_MAVLINK::update_receive / update_send, handleMessage; PX4 02e73e3b: src/modules/mavlink/mavlink_main.cpp
and mavlink_receiver.cpp): the parts of the protocol are the other modules of this package.
"""
from __future__ import annotations

import select
import socket
import time
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from aircraft.geo import Home
from sitl.core import FlightStack
from sitl.mavlink.commands import Commands
from sitl.mavlink.family import Family
from sitl.mavlink.frames import Frame, statustext_chunks
from sitl.mavlink.ftp import FtpServer
from sitl.mavlink.mission import MissionServer
from sitl.mavlink.params import ParamProtocol
from sitl.mavlink.streams import Messages, Streams
from sitl.mavlink.telemetry import Stats, Telemetry

MAX_DATAGRAM = 1400     # bytes of batched frames in one UDP datagram: under a 1500-byte Ethernet MTU
MAX_PEERS = 4


class MavlinkServer:
    """One UDP MAVLink endpoint of a vehicle: handles what arrives, emits streams when due."""

    def __init__(self, family: Family, stack: FlightStack, home: Home, telemetry: Telemetry,
                 bind: tuple[str, int], gcs: tuple[str, int] | None, sysid: int = 1,
                 wall: Callable[[], float] = time.monotonic):
        self.family = family
        self.stack = stack
        self.home = home
        self.tm = telemetry
        self.sysid = sysid
        self.wall = wall
        self.stats = Stats()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 21)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self._poller = select.poll()
        self._poller.register(self.sock, select.POLLIN)
        self.address = self.sock.getsockname()
        self.peers: list[tuple[str, int]] = [gcs] if gcs else []
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.rx = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx.robust_parsing = True
        self._batch: list[bytes] = []    # broadcast frames not yet sent (flush() sends them as one datagram)
        self._batch_len = 0
        self.missions = MissionServer(family, home, self.send, stack.set_mission)
        self.ftp = FtpServer(family, lambda: self.stack.params, getattr(stack, "defaults", {}), self.send, wall,
                             self._banner)
        self.streams = Streams(family)
        self.messages = Messages(family, stack, home, telemetry, sysid, lambda: self.missions.count)
        self.params = ParamProtocol(stack, self.send, self.text)
        self.commands = Commands(family, stack, self.streams, self.messages, self.send, self.text, wall)
        self._text_id = 0              # the id of the last chunked STATUSTEXT
        self._last_mission = (-1, -1)
        self._last_landed = -1
        # the stack's reported state changes only when its slow loop runs (nav_ticks) or in a command
        # (handled in poll): look at it then, not at every physics step
        self._gated = hasattr(stack, "nav_ticks")
        self._seen_ticks = -1
        self._dirty = True

    # ------------------------------------------------------------------ sending
    def send(self, msg, peer: tuple[str, int] | None = None) -> None:
        """Encode and send to one peer, or to every known ground station."""
        try:
            buf = msg.pack(self.mav)
        except Exception:          # a value out of range for its field: a bug, but never fatal to the flight
            self.stats.bad += 1
            return
        self._send_bytes(buf, peer)

    def _send_fast(self, frame: Frame, args: tuple) -> None:
        """As send(frame.cls(*args)), to every known ground station."""
        try:
            buf = frame.encode(self.mav, args)
        except Exception:
            self.stats.bad += 1
            return
        self._send_bytes(buf, None)

    def _send_bytes(self, buf: bytes, peer: tuple[str, int] | None) -> None:
        """A frame for every ground station waits in the batch; one for a single peer goes now, after it."""
        if peer is None:
            if self._batch_len + len(buf) > MAX_DATAGRAM:
                self.flush()
            self._batch.append(buf)
            self._batch_len += len(buf)
            return
        self.flush()                # a reply never overtakes what was emitted before it
        try:
            self.sock.sendto(buf, peer)
            self.stats.tx += 1
            self.stats.datagrams += 1
        except OSError:
            pass

    def flush(self) -> None:
        """Send the batched frames, in order, as one datagram to every known ground station.

        A datagram may carry several MAVLink frames (as ArduPilot's and PX4's UDP links send them);
        one datagram per frame woke the ground station for each (docs/throughput.md)."""
        batch = self._batch
        if not batch:
            return
        buf = batch[0] if len(batch) == 1 else b"".join(batch)
        n = len(batch)
        self._batch = []
        self._batch_len = 0
        for p in self.peers:
            try:
                self.sock.sendto(buf, p)
                self.stats.tx += n
                self.stats.datagrams += 1
            except OSError:
                pass

    def text(self, severity: int, text: str) -> None:
        """STATUSTEXT; a text over 50 bytes goes in chunks of one id (chunk_seq 0, 1, ...), as ArduPilot sends it."""
        for msg in statustext_chunks(severity, text, self._next_text_id()):
            self.send(msg)

    def _next_text_id(self) -> int:
        self._text_id = self._text_id % 65535 + 1
        return self._text_id

    def _banner(self) -> None:
        """What ArduCopter says when a ground station opens @PARAM/param.pck: firmware and frame."""
        self.text(6, "ArduCopter V4.5.0 (cpsdiff built-in)")
        self.text(6, "Frame: QUAD/X")

    # ------------------------------------------------------------------ streams
    def realign(self, now_us: int) -> None:
        """Restart every stream's schedule at now: makes sample phases independent of idle wall time."""
        self.streams.realign(now_us)

    def tick(self, now_us: int) -> None:
        """Emit every stream that is due at `now_us` (stream clock), plus state-change messages."""
        streams = self.streams
        streams.clock_us = now_us
        if self._gated:
            ticks = self.stack.nav_ticks
            if ticks != self._seen_ticks or self._dirty:
                self._seen_ticks = ticks
                self._dirty = False
                self._state_changes()
        else:
            self._state_changes()
        if now_us < streams.next_any_us:
            return
        streams.emit_due(now_us, self._emit)

    def _emit(self, name: str) -> None:
        """Send stream `name` now (the high-rate ones encoded from their arguments)."""
        fast = self.messages.fast.get(name)
        if fast is not None:
            self._send_fast(fast[0], fast[1]())
        else:
            self.send(self.messages.build[name]())

    def _state_changes(self) -> None:
        ev = self.stack.events
        if ev.reached or ev.texts:
            for seq in ev.reached:
                self.send(mavlink.MAVLink_mission_item_reached_message(seq))
            for sev, txt in ev.texts:
                self.text(sev, txt)
            ev.clear()
        cur = (self.stack.mission_seq, int(self.stack.mission_state))
        if cur != self._last_mission:
            self._last_mission = cur
            self.send(self.messages.mission_current())
        landed = int(self.stack.landed_state)
        if landed != self._last_landed:
            self._last_landed = landed
            self.send(self.messages.ext_state())

    # ------------------------------------------------------------------ receiving
    def wait(self, timeout_s: float) -> None:
        """Block until a packet arrives or the timeout passes (idle regime: no CPU burned)."""
        select.select([self.sock], [], [], max(0.0, timeout_s))

    def poll(self) -> int:
        """Handle every datagram already waiting; returns how many were read."""
        n = 0
        # poll(0) first: an empty socket (the usual case while flying) costs no exception
        if self._poller.poll(0):
            while True:
                try:
                    data, addr = self.sock.recvfrom(4096)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                n += 1
                self._datagram(data, addr)
            if n:
                self._dirty = True        # a command may have changed the stack's reported state
        self.missions.poll_timeouts(self.wall())
        return n

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            msgs = self.rx.parse_buffer(data) or []
        except Exception:
            msgs = None
        if msgs is None or self.rx.buf_len() > 0:
            # A datagram carries whole frames: a truncated tail is junk, never the start of the next one.
            self.stats.bad += 1
            self.rx = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
            self.rx.robust_parsing = True
            if msgs is None:
                return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.stats.bad += 1
                continue
            self.stats.rx += 1
            if addr not in self.peers and len(self.peers) < MAX_PEERS:
                self.peers.append(addr)
            try:
                self._handle(msg, addr)
            except Exception as exc:   # hostile content (odd values) must never kill the vehicle
                self.stats.bad += 1
                what = f" {getattr(msg, 'command', '')}" if msg.get_type().startswith("COMMAND") else ""
                self.text(3, f"bad {msg.get_type()}{what}: {type(exc).__name__}")

    def _for_us(self, msg, kind: str) -> bool:
        """MAVLink routing as the family does it: a message addressed to another system or component is not ours."""
        return self.family.accepts(kind, getattr(msg, "target_system", 0), getattr(msg, "target_component", 0),
                                   self.sysid, command=getattr(msg, "command", 0))

    def _handle(self, msg, addr) -> None:
        kind = msg.get_type()
        if not self._for_us(msg, kind):
            self.stats.ignored += 1
            return
        now_wall = self.wall()
        m = self.missions
        if kind == "MISSION_COUNT":
            m.handle_count(msg, addr, now_wall)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            m.handle_item(msg, addr, now_wall)
        elif kind == "MISSION_REQUEST_LIST":
            m.handle_request_list(msg, addr)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            m.handle_request(msg, addr, as_int=kind == "MISSION_REQUEST_INT")
        elif kind == "MISSION_CLEAR_ALL":
            m.handle_clear(msg, addr)
        elif kind == "MISSION_SET_CURRENT":
            self.stack.set_current(msg.seq)
            self.send(self.messages.mission_current(), addr)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.handle(msg, addr)
        elif kind == "SET_MODE":
            name = self.family.mode_from_custom(msg.custom_mode)
            if name is not None:
                ok, why = self.stack.set_mode(name)
                if not ok:
                    self.text(4, why or f"mode change to {name} denied")
        elif kind == "PARAM_REQUEST_LIST":
            self.params.handle_request_list(msg, addr)
        elif kind == "PARAM_REQUEST_READ":
            self.params.handle_request_read(msg, addr)
        elif kind == "PARAM_SET":
            self.params.handle_set(msg, addr)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.send(mavlink.MAVLink_timesync_message(self.tm.time_us * 1000, msg.ts1), addr)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self.ftp.handle(msg, addr)
        elif kind == "REQUEST_DATA_STREAM" and self.family.data_streams:
            self.streams.request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)
        else:
            self.stats.ignored += 1

    def close(self) -> None:
        self.flush()
        self.sock.close()
