"""Two samples compared: Welch's t test, the Mann-Whitney U test, Vargha-Delaney A12, Holm's correction.

Used by the regression check (harness/campaigns/check.py) and by comparisons of search algorithms
over seeds; every function takes plain sequences of floats. Methods and references:

* `welch(x, y)`: Welch's unequal-variances t test of mean(y) - mean(x) (Welch 1947, "The
  generalization of Student's problem when several different population variances are involved",
  Biometrika 34), Welch-Satterthwaite degrees of freedom, two-sided p;
* `mann_whitney(x, y)`: Mann and Whitney (1947); U of `x` (the number of pairs with x > y, ties
  counting one half), two-sided p exact (the permutation distribution of U) when there are no ties
  and the smaller sample has at most EXACT_MAX values, else the normal approximation with the tie
  correction and a continuity correction (scipy.stats.mannwhitneyu's method="auto");
* `a12(x, y)`: Vargha and Delaney (2000), "A critique and improvement of the CL common language
  effect size statistics of McGraw and Wong", J. Educ. Behav. Stat. 25(2): P(X > Y) + P(X = Y) / 2,
  0.5 no effect; 0.56 / 0.64 / 0.71 the small / medium / large thresholds (A12 = U / (m n));
* `holm(ps)`: Holm (1979), "A simple sequentially rejective multiple test procedure", Scand. J.
  Stat. 6: step-down adjusted p-values controlling the family-wise error rate.

Checked against scipy 1.17's values in tests/test_stats.py.
"""
from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any, Sequence

from harness.campaigns.stats.descriptive import ranks
from harness.campaigns.stats.distributions import norm_sf, t_sf

EXACT_MAX = 8       # mann_whitney: the exact distribution when the smaller sample has at most this many values


@dataclass(frozen=True)
class Welch:
    """Welch's t test of mean(y) - mean(x): the difference, its standard error, t, df and the two-sided p.

    With no spread on either side (se 0) t is infinite (or 0 / 0: no difference) and df None:
    p is 0 when the means differ and 1 when they are equal.
    """

    diff: float
    se: float
    t: float
    df: float | None
    p: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _var(xs: Sequence[float]) -> float:
    return statistics.variance(xs) if len(xs) > 1 else 0.0


def welch_df(vx: float, nx: int, vy: float, ny: int) -> float | None:
    """Welch-Satterthwaite degrees of freedom of mean(y) - mean(x) from the sample variances; None when both are 0."""
    a, b = vx / nx, vy / ny
    if a + b == 0.0:
        return None
    return (a + b) ** 2 / (a * a / (nx - 1) + b * b / (ny - 1))


def welch(x: Sequence[float], y: Sequence[float]) -> Welch:
    """Welch's t test of mean(y) - mean(x); each sample needs at least 2 values."""
    if len(x) < 2 or len(y) < 2:
        raise ValueError(f"welch: each sample needs at least 2 values, got {len(x)} and {len(y)}")
    mx, my = statistics.fmean(x), statistics.fmean(y)
    vx, vy = _var(x), _var(y)
    diff = my - mx
    se = math.sqrt(vx / len(x) + vy / len(y))
    df = welch_df(vx, len(x), vy, len(y))
    if se == 0.0 or df is None:
        return Welch(diff, 0.0, 0.0 if diff == 0 else math.copysign(math.inf, diff), None, 1.0 if diff == 0 else 0.0)
    t = diff / se
    return Welch(diff, se, t, df, min(1.0, 2.0 * t_sf(abs(t), df)))


@dataclass(frozen=True)
class MannWhitney:
    """The Mann-Whitney U of x (pairs with x > y, ties one half), its two-sided p, and how p was found."""

    u: float
    p: float
    method: str          # "exact" or "asymptotic"

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@lru_cache(maxsize=256)
def _u_counts(m: int, n: int) -> tuple[int, ...]:
    """How many of the C(m + n, m) orderings of two samples (no ties) give U = 0, 1, ..., m n."""
    if m == 0 or n == 0:
        return (1,)
    a, b = _u_counts(m - 1, n), _u_counts(m, n - 1)      # the largest value is from x (adds n) or from y
    out = [0] * (m * n + 1)
    for u, c in enumerate(b):
        out[u] += c
    for u, c in enumerate(a):
        out[u + n] += c
    return tuple(out)


def mann_whitney(x: Sequence[float], y: Sequence[float]) -> MannWhitney:
    """The two-sided Mann-Whitney U test of x against y (U of x)."""
    m, n = len(x), len(y)
    if m == 0 or n == 0:
        raise ValueError(f"mann_whitney: both samples need values, got {m} and {n}")
    r = ranks(list(x) + list(y))
    u = sum(r[:m]) - m * (m + 1) / 2.0
    ties = len(set(r)) < len(r)
    if not ties and min(m, n) <= EXACT_MAX:
        counts = _u_counts(m, n)
        total = math.comb(m + n, m)
        k = int(round(u))
        le = sum(counts[:k + 1]) / total
        ge = sum(counts[k:]) / total
        return MannWhitney(u, min(1.0, 2.0 * min(le, ge)), "exact")
    mu = m * n / 2.0
    tie_sum = 0.0
    for v in set(r):
        t = r.count(v)
        tie_sum += t ** 3 - t
    big = m + n
    var = m * n / 12.0 * ((big + 1) - tie_sum / (big * (big - 1)))
    if var <= 0.0:                                   # every value tied: no evidence either way
        return MannWhitney(u, 1.0, "asymptotic")
    z = (abs(u - mu) - 0.5) / math.sqrt(var)
    return MannWhitney(u, 1.0 if z <= 0.0 else min(1.0, 2.0 * norm_sf(z)), "asymptotic")


def a12(x: Sequence[float], y: Sequence[float]) -> float:
    """Vargha-Delaney A12: P(X > Y) + P(X = Y) / 2 over every pair (x from `x`, y from `y`)."""
    if not x or not y:
        raise ValueError(f"a12: both samples need values, got {len(x)} and {len(y)}")
    gt = sum(1 for a in x for b in y if a > b)
    eq = sum(1 for a in x for b in y if a == b)
    return (gt + 0.5 * eq) / (len(x) * len(y))


def a12_magnitude(a: float) -> str:
    """Vargha and Delaney's words for |A12 - 0.5|: negligible, small (0.56), medium (0.64), large (0.71)."""
    d = abs(a - 0.5)
    return "negligible" if d < 0.06 else "small" if d < 0.14 else "medium" if d < 0.21 else "large"


def holm(ps: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given (each compared with the family's alpha)."""
    m = len(ps)
    order = sorted(range(m), key=lambda i: ps[i])
    out = [0.0] * m
    running = 0.0
    for k, i in enumerate(order):
        running = max(running, min(1.0, (m - k) * ps[i]))
        out[i] = running
    return out
