"""`surrogate`: search on a model of each autopilot's charge per mission item, fitted to every evaluation so far.

Diff = |A - B| / min(A, B) is a ratio of two sums, each autopilot's charge over the mission's items,
and the charge an autopilot draws on one item is a smooth function of the leg that ends there (its
length, climb and descent, the altitudes, the holds at both ends, the turns; harness/campaigns/search/legs.py).
Every evaluation stores both sides' charge per item (RunResult.per_item_mah), so each paired run
teaches 2 x (items) numbers instead of one Diff. This search:

1. proposes `init` random inputs (grammar samples, as `random`);
2. then fits, per autopilot, a ridge regression of the charge of each item on its leg's features and
   their pairwise products (harness/campaigns/search/ridge.py; `lam` the penalty), on every item of
   every evaluation whose two runs ended ok. An evaluation without the per-item split (or where it
   does not match the items) contributes its total instead: the model is linear in the features, so
   a total is the sum of its items' features. With no charges at all (plain Diff values told), the
   Diff itself is fitted on the summed features;
3. `members` - 1 more fits on bootstrap resamples of the evaluations give a spread; a candidate's score
   is its predicted Diff (from the predicted sums) averaged over the members plus `kappa` times their
   standard deviation (upper confidence bound: where the members disagree is worth flying);
4. scores a pool of candidates: `pool` random vectors, `local` neighbours of each of the `elite` best
   evaluated inputs (every gene moved by U(-r, r), r drawn from 0.02, 0.05, 0.1, 0.2; a command gene
   redrawn with probability r), then `local` neighbours of the 10 best-scoring ones again (refining);
5. asks for the best-scoring candidate that is at least `min_dist` (RMS over genes, InputSpace.distance's
   units) from everything evaluated or pending; a batch takes the next best that far from the picks
   too.

Deterministic: the pool and the bootstrap draw from the algorithm's Generator, the fits are plain
linear algebra on the told history, so the same seed, ask sizes and history give the same proposals
(resume replays them). Batched form: ask(n) takes the n best candidates, mutually min_dist apart,
from one model (the batch learns nothing from itself, like TPE's). Cost per proposal: a few ridge
solves of size F = 129 (paper.yaml) and the scoring of about 2,000 candidates, vectorised: tens of
milliseconds, growing slowly with the history (the fit is O(rows x F^2)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.campaigns.search import legs as leglib
from harness.campaigns.search.base import Algorithm
from harness.campaigns.search.ridge import Moments, fit, one_thread
from harness.model import Evaluation, Input, Status

_RADII = (0.02, 0.05, 0.1, 0.2)
_REFINE = 10


@dataclass(frozen=True)
class _Told:
    """One told evaluation with a Diff: its canonical vector, where it is (InputSpace.features), its Diff."""

    x: np.ndarray
    where: np.ndarray
    value: float


def _per_item(run, n_items: int, slots: int) -> np.ndarray | None:
    """A run's charge per slot (what came after the last item added to the last one), or None if it does not
    split over the mission's items."""
    p = list(run.per_item_mah)
    if n_items == 0 or len(p) < n_items or n_items > slots:
        return None
    out = np.zeros(slots)
    out[:n_items] = p[:n_items]
    out[n_items - 1] += math.fsum(p[n_items:])
    return out


class SurrogateSearch(Algorithm):
    """Per-item charge surrogate with a posterior upper confidence bound (see the module docstring)."""

    name = "surrogate"
    PARAMS = {"init": 10, "pool": 1000, "local": 100, "elite": 5, "members": 8, "kappa": 0.5, "lam": 1.0,
              "min_dist": 0.01}

    @classmethod
    def check_params(cls, p: dict[str, Any]) -> str | None:
        for key, low in (("init", 2), ("pool", 1), ("local", 0), ("elite", 1), ("members", 1)):
            if p[key] < low:
                return f"{key}: must be at least {low}, got {p[key]}"
        if p["kappa"] < 0:
            return f"kappa: must be zero or more, got {p['kappa']:g}"
        if not p["lam"] > 0:
            return f"lam: must be above 0, got {p['lam']:g}"
        if not 0.0 <= p["min_dist"] < 1.0:
            return f"min_dist: must be in [0, 1), got {p['min_dist']:g}"
        return None

    def __init__(self, space, seed: int, params=None, batch: int = 1) -> None:
        super().__init__(space, seed, params, batch)
        k = leglib.feature_count(space)
        self.charge = {"a": Moments.empty(k), "b": Moments.empty(k)}   # per-item (or total) charge rows
        self.direct = Moments.empty(k)                                 # summed features -> Diff
        self.charged = 0                        # evaluations in self.charge
        self.told: list[_Told] = []                       # the evaluations with a Diff
        self._seen: list[np.ndarray] = []                 # where every told input is (min_dist keeps away)
        self._outcomes: list[Any] = []
        self._pending_x: list[np.ndarray] = []            # proposed, not yet told (the token of each)
        self._pending_where: list[np.ndarray] = []
        self.last_scores: np.ndarray | None = None          # the latest pool's scores (for tests and views)

    # -- telling -------------------------------------------------------------------------------
    def tell(self, inputs, outcomes) -> None:
        """As Algorithm.tell; the outcomes (Evaluations with their per-item charges) are kept for the model."""
        outs = list(outcomes)
        self._outcomes = outs[::-1]                  # popped in order by _tell
        with one_thread():
            super().tell(inputs, outs)

    def _tell(self, inp: Input, token: Any, value: float | None) -> None:
        out = self._outcomes.pop() if self._outcomes else None
        if token is not None:
            self._drop_pending(token)
        try:
            x = self.space.encode(inp)
        except ValueError:                                # not an input of this space: nothing to learn from
            return
        where = self.space.features(x)
        self._seen.append(where)
        if value is None:
            return
        lg = leglib.of_inputs(self.space, [inp])
        feats, items = leglib.features(lg)[0], lg.items[0]
        self.told.append(_Told(x, where, value))
        self.direct.add(feats.sum(axis=0), [value])
        if not (isinstance(out, Evaluation) and out.a.status is Status.OK and out.b.status is Status.OK):
            return
        n = len(inp.mission)
        per = {s: _per_item(getattr(out, s), n, self.space.slots) for s in ("a", "b")}
        for s in ("a", "b"):
            if per["a"] is not None and per["b"] is not None:
                self.charge[s].add(feats[items], per[s][items])
            else:                                         # the total is the sum of its items' features
                self.charge[s].add(feats.sum(axis=0), [float(getattr(out, s).consumed_mah)])
        self.charged += 1

    def _drop_pending(self, token: np.ndarray) -> None:
        for i, x in enumerate(self._pending_x):
            if x is token:
                del self._pending_x[i], self._pending_where[i]
                return

    # -- the model -----------------------------------------------------------------------------
    def _predictor(self):
        """A function from candidate features (N, S, F) to predicted Diffs (members, N; the first from the
        posterior mean), or None before there is anything to fit."""
        lam, k = self.params["lam"], self.params["members"]
        if self.charged >= 2:
            ra, rb = fit(self.charge["a"], lam), fit(self.charge["b"], lam)
            wa, wb = ra.draws(self.rng, k), rb.draws(self.rng, k)

            def predict(feats: np.ndarray) -> np.ndarray:
                s = feats.sum(axis=1)                       # the sums: the model is linear in the features
                pa, pb = ra.predict(s, wa), rb.predict(s, wb)
                low = np.minimum(pa, pb)
                return (np.where(low > 0, np.abs(pa - pb) / np.maximum(low, 1e-9), 0.0)).T
            return predict
        if self.direct.n < 2:
            return None
        rd = fit(self.direct, lam)
        wd = rd.draws(self.rng, k)
        return lambda feats: rd.predict(feats.sum(axis=1), wd).T

    # -- candidates ----------------------------------------------------------------------------
    def _neighbours(self, centres: np.ndarray, count: int) -> np.ndarray:
        """`count` neighbours of each centre, each with its own radius from _RADII."""
        if count == 0 or len(centres) == 0:
            return np.zeros((0, self.space.dim))
        c = np.repeat(centres, count, axis=0)
        r = np.asarray(_RADII)[self.rng.integers(0, len(_RADII), len(c))][:, None]
        y = np.clip(c + self.rng.uniform(-1.0, 1.0, c.shape) * r, 0.0, 1.0)
        redraw = self.space.discrete_mask[None, :] & (self.rng.random(c.shape) < r)
        y[redraw] = self.rng.random(int(redraw.sum()))
        return y

    def _ask(self, n: int) -> list[tuple[Input, Any]]:
        with one_thread():
            return self._ask_model(n)

    def _ask_model(self, n: int) -> list[tuple[Input, Any]]:
        p = self.params
        if self.n_asked < p["init"] or (predict := self._predictor()) is None:
            return [self._propose(self.space.sample_vector(self.rng)) for _ in range(n)]
        sp = self.space
        elite = np.array([t.x for t in sorted(self.told, key=lambda t: -t.value)[:p["elite"]]])
        cands = np.vstack([self.rng.random((p["pool"], sp.dim)), self._neighbours(elite, p["local"])])

        def score(X: np.ndarray) -> np.ndarray:
            d = predict(leglib.features(leglib.legs(sp, X)))
            return d[0] + p["kappa"] * (d[1:].std(axis=0) if len(d) > 2 else 0.0)

        s = score(cands)
        top = cands[np.argsort(-s, kind="stable")[:_REFINE]]
        more = self._neighbours(top, p["local"])
        if len(more):
            cands, s = np.vstack([cands, more]), np.concatenate([s, score(more)])
        self.last_scores = s
        order = np.argsort(-s, kind="stable")
        taken = self._seen + self._pending_where
        ref = np.array(taken) if taken else np.zeros((0, sp.feature_dim))
        out = []
        for i in order:
            if len(out) == n:
                break
            f = sp.features(cands[i])
            if len(ref) and np.sqrt(np.min(((ref - f) ** 2).sum(axis=1)) / max(sp.units, 1.0)) < p["min_dist"]:
                continue
            out.append(self._propose(cands[i]))
            ref = np.vstack([ref, f[None, :]])
        while len(out) < n:                                 # everything near something taken: a random input
            out.append(self._propose(sp.sample_vector(self.rng)))
        return out

    def _propose(self, x: np.ndarray) -> tuple[Input, np.ndarray]:
        x = np.asarray(x, dtype=float).copy()
        self._pending_x.append(x)
        self._pending_where.append(self.space.features(x))
        return self.space.decode(x), x
