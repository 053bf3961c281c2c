"""A ground station's UDP MAVLink endpoint: binds a local port, learns the vehicle's address, logs a .tlog.

The .tlog is the standard MAVLink telemetry log (8-byte big-endian microseconds since the Unix
epoch, then the raw message), readable by pymavlink's mavlogdump.py, MAVExplorer and Mission
Planner. The stamp is the vehicle's simulation time, from an epoch at the run's start (the wall
clock when the link opened): a 41 s simulated flight reads as 41 s in mavflighttime.py or a
playback, however fast it flew. The simulation time is the newest `time_boot_ms` the vehicle has
sent (its clock; never going back), so a message is stamped with the vehicle time of its batch.
"""
from __future__ import annotations

import os
import select
import socket
import struct
import time
from typing import BinaryIO

from pymavlink.dialects.v20 import ardupilotmega as mavlink

GCS_SYSID = 255
GCS_COMPID = 190
RCVBUF = 4 << 20     # large: built-ins stream at hundreds of times real time


class Link:
    """UDP MAVLink v2 endpoint of one ground station talking to one vehicle."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, tlog: str | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.peer: tuple[str, int] | None = None
        self.mav = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.rx = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.rx.robust_parsing = True
        self._tlog: BinaryIO | None = open(tlog, "wb") if tlog else None
        self.epoch_us = int(time.time() * 1e6)    # the .tlog's time 0 of the vehicle clock
        self.vehicle_us = 0                        # the vehicle clock (newest time_boot_ms seen), µs
        self.received = 0
        self.bad = 0
        self.sent = 0

    def send(self, msg) -> None:
        """Send to the vehicle (once its address is known from a packet it sent)."""
        if self.peer is None:
            return
        buf = msg.pack(self.mav)
        try:
            self.sock.sendto(buf, self.peer)
            self.sent += 1
        except OSError:
            return
        if self._tlog:
            self._tlog.write(struct.pack(">Q", self.epoch_us + self.vehicle_us) + buf)

    def recv(self, timeout_s: float) -> list:
        """Every message that arrives within timeout_s (returns as soon as at least one did)."""
        out: list = []
        if timeout_s > 0:
            r, _, _ = select.select([self.sock], [], [], timeout_s)
            if not r:
                return out
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            if self.peer is None:
                self.peer = addr
            elif addr != self.peer:
                continue       # only one vehicle per link
            try:
                msgs = self.rx.parse_buffer(data) or []
            except Exception:
                msgs = None
            if msgs is None or self.rx.buf_len() > 0:
                # A datagram carries whole frames: drop a truncated tail rather than glue it to the next.
                self.bad += 1
                self.rx = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
                self.rx.robust_parsing = True
                if msgs is None:
                    continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.bad += 1
                    continue
                self.received += 1
                out.append(m)
                ms = getattr(m, "time_boot_ms", None)
                if ms is not None and ms * 1000 > self.vehicle_us:
                    self.vehicle_us = ms * 1000
                if self._tlog:
                    self._tlog.write(struct.pack(">Q", self.epoch_us + self.vehicle_us) + m.get_msgbuf())
            if len(out) > 512:
                break
        return out

    def close(self) -> None:
        if self._tlog:
            self._tlog.close()
            self._tlog = None
        self.sock.close()


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that is free right now (for a child process to bind)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, 0))
        return s.getsockname()[1]
    finally:
        s.close()


def port_free(port: int, host: str = "127.0.0.1", tcp: bool = False) -> bool:
    """True if nobody has bound this UDP (or listens on this TCP) port; TCP TIME_WAIT does not count."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM if tcp else socket.SOCK_DGRAM)
    if tcp:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        s.close()
