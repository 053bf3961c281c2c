"""The registry of autopilot families: the ones that come with cpsdiff (FAMILIES), imported on first use, and register()ed ones.

Imports no family module at import time (they are named as "module:Class"), so
harness/families/base.py can look a SPEC's family up here without a circle.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from harness.errors import InputError

if TYPE_CHECKING:
    from harness.families.base import Family
    from harness.families.dialect import Dialect

# name -> "module:Class" of the families that come with cpsdiff (imported on first use)
FAMILIES: dict[str, str] = {
    "arducopter": "harness.families.arducopter:ArduCopter",
    "px4": "harness.families.px4:Px4",
}
_REGISTERED: dict[str, Family] = {}       # name -> instance: FAMILIES once loaded, then register()ed ones


def _loaded() -> dict[str, Family]:
    """Every family by name, importing the ones of FAMILIES not yet imported."""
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
