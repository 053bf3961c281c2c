"""`tpe`: optuna's Tree-structured Parzen Estimator on the vector form (beyond the paper).

Each gene is one optuna parameter: real and walk genes as floats in [0, 1], a fixed grammar's
command genes as categoricals (the index of the command), so TPE models commands as categories.
The sampler is multivariate (models genes jointly) and seeded from the campaign seed; the first
`startup` trials are random, as TPE needs.

Failed evaluations are told as FAIL trials, which TPE leaves out of its model.
Batched form: ask(n) asks n trials before any is told; with `liar` (constant liar, the default)
TPE treats the running trials as bad, so the n proposals spread out instead of piling onto the
same spot. Cost: the n proposals of a batch are made from the same model (no proposal learns from
another's result), like n sequential picks with a model that is up to n - 1 trials stale.
"""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from harness.model import Input
from harness.campaigns.search.base import Algorithm


def _optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


class TPESearch(Algorithm):
    """TPE through optuna's ask-and-tell API."""

    name = "tpe"
    PARAMS = {"startup": 10, "multivariate": True, "liar": True}

    @classmethod
    def check_params(cls, p: dict[str, Any]) -> str | None:
        if p["startup"] < 1:
            return f"startup: must be at least 1, got {p['startup']}"
        return None

    def __init__(self, space, seed: int, params=None, batch: int = 1) -> None:
        super().__init__(space, seed, params, batch)
        optuna = _optuna()
        from optuna.distributions import CategoricalDistribution, FloatDistribution

        self.dists: dict[str, Any] = {}
        for g in space.genes:
            self.dists[g.name] = (CategoricalDistribution(list(range(len(g.choices)))) if g.kind == "choice"
                                  else FloatDistribution(0.0, 1.0))
        sampler_seed = int(np.random.SeedSequence(self.seed).generate_state(1)[0])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")            # multivariate / constant_liar are "experimental"
            sampler = optuna.samplers.TPESampler(seed=sampler_seed, n_startup_trials=self.params["startup"],
                                                 multivariate=self.params["multivariate"],
                                                 constant_liar=self.params["liar"])
        self.study = optuna.create_study(direction="maximize", sampler=sampler)

    def _vector(self, params: dict[str, Any]) -> np.ndarray:
        x = np.empty(self.space.dim)
        for j, g in enumerate(self.space.genes):
            v = params[g.name]
            x[j] = (v + 0.5) / len(g.choices) if g.kind == "choice" else float(v)
        return x

    def _params(self, x: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for j, g in enumerate(self.space.genes):
            if g.kind == "choice":
                out[g.name] = min(int(x[j] * len(g.choices)), len(g.choices) - 1)
            else:
                out[g.name] = float(x[j])
        return out

    def _ask(self, n: int) -> list[tuple[Input, Any]]:
        out = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(n):
                trial = self.study.ask(self.dists)
                out.append((self.space.decode(self._vector(trial.params)), trial))
        return out

    def _tell(self, inp: Input, token: Any, value: float | None) -> None:
        optuna = _optuna()
        from optuna.trial import TrialState

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if token is None:   # not one of ours: add it as a finished trial at its canonical vector
                params = self._params(self.space.encode(inp))
                trial = (optuna.trial.create_trial(params=params, distributions=self.dists, value=value)
                         if value is not None else
                         optuna.trial.create_trial(params=params, distributions=self.dists, state=TrialState.FAIL))
                self.study.add_trial(trial)
            elif value is None:
                self.study.tell(token, state=TrialState.FAIL)
            else:
                self.study.tell(token, value)
