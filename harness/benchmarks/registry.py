"""Benchmark registry: each group yields (name, value, unit) figures; `cpsdiff bench` prints them."""
from __future__ import annotations

import importlib
import json
import sys
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, TextIO

# Group name -> "module:function". Each function takes no argument and yields Figures.
# Imported lazily so a group's heavy dependencies load only when it runs.
GROUPS: dict[str, str] = {
    "physics": "harness.benchmarks.aircraft:physics",
    "loop": "harness.benchmarks.loop:loop",                  # physics, estimator, control per 400 Hz step
    "sitl": "harness.benchmarks.flight:sitl",
    "pair": "harness.benchmarks.flight:pair",
    "campaign": "harness.benchmarks.flight:campaign",
    "scaling": "harness.benchmarks.scaling:scaling",         # the campaign's own cost at 10, 100, 1000 evaluations
    "ray": "harness.benchmarks.ray:ray",
    "viz": "harness.benchmarks.viz:viz",
    "real": "harness.benchmarks.links:real_autopilots",     # where the real binaries are (../shared/autopilots or env)
    "fidelity": "harness.benchmarks.fidelity:fidelity",      # built-ins vs real, and promotion vs a real campaign (same)
    "check": "harness.benchmarks.check:check",               # the shipped suite's check, built-in and real; racing's saving
}


@dataclass(frozen=True)
class Figure:
    """One measured figure: a name, a value and its unit."""

    name: str
    value: float
    unit: str


def load_group(name: str) -> Callable[[], Iterable[Figure]]:
    """Return the generator function of a benchmark group, by name."""
    module_name, func_name = GROUPS[name].split(":")
    return getattr(importlib.import_module(module_name), func_name)


def run(only: list[str] | None = None) -> Iterator[Figure]:
    """Run the selected groups (all by default) in registry order, yielding figures as measured."""
    names = list(GROUPS) if not only else only
    for name in names:
        if name not in GROUPS:
            raise KeyError(name)
        yield from load_group(name)()


def emit(fig: Figure, as_json: bool, out: TextIO = sys.stdout) -> None:
    """Print one figure, as an aligned line or as one JSON object."""
    if as_json:
        out.write(json.dumps({"name": fig.name, "value": fig.value, "unit": fig.unit}) + "\n")
    else:
        out.write(f"{fig.name:<48} {fig.value:>14.4g} {fig.unit}\n")
    out.flush()
