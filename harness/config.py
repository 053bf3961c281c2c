"""Scenario YAML: one dataclass tree holding every default, strict validation, and mission building.

`load_scenario(path)` reads a scenario file; every problem (YAML syntax, unknown key, wrong type,
min above max, out-of-range value, impossible mission) is an `InputError` whose one-line message
names the file and the dotted field, e.g.
`scenarios/x.yaml: fence.lat_deg: min 40.5 is above max 40.4`.
docs/scenarios.md documents every field; tests check that it names all of them.
"""
from __future__ import annotations

import dataclasses
import math
import os
import re
import types
import typing
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Literal

import yaml

from aircraft.cli_args import MAX_GUST_S, MAX_GUST_START_S, MAX_WIND_MPS, home_problem, seed_problem, shown
from aircraft.geo import Home, geodetic_from_ned
from harness.station.energy import EnergyModel
from harness.errors import InputError, parse_failure, read_input_text
from harness.model import Command, Mission, MissionItem

if typing.TYPE_CHECKING:  # heavy run-time modules, imported only where converted
    from harness.flying import watchdog

PAPER_HOME = Home(40.4222, -86.9322, 180.0)  # the paper's site (Purdue), inside its fence

# Mission-step command names (YAML) -> what they become. HOVER becomes a WAYPOINT with a hold.
STEP_COMMANDS = ("TAKEOFF", "WAYPOINT", "LOITER_TIME", "HOVER", "LAND", "RTL", "CHANGE_SPEED")
_ALIASES = {"RETURN_TO_LAUNCH": "RTL", "DO_CHANGE_SPEED": "CHANGE_SPEED"}
GRAMMAR_COMMANDS = ("TAKEOFF", "WAYPOINT", "LOITER_TIME", "HOVER", "LAND", "RTL")
MIDDLE_COMMANDS = ("WAYPOINT", "LOITER_TIME", "HOVER")


class FieldError(ValueError):
    """A validation problem with one field (dotted, relative to the object that raised it)."""

    def __init__(self, field_name: str, problem: str) -> None:
        super().__init__(f"{field_name}: {problem}")
        self.field, self.problem = field_name, problem


def _no_yaml(default: Any = dataclasses.MISSING, **kw: Any) -> Any:
    """A dataclass field that is not read from YAML (filled in by the loader)."""
    return field(default=default, metadata={"yaml": False}, **kw)


# -- small value types ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Range:
    """A closed interval [min, max]; YAML `[min, max]`, or one number for a fixed value."""

    min: float
    max: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min) and math.isfinite(self.max)):
            raise FieldError("", f"bounds must be finite, got [{self.min}, {self.max}]")
        if self.min > self.max:
            raise FieldError("", f"min {self.min:g} is above max {self.max:g}")

    @property
    def width(self) -> float:
        """max - min."""
        return self.max - self.min

    def contains(self, x: float, tol: float = 0.0) -> bool:
        """Whether min - tol <= x <= max + tol."""
        return self.min - tol <= x <= self.max + tol

    def within(self, lo: float, hi: float, name: str) -> None:
        """FieldError unless the whole interval lies inside [lo, hi]."""
        if self.min < lo or self.max > hi:
            raise FieldError(name, f"[{self.min:g}, {self.max:g}] is outside the allowed [{lo:g}, {hi:g}]")

    def as_tuple(self) -> tuple[float, float]:
        """(min, max)."""
        return (self.min, self.max)


def _positive(value: float, name: str, allow_zero: bool = False) -> None:
    if not (value > 0 or (allow_zero and value == 0)) or not math.isfinite(value):
        raise FieldError(name, f"must be {'zero or more' if allow_zero else 'positive'}, got {value:g}")


def _fraction(value: float, name: str) -> None:
    if not 0.0 <= value <= 1.0:
        raise FieldError(name, f"must be a probability in [0, 1], got {value:g}")


# -- sections ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Controllers:
    """The two control programs compared, as launcher SPEC strings (`kind:target?PARAM=value`)."""

    a: str = "builtin:arducopter"
    b: str = "builtin:px4"

    def __post_init__(self) -> None:
        from harness.flying.launch import parse_spec  # the launcher owns the SPEC grammar

        for name in ("a", "b"):
            try:
                parse_spec(getattr(self, name), where=name)
            except InputError as exc:
                raise FieldError(name, str(exc).removeprefix(f"{name}: ")) from None


@dataclass(frozen=True)
class Budgets:
    """Limits of one run and the watchdog thresholds (see harness/flying/watchdog.py)."""

    sim_time_s: float | Literal["auto"] = "auto"
    wall_time_s: float = 300.0
    setup_s: float = 60.0
    stall_s: float = 10.0
    tilt_max_deg: float = 70.0
    impact_speed_mps: float = 4.0
    fence_margin_m: float = 30.0
    auto_cruise_mps: float = 3.0
    auto_vertical_mps: float = 1.0
    auto_slack: float = 2.0
    auto_extra_s: float = 60.0

    def __post_init__(self) -> None:
        if self.sim_time_s != "auto":
            _positive(float(self.sim_time_s), "sim_time_s")
        for name in ("wall_time_s", "setup_s", "stall_s", "impact_speed_mps", "auto_cruise_mps",
                     "auto_vertical_mps", "auto_slack"):
            _positive(getattr(self, name), name)
        for name in ("fence_margin_m", "auto_extra_s"):
            _positive(getattr(self, name), name, allow_zero=True)
        if not 0 < self.tilt_max_deg <= 180:
            raise FieldError("tilt_max_deg", f"must be in (0, 180], got {self.tilt_max_deg:g}")

    def sim_time_for(self, mission: Mission, home: Home) -> float:
        """The simulation-time budget (s) for a mission: the fixed value, or derived when "auto"."""
        if self.sim_time_s != "auto":
            return float(self.sim_time_s)
        from harness.flying.watchdog import derive_sim_budget

        return derive_sim_budget(mission.items, home, cruise_mps=self.auto_cruise_mps,
                                 vertical_mps=self.auto_vertical_mps, slack=self.auto_slack,
                                 extra_s=self.auto_extra_s)

    def to_watchdog(self, mission: Mission, home: Home) -> "watchdog.Budgets":
        """The run-time Budgets for flying `mission`, with the simulation-time budget resolved."""
        from harness.flying.watchdog import Budgets as RunBudgets

        return RunBudgets(sim_time_s=self.sim_time_for(mission, home), wall_time_s=self.wall_time_s,
                          setup_s=self.setup_s, stall_s=self.stall_s, tilt_max_deg=self.tilt_max_deg,
                          impact_speed_mps=self.impact_speed_mps, fence_margin_m=self.fence_margin_m)


# Commands whose lat/lon/alt are a position; the others (RTL, DO_CHANGE_SPEED) carry no location.
POSITIONAL = frozenset({Command.WAYPOINT, Command.LOITER_TIME, Command.TAKEOFF, Command.LAND})
_HAS_ALTITUDE = (Command.WAYPOINT, Command.LOITER_TIME, Command.TAKEOFF)


@dataclass(frozen=True)
class Fence:
    """The box missions stay in: latitude and longitude (deg) and altitude above home (m). None = open."""

    lat_deg: Range | None = None
    lon_deg: Range | None = None
    alt_m: Range | None = None

    def __post_init__(self) -> None:
        if self.lat_deg is not None:
            self.lat_deg.within(-90.0, 90.0, "lat_deg")
        if self.lon_deg is not None:
            self.lon_deg.within(-180.0, 180.0, "lon_deg")
        if self.alt_m is not None:
            self.alt_m.within(0.0, 10000.0, "alt_m")

    @property
    def complete(self) -> bool:
        """Whether all three ranges are given (a search space needs them)."""
        return None not in (self.lat_deg, self.lon_deg, self.alt_m)

    def point_outside(self, lat: float | None, lon: float | None, alt: float | None) -> str | None:
        """Why a point (alt above home; None = that coordinate is not checked) is outside the fence, or None."""
        eps_deg, eps_m = 1e-9, 1e-6  # float noise of north/east conversions (0.1 mm)
        for value, rng, name in ((lat, self.lat_deg, "lat_deg"), (lon, self.lon_deg, "lon_deg")):
            if value is not None and rng is not None and not rng.contains(value, eps_deg):
                return f"{name[:3]} {value:.7f} is outside fence.{name} [{rng.min:.7f}, {rng.max:.7f}]"
        if alt is not None and self.alt_m is not None and not self.alt_m.contains(alt, eps_m):
            return f"alt {alt:g} m is outside fence.alt_m [{self.alt_m.min:g}, {self.alt_m.max:g}]"
        return None

    def contains(self, mission: Mission) -> str | None:
        """Why a mission leaves the fence (first offending item), or None if it stays inside.

        Items at lat = lon = 0 (meaning "here") are not checked for position, LAND not for altitude.
        """
        for i, it in enumerate(mission.items):
            if it.command not in POSITIONAL:
                continue
            here = it.lat_deg == 0.0 and it.lon_deg == 0.0
            alt = it.alt_m if it.command in _HAS_ALTITUDE else None
            why = self.point_outside(None if here else it.lat_deg, None if here else it.lon_deg, alt)
            if why:
                return f"item {i} ({it.name}): {why}"
        return None

    def to_watchdog(self) -> "watchdog.Fence | None":
        """The run-time Fence (None unless all three ranges are given)."""
        if not self.complete:
            return None
        from harness.flying.watchdog import Fence as RunFence

        assert self.lat_deg and self.lon_deg and self.alt_m
        return RunFence(self.lat_deg.as_tuple(), self.lon_deg.as_tuple(), self.alt_m.as_tuple())


@dataclass(frozen=True)
class Step:
    """One item of a hand-written mission. Positions as lat/lon (deg) or north/east (m from home)."""

    command: str
    lat: float | None = None
    lon: float | None = None
    north: float | None = None
    east: float | None = None
    alt: float | None = None
    hold: float | None = None
    time: float | None = None
    speed: float | None = None

    _ALLOWED = {
        "TAKEOFF": {"alt"},
        "WAYPOINT": {"lat", "lon", "north", "east", "alt", "hold"},
        "LOITER_TIME": {"lat", "lon", "north", "east", "alt", "time"},
        "HOVER": {"time"},
        "LAND": {"lat", "lon", "north", "east"},
        "RTL": set(),
        "CHANGE_SPEED": {"speed"},
    }

    def __post_init__(self) -> None:
        cmd = _ALIASES.get(self.command.strip().upper(), self.command.strip().upper())
        if cmd not in STEP_COMMANDS:
            raise FieldError("command", f"unknown command {self.command!r} (known: {', '.join(STEP_COMMANDS)})")
        object.__setattr__(self, "command", cmd)
        allowed = self._ALLOWED[cmd]
        for name in ("lat", "lon", "north", "east", "alt", "hold", "time", "speed"):
            if getattr(self, name) is not None and name not in allowed:
                raise FieldError(name, f"not used by {cmd} (it takes: {', '.join(sorted(allowed)) or 'nothing'})")
        if (self.lat is None) != (self.lon is None):
            raise FieldError("lat" if self.lat is None else "lon", "lat and lon go together")
        if self.lat is not None and (self.north is not None or self.east is not None):
            raise FieldError("north" if self.north is not None else "east",
                             "give either lat/lon or north/east, not both")
        if cmd == "TAKEOFF" and self.alt is None:
            raise FieldError("alt", "TAKEOFF needs an altitude (m above home)")
        if cmd == "WAYPOINT" and not self.has_position:
            raise FieldError("north", "WAYPOINT needs a position (lat/lon or north/east)")
        if cmd == "CHANGE_SPEED" and self.speed is None:
            raise FieldError("speed", "CHANGE_SPEED needs a speed (m/s)")
        # the values themselves (ranges, altitudes, holds, speeds) are checked on the built mission,
        # by mission_problem, the rule every mission that comes in is held to

    @property
    def has_position(self) -> bool:
        """Whether the step gives its own position."""
        return self.lat is not None or self.north is not None or self.east is not None


def hover_item(previous: MissionItem, hold_s: float) -> MissionItem:
    """HOVER as both families fly it the same way: a WAYPOINT at the previous item's position with a hold."""
    return MissionItem(Command.WAYPOINT, previous.lat_deg, previous.lon_deg, previous.alt_m, param1=hold_s)


def build_mission(home: Home, steps: typing.Sequence[Step], name: str = "") -> Mission:
    """Mission items from steps, one item per step: north/east to lat/lon around home, HOVER to
    WAYPOINT + hold, LAND in place.

    TAKEOFF and LAND carry the position the vehicle is at (PX4 needs one; ArduPilot ignores TAKEOFF's,
    and the ArduPilot dialect sends a LAND in place as its "land here", harness/families/dialect.py).
    Only converts: whether the mission can be flown is `mission_problem`'s to say (the Scenario
    checks every named mission when it is loaded).
    """
    lat, lon, alt = home.lat_deg, home.lon_deg, 0.0
    items: list[MissionItem] = []

    def where(s: Step) -> tuple[float, float]:
        """The step's own position, or where the vehicle is."""
        if s.lat is not None:
            return float(s.lat), float(s.lon)  # type: ignore[arg-type]
        if s.north is not None or s.east is not None:
            la, lo, _ = geodetic_from_ned(home, s.north or 0.0, s.east or 0.0, 0.0)
            return la, lo
        return lat, lon

    for s in steps:
        cmd = s.command
        if cmd == "TAKEOFF":
            alt = float(s.alt)  # type: ignore[arg-type]
            items.append(MissionItem(Command.TAKEOFF, lat, lon, alt))
        elif cmd in ("WAYPOINT", "LOITER_TIME"):
            lat, lon = where(s)
            alt = float(s.alt) if s.alt is not None else alt
            hold = (s.hold if cmd == "WAYPOINT" else s.time) or 0.0
            items.append(MissionItem(Command[cmd], lat, lon, alt, param1=float(hold)))
        elif cmd == "HOVER":
            items.append(hover_item(MissionItem(Command.WAYPOINT, lat, lon, alt), float(s.time or 0.0)))
        elif cmd == "LAND":
            lat, lon = where(s)
            items.append(MissionItem(Command.LAND, lat, lon, 0.0))
            alt = 0.0
        elif cmd == "RTL":
            items.append(MissionItem(Command.RETURN_TO_LAUNCH))
            lat, lon, alt = home.lat_deg, home.lon_deg, 0.0
        elif cmd == "CHANGE_SPEED":
            items.append(MissionItem(Command.DO_CHANGE_SPEED, param1=1.0, param2=float(s.speed), param3=-1.0))  # type: ignore[arg-type]
    return Mission(tuple(items), name=name)


# -- the mission rule ----------------------------------------------------------------------------
# One rule for every mission that comes in from outside: a scenario's named missions (checked when
# the scenario loads) and mission files (harness/station/missionfile.py, `cpsdiff fly --mission-file`).
MAX_ITEMS = 700          # the most items the built-in autopilots hold (sitl/mavlink/mission.py MAX_ITEMS)
MAX_HOLD_S = 3600.0      # WAYPOINT hold and LOITER_TIME time, as the search's space.delay_s
MAX_ALT_M = 1000.0       # altitude above home when no fence altitude range (fence.alt_m) limits it
MAX_SPEED_MPS = 30.0     # DO_CHANGE_SPEED: more than either family's copter flies (they clamp lower)
_ITEM_NUMBERS = ("lat_deg", "lon_deg", "alt_m", "param1", "param2", "param3", "param4")
_GROUNDED_BY = (Command.LAND, Command.RETURN_TO_LAUNCH)


@dataclass(frozen=True)
class MissionProblem:
    """Why a mission cannot be flown: the item (0-based; None = the mission as a whole), the
    MissionItem field at fault ("command", "lat_deg", "lon_deg", "alt_m", "param1".."param4", or "")
    and the problem. Each way a mission comes in names the field its own way (YAML step field,
    `.plan` JSON path, `.waypoints` line and column)."""

    index: int | None
    field: str
    problem: str


def command_problem(value: Any) -> str | None:
    """Why `value` is not the number of a command cpsdiff flies (a whole number, one of Command), or None."""
    known = ", ".join(f"{c.name} {c.value}" for c in Command)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"expected a command number, got {shown(value)} (supported: {known})"
    if isinstance(value, float) and not value.is_integer():
        return f"{shown(value)} is not a whole command number (supported: {known})"
    if int(value) not in Command._value2member_map_:
        return f"unsupported command {shown(value)} (supported: {known})"
    return None


def _item_problem(it: MissionItem, max_alt_m: float | None) -> tuple[str, str] | None:
    """(field, problem) for the first value of one item that cannot be flown, or None.

    NaN (JSON null, "unset") is accepted where MAVLink reads it as unset (yaw, radii, the position
    of RTL and DO_CHANGE_SPEED); the values a command flies by must be real numbers.
    """
    if why := command_problem(it.command):
        return "command", why
    cmd = Command(int(it.command))
    for name in _ITEM_NUMBERS:
        v = getattr(it, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return name, f"expected a number, got {shown(v)}"
        if math.isinf(v):
            return name, f"{v} is not a finite number"
    if cmd in POSITIONAL:
        for name, limit, what in (("lat_deg", 90.0, "latitude"), ("lon_deg", 180.0, "longitude")):
            v = getattr(it, name)
            if not -limit <= v <= limit:
                return name, f"{v!r} is not a valid coordinate ({what} -{limit:g} .. {limit:g})"
        alt = it.alt_m
        if math.isnan(alt):
            return "alt_m", "nan is not a valid altitude"
        if cmd in _HAS_ALTITUDE and not alt > 0.0:
            return "alt_m", f"alt {alt:g} m must be above 0 m (altitudes are above home)"
        if cmd in _HAS_ALTITUDE and max_alt_m is not None and alt > max_alt_m:
            return "alt_m", (f"alt {alt:g} m is above {max_alt_m:g} m (altitudes are above home; "
                             "a scenario's fence.alt_m sets another ceiling)")
    if cmd in (Command.WAYPOINT, Command.LOITER_TIME):
        what, hold = ("hold" if cmd == Command.WAYPOINT else "loiter time"), it.param1
        if math.isnan(hold):
            return "param1", f"{what} is not a number (nan)"
        if hold < 0.0:
            return "param1", f"{what} {hold:g} s is negative"
        if hold > MAX_HOLD_S:
            return "param1", f"{what} {hold:g} s is above {MAX_HOLD_S:g} s"
    if cmd == Command.DO_CHANGE_SPEED and not 0.0 < it.param2 <= MAX_SPEED_MPS:
        return "param2", f"speed {it.param2:g} m/s is outside (0, {MAX_SPEED_MPS:g}] m/s"
    return None


def mission_problem(mission: Mission, max_alt_m: float | None = MAX_ALT_M) -> MissionProblem | None:
    """Why `mission` cannot be flown, or None: the one rule for missions that come in from outside.

    1..MAX_ITEMS items; the first is TAKEOFF and the last LAND or RTL (so at least 2), nothing but
    TAKEOFF (or DO_CHANGE_SPEED) on the ground and no TAKEOFF in the air; supported whole command
    numbers; finite values, coordinates in range, altitudes of TAKEOFF / WAYPOINT / LOITER_TIME above
    0 and at most `max_alt_m` (None: a fence checks them, Scenario.fence_contains), holds 0..MAX_HOLD_S,
    speeds in (0, MAX_SPEED_MPS]. The first problem in item order is the one reported.
    """
    items = mission.items
    if not items:
        return MissionProblem(None, "", "empty mission: a mission needs at least TAKEOFF and LAND")
    if len(items) > MAX_ITEMS:
        return MissionProblem(None, "", f"{len(items)} items: at most {MAX_ITEMS} (what the built-in autopilots hold)")
    airborne = False
    for i, it in enumerate(items):
        if bad := _item_problem(it, max_alt_m):
            return MissionProblem(i, *bad)
        cmd = Command(int(it.command))
        if not airborne and cmd != Command.TAKEOFF and (i == 0 or cmd != Command.DO_CHANGE_SPEED):
            start = "a mission" if i == 0 else "a flight"
            return MissionProblem(i, "command", f"{cmd.name} while on the ground: {start} starts with TAKEOFF")
        if airborne and cmd == Command.TAKEOFF:
            return MissionProblem(i, "command", "TAKEOFF while airborne (LAND first)")
        airborne = cmd == Command.TAKEOFF or (airborne and cmd not in _GROUNDED_BY)
    last = Command(int(items[-1].command))
    if airborne:
        return MissionProblem(len(items) - 1, "command", "the mission ends in the air: end it with LAND or RTL")
    if last not in _GROUNDED_BY:
        return MissionProblem(len(items) - 1, "command", f"{last.name} after the last landing: a mission ends with "
                                                         "LAND or RTL")
    return None


def _step_field(steps: typing.Sequence[Step], problem: MissionProblem) -> str:
    """The YAML field (`[i].hold`) of a scenario mission's step a MissionProblem points at (one item per step)."""
    if problem.index is None:
        return ""
    s = steps[problem.index]
    by_position = s.lat is not None
    name = {"lat_deg": "lat" if by_position else "north", "lon_deg": "lon" if by_position else "east",
            "alt_m": "alt", "param1": "time" if s.command in ("LOITER_TIME", "HOVER") else "hold",
            "param2": "speed"}.get(problem.field, "command")
    return f"[{problem.index}].{name}"


# -- the search space ----------------------------------------------------------------------------
# The longest mission a search space may generate (items, takeoffs and landings included). The search
# works on a vector of about five genes per item (harness/campaigns/space.py), which CMA-ES squares and adaptive
# random search compares against every input it has flown; a 100-item mission in a fence of tens
# of metres already flies for many minutes of simulation; and the real autopilots take a few
# hundred items at most (PX4's dataman and ArduCopter's storage on small boards; the built-ins hold
# MAX_ITEMS). 100 is ten times the paper's longest grammar and leaves both well inside those limits;
# a larger grammar is accepted by nothing and would make every evaluation of the search crawl.
MAX_GRAMMAR_LENGTH = 100


def _length_problem(length: int) -> str | None:
    """Why a grammar's mission length (items) is more than a search generates, or None."""
    if length > MAX_GRAMMAR_LENGTH:
        return (f"{length} is above {MAX_GRAMMAR_LENGTH}, the longest mission a search space generates "
                "(the autopilots take a few hundred items at most; see harness/config.py MAX_GRAMMAR_LENGTH)")
    return None


def _paper_positions() -> tuple[tuple[str, ...], ...]:
    return (("TAKEOFF",),) + (("WAYPOINT", "LOITER_TIME"),) * 4 + (("LAND",),)


@dataclass(frozen=True)
class FixedGrammar:
    """Fixed-length missions: position i is one of `positions[i]` (the paper's six-command missions)."""

    kind: Literal["fixed"] = "fixed"
    positions: tuple[tuple[str, ...], ...] = field(default_factory=_paper_positions)

    def __post_init__(self) -> None:
        if len(self.positions) < 2:
            raise FieldError("positions", "needs at least two positions (TAKEOFF ... LAND)")
        if why := _length_problem(len(self.positions)):
            raise FieldError("positions", why)
        norm = []
        for i, choices in enumerate(self.positions):
            if not choices:
                raise FieldError(f"positions[{i}]", "empty: list the commands allowed here")
            up = tuple(_ALIASES.get(c.upper(), c.upper()) for c in choices)
            for c in up:
                if c not in GRAMMAR_COMMANDS:
                    raise FieldError(f"positions[{i}]", f"unknown command {c!r} (known: {', '.join(GRAMMAR_COMMANDS)})")
            if len(set(up)) != len(up):
                raise FieldError(f"positions[{i}]", "a command is listed twice")
            norm.append(up)
        if norm[0] != ("TAKEOFF",):
            raise FieldError("positions[0]", "a mission starts on the ground: the first position must be [TAKEOFF]")
        if not set(norm[-1]) <= {"LAND", "RTL"}:
            raise FieldError(f"positions[{len(norm) - 1}]", "the last position must be LAND or RTL")
        for i, up in enumerate(norm[1:-1], start=1):
            if not set(up) <= set(MIDDLE_COMMANDS):
                raise FieldError(f"positions[{i}]", f"middle positions take {', '.join(MIDDLE_COMMANDS)}")
        object.__setattr__(self, "positions", tuple(norm))

    @property
    def lengths(self) -> tuple[int, int]:
        """Shortest and longest mission (items)."""
        return (len(self.positions), len(self.positions))


def _default_weights() -> dict[str, float]:
    return {"WAYPOINT": 1.0, "LOITER_TIME": 1.0, "HOVER": 1.0}


@dataclass(frozen=True)
class StateMachineGrammar:
    """The paper's Fig. 8: TAKEOFF -> {WAYPOINT, LOITER_TIME, HOVER}* -> LAND, optionally TAKEOFF again.

    A walk: TAKEOFF; then, while airborne, LAND with probability `land_probability` (allowed once
    the mission would reach `min_length`, forced when it would reach `max_length`), otherwise a
    middle command drawn by `weights`; after a LAND, TAKEOFF again with probability
    `retakeoff_probability` if another flight (at least TAKEOFF + LAND) still fits, else end.
    Lengths count every item (takeoffs and landings included).
    """

    kind: Literal["state_machine"] = "state_machine"
    min_length: int = 3
    max_length: int = 8
    weights: dict[str, float] = field(default_factory=_default_weights)
    land_probability: float = 0.2
    retakeoff_probability: float = 0.0

    def __post_init__(self) -> None:
        if self.min_length < 2:
            raise FieldError("min_length", f"must be at least 2 (TAKEOFF, LAND), got {self.min_length}")
        if self.max_length < self.min_length:
            raise FieldError("max_length", f"{self.max_length} is below min_length {self.min_length}")
        if why := _length_problem(self.max_length):
            raise FieldError("max_length", why)
        norm = {}
        for key, w in self.weights.items():
            k = key.upper()
            if k not in MIDDLE_COMMANDS:
                raise FieldError(f"weights.{key}", f"unknown command (known: {', '.join(MIDDLE_COMMANDS)})")
            _positive(w, f"weights.{key}", allow_zero=True)
            norm[k] = float(w)
        if not sum(norm.values()) > 0:
            raise FieldError("weights", "at least one weight must be positive")
        object.__setattr__(self, "weights", norm)
        _fraction(self.land_probability, "land_probability")
        _fraction(self.retakeoff_probability, "retakeoff_probability")

    @property
    def lengths(self) -> tuple[int, int]:
        """Shortest and longest mission (items)."""
        return (self.min_length, self.max_length)


@dataclass(frozen=True)
class WindSpace:
    """Steady wind searched: direction it blows from (deg) and speed (m/s)."""

    direction_deg: Range = field(default_factory=lambda: Range(0.0, 360.0))
    speed_mps: Range = field(default_factory=lambda: Range(0.0, 5.0))

    def __post_init__(self) -> None:
        self.direction_deg.within(0.0, 360.0, "direction_deg")
        self.speed_mps.within(0.0, MAX_WIND_MPS, "speed_mps")      # the limits of --wind (aircraft/cli_args.py)


@dataclass(frozen=True)
class GustSpace:
    """1-cosine gust searched: direction (deg), peak speed (m/s), duration (s), start after takeoff (s)."""

    direction_deg: Range = field(default_factory=lambda: Range(0.0, 360.0))
    speed_mps: Range = field(default_factory=lambda: Range(0.0, 5.0))
    duration_s: Range = field(default_factory=lambda: Range(1.0, 5.0))
    start_s: Range = field(default_factory=lambda: Range(0.0, 60.0))

    def __post_init__(self) -> None:
        self.direction_deg.within(0.0, 360.0, "direction_deg")   # the limits of --gust (aircraft/cli_args.py)
        self.speed_mps.within(0.0, MAX_WIND_MPS, "speed_mps")
        self.duration_s.within(0.0, MAX_GUST_S, "duration_s")
        if not self.duration_s.min > 0.0:
            raise FieldError("duration_s", f"min {self.duration_s.min:g} s: a gust lasts more than 0 s")
        self.start_s.within(0.0, MAX_GUST_START_S, "start_s")


@dataclass(frozen=True)
class Space:
    """The search input space: command grammar, hold/loiter delays, and wind/gust ranges (absent = calm)."""

    grammar: FixedGrammar | StateMachineGrammar = field(default_factory=FixedGrammar)
    delay_s: Range = field(default_factory=lambda: Range(0.0, 5.0))
    wind: WindSpace | None = None
    gust: GustSpace | None = None

    def __post_init__(self) -> None:
        self.delay_s.within(0.0, 3600.0, "delay_s")


@dataclass(frozen=True)
class ARParams:
    """Adaptive random search: k candidates per pick; score = w1 * distance + w2 * turn sharpness."""

    k: int = 30
    w1: float = 0.5
    w2: float = 0.5

    def __post_init__(self) -> None:
        if self.k < 1:
            raise FieldError("k", f"must be at least 1, got {self.k}")
        _positive(self.w1, "w1", allow_zero=True)
        _positive(self.w2, "w2", allow_zero=True)


@dataclass(frozen=True)
class HCRRParams:
    """Hill climbing with random restarts: restarts x (1 start + climb neighbour steps), 10 x (1 + 9) = the paper's 100; neighbour moves each parameter by U(-step, step) of its range."""

    restarts: int = 10
    climb: int = 9
    step: float = 0.05

    def __post_init__(self) -> None:
        for name in ("restarts", "climb"):
            if getattr(self, name) < 1:
                raise FieldError(name, f"must be at least 1, got {getattr(self, name)}")
        if not 0 < self.step <= 1:
            raise FieldError("step", f"must be in (0, 1] (a fraction of each range), got {self.step:g}")


@dataclass(frozen=True)
class ConfirmParams:
    """Re-fly the top_k findings `repeats` times each to check the Diff is not noise."""

    top_k: int = 3
    repeats: int = 3

    def __post_init__(self) -> None:
        if self.top_k < 0:
            raise FieldError("top_k", f"must be 0 or more, got {self.top_k}")
        if self.repeats < 1:
            raise FieldError("repeats", f"must be at least 1, got {self.repeats}")


@dataclass(frozen=True)
class PromoteParams:
    """Promotion (multi-fidelity search, harness/campaigns/promote.py): after the campaign, its top_k findings are
    flown `repeats` times on the pair (a, b), e.g. the real autopilots; off while a and b are empty."""

    a: str = ""
    b: str = ""
    top_k: int = 5
    repeats: int = 3

    def __post_init__(self) -> None:
        from harness.flying.launch import parse_spec  # the launcher owns the SPEC grammar

        if bool(self.a.strip()) != bool(self.b.strip()):
            missing = "b" if self.a.strip() else "a"
            raise FieldError(missing, "missing: promotion needs both a and b (the pair the findings are flown on)")
        for name in ("a", "b"):
            if getattr(self, name).strip():
                try:
                    parse_spec(getattr(self, name), where=name)
                except InputError as exc:
                    raise FieldError(name, str(exc).removeprefix(f"{name}: ")) from None
        if self.top_k < 0:
            raise FieldError("top_k", f"must be 0 or more, got {self.top_k}")
        if self.repeats < 1:
            raise FieldError("repeats", f"must be at least 1, got {self.repeats}")

    @property
    def enabled(self) -> bool:
        """Whether a pair is given and at least one finding is to be promoted."""
        return bool(self.a.strip()) and self.top_k > 0


@dataclass(frozen=True)
class SearchDefaults:
    """Defaults of `cpsdiff search` for this scenario (the command line overrides them)."""

    algorithm: str = "random"
    iterations: int = 100
    seed: int | None = None
    workers: int = 1
    ar: ARParams = field(default_factory=ARParams)
    hcrr: HCRRParams = field(default_factory=HCRRParams)
    confirm: ConfirmParams = field(default_factory=ConfirmParams)
    promote: PromoteParams = field(default_factory=PromoteParams)

    def __post_init__(self) -> None:
        if not self.algorithm.strip():
            raise FieldError("algorithm", "must name a search algorithm (random, hcrr, ar, ...)")
        if self.iterations < 1:
            raise FieldError("iterations", f"must be at least 1, got {self.iterations}")
        if self.workers < 1:
            raise FieldError("workers", f"must be at least 1, got {self.workers}")
        if self.seed is not None and (why := seed_problem(self.seed)):
            raise FieldError("seed", why)


# A scenario's name: a plain word that is safe as a file name, since it names the default store
# results/<name>-<algorithm>.db (harness/campaigns/store.py default_store): no folder, no `..`.
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")


def name_problem(name: str) -> str | None:
    """Why `name` is not a scenario name (empty, or a plain file-name-safe word), or None."""
    if name == "" or _NAME.fullmatch(name):
        return None
    return (f"{_show(name)} is not a plain name: letters, digits, '_', '-' and '.' (not first), at most 64 "
            "characters (it names the default store results/<name>-<algorithm>.db)")


def default_name(source: str) -> str:
    """The name of a scenario whose file gives none: its file's stem, every run of other characters a '-'."""
    if not source or source.startswith("<"):
        return ""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", Path(source).stem).strip(".-")[:64]


@dataclass(frozen=True)
class Scenario:
    """A whole scenario file. Every default lives here and in the section classes above."""

    name: str = ""
    seed: int = 0
    home: Home = PAPER_HOME
    controllers: Controllers = field(default_factory=Controllers)
    energy: EnergyModel = field(default_factory=EnergyModel)
    budgets: Budgets = field(default_factory=Budgets)
    fence: Fence = field(default_factory=Fence)
    missions: dict[str, tuple[Step, ...]] = field(default_factory=dict)
    space: Space | None = None
    search: SearchDefaults = field(default_factory=SearchDefaults)
    source: str = _no_yaml("")  # the file it was read from
    text: str = _no_yaml("")  # the file's text (stored with each campaign)

    def __post_init__(self) -> None:
        if why := name_problem(self.name):
            raise FieldError("name", why)
        if why := seed_problem(self.seed):
            raise FieldError("seed", why)
        for name, steps in self.missions.items():
            problem = mission_problem(build_mission(self.home, steps, name), self.mission_alt_limit)
            if problem is not None:
                raise FieldError(f"missions.{name}{_step_field(steps, problem)}", problem.problem)
        if self.space is not None:
            for name in ("lat_deg", "lon_deg", "alt_m"):
                if getattr(self.fence, name) is None:
                    raise FieldError(f"fence.{name}", "required when a search space is given")
            why = self.fence.point_outside(self.home.lat_deg, self.home.lon_deg, None)
            if why:
                raise FieldError("home", f"the home position is outside the fence: {why}")

    @property
    def mission_alt_limit(self) -> float | None:
        """The ceiling mission_problem holds this scenario's missions to: None when fence.alt_m is given
        (fence_contains checks them against it), else MAX_ALT_M."""
        return None if self.fence.alt_m is not None else MAX_ALT_M

    @property
    def search_seed(self) -> int:
        """The search's seed: search.seed, or the scenario's seed when not given."""
        return self.seed if self.search.seed is None else self.search.seed

    def mission(self, name: str) -> Mission:
        """The named fixed mission as mission items (north/east converted around home)."""
        if name not in self.missions:
            known = ", ".join(self.missions) or "none"
            raise InputError.at(self.source or self.name, "missions", f"no mission named {name!r} (known: {known})")
        return build_mission(self.home, self.missions[name], name)

    def fence_contains(self, mission: Mission) -> str | None:
        """Why `mission` leaves this scenario's fence, or None if it stays inside."""
        return self.fence.contains(mission)

    def sim_time_budget(self, mission: Mission) -> float:
        """Simulation-time budget (s) for flying `mission` here."""
        return self.budgets.sim_time_for(mission, self.home)


# -- YAML decoding -------------------------------------------------------------------------------
class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate mapping keys (YAML silently keeps the last one)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    """A mapping whose keys are plain values, each given once (a ConstructorError with the key's line otherwise)."""
    seen: dict[Any, Any] = {}
    for key_node, _ in node.value:
        if isinstance(key_node, yaml.CollectionNode):      # `? [a, b]` or `{[1, 2]: 3}`: no field is named so
            what = "a list" if isinstance(key_node, yaml.SequenceNode) else "a mapping"
            raise yaml.constructor.ConstructorError(None, None, f"a key must be a name, not {what}",
                                                    key_node.start_mark)
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen[key] = True
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)

MAX_YAML_DEPTH = 64      # nested lists and mappings; a scenario needs about 6
_EVENTS = getattr(yaml, "CSafeLoader", yaml.SafeLoader)     # LibYAML's parser when PyYAML was built with it


class _TooDeep(Exception):
    """The YAML nests deeper than MAX_YAML_DEPTH (found from its events, before anything is built)."""


def _load_yaml(text: str) -> Any:
    """yaml.load with duplicate keys refused and the nesting depth checked first.

    PyYAML builds nested nodes recursively (RecursionError a few hundred levels down) and its
    pure-Python scanner takes seconds over deep flow collections; the event stream is flat, and
    LibYAML's (when PyYAML has it) is fast, so walking it refuses such a file at once.
    """
    depth = 0
    try:
        for event in yaml.parse(text, Loader=_EVENTS):
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise _TooDeep()
            elif isinstance(event, yaml.CollectionEndEvent):
                depth -= 1
    except yaml.YAMLError as exc:
        if "nesting depth" in str(exc):          # LibYAML's own limit (1000 levels)
            raise _TooDeep() from None
        # any other problem: yaml.load below reports it, with its line
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


class _Bad(Exception):
    """A decoding problem at a dotted path."""

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(problem)
        self.path, self.problem = path, problem


class _Shape(_Bad):
    """The value has the wrong shape or type for the field (a union tries its next type)."""


def _join(path: str, name: str) -> str:
    if not name:
        return path
    if not path:
        return name
    return f"{path}{name}" if name.startswith("[") else f"{path}.{name}"


def _show(value: Any) -> str:
    if isinstance(value, str):
        text = repr(value)
    else:
        try:
            text = yaml.safe_dump(value, default_flow_style=True).strip()
        except (RecursionError, ValueError):            # nested too deeply, or a 5000-digit integer
            text = "a value nested too deeply" if isinstance(value, (list, dict)) else shown(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _describe(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is str:
        return "text"
    if tp is bool:
        return "true or false"
    if tp is Range:
        return "[min, max]"
    if origin is Literal:
        return " or ".join(repr(a) for a in typing.get_args(tp))
    if origin in (tuple, list):
        return "a list"
    if origin is dict or dataclasses.is_dataclass(tp) or tp is Home:
        return "a mapping"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in typing.get_args(tp) if a is not type(None))
    return str(tp)


def _number_hint(text: str) -> str:
    """Why text that looks like a number is text to YAML, and how to write it (appended to the error).

    PyYAML (YAML 1.1) reads a float only with a decimal point and, with an exponent, a signed
    one: `1.0e+3` is a number, `1e3`, `1.0e3` and `1e+3` are text.
    """
    try:
        x = float(text)
    except ValueError:
        return ""
    if not math.isfinite(x):
        return " (not a finite number)"
    m = re.fullmatch(r"\s*([-+]?)(\d*)(?:\.(\d*))?[eE]([-+]?)(\d+)\s*", text)
    if m:
        sign, whole, frac, esign, exp = m.groups()
        return f" (YAML reads it as text: write {sign}{whole or '0'}.{frac or '0'}e{esign or '+'}{exp})"
    return " (YAML reads it as text: write the number without quotes)"


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = _number_hint(value) if isinstance(value, str) else ""
        raise _Shape(path, f"expected a number, got {_show(value)}{hint}")
    try:
        x = float(value)
    except OverflowError:
        raise _Bad(path, f"{shown(value)} is too large for a number") from None
    if not math.isfinite(x):
        raise _Bad(path, f"must be finite, got {value}")
    return x


def _decode(tp: Any, value: Any, path: str) -> Any:
    """Turn YAML data into a value of type `tp`, raising _Bad at the offending dotted path."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        choices = [a for a in args if a is not type(None)]
        kinds = {_kind_of(a): a for a in choices if _kind_of(a)}
        if kinds and len(kinds) == len(choices):  # tagged union of dataclasses: dispatch on `kind`
            if isinstance(value, str):
                value = {"kind": value}
            if not isinstance(value, dict):
                raise _Shape(path, f"expected a mapping with a kind ({' or '.join(map(repr, kinds))}), got {_show(value)}")
            kind = value.get("kind")
            if kind not in kinds:
                raise _Shape(_join(path, "kind"), f"expected {' or '.join(map(repr, kinds))}, got {_show(kind)}")
            return _decode(kinds[kind], value, path)
        for a in choices:
            try:
                return _decode(a, value, path)
            except _Shape as bad:
                if bad.path != path:  # it matched this type's shape; the problem is deeper
                    raise
        raise _Shape(path, f"expected {_describe(tp)}, got {_show(value)}")
    if tp is Any:
        return value
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise _Shape(path, f"expected {_describe(tp)}, got {_show(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise _Shape(path, f"expected true or false, got {_show(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Shape(path, f"expected an integer, got {_show(value)}")
        return value
    if tp is float:
        return _number(value, path)
    if tp is str:
        if not isinstance(value, str):
            raise _Shape(path, f"expected text, got {_show(value)}")
        return value
    if tp is Range:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            lo = hi = _number(value, path)
        elif isinstance(value, list) and len(value) == 2:
            lo, hi = _number(value[0], path), _number(value[1], path)
        else:
            raise _Shape(path, f"expected [min, max], got {_show(value)}")
        return _construct(Range, {"min": lo, "max": hi}, path)
    if tp is Home:
        return _decode_home(value, path)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise _Shape(path, f"expected a list, got {_show(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_decode(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise _Shape(path, f"expected {len(args)} values, got {len(value)}")
        return tuple(_decode(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        key_tp, val_tp = typing.get_args(tp)
        if not isinstance(value, dict):
            raise _Shape(path, f"expected a mapping, got {_show(value)}")
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise _Bad(path, f"keys must be names, got {_show(k)}")
            out[k] = _decode(val_tp, v, _join(path, k))
        return out
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _Shape(path, f"expected a mapping, got {_show(value)}")
        hints = typing.get_type_hints(tp)
        fields = {f.name: f for f in dataclasses.fields(tp) if f.metadata.get("yaml", True) and not f.name.startswith("_")}
        kwargs = {}
        for k, v in value.items():
            if k not in fields:
                raise _Bad(_join(path, str(k)), f"unknown key (known: {', '.join(fields)})")
            kwargs[k] = _decode(hints[k], v, _join(path, k))
        for name, f in fields.items():
            if name not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise _Bad(_join(path, name), "missing (required)")
        return _construct(tp, kwargs, path)
    raise TypeError(f"config decoder: unsupported type {tp!r} at {path}")


def _kind_of(tp: Any) -> str | None:
    """The `kind` tag of a tagged dataclass, or None."""
    if not dataclasses.is_dataclass(tp):
        return None
    hint = typing.get_type_hints(tp).get("kind")
    if typing.get_origin(hint) is Literal:
        return typing.get_args(hint)[0]
    return None


def _construct(tp: Any, kwargs: dict[str, Any], path: str) -> Any:
    """Build a dataclass, turning its validation errors into _Bad at the right dotted path."""
    try:
        return tp(**kwargs)
    except FieldError as exc:
        raise _Bad(_join(path, exc.field), exc.problem) from None
    except ValueError as exc:  # e.g. EnergyModel: "field: problem"
        head, _, rest = str(exc).partition(": ")
        names = {f.name for f in dataclasses.fields(tp)}
        if rest and head.split("/")[0] in names:
            raise _Bad(_join(path, head.split("/")[0]), rest) from None
        raise _Bad(path, str(exc)) from None


def _decode_home(value: Any, path: str) -> Home:
    if not isinstance(value, dict):
        raise _Shape(path, f"expected a mapping with lat, lon, alt, got {_show(value)}")
    for k in value:
        if k not in ("lat", "lon", "alt"):
            raise _Bad(_join(path, str(k)), "unknown key (known: lat, lon, alt)")
    for k in ("lat", "lon", "alt"):
        if k not in value:
            raise _Bad(_join(path, k), "missing (required: home needs lat, lon and alt)")
    lat, lon, alt = (_number(value[k], _join(path, k)) for k in ("lat", "lon", "alt"))
    bad = home_problem(lat, lon, alt)
    if bad:
        raise _Bad(_join(path, bad[0]), bad[1])
    return Home(lat, lon, alt)


def scenario_from_dict(data: Any, source: str = "<scenario>", text: str = "") -> Scenario:
    """Build and validate a Scenario from parsed YAML; InputError("SOURCE: dotted.field: problem")."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InputError.at(source, "", "a scenario file must be a mapping of sections")
    data = dict(data)
    data.setdefault("name", default_name(source))
    try:
        sc = _decode(Scenario, data, "")
    except _Bad as bad:
        raise InputError.at(source, bad.path, bad.problem) from None
    except RecursionError:
        raise InputError.at(source, "", "nested too deeply to be a scenario") from None
    return dataclasses.replace(sc, source=source, text=text)


def decode_as(tp: Any, data: Any, source: str) -> Any:
    """Parsed YAML `data` as the dataclass `tp`, decoded and validated as a scenario is (unknown keys, types,
    ranges): InputError("SOURCE: dotted.field: problem"). For other files of cpsdiff (a suite)."""
    try:
        return _decode(tp, data, "")
    except _Bad as bad:
        raise InputError.at(source, bad.path, bad.problem) from None
    except RecursionError:
        raise InputError.at(source, "", "nested too deeply") from None


def load_yaml_text(text: str, source: str = "<yaml>") -> Any:
    """YAML text parsed as a scenario's is (duplicate keys refused, nesting depth limited): InputError naming
    `source` and the line."""
    try:
        return _load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputError.at(source, "yaml", str(problem), line=mark.line + 1 if mark else None) from None
    except (_TooDeep, RecursionError):
        raise InputError.at(source, "yaml", f"nested too deeply (more than {MAX_YAML_DEPTH} levels of lists "
                                            "or mappings)") from None
    except ValueError as exc:                           # PyYAML's int(): more than 4300 digits
        raise InputError.at(source, "yaml", parse_failure(exc)) from None


def load_scenario_text(text: str, source: str = "<scenario>") -> Scenario:
    """Parse scenario YAML text (`source` names it in errors)."""
    return scenario_from_dict(load_yaml_text(text, source), source, text)


def load_scenario(path: str | PathLike[str], controllers: dict[str, str] | None = None) -> Scenario:
    """Read and validate a scenario YAML file.

    `controllers` ({"a": SPEC, "b": SPEC}, either may be missing) replaces the file's controllers
    before validation, and the scenario's text (stored with a campaign, so that --resume and
    confirmation fly the same programs) says so: `cpsdiff search --a/--b`.
    """
    path = Path(path)
    text = read_input_text(path)          # a regular file of a sane size (a FIFO or /dev/zero is refused)
    text = _controllers_from(text, path)
    if controllers:
        text = with_controllers(text, controllers, str(path))
    return load_scenario_text(text, str(path))


def _controllers_from(text: str, path: Path) -> str:
    """The text with the relative paths of its SPECs (`controllers.a/b`, `search.promote.a/b`: a binary, a
    params=FILE) read against the scenario file's folder, as every path inside a file is; the text itself
    when it names none.

    So `scenarios/paper-real.yaml` names the shared builds as `../../shared/autopilots/...` and means the
    same binaries from whatever folder cpsdiff runs in; the stored campaign holds them absolute.
    """
    data = _mapping(text)
    if data is None:
        return text
    folder = os.path.dirname(os.path.abspath(path))
    search = data.get("search")
    sections = [data.get("controllers"), search.get("promote") if isinstance(search, dict) else None]
    changed = False
    for section in sections:
        if not isinstance(section, dict):
            continue
        for side in ("a", "b"):
            spec = section.get(side)
            if isinstance(spec, str) and (resolved := absolute_spec(spec, folder)) != spec:
                section[side] = resolved
                changed = True
    return _dumped(data, str(path), "with its SPECs' paths read against its folder") if changed else text


def same_scenario(stored: str, scenario: Scenario) -> bool:
    """Whether a stored scenario text (a campaign's, a study's) is `scenario`: the same sections and values
    and the same programs, whatever the comments, the layout, or how a SPEC names its binary (a build
    folder or its binary; given in the file or on the command line, as `make ar REAL=1` does)."""
    if stored == scenario.text:
        return True
    try:
        old = load_scenario_text(stored, "<stored>")
    except InputError:
        return False
    return _canonical(old) == _canonical(scenario)


def _canonical(sc: Scenario) -> tuple:
    """The scenario without its source, text and controllers, and the controllers as their parsed SPECs."""
    from harness.flying.launch import parse_spec

    def spec(text: str) -> tuple:
        p = parse_spec(text)
        return p.kind, p.target, p.params, p.options
    return (dataclasses.replace(sc, source="", text="", controllers=Controllers()),
            spec(sc.controllers.a), spec(sc.controllers.b))


def absolute_spec(text: str, folder: str | None = None) -> str:
    """A SPEC whose target path and params=FILE are absolute, relative ones read against `folder` (default:
    the current folder): a stored campaign must not depend on the folder it ran in."""
    from urllib.parse import parse_qsl, urlencode

    body, sep, query = text.partition("?")
    kind, colon, target = body.partition(":")
    if not colon or kind == "builtin" or not target:
        return text
    from harness.families import by_kind
    try:
        is_path = by_kind(kind).path_target
    except KeyError:                   # an unknown kind: parse_spec reports it
        is_path = True
    base = folder or os.getcwd()

    def inside(p: str) -> str:
        p = os.path.expanduser(p)
        return p if os.path.isabs(p) else os.path.normpath(os.path.join(base, p))
    if is_path:
        target = inside(target)
    pairs = parse_qsl(query, keep_blank_values=True)
    fixed = [(k, inside(v) if k in ("params", "defaults", "pdef") and v else v) for k, v in pairs]
    if fixed != pairs:
        query = urlencode(fixed, safe="/:,")
    return f"{kind}{colon}{target}{sep}{query}"


def _mapping(text: str) -> dict | None:
    """The YAML text's top-level mapping, None if it does not parse to one (load_scenario_text reports why)."""
    try:
        data = _load_yaml(text)
    except (yaml.YAMLError, _TooDeep, RecursionError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def with_controllers(text: str, controllers: dict[str, str], source: str = "<scenario>") -> str:
    """Scenario YAML text whose `controllers` section is replaced by the given SPECs (absolute paths); its
    first line says so."""
    data = _mapping(text)
    if data is None:
        return text
    section = data.get("controllers")
    section = dict(section) if isinstance(section, dict) else {}
    for side in ("a", "b"):
        if controllers.get(side):
            section[side] = absolute_spec(controllers[side])
    data["controllers"] = section
    return _dumped(data, source, "with controllers given on the command line")


def _dumped(data: dict, source: str, how: str) -> str:
    """Scenario data as YAML text whose first line says `how` it came to differ from the file `source`."""
    return f"# {Path(source).name} {how}\n" + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)


def field_paths(tp: Any = Scenario, prefix: str = "") -> list[str]:
    """Every dotted YAML field of the scenario tree (`missions.<name>[].alt` style), for the docs' test."""
    out: list[str] = []

    def add(p: str) -> None:
        if p not in out:
            out.append(p)

    def walk(t: Any, p: str) -> None:
        origin = typing.get_origin(t)
        if origin in (typing.Union, types.UnionType):
            for a in typing.get_args(t):
                walk(a, p)
        elif origin is dict:
            walk(typing.get_args(t)[1], f"{p}.<name>")
        elif origin is tuple and typing.get_args(t)[-1] is Ellipsis:
            walk(typing.get_args(t)[0], f"{p}[]")
        elif t is Home:
            for k in ("lat", "lon", "alt"):
                add(_join(p, k))
        elif dataclasses.is_dataclass(t) and t is not Range:
            hints = typing.get_type_hints(t)
            for f in dataclasses.fields(t):
                if f.metadata.get("yaml", True) and not f.name.startswith("_"):
                    add(_join(p, f.name))
                    walk(hints[f.name], _join(p, f.name))

    walk(tp, prefix)
    return out
