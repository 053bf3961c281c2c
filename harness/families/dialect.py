"""What differs between autopilot families from a ground station's side: modes, arming, mission numbering, storage.

One small object per family, held by the family's module (harness/families/) and chosen from
HEARTBEAT.autopilot by harness.families.dialect_for; nothing here belongs to any one family.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from harness.model import Command, MissionItem

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12


@dataclass(frozen=True)
class Dialect:
    """One autopilot family as the ground station drives it."""

    name: str
    autopilot: int
    home_is_item0: bool
    arm_mode: str | None                 # mode to be in before arming (None: stay in whatever mode)
    mission_modes: tuple[str, ...]       # modes that mean "flying the mission"
    modes: dict[str, tuple[int, int]] = field(default_factory=dict)   # name -> (DO_SET_MODE p2, p3)
    storage: str = "float32"             # how items are held: "float32" (PX4) or "ardupilot" (cm, whole s)
    prearm_health_only: bool = False     # PX4 sets SYS_STATUS' pre-arm health bit without its present bit
    param_bytewise: bool = False         # PX4 puts an integer parameter's bits in PARAM_VALUE's float (ArduPilot casts)
    mode_layout: str = "custom"          # HEARTBEAT custom_mode: "custom" (the mode number) or "px4" (main, sub bytes)
    land_here_as_zero: bool = False      # ArduPilot: LAND at lat = lon = 0 lands where it is (one with a position flies there first)

    def held(self, item: MissionItem) -> MissionItem:
        """The item as this family stores (and flies) it: what a read-back returns and what is flown.

        Checked against the real builds (../shared/autopilots): ArduCopter keeps the altitude as
        integer centimetres, truncated from float32(z) * 100 in float32 (read back as cm * 0.01f), and the hold / loiter time
        (param1 of WAYPOINT, LOITER_TIME) as whole seconds in a uint16, truncated from the wire's
        float32; PX4 keeps float32.
        Only the fields that change the flight are modelled (command, position, altitude, hold).
        """
        lat = round(item.lat_deg * 1e7) / 1e7
        lon = round(item.lon_deg * 1e7) / 1e7
        alt32 = np.float32(item.alt_m)
        p1 = item.param1
        if self.storage == "ardupilot":
            cm = np.float32(alt32 * np.float32(100.0))
            # read back as cm * 0.01f (float32), as ArduCopter reports it
            alt = float(np.float32(np.float32(math.trunc(float(cm))) * np.float32(0.01))) if math.isfinite(cm) else item.alt_m
            if item.command in (Command.WAYPOINT, Command.LOITER_TIME) and math.isfinite(p1):
                # the wire's float32 first: a hold of 4.99999999 s is sent as 5.0f and kept as 5
                p1 = float(min(65535, max(0, math.trunc(float(np.float32(p1))))))
        else:
            alt = float(alt32)
            p1 = float(np.float32(p1))
        return replace(item, lat_deg=lat, lon_deg=lon, alt_m=alt, param1=p1)

    def held_mission(self, items: Sequence[MissionItem]) -> tuple[MissionItem, ...]:
        """The mission as this family holds it (`held` per item), a LAND "here" (0, 0) given the
        position it lands at: the one of the item before it, as a read-back decodes it."""
        out: list[MissionItem] = []
        for it in items:
            h = self.held(it)
            lat, lon = self.read_position(out, h.command, h.lat_deg, h.lon_deg)
            out.append(replace(h, lat_deg=lat, lon_deg=lon))
        return tuple(out)

    def wire_position(self, items: Sequence[MissionItem], index: int) -> tuple[int, int]:
        """Latitude and longitude (degE7) item `index` is sent with.

        ArduPilot's LAND with a position first flies to it at the current altitude and descends once
        it counts as reached, which takes 0.5-2.5 s that vary run to run even when the position is
        where the vehicle already is (real ArduCopter, smoke.yaml: 300.6-312.7 mAh); a LAND at the
        position of the item before it is therefore sent as ArduPilot's own "land here", (0, 0).
        """
        it = items[index]
        lat, lon = int(round(it.lat_deg * 1e7)), int(round(it.lon_deg * 1e7))
        if self.land_here_as_zero and it.command == Command.LAND and (lat, lon) != (0, 0):
            before = _position_before(items, index)
            if before is not None and (int(round(before[0] * 1e7)), int(round(before[1] * 1e7))) == (lat, lon):
                return 0, 0
        return lat, lon

    def read_position(self, decoded: Sequence[MissionItem], command: int, lat: float, lon: float) -> tuple[float, float]:
        """Position of a read-back item (after the items `decoded` before it): a LAND "here" at
        ArduPilot is given the position of the item before it, as `held_mission` does."""
        if self.land_here_as_zero and command == Command.LAND and lat == 0.0 and lon == 0.0:
            here = _position_before(decoded, len(decoded))
            if here is not None:
                return here
        return lat, lon

    def mode_name(self, custom_mode: int) -> str:
        """Name of a HEARTBEAT custom_mode in this family ('?N' if unknown)."""
        if self.mode_layout == "px4":
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            for name, (m, s) in self.modes.items():
                if m == main and (s == sub or m != 4):
                    return name
            return f"?{main}.{sub}"
        for name, (m, _) in self.modes.items():
            if m == custom_mode:
                return name
        return f"?{custom_mode}"

    def set_mode_params(self, name: str) -> tuple[float, float, float]:
        """DO_SET_MODE (p1, p2, p3) for a mode name: custom-mode flag, main/custom mode, sub mode."""
        main, sub = self.modes[name]
        return 1.0, float(main), float(sub)

    def seq_of_index(self, index: int) -> int:
        """Wire seq of the index-th mission item (ArduPilot shifts by one for home)."""
        return index + 1 if self.home_is_item0 else index

    def index_of_seq(self, seq: int) -> int:
        """Mission item index of a wire seq (-1 for ArduPilot's home item)."""
        return seq - 1 if self.home_is_item0 else seq


_POSITIONED = (Command.TAKEOFF, Command.WAYPOINT, Command.LOITER_TIME, Command.LAND)


def _position_before(items: Sequence[MissionItem], index: int) -> tuple[float, float] | None:
    """Latitude and longitude of the last item before `index` that has a position (None if none):
    where the vehicle is when item `index` begins."""
    for it in reversed(items[:index]):
        if it.command == Command.RETURN_TO_LAUNCH:
            return None                  # where RTL ends is not an item's position
        if it.command in _POSITIONED and (it.lat_deg != 0.0 or it.lon_deg != 0.0):
            return it.lat_deg, it.lon_deg
    return None
