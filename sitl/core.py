"""The contract between a built-in autopilot's flight stack and its MAVLink/process shell.

cpsdiff's own (no upstream counterpart); the MAV_CMD numbers and the MAV_LANDED_STATE and
MISSION_STATE values are MAVLink's (message_definitions/v1.0/common.xml).

The shell (sitl/mavlink/, sitl/process.py) owns sockets, the lockstep clock, physics and
sensors, and the MAVLink encodings of each family. A flight stack (one package per family:
sitl/arducopter/, sitl/px4/) owns modes, arming rules, mission execution, navigation and control.
They meet here.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol, Sequence


# the MAV_CMD numbers of the mission items a built-in flies (the MAVLink common dialect)
CMD_WAYPOINT = 16
CMD_LOITER_TIME = 19
CMD_RTL = 20
CMD_LAND = 21
CMD_TAKEOFF = 22
CMD_CHANGE_SPEED = 178
NAV_CMDS = (CMD_WAYPOINT, CMD_LOITER_TIME, CMD_RTL, CMD_LAND, CMD_TAKEOFF)   # the rest are DO commands


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE values, as reported in EXTENDED_SYS_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MissionState(enum.IntEnum):
    """MISSION_STATE values of MISSION_CURRENT.mission_state."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


@dataclass
class Estimate:
    """The vehicle state as the autopilot's estimator sees it (NED, body FRD, SI units).

    pos_ned is metres from home; quat is [w, x, y, z] rotating body FRD into NED.
    """

    time_s: float = 0.0
    pos_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_body: tuple[float, float, float] = (0.0, 0.0, -9.80665)


@dataclass(frozen=True)
class NavItem:
    """One mission item as the flight stack executes it, already in local metres.

    seq is the item's number in the family's own numbering (ArduPilot: 1.. with 0 = home;
    PX4: 0..). north/east are metres from home; up_m is metres above home. has_position is
    False when lat = lon = 0 (the item applies at the current horizontal position).
    """

    seq: int
    command: int
    north_m: float = 0.0
    east_m: float = 0.0
    up_m: float = 0.0
    has_position: bool = True
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0


@dataclass
class StackEvents:
    """What happened since the shell last looked: drained by the shell every step."""

    reached: list[int] = field(default_factory=list)      # MISSION_ITEM_REACHED seqs
    texts: list[tuple[int, str]] = field(default_factory=list)  # (MAV_SEVERITY, text)

    def clear(self) -> None:
        self.reached.clear()
        self.texts.clear()


@dataclass(frozen=True)
class Renamed:
    """A parameter another version of the family spells differently: `name` = `factor` x `value`."""

    name: str          # the spelling this built-in keeps (and lists)
    factor: float      # multiplies a value given in the other spelling's unit


def param_spelling(stack: "FlightStack", name: str) -> tuple[str, float] | None:
    """(kept name, factor) for a parameter `name` of `stack`, in its own or a renamed spelling, or None."""
    if name in stack.params:
        return name, 1.0
    r = getattr(stack, "renamed", {}).get(name)
    return (r.name, r.factor) if r is not None else None


class FlightStack(Protocol):
    """A built-in autopilot's brain. All times are simulation seconds; motors are 0..1.

    Motor order is quad-X canonical (ArduCopter M1..M4 = PX4 outputs 0..3):
    0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW.
    """

    family: str                      # "arducopter" or "px4"
    params: dict[str, float]         # MAVLink parameters, name -> value (defaults cited in sitl/README.md)
    events: StackEvents

    # --- state the shell reports over MAVLink ---
    @property
    def armed(self) -> bool: ...
    @property
    def mode(self) -> str: ...       # family mode name, e.g. "GUIDED", "AUTO" / "AUTO.MISSION"
    @property
    def landed_state(self) -> LandedState: ...
    @property
    def mission_seq(self) -> int: ...        # current item (family numbering)
    @property
    def mission_state(self) -> MissionState: ...
    @property
    def active(self) -> bool: ...    # True while the vehicle needs physics to run (flying, taking off, mission running)

    # --- commands; each returns (accepted, reason-if-not) ---
    def set_param(self, name: str, value: float) -> bool: ...
    def set_mode(self, mode: str) -> tuple[bool, str]: ...
    def arm(self, force: bool = False) -> tuple[bool, str]: ...
    def disarm(self, force: bool = False) -> tuple[bool, str]: ...
    def set_mission(self, items: Sequence[NavItem]) -> None: ...
    def set_current(self, seq: int) -> bool: ...
    def start_mission(self, first: int = 0) -> tuple[bool, str]: ...
    def takeoff(self, alt_m: float) -> tuple[bool, str]: ...
    def land(self) -> tuple[bool, str]: ...
    def rtl(self) -> tuple[bool, str]: ...

    # --- the control loop, called once per physics step ---
    def update(self, est: Estimate, dt: float) -> tuple[float, float, float, float]: ...
