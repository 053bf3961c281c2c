"""The messages the PX4-like's modules pass on that no one module owns (PX4's uORB topics, cut down).

Follows msg/PositionSetpointTriplet.msg at PX4 02e73e3b: the navigator's previous, current and next
setpoint, the cruise speed, the current item's yaw; and which flight task runs (the flight mode
manager's choice by navigation state).
"""
from __future__ import annotations

from dataclasses import dataclass

Point = tuple[float, float, float]

# the flight task that runs: idle (on the ground), position (AUTO), takeoff, land, manual (MANUAL), altitude (ALTCTL)
TASKS = ("idle", "position", "takeoff", "land", "manual", "altitude")


@dataclass
class Triplet:
    """position_setpoint_triplet with the flight task it asks for (NED metres from home)."""

    task: str = "idle"
    target: Point = (0.0, 0.0, 0.0)      # current
    prev: Point = (0.0, 0.0, 0.0)        # previous
    next: Point | None = None            # next, only for a waypoint flown through
    yaw: float | None = None             # the current item's yaw (param4), None: MPC_YAW_MODE
    cruise: float = 5.0                  # horizontal speed (MPC_XY_CRUISE, DO_CHANGE_SPEED)
