"""The data model shared by the harness: missions, environment, inputs, run results, evaluations."""
from __future__ import annotations

import enum
from dataclasses import dataclass, field, asdict
from typing import Any

from aircraft.geo import Home
from aircraft.wind import Gust, Wind

__all__ = ["Home", "Gust", "Wind", "Command", "MissionItem", "Mission", "Input", "Status",
           "RunResult", "Evaluation", "energy_diff", "pair_status"]


class Command(enum.IntEnum):
    """MAVLink MAV_CMD numbers of the mission items cpsdiff generates and flies."""

    WAYPOINT = 16
    LOITER_TIME = 19
    RETURN_TO_LAUNCH = 20
    LAND = 21
    TAKEOFF = 22
    DO_CHANGE_SPEED = 178


@dataclass(frozen=True)
class MissionItem:
    """One mission item in MAV_FRAME_GLOBAL_RELATIVE_ALT: command, position and its params.

    For WAYPOINT param1 is the hold time (s); for LOITER_TIME param1 is the loiter time (s).
    `alt_m` is metres above home. `lat_deg`/`lon_deg` may be 0 for items that ignore them
    (e.g. TAKEOFF and LAND at the current position).
    """

    command: int
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0

    @property
    def name(self) -> str:
        try:
            return Command(self.command).name
        except ValueError:
            return f"CMD_{self.command}"

    @property
    def hold_s(self) -> float:
        """Hold (WAYPOINT) or loiter (LOITER_TIME) time in seconds; 0 for other items."""
        if self.command in (Command.WAYPOINT, Command.LOITER_TIME):
            return self.param1
        return 0.0


@dataclass(frozen=True)
class Mission:
    """An ordered list of mission items, as the ground station uploads them (no home item)."""

    items: tuple[MissionItem, ...]
    name: str = ""

    def __len__(self) -> int:
        return len(self.items)


@dataclass(frozen=True)
class Input:
    """What a paired run flies: a mission plus its environment (wind and gusts)."""

    mission: Mission
    wind: Wind = field(default_factory=Wind)


class Status(str, enum.Enum):
    """How a run ended. Only OK runs have a comparable energy figure."""

    OK = "ok"
    TIMEOUT = "timeout"
    STUCK = "stuck"
    CRASHED = "crashed"
    ABORTED = "aborted"        # disarmed on the ground before the mission's last item (the autopilot gave up)
    REJECTED = "rejected"
    DIED = "died"
    ERROR = "error"


@dataclass
class RunResult:
    """One vehicle's flight of one input: status, energy and flight figures, where its logs are."""

    status: Status
    reason: str = ""
    consumed_mah: float = 0.0
    pack_pct: float = 0.0
    flight_time_s: float = 0.0          # motor-on time in the flight window: a motor above pwm_min
    distance_m: float = 0.0
    mean_current_a: float = 0.0         # consumed charge / flight_time_s
    peak_current_a: float = 0.0
    per_item_mah: list[float] = field(default_factory=list)
    sample_gaps: int = 0
    samples: int = 0
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    log_dir: str = ""
    controller: str = ""
    # the mission as this autopilot holds and flies it (read back after the upload, item dicts as in
    # harness/codec.py): ArduCopter keeps whole centimetres and whole seconds of what was sent
    held_items: list[dict[str, Any]] = field(default_factory=list)
    armed_sim_s: float | None = None      # the vehicle clock at the armed HEARTBEAT that opened the flight
    native_logs: list[str] = field(default_factory=list)   # the autopilot's own logs (ULog, .BIN), in log_dir

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["status"] = self.status.value
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunResult":
        d = dict(d)
        d["status"] = Status(d["status"])
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in d.items() if k in known})


def energy_diff(a_mah: float, b_mah: float) -> float:
    """The paper's Diff: |A - B| / min(A, B); infinite if either is not positive."""
    low = min(a_mah, b_mah)
    if low <= 0.0:
        return float("inf")
    return abs(a_mah - b_mah) / low


@dataclass
class Evaluation:
    """One paired run: the input, both results and the Diff (None unless both runs are OK)."""

    input: Input
    a: RunResult
    b: RunResult
    seed: int = 0
    wall_s: float = 0.0

    @property
    def diff(self) -> float | None:
        if self.a.status is Status.OK and self.b.status is Status.OK:
            return energy_diff(self.a.consumed_mah, self.b.consumed_mah)
        return None


def pair_status(ev: Evaluation) -> str:
    """One word for a paired run: ok when both runs are ok, else the first failing side's status."""
    if ev.a.status is Status.OK and ev.b.status is Status.OK:
        return "ok"
    return ev.a.status.value if ev.a.status is not Status.OK else ev.b.status.value
