"""Comparing search algorithms over seeds: the statistics of `cpsdiff report` and `make compare`.

An algorithm's campaigns (one per seed) are its trials; what is compared is each campaign's
best-so-far Diff at a budget n (the best Diff within its first n evaluations; a campaign without any
Diff by then counts 0, the worst), at every budget of `budgets` (10, 30, 100, 1,000) some campaign
reached. With harness/campaigns/stats/ (each method checked against scipy's values in tests/test_stats.py):

* per algorithm and budget: the campaigns that reached it, the mean of their best with Student's t
  95 % interval, the median and the quartiles (IQR, percentiles by linear interpolation);
* each algorithm against the baseline (random) and every pair of algorithms, at each budget: the
  Mann-Whitney U test (two-sided; exact for small samples without ties, else the normal
  approximation with tie and continuity corrections) and the Vargha-Delaney A12 of the first
  against the second (P(X > Y) + P(X = Y) / 2; 0.5 no effect; 0.56 / 0.64 / 0.71 small / medium /
  large), the p-values Holm-corrected within each budget's family: the k - 1 comparisons against
  the baseline are one family, the k (k - 1) / 2 pairs another;
* evaluations to reach a target Diff (default: the baseline's mean best at the largest budget its
  campaigns reached): per campaign the first n whose best-so-far is at or above the target, per
  algorithm how many campaigns reached it and the median n (a campaign that never did counts as
  later than any, so the median exists while at least half reached it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from harness.campaigns.stats import a12, a12_magnitude, holm, iqr, mann_whitney, mean_ci, median

BUDGETS = (10, 30, 100, 1000)
BASELINE = "random"
LEVEL = 0.95


@dataclass(frozen=True)
class Versus:
    """One algorithm's best-so-far at a budget against another's: U (of the first), p, Holm's p, A12."""

    first: str
    second: str
    budget: int
    n_first: int
    n_second: int
    u: float
    p: float
    p_holm: float
    a12: float
    method: str

    @property
    def magnitude(self) -> str:
        """Vargha and Delaney's word for the effect (negligible, small, medium, large)."""
        return a12_magnitude(self.a12)


@dataclass(frozen=True)
class AtBudget:
    """One algorithm's best-so-far at one budget over the campaigns that reached it (fractions)."""

    label: str
    budget: int
    n: int
    of: int
    mean: float
    median: float
    q1: float
    q3: float
    ci: tuple[float, float] | None
    versus_baseline: Versus | None = None


@dataclass(frozen=True)
class Reach:
    """How soon an algorithm's campaigns reached the target Diff: per campaign the evaluations (None: never)."""

    label: str
    target: float
    evaluations: tuple[int | None, ...]
    lengths: tuple[int, ...]

    @property
    def reached(self) -> int:
        return sum(1 for e in self.evaluations if e is not None)

    @property
    def median(self) -> float | None:
        """The median evaluations to the target, a campaign that never reached it counting as later than
        any; None when fewer than half reached it."""
        v = sorted(math.inf if e is None else float(e) for e in self.evaluations)
        if not v:
            return None
        k = len(v) // 2
        m = v[k] if len(v) % 2 else (v[k - 1] + v[k]) / 2.0
        return None if math.isinf(m) else m


@dataclass
class Comparison:
    """The whole comparison: per algorithm and budget, against the baseline, pairwise, evaluations to a target."""

    budgets: list[int]
    rows: list[AtBudget]
    pairwise: list[Versus]
    baseline: str | None
    target: float | None
    target_how: str
    reach: list[Reach] = field(default_factory=list)

    def at(self, label: str, budget: int) -> AtBudget | None:
        """The row of one algorithm at one budget, if it reached it."""
        return next((r for r in self.rows if r.label == label and r.budget == budget), None)

    def versus(self, first: str, second: str, budget: int) -> Versus | None:
        """The pairwise comparison of two algorithms at a budget (either order; A12 of `first`)."""
        for v in self.pairwise:
            if v.budget == budget and (v.first, v.second) == (first, second):
                return v
            if v.budget == budget and (v.first, v.second) == (second, first):
                return Versus(first, second, budget, v.n_second, v.n_first, v.n_first * v.n_second - v.u, v.p,
                              v.p_holm, 1.0 - v.a12, v.method)
        return None


def value_at(curve: np.ndarray, n: int) -> float | None:
    """A best-so-far curve's value at budget n (0 when no Diff yet), None when the campaign is shorter."""
    if len(curve) < n:
        return None
    v = float(curve[n - 1])
    return 0.0 if math.isnan(v) else v


def _versus(first: str, second: str, n: int, x: list[float], y: list[float]) -> tuple[str, str, int, int, int, float,
                                                                                       float, float, str]:
    mw = mann_whitney(x, y)
    return first, second, n, len(x), len(y), mw.u, mw.p, a12(x, y), mw.method


def _holm_family(raw: list[tuple]) -> list[Versus]:
    adjusted = holm([r[6] for r in raw])
    return [Versus(*r[:7], p_holm=ph, a12=r[7], method=r[8]) for r, ph in zip(raw, adjusted)]


def evaluations_to(curve: np.ndarray, target: float) -> int | None:
    """The first n whose best-so-far is at or above target (None: never within the campaign)."""
    hit = np.flatnonzero(np.nan_to_num(np.asarray(curve, dtype=float), nan=-math.inf) >= target)
    return int(hit[0]) + 1 if len(hit) else None


def compare(curves: Mapping[str, Sequence[np.ndarray]], budgets: Sequence[int] = BUDGETS,
            baseline: str | None = BASELINE, target: float | None = None) -> Comparison:
    """The comparison of algorithms (label -> each campaign's best-so-far curve, fractions) (module docstring).

    `baseline`: the label the others are tested against (None, or a label not present: no such family);
    `target`: the Diff to reach (fraction; default the baseline's mean best at its largest budget).
    """
    labels = list(curves)
    longest = max((len(cv) for cs in curves.values() for cv in cs), default=0)
    points = sorted({int(n) for n in budgets if 0 < int(n) <= longest})
    if baseline not in curves:
        baseline = None
    values: dict[tuple[str, int], list[float]] = {}
    for label in labels:
        for n in points:
            vs = [v for cv in curves[label] if (v := value_at(cv, n)) is not None]
            if vs:
                values[(label, n)] = vs
    pairwise: list[Versus] = []
    against: dict[tuple[str, int], Versus] = {}
    for n in points:
        here = [lb for lb in labels if (lb, n) in values]
        raw = [_versus(a, b, n, values[(a, n)], values[(b, n)]) for i, a in enumerate(here) for b in here[i + 1:]]
        pairwise += _holm_family(raw)
        if baseline is not None and baseline in here:
            raw = [_versus(lb, baseline, n, values[(lb, n)], values[(baseline, n)]) for lb in here if lb != baseline]
            for v in _holm_family(raw):
                against[(v.first, n)] = v
    rows = []
    for label in labels:
        for n in points:
            vs = values.get((label, n))
            if not vs:
                continue
            q = iqr(vs)
            rows.append(AtBudget(label, n, len(vs), len(curves[label]), float(np.mean(vs)), median(vs), q[0], q[1],
                                 mean_ci(vs, LEVEL), against.get((label, n))))
    how = "given"
    if target is None and baseline is not None:
        reached = [n for n in points if (baseline, n) in values]
        if reached:
            top = reached[-1]
            vs = values[(baseline, top)]
            target = float(np.mean(vs))
            how = (f"{baseline}'s mean best at {top} evaluations"
                   + (f" ({len(vs)} of {len(curves[baseline])} campaigns)" if len(vs) < len(curves[baseline]) else ""))
    reach = []
    if target is not None:
        for label in labels:
            reach.append(Reach(label, target, tuple(evaluations_to(cv, target) for cv in curves[label]),
                               tuple(len(cv) for cv in curves[label])))
    return Comparison(points, rows, pairwise, baseline, target, how if target is not None else "", reach)


def band(curves: Sequence[np.ndarray], level: float = LEVEL) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per evaluation i: the mean best-so-far over the campaigns that reached i, and its t interval (lo, hi;
    NaN where fewer than 2 did), and how many did: the best-so-far figure's line and 95 % band."""
    n = max((len(cv) for cv in curves), default=0)
    mean, lo, hi, count = (np.full(n, np.nan) for _ in range(4))
    for i in range(n):
        vs = [0.0 if math.isnan(float(cv[i])) else float(cv[i]) for cv in curves if len(cv) > i]
        count[i] = len(vs)
        mean[i] = float(np.mean(vs))
        ci = mean_ci(vs, level)
        if ci is not None:
            lo[i], hi[i] = ci
    return mean, lo, hi, count
