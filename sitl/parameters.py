"""The built-in autopilots' parameters as data: names, defaults and the ranges their real counterparts accept.

cpsdiff's own (the checks); the ranges follow each family's metadata, cited in its params.py.

One table per built-in (sitl/arducopter/params.py, sitl/px4/params.py), read by the built-in's own
process (sitl/process.py, sitl/cli.py: an override it cannot take ends it at start) and by the
harness before anything starts (harness/flying/launch.py parse_spec, `builtin:px4?MPC_XY_CRUISE=8`).
The tables and this module import nothing but the standard library and sitl/core.py, so checking a
SPEC loads no flight stack.

A value is refused when the real autopilot would not take it: outside the range its own metadata
gives (PX4: the build's parameters.json; ArduPilot: the @Range of its parameter documentation),
not one of an enumeration's values, not a whole number where only whole numbers mean something,
or too large for the float32 every MAVLink parameter is carried in.
"""
from __future__ import annotations

import difflib
import importlib
import math
from dataclasses import dataclass
from typing import Mapping

from sitl.core import Renamed

FLOAT32_MAX = 3.4028234663852886e38      # the largest float32: PARAM_SET / PARAM_VALUE carry a float32
_TABLES = {"arducopter": "sitl.arducopter.params", "px4": "sitl.px4.params"}
_SOURCES = {name: module.replace(".", "/") + ".py" for name, module in _TABLES.items()}


def _g(x: float) -> str:
    """A bound as the metadata writes it (3.0 -> 3, 0.005 -> 0.005)."""
    return f"{x:g}"


@dataclass(frozen=True)
class ParamRange:
    """What one parameter takes: lo..hi (None: no bound that side), only whole numbers when `whole`,
    only `values` when an enumeration lists them (after the range, as PX4's metadata checks them)."""

    lo: float | None = None
    hi: float | None = None
    units: str = ""
    whole: bool = False
    values: tuple[float, ...] = ()

    def problem(self, value: float) -> str | None:
        """Why `value` is not one this parameter takes (`is outside its range 3..20 m/s`, ...), or None."""
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            lo = "" if self.lo is None else _g(self.lo)
            hi = "" if self.hi is None else _g(self.hi)
            return f"is outside its range {lo}..{hi}{' ' + self.units if self.units else ''}"
        if self.whole and not float(value).is_integer():
            return "must be a whole number"
        if self.values and value not in self.values:
            return f"is not one of {', '.join(_g(v) for v in self.values)}"
        return None

    def scaled(self, factor: float, units: str) -> "ParamRange":
        """The range in another spelling's unit (kept = factor x value): WP_SPD m/s for WPNAV_SPEED cm/s."""
        return ParamRange(None if self.lo is None else self.lo / factor, None if self.hi is None else self.hi / factor,
                          units, self.whole and factor == 1.0, tuple(v / factor for v in self.values))


def float32_problem(value: float) -> str | None:
    """Why `value` cannot be a MAVLink parameter value (not finite, or beyond a float32), or None.

    PyMAVLink cannot pack a larger number into PARAM_VALUE at all: a built-in that held one never
    answered the read-back, which the ground station took for a parameter it does not have.
    """
    if not math.isfinite(value):
        return "is not a finite number"
    if abs(value) > FLOAT32_MAX:
        return f"is too large for a MAVLink parameter (a float32: at most {FLOAT32_MAX:.4g} in magnitude)"
    return None


@dataclass(frozen=True)
class ParamTable:
    """One built-in's parameters: defaults (also its names), ranges, the other spellings it takes."""

    autopilot: str
    defaults: Mapping[str, float]
    ranges: Mapping[str, ParamRange]
    renamed: Mapping[str, Renamed]
    renamed_units: Mapping[str, str]
    source: str                            # where the ranges come from, for an error that cites them

    def spelling(self, name: str) -> tuple[str, float] | None:
        """(kept name, factor) for `name` in this built-in's own or a renamed spelling, or None."""
        if name in self.defaults:
            return name, 1.0
        r = self.renamed.get(name)
        return (r.name, r.factor) if r is not None else None

    def unknown(self, name: str) -> str:
        """What to say of a name this built-in does not have (with the closest names it does have)."""
        close = difflib.get_close_matches(name, list(self.defaults) + list(self.renamed), n=2, cutoff=0.75)
        hint = f" (did you mean {' or '.join(close)}?)" if close else ""
        return f"unknown parameter {name} for the built-in {self.autopilot}{hint} (its parameters: {_SOURCES[self.autopilot]})"

    def held_problem(self, name: str, value: float) -> str | None:
        """Why this built-in's process cannot hold `name`=`value` at all (a name it does not have, a
        value no float32 carries), or None; what PARAM_SET could set, it takes at start too (the
        ranges are the harness's to hold a SPEC to: `problem`)."""
        if self.spelling(name) is None:
            return self.unknown(name)
        if why := float32_problem(value):
            return f"parameter {name}={value:g} {why}"
        return None

    def problem(self, name: str, value: float) -> str | None:
        """Why `name`=`value` cannot be set on this built-in (unknown name, a value the real autopilot
        refuses), or None; one line naming both."""
        if why := self.held_problem(name, value):
            return why
        kept, factor = self.spelling(name)        # type: ignore[misc]  # held_problem said it has one
        rng = self.ranges[kept]
        if factor != 1.0:
            rng = rng.scaled(factor, self.renamed_units.get(name, ""))
        if why := rng.problem(value):
            return f"parameter {name}={value:g} {why} ({self.source})"
        return None


def table(autopilot: str) -> ParamTable:
    """The parameter table of the built-in `autopilot` ("arducopter" or "px4"); KeyError for another."""
    return importlib.import_module(_TABLES[autopilot]).TABLE
