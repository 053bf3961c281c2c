"""`cpsdiff report DB... --out DIR`: the paper's figures and tables from one or more results stores.

Reads every search campaign of the stores (harness/store.py; campaigns written by
`cpsdiff minimize` are listed apart) and groups them by algorithm (by scenario and algorithm when
the stores hold several scenarios); the seeds of one algorithm are its trials. Writes into DIR:

* `fig12_best_so_far.png`: best-so-far Diff vs iteration per algorithm, the mean over its
  campaigns (seeds) with the range over them as a band (the paper's Fig. 12);
* `fig14_diff_boxplot.png`: the distribution of every evaluation's Diff per algorithm (Fig. 14);
* `fig13_trajectories.png`: each algorithm's best input flown by both autopilots, north/east
  metres from home, with the mission's waypoints and the fence (Fig. 13);
* `fig4_5_pwm_battery.png`: motor PWM of both autopilots, current and consumed mAh over time for
  the finding (the best confirmed input; Figs. 4-5);
* `status_counts.png`: how the paired runs ended, per algorithm;
* `report.md` and `report.html` (the same content, images embedded): summary table (average best
  Diff at 30 and 100 iterations, or at what the campaigns reached), campaigns, statuses,
  confirmation (mean and spread of each re-flown finding), the best inputs with their per-item
  consumption on both sides, minimised missions;
* `best.waypoints`, `best.plan`: the finding's mission (QGC WPL 110 / QGroundControl plan), and
  `missions/<algorithm>-best.{waypoints,plan}` for each algorithm's best.

The summary table is printed to stdout too.
"""
from __future__ import annotations

import argparse
import base64
import html
import math
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from harness.codec import with_held
from harness.errors import InputError
from harness.model import Command, Home, Mission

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


# -- loading -------------------------------------------------------------------------------------
@dataclass
class CampaignData:
    """One stored campaign with everything the report uses."""

    db: Path
    campaign: Any                    # harness.store.Campaign
    scenario: Any                    # harness.config.Scenario | None (None if its text no longer parses)
    evals: list                      # [harness.store.StoredEvaluation], index order
    side_counts: dict[str, dict[str, int]]
    findings: list                   # [harness.confirm.Finding]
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
        from harness.campaign import pair_status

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
    from harness.confirm import MINIMIZE_ALGORITHM, check_store_path, findings
    from harness.store import Store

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
            if not camps and not store.studies():        # a store of fidelity studies only is reported too
                raise InputError.at(db, "campaigns", "no campaign stored")
            for c in camps:
                try:
                    sc = load_scenario_text(c.scenario_yaml, f"{db}: campaign {c.name}") if c.scenario_yaml else None
                except InputError:
                    sc = None
                data = CampaignData(db, c, sc, store.evaluations(c.id), store.status_counts(c.id),
                                    findings(store, c.id))
                (minimized if c.algorithm == MINIMIZE_ALGORITHM else search).append(data)
    if not search and not any(_has_studies(db) for db in dbs):
        raise InputError.at(dbs[0], "campaigns", "no search campaign stored")
    scenarios = {c.scenario_name for c in search}
    for c in search:
        c.label = c.algorithm if len(scenarios) <= 1 else f"{c.algorithm} ({c.scenario_name or '?'})"
    return search, minimized


def _has_studies(db: str | Path) -> bool:
    from harness.fidelity_report import has_studies

    return has_studies(db)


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


# -- numbers -------------------------------------------------------------------------------------
@dataclass
class SummaryRow:
    label: str
    campaigns: int
    evaluations: int
    at: dict[int, tuple[float | None, int]]      # iteration -> (mean best Diff in %, campaigns that reached it)
    final_mean: float | None
    final_std: float | None
    best: float | None
    confirmed: str = ""


def summary(groups: dict[str, list[CampaignData]], at: Sequence[int] = DEFAULT_AT) -> tuple[list[int], list[SummaryRow]]:
    """The summary: for each algorithm the average best Diff at the checkpoints the campaigns reached."""
    longest = max((len(c.evals) for cs in groups.values() for c in cs), default=0)
    points = sorted({n for n in at if 0 < n <= longest})
    rows = []
    for label, cs in groups.items():
        curves = [c.best_so_far() for c in cs]
        vals: dict[int, tuple[float | None, int]] = {}
        for n in points:
            reached = [cv[n - 1] for cv in curves if len(cv) >= n]
            finite = [v for v in reached if not math.isnan(v)]
            vals[n] = (100.0 * float(np.mean(finite)) if finite else None, len(reached))
        finals = [cv[-1] for cv in curves if len(cv) and not math.isnan(cv[-1])]
        all_d = [d for c in cs for d in c.diffs()]
        fm = 100.0 * float(np.mean(finals)) if finals else None
        fs = 100.0 * float(np.std(finals, ddof=1)) if len(finals) > 1 else (0.0 if finals else None)
        conf = [f for c in cs for f in c.findings if f.repeats]
        ctext = ""
        if conf:
            top = max(conf, key=lambda f: (f.original_diff or -1.0))
            ctext = (f"{_pct(top.mean)} ± {_pct(top.std)}" if top.mean is not None else "no Diff") + \
                    f" ({top.repeats}x)"
        rows.append(SummaryRow(label, len(cs), sum(len(c.evals) for c in cs), vals, fm, fs,
                               100.0 * max(all_d) if all_d else None, ctext))
    return points, rows


def _pct(x: float | None, digits: int = 2) -> str:
    """A fraction as a percentage ('-' for None)."""
    if x is None:
        return "-"
    if not math.isfinite(x):
        return "inf"
    return f"{x * 100:.{digits}f} %"


def _p(x: float | None) -> str:
    """A percentage value as text."""
    return "-" if x is None else f"{x:.2f} %"


def summary_table(points: list[int], rows: list[SummaryRow]) -> tuple[list[str], list[list[str]]]:
    header = ["algorithm", "campaigns", "evaluations"] + [f"mean best Diff @ {n}" for n in points] + \
             ["final best Diff (mean ± sd)", "best Diff", "best, re-flown"]
    body = []
    for r in rows:
        cells = [r.label, str(r.campaigns), str(r.evaluations)]
        for n in points:
            v, k = r.at[n]
            cells.append(_p(v) + ("" if k == r.campaigns else f" ({k} of {r.campaigns})"))
        cells.append("-" if r.final_mean is None else f"{r.final_mean:.2f} %" if r.campaigns == 1
                     else f"{r.final_mean:.2f} ± {r.final_std:.2f} %")
        cells.append(_p(r.best))
        cells.append(r.confirmed or "not confirmed")
        body.append(cells)
    return header, body


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain aligned table for the terminal."""
    allr = [list(header)] + [list(r) for r in rows]
    w = [max(len(r[i]) for r in allr) for i in range(len(header))]
    lines = ["  ".join(v.ljust(w[i]) if i == 0 else v.rjust(w[i]) for i, v in enumerate(r)) for r in allr]
    lines.insert(1, "  ".join("-" * x for x in w))
    return "\n".join(lines)


@dataclass
class TheFinding:
    """The input the report presents as the finding: best by confirmed mean Diff, else by raw Diff."""

    data: CampaignData
    stored: Any                      # StoredEvaluation
    confirmation: Any = None         # harness.confirm.Finding | None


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


# -- figures -------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9,
                         "axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False,
                         "axes.spines.right": False, "savefig.dpi": DPI, "figure.dpi": 100})
    return plt


def _save(fig, path: Path, dpi: int) -> Path:
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def fig_best_so_far(groups: dict[str, list[CampaignData]], cols: dict[str, str], path: Path, dpi: int) -> Path:
    """Fig. 12: mean best-so-far Diff (%) vs iteration per algorithm, band = range over its campaigns."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    longest = max([1] + [len(c.evals) for cs in groups.values() for c in cs])
    for label, cs in groups.items():
        curves = [c.best_so_far() * 100.0 for c in cs]
        n = max(len(cv) for cv in curves)
        if n == 0:
            continue
        m = np.full((len(curves), n), np.nan)
        for i, cv in enumerate(curves):
            m[i, :len(cv)] = cv
        x = np.arange(1, n + 1)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(m, axis=0)
                lo, hi = np.nanmin(m, axis=0), np.nanmax(m, axis=0)
        seeds = len(cs)
        ax.plot(x, mean, color=cols[label], lw=2.0, label=f"{label} ({seeds} {'seed' if seeds == 1 else 'seeds'})",
                marker="o" if longest <= 40 else None, ms=3.5)
        if seeds > 1:
            ax.fill_between(x, lo, hi, color=cols[label], alpha=0.15, lw=0)
    for alg, v in PAPER_AT_100.items():
        label = next((lb for lb in groups if lb.split(" ", 1)[0] == alg), None)
        if label is not None and longest >= 100:
            ax.plot([100], [v], marker="*", ms=11, color=cols[label], mec="black", mew=0.6, ls="none", clip_on=False,
                    zorder=5)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration (paired runs evaluated)")
    ax.set_ylabel("best Diff so far (%)")
    ax.set_xlim(1, max(longest, 2))
    ax.set_ylim(bottom=0)
    ax.set_title("Best-so-far Diff per algorithm (mean over seeds; band: min to max)")
    handles, labels = ax.get_legend_handles_labels()
    if longest >= 100 and any(lb.split(" ", 1)[0] in PAPER_AT_100 for lb in groups):
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], marker="*", ms=11, color="white", mec="black", mew=0.6, ls="none"))
        labels.append("paper, at 100")
    ax.legend(handles, labels, loc="lower right", frameon=False)
    return _save(fig, path, dpi)


def fig_boxplot(groups: dict[str, list[CampaignData]], cols: dict[str, str], path: Path, dpi: int) -> Path:
    """Fig. 14: every evaluation's Diff (%) per algorithm, box plots with the points over them."""
    plt = _plt()
    labels = list(groups)
    data = [np.concatenate([c.diffs() for c in groups[lb]]) * 100.0 if groups[lb] else np.zeros(0) for lb in labels]
    fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(labels) + 2.0), 4.2))
    pos = np.arange(1, len(labels) + 1)
    nonempty = [i for i, d in enumerate(data) if len(d)]
    if nonempty:
        bp = ax.boxplot([data[i] for i in nonempty], positions=pos[nonempty], widths=0.55, patch_artist=True,
                        showfliers=False, medianprops={"color": "black", "lw": 1.5}, showmeans=True,
                        meanprops={"marker": "D", "mfc": "white", "mec": "black", "ms": 5})
        for patch, i in zip(bp["boxes"], nonempty):
            patch.set_facecolor(cols[labels[i]])
            patch.set_alpha(0.35)
            patch.set_edgecolor(cols[labels[i]])
    rng = np.random.default_rng(0)
    for i, d in enumerate(data):
        if len(d):
            ax.scatter(pos[i] + rng.uniform(-0.18, 0.18, len(d)), d, s=9, color=cols[labels[i]], alpha=0.7,
                       lw=0, zorder=3)
    ax.set_xticks(pos, [f"{lb}\n(n = {len(d)})" for lb, d in zip(labels, data)])
    ax.set_ylabel("Diff = |A - B| / min(A, B) (%)")
    ax.set_ylim(bottom=0)
    ax.set_title("Energy difference of every evaluated input\n"
                 "(box: quartiles, line: median, \u25c7: mean, whiskers: 1.5 IQR, dots: evaluations)", fontsize=10)
    ax.grid(axis="x", visible=False)
    return _save(fig, path, dpi)


def _ned(home: Home, lat: float, lon: float) -> tuple[float, float]:
    from aircraft.geo import ned_from_geodetic

    n, e, _d = ned_from_geodetic(home, lat, lon, home.alt_m)
    return n, e


def _trace(c: CampaignData, se, side: str):
    from harness.telemetry import load_trace

    d = c.log_dir(se, side)
    if d is None or not (d / "trace.npz").exists():
        return None
    try:
        return load_trace(d / "trace.npz")
    except InputError:
        return None


_MARKERS = {int(Command.TAKEOFF): "^", int(Command.WAYPOINT): "o", int(Command.LOITER_TIME): "s",
            int(Command.LAND): "v", int(Command.RETURN_TO_LAUNCH): "D"}


def _draw_mission(ax, c: CampaignData, se, show_fence: bool = True) -> None:
    home = c.home
    if show_fence and c.scenario is not None and c.scenario.fence.lat_deg and c.scenario.fence.lon_deg:
        f = c.scenario.fence
        (n0, e0), (n1, e1) = _ned(home, f.lat_deg.min, f.lon_deg.min), _ned(home, f.lat_deg.max, f.lon_deg.max)
        ax.plot([e0, e1, e1, e0, e0], [n0, n0, n1, n1, n0], color="0.55", lw=1.0, ls="--", zorder=1)
    ax.plot([0], [0], marker="*", ms=11, color="black", ls="none", zorder=5)
    spots: dict[tuple[float, float], list[int]] = {}
    for i, it in enumerate(se.evaluation.input.mission.items):
        if it.command not in _MARKERS or (it.lat_deg == 0.0 and it.lon_deg == 0.0):
            continue
        n, e = _ned(home, it.lat_deg, it.lon_deg)
        ax.plot([e], [n], marker=_MARKERS[it.command], ms=7, mfc="none" if it.command == Command.LAND else "white",
                mec="black", mew=1.1, ls="none", zorder=6)
        key = next((k for k in spots if abs(k[0] - e) < 1.0 and abs(k[1] - n) < 1.0), (e, n))
        spots.setdefault(key, []).append(i)
    for (e, n), idxs in spots.items():          # items at one spot (e.g. LAND where the last one is): one label
        ax.annotate(",".join(map(str, idxs)), (e, n), xytext=(5, 4), textcoords="offset points", fontsize=8,
                    zorder=7)


def fig_trajectories(groups: dict[str, list[CampaignData]], cols: dict[str, str], path: Path, dpi: int) -> Path:
    """Fig. 13: each algorithm's best input, both autopilots' flown paths (north/east m), waypoints marked."""
    plt = _plt()
    from matplotlib.lines import Line2D

    panels = [(lb, max((c for c in cs if c.best is not None), key=lambda c: c.best.diff, default=None))
              for lb, cs in groups.items()]
    n = len(panels)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.3 * ncol, 4.3 * nrow + 0.6), squeeze=False)
    names = {}
    for k, (label, c) in enumerate(panels):
        ax = axes[k // ncol][k % ncol]
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        if c is None:
            ax.set_title(f"{label}: no evaluation with a Diff")
            continue
        se = c.best
        _draw_mission(ax, c, se)
        for side in ("a", "b"):
            tr = _trace(c, se, side)
            r = getattr(se.evaluation, side)
            names[side] = r.controller or side
            if tr is not None and len(tr):
                ax.plot(tr.pos_ned[:, 1], tr.pos_ned[:, 0], color=SIDE_COLOURS[side], lw=1.4, alpha=0.9, zorder=3)
        ev = se.evaluation
        ax.set_title(f"{label}: Diff {_pct(se.diff)} (eval {c.eval_id(se.idx)})\n"
                     f"A {ev.a.consumed_mah:.0f} mAh, B {ev.b.consumed_mah:.0f} mAh", color=cols[label])
    for k in range(n, nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    handles = [Line2D([], [], color=SIDE_COLOURS["a"], lw=2, label=f"A: {names.get('a', 'a')}"),
               Line2D([], [], color=SIDE_COLOURS["b"], lw=2, label=f"B: {names.get('b', 'b')}"),
               Line2D([], [], marker="^", mfc="white", mec="black", ls="none", label="TAKEOFF"),
               Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="WAYPOINT"),
               Line2D([], [], marker="s", mfc="white", mec="black", ls="none", label="LOITER_TIME"),
               Line2D([], [], marker="v", mfc="white", mec="black", ls="none", label="LAND"),
               Line2D([], [], marker="*", color="black", ls="none", ms=10, label="home"),
               Line2D([], [], color="0.55", ls="--", label="fence")]
    fig.suptitle("Best input per algorithm, flown by both autopilots")
    fig.tight_layout(rect=(0, 0.1 if nrow == 1 else 0.05, 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=4, frameon=False, bbox_to_anchor=(0.5, 0.0))
    return _save(fig, path, dpi)


def _item_ticks(ax, tr, colour: str) -> None:
    """Thin vertical lines where the vehicle moved on to the next mission item."""
    seq = tr.mission_seq
    if len(seq) < 2:
        return
    change = np.nonzero(np.diff(seq) != 0)[0] + 1
    for i in change:
        ax.axvline(tr.t_s[i], color=colour, lw=0.6, alpha=0.35, ls=":")


def fig_pwm_battery(f: TheFinding, path: Path, dpi: int) -> Path:
    """Figs. 4-5: motor PWM of both autopilots, current and consumed mAh over time, for the finding."""
    plt = _plt()
    c, se = f.data, f.stored
    ev = se.evaluation
    traces = {s: _trace(c, se, s) for s in ("a", "b")}
    fig, axes = plt.subplots(2, 2, figsize=(11.0, 6.6), sharex=True)
    names = {s: getattr(ev, s).controller or s for s in ("a", "b")}
    shades = {"a": ("#08306b", "#2171b5", "#6baed6", "#9ecae1"), "b": ("#7f2704", "#d94801", "#fd8d3c", "#fdae6b")}
    ymin, ymax = 2000, 1000
    for k, s in enumerate(("a", "b")):
        ax = axes[0][k]
        tr = traces[s]
        if tr is None or not len(tr):
            ax.text(0.5, 0.5, "no trace stored", ha="center", va="center", transform=ax.transAxes)
            continue
        for m in range(tr.pwm.shape[1]):
            ax.plot(tr.t_s, tr.pwm[:, m], lw=0.7, color=shades[s][m % 4], alpha=0.85, label=f"motor {m + 1}")
        live = tr.pwm[tr.pwm > 0]
        if len(live):
            ymin, ymax = min(ymin, int(live.min())), max(ymax, int(live.max()))
        _item_ticks(ax, tr, SIDE_COLOURS[s])
        ax.set_title(f"{'A' if s == 'a' else 'B'}: {names[s]}: motor PWM", color=SIDE_COLOURS[s])
        ax.set_ylabel("PWM (µs)")
        ax.legend(loc="lower center", ncol=4, frameon=False, fontsize=8)
    for k in range(2):
        axes[0][k].set_ylim(ymin - 30, ymax + 30)
    for s in ("a", "b"):
        tr = traces[s]
        if tr is None or not len(tr):
            continue
        r = getattr(ev, s)
        lab = f"{'A' if s == 'a' else 'B'}: {names[s]}"
        axes[1][0].plot(tr.t_s, tr.current_a, lw=0.8, color=SIDE_COLOURS[s], alpha=0.85,
                        label=f"{lab} (mean {r.mean_current_a:.1f} A)")
        axes[1][1].plot(tr.t_s, tr.consumed_mah, lw=1.6, color=SIDE_COLOURS[s],
                        label=f"{lab}: {r.consumed_mah:.1f} mAh")
        for ax in axes[1]:
            _item_ticks(ax, tr, SIDE_COLOURS[s])
    axes[1][0].set_ylabel("current (A)")
    axes[1][0].set_ylim(bottom=0)
    axes[1][0].set_title("battery current")
    axes[1][1].set_ylabel("consumed (mAh)")
    axes[1][1].set_title("battery charge consumed")
    for ax, loc in zip(axes[1], ("lower center", "upper left")):
        ax.set_xlabel("simulation time (s)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc=loc, frameon=False)
        else:
            ax.text(0.5, 0.5, "no trace stored", ha="center", va="center", transform=ax.transAxes)
    conf = ""
    if f.confirmation is not None and f.confirmation.repeats:
        conf = f"; re-flown {f.confirmation.repeats}x: {_pct(f.confirmation.mean)} ± {_pct(f.confirmation.std)}"
    fig.suptitle(f"The finding: {c.label} eval {c.eval_id(se.idx)}, Diff {_pct(se.diff)}{conf} "
                 "(dotted: next mission item)")
    fig.tight_layout()
    return _save(fig, path, dpi)


def fig_status(groups: dict[str, list[CampaignData]], path: Path, dpi: int) -> Path:
    """How the paired runs ended per algorithm (ok, or the first failing side's status), stacked bars."""
    plt = _plt()
    labels = list(groups)
    counts = {lb: {} for lb in labels}
    for lb, cs in groups.items():
        for c in cs:
            for k, v in c.pair_counts().items():
                counts[lb][k] = counts[lb].get(k, 0) + v
    statuses = [s for s in STATUS_COLOURS if any(s in counts[lb] for lb in labels)]
    statuses += sorted({s for lb in labels for s in counts[lb]} - set(statuses))
    fig, ax = plt.subplots(figsize=(7.0, 0.55 * len(labels) + 1.6))
    y = np.arange(len(labels))
    left = np.zeros(len(labels))
    for s in statuses:
        v = np.array([counts[lb].get(s, 0) for lb in labels], dtype=float)
        ax.barh(y, v, left=left, color=STATUS_COLOURS.get(s, "#cccccc"), label=s, height=0.6)
        for i, (x0, w) in enumerate(zip(left, v)):
            if w > 0:
                ax.text(x0 + w / 2, i, str(int(w)), ha="center", va="center", fontsize=8)
        left += v
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("paired runs")
    ax.set_title("How the paired runs ended (ok, or the first failing side's status)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, title="status")
    ax.grid(axis="y", visible=False)
    return _save(fig, path, dpi)


# -- the document (markdown + html from the same blocks) ----------------------------------------
class Doc:
    """A small document model rendered as Markdown and as self-contained HTML (images embedded)."""

    def __init__(self) -> None:
        self.blocks: list[tuple] = []

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def ul(self, items: Sequence[str]) -> None:
        self.blocks.append(("ul", list(items)))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[str]], right: Sequence[int] = ()) -> None:
        self.blocks.append(("table", list(header), [list(r) for r in rows], set(right)))

    def img(self, file: str, alt: str) -> None:
        self.blocks.append(("img", file, alt))

    def code(self, text: str) -> None:
        self.blocks.append(("code", text))

    def markdown(self) -> str:
        out: list[str] = []
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                out.append("#" * b[1] + " " + b[2])
            elif kind == "p":
                out.append(b[1])
            elif kind == "ul":
                out.append("\n".join(f"* {x}" for x in b[1]))
            elif kind == "table":
                header, rows, right = b[1], b[2], b[3]
                esc = [[v.replace("|", "\\|") for v in r] for r in [header] + rows]
                lines = ["| " + " | ".join(esc[0]) + " |",
                         "| " + " | ".join("---:" if i in right else "---" for i in range(len(header))) + " |"]
                lines += ["| " + " | ".join(r) + " |" for r in esc[1:]]
                out.append("\n".join(lines))
            elif kind == "img":
                out.append(f"![{b[2]}]({b[1]})")
            elif kind == "code":
                out.append("```\n" + b[1].rstrip("\n") + "\n```")
        return "\n\n".join(out) + "\n"

    @staticmethod
    def _inline(text: str) -> str:
        t = html.escape(text, quote=False)
        t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
        t = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)
        return t

    def html(self, folder: Path, title: str) -> str:
        parts = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>", f"<title>{html.escape(title)}</title>",
                 "<style>body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1150px;"
                 "margin:2em auto;padding:0 1em;color:#222;line-height:1.45}"
                 "table{border-collapse:collapse;margin:0.8em 0;font-size:0.9em}"
                 "th,td{border:1px solid #ccc;padding:3px 8px}th{background:#f3f3f3}td.r{text-align:right}"
                 "img{max-width:100%;border:1px solid #eee}code,pre{background:#f6f6f6;font-size:0.9em}"
                 "pre{padding:0.6em;overflow-x:auto}h1,h2,h3{margin-top:1.4em}</style></head><body>"]
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                parts.append(f"<h{b[1]}>{self._inline(b[2])}</h{b[1]}>")
            elif kind == "p":
                parts.append(f"<p>{self._inline(b[1])}</p>")
            elif kind == "ul":
                parts.append("<ul>" + "".join(f"<li>{self._inline(x)}</li>" for x in b[1]) + "</ul>")
            elif kind == "table":
                header, rows, right = b[1], b[2], b[3]
                h = "".join(f"<th>{self._inline(v)}</th>" for v in header)
                body = "".join("<tr>" + "".join(f"<td class='r'>{self._inline(v)}</td>" if i in right
                                                else f"<td>{self._inline(v)}</td>" for i, v in enumerate(r)) + "</tr>"
                               for r in rows)
                parts.append(f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>")
            elif kind == "img":
                data = base64.b64encode((folder / b[1]).read_bytes()).decode("ascii")
                parts.append(f"<figure><img alt='{html.escape(b[2])}' src='data:image/png;base64,{data}'>"
                             f"<figcaption>{self._inline(b[2])}</figcaption></figure>")
            elif kind == "code":
                parts.append(f"<pre>{html.escape(b[1])}</pre>")
        parts.append("</body></html>")
        return "\n".join(parts) + "\n"


# -- the report ----------------------------------------------------------------------------------
@dataclass
class ReportResult:
    """What `write_report` wrote, and the summary table it printed."""

    out: Path
    figures: list[Path]
    markdown: Path
    html: Path | None
    missions: list[Path]
    summary_text: str
    points: list[int] = field(default_factory=list)
    rows: list[SummaryRow] = field(default_factory=list)
    finding: TheFinding | None = None


def _mission_rows(ev, mission: Mission) -> list[list[str]]:
    rows = []
    a, b = ev.a.per_item_mah, ev.b.per_item_mah
    held = mission is ev.input.mission or mission.items == ev.input.mission.items
    for i, it in enumerate(mission.items):
        hold = ""
        if it.command in (Command.WAYPOINT, Command.LOITER_TIME):
            hold = with_held(ev, i, "param1") if held else f"{it.param1:.2f}"
        alt = with_held(ev, i, "alt_m") if held and it.command != Command.LAND else f"{it.alt_m:.2f}"
        am = a[i] if i < len(a) else None
        bm = b[i] if i < len(b) else None
        diff = "" if am is None or bm is None else f"{bm - am:+.1f}"
        rows.append([str(i), it.name, f"{it.lat_deg:.7f}", f"{it.lon_deg:.7f}", alt, hold,
                     "" if am is None else f"{am:.1f}", "" if bm is None else f"{bm:.1f}", diff])
    n = len(mission.items)
    for i in range(n, max(len(a), len(b))):
        am = a[i] if i < len(a) else None
        bm = b[i] if i < len(b) else None
        rows.append(["", "(after the last item)", "", "", "", "", "" if am is None else f"{am:.1f}",
                     "" if bm is None else f"{bm:.1f}",
                     "" if am is None or bm is None else f"{bm - am:+.1f}"])
    rows.append(["", "**total**", "", "", "", "", f"{ev.a.consumed_mah:.1f}", f"{ev.b.consumed_mah:.1f}",
                 f"{ev.b.consumed_mah - ev.a.consumed_mah:+.1f}"])
    return rows


_ITEM_HEADER = ["#", "command", "lat (deg)", "lon (deg)", "alt (m)", "hold (s)", "A (mAh)", "B (mAh)", "B - A (mAh)"]
_ITEM_RIGHT = (0, 2, 3, 4, 5, 6, 7, 8)


def _safe(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", label).strip("-") or "x"


def _wind_text(w) -> str:
    if w.speed_mps == 0 and w.gust is None:
        return "calm air"
    t = f"wind from {w.direction_deg:.0f} deg at {w.speed_mps:.2f} m/s"
    if w.gust is not None:
        g = w.gust
        t += f"; gust from {g.direction_deg:.0f} deg, {g.speed_mps:.2f} m/s for {g.duration_s:.1f} s at {g.start_s:.1f} s"
    return t


def write_report(dbs: Sequence[str | Path], out: str | Path, *, at: Sequence[int] = DEFAULT_AT, dpi: int = DPI,
                 write_html: bool = True) -> ReportResult:
    """Write the figures, report.md (+ report.html) and the best mission files into `out`."""
    from harness.missionfile import save_plan, save_waypoints

    if dpi < 50:
        raise InputError(f"--dpi: must be at least 50, got {dpi}")
    campaigns, minimized = load(dbs)
    if not campaigns:                       # fidelity studies only (harness/fidelity.py)
        return _write_fidelity_only(dbs, Path(out), dpi, write_html)
    groups = group(campaigns)
    cols = colours(list(groups))
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError.at(out, "", "--out: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    points, rows = summary(groups, at)
    header, body = summary_table(points, rows)
    finding = the_finding(campaigns)

    figs = [fig_best_so_far(groups, cols, out / FIGURES[0], dpi), fig_boxplot(groups, cols, out / FIGURES[1], dpi),
            fig_trajectories(groups, cols, out / FIGURES[2], dpi)]
    if finding is not None:
        figs.append(fig_pwm_battery(finding, out / FIGURES[3], dpi))
    figs.append(fig_status(groups, out / FIGURES[4], dpi))

    # mission files
    missions: list[Path] = []
    if finding is not None:
        m = finding.stored.evaluation.input.mission
        for p, save in ((out / "best.waypoints", save_waypoints), (out / "best.plan", save_plan)):
            save(p, m, finding.data.home)
            missions.append(p)
    mdir = out / "missions"
    for label, cs in groups.items():
        top = max((c for c in cs if c.best is not None), key=lambda c: c.best.diff, default=None)
        if top is None:
            continue
        mdir.mkdir(exist_ok=True)
        m = top.best.evaluation.input.mission
        for ext, save in ((".waypoints", save_waypoints), (".plan", save_plan)):
            p = mdir / f"{_safe(label)}-best{ext}"
            save(p, m, top.home)
            missions.append(p)

    doc = Doc()
    multi_db = len({c.db for c in campaigns}) > 1
    doc.h(1, "cpsdiff report")
    dbs_text = ", ".join(f"`{d}`" for d in dict.fromkeys(str(c.db) for c in campaigns + minimized))
    a_names = sorted({se.evaluation.a.controller for c in campaigns for se in c.evals if se.evaluation.a.controller})
    b_names = sorted({se.evaluation.b.controller for c in campaigns for se in c.evals if se.evaluation.b.controller})
    doc.p(f"Generated {datetime.now(timezone.utc).isoformat(timespec='seconds')} from {dbs_text}: "
          f"{len(campaigns)} search campaigns, {sum(len(c.evals) for c in campaigns)} evaluations (paired runs). "
          f"Autopilot A: `{', '.join(a_names) or '?'}`; autopilot B: `{', '.join(b_names) or '?'}`; scenario "
          f"{', '.join(f'`{s}`' for s in sorted({c.scenario_name or '?' for c in campaigns}))}. "
          "Diff = |A - B| / min(A, B) of the battery charge consumed over the mission.")

    doc.h(2, "Summary")
    doc.p("Average over each algorithm's campaigns (seeds) of the best Diff found within the first N evaluations"
          " (the paper's Table: AR 46.84 %, HCRR 35.01 %, Random 34.37 % at 100 iterations, on ArduPilot vs PX4)."
          " \"best, re-flown\": the algorithm's best finding flown again (mean ± sd over the re-flights).")
    doc.table(header, body, right=range(1, len(header) - 1))
    if not points:
        doc.p("No campaign reached 30 evaluations: the columns at 30 and 100 are left out; \"final\" is the "
              "best Diff at the end of each campaign.")

    doc.h(2, "Best-so-far Diff vs iteration (Fig. 12)")
    doc.img(FIGURES[0], "Best-so-far Diff vs iteration: mean over seeds, band min..max")
    doc.h(2, "Diff distribution per algorithm (Fig. 14)")
    doc.img(FIGURES[1], "Diff of every evaluation (both runs ok) per algorithm")

    doc.h(2, "The finding")
    if finding is None:
        doc.p("No evaluation has a Diff (no paired run ended ok on both sides).")
    else:
        c, se, conf = finding.data, finding.stored, finding.confirmation
        ev = se.evaluation
        where = f"in `{c.db}` " if multi_db else ""
        ctext = "not confirmed (no re-flights stored: run `cpsdiff confirm`)"
        if conf is not None and conf.repeats:
            ctext = (f"re-flown {conf.repeats} times: mean {_pct(conf.mean)}, sd {_pct(conf.std)}, "
                     f"min {_pct(conf.min)}, max {_pct(conf.max)}"
                     + (f", {conf.failed} re-flights without a Diff" if conf.failed else ""))
        doc.p(f"**{c.label}**, campaign `{c.campaign.name}` {where}evaluation `{c.eval_id(se.idx)}`: Diff "
              f"**{_pct(se.diff)}** in the search, {ctext}. A ({ev.a.controller}) {ev.a.consumed_mah:.1f} mAh in "
              f"{ev.a.flight_time_s:.1f} s over {ev.a.distance_m:.1f} m; B ({ev.b.controller}) "
              f"{ev.b.consumed_mah:.1f} mAh in {ev.b.flight_time_s:.1f} s over {ev.b.distance_m:.1f} m; "
              f"{_wind_text(ev.input.wind)}. Mission files: `best.waypoints`, `best.plan`. "
              f"Smallest sub-mission keeping 90 % of it: `cpsdiff minimize {c.db} --evaluation {c.eval_id(se.idx)}`.")
        top_raw = max((cc.best.diff, cc) for cc in campaigns if cc.best is not None)
        if top_raw[1] is not c or top_raw[1].best.idx != se.idx:
            doc.p(f"The largest Diff the search saw was {_pct(top_raw[0])} ({top_raw[1].label}, "
                  f"`{top_raw[1].eval_id(top_raw[1].best.idx)}`); the finding above is the best *confirmed* one.")
        doc.table(_ITEM_HEADER, _mission_rows(ev, ev.input.mission), right=_ITEM_RIGHT)
        logs = conf.native_logs if conf is not None else []
        if logs:
            doc.p("The autopilots' own logs of its re-flights (PX4 ULog, ArduCopter DataFlash): "
                  + ", ".join(f"`{p}`" for p in logs[:8]) + (f" and {len(logs) - 8} more" if len(logs) > 8 else "")
                  + ".")
        if ev.a.held_items or ev.b.held_items:
            doc.p("Altitudes and holds are the generated input; \"(A x)\" is what autopilot A held and flew "
                  "where that differs (read back after the upload: ArduCopter keeps whole centimetres and whole "
                  "seconds, so a 2.7 s hold is flown as 2 s, and that is part of the difference).")
        doc.img(FIGURES[3], "Motor PWM of both autopilots, battery current and charge consumed over time "
                            "for the finding (Figs. 4-5)")

    doc.h(2, "Best input per algorithm: trajectories (Fig. 13)")
    doc.img(FIGURES[2], "Each algorithm's best input flown by both autopilots (north/east m from home)")

    doc.h(2, "Confirmation")
    conf_rows = []
    for c in campaigns:
        for f in c.findings:
            conf_rows.append([c.label, c.campaign.name, c.eval_id(f.idx), _pct(f.original_diff), str(f.repeats),
                              _pct(f.mean), _pct(f.std), _pct(f.min), _pct(f.max), str(f.failed)])
    if conf_rows:
        doc.p("Each campaign's best inputs flown again (`search.confirm`: top_k inputs x repeats): Diff mean, sample "
              "standard deviation, min and max over the re-flights; \"failed\": re-flights without a Diff. With the "
              "deterministic built-in autopilots the spread is zero.")
        doc.table(["algorithm", "campaign", "evaluation", "search Diff", "re-flights", "mean", "sd", "min", "max",
                   "failed"], conf_rows, right=range(3, 10))
        unconf = [c.campaign.name for c in campaigns if not c.findings and c.best is not None]
        if unconf:
            doc.p(f"Not confirmed: {', '.join(f'`{n}`' for n in unconf)} (`cpsdiff confirm DB`).")
    else:
        doc.p("No confirmation flights are stored: run `cpsdiff confirm DB` (or `cpsdiff search` without "
              "`--no-confirm`); until then every Diff here is from a single flight.")

    doc.h(2, "Status counts")
    statuses = sorted({k for c in campaigns for k in c.pair_counts()}, key=lambda s: (s != "ok", s))
    srows = []
    for label, cs in groups.items():
        tot: dict[str, int] = {}
        per_side = {"a": {}, "b": {}}
        for c in cs:
            for k, v in c.pair_counts().items():
                tot[k] = tot.get(k, 0) + v
            for s in ("a", "b"):
                for k, v in c.side_counts.get(s, {}).items():
                    per_side[s][k] = per_side[s].get(k, 0) + v
        side_text = "; ".join(f"{s.upper()}: " + ", ".join(f"{k} {v}" for k, v in sorted(per_side[s].items()))
                              for s in ("a", "b"))
        srows.append([label] + [str(tot.get(s, 0)) for s in statuses] + [side_text])
    doc.table(["algorithm"] + statuses + ["per autopilot"], srows, right=range(1, len(statuses) + 1))
    doc.img(FIGURES[4], "How the paired runs ended per algorithm")

    doc.h(2, "Best inputs and their per-item consumption")
    doc.p("Charge drawn by each autopilot up to completing each mission item (the paper's intermediate energy at "
          "each command completion point); B - A > 0: B drew more.")
    for label, cs in groups.items():
        top = max((c for c in cs if c.best is not None), key=lambda c: c.best.diff, default=None)
        doc.h(3, label)
        if top is None:
            doc.p("No evaluation with a Diff.")
            continue
        se = top.best
        ev = se.evaluation
        where = f" in `{top.db}`" if multi_db else ""
        doc.p(f"Campaign `{top.campaign.name}`{where} (seed {top.campaign.seed}), evaluation `{top.eval_id(se.idx)}`: "
              f"Diff **{_pct(se.diff)}**; {_wind_text(ev.input.wind)}; files `missions/{_safe(label)}-best.waypoints`, "
              f"`.plan`.")
        doc.table(_ITEM_HEADER, _mission_rows(ev, ev.input.mission), right=_ITEM_RIGHT)

    doc.h(2, "Campaigns")
    crow = []
    for c in campaigns:
        b = c.best
        crow.append(([c.db.name] if multi_db else []) +
                    [f"{c.campaign.name} ({c.campaign.id})", c.label, str(c.campaign.seed), str(len(c.evals)),
                     c.campaign.status, _pct(b.diff if b else None), c.eval_id(b.idx) if b else "-"])
    doc.table((["store"] if multi_db else []) + ["campaign (id)", "algorithm", "seed", "evaluations", "status",
                                                 "best Diff", "best evaluation"], crow)

    if minimized:
        doc.h(2, "Minimised missions (cpsdiff minimize)")
        mrows = []
        for c in minimized:
            if not c.evals:
                continue
            se = c.evals[0]
            pr = c.campaign.params
            mrows.append([c.campaign.name, f"{pr.get('source_campaign', '?')}:{pr.get('source_idx', '?')}",
                          f"{pr.get('original_items', '?')} -> {len(se.evaluation.input.mission)}",
                          _pct(pr.get("original_diff")), _pct(pr.get("target")), _pct(se.diff),
                          " ".join(it.name for it in se.evaluation.input.mission.items)])
        doc.table(["campaign", "source", "items", "source Diff", "required", "Diff", "mission"], mrows,
                  right=(3, 4, 5))

    from harness.fidelity_report import fidelity_section, load_studies, promotion_section

    promotion_section(doc, campaigns)                  # harness/promote.py: the findings on the real pair
    studies = load_studies(dbs)                        # harness/fidelity.py: the built-ins against the real ones
    if studies:
        figs += fidelity_section(doc, studies, out, dpi, multi_db)

    md = out / "report.md"
    md.write_text(doc.markdown(), encoding="utf-8")
    html_path = None
    if write_html:
        html_path = out / "report.html"
        html_path.write_text(doc.html(out, "cpsdiff report"), encoding="utf-8")
    text = text_table(header, body)
    return ReportResult(out, figs, md, html_path, missions, text, points, rows, finding)


def _write_fidelity_only(dbs: Sequence[str | Path], out: Path, dpi: int, write_html: bool) -> ReportResult:
    """The report of stores that hold fidelity studies and no search campaign."""
    from harness.fidelity_report import fidelity_section, load_studies

    if out.exists() and not out.is_dir():
        raise InputError.at(out, "", "--out: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    studies = load_studies(dbs)
    doc = Doc()
    doc.h(1, "cpsdiff report")
    doc.p(f"Generated {datetime.now(timezone.utc).isoformat(timespec='seconds')} from "
          f"{', '.join(f'`{d}`' for d in dict.fromkeys(str(d) for d in dbs))}: {len(studies)} fidelity studies, "
          "no search campaign.")
    figs = fidelity_section(doc, studies, out, dpi, len({s.db for s in studies}) > 1)
    md = out / "report.md"
    md.write_text(doc.markdown(), encoding="utf-8")
    html_path = None
    if write_html:
        html_path = out / "report.html"
        html_path.write_text(doc.html(out, "cpsdiff report"), encoding="utf-8")
    lines = [f"fidelity {s.name}: A |energy err| median {_p(s.a.energy.median_abs)}, B {_p(s.b.energy.median_abs)}, "
             f"Diff Spearman {'-' if s.diff_spearman is None else f'{s.diff_spearman:.3f}'}" for s in studies]
    return ReportResult(out, figs, md, html_path, [], "\n".join(lines))


# -- the command line ----------------------------------------------------------------------------
def _at_list(text: str) -> list[int]:
    try:
        vals = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected iterations like 30,100, got {text!r}") from None
    if not vals or any(v < 1 for v in vals):
        raise argparse.ArgumentTypeError(f"expected positive iterations like 30,100, got {text!r}")
    return vals


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", nargs="+", help="results stores (SQLite) written by cpsdiff search")
    p.add_argument("--out", required=True, help="folder for the figures, report.md / report.html and mission files")
    p.add_argument("--at", type=_at_list, default=list(DEFAULT_AT), metavar="N,N",
                   help="iterations of the summary table (default 30,100; those the campaigns reached)")
    p.add_argument("--dpi", type=int, default=DPI, help=f"figure resolution (default {DPI})")
    p.add_argument("--no-html", action="store_true", help="write report.md only")


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff report`."""
    r = write_report(args.db, args.out, at=args.at, dpi=args.dpi, write_html=not args.no_html)
    if r.rows:                                  # (a store of fidelity studies only has no campaign table)
        print("average best Diff per algorithm:")
    print(r.summary_text)
    if r.finding is not None:
        f = r.finding
        conf = f.confirmation
        ctext = " (unconfirmed)" if conf is None or not conf.repeats else \
            f", re-flown {conf.repeats}x: {_pct(conf.mean)} ± {_pct(conf.std)}"
        print(f"finding: {f.data.label} {f.data.campaign.name} eval {f.data.eval_id(f.stored.idx)}: "
              f"Diff {_pct(f.stored.diff)}{ctext}")
    print(f"report: {r.markdown}" + (f", {r.html}" if r.html else "") + f" ({len(r.figures)} figures, "
          f"{len(r.missions)} mission files in {r.out})")
    return 0
