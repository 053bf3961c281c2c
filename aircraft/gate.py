"""The bridge's side of the clock gate: simulation time stops at a limit the ground station moves.

A real autopilot in lockstep runs its clock as fast as the physics answers, so a ground station
that reacts in wall time (arming after a pre-arm check passed, starting the mission after the
upload) acts at a different simulation time in every run, and the flights differ. With a gate the
bridge never steps past ``limit``: it holds there (the autopilot waits for its physics, its clock
and its MAVLink processing stand still), tells the ground station where it stopped, and goes on
when the limit moves. The ground station decides on what the vehicle reported up to the hold and
acts while it holds, so its commands reach the autopilot at the same simulation time every run.

Wire: UDP datagrams of ASCII text between the bridge and the ground station (loopback).

* ground station -> bridge: ``L <seconds>``: the new limit (``L inf``: never hold again);
* bridge -> ground station: ``H <seconds> <next>``: holding at this physics time, the next step would
  reach ``next`` (repeated while it holds; the ground station knows the hold is at its limit when
  ``next`` is beyond it, whatever the physics step).

The bridge starts held at time 0 when it is given a gate (``--gate HOST:PORT``, the ground
station's gate socket); without one it never holds.
"""
from __future__ import annotations

import math
import select
import socket

from aircraft.cli_args import port_problem

EPS_S = 1e-9
REPEAT_S = 0.2         # while holding, say so again this often (a lost datagram never deadlocks)


def parse_address(text: str) -> tuple[str, int]:
    """HOST:PORT of a gate socket; ValueError if malformed."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--gate {text!r}: expected HOST:PORT")
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"--gate {text!r}: expected HOST:PORT, the port a number") from None
    if why := port_problem(p):
        raise ValueError(f"--gate {text!r}: port {why}")
    return host, p


class Gate:
    """Holds the bridge's physics at `limit` until the ground station moves it."""

    def __init__(self, peer: tuple[str, int], limit_s: float = 0.0):
        self.peer = peer
        self.limit = float(limit_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((peer[0], 0))
        self.sock.setblocking(False)
        self.holds = 0

    def _read(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(256)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if addr[0] != self.peer[0]:
                continue
            text = data.decode(errors="replace").split()
            if len(text) == 2 and text[0] == "L":
                try:
                    value = float(text[1])
                except ValueError:
                    continue
                if not math.isnan(value):
                    self.limit = value

    def allows(self, t_next: float) -> bool:
        """True if the physics may step to `t_next` (reads any new limit first; cheap when open)."""
        if t_next <= self.limit + EPS_S:
            return True
        self._read()
        return t_next <= self.limit + EPS_S

    def _say(self, t_now: float, t_next: float) -> None:
        try:
            self.sock.sendto(f"H {t_now!r} {t_next!r}".encode(), self.peer)
        except OSError:
            pass

    def hold(self, t_now: float, t_next: float, stopper) -> bool:
        """Block until stepping to `t_next` is allowed; False if told to stop meanwhile."""
        if self.allows(t_next):
            return True
        self.holds += 1
        while True:
            self._say(t_now, t_next)
            r, _, _ = select.select((self.sock,), (), (), REPEAT_S)
            if stopper():
                return False
            if r and self.allows(t_next):
                return True

    def close(self) -> None:
        self.sock.close()
