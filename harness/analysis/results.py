"""The results as data: open results stores, read their tables as pandas DataFrames (public as harness.api).

    from harness.api import open_results

    res = open_results("results/compare/random.db", "results/compare/tpe.db")
    ev = res.evaluations()                              # one row per evaluation (paired run)
    ev.groupby("algorithm")["diff"].median()
    res.best_so_far(at=(10, 30, 100))                   # per campaign and budget: the best Diff within it
    res.items().query("pair_status == 'ok'")            # per mission item: both sides' charge on it

Tables (columns in harness/analysis/frames.py and docs/data.md): campaigns, evaluations, sides,
items, confirmations, promotions, fidelity_studies, fidelity_runs, checks, check_flights. A store is
only read (a file that is not a results store is refused with one line naming it, InputError);
each table is built once per Results and kept. `cpsdiff export` writes the same tables as CSV,
Parquet or JSON lines, and `cpsdiff report` is built on them.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from harness.analysis import frames
from harness.errors import InputError

__all__ = ["Results", "open_results", "TABLES"]

TABLES: tuple[str, ...] = tuple(frames.TABLES)


@dataclass
class Results:
    """One or more results stores, read as tidy tables (pandas DataFrames)."""

    paths: tuple[Path, ...]
    _frames: dict[str, Any] = field(default_factory=dict, repr=False)

    def table(self, name: str):
        """The DataFrame of table `name` over every store (a `db` column says which)."""
        if name not in self._frames:
            from harness.campaigns.store import Store

            with contextlib.ExitStack() as stack:
                stores = [(stack.enter_context(Store(p)), frames.db_label(p)) for p in self.paths]
                self._frames[name] = frames.frame(name, stores)
        return self._frames[name].copy()

    def campaigns(self):
        """One row per campaign."""
        return self.table("campaigns")

    def evaluations(self):
        """One row per evaluation: Diff, best-so-far, both sides' figures, the mission's shape."""
        return self.table("evaluations")

    def sides(self):
        """One row per evaluation and side (a, b)."""
        return self.table("sides")

    def items(self):
        """One row per evaluation and mission item: both sides' charge on the item."""
        return self.table("items")

    def confirmations(self):
        """One row per re-flight of a campaign's evaluation on its own pair."""
        return self.table("confirmations")

    def promotions(self):
        """One row per flight of a campaign's evaluation on another pair (the real autopilots)."""
        return self.table("promotions")

    def fidelity_studies(self):
        """One row per fidelity study."""
        return self.table("fidelity_studies")

    def fidelity_runs(self):
        """One row per fidelity flight (input, pair, repeat)."""
        return self.table("fidelity_runs")

    def checks(self):
        """One row per energy regression check."""
        return self.table("checks")

    def check_flights(self):
        """One row per paired flight of a check."""
        return self.table("check_flights")

    def best_so_far(self, at: Sequence[int] = (10, 30, 100, 1000)):
        """Per campaign and budget n of `at` it reached: the best finite Diff within its first n evaluations
        (NaN when none had one). Columns: db, campaign_id, campaign, algorithm, seed, budget, best."""
        import pandas as pd

        ev = self.evaluations()
        rows = []
        for (db, cid), g in ev.groupby(["db", "campaign_id"], sort=True):
            g = g.sort_values("idx")
            first = g.iloc[0]
            curve = g["best_so_far"].to_numpy()
            for n in sorted(set(int(x) for x in at)):
                if 0 < n <= len(curve):
                    rows.append({"db": db, "campaign_id": int(cid), "campaign": first["campaign"],
                                 "algorithm": first["algorithm"], "seed": int(first["seed"]), "budget": n,
                                 "best": float(curve[n - 1])})
        cols = ["db", "campaign_id", "campaign", "algorithm", "seed", "budget", "best"]
        return pd.DataFrame.from_records(rows, columns=cols).astype(
            {"db": "string", "campaign_id": "int64", "campaign": "string", "algorithm": "string", "seed": "int64",
             "budget": "int64", "best": "float64"})

    def stored(self, db: str | Path, campaign_id: int) -> list:
        """A campaign's evaluations as the store's objects (harness.campaigns.store.StoredEvaluation), index
        order: the inputs and RunResults behind the rows, for what a table cannot hold (traces, missions)."""
        from harness.campaigns.store import Store

        with Store(db) as store:
            return store.evaluations(int(campaign_id))


def open_results(*dbs: str | Path) -> Results:
    """The stores `dbs`, each checked to be an existing results store (InputError naming it otherwise)."""
    from harness.campaigns.confirm import check_store_path

    if not dbs:
        raise InputError("give at least one results store (DB)")
    seen: dict[Path, Path] = {}
    for db in dbs:
        p = Path(db).absolute()
        check_store_path(p)
        seen.setdefault(p.resolve(), p)
    return Results(tuple(seen.values()))
