"""What the report reads: the stores' campaigns with their evaluations, findings and confirmations; grouping, colours."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from harness.errors import InputError
from harness.model import Command, Home


PAPER_AT_100 = {"ar": 46.84, "hcrr": 35.01, "random": 34.37}    # the paper's average best Diff (%) at 100


DEFAULT_AT = (10, 30, 100, 1000)      # the budgets of the summary and the comparison (those reached)


DPI = 160


ALGORITHM_ORDER = ("random", "hcrr", "ar", "tpe", "cmaes", "surrogate")


ALGORITHM_COLOURS = {"random": "#636363", "hcrr": "#2ca02c", "ar": "#d62728", "tpe": "#9467bd", "cmaes": "#8c564b",
                     "surrogate": "#e377c2"}


_EXTRA_COLOURS = ("#17becf", "#bcbd22", "#393b79", "#637939", "#843c39", "#7f7f7f")


SIDE_COLOURS = {"a": "#1f77b4", "b": "#ff7f0e"}         # autopilot A blue, B orange, in every figure


STATUS_COLOURS = {"ok": "#59a14f", "timeout": "#edc948", "stuck": "#f28e2b", "crashed": "#e15759",
                  "aborted": "#ff9da7", "rejected": "#b07aa1", "died": "#9c755f", "error": "#bab0ac"}


FIGURES = ("fig12_best_so_far.png", "fig14_diff_boxplot.png", "fig13_trajectories.png", "fig4_5_pwm_battery.png",
           "status_counts.png")


@dataclass
class CampaignData:
    """One stored campaign: its rows of the evaluations table (harness/api.py) and the store's objects behind them."""

    db: Path
    campaign: Any                    # harness.campaigns.store.Campaign
    scenario: Any                    # harness.config.Scenario | None (None if its text no longer parses)
    evals: list                      # [harness.campaigns.store.StoredEvaluation], index order
    findings: list                   # [harness.campaigns.confirm.Finding]
    rows: Any = None                 # its rows of Results.evaluations() (pandas), index order
    label: str = ""

    @property
    def algorithm(self) -> str:
        return self.campaign.algorithm

    @property
    def scenario_name(self) -> str:
        if self.scenario is not None and self.scenario.name:
            return self.scenario.name
        return str(self.campaign.params.get("scenario", "") or "")

    def eval_id(self, idx: int) -> str:
        return f"{self.campaign.id}:{idx}"

    def diffs(self) -> np.ndarray:
        """Every finite Diff (fraction), index order."""
        d = self.rows["diff"].to_numpy(dtype=float) if len(self.rows) else np.zeros(0)
        return d[np.isfinite(d)]

    def best_so_far(self) -> np.ndarray:
        """Best finite Diff among evaluations 0..i, for each i (NaN before the first one with a Diff)."""
        return self.rows["best_so_far"].to_numpy(dtype=float) if len(self.rows) else np.zeros(0)

    @property
    def best(self):
        """The evaluation with the largest finite Diff (the first of ties), or None."""
        d = self.rows["diff"].to_numpy(dtype=float) if len(self.rows) else np.zeros(0)
        ok = np.isfinite(d)
        if not ok.any():
            return None
        i = int(np.flatnonzero(ok & (d == d[ok].max()))[0])
        return self.evals[i]

    def pair_counts(self) -> dict[str, int]:
        """Paired statuses counted (ok, or the first failing side's status)."""
        return {str(k): int(v) for k, v in self.rows["pair_status"].value_counts(sort=False).items()}

    @property
    def side_counts(self) -> dict[str, dict[str, int]]:
        """Run statuses counted per side: {"a": {"ok": 9, "crashed": 1}, "b": {...}}."""
        return {s: {str(k): int(v) for k, v in sorted(self.rows[f"status_{s}"].value_counts().items())}
                for s in ("a", "b")}

    @property
    def home(self) -> Home:
        if self.scenario is not None:
            return self.scenario.home
        for se in self.evals:
            for it in se.evaluation.input.mission.items:
                if it.command == Command.TAKEOFF:
                    return Home(it.lat_deg, it.lon_deg, 0.0)
        return Home(0.0, 0.0, 0.0)

    def log_dir(self, stored, side: str) -> Path | None:
        rel = stored.log_dir_a if side == "a" else stored.log_dir_b
        if not rel:
            return None
        p = Path(rel)
        return p if p.is_absolute() else self.db.resolve().parent / p


def load(dbs: Sequence[str | Path]) -> tuple[list[CampaignData], list[CampaignData]]:
    """(search campaigns, minimize campaigns) of the stores, read through harness/api.py (its evaluations
    table) with the store's objects behind each row; InputError naming a store that cannot be read."""
    from harness.analysis.results import open_results
    from harness.analysis.frames import db_label
    from harness.config import load_scenario_text
    from harness.campaigns.confirm import MINIMIZE_ALGORITHM, findings
    from harness.campaigns.store import Store

    if not dbs:
        raise InputError("report: give at least one results store (DB)")
    res = open_results(*dbs)
    table = res.evaluations()
    by_campaign = {key: g.sort_values("idx") for key, g in table.groupby(["db", "campaign_id"], sort=False)}
    search: list[CampaignData] = []
    minimized: list[CampaignData] = []
    for db in res.paths:
        label = db_label(db)
        with Store(db) as store:
            camps = store.campaigns()
            if not camps and not store.studies() and not store.checks():   # studies or checks only: reported too
                raise InputError.at(db, "campaigns", "no campaign stored")
            for c in camps:
                try:
                    sc = load_scenario_text(c.scenario_yaml, f"{db}: campaign {c.name}") if c.scenario_yaml else None
                except InputError:
                    sc = None
                rows = by_campaign.get((label, c.id), table.iloc[0:0])
                data = CampaignData(db, c, sc, store.evaluations(c.id), findings(store, c.id), rows)
                (minimized if c.algorithm == MINIMIZE_ALGORITHM else search).append(data)
    if not search and not any(has_studies(db) or has_checks(db) for db in res.paths):
        raise InputError.at(res.paths[0], "campaigns", "no search campaign stored")
    scenarios = {c.scenario_name for c in search}
    for c in search:
        c.label = c.algorithm if len(scenarios) <= 1 else f"{c.algorithm} ({c.scenario_name or '?'})"
    return search, minimized


def has_studies(db: str | Path) -> bool:
    """Whether a store holds any fidelity study."""
    from harness.campaigns.store import Store

    with Store(db) as store:
        return bool(store.studies())


def has_checks(db: str | Path) -> bool:
    """Whether a store holds any energy regression check (harness/campaigns/check.py)."""
    from harness.campaigns.store import Store

    with Store(db) as store:
        return bool(store.checks())


def group(campaigns: Sequence[CampaignData]) -> dict[str, list[CampaignData]]:
    """Campaigns by label, in the paper's order (random, hcrr, ar), then tpe, cmaes, then the rest."""
    out: dict[str, list[CampaignData]] = {}
    for c in campaigns:
        out.setdefault(c.label, []).append(c)

    def rank(label: str) -> tuple[int, str]:
        alg = label.split(" ", 1)[0]
        return (ALGORITHM_ORDER.index(alg) if alg in ALGORITHM_ORDER else len(ALGORITHM_ORDER), label)

    return {k: sorted(out[k], key=lambda c: (str(c.db), c.campaign.seed, c.campaign.id)) for k in sorted(out, key=rank)}


def colours(labels: Sequence[str]) -> dict[str, str]:
    """One colour per algorithm label, the same in every figure (fixed for the known algorithms)."""
    out, extra = {}, iter(_EXTRA_COLOURS * 4)
    for label in labels:
        alg = label.split(" ", 1)[0]
        out[label] = ALGORITHM_COLOURS.get(alg) or next(extra)
    return out


@dataclass
class TheFinding:
    """The input the report presents as the finding: best by confirmed mean Diff, else by raw Diff."""

    data: CampaignData
    stored: Any                      # StoredEvaluation
    confirmation: Any = None         # harness.campaigns.confirm.Finding | None


def the_finding(campaigns: Sequence[CampaignData]) -> TheFinding | None:
    """The best input over every campaign: by confirmed mean Diff when any finding was confirmed (every
    re-flight ok), else by the search's Diff (then reported as unconfirmed)."""
    confirmed = [(f.mean, c, f) for c in campaigns for f in c.findings if f.confirmed and f.mean is not None]
    if confirmed:
        _m, c, f = max(confirmed, key=lambda t: t[0])
        se = next(s for s in c.evals if s.idx == f.idx)
        return TheFinding(c, se, f)
    bests = [(c.best.diff, c) for c in campaigns if c.best is not None]
    if not bests:
        return None
    _d, c = max(bests, key=lambda t: t[0])
    conf = next((f for f in c.findings if f.idx == c.best.idx), None)
    return TheFinding(c, c.best, conf)
