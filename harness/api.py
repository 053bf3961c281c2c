"""cpsdiff's results as data, the public API: open results stores and read their tidy tables as pandas DataFrames.

    from harness.api import open_results

    res = open_results("results/compare/random.db", "results/compare/tpe.db")
    ev = res.evaluations()                              # one row per evaluation (paired run)
    ev.groupby("algorithm")["diff"].median()
    res.best_so_far(at=(10, 30, 100, 1000))             # per campaign and budget: the best Diff within it

The tables and their columns: docs/data.md (harness/analysis/frames.py); the implementation:
harness/analysis/results.py.
"""
from harness.analysis.results import TABLES, Results, open_results

__all__ = ["TABLES", "Results", "open_results"]
