"""`cpsdiff report DB... --out DIR`: the paper's figures and tables from one or more results stores.

Reads every search campaign of the stores (harness/campaigns/store.py; campaigns written by
`cpsdiff minimize` are listed apart) and groups them by algorithm (by scenario and algorithm when
the stores hold several scenarios); the seeds of one algorithm are its trials. Writes into DIR:

* `fig12_best_so_far.png`: best-so-far Diff vs iteration per algorithm, the mean over its
  campaigns (seeds) with its 95 % t interval as a band (the paper's Fig. 12);
* `fig14_diff_boxplot.png`: the distribution of every evaluation's Diff per algorithm (Fig. 14);
* `fig13_trajectories.png`: each algorithm's best input flown by both autopilots, north/east
  metres from home, with the mission's waypoints and the fence (Fig. 13);
* `fig4_5_pwm_battery.png`: motor PWM of both autopilots, current and consumed mAh over time for
  the finding (the best confirmed input; Figs. 4-5);
* `status_counts.png`: how the paired runs ended, per algorithm;
* `report.md` and `report.html` (the same content, images embedded): summary table (average best
  Diff at 10, 30, 100 and 1,000 iterations, or at what the campaigns reached), the comparison of the
  algorithms over seeds (harness/analysis/comparison.py: A12, Mann-Whitney U, Holm), campaigns, statuses,
  confirmation (mean and spread of each re-flown finding), the best inputs with their per-item
  consumption on both sides, minimised missions;
* `best.waypoints`, `best.plan`: the finding's mission (QGC WPL 110 / QGroundControl plan), and
  `missions/<algorithm>-best.{waypoints,plan}` for each algorithm's best.

The summary table is printed to stdout too.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Sequence


from harness.errors import InputError
from harness.analysis.data import DEFAULT_AT, DPI, FIGURES, TheFinding, colours, group, load, the_finding
from harness.analysis.figures import fig_best_so_far, fig_boxplot, fig_pwm_battery, fig_status, fig_trajectories
from harness.analysis.tables import ITEM_HEADER, ITEM_RIGHT, SummaryRow, mission_rows, pct, pct_value, summary, summary_table, text_table, wind_text
from harness.analysis.writers import Doc, safe_name
from harness.paths import absolute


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
    comparison: Any = None                   # harness.analysis.comparison.Comparison


def write_report(dbs: Sequence[str | Path], out: str | Path, *, at: Sequence[int] = DEFAULT_AT, dpi: int = DPI,
                 write_html: bool = True, target: float | None = None) -> ReportResult:
    """Write the figures, report.md (+ report.html) and the best mission files into `out`.

    `at`: the budgets of the summary and the comparison; `target`: the Diff (fraction) whose evaluations to
    reach are counted (default: random's mean best at the largest budget its campaigns reached)."""
    from harness.analysis.comparison import compare
    from harness.analysis.comparison_report import comparison_section, comparison_text

    from harness.station.missionfile import save_plan, save_waypoints

    if dpi < 50:
        raise InputError(f"--dpi: must be at least 50, got {dpi}")
    campaigns, minimized = load(dbs)
    if not campaigns:                       # fidelity studies or checks only (harness/campaigns/fidelity.py, check.py)
        return _write_without_campaigns(dbs, Path(out), dpi, write_html)
    groups = group(campaigns)
    cols = colours(list(groups))
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError.at(out, "", "--out: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    points, rows = summary(groups, at)
    header, body = summary_table(points, rows)
    finding = the_finding(campaigns)
    comp = compare({label: [c.best_so_far() for c in cs] for label, cs in groups.items()}, at, target=target)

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
            p = mdir / f"{safe_name(label)}-best{ext}"
            save(p, m, top.home)
            missions.append(p)

    doc = Doc()
    multi_db = len({c.db for c in campaigns}) > 1
    doc.h(1, "cpsdiff report")
    dbs_text = ", ".join(f"`{d}`" for d in dict.fromkeys(str(c.db) for c in campaigns + minimized))
    a_names = sorted({str(x) for c in campaigns for x in c.rows["controller_a"] if x})
    b_names = sorted({str(x) for c in campaigns for x in c.rows["controller_b"] if x})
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
        doc.p(f"No campaign reached {min(at)} evaluations: the columns of the budgets are left out; \"final\" is "
              "the best Diff at the end of each campaign.")

    comparison_section(doc, comp)

    doc.h(2, "Best-so-far Diff vs iteration (Fig. 12)")
    doc.img(FIGURES[0], "Best-so-far Diff vs iteration: mean over seeds, band: its 95 % t interval")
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
            ctext = (f"re-flown {conf.repeats} times: mean {pct(conf.mean)}, sd {pct(conf.std)}, "
                     f"min {pct(conf.min)}, max {pct(conf.max)}"
                     + (f", {conf.failed} re-flights without a Diff" if conf.failed else ""))
        doc.p(f"**{c.label}**, campaign `{c.campaign.name}` {where}evaluation `{c.eval_id(se.idx)}`: Diff "
              f"**{pct(se.diff)}** in the search, {ctext}. A ({ev.a.controller}) {ev.a.consumed_mah:.1f} mAh in "
              f"{ev.a.flight_time_s:.1f} s over {ev.a.distance_m:.1f} m; B ({ev.b.controller}) "
              f"{ev.b.consumed_mah:.1f} mAh in {ev.b.flight_time_s:.1f} s over {ev.b.distance_m:.1f} m; "
              f"{wind_text(ev.input.wind)}. Mission files: `best.waypoints`, `best.plan`. "
              f"Smallest sub-mission keeping 90 % of it: `cpsdiff minimize {c.db} --evaluation {c.eval_id(se.idx)}`.")
        # the first campaign of the largest Diff (campaigns that tie, e.g. random and hcrr starting from the
        # same first input, are not compared beyond it)
        raw = max((cc for cc in campaigns if cc.best is not None), key=lambda cc: cc.best.diff)
        if raw is not c or raw.best.idx != se.idx:
            doc.p(f"The largest Diff the search saw was {pct(raw.best.diff)} ({raw.label}, "
                  f"`{raw.eval_id(raw.best.idx)}`); the finding above is the best *confirmed* one.")
        doc.table(ITEM_HEADER, mission_rows(ev, ev.input.mission), right=ITEM_RIGHT)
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
            conf_rows.append([c.label, c.campaign.name, c.eval_id(f.idx), pct(f.original_diff), str(f.repeats),
                              pct(f.mean), pct(f.std), pct(f.min), pct(f.max), str(f.failed)])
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
              f"Diff **{pct(se.diff)}**; {wind_text(ev.input.wind)}; files `missions/{safe_name(label)}-best.waypoints`, "
              f"`.plan`.")
        doc.table(ITEM_HEADER, mission_rows(ev, ev.input.mission), right=ITEM_RIGHT)

    doc.h(2, "Campaigns")
    crow = []
    for c in campaigns:
        b = c.best
        crow.append(([c.db.name] if multi_db else []) +
                    [f"{c.campaign.name} ({c.campaign.id})", c.label, str(c.campaign.seed), str(len(c.evals)),
                     c.campaign.status, pct(b.diff if b else None), c.eval_id(b.idx) if b else "-"])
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
                          pct(pr.get("original_diff")), pct(pr.get("target")), pct(se.diff),
                          " ".join(it.name for it in se.evaluation.input.mission.items)])
        doc.table(["campaign", "source", "items", "source Diff", "required", "Diff", "mission"], mrows,
                  right=(3, 4, 5))

    from harness.analysis.fidelity_report import fidelity_section, load_studies, promotion_section

    promotion_section(doc, campaigns)                  # harness/campaigns/promote.py: the findings on the real pair
    studies = load_studies(dbs)                        # harness/campaigns/fidelity.py: the built-ins against the real ones
    if studies:
        figs += fidelity_section(doc, studies, out, dpi, multi_db)
    from harness.analysis.check_report import check_lines, check_section, load_checks

    checks = load_checks(dbs)                          # harness/campaigns/check.py: energy regression checks
    if checks:
        check_section(doc, checks)

    md = out / "report.md"
    md.write_text(doc.markdown(), encoding="utf-8")
    html_path = None
    if write_html:
        html_path = out / "report.html"
        html_path.write_text(doc.html(out, "cpsdiff report"), encoding="utf-8")
    text = text_table(header, body)
    if len(groups) > 1 or any(len(cs) > 1 for cs in groups.values()):
        text += "\ncomparison over seeds:\n" + comparison_text(comp)
    text += f"\n{check_lines(checks)}" if checks else ""
    return ReportResult(out, figs, md, html_path, missions, text, points, rows, finding, comp)


def _write_without_campaigns(dbs: Sequence[str | Path], out: Path, dpi: int, write_html: bool) -> ReportResult:
    """The report of stores that hold fidelity studies or checks and no search campaign."""
    from harness.analysis.check_report import check_lines, check_section, load_checks
    from harness.analysis.fidelity_report import fidelity_section, load_studies

    if out.exists() and not out.is_dir():
        raise InputError.at(out, "", "--out: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    studies = load_studies(dbs)
    checks = load_checks(dbs)
    doc = Doc()
    doc.h(1, "cpsdiff report")
    doc.p(f"Generated {datetime.now(timezone.utc).isoformat(timespec='seconds')} from "
          f"{', '.join(f'`{d}`' for d in dict.fromkeys(str(d) for d in dbs))}: {len(studies)} fidelity studies, "
          f"{len(checks)} checks, no search campaign.")
    figs = fidelity_section(doc, studies, out, dpi, len({s.db for s in studies}) > 1) if studies else []
    if checks:
        check_section(doc, checks)
    md = out / "report.md"
    md.write_text(doc.markdown(), encoding="utf-8")
    html_path = None
    if write_html:
        html_path = out / "report.html"
        html_path.write_text(doc.html(out, "cpsdiff report"), encoding="utf-8")
    lines = [f"fidelity {s.name}: A |energy err| median {pct_value(s.a.energy.median_abs)}, B {pct_value(s.b.energy.median_abs)}, "
             f"Diff Spearman {'-' if s.diff_spearman is None else f'{s.diff_spearman:.3f}'}" for s in studies]
    if checks:
        lines.append(check_lines(checks))
    return ReportResult(out, figs, md, html_path, [], "\n".join(lines))


def _at_list(text: str) -> list[int]:
    try:
        vals = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected iterations like 30,100, got {text!r}") from None
    if not vals or any(v < 1 for v in vals):
        raise argparse.ArgumentTypeError(f"expected positive iterations like 30,100, got {text!r}")
    return vals


def _target_pct(text: str) -> float:
    try:
        v = float(text.strip().rstrip("%"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a Diff in percent like 45, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive Diff in percent, got {text!r}")
    return v / 100.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", nargs="+", type=absolute, help="results stores (SQLite) written by cpsdiff search")
    p.add_argument("--out", required=True, type=absolute, help="folder for the figures, report.md / report.html and mission files")
    p.add_argument("--at", type=_at_list, default=list(DEFAULT_AT), metavar="N,N",
                   help="budgets (evaluations) of the summary and the comparison (default "
                        f"{','.join(map(str, DEFAULT_AT))}; those the campaigns reached)")
    p.add_argument("--target", type=_target_pct, metavar="PCT",
                   help="the Diff (%%) whose evaluations to reach the comparison counts (default: random's mean "
                        "best at the largest budget its campaigns reached)")
    p.add_argument("--dpi", type=int, default=DPI, help=f"figure resolution (default {DPI})")
    p.add_argument("--no-html", action="store_true", help="write report.md only")


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff report`."""
    r = write_report(args.db, args.out, at=args.at, dpi=args.dpi, write_html=not args.no_html, target=args.target)
    if r.rows:                                  # (a store of fidelity studies only has no campaign table)
        print("average best Diff per algorithm:")
    print(r.summary_text)
    if r.finding is not None:
        f = r.finding
        conf = f.confirmation
        ctext = " (unconfirmed)" if conf is None or not conf.repeats else \
            f", re-flown {conf.repeats}x: {pct(conf.mean)} ± {pct(conf.std)}"
        print(f"finding: {f.data.label} {f.data.campaign.name} eval {f.data.eval_id(f.stored.idx)}: "
              f"Diff {pct(f.stored.diff)}{ctext}")
    print(f"report: {r.markdown}" + (f", {r.html}" if r.html else "") + f" ({len(r.figures)} figures, "
          f"{len(r.missions)} mission files in {r.out})")
    return 0
