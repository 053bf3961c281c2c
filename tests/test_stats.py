"""harness/campaigns/stats/: the distributions, tests, effect size and the percent-change interval against known values.

The reference values were computed with scipy 1.17.1 (scipy.stats.t, norm, ttest_ind(equal_var=False)
and its confidence_interval, mannwhitneyu) and statsmodels 0.14 (multipletests(method="holm")),
and are written down here: cpsdiff does not depend on either.
"""
from __future__ import annotations

import itertools
import math
import random

import pytest

from harness.campaigns.stats import (a12, a12_magnitude, betainc, fieller, holm, mann_whitney, norm_cdf, norm_sf,
                                     percent_change, t_cdf, t_ppf, t_sf, welch)

REL = 1e-12


@pytest.mark.parametrize("q, df, want", [(0.975, 4, 2.7764451051977934), (0.975, 2.0, 4.302652729749462),
                                         (0.975, 7.3, 2.345066736547703), (0.995, 1, 63.656741162871526)])
def test_t_quantiles_are_scipys(q, df, want):
    assert t_ppf(q, df) == pytest.approx(want, rel=REL)
    assert t_ppf(1 - q, df) == pytest.approx(-want, rel=REL)
    assert t_cdf(t_ppf(q, df), df) == pytest.approx(q, rel=REL)


@pytest.mark.parametrize("fn, x, df, want", [(t_sf, 2.0, 3.5, 0.06306926128795672), (t_sf, 0.3, 30, 0.3831230526421764),
                                             (t_cdf, -4.2, 2.2, 0.022095717991925008),
                                             (t_sf, 12.0, 1.5, 0.009021014637013932)])
def test_t_tails_are_scipys(fn, x, df, want):
    assert fn(x, df) == pytest.approx(want, rel=REL)


def test_normal_and_incomplete_beta():
    assert norm_sf(1.96) == pytest.approx(0.024997895148220435, rel=REL)
    assert norm_cdf(-3.1) == pytest.approx(0.0009676032132183563, rel=REL)
    assert betainc(2.0, 3.0, 0.4) == pytest.approx(0.5248, rel=REL)          # 1 - sum_{k<2} C(4,k) .4^k .6^(4-k)
    assert t_sf(1.0, math.inf) == pytest.approx(norm_sf(1.0), rel=REL)
    assert t_sf(0.0, 3) == 0.5


def test_welch_is_scipys():
    w = welch([1, 2, 3, 4], [2, 3, 5, 7])
    assert (w.t, w.p, w.df) == pytest.approx((1.364096585169425, 0.23272669004045568, 4.824272094820922), rel=REL)
    w = welch([300.13, 300.62, 300.62, 300.58, 300.49], [303.1, 303.4, 302.9, 303.3])
    assert (w.t, w.p, w.df) == pytest.approx((18.601652793574914, 9.117574113183632e-07, 6.333658320213905), rel=1e-9)
    flat = welch([5.0, 5.0], [5.0, 5.0])
    assert (flat.p, flat.df, flat.t) == (1.0, None, 0.0)
    assert welch([5.0, 5.0], [6.0, 6.0]).p == 0.0


@pytest.mark.parametrize("x, y, u, p", [([1, 2, 3], [4, 5, 6, 7], 0.0, 0.05714285714285714),
                                        ([1.1, 2.5, 3.7, 8.0, 9.1], [2.0, 4.4, 5.5, 6.1, 7.2, 10.3], 12.0,
                                         0.6623376623376623),
                                        ([1, 2, 2, 3, 5, 7, 8, 9, 9, 10], [2, 3, 4, 4, 6, 11, 12, 12, 13, 14, 15], 31.5,
                                         0.1044111430740654),
                                        (list(range(1, 20, 2)), [v + 0.5 for v in range(0, 30, 3)], 37.0,
                                         0.3447042220069576)])
def test_mann_whitney_is_scipys(x, y, u, p):
    r = mann_whitney(x, y)
    assert r.u == u
    assert r.p == pytest.approx(p, rel=1e-12)
    assert r.method == ("exact" if len(set(x + y)) == len(x + y) and min(len(x), len(y)) <= 8 else "asymptotic")


def test_mann_whitney_exact_distribution_is_the_permutations():
    """Every split of 7 distinct values into 3 and 4: the exact p is the share of splits at least as extreme."""
    vals = [0.5, 1.25, 2.0, 3.5, 4.0, 6.0, 9.0]
    us = [mann_whitney(list(c), [v for v in vals if v not in c]).u for c in itertools.combinations(vals, 3)]
    x, y = [0.5, 3.5, 9.0], [1.25, 2.0, 4.0, 6.0]
    r = mann_whitney(x, y)
    le = sum(u <= r.u for u in us) / len(us)
    ge = sum(u >= r.u for u in us) / len(us)
    assert r.p == pytest.approx(min(1.0, 2 * min(le, ge)), rel=REL)


def test_a12_is_u_over_mn_and_its_words():
    x, y = [1.1, 2.5, 3.7, 8.0, 9.1], [2.0, 4.4, 5.5, 6.1, 7.2, 10.3]
    assert a12(x, y) == mann_whitney(x, y).u / (len(x) * len(y)) == 0.4
    assert a12([2, 2], [2, 2]) == 0.5 and a12([3], [1, 2]) == 1.0 and a12([1], [2]) == 0.0
    assert [a12_magnitude(a) for a in (0.5, 0.57, 0.36, 0.75)] == ["negligible", "small", "medium", "large"]


def test_holm_is_statsmodels():
    assert holm([0.01, 0.04, 0.03, 0.2, 0.005]) == pytest.approx([0.04, 0.09, 0.09, 0.2, 0.025], rel=REL)
    assert holm([]) == [] and holm([0.7]) == [0.7]


def test_fieller_worked_example():
    """baseline 100, 102; candidate 105, 107: means 101, 106, variances 2, 2, Welch df 2, q = t(0.975, 2).

    r solves (106 - 101 r)^2 = q^2 (2/2 + r^2 2/2): (101^2 - q^2) r^2 - 2 106 101 r + 106^2 - q^2 = 0.
    """
    q = 4.302652729749462
    a, b, c = 101 ** 2 - q * q, -2 * 106 * 101, 106 ** 2 - q * q
    lo = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    hi = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert fieller([100, 102], [105, 107]) == pytest.approx((lo, hi), rel=1e-12)
    ch = percent_change([100, 102], [105, 107])
    assert (ch.lo, ch.hi) == pytest.approx((100 * (lo - 1), 100 * (hi - 1)), rel=1e-10)
    assert ch.pct == pytest.approx(100 * (106 / 101 - 1), rel=REL)
    assert ch.method == "Fieller" and ch.a12 == 1.0
    assert ch.p == pytest.approx(welch([100, 102], [105, 107]).p, rel=REL)
    for r in (lo, hi):                                    # on the boundary of the pivot's acceptance region
        assert (106 - 101 * r) ** 2 == pytest.approx(q * q * (1 + r * r), rel=1e-9)


def test_fieller_with_a_flat_baseline_is_welchs_interval_over_its_mean():
    """scipy: ttest_ind(c, b, equal_var=False).confidence_interval() / 300.5 with b constant."""
    ch = percent_change([300.5] * 3, [303.1, 303.4, 302.9, 303.3])
    assert (ch.lo, ch.hi) == pytest.approx((0.7727684572735242, 1.0075975992988628), rel=1e-9)
    assert ch.p == pytest.approx(0.00015604016377440086, rel=1e-9)


def test_fieller_agrees_with_welch_on_zero():
    """The interval holds 0 % exactly when Welch's p >= 0.05 (the same df), over many random samples."""
    rng = random.Random(7)
    for _ in range(300):
        nb, nc = rng.randint(2, 10), rng.randint(2, 10)
        shift = rng.choice([0.0, 0.002, 0.005, 0.02])
        b = [300 * (1 + rng.gauss(0, 0.003)) for _ in range(nb)]
        c = [300 * (1 + shift + rng.gauss(0, 0.003)) for _ in range(nc)]
        ch = percent_change(b, c)
        if abs(ch.p - 0.05) < 1e-9:
            continue
        assert (ch.lo <= 0.0 <= ch.hi) == (ch.p >= 0.05)
        assert ch.lo <= ch.pct <= ch.hi


def test_percent_change_small_samples():
    ex = percent_change([200.0], [202.0], exact=True)
    assert (ex.pct, ex.lo, ex.hi, ex.p, ex.method) == (pytest.approx(1.0), pytest.approx(1.0), pytest.approx(1.0),
                                                        None, "exact")
    same = percent_change([250.0], [250.0], exact=True)
    assert same.pct == 0.0 and same.lo == same.hi == 0.0 and same.a12 == 0.5
    few = percent_change([200.0], [202.0, 203.0])
    assert few.lo is None and few.hi is None and few.method == "too few flights"
    flat = percent_change([200.0, 200.0], [202.0, 202.0])
    assert flat.lo == flat.hi == pytest.approx(1.0) and flat.method == "no spread" and flat.p == 0.0
