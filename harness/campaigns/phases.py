"""Flight phases: where a run's energy and time went (takeoff, transit, turn, hold, landing).

A run's trace (harness/station/telemetry.py) has one row per SERVO_OUTPUT_RAW sample with the energy drawn
so far and the index of the last mission item the autopilot reported reached
(MISSION_ITEM_REACHED). The ground station closes an item's energy at the last sample before the
event (harness/station/energy.py: the per-item split), so the rows split the flight into **segments**
exactly as `per_item_mah` does: segment k runs from the event of the item before to the event of
item k (the flight toward item k and, for WAYPOINT / LOITER_TIME, its hold there); whatever comes
after the last event (ArduCopter reports no LAND reached before it disarms) belongs to the next
item, the landing. Each segment is then one phase, from the mission as that autopilot held it:

* **takeoff**: a TAKEOFF item's segment (arming, spin-up, the climb to its altitude);
* **landing**: a LAND or RTL item's segment, and anything after the last event (descent,
  touch-down, the motors running down to the disarm); RTL's flight home is counted here too;
* **hold**: the last `hold` seconds of a WAYPOINT (param1 hold) or LOITER_TIME (param1 time) item's
  segment, with the hold the autopilot holds (ArduCopter: whole seconds): both families report an
  item reached only when its hold is over, so the hold is the end of the segment. A leg that goes
  nowhere (less than MIN_LEG_M horizontally and vertically: HOVER) is hold as a whole;
* **turn**: the rest of a WAYPOINT / LOITER_TIME segment (the leg flown to it) when the path bends
  by TURN_DEG or more at either end of the leg (the vehicle brakes into a corner and accelerates out
  of it); the legs compared are the horizontal ones of the same flight (TAKEOFF to LAND);
* **transit**: the rest of such a segment otherwise (a straight leg, the first leg out of a climb,
  the last one before a landing, a vertical move), and items that are no flight (DO_CHANGE_SPEED).

The phases of a run add up to its energy and its flight time, exactly (each row interval belongs
to one segment; a hold window splits one interval by linear interpolation, which is exact for the
left Riemann sum the energy is).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from aircraft.geo import Home, ned_from_geodetic
from harness.model import Command, MissionItem

PHASES = ("takeoff", "transit", "turn", "hold", "landing")
TURN_DEG = 45.0          # a bend at least this sharp at either end makes a leg a turn
MIN_LEG_M = 1.0          # a leg shorter than this (horizontally, and vertically) goes nowhere: hold


@dataclass
class Share:
    """Energy (mAh) and time (s) of one phase or one mission item."""

    mah: float = 0.0
    s: float = 0.0

    def add(self, mah: float, s: float) -> None:
        self.mah += mah
        self.s += s

    def to_json(self) -> dict[str, float]:
        return {"mah": self.mah, "s": self.s}


@dataclass
class RunPhases:
    """One run split by phase (PHASES order) and by mission item (the landing tail in the last item)."""

    phases: dict[str, Share] = field(default_factory=lambda: {p: Share() for p in PHASES})
    items: list[Share] = field(default_factory=list)

    @property
    def total_mah(self) -> float:
        return math.fsum(s.mah for s in self.phases.values())

    @property
    def total_s(self) -> float:
        return math.fsum(s.s for s in self.phases.values())

    def to_json(self) -> dict[str, Any]:
        return {"phases": {p: s.to_json() for p, s in self.phases.items()}, "items": [s.to_json() for s in self.items]}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "RunPhases":
        out = cls()
        for p, v in (d.get("phases") or {}).items():
            out.phases[p] = Share(float(v["mah"]), float(v["s"]))
        out.items = [Share(float(v["mah"]), float(v["s"])) for v in d.get("items") or []]
        return out


@dataclass(frozen=True)
class ItemPlan:
    """What flying toward one mission item is: its phase ("takeoff", "landing", "leg", "none"), the
    leg's phase when it is a leg (transit, turn or hold), and its hold (s)."""

    kind: str
    leg: str = "transit"
    hold_s: float = 0.0


def _angle_deg(u: tuple[float, float], v: tuple[float, float]) -> float:
    nu, nv = math.hypot(*u), math.hypot(*v)
    c = (u[0] * v[0] + u[1] * v[1]) / (nu * nv)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def plan(items: Sequence[MissionItem], home: Home, turn_deg: float = TURN_DEG,
         min_leg_m: float = MIN_LEG_M) -> list[ItemPlan]:
    """The phase of flying toward each mission item, from the mission's geometry (see the module text)."""
    here = (0.0, 0.0, 0.0)              # north, east (m from home), altitude above home (m)

    def where(it: MissionItem, alt: float) -> tuple[float, float, float]:
        if it.lat_deg == 0.0 and it.lon_deg == 0.0:
            return (here[0], here[1], alt)
        n, e, _ = ned_from_geodetic(home, it.lat_deg, it.lon_deg, home.alt_m)
        return (n, e, alt)

    kinds: list[str] = []
    legs: dict[int, tuple[float, float, float]] = {}     # item -> (d north, d east, d alt) of its leg
    flights: list[int] = []                              # item -> which flight (TAKEOFF .. LAND) it is in
    flight = 0
    for i, it in enumerate(items):
        cmd = int(it.command)
        if cmd == Command.TAKEOFF:
            flight += 1
            kinds.append("takeoff")
            here = where(it, it.alt_m)
        elif cmd in (Command.WAYPOINT, Command.LOITER_TIME):
            to = where(it, it.alt_m)
            legs[i] = (to[0] - here[0], to[1] - here[1], to[2] - here[2])
            kinds.append("leg")
            here = to
        elif cmd == Command.LAND:
            kinds.append("landing")
            here = where(it, 0.0)
        elif cmd == Command.RETURN_TO_LAUNCH:
            kinds.append("landing")
            here = (0.0, 0.0, 0.0)
        else:
            kinds.append("none")
        flights.append(flight)
    horizontal = [i for i in sorted(legs) if math.hypot(legs[i][0], legs[i][1]) >= min_leg_m]
    out: list[ItemPlan] = []
    for i, it in enumerate(items):
        if kinds[i] != "leg":
            out.append(ItemPlan(kinds[i]))
            continue
        dn, de, dz = legs[i]
        hold_s = max(0.0, float(it.param1)) if math.isfinite(it.param1) else 0.0
        if math.hypot(dn, de) < min_leg_m:
            out.append(ItemPlan("leg", "transit" if abs(dz) >= min_leg_m else "hold", hold_s))
            continue
        k = horizontal.index(i)
        bends = []
        for j in (k - 1, k + 1):
            if 0 <= j < len(horizontal) and flights[horizontal[j]] == flights[i]:
                o = legs[horizontal[j]]
                bends.append(_angle_deg((dn, de), (o[0], o[1])))
        out.append(ItemPlan("leg", "turn" if any(b >= turn_deg for b in bends) else "transit", hold_s))
    return out


def split(t_s: np.ndarray, consumed_mah: np.ndarray, reached: np.ndarray, items: Sequence[MissionItem],
          home: Home) -> RunPhases | None:
    """Split one run by phase and item from its trace arrays (time, energy so far, last item reached).

    None when there is nothing to split (fewer than two samples, or no mission items).
    """
    t = np.asarray(t_s, dtype=float)
    c = np.asarray(consumed_mah, dtype=float)
    seq = np.asarray(reached, dtype=int)
    n = len(items)
    if len(t) < 2 or n == 0:
        return None
    plans = plan(items, home)
    out = RunPhases(items=[Share() for _ in range(n)])
    change = np.nonzero(np.diff(seq) != 0)[0] + 1          # first row after each item-reached event
    bounds = [0] + [int(j) - 1 for j in change] + [len(t) - 1]
    targets = [int(seq[j]) for j in change]
    last = int(seq[-1])
    targets.append(last + 1)                               # after the last event: the next item (landing)
    for (r0, r1), target in zip(zip(bounds[:-1], bounds[1:]), targets):
        if r1 <= r0:
            continue
        item = min(max(target, 0), n - 1)                  # past the end: the landing tail of the last item
        mah, s = float(c[r1] - c[r0]), float(t[r1] - t[r0])
        out.items[item].add(mah, s)
        p = plans[item] if target < n else ItemPlan("landing")
        if p.kind in ("takeoff", "landing"):
            out.phases[p.kind].add(mah, s)
            continue
        if p.kind == "none":
            out.phases["transit"].add(mah, s)
            continue
        hold = min(p.hold_s, s) if p.leg != "hold" else s
        if hold > 0.0:
            t_hold = float(t[r1]) - hold
            c_hold = float(np.interp(t_hold, t[r0:r1 + 1], c[r0:r1 + 1]))
            out.phases["hold"].add(float(c[r1]) - c_hold, hold)
            out.phases[p.leg if p.leg != "hold" else "hold"].add(c_hold - float(c[r0]), s - hold)
        else:
            out.phases[p.leg].add(mah, s)
    return out


def run_phases(log_dir: str, items: Sequence[MissionItem], home: Home) -> RunPhases | None:
    """The phase split of the run whose files are in `log_dir` (its trace.npz); None without a usable trace."""
    import os

    from harness.errors import InputError
    from harness.station.telemetry import load_trace

    path = os.path.join(log_dir, "trace.npz")
    if not log_dir or not os.path.exists(path):
        return None
    try:
        tr = load_trace(path)
    except InputError:
        return None
    return split(tr.t_s, tr.consumed_mah, tr.mission_seq, items, home)
