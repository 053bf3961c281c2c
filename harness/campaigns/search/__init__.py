"""Search algorithms behind one ask/tell interface, found by name.

    alg = create("ar", space, seed=1, params={"k": 30}, batch=2)
    inputs = alg.ask(2)                 # proposals (valid inputs of the space)
    alg.tell(inputs, evaluations)       # Evaluation objects (or plain Diff values / None)

Every algorithm is seeded (a numpy Generator from the seed) and deterministic: the same seed, the
same sequence of ask sizes and the same told results give the same proposals. That is what lets a
campaign resume exactly: it replays the stored evaluations through ask/tell in index order.
Failed evaluations (Diff None: a run that did not end ok) are skipped by the objective, never fatal.

Registered: random, hcrr, ar (the paper's three), tpe (optuna's TPE), cmaes (CMA-ES from `cma`) and
surrogate (a model of each autopilot's charge per mission item, fitted as the campaign goes).
A new algorithm: a module here with a subclass of `base.Algorithm`, and one line in ALGORITHMS.
"""
from __future__ import annotations

import importlib
from typing import Any, Mapping

from harness.errors import InputError
from harness.campaigns.search.base import Algorithm, objective

__all__ = ["ALGORITHMS", "Algorithm", "create", "names", "algorithm_class", "objective"]

# name -> "module:Class" (imported on first use, so the CLI does not pay for optuna unless asked)
ALGORITHMS: dict[str, str] = {
    "random": "harness.campaigns.search.random_search:RandomSearch",
    "hcrr": "harness.campaigns.search.hcrr:HillClimbing",
    "ar": "harness.campaigns.search.ar:AdaptiveRandom",
    "tpe": "harness.campaigns.search.tpe:TPESearch",
    "cmaes": "harness.campaigns.search.cmaes:CMAESSearch",
    "surrogate": "harness.campaigns.search.surrogate:SurrogateSearch",
}


def names() -> list[str]:
    """The registered algorithm names, sorted."""
    return sorted(ALGORITHMS)


def algorithm_class(name: str, where: str = "--algorithm") -> type[Algorithm]:
    """The class registered as `name`; InputError naming `where` if there is none."""
    if name not in ALGORITHMS:
        raise InputError(f"{where}: unknown search algorithm {name!r} (known: {', '.join(names())})")
    module, _, cls = ALGORITHMS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def create(name: str, space, seed: int, params: Mapping[str, Any] | None = None, batch: int = 1,
           where: str = "--algorithm") -> Algorithm:
    """A new, seeded algorithm by name (params checked against its PARAMS; InputError if bad)."""
    return algorithm_class(name, where)(space, seed, params, batch=batch)
