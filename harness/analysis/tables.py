"""The report's tables: the summary (best Diff at N iterations), per-item consumption, and their text forms."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from harness.codec import with_held
from harness.model import Command, Mission
from harness.analysis.data import CampaignData, DEFAULT_AT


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
            ctext = (f"{pct(top.mean)} ± {pct(top.std)}" if top.mean is not None else "no Diff") + \
                    f" ({top.repeats}x)"
        rows.append(SummaryRow(label, len(cs), sum(len(c.evals) for c in cs), vals, fm, fs,
                               100.0 * max(all_d) if all_d else None, ctext))
    return points, rows


def pct(x: float | None, digits: int = 2) -> str:
    """A fraction as a percentage ('-' for None)."""
    if x is None:
        return "-"
    if not math.isfinite(x):
        return "inf"
    return f"{x * 100:.{digits}f} %"


def pct_value(x: float | None) -> str:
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
            cells.append(pct_value(v) + ("" if k == r.campaigns else f" ({k} of {r.campaigns})"))
        cells.append("-" if r.final_mean is None else f"{r.final_mean:.2f} %" if r.campaigns == 1
                     else f"{r.final_mean:.2f} ± {r.final_std:.2f} %")
        cells.append(pct_value(r.best))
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


def mission_rows(ev, mission: Mission) -> list[list[str]]:
    """The per-item table of an evaluation: each item as flown (held values) with both sides' mAh and the totals."""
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


ITEM_HEADER = ["#", "command", "lat (deg)", "lon (deg)", "alt (m)", "hold (s)", "A (mAh)", "B (mAh)", "B - A (mAh)"]


ITEM_RIGHT = (0, 2, 3, 4, 5, 6, 7, 8)


def wind_text(w) -> str:
    """The scenario's wind in words (calm air, or direction, speed and gust)."""
    if w.speed_mps == 0 and w.gust is None:
        return "calm air"
    t = f"wind from {w.direction_deg:.0f} deg at {w.speed_mps:.2f} m/s"
    if w.gust is not None:
        g = w.gust
        t += f"; gust from {g.direction_deg:.0f} deg, {g.speed_mps:.2f} m/s for {g.duration_s:.1f} s at {g.start_s:.1f} s"
    return t
