"""Watchdogs of one run: budgets, the stuck detector, process death, crash and fly-away detection.

Checked after every batch of telemetry. Each raises FlightError with the status the run ends with,
so a crash or a stuck autopilot is recorded as a finding and the campaign goes on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from aircraft.geo import ned_from_geodetic
from harness.station.gcs import FlightError, GroundStation
from harness.families.startup import Finding
from harness.model import Status


@dataclass(frozen=True)
class Budgets:
    """Limits of one run. sim_time_s None means: derive it from the mission (see derive_sim_budget)."""

    sim_time_s: float | None = None
    wall_time_s: float = 300.0
    setup_s: float = 60.0            # connect, ready, upload, arm: late when over on the wall AND the vehicle clock
    stall_s: float = 10.0            # no simulation-time progress for this many wall seconds -> stuck
    tilt_max_deg: float = 70.0
    impact_speed_mps: float = 4.0
    fence_margin_m: float = 30.0


@dataclass(frozen=True)
class Fence:
    """Where the vehicles may fly: lat/lon box (deg) and relative altitude range (m)."""

    lat_deg: tuple[float, float]
    lon_deg: tuple[float, float]
    alt_m: tuple[float, float]


class Watchdog:
    """The check a GroundStation calls after each batch of messages.

    `alive()` says why the controller will not fly (harness.flying.processes.Launched.problem: a fatal
    line in its logs, a process that exited, a bridge that never heard its autopilot), or None.
    """

    def __init__(self, budgets: Budgets, sim_budget_s: float, fence: Fence | None,
                 alive: Callable[[], Finding | None], wall: Callable[[], float], stop: Callable[[], bool]):
        self.b = budgets
        self.sim_budget_s = sim_budget_s
        self.fence = fence
        self.alive = alive
        self.wall = wall
        self.stop = stop
        self.t0_wall = wall()
        self.flight_wall: float | None = None
        self.flight_sim: float | None = None
        self._setup_sim0: float | None = None    # the vehicle clock when it was first heard
        self._next_alive = 0.0

    def __call__(self, gcs: GroundStation) -> None:
        now = self.wall()
        v = gcs.view
        if self.stop():
            raise FlightError(Status.ERROR, "interrupted")
        if now >= self._next_alive:
            self._next_alive = now + 0.1
            found = self.alive()
            if found is not None:
                raise FlightError(found.status, found.reason)
        if now - self.t0_wall > self.b.wall_time_s:
            raise FlightError(Status.TIMEOUT, f"wall-time budget of {self.b.wall_time_s:g} s exceeded")
        # silence counts once the vehicle has spoken: before that it is starting (set-up budget below),
        # and a start slowed by a loaded machine is not a stuck autopilot
        if v.last_rx_wall and now - v.last_rx_wall > self.b.stall_s:
            raise FlightError(Status.STUCK, f"no telemetry for {now - v.last_rx_wall:.1f} s")
        if not gcs.flight_started:
            # set-up is late only when it is late on both clocks: an autopilot whose clock runs
            # slower than real time on a loaded machine (a real ArduCopter settling through the
            # gate) is not stuck while its own clock is still short of the budget; a frozen or
            # silent one is the stall check's, a hung one the wall-time budget's
            if self._setup_sim0 is None and v.last_rx_wall:
                self._setup_sim0 = v.sim_s
            vehicle_s = v.sim_s - self._setup_sim0 if self._setup_sim0 is not None else 0.0
            if now - self.t0_wall > self.b.setup_s and vehicle_s > self.b.setup_s:
                raise FlightError(Status.TIMEOUT, f"set-up took over {self.b.setup_s:g} s "
                                  f"({vehicle_s:.0f} s on the vehicle's clock)")
            return
        if self.flight_wall is None:
            self.flight_wall, self.flight_sim = now, v.sim_s
        if now - max(v.sim_advanced_wall, self.flight_wall) > self.b.stall_s:
            raise FlightError(Status.STUCK, f"simulation time stopped at {v.sim_s:.2f} s for over "
                              f"{self.b.stall_s:g} s")
        flown = v.sim_s - (self.flight_sim or 0.0)
        if flown > self.sim_budget_s:
            raise FlightError(Status.TIMEOUT, f"simulation-time budget of {self.sim_budget_s:.0f} s exceeded "
                              f"(mission item {v.mission_seq})")
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(v.roll) * math.cos(v.pitch)))))
        if tilt > self.b.tilt_max_deg:
            raise FlightError(Status.CRASHED, f"tilt {tilt:.0f} deg beyond {self.b.tilt_max_deg:g}")
        if v.rel_alt_m < 2.0 and v.vel_ned[2] > self.b.impact_speed_mps:   # no autopilot lands this fast
            raise FlightError(Status.CRASHED, f"ground impact at {v.vel_ned[2]:.1f} m/s")
        if self.fence is not None and v.home is not None and v.lat_deg != 0.0:
            reason = outside_fence(self.fence, v.home, v.lat_deg, v.lon_deg, v.rel_alt_m, self.b.fence_margin_m)
            if reason:
                raise FlightError(Status.CRASHED, reason)


def outside_fence(fence: Fence, home, lat: float, lon: float, rel_alt: float, margin_m: float) -> str | None:
    """Why a position is beyond the fence by more than margin_m (a fly-away), or None."""
    n, e, _ = ned_from_geodetic(home, lat, lon, home.alt_m)
    n_lo, _, _ = ned_from_geodetic(home, fence.lat_deg[0], home.lon_deg, home.alt_m)
    n_hi, _, _ = ned_from_geodetic(home, fence.lat_deg[1], home.lon_deg, home.alt_m)
    _, e_lo, _ = ned_from_geodetic(home, home.lat_deg, fence.lon_deg[0], home.alt_m)
    _, e_hi, _ = ned_from_geodetic(home, home.lat_deg, fence.lon_deg[1], home.alt_m)
    if n < n_lo - margin_m or n > n_hi + margin_m or e < e_lo - margin_m or e > e_hi + margin_m:
        return f"left the fence by more than {margin_m:g} m (at {n:.0f} m N, {e:.0f} m E of home)"
    if rel_alt > fence.alt_m[1] + margin_m:
        return f"climbed to {rel_alt:.0f} m, above the fence ceiling {fence.alt_m[1]:g} m + {margin_m:g} m"
    return None


def derive_sim_budget(items, home, cruise_mps: float = 3.0, vertical_mps: float = 1.0,
                      slack: float = 2.0, extra_s: float = 60.0) -> float:
    """A generous simulation-time budget from the mission's legs, climbs and holds (conservative speeds)."""
    t = 0.0
    pos = (0.0, 0.0, 0.0)
    for it in items:
        if it.command == 178:           # DO_CHANGE_SPEED: no motion of its own
            continue
        if it.lat_deg or it.lon_deg:
            n, e, _ = ned_from_geodetic(home, it.lat_deg, it.lon_deg, home.alt_m)
        else:
            n, e = pos[0], pos[1]
        up = it.alt_m if it.command != 21 else 0.0
        if it.command == 20:            # RTL: back home and down
            n, e, up = 0.0, 0.0, 0.0
            t += max(pos[2], 15.0) / vertical_mps
        t += math.hypot(n - pos[0], e - pos[1]) / cruise_mps + abs(up - pos[2]) / vertical_mps + it.hold_s
        pos = (n, e, up)
    return slack * t + extra_s
