"""The report's figures (matplotlib, Agg): best-so-far, Diff boxplot, trajectories, PWM and battery, statuses."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from harness.errors import InputError
from harness.model import Command, Home
from harness.analysis.data import CampaignData, DPI, PAPER_AT_100, SIDE_COLOURS, STATUS_COLOURS, TheFinding
from harness.analysis.tables import pct


def pyplot():
    """matplotlib.pyplot on the Agg backend with the report's style (imported only when a figure is drawn)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9,
                         "axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False,
                         "axes.spines.right": False, "savefig.dpi": DPI, "figure.dpi": 100})
    return plt


def save_figure(fig, path: Path, dpi: int) -> Path:
    """Write a figure as PNG (tight box) and close it; returns the path."""
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def fig_best_so_far(groups: dict[str, list[CampaignData]], cols: dict[str, str], path: Path, dpi: int) -> Path:
    """Fig. 12: mean best-so-far Diff (%) vs iteration per algorithm, band = its 95 % t interval over the campaigns
    (drawn while at least half of them reached the iteration)."""
    from harness.analysis.comparison import band

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    curves = {}
    for label, cs in groups.items():
        mean, lo, hi, count = band([c.best_so_far() for c in cs])
        # drawn while at least half of the group's campaigns are in the mean: one campaign extended
        # past the others (random's seed 1 to 180) would otherwise draw a "mean" of one
        keep = int(np.count_nonzero(count >= max(1, (len(cs) + 1) // 2)))
        curves[label] = (mean[:keep], lo[:keep], hi[:keep])
    longest = max([1] + [len(m) for m, _, _ in curves.values()])
    for label, cs in groups.items():
        mean, lo, hi = curves[label]
        if len(mean) == 0:
            continue
        x = np.arange(1, len(mean) + 1)
        seeds = len(cs)
        ax.plot(x, 100.0 * mean, color=cols[label], lw=2.0,
                label=f"{label} ({seeds} {'seed' if seeds == 1 else 'seeds'})",
                marker="o" if longest <= 40 else None, ms=3.5)
        ok = np.isfinite(lo)
        if ok.any():
            ax.fill_between(x, 100.0 * np.where(ok, lo, np.nan), 100.0 * np.where(ok, hi, np.nan), color=cols[label],
                            alpha=0.15, lw=0)
    for alg, v in PAPER_AT_100.items():
        label = next((lb for lb in groups if lb.split(" ", 1)[0] == alg), None)
        if label is not None and longest >= 100:
            ax.plot([100], [v], marker="*", ms=11, color=cols[label], mec="black", mew=0.6, ls="none", clip_on=False,
                    zorder=5)
    if longest > 150:
        ax.set_xscale("log")
    else:
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration (paired runs evaluated)" + (", log scale" if longest > 150 else ""))
    ax.set_ylabel("best Diff so far (%)")
    ax.set_xlim(1, max(longest, 2))
    ax.set_ylim(bottom=0)
    ax.set_title("Best-so-far Diff per algorithm (mean over seeds; band: 95 % t interval)")
    handles, labels = ax.get_legend_handles_labels()
    if longest >= 100 and any(lb.split(" ", 1)[0] in PAPER_AT_100 for lb in groups):
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], marker="*", ms=11, color="white", mec="black", mew=0.6, ls="none"))
        labels.append("paper, at 100")
    # beside the axes: inside, six algorithms' labels cover the curves they name
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save_figure(fig, path, dpi)


def fig_boxplot(groups: dict[str, list[CampaignData]], cols: dict[str, str], path: Path, dpi: int) -> Path:
    """Fig. 14: every evaluation's Diff (%) per algorithm, box plots with the points over them."""
    plt = pyplot()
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
    return save_figure(fig, path, dpi)


def _ned(home: Home, lat: float, lon: float) -> tuple[float, float]:
    from aircraft.geo import ned_from_geodetic

    n, e, _d = ned_from_geodetic(home, lat, lon, home.alt_m)
    return n, e


def _trace(c: CampaignData, se, side: str):
    from harness.station.telemetry import load_trace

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
    plt = pyplot()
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
        ax.set_title(f"{label}: Diff {pct(se.diff)} (eval {c.eval_id(se.idx)})\n"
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
    return save_figure(fig, path, dpi)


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
    plt = pyplot()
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
        conf = f"; re-flown {f.confirmation.repeats}x: {pct(f.confirmation.mean)} ± {pct(f.confirmation.std)}"
    fig.suptitle(f"The finding: {c.label} eval {c.eval_id(se.idx)}, Diff {pct(se.diff)}{conf} "
                 "(dotted: next mission item)")
    fig.tight_layout()
    return save_figure(fig, path, dpi)


def fig_status(groups: dict[str, list[CampaignData]], path: Path, dpi: int) -> Path:
    """How the paired runs ended per algorithm (ok, or the first failing side's status), stacked bars."""
    plt = pyplot()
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
    return save_figure(fig, path, dpi)
