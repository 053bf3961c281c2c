"""Mission files other tools write: QGC WPL 110 `.waypoints` (Mission Planner, MAVProxy, QGC) and QGC `.plan`.

Both hold MAVLink mission items. cpsdiff missions are in MAV_FRAME_GLOBAL_RELATIVE_ALT (altitude
above home); items stored with an AMSL altitude (frames 0 and 5) are converted with the file's
home altitude. Terrain-relative frames are refused: cpsdiff has no terrain model.
The `.waypoints` line 0 and the `.plan` `plannedHomePosition` are the home position; a home of
all zeros means "unknown" and loads as None (it is also how a missing home is written).

A loaded mission is held to the rule every mission that comes in is held to
(harness.config.mission_problem: TAKEOFF first, LAND or RTL last, 2..700 items, finite values,
holds, speeds and altitudes in range); an error names the file, the line (`.waypoints`) and the
field, e.g. `my.plan: mission.items[3].params[0]: hold -2 s is negative`.
"""
from __future__ import annotations

import json
import math
from os import PathLike
from pathlib import Path
from typing import Any, Callable

from aircraft.cli_args import home_problem, shown
from harness.config import MAX_ALT_M, POSITIONAL, MissionProblem, command_problem, mission_problem
from harness.errors import InputError, parse_failure, read_input_text
from harness.model import Command, Home, Mission, MissionItem

WPL_HEADER = "QGC WPL 110"

FRAME_GLOBAL = 0  # altitude AMSL
FRAME_MISSION = 2  # no position (DO_ commands)
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
_AMSL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_INT}
_RELATIVE_FRAMES = {FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
_TERRAIN_FRAMES = {10, 11}

FIRMWARE_TYPES = {"ardupilot": 3, "px4": 12}  # MAV_AUTOPILOT
VEHICLE_TYPE_QUADROTOR = 2  # MAV_TYPE_QUADROTOR
_WPL_FIELDS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
               "lat", "lon", "alt", "autocontinue")


class _Bad(Exception):
    """A problem with one field, before the file (and line) are known."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(problem)
        self.field, self.problem = field, problem


def _command(value: Any, field: str) -> int:
    """A supported MAV_CMD number (whole: 16.0 is 16, 16.5 is refused), or _Bad naming the field."""
    why = command_problem(value)
    if why:
        raise _Bad(field, why)
    return int(value)


def _item(command: int, frame: int, params: list[float], home: Home | None, frame_field: str) -> MissionItem:
    """One MissionItem from MAVLink fields, converting AMSL to relative altitude when needed.

    `params` is [p1, p2, p3, p4, x(lat), y(lon), z(alt)]; `frame_field` names the frame for errors.
    The values themselves (coordinates, altitudes, holds) are mission_problem's to check.
    """
    p1, p2, p3, p4, lat, lon, alt = params
    if command not in POSITIONAL:
        if frame in _TERRAIN_FRAMES or frame not in _AMSL_FRAMES | _RELATIVE_FRAMES | {FRAME_MISSION}:
            raise _Bad(frame_field, f"unknown frame {shown(frame)}")
        return MissionItem(command, 0.0 if math.isnan(lat) else lat, 0.0 if math.isnan(lon) else lon,
                           0.0 if math.isnan(alt) else alt, p1, p2, p3, p4)
    name = Command(command).name
    if frame in _TERRAIN_FRAMES:
        raise _Bad(frame_field, f"terrain-relative frame {frame} is not supported (no terrain model)")
    if frame == FRAME_MISSION:
        raise _Bad(frame_field, f"frame 2 (MISSION) has no position, but {name} needs one")
    if frame not in _AMSL_FRAMES | _RELATIVE_FRAMES:
        raise _Bad(frame_field, f"unknown frame {shown(frame)}")
    if frame in _AMSL_FRAMES:
        if home is None:
            raise _Bad(frame_field, f"frame {frame} gives altitude AMSL but the file has no home to convert it")
        alt = alt - home.alt_m
    return MissionItem(command, lat, lon, alt, p1, p2, p3, p4)


def _home_or_none(lat: float, lon: float, alt: float, field: str = "") -> Home | None:
    """Home from file values; all zeros (what tools write when home is unknown) is None.

    _Bad names `field` (or the coordinate, when `field` is empty) if it is not a position.
    """
    if lat == 0.0 and lon == 0.0 and alt == 0.0:
        return None
    bad = home_problem(lat, lon, alt)
    if bad:
        raise _Bad(field or bad[0], f"home {bad[0]} {bad[1]}")
    return Home(lat, lon, alt)


def _checked(mission: Mission, max_alt_m: float | None, where: Callable[[MissionProblem], InputError]) -> Mission:
    """`mission` if mission_problem finds nothing, else the InputError `where` builds for the problem."""
    problem = mission_problem(mission, max_alt_m)
    if problem is not None:
        raise where(problem)
    return mission


# -- QGC WPL 110 ---------------------------------------------------------------------------------
def _wpl_number(text: str, field: str, integer: bool) -> float:
    try:
        return int(text) if integer else float(text)
    except ValueError:                   # also an integer of more than 4300 digits
        kind = "an integer" if integer else "a number"
        raise _Bad(field, f"expected {kind}, got {shown(text)}") from None


_WPL_NAMES = {"lat_deg": "lat", "lon_deg": "lon", "alt_m": "alt"}   # MissionItem field -> .waypoints column


def load_waypoints(path: str | PathLike[str], max_alt_m: float | None = MAX_ALT_M) -> tuple[Mission, Home | None]:
    """Read a QGC WPL 110 file: line 1 header, line 2 home (seq 0), then one mission item per line.

    The mission is checked by mission_problem (`max_alt_m`: its altitude ceiling, None when a
    fence checks it); an error names the item's line and column.
    """
    path = Path(path)
    lines = read_input_text(path).splitlines()      # a regular file of a sane size (not a FIFO, /dev/zero)
    if not lines or lines[0].strip() != WPL_HEADER:
        got = lines[0].strip()[:40] if lines else ""
        raise InputError.at(path, "header", f"expected {WPL_HEADER!r}, got {got!r}", line=1)
    home: Home | None = None
    items: list[MissionItem] = []
    item_lines: list[int] = []
    expected_seq = 0
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cols = line.split()
        try:
            if len(cols) != len(_WPL_FIELDS):
                raise _Bad("line", f"expected {len(_WPL_FIELDS)} tab-separated fields, got {len(cols)}")
            ints = {"seq", "current", "frame", "command", "autocontinue"}
            v = {f: _wpl_number(c, f, f in ints) for f, c in zip(_WPL_FIELDS, cols)}
            if v["seq"] != expected_seq:
                raise _Bad("seq", f"expected {expected_seq}, got {v['seq']}")
            expected_seq += 1
            if v["seq"] == 0:  # the home position, AMSL
                home = _home_or_none(v["lat"], v["lon"], v["alt"])
                continue
            if v["autocontinue"] != 1:
                raise _Bad("autocontinue", f"{v['autocontinue']} is not supported (cpsdiff missions always continue)")
            command = _command(v["command"], "command")
            params = [float(v[f]) for f in ("param1", "param2", "param3", "param4", "lat", "lon", "alt")]
            items.append(_item(command, int(v["frame"]), params, home, "frame"))
            item_lines.append(lineno)
        except _Bad as bad:
            raise InputError.at(path, bad.field, bad.problem, line=lineno) from None
    if expected_seq == 0:
        raise InputError.at(path, "home", "missing: line 2 must be the home position (seq 0)", line=2)

    def where(p: MissionProblem) -> InputError:
        if p.index is None:
            return InputError.at(path, "mission", p.problem)
        return InputError.at(path, _WPL_NAMES.get(p.field, p.field), p.problem, line=item_lines[p.index])
    return _checked(Mission(tuple(items), name=path.stem), max_alt_m, where), home


def _fmt(x: float) -> str:
    """Shortest text that reads back as the same float (so files round-trip exactly)."""
    return repr(float(x))


def save_waypoints(path: str | PathLike[str], mission: Mission, home: Home | None) -> None:
    """Write a QGC WPL 110 file as Mission Planner does: home on line 0 (AMSL), items in frame 3."""
    h = home or Home(0.0, 0.0, 0.0)
    rows = [WPL_HEADER,
            "\t".join(["0", "1", str(FRAME_GLOBAL), str(int(Command.WAYPOINT)), "0", "0", "0", "0",
                       _fmt(h.lat_deg), _fmt(h.lon_deg), _fmt(h.alt_m), "1"])]
    for seq, it in enumerate(mission.items, start=1):
        rows.append("\t".join([str(seq), "0", str(FRAME_GLOBAL_RELATIVE_ALT), str(int(it.command)),
                               _fmt(it.param1), _fmt(it.param2), _fmt(it.param3), _fmt(it.param4),
                               _fmt(it.lat_deg), _fmt(it.lon_deg), _fmt(it.alt_m), "1"]))
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")


# -- QGroundControl .plan ------------------------------------------------------------------------
def _json_number(value: Any, field: str, allow_null: bool = False) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Bad(field, f"expected a number, got {_json_text(value)}")
    try:
        return float(value)
    except OverflowError:                # an integer beyond the largest float (1.8e308)
        raise _Bad(field, f"{shown(value)} is too large for a number") from None


def _json_text(value: Any) -> str:
    """A JSON value for an error message, cut short."""
    try:
        return json.dumps(value)[:40]
    except (RecursionError, ValueError):
        return "a value nested too deeply" if isinstance(value, (list, dict)) else shown(value)


def _plan_dict(value: Any, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _Bad(field, f"expected an object, got {type(value).__name__}")
    return value


def _parse_plan(doc: Any) -> tuple[Mission, Home | None]:
    doc = _plan_dict(doc, "(top level)")
    if doc.get("fileType") != "Plan":
        raise _Bad("fileType", f"expected \"Plan\", got {_json_text(doc.get('fileType'))}")
    if doc.get("version") != 1:
        raise _Bad("version", f"expected 1, got {_json_text(doc.get('version'))}")
    mission = _plan_dict(doc.get("mission"), "mission")
    if mission.get("version") != 2:
        raise _Bad("mission.version", f"expected 2, got {_json_text(mission.get('version'))}")
    home: Home | None = None
    if "plannedHomePosition" in mission:
        hp = mission["plannedHomePosition"]
        if not isinstance(hp, list) or len(hp) != 3:
            raise _Bad("mission.plannedHomePosition", "expected [lat, lon, alt]")
        lat, lon, alt = (_json_number(x, "mission.plannedHomePosition") for x in hp)
        home = _home_or_none(lat, lon, alt, "mission.plannedHomePosition")
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise _Bad("mission.items", "expected a list of mission items")
    items: list[MissionItem] = []
    for i, raw in enumerate(raw_items):
        where = f"mission.items[{i}]"
        raw = _plan_dict(raw, where)
        if raw.get("type") != "SimpleItem":
            kind = raw.get("complexItemType", raw.get("type"))
            raise _Bad(f"{where}.type", f"{_json_text(kind)} is not supported (only SimpleItem)")
        if raw.get("autoContinue", True) is not True:
            raise _Bad(f"{where}.autoContinue", "false is not supported (cpsdiff missions always continue)")
        command = _command(raw.get("command"), f"{where}.command")
        frame = raw.get("frame")
        if isinstance(frame, bool) or not isinstance(frame, int):
            raise _Bad(f"{where}.frame", f"expected an integer, got {_json_text(frame)}")
        params = raw.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise _Bad(f"{where}.params", "expected 7 values [p1, p2, p3, p4, lat, lon, alt]")
        values = [_json_number(p, f"{where}.params[{k}]", allow_null=True) for k, p in enumerate(params)]
        items.append(_item(command, frame, values, home, f"{where}.frame"))
    return Mission(tuple(items)), home


# MissionItem field -> its place in a .plan item
_PLAN_NAMES = {"param1": "params[0]", "param2": "params[1]", "param3": "params[2]", "param4": "params[3]",
               "lat_deg": "params[4]", "lon_deg": "params[5]", "alt_m": "params[6]"}


def load_plan(path: str | PathLike[str], max_alt_m: float | None = MAX_ALT_M) -> tuple[Mission, Home | None]:
    """Read a QGroundControl `.plan` JSON file (its mission; geofence and rally points are ignored).

    The mission is checked by mission_problem (`max_alt_m`: its altitude ceiling, None when a
    fence checks it); an error names the JSON path (`mission.items[3].params[0]`).
    """
    path = Path(path)
    deep = "nested too deeply (arrays or objects about 1000 levels deep)"
    text = read_input_text(path)                    # a regular file of a sane size (not a FIFO, /dev/zero)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError.at(path, "json", exc.msg, line=exc.lineno) from None
    except RecursionError:
        raise InputError.at(path, "json", deep) from None
    except ValueError as exc:            # json's int(): a number of more than 4300 digits
        raise InputError.at(path, "json", parse_failure(exc)) from None
    try:
        mission, home = _parse_plan(doc)
    except _Bad as bad:
        raise InputError.at(path, bad.field, bad.problem) from None
    except RecursionError:
        raise InputError.at(path, "json", deep) from None

    def where(p: MissionProblem) -> InputError:
        if p.index is None:
            return InputError.at(path, "mission.items", p.problem)
        return InputError.at(path, f"mission.items[{p.index}].{_PLAN_NAMES.get(p.field, p.field)}", p.problem)
    return _checked(Mission(mission.items, name=path.stem), max_alt_m, where), home


def _null_nan(x: float) -> float | None:
    """NaN as JSON null, the way QGC writes "unset" parameters such as yaw."""
    return None if math.isnan(x) else float(x)


def plan_document(mission: Mission, home: Home | None, firmware: str = "ardupilot") -> dict[str, Any]:
    """The `.plan` JSON object for a mission, as QGroundControl writes it (relative altitudes)."""
    if firmware not in FIRMWARE_TYPES:
        raise ValueError(f"firmware: expected one of {sorted(FIRMWARE_TYPES)}, got {firmware!r}")
    h = home or Home(0.0, 0.0, 0.0)
    items = []
    for n, it in enumerate(mission.items, start=1):
        positional = it.command in POSITIONAL
        item: dict[str, Any] = {}
        if positional:
            item.update({"AMSLAltAboveTerrain": None, "Altitude": float(it.alt_m), "AltitudeMode": 1})
        item.update({
            "autoContinue": True,
            "command": int(it.command),
            "doJumpId": n,
            "frame": FRAME_GLOBAL_RELATIVE_ALT if positional else FRAME_MISSION,
            "params": [_null_nan(p) for p in (it.param1, it.param2, it.param3, it.param4,
                                              it.lat_deg, it.lon_deg, it.alt_m)],
            "type": "SimpleItem",
        })
        items.append(item)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "cpsdiff",
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": FIRMWARE_TYPES[firmware],
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": 5,
            "items": items,
            "plannedHomePosition": [h.lat_deg, h.lon_deg, h.alt_m],
            "vehicleType": VEHICLE_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def save_plan(path: str | PathLike[str], mission: Mission, home: Home | None, firmware: str = "ardupilot") -> None:
    """Write a QGroundControl `.plan` file for `firmware` ("ardupilot" or "px4")."""
    doc = plan_document(mission, home, firmware)
    Path(path).write_text(json.dumps(doc, indent=4, allow_nan=False) + "\n", encoding="utf-8")


# -- by extension --------------------------------------------------------------------------------
def load_mission(path: str | PathLike[str], max_alt_m: float | None = MAX_ALT_M) -> tuple[Mission, Home | None]:
    """Load a mission and its home from `.waypoints`/`.txt` (QGC WPL 110) or `.plan` (QGC JSON).

    Checked by mission_problem: `max_alt_m` is the altitude ceiling (metres above home; None when a
    scenario's fence.alt_m checks altitudes, Scenario.mission_alt_limit).
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext in (".waypoints", ".txt"):
        return load_waypoints(path, max_alt_m)
    if ext == ".plan":
        return load_plan(path, max_alt_m)
    raise InputError.at(path, "extension", f"unknown mission file type {ext!r} (expected .waypoints, .txt or .plan)")


def save_mission(path: str | PathLike[str], mission: Mission, home: Home | None, firmware: str = "ardupilot") -> None:
    """Save by extension: `.plan` as QGC JSON, anything else as QGC WPL 110."""
    if Path(path).suffix.lower() == ".plan":
        save_plan(path, mission, home, firmware)
    else:
        save_waypoints(path, mission, home)
