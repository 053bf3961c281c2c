"""`ar`: the paper's adaptive random search (Strategy 1 "evenly spread" + Strategy 2 "sudden change").

For each new input, `k` candidates are built and the best-scoring one is taken, with

    score = w1 * distance' + w2 * sharpness'

* distance: to the nearest input already evaluated (or proposed and still being evaluated), on the
  space's features (InputSpace.distance; RMS over genes, in [0, 1]);
* sharpness: the mean turning angle of the mission's path at its vertices, from the two points
  before each (0 = straight on, 1 = straight back), see harness.campaigns.space.sharpness;
* ' = min-max normalised over the candidates being compared (so each term spans [0, 1] and the
  weights say how much each strategy counts; a term that is equal for all candidates counts 0).

Each candidate is itself built one mission item at a time along the trajectory: for item i, `k`
random options for that item's genes (its command, position, altitude, delay) are decoded on top
of the items chosen so far, and the option whose partial mission scores best is kept (distance of
the partial input to the nearest evaluated one on the genes decided so far; sharpness of the
partial path). The environment block (wind, gust), when searched, is picked last, by distance.
So with w2 = 0 AR is pure adaptive random testing (maximin distance); with w1 = 0 it seeks the
sharpest turns; with both 0 it is random search.

AR never looks at the Diff values: it adapts to *which* inputs were evaluated. Batched form:
ask(n) builds n inputs in turn, each treating the earlier ones of the batch as evaluated, so a
batch is spread out like n sequential picks. Batching costs nothing in search quality.
Cost per input: k x k x (items + 1) partial decodes (30 x 30 x 7 for the paper's space, about
50 ms of CPU here).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from harness.model import Input
from harness.campaigns.search.base import Algorithm


def unit_scale(values: np.ndarray) -> np.ndarray:
    """Min-max scale to [0, 1] (all zeros when the values are all equal or not finite)."""
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    if not finite.any():
        return np.zeros_like(v)
    lo, hi = float(np.min(v[finite])), float(np.max(v[finite]))
    if hi <= lo:
        return np.where(finite, 0.0, 1.0 if np.any(v[~finite] > 0) else 0.0) if not finite.all() else np.zeros_like(v)
    out = (np.where(finite, v, hi) - lo) / (hi - lo)
    return np.where(np.isposinf(v), 1.0, np.where(np.isneginf(v), 0.0, out))


def ar_select(distance: np.ndarray, sharpness: np.ndarray, w1: float, w2: float) -> int:
    """Index of the best candidate by w1 x distance' + w2 x sharpness' (first one on ties)."""
    score = w1 * unit_scale(distance) + w2 * unit_scale(sharpness)
    return int(np.argmax(score))


class AdaptiveRandom(Algorithm):
    """Adaptive random search with the paper's two strategies (see the module docstring)."""

    name = "ar"
    PARAMS = {"k": 30, "w1": 0.5, "w2": 0.5}

    @classmethod
    def check_params(cls, p: dict[str, Any]) -> str | None:
        if p["k"] < 1:
            return f"k: must be at least 1, got {p['k']}"
        for w in ("w1", "w2"):
            if p[w] < 0:
                return f"{w}: must be zero or more, got {p[w]:g}"
        return None

    def __init__(self, space, seed: int, params=None, batch: int = 1) -> None:
        super().__init__(space, seed, params, batch)
        self._ref = np.zeros((0, space.feature_dim))   # features of evaluated (and pending) inputs
        self.last_pick: dict[str, Any] | None = None     # the latest candidates and their scores

    # -- reference set -------------------------------------------------------------------------
    def _add_ref(self, features: np.ndarray) -> None:
        self._ref = np.vstack([self._ref, features[None, :]])

    @property
    def reference(self) -> np.ndarray:
        """Features of every input evaluated or being evaluated (what distances are measured to)."""
        return self._ref

    # -- scoring -------------------------------------------------------------------------------
    def nearest(self, features: np.ndarray) -> np.ndarray:
        """Distance (RMS over genes) from each row of `features` to the nearest reference input (inf if none)."""
        f = np.atleast_2d(features)
        if len(self._ref) == 0:
            return np.full(len(f), math.inf)
        d2 = np.min(((f[:, None, :] - self._ref[None, :, :]) ** 2).sum(axis=2), axis=1)
        return np.sqrt(d2 / max(self.space.units, 1.0))

    def choose(self, features: np.ndarray, sharpness: np.ndarray) -> tuple[int, np.ndarray]:
        """Pick among candidates by their features and sharpness (as `build` returns them):
        (index, distances) as scored by w1, w2."""
        dist = self.nearest(features)
        return ar_select(dist, sharpness, self.params["w1"], self.params["w2"]), dist

    # -- building candidates -------------------------------------------------------------------
    def build(self) -> tuple[np.ndarray, np.ndarray, float]:
        """One candidate vector, its items picked one at a time among k options each, with its
        features and sharpness (those of space.features and space.walk: the last state is the
        vector's decoding, the blocks' chosen features are its features)."""
        sp, k = self.space, self.params["k"]
        w1, w2 = self.params["w1"], self.params["w2"]
        x = sp.sample_vector(self.rng)
        st = sp.start()
        ref = self._ref
        acc = np.zeros(len(ref))             # squared feature distance to each reference, blocks so far
        chosen: list = []                    # each block's features, as picked
        for b in range(sp.blocks):
            cols = sp._block_cols[b]
            is_slot = b < sp.slots
            if is_slot and st.ended:
                st = st.copy()
                st.cmds.append("END")
                fb = sp.block_features(st, b, x)
                chosen.append(fb)
                acc = acc + ((ref[:, sp._feat_slices[b]] - fb) ** 2).sum(axis=1) if len(ref) else acc
                continue
            if len(cols) == 0 or k == 1 or (w1 == 0 and w2 == 0):
                if is_slot:
                    st = sp.step(st, b, x)
                fb = sp.block_features(st, b, x)
                chosen.append(fb)
                acc = acc + ((ref[:, sp._feat_slices[b]] - fb) ** 2).sum(axis=1) if len(ref) else acc
                continue
            options = self.rng.random((k, len(cols)))
            states, feats, xs = [], [], []
            for o in range(k):
                xo = x.copy()
                xo[cols] = options[o]
                so = sp.step(st, b, xo) if is_slot else st
                states.append(so)
                feats.append(sp.slot_features(so, b) if is_slot else sp.block_features(so, b, xo))
                xs.append(xo)
            feats_a = np.array(feats)
            if len(ref):
                d2 = acc[None, :] + ((feats_a[:, None, :] - ref[None, :, sp._feat_slices[b]]) ** 2).sum(axis=2)
                dist = np.sqrt(np.min(d2, axis=1))
            else:
                d2 = np.zeros((k, 0))
                dist = np.zeros(k)
            sharp = np.array([so.sharpness for so in states]) if is_slot else np.zeros(k)
            o = ar_select(dist, sharp, w1, w2)
            x, st = xs[o], states[o]
            chosen.append(feats_a[o])
            acc = d2[o] if len(ref) else acc
        features = np.concatenate(chosen) if chosen else np.zeros(0)
        return x, features, st.sharpness

    def _ask(self, n: int) -> list[tuple[Input, Any]]:
        out = []
        for _ in range(n):
            built = [self.build() for _ in range(self.params["k"])]
            candidates = [b[0] for b in built]
            feats = np.array([b[1] for b in built])
            sharp = np.array([b[2] for b in built])
            i, dist = self.choose(feats, sharp)
            x = candidates[i]
            self.last_pick = {"candidates": candidates, "distance": dist, "sharpness": sharp, "chosen": i}
            self._add_ref(feats[i])                  # later picks (this batch too) keep away from it
            out.append((self.space.decode(x), True))
        return out

    def _tell(self, inp: Input, token: Any, value: float | None) -> None:
        if token is None:                             # an input AR did not propose: it is evaluated too
            self._add_ref(self.space.features(inp))
