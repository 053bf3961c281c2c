"""A mission's shape in a few numbers: path length, climbs, descents, holds, turn sharpness, the altitude before LAND.

The features AR's strategies and the issue's analysis talk about, computed from the mission as
generated (the path of harness/campaigns/space.py path_points, from the ground at home):

* `path_m`: horizontal length of the path (north/east legs), metres;
* `climb_m`, `descent_m`: the sums of the path's rises and falls (the TAKEOFF climb and every LAND's
  descent included), metres;
* `hold_s`: the sum of the WAYPOINT holds and LOITER_TIME times (param1), seconds;
* `loiters`, `waypoints`: how many LOITER_TIME and WAYPOINT items;
* `sharpness`: the mean turning angle at the path's vertices / 180 deg (space.sharpness);
* `land_alt_m`: the altitude the vehicle lands from (the one before the first LAND), metres;
* `max_alt_m`, `mean_alt_m`: of the path's airborne points, metres above home.

Used by the tidy evaluations table (harness/analysis/frames.py). The `surrogate` search computes its
per-leg features from gene vectors in batches (harness/campaigns/search/legs.py), not from these.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from aircraft.geo import Home
from harness.campaigns.space import path_points, sharpness
from harness.model import Command, Mission


@dataclass(frozen=True)
class MissionFeatures:
    """The shape of one mission (module docstring)."""

    path_m: float
    climb_m: float
    descent_m: float
    hold_s: float
    loiters: int
    waypoints: int
    sharpness: float
    land_alt_m: float
    max_alt_m: float
    mean_alt_m: float

    def as_dict(self) -> dict[str, float]:
        """The features by name (the order of NAMES)."""
        return asdict(self)


NAMES: tuple[str, ...] = tuple(f.name for f in fields(MissionFeatures))


def mission_features(mission: Mission, home: Home) -> MissionFeatures:
    """The features of a mission flown from `home` (module docstring)."""
    pts = path_points(mission, home)
    legs = np.diff(pts, axis=0) if len(pts) > 1 else np.zeros((0, 3))
    horizontal = float(np.sum(np.hypot(legs[:, 0], legs[:, 1]))) if len(legs) else 0.0
    dz = legs[:, 2] if len(legs) else np.zeros(0)
    items = mission.items
    hold = float(sum(it.param1 for it in items if it.command in (Command.WAYPOINT, Command.LOITER_TIME)))
    land_alt = 0.0
    alt = 0.0
    for it in items:
        if it.command == Command.LAND:
            land_alt = alt
            break
        if it.command in (Command.TAKEOFF, Command.WAYPOINT, Command.LOITER_TIME):
            alt = it.alt_m
    up = pts[pts[:, 2] > 0.0, 2] if len(pts) else np.zeros(0)
    return MissionFeatures(
        path_m=horizontal, climb_m=float(np.sum(dz[dz > 0])), descent_m=float(-np.sum(dz[dz < 0])), hold_s=hold,
        loiters=sum(1 for it in items if it.command == Command.LOITER_TIME),
        waypoints=sum(1 for it in items if it.command == Command.WAYPOINT), sharpness=sharpness(pts),
        land_alt_m=float(land_alt), max_alt_m=float(up.max()) if len(up) else 0.0,
        mean_alt_m=float(up.mean()) if len(up) else 0.0)
