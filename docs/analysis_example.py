"""A worked analysis of results stores with pandas (docs/data.md): run it on any stores cpsdiff wrote.

    .venv/bin/python docs/analysis_example.py results/compare/*.db

1. the best Diff within the first n evaluations, per algorithm (mean and median over its seeds);
2. which mission items make the difference: per item, the mean charge B drew more than A, and the
   item's share of |B - A| (the charge is split per item from MISSION_ITEM_REACHED);
3. what shape of mission differs most: Spearman's rank correlation of the Diff with each mission
   feature of the evaluations table (path length, climbs, holds, turn sharpness, landing altitude).
"""
from __future__ import annotations

import sys

from harness.api import open_results
from harness.campaigns.stats import spearman

FEATURES = ("path_m", "climb_m", "hold_s", "loiters", "sharpness", "land_alt_m", "mean_alt_m")


def main(dbs: list[str]) -> int:
    """Print the three tables for the stores `dbs`."""
    res = open_results(*dbs)
    ev = res.evaluations()
    ok = ev[ev["pair_status"] == "ok"]
    print(f"{len(ev)} evaluations in {ev['campaign'].nunique()} campaigns, {len(ok)} with a Diff")

    # 1. best so far at a few budgets: one row per campaign and budget
    bsf = res.best_so_far(at=(10, 30, 100, 1000))
    table = bsf.groupby(["algorithm", "budget"])["best"].agg(["count", "mean", "median"])
    print("\nbest Diff within the first n evaluations (over seeds):")
    print((table * [1, 100, 100]).round(2).to_string())

    # 2. per mission item: where the difference is drawn
    items = res.items()
    items = items[items["pair_status"] == "ok"].copy()
    items["abs_mah"] = items["diff_mah"].abs()
    per = items.groupby(["item", "command"], dropna=False)[["mah_a", "mah_b", "diff_mah", "abs_mah"]].mean()
    per["share_of_abs"] = per["abs_mah"] / per["abs_mah"].sum()
    print("\nper mission item (mean over evaluations with a Diff; mAh):")
    print(per.round(3).to_string())

    # 3. which shape differs most
    print("\nSpearman rank correlation of the Diff with the mission's shape:")
    for f in FEATURES:
        rho = spearman(ok[f].astype(float).tolist(), ok["diff"].tolist()) if len(ok) > 1 else None
        print(f"  {f:12s} {'-' if rho is None else f'{rho:+.3f}'}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: analysis_example.py DB [DB ...]")
    sys.exit(main(sys.argv[1:]))
