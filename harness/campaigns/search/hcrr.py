"""`hcrr`: hill climbing with random restarts (the paper's HCRR).

The campaign is cut into `restarts` climbs of 1 + `climb` evaluations each: a climb's first
evaluation is a random input, the `climb` steps after it are neighbours (every gene moved by
U(-step, +step) of its range, clipped; see InputSpace.neighbour) of the climb's current point, which
is the best input the climb has found so far (the climb moves only to a strictly better Diff;
failed evaluations never win). The paper's 100 evaluations are restarts=10 x climb=9: ten random
starts and nine steps from each. When the campaign has more evaluations than restarts x (1 + climb)
the last climb goes on; with fewer, the later restarts are never reached.

Batched form (ask(n) with n > 1): n neighbours of the current point, evaluated together; after
they are told the climb moves to the best of them if it beats the current point. A batch may
straddle a restart: the proposals past the boundary are the next climb's random start and
neighbours of that start. Cost: one move per batch instead of one per improving neighbour, so with
n workers a climb takes about n times fewer steps for the same number of evaluations (each step
is a best-of-n sample of the neighbourhood: steeper, but fewer of them).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.model import Input
from harness.campaigns.search.base import Algorithm


@dataclass
class _Climb:
    start: np.ndarray
    best_x: np.ndarray | None = None
    best_value: float | None = None

    @property
    def centre(self) -> np.ndarray:
        """Where neighbours are drawn around: the best point so far, or the start until one is known."""
        return self.best_x if self.best_x is not None else self.start


class HillClimbing(Algorithm):
    """Hill climbing with random restarts on the vector form."""

    name = "hcrr"
    PARAMS = {"restarts": 10, "climb": 9, "step": 0.05}

    @classmethod
    def check_params(cls, p: dict[str, Any]) -> str | None:
        if p["restarts"] < 1:
            return f"restarts: must be at least 1, got {p['restarts']}"
        if p["climb"] < 1:
            return f"climb: must be at least 1 (neighbour steps after each random start), got {p['climb']}"
        if not 0.0 < p["step"] <= 1.0:
            return f"step: must be in (0, 1] (a fraction of each range), got {p['step']:g}"
        return None

    def __init__(self, space, seed: int, params=None, batch: int = 1) -> None:
        super().__init__(space, seed, params, batch)
        self.climbs: list[_Climb] = []

    def climb_of(self, position: int) -> int:
        """Which climb the position-th proposal belongs to."""
        return min(position // (self.params["climb"] + 1), self.params["restarts"] - 1)

    def _ask(self, n: int) -> list[tuple[Input, Any]]:
        out = []
        for k in range(n):
            c = self.climb_of(self.n_asked + k)
            if c == len(self.climbs):
                x = self.space.sample_vector(self.rng)
                self.climbs.append(_Climb(start=x))
            else:
                x = self.space.neighbour(self.climbs[c].centre, self.rng, self.params["step"])
            out.append((self.space.decode(x), (c, x)))
        return out

    def _tell(self, inp: Input, token: Any, value: float | None) -> None:
        if token is None or value is None:
            return
        c, x = token
        climb = self.climbs[c]
        if climb.best_value is None or value > climb.best_value:
            climb.best_x, climb.best_value = x, value

    @property
    def current(self) -> np.ndarray | None:
        """The current point of the latest climb (its best so far, or its start)."""
        return self.climbs[-1].centre if self.climbs else None
