"""Bayesian ridge regression from running sums, as the `surrogate` search fits it.

Rows are never kept: `Moments` holds their sums (of f f', of f y, of y^2 and the row count), added to
as evaluations are told, so a fit costs O(F^3) however long the campaign. The model has no separate
intercept and no centring, y = f . w (a column that is 1 for every row is the intercept; the
surrogate's command one-hots are), so that it is exact for sums of rows: the sum of a mission's
items' predictions is the prediction of the sum of their features, and a total can be fitted as
one row. `fit(m, lam)` scales each column by its root mean square (a column that is always 0 gets
weight 0) and solves

    (Z'Z + lam I) w = Z'y,      Z'Z = sum f f' / (s s'),  Z'y = sum f y / s,

the ridge solution on the scaled rows. Read as Bayesian linear regression (a normal prior of
precision lam on the weights, noise variance s^2 estimated from the residuals), the weights'
posterior is normal with mean w and covariance s^2 (Z'Z + lam I)^-1: `Ridge.draws(rng, k)` samples
weight vectors from it, the spread the search's upper confidence bound is computed from.

`one_thread()` runs the linear algebra on one BLAS thread: a search shares the cores with its
autopilots, and OpenBLAS's threads, spinning on busy cores, made a 129 x 129 solve 60 times slower
here (47 ms instead of 0.75 ms at a load of 10).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def one_thread():
    """A context in which BLAS (numpy's linear algebra) uses one thread."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


@dataclass
class Moments:
    """Running sums of rows f (F columns) and their targets y: sum f f', sum f y, sum y^2, the count."""

    ff: np.ndarray
    fy: np.ndarray
    yy: float = 0.0
    n: int = 0

    @classmethod
    def empty(cls, k: int) -> "Moments":
        """No rows yet, k columns."""
        return cls(np.zeros((k, k)), np.zeros(k))

    def add(self, F: np.ndarray, y) -> None:
        """Add rows F (n x k) with targets y (n)."""
        F = np.atleast_2d(np.asarray(F, dtype=float))
        y = np.asarray(y, dtype=float).reshape(-1)
        self.ff += F.T @ F
        self.fy += F.T @ y
        self.yy += float(y @ y)
        self.n += len(y)


@dataclass(frozen=True)
class Ridge:
    """A fitted ridge model: column scales, weights, and the weights' posterior factor."""

    scale: np.ndarray
    weights: np.ndarray
    post: np.ndarray          # P with P P' = the weights' posterior covariance (scaled units)

    def predict(self, F: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """Predictions for rows F (... x k); with weights (k x m) one column of predictions per weight vector."""
        return (np.asarray(F, dtype=float) / self.scale) @ (self.weights if weights is None else weights)

    def draws(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """k weight vectors (columns, k x ...) from the posterior: the mean first, then k - 1 samples."""
        eps = rng.standard_normal((len(self.weights), max(k - 1, 0)))
        return np.column_stack([self.weights, self.weights[:, None] + self.post @ eps])


def fit(m: Moments, lam: float) -> Ridge:
    """The ridge fit of the rows summed in m (module docstring); m needs at least one row."""
    n = float(m.n)
    rms = np.sqrt(np.maximum(np.diag(m.ff), 0.0) / n)
    live = rms > 1e-12
    k = len(rms)
    w = np.zeros(k)
    post = np.zeros((k, k))
    if live.any():
        s = rms[live]
        ZZ = m.ff[np.ix_(live, live)] / np.outer(s, s)
        Zy = m.fy[live] / s
        A = ZZ + lam * np.eye(int(live.sum()))
        L = np.linalg.cholesky(A)                       # A is positive definite: lam > 0
        wl = np.linalg.solve(L.T, np.linalg.solve(L, Zy))
        rss = max(m.yy - 2.0 * wl @ Zy + wl @ ZZ @ wl, 0.0)
        s2 = rss / max(n - 1.0, 1.0)
        w[live] = wl
        idx = np.flatnonzero(live)
        post[np.ix_(idx, idx)] = np.sqrt(s2) * np.linalg.solve(L, np.eye(len(L))).T   # L^-T: (L^-T)(L^-1) = A^-1
    return Ridge(np.where(live, rms, np.inf), w, post)
