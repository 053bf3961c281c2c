"""`cmaes`: CMA-ES (the `cma` package) on the vector form (beyond the paper).

Minimises -Diff over [0, 1]^d with cma's bound handling; discrete genes are relaxed to their
[0, 1] gene and decoded as everywhere else. The start point is a random point of the space and the
step size `sigma0` a fraction of the box (0.3). A generation is told to cma once every one of its
`popsize` members is evaluated; a failed evaluation counts as Diff 0 (the worst possible), so
the generation can still be ranked. When cma's own stopping rules fire the search restarts from a
new random point (same popsize). cma draws its samples through this algorithm's Generator (the
`randn` option), so it is seeded like every other algorithm and never touches numpy's global state.

Batched form: ask(n) hands out the next n members of the current generation; at a generation's
end it hands out only what is left (the campaign then runs a shorter batch). popsize defaults to
cma's 4 + 3 ln d rounded up to a multiple of the batch size, so batches never straddle. Cost:
none within a generation (its members are independent by construction); a larger popsize than
the default means fewer, better-informed generations for the same budget.
"""
from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from harness.model import Input
from harness.campaigns.search.base import Algorithm


class CMAESSearch(Algorithm):
    """CMA-ES through cma's ask/tell API, one generation at a time."""

    name = "cmaes"
    PARAMS = {"sigma0": 0.3, "popsize": 0}

    @classmethod
    def check_params(cls, p: dict[str, Any]) -> str | None:
        if not 0.0 < p["sigma0"] <= 1.0:
            return f"sigma0: must be in (0, 1] (a fraction of the unit box), got {p['sigma0']:g}"
        if p["popsize"] < 0 or p["popsize"] == 1:
            return f"popsize: must be 0 (automatic) or at least 2, got {p['popsize']}"
        return None

    def __init__(self, space, seed: int, params=None, batch: int = 1) -> None:
        super().__init__(space, seed, params, batch)
        d = max(space.dim, 1)
        pop = self.params["popsize"] or 4 + int(3 * math.log(d))
        if not self.params["popsize"]:
            pop = int(math.ceil(pop / self.batch) * self.batch)
        self.popsize = max(pop, 2)
        self.restarts = 0
        self.generation = 0
        self._pop: list[np.ndarray] | None = None
        self._handed = 0
        self._values: dict[int, float] = {}
        self._new_es()

    def _randn(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)

    def _new_es(self) -> None:
        import cma

        x0 = self.space.sample_vector(self.rng)
        opts = {"bounds": [0.0, 1.0], "popsize": self.popsize, "randn": self._randn, "seed": float("nan"),
                "verbose": -9, "verb_disp": 0, "verb_log": 0, "verb_filenameprefix": "", "CMA_diagonal": False}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es = cma.CMAEvolutionStrategy(x0, self.params["sigma0"], opts)

    def _ask(self, n: int) -> list[tuple[Input, Any]]:
        if self._pop is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._pop = [np.asarray(x, dtype=float) for x in self.es.ask()]
            self._handed, self._values = 0, {}
        out = []
        while len(out) < n and self._handed < len(self._pop):
            x = self._pop[self._handed]
            out.append((self.space.decode(np.clip(x, 0.0, 1.0)), (self.generation, self._handed)))
            self._handed += 1
        if not out:      # the whole generation is out and not yet told: fill in with a random input
            out.append((self.space.decode(self.space.sample_vector(self.rng)), None))
        return out

    def _tell(self, inp: Input, token: Any, value: float | None) -> None:
        if token is None or self._pop is None or token[0] != self.generation:
            return
        self._values[token[1]] = -value if value is not None else 0.0
        if len(self._values) < len(self._pop):
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es.tell(self._pop, [self._values[i] for i in range(len(self._pop))])
            stop = self.es.stop()
        self._pop = None
        self.generation += 1
        if stop:
            self.restarts += 1
            self._new_es()
