"""The change of a candidate's mean from a baseline's, in percent of the baseline's, with its confidence interval.

`percent_change(baseline, candidate)` gives 100 (mean(c) / mean(b) - 1) and a confidence interval
for it that holds from 2 values per side up:

* **Fieller's interval** for the ratio of two independent means (Fieller 1954, "Some problems in
  interval estimation", J. R. Stat. Soc. B 16(2); the form for independent samples with unequal
  variances): every ratio r with (mean(c) - r mean(b))^2 <= q^2 (var(c)/n_c + r^2 var(b)/n_b),
  q the two-sided quantile of Student's t at the Welch-Satterthwaite degrees of freedom of
  mean(c) - mean(b). That df makes it agree with Welch's test exactly: the interval holds 0 %
  if and only if Welch's p >= 1 - level. Unlike dividing Welch's interval for the difference by the
  baseline's mean, it carries the baseline mean's own uncertainty (and reduces to exactly that when
  the baseline has no spread). It is unbounded when the baseline mean is not itself distinguishable
  from 0 (never, for energies); then lo and hi are None;
* **exact** when the flights are deterministic (the built-in autopilots: one flight per side tells
  all): the interval is the single value, and there is no p;
* with a side of fewer than 2 values otherwise, there is no interval (the noise is not measured).

`a12` is the candidate's Vargha-Delaney A12 against the baseline (P(candidate > baseline)); `p`
Welch's two-sided p-value of the difference of the means.
"""
from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass
from typing import Any, Sequence

from harness.campaigns.stats.compare import a12 as _a12
from harness.campaigns.stats.compare import welch, welch_df
from harness.campaigns.stats.distributions import t_ppf

LEVEL = 0.95        # the confidence of every interval


@dataclass(frozen=True)
class Change:
    """100 (mean(c) / mean(b) - 1), its interval [lo, hi] (None: none), Welch's p, A12, and the method's name."""

    pct: float
    lo: float | None
    hi: float | None
    p: float | None
    a12: float
    method: str          # "exact", "Fieller", "no spread", "too few flights", "unbounded"
    level: float = LEVEL

    @property
    def has_interval(self) -> bool:
        return self.lo is not None and self.hi is not None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def fieller(baseline: Sequence[float], candidate: Sequence[float], level: float = LEVEL) -> tuple[float, float] | None:
    """Fieller's `level` interval for mean(candidate) / mean(baseline) (independent samples, unequal
    variances, Welch-Satterthwaite df of the difference); None when it is unbounded."""
    nb, nc = len(baseline), len(candidate)
    mb, mc = statistics.fmean(baseline), statistics.fmean(candidate)
    vb, vc = statistics.variance(baseline), statistics.variance(candidate)
    df = welch_df(vb, nb, vc, nc)
    if df is None:                                    # no spread: the ratio itself
        return mc / mb, mc / mb
    q = t_ppf(1.0 - (1.0 - level) / 2.0, df)
    sb, sc = vb / nb, vc / nc
    a = mb * mb - q * q * sb
    b = -2.0 * mc * mb
    c = mc * mc - q * q * sc
    if a <= 0.0:
        return None
    disc = b * b - 4.0 * a * c
    root = math.sqrt(max(disc, 0.0))
    return (-b - root) / (2.0 * a), (-b + root) / (2.0 * a)


def percent_change(baseline: Sequence[float], candidate: Sequence[float], *, exact: bool = False,
                   level: float = LEVEL) -> Change:
    """The candidate's change from the baseline in percent, with its interval (module doc); both need values."""
    if not baseline or not candidate:
        raise ValueError(f"percent_change: both sides need values, got {len(baseline)} and {len(candidate)}")
    mb, mc = statistics.fmean(baseline), statistics.fmean(candidate)
    if mb == 0.0:
        raise ValueError("percent_change: the baseline's mean is 0")
    pct = 100.0 * (mc / mb - 1.0)
    a = _a12(candidate, baseline)
    if exact:
        return Change(pct, pct, pct, None, a, "exact", level)
    if len(baseline) < 2 or len(candidate) < 2:
        return Change(pct, None, None, None, a, "too few flights", level)
    w = welch(baseline, candidate)
    if w.df is None:
        return Change(pct, pct, pct, w.p, a, "no spread", level)
    ci = fieller(baseline, candidate, level)
    if ci is None:
        return Change(pct, None, None, w.p, a, "unbounded", level)
    return Change(pct, 100.0 * (ci[0] - 1.0), 100.0 * (ci[1] - 1.0), w.p, a, "Fieller", level)
