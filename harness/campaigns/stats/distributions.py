"""The two distributions the tests of harness/campaigns/stats/ need, dependency-free: Student's t and the normal.

* `t_cdf(x, df)`, `t_sf(x, df)`: Student's t with `df` degrees of freedom (any real df > 0, as
  Welch-Satterthwaite gives), through the regularised incomplete beta function
  I_x(a, b) = B(x; a, b) / B(a, b): P(T <= -|t|) = I_{df / (df + t^2)}(df / 2, 1 / 2) / 2. The
  continued fraction is the modified Lentz evaluation (Press et al., Numerical Recipes, 3rd ed.,
  section 6.4), good to about 1e-14 relative;
* `t_ppf(q, df)`: its quantile, by bisection on the cdf (monotone) to the last bit;
* `norm_cdf(x)`, `norm_sf(x)`: the standard normal through math.erfc.

Checked against scipy.stats.t / scipy.stats.norm in tests/test_stats.py (values written down there).
"""
from __future__ import annotations

import math

_EPS = 1e-16
_TINY = 1e-300
_MAX_ITER = 10_000


def _beta_cf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz), for x < (a + 1) / (a + b + 2)."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > _TINY else _TINY)
    h = d
    for m in range(1, _MAX_ITER):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = 1.0 + aa / c
        c = c if abs(c) > _TINY else _TINY
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = 1.0 + aa / c
        c = c if abs(c) > _TINY else _TINY
        step = d * c
        h *= step
        if abs(step - 1.0) < _EPS:
            return h
    return h                                    # not reached for the a, b of Student's t


def betainc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b), for a, b > 0 and 0 <= x <= 1."""
    if not (a > 0 and b > 0):
        raise ValueError(f"betainc: a and b must be positive, got {a}, {b}")
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"betainc: x must be in 0..1, got {x}")
    if x == 0.0 or x == 1.0:
        return x
    ln_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(ln_front) * _beta_cf(a, b, x) / a
    return 1.0 - math.exp(ln_front) * _beta_cf(b, a, 1.0 - x) / b


def _check_df(df: float) -> None:
    if not (df > 0 and not math.isnan(df)):
        raise ValueError(f"degrees of freedom must be positive, got {df}")


def t_sf(x: float, df: float) -> float:
    """P(T > x) for Student's t with `df` degrees of freedom (df may be inf: the normal)."""
    _check_df(df)
    if math.isinf(df):
        return norm_sf(x)
    if math.isinf(x):
        return 0.0 if x > 0 else 1.0
    tail = 0.5 * betainc(df / 2.0, 0.5, df / (df + x * x))   # P(T > |x|)
    return tail if x > 0 else 1.0 - tail


def t_cdf(x: float, df: float) -> float:
    """P(T <= x) for Student's t with `df` degrees of freedom."""
    return t_sf(-x, df)


def t_ppf(q: float, df: float) -> float:
    """The q-quantile of Student's t (t_cdf(t_ppf(q, df), df) == q), by bisection on the cdf."""
    _check_df(df)
    if not 0.0 < q < 1.0:
        raise ValueError(f"t_ppf: q must be in (0, 1), got {q}")
    if q == 0.5:
        return 0.0
    if q < 0.5:
        return -t_ppf(1.0 - q, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < q:                    # bracket: the cdf is increasing
        lo, hi = hi, hi * 2.0
        if hi > 1e300:
            return math.inf
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if t_cdf(mid, df) < q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def norm_sf(x: float) -> float:
    """P(Z > x) for the standard normal."""
    return 0.5 * math.erfc(x / math.sqrt(2.0))


def norm_cdf(x: float) -> float:
    """P(Z <= x) for the standard normal."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))
