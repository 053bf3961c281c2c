"""Plain-dict (JSON-ready) forms of missions, wind, inputs and evaluations, and back.

Used by the results store and anything that ships inputs between processes. Floats stay floats
(NaN and infinities survive Python's json module, which writes NaN/Infinity).
"""
from __future__ import annotations

from typing import Any

from harness.model import Evaluation, Gust, Input, Mission, MissionItem, RunResult, Wind

_ITEM_FIELDS = ("lat_deg", "lon_deg", "alt_m", "param1", "param2", "param3", "param4")


def item_to_dict(item: MissionItem) -> dict[str, Any]:
    """One mission item as {command, lat_deg, lon_deg, alt_m, param1..param4}."""
    d: dict[str, Any] = {"command": int(item.command)}
    d.update({f: float(getattr(item, f)) for f in _ITEM_FIELDS})
    return d


def item_from_dict(d: dict[str, Any]) -> MissionItem:
    """Inverse of item_to_dict; absent numeric fields default to 0."""
    return MissionItem(int(d["command"]), **{f: float(d.get(f, 0.0)) for f in _ITEM_FIELDS})


def mission_to_dict(mission: Mission) -> dict[str, Any]:
    """A mission as {name, items: [...]}."""
    return {"name": mission.name, "items": [item_to_dict(it) for it in mission.items]}


def mission_from_dict(d: dict[str, Any]) -> Mission:
    """Inverse of mission_to_dict."""
    return Mission(tuple(item_from_dict(it) for it in d["items"]), name=str(d.get("name", "")))


def wind_to_dict(wind: Wind) -> dict[str, Any]:
    """Wind as {direction_deg, speed_mps, gust: {direction_deg, speed_mps, duration_s, start_s} | None}."""
    g = wind.gust
    gust = None if g is None else {"direction_deg": g.direction_deg, "speed_mps": g.speed_mps,
                                   "duration_s": g.duration_s, "start_s": g.start_s}
    return {"direction_deg": wind.direction_deg, "speed_mps": wind.speed_mps, "gust": gust}


def wind_from_dict(d: dict[str, Any] | None) -> Wind:
    """Inverse of wind_to_dict (None or {} is calm air)."""
    if not d:
        return Wind()
    g = d.get("gust")
    gust = None if g is None else Gust(float(g["direction_deg"]), float(g["speed_mps"]),
                                       float(g["duration_s"]), float(g["start_s"]))
    return Wind(float(d.get("direction_deg", 0.0)), float(d.get("speed_mps", 0.0)), gust)


def input_to_dict(inp: Input) -> dict[str, Any]:
    """An Input as {mission: {...}, wind: {...}}."""
    return {"mission": mission_to_dict(inp.mission), "wind": wind_to_dict(inp.wind)}


def input_from_dict(d: dict[str, Any]) -> Input:
    """Inverse of input_to_dict."""
    return Input(mission_from_dict(d["mission"]), wind_from_dict(d.get("wind")))


def evaluation_to_dict(ev: Evaluation) -> dict[str, Any]:
    """An Evaluation as {input, a, b, seed, wall_s, diff} (diff is derived, kept for readers)."""
    return {"input": input_to_dict(ev.input), "a": ev.a.to_dict(), "b": ev.b.to_dict(),
            "seed": ev.seed, "wall_s": ev.wall_s, "diff": ev.diff}


def evaluation_from_dict(d: dict[str, Any]) -> Evaluation:
    """Inverse of evaluation_to_dict (the stored diff is ignored: it is recomputed from a and b)."""
    return Evaluation(input_from_dict(d["input"]), RunResult.from_dict(d["a"]), RunResult.from_dict(d["b"]),
                      seed=int(d.get("seed", 0)), wall_s=float(d.get("wall_s", 0.0)))


def held_item(run: RunResult, index: int) -> MissionItem | None:
    """Mission item `index` as that run's autopilot held and flew it (None when the run recorded none)."""
    items = run.held_items
    if not 0 <= index < len(items):
        return None
    return item_from_dict(items[index])


def with_held(ev: Evaluation, index: int, field: str, digits: int = 2) -> str:
    """A sent item's `field` (alt_m or param1) as text, plus what each side held when it shows otherwise.

    E.g. ``2.70 (A 2.00)``: ArduCopter flew the 2.7 s hold as 2 s. Differences below the printed
    precision are not shown.
    """
    sent = getattr(ev.input.mission.items[index], field)
    text = f"{sent:.{digits}f}"
    notes = []
    for label, run in (("A", ev.a), ("B", ev.b)):
        h = held_item(run, index)
        if h is not None:
            got = f"{getattr(h, field):.{digits}f}"
            if got != text:
                notes.append(f"{label} {got}")
    return text + (f" ({', '.join(notes)})" if notes else "")
