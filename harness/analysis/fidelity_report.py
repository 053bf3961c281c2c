"""The report's fidelity and promotion sections (`cpsdiff report`, harness/analysis/report.py).

* **Fidelity** (harness/campaigns/fidelity.py), per study: per family the energy, flight-time and per-item
  errors (|error| median / p90 / max, signed mean) next to the real runs' own spread; per phase the
  energy on both sides, the error and its share of the gap; the built-in Diff against the real
  Diff per input with their Spearman rank correlation, and the figure `fidelity_<db>_<id>.png`
  (built-in against real energy per family, and built-in against real Diff, real spread as bars);
* **Promotion** (harness/campaigns/promote.py), per campaign promoted: each finding's built-in Diff next to
  its Diff on the other pair (mean, sd, min, max over its flights).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

from harness.analysis.data import DPI, SIDE_COLOURS
from harness.analysis.figures import pyplot, save_figure
from harness.analysis.tables import pct
from harness.analysis.writers import Doc
from harness.paths import distinct

_FAMILY_HEADER = ["family", "built-in", "real", "inputs", "|energy err| median", "p90", "max", "signed mean",
                  "signed median", "flight time err (median)", "|flight time err| median", "|item energy err| median",
                  "item p90", "item max", "real spread (median)"]


def _p(x: float | None, sign: bool = False) -> str:
    if x is None:
        return "-"
    return f"{x:+.2f} %" if sign else f"{x:.2f} %"


def load_studies(dbs: Sequence[str | Path]) -> list:
    """Every fidelity study of the stores, summarised (harness.campaigns.fidelity.StudySummary), in store order."""
    from harness.campaigns.fidelity import summarize
    from harness.campaigns.store import Store

    out = []
    for db in distinct(dbs):
        with Store(db) as store:
            out += [summarize(store, st.id) for st in store.studies()]
    return out


def fig_fidelity(s, path: Path, dpi: int = DPI) -> Path:
    """Built-in against real energy per family, and built-in against real Diff per input (real: mean ± sd)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14.0, 4.6))
    for ax, side, fam in ((axes[0], "a", s.a), (axes[1], "b", s.b)):
        xs, ys, es = [], [], []
        for r in s.rows:
            j = getattr(r, side).to_json()
            if j["builtin_mah"] is not None and j["real_mah_mean"] is not None:
                xs.append(j["real_mah_mean"])
                ys.append(j["builtin_mah"])
                es.append(j["real_mah_std"] or 0.0)
        if xs:
            ax.errorbar(xs, ys, xerr=es, fmt="o", ms=4, color=SIDE_COLOURS[side], ecolor="0.5", elinewidth=0.8,
                        capsize=2)
            lo, hi = min(xs + ys), max(xs + ys)
            pad = 0.05 * max(hi - lo, hi, 1.0)
            lo, hi = max(0.0, lo - pad), hi + pad
            ax.plot([lo, hi], [lo, hi], color="0.4", lw=0.8, ls="--", label="built-in = real")
            ax.set_xlim(lo, hi)
            ax.set_ylim(lo, hi)
            ax.legend(loc="upper left", frameon=False)
        ax.set_xlabel(f"real {side.upper()} (mAh, mean ± sd)")
        ax.set_ylabel(f"built-in {side.upper()} (mAh)")
        ax.set_title(f"{side.upper()}: {fam.builtin} vs {fam.real.rsplit('/', 1)[-1]}\n"
                     f"|energy err| median {_p(fam.energy.median_abs)}, p90 {_p(fam.energy.p90_abs)} (n = {fam.n})",
                     fontsize=9)
    ax = axes[2]
    rows = s.diff_pairs()
    if rows:
        xs = [100.0 * r.real_diff for r in rows]
        ys = [100.0 * r.builtin_diff for r in rows]
        es = [100.0 * (r.real_diff_std or 0.0) for r in rows]
        ax.errorbar(xs, ys, xerr=es, fmt="o", ms=4, color="#6a3d9a", ecolor="0.5", elinewidth=0.8, capsize=2)
        hi = max(xs + ys + [1.0]) * 1.05
        ax.plot([0, hi], [0, hi], color="0.4", lw=0.8, ls="--", label="built-in = real")
        ax.set_xlim(0, hi)
        ax.set_ylim(0, hi)
        ax.legend(loc="upper left", frameon=False)
    rho = s.diff_spearman
    ax.set_xlabel("real pair's Diff (%, mean ± sd over the repeats)")
    ax.set_ylabel("built-in pair's Diff (%)")
    ax.set_title(f"Diff per input: Spearman {'-' if rho is None else f'{rho:.3f}'} (n = {len(rows)})", fontsize=9)
    fig.suptitle(f"Fidelity study {s.name}: built-in pair against real pair")
    fig.tight_layout()
    return save_figure(fig, path, dpi)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-") or "x"


def fidelity_section(doc: Doc, studies: Sequence, out: Path, dpi: int = DPI, multi_db: bool = False) -> list[Path]:
    """Append the fidelity section for these studies to `doc`; returns the figures written into `out`."""
    from harness.campaigns.phases import PHASES

    figs: list[Path] = []
    doc.h(2, "Fidelity: the built-ins against the real autopilots")
    doc.p("Each input flown on the built-in pair (once: the built-ins are deterministic) and on the real pair "
          "(repeated: real SITL binaries are not bit-reproducible). Errors are (built-in - real mean) / real mean; "
          "negative: the built-in draws less (or flies shorter). \"real spread\": sample standard deviation of the "
          "real flights' energy, % of their mean, to read the error against. Phases: docs/fidelity.md.")
    for s in studies:
        where = f" in `{s.db}`" if multi_db else ""
        doc.h(3, f"Study `{s.name}`{where}")
        doc.p(f"{len(s.rows)} inputs, {s.builtin_flights} built-in and {s.real_flights} real paired flights "
              f"({s.status}). Built-in pair `{s.builtin_a}` / `{s.builtin_b}`; real pair `{s.real_a}` / `{s.real_b}`.")
        rows = []
        for f in (s.a, s.b):
            rows.append([f.side.upper(), f"`{f.builtin}`", f"`{f.real}`", str(f.n), _p(f.energy.median_abs),
                         _p(f.energy.p90_abs), _p(f.energy.max_abs), _p(f.energy.mean, True), _p(f.energy.median, True),
                         _p(f.flight_time.median, True), _p(f.flight_time.median_abs), _p(f.item_energy.median_abs),
                         _p(f.item_energy.p90_abs), _p(f.item_energy.max_abs), _p(f.real_spread_median_pct)])
        doc.table(_FAMILY_HEADER, rows, right=range(3, len(_FAMILY_HEADER)))
        rho = s.diff_spearman
        bb, br = s.best("builtin"), s.best("real")
        text = (f"Diff, built-in pair against real pair: Spearman rank correlation **"
                f"{'-' if rho is None else f'{rho:.3f}'}** over {len(s.diff_pairs())} inputs.")
        if bb is not None:
            text += (f" The built-in pair's best input (#{bb['idx']} {bb['label']}, built-in {pct(bb['builtin_diff'])},"
                     f" real {pct(bb['real_diff'])}) is number {bb['rank_on_other_pair']} of {bb['of']} on the real "
                     f"pair; the real pair's best (#{br['idx']} {br['label']}, real {pct(br['real_diff'])}) is number "
                     f"{br['rank_on_other_pair']} on the built-in pair.")
        doc.p(text)
        name = f"fidelity_{_safe(s.db.stem)}_{s.study_id}.png"
        figs.append(fig_fidelity(s, out / name, dpi))
        doc.img(name, "Built-in against real energy per family, and built-in against real Diff per input")
        prow = []
        for f in (s.a, s.b):
            for p in f.phases:
                prow.append([f.side.upper(), p.phase, str(p.n), f"{p.real_mah:.1f}", f"{p.builtin_mah:.1f}",
                             _p(p.energy_err_pct, True), _p(p.median_abs_energy_err_pct), f"{p.real_s:.1f}",
                             f"{p.builtin_s:.1f}", _p(p.time_err_pct, True), _p(p.share_of_gap_pct, True)])
        doc.p(f"Per phase ({', '.join(PHASES)}), summed over the comparable inputs; \"share of gap\": the phase's "
              "built-in minus real energy as a share of the real energy of the whole flights, so the shares add up "
              "to the family's aggregate energy error.")
        doc.table(["family", "phase", "inputs", "real mAh", "built-in mAh", "energy err", "|energy err| median",
                   "real s", "built-in s", "time err", "share of gap"], prow, right=range(2, 11))
        irow = []
        for r in s.rows:
            cells = [str(r.idx), r.label]
            for side in ("a", "b"):
                j = getattr(r, side).to_json()
                cells += ["-" if j["builtin_mah"] is None else f"{j['builtin_mah']:.1f}",
                          "-" if j["real_mah_mean"] is None else
                          f"{j['real_mah_mean']:.1f}" + ("" if j["real_mah_std"] is None else f" ± {j['real_mah_std']:.1f}"),
                          _p(j["energy_err_pct"], True),
                          ",".join([j["builtin_status"] or "-"] + j["real_statuses"])]
            cells += [pct(r.builtin_diff), pct(r.real_diff) + ("" if r.real_diff_std is None
                                                                 else f" ± {pct(r.real_diff_std)}")]
            irow.append(cells)
        doc.table(["#", "input", "A built-in mAh", "A real mAh", "A err", "A statuses (built-in, real)", "B built-in mAh", "B real mAh",
                   "B err", "B statuses (built-in, real)", "Diff built-in", "Diff real"], irow, right=(0, 2, 3, 4, 6, 7, 8, 10, 11))
    return figs


def promotion_rows(campaigns: Sequence) -> list[list[str]]:
    """One row per promoted finding of the campaigns (harness/analysis/report.py CampaignData)."""
    from harness.campaigns.promote import promoted
    from harness.campaigns.store import Store

    rows = []
    for c in campaigns:
        with Store(c.db) as store:
            found = promoted(store, c.campaign.id)
        for p in found:
            rows.append([c.label, c.campaign.name, c.eval_id(p.idx), pct(p.builtin_diff),
                         pct(p.builtin_confirmed) if p.builtin_confirmed is not None else "-",
                         f"`{p.spec_a}` / `{p.spec_b}`", str(p.repeats), pct(p.mean), pct(p.std), pct(p.min),
                         pct(p.max), str(p.failed)])
    return rows


def promotion_section(doc: Doc, campaigns: Sequence) -> None:
    """Append the promotion section (when any campaign was promoted) to `doc`."""
    rows = promotion_rows(campaigns)
    if not rows:
        return
    doc.h(2, "Promotion: the findings on the real pair")
    doc.p("Each campaign's best findings (by built-in Diff) flown again on another pair, the real autopilots "
          "(`search.promote` / `cpsdiff promote`): the built-in Diff the search saw next to the Diff on that pair, "
          "mean, sample standard deviation, min and max over its flights, best real mean first; \"failed\": "
          "flights without a Diff.")
    doc.table(["algorithm", "campaign", "evaluation", "built-in Diff", "built-in re-flown", "pair", "flights",
               "real mean", "sd", "min", "max", "failed"], rows, right=(3, 4, 6, 7, 8, 9, 10, 11))
