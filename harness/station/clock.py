"""The clock a ground station's timers run on: the wall clock, or a bridge's gated simulation clock.

A real autopilot in lockstep with its physics runs its clock as fast as the machine allows, so a
ground station acting in wall time (a command retried after 1 s, arming the moment the pre-arm
checks pass) acts at a different simulation time in every run, and two flights of the same input
differ. Through a clock gate (aircraft/gate.py) the bridge holds simulation time at a limit and the
ground station moves it one step at a time during set-up: between two steps it reads everything the
vehicle sent up to the hold and decides, and what it sends is read by the autopilot at the first
frame after the hold. Set-up becomes a function of simulation time only; once the mission runs the
gate opens (`release`) and nothing waits any more.

* `WallClock`: no gate (the built-ins in-process freeze their own physics at rest instead); timers
  run on the wall clock, exactly as before gates existed.
* `GatedClock`: the ground station's end of a gate: `now()` is the simulation time of the last hold,
  `advance()` moves the limit one step and waits for the bridge to hold again.
"""
from __future__ import annotations

import math
import select
import socket
import time

STEP_S = 0.1             # simulation time per set-up step: fine enough for the protocol's timers
WAIT_S = 0.5             # wall time one step may take before the ground station reads anyway


class WallClock:
    """Timers on the wall clock; nothing to step."""

    gated = False
    heard = True

    def __init__(self, wall=time.monotonic):
        self._wall = wall

    def now(self) -> float:
        return self._wall()

    def advance(self, step_s: float | None = None) -> bool:
        """Nothing to advance; False (the caller waits on its link instead)."""
        return False

    def release(self) -> None:
        """Nothing to release."""

    def close(self) -> None:
        """Nothing to close."""


class GatedClock:
    """The ground station's end of a bridge's clock gate (one per vehicle)."""

    def __init__(self, step_s: float = STEP_S, wait_s: float = WAIT_S, host: str = "127.0.0.1"):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.setblocking(False)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.step_s = step_s
        self.wait_s = wait_s
        self.gated = True
        self.held_at = 0.0               # simulation time of the last hold the bridge reported
        self.next_at = 0.0               # where its next physics step would take it
        self.limit = 0.0
        self.peer: tuple[str, int] | None = None
        self.steps = 0
        self.late = 0                    # steps whose hold did not come within wait_s

    def _read(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(256)
            except (BlockingIOError, InterruptedError, OSError):
                return
            parts = data.decode(errors="replace").split()
            if len(parts) == 3 and parts[0] == "H":
                try:
                    t, t_next = float(parts[1]), float(parts[2])
                except ValueError:
                    continue
                self.peer = addr
                if math.isfinite(t) and t >= self.held_at:
                    self.held_at, self.next_at = t, t_next

    def _send(self, limit: float) -> None:
        if self.peer is not None:
            try:
                self.sock.sendto(f"L {limit!r}".encode(), self.peer)
            except OSError:
                pass

    @property
    def heard(self) -> bool:
        """Whether the bridge has held once: it holds on its autopilot's frames, so it has heard from it."""
        if self.peer is None and self.gated:
            self._read()
        return self.peer is not None

    def now(self) -> float:
        """Simulation time of the last hold: the time up to which the vehicle's telemetry is complete."""
        return self.held_at

    def advance(self, step_s: float | None = None) -> bool:
        """Let the physics run one step (`step_s`, default the clock's) past the last hold and wait until it holds.

        The limit is always one step beyond the last reported hold, never beyond a limit not yet
        reached, so a slow autopilot (booting, or a loaded machine) never lets the clock run ahead
        of what the ground station has seen. True if the bridge held at the new limit in time.
        """
        if not self.gated:
            return False
        self._read()
        step = self.step_s if step_s is None else step_s
        target = self.held_at + step
        if self.peer is None:
            r, _, _ = select.select((self.sock,), (), (), self.wait_s)   # the bridge's first hold
            self._read()
            if self.peer is None:
                return False
            target = self.held_at + step
        self.limit = target
        self._send(target)
        self.steps += 1
        deadline = time.monotonic() + self.wait_s + 2.0 * step
        while self.next_at <= target + 1e-9:
            left = deadline - time.monotonic()
            if left <= 0:
                self.late += 1
                return False
            r, _, _ = select.select((self.sock,), (), (), left)
            if r:
                self._read()
        return True

    def release(self) -> None:
        """Open the gate for good: the physics runs freely from now on."""
        if self.gated:
            self.gated = False
            self._read()
            self.limit = math.inf
            self._send(math.inf)

    def close(self) -> None:
        self.release()
        self.sock.close()
