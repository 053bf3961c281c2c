"""The statistics of cpsdiff, in one place: the fidelity figures, the report, algorithm comparisons and the regression check.

* `descriptive`: percentile, median, iqr, mean_std, mean_ci, ErrorSummary, ranks, pearson, spearman;
* `distributions`: Student's t (t_cdf, t_sf, t_ppf) and the normal (norm_cdf, norm_sf);
* `compare`: Welch's t test, the Mann-Whitney U test, Vargha-Delaney A12, Holm's correction;
* `change`: a percent change of means with Fieller's confidence interval (percent_change).

Dependency-free; every method is named with its reference in its module and checked against
scipy's values in tests/test_stats.py.
"""
from harness.campaigns.stats.change import LEVEL, Change, fieller, percent_change
from harness.campaigns.stats.compare import (EXACT_MAX, MannWhitney, Welch, a12, a12_magnitude, holm, mann_whitney,
                                             welch, welch_df)
from harness.campaigns.stats.descriptive import (ErrorSummary, iqr, mean_ci, mean_std, median, pearson, percentile, ranks,
                                                 spearman)
from harness.campaigns.stats.distributions import betainc, norm_cdf, norm_sf, t_cdf, t_ppf, t_sf

__all__ = ["LEVEL", "Change", "fieller", "percent_change", "EXACT_MAX", "MannWhitney", "Welch", "a12", "a12_magnitude",
           "holm", "mann_whitney", "welch", "welch_df", "ErrorSummary", "iqr", "mean_ci", "mean_std", "median", "pearson", "percentile",
           "ranks", "spearman", "betainc", "norm_cdf", "norm_sf", "t_cdf", "t_ppf", "t_sf"]
