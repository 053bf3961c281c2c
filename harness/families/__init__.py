"""Autopilot families, found by name (like the search algorithms in harness/campaigns/search/).

    family("arducopter").dialect            # how the ground station speaks to it
    by_kind("px4").launch(run)              # start a real PX4 build for a SPEC `px4:PATH`
    dialect_for(heartbeat.autopilot)        # the dialect of what answered

A family is one module with a subclass of `base.Family` (see docs/architecture.md for the
interface and a worked example). The built-in ones are listed in FAMILIES and imported on first
use; another one is added with `register(MyFamily())`, from any module (tests/test_families.py
registers a toy one). Lookups go through this registry only, so harness/flying/launch.py,
harness/station/gcs.py and harness/station/dialect.py hold nothing of any one family.
"""
from __future__ import annotations

import importlib

from harness.errors import InputError
from harness.families.base import ControllerSpec, Family, Starter
from harness.station.dialect import Dialect

__all__ = ["FAMILIES", "ControllerSpec", "Family", "Starter", "register", "unregister", "family", "families",
           "by_kind", "by_builtin", "kinds", "builtin_names", "dialect_for"]

# name -> "module:Class" of the families that come with cpsdiff (imported on first use)
FAMILIES: dict[str, str] = {
    "arducopter": "harness.families.arducopter:ArduCopter",
    "px4": "harness.families.px4:Px4",
}
_REGISTERED: dict[str, Family] = {}       # name -> instance: FAMILIES once loaded, then register()ed ones


def _loaded() -> dict[str, Family]:
    for name, where in FAMILIES.items():
        if name not in _REGISTERED:
            module, _, cls = where.partition(":")
            _REGISTERED[name] = getattr(importlib.import_module(module), cls)()
    return _REGISTERED


def register(fam: Family) -> Family:
    """Add a family (ValueError if its name, SPEC kind or built-in name is taken); returns it."""
    known = _loaded()
    if fam.name in known:
        raise ValueError(f"autopilot family {fam.name!r} is registered already")
    if fam.kind is not None and (fam.kind == "builtin" or any(f.kind == fam.kind for f in known.values())):
        raise ValueError(f"SPEC kind {fam.kind!r} is taken")
    if fam.builtin is not None and fam.builtin in builtin_names():
        raise ValueError(f"built-in name {fam.builtin!r} is taken")
    known[fam.name] = fam
    return fam


def unregister(name: str) -> None:
    """Remove a family added with register() (the ones in FAMILIES stay)."""
    if name in FAMILIES:
        raise ValueError(f"{name!r} comes with cpsdiff and cannot be removed")
    _loaded().pop(name, None)


def families() -> list[Family]:
    """Every family, the ones that come with cpsdiff first."""
    return list(_loaded().values())


def family(name: str, where: str = "controller") -> Family:
    """The family called `name`; InputError naming `where` if there is none."""
    known = _loaded()
    if name not in known:
        raise InputError(f"{where}: unknown autopilot family {name!r} (known: {', '.join(known)})")
    return known[name]


def kinds() -> tuple[str, ...]:
    """The SPEC kinds: `builtin`, then each family's real kind."""
    return ("builtin",) + tuple(f.kind for f in families() if f.kind is not None)


def by_kind(kind: str) -> Family:
    """The family whose real binary a SPEC of this kind starts (KeyError if none)."""
    for f in families():
        if f.kind == kind:
            return f
    raise KeyError(kind)


def builtin_names() -> dict[str, str]:
    """Every name `builtin:NAME` accepts -> the built-in it starts (aliases included)."""
    names: dict[str, str] = {}
    for f in families():
        if f.builtin is not None:
            names[f.builtin] = f.builtin
            for alias in f.aliases:
                names[alias] = f.builtin
    return names


def by_builtin(name: str) -> Family | None:
    """The family of a built-in (its canonical name, e.g. 'px4'), None if none has it."""
    return next((f for f in families() if f.builtin == name), None)


def dialect_for(autopilot: int) -> Dialect:
    """The dialect of a HEARTBEAT.autopilot value (the first family registered with it)."""
    for f in families():
        if f.dialect.autopilot == autopilot:
            return f.dialect
    raise ValueError(f"unsupported autopilot family {autopilot} in HEARTBEAT (ArduPilot 3 and PX4 12 are)")
