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


DEFAULT_AT = (30, 100)


DPI = 160


ALGORITHM_ORDER = ("random", "hcrr", "ar", "tpe", "cmaes")


ALGORITHM_COLOURS = {"random": "#636363", "hcrr": "#2ca02c", "ar": "#d62728", "tpe": "#9467bd", "cmaes": "#8c564b"}


_EXTRA_COLOURS = ("#17becf", "#bcbd22", "#e377c2", "#393b79", "#637939", "#843c39")


SIDE_COLOURS = {"a": "#1f77b4", "b": "#ff7f0e"}         # autopilot A blue, B orange, in every figure


STATUS_COLOURS = {"ok": "#59a14f", "timeout": "#edc948", "stuck": "#f28e2b", "crashed": "#e15759",
                  "aborted": "#ff9da7", "rejected": "#b07aa1", "died": "#9c755f", "error": "#bab0ac"}


FIGURES = ("fig12_best_so_far.png", "fig14_diff_boxplot.png", "fig13_trajectories.png", "fig4_5_pwm_battery.png",
           "status_counts.png")


@dataclass
class CampaignData:
    """One stored campaign with everything the report uses."""

    db: Path
    campaign: Any                    # harness.campaigns.store.Campaign
    scenario: Any                    # harness.config.Scenario | None (None if its text no longer parses)
    evals: list                      # [harness.campaigns.store.StoredEvaluation], index order
    side_counts: dict[str, dict[str, int]]
    findings: list                   # [harness.campaigns.confirm.Finding]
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
        return np.array([se.diff for se in self.evals if se.diff is not None and math.isfinite(se.diff)], dtype=float)

    def best_so_far(self) -> np.ndarray:
        """Best finite Diff among evaluations 0..i, for each i (NaN before the first one with a Diff)."""
        out = np.full(len(self.evals), np.nan)
        best = -math.inf
        for i, se in enumerate(self.evals):
            if se.diff is not None and math.isfinite(se.diff) and se.diff > best:
                best = se.diff
            if best > -math.inf:
                out[i] = best
        return out

    @property
    def best(self):
        """The evaluation with the largest finite Diff (the first of ties), or None."""
        top = None
        for se in self.evals:
            if se.diff is not None and math.isfinite(se.diff) and (top is None or se.diff > top.diff):
                top = se
        return top

    def pair_counts(self) -> dict[str, int]:
        from harness.model import pair_status

        out: dict[str, int] = {}
        for se in self.evals:
            k = pair_status(se.evaluation)
            out[k] = out.get(k, 0) + 1
        return out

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
    """(search campaigns, minimize campaigns) of the stores; InputError naming a store that cannot be read."""
    from harness.config import load_scenario_text
    from harness.campaigns.confirm import MINIMIZE_ALGORITHM, check_store_path, findings
    from harness.campaigns.store import Store

    if not dbs:
        raise InputError("report: give at least one results store (DB)")
    seen: set[Path] = set()
    search: list[CampaignData] = []
    minimized: list[CampaignData] = []
    for db in dbs:
        db = Path(db)
        check_store_path(db)
        key = db.resolve()
        if key in seen:
            continue
        seen.add(key)
        with Store(db) as store:
            camps = store.campaigns()
            if not camps and not store.studies() and not store.checks():   # studies or checks only: reported too
                raise InputError.at(db, "campaigns", "no campaign stored")
            for c in camps:
                try:
                    sc = load_scenario_text(c.scenario_yaml, f"{db}: campaign {c.name}") if c.scenario_yaml else None
                except InputError:
                    sc = None
                data = CampaignData(db, c, sc, store.evaluations(c.id), store.status_counts(c.id),
                                    findings(store, c.id))
                (minimized if c.algorithm == MINIMIZE_ALGORITHM else search).append(data)
    if not search and not any(has_studies(db) or has_checks(db) for db in dbs):
        raise InputError.at(dbs[0], "campaigns", "no search campaign stored")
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
