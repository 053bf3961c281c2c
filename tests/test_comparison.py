"""Comparing algorithms over seeds (harness/analysis/comparison.py) against known values, and in the report.

The reference values were computed with scipy 1.17.1 (scipy.stats.mannwhitneyu, two-sided, its
default method; t.interval; numpy.percentile) and are written down here: cpsdiff does not depend on
scipy. Holm's adjusted p-values are worked out by hand from them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.analysis import report
from harness.analysis.comparison import band, compare, evaluations_to
from harness.model import Command, Evaluation, Input, Mission, MissionItem, RunResult, Status
from harness.campaigns.store import Store

# the best Diff at 100 of ten seeds of two algorithms and of random
X = [0.412, 0.398, 0.445, 0.431, 0.377, 0.402, 0.459, 0.421, 0.389, 0.436]
Z = [0.351, 0.402, 0.366, 0.391, 0.344, 0.388, 0.379, 0.360, 0.397, 0.371]      # 0.402 ties one of X
RANDOM = [0.333, 0.361, 0.342, 0.395, 0.352, 0.318, 0.371, 0.349, 0.404, 0.338]
P_X_RANDOM = 0.0010079762403767444          # scipy: U = 94
P_Z_RANDOM = 0.1122755059805569             # U = 71.5 (no ties with random, but asymptotic: n > 8)
P_X_Z = 0.002487538658093602                # U = 90.5 (a tie)


def flat(v: float, n: int = 100) -> np.ndarray:
    """A best-so-far curve that is `v` from its first evaluation on."""
    return np.full(n, v)


def test_a_fixed_pair_of_samples_has_scipys_u_p_and_a12():
    comp = compare({"random": [flat(v) for v in RANDOM], "x": [flat(v) for v in X], "z": [flat(v) for v in Z]},
                   budgets=(100,))
    assert comp.budgets == [100] and comp.baseline == "random"
    x = comp.at("x", 100)
    v = x.versus_baseline
    assert (v.first, v.second, v.u, v.a12, v.magnitude) == ("x", "random", 94.0, 0.94, "large")
    assert v.p == pytest.approx(P_X_RANDOM, rel=1e-12) and v.method == "asymptotic"
    # Holm over the two comparisons against random: 2 p_x, then max(that, p_z)
    assert v.p_holm == pytest.approx(2 * P_X_RANDOM, rel=1e-12)
    assert comp.at("z", 100).versus_baseline.p_holm == pytest.approx(P_Z_RANDOM, rel=1e-12)
    assert comp.at("z", 100).versus_baseline.u == 71.5
    # the mean with Student's t interval, the median and the quartiles of x
    assert x.mean == pytest.approx(np.mean(X), rel=1e-12) and x.median == pytest.approx(0.4165, rel=1e-12)
    assert (x.q1, x.q3) == pytest.approx((0.399, 0.43475), rel=1e-12)
    assert x.ci == pytest.approx((0.3983518713007377, 0.4356481286992623), rel=1e-12)
    # pairwise: the three pairs one family (3 p, 2 p, p in the order of the p-values)
    xz = comp.versus("x", "z", 100)
    assert (xz.u, xz.a12) == (90.5, 0.905) and xz.p == pytest.approx(P_X_Z, rel=1e-12)
    assert xz.p_holm == pytest.approx(2 * P_X_Z, rel=1e-12)
    assert comp.versus("random", "x", 100).p_holm == pytest.approx(3 * P_X_RANDOM, rel=1e-12)
    assert comp.versus("random", "x", 100).a12 == pytest.approx(0.06, abs=1e-15)
    assert comp.versus("z", "random", 100).p_holm == pytest.approx(P_Z_RANDOM, rel=1e-12)


def test_small_samples_are_exact():
    comp = compare({"random": [flat(v, 30) for v in (0.33, 0.36, 0.35, 0.40)],
                    "x": [flat(v, 30) for v in (0.41, 0.44, 0.39)]}, budgets=(10, 30))
    v = comp.at("x", 30).versus_baseline
    assert (v.u, v.method) == (11.0, "exact") and v.p == pytest.approx(0.11428571428571428, rel=1e-12)
    assert v.a12 == pytest.approx(11 / 12, rel=1e-15)


def test_budgets_reached_and_evaluations_to_a_target():
    up = np.array([0.1] * 5 + [0.3] * 20 + [0.5] * 75)         # reaches 0.3 at 6, 0.5 at 26
    never = np.full(100, 0.2)
    long = np.concatenate([np.full(999, 0.3), [0.6]])           # random at 1,000: its mean best there is 0.6
    comp = compare({"random": [never, long], "x": [up, up, never]}, budgets=(10, 30, 100, 1000))
    assert comp.budgets == [10, 30, 100, 1000]
    assert comp.at("random", 1000).n == 1 and comp.at("random", 1000).of == 2 and comp.at("x", 1000) is None
    assert comp.target == 0.6 and "1000" in comp.target_how and "1 of 2" in comp.target_how
    assert [r.reached for r in comp.reach] == [1, 0]
    given = compare({"random": [never], "x": [up, up, never]}, budgets=(100,), target=0.3)
    r = {x.label: x for x in given.reach}
    assert r["x"].evaluations == (6, 6, None) and r["x"].median == 6.0 and r["random"].median is None
    assert evaluations_to(up, 0.5) == 26 and evaluations_to(np.array([np.nan, 0.5]), 0.5) == 2
    # a campaign without any Diff yet counts 0 (the worst) at a budget
    nodiff = compare({"random": [np.full(10, np.nan), flat(0.2, 10)]}, budgets=(10,))
    assert nodiff.at("random", 10).mean == pytest.approx(0.1)


def test_the_band_is_the_t_interval_of_the_mean_per_evaluation():
    curves = [np.array([0.1, 0.2, 0.3]), np.array([0.3, 0.4, 0.5]), np.array([0.2, 0.3])]
    mean, lo, hi, count = band(curves)
    assert count.tolist() == [3, 3, 2] and mean[0] == pytest.approx(0.2) and mean[2] == pytest.approx(0.4)
    h = 4.302652729749462 * 0.1 / math.sqrt(3)                     # t(0.975, 2) s / sqrt(n), s = 0.1
    assert (lo[0], hi[0]) == pytest.approx((0.2 - h, 0.2 + h), rel=1e-12)
    one = band([np.array([0.1, 0.2])])
    assert np.isnan(one[1]).all()


def _ok(mah: float) -> RunResult:
    return RunResult(status=Status.OK, consumed_mah=mah, per_item_mah=[mah / 2, mah / 2], controller="x")


def test_the_report_compares_the_algorithms(tmp_path):
    """Synthetic stores (no flights): three algorithms x ten seeds whose best at 30 are X, Z and RANDOM."""
    inp = Input(Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0), MissionItem(Command.LAND))))
    dbs = []
    for alg, values in (("random", RANDOM), ("tpe", X), ("cmaes", Z)):
        db = tmp_path / f"{alg}.db"
        with Store(db) as st:
            for seed, v in enumerate(values, 1):
                c = st.create_campaign(f"paper-{alg}-seed{seed}", "", alg, seed)
                for i in range(30):
                    d = v if i == 20 else 0.05
                    st.add_evaluation(c.id, i, Evaluation(inp, _ok(100.0), _ok(100.0 * (1 + d))))
        dbs.append(db)
    res = report.write_report(dbs, tmp_path / "out", dpi=60)
    comp = res.comparison
    assert comp.at("tpe", 30).versus_baseline.u == 94.0 and comp.at("tpe", 10).versus_baseline.a12 == 0.5
    md = (tmp_path / "out" / "report.md").read_text()
    for needle in ("## Comparing the algorithms", "Mann-Whitney U", "Vargha-Delaney A12", "Holm",
                   "| tpe | 30 | 10 |", "0.94 (large)", "### Pairwise at 30 evaluations", "### Evaluations to reach"):
        assert needle in md, needle
    assert "comparison over seeds" in res.summary_text and "A12 vs random" in res.summary_text
