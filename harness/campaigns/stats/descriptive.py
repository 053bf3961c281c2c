"""Descriptive statistics for the fidelity figures: percentiles, error summaries, Spearman (dependency-free).

Everything here takes plain lists of floats (non-finite values are the caller's to drop) so the
figures can be checked by hand in the tests:

* `percentile(xs, q)`: linear interpolation between closest ranks (numpy's default, "type 7"):
  the q-th percentile of sorted x_0..x_{n-1} is x_h interpolated at h = (n - 1) q / 100;
* `ErrorSummary.of(errors)`: median, 90th percentile and max of the absolute errors, plus the
  signed mean and median (the sign says which way a model is off);
* `ranks(xs)`: 1-based ranks with ties given their average rank;
* `spearman(xs, ys)`: Pearson's correlation of those ranks (the tie-corrected Spearman rho);
  None when it is undefined (fewer than 2 pairs, or one side constant);
* `iqr(xs)`: the quartiles (25th and 75th percentiles, as `percentile`);
* `mean_ci(xs, level)`: Student's t interval of the mean, mean +- t(1 - (1 - level) / 2, n - 1) s / sqrt(n)
  (the 95 % band of a best-so-far curve over seeds); None for fewer than 2 values.
"""
from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass
from typing import Any, Sequence


def percentile(xs: Sequence[float], q: float) -> float | None:
    """The q-th percentile (0..100) by linear interpolation between closest ranks; None for no values."""
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"q: a percentile is in 0..100, got {q}")
    v = sorted(float(x) for x in xs)
    if not v:
        return None
    h = (len(v) - 1) * q / 100.0
    lo = math.floor(h)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (h - lo) * (v[hi] - v[lo])


def median(xs: Sequence[float]) -> float | None:
    """The median (the 50th percentile); None for no values."""
    return percentile(xs, 50.0)


def iqr(xs: Sequence[float]) -> tuple[float, float] | None:
    """The first and third quartiles (25th, 75th percentiles); None for no values."""
    if not len(xs):
        return None
    return percentile(xs, 25.0), percentile(xs, 75.0)


def mean_ci(xs: Sequence[float], level: float = 0.95) -> tuple[float, float] | None:
    """Student's t `level` interval of the mean of xs; None for fewer than 2 values (the interval is the mean
    itself when they are all equal)."""
    from harness.campaigns.stats.distributions import t_ppf

    v = [float(x) for x in xs]
    if len(v) < 2:
        return None
    m, s = statistics.fmean(v), statistics.stdev(v)
    h = t_ppf(1.0 - (1.0 - level) / 2.0, len(v) - 1) * s / math.sqrt(len(v))
    return m - h, m + h


def mean_std(xs: Sequence[float]) -> tuple[float | None, float | None]:
    """(mean, sample standard deviation) of xs: (None, None) for none, std None for a single value."""
    v = [float(x) for x in xs]
    if not v:
        return None, None
    return statistics.fmean(v), (statistics.stdev(v) if len(v) > 1 else None)


@dataclass(frozen=True)
class ErrorSummary:
    """How large a set of signed errors is: |error| median / p90 / max and the signed mean / median."""

    n: int
    median_abs: float | None
    p90_abs: float | None
    max_abs: float | None
    mean: float | None
    median: float | None

    @classmethod
    def of(cls, errors: Sequence[float]) -> "ErrorSummary":
        """The summary of these signed errors (all None when there are none)."""
        e = [float(x) for x in errors]
        a = [abs(x) for x in e]
        return cls(len(e), median(a), percentile(a, 90.0), max(a) if a else None,
                   statistics.fmean(e) if e else None, median(e))

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def ranks(xs: Sequence[float]) -> list[float]:
    """1-based ranks of xs in ascending order; tied values all get the mean of the ranks they span."""
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    out = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        r = (i + j) / 2.0 + 1.0
        for k in range(i, j + 1):
            out[order[k]] = r
        i = j + 1
    return out


def pearson(xs: Sequence[float], ys: Sequence[float]) -> float | None:
    """Pearson's correlation coefficient; None for fewer than 2 pairs or a constant side."""
    if len(xs) != len(ys):
        raise ValueError(f"pearson: {len(xs)} x values but {len(ys)} y values")
    n = len(xs)
    if n < 2:
        return None
    mx, my = math.fsum(xs) / n, math.fsum(ys) / n
    sxy = math.fsum((x - mx) * (y - my) for x, y in zip(xs, ys))
    sxx = math.fsum((x - mx) ** 2 for x in xs)
    syy = math.fsum((y - my) ** 2 for y in ys)
    if sxx == 0.0 or syy == 0.0:
        return None
    return max(-1.0, min(1.0, sxy / math.sqrt(sxx * syy)))


def spearman(xs: Sequence[float], ys: Sequence[float]) -> float | None:
    """Spearman's rank correlation with ties (Pearson of average ranks); None when undefined."""
    if len(xs) != len(ys):
        raise ValueError(f"spearman: {len(xs)} x values but {len(ys)} y values")
    return pearson(ranks(xs), ranks(ys))
