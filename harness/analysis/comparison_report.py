"""The report's comparison of the algorithms (harness/analysis/comparison.py) as tables, text and its stdout form."""
from __future__ import annotations

from harness.analysis.comparison import Comparison
from harness.analysis.tables import text_table
from harness.analysis.writers import Doc


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.2f} %"


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.001 else f"{p:.3f}"


def _versus_cells(v) -> list[str]:
    if v is None:
        return ["", "", "", ""]
    return [f"{v.a12:.2f} ({v.magnitude})", f"{v.u:g}", _p(v.p), _p(v.p_holm)]


def budget_table(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    """Per algorithm and budget: campaigns, mean [95 % CI], median, IQR, and A12 / U / p / Holm p against the baseline."""
    base = comp.baseline or "baseline"
    header = ["algorithm", "budget", "campaigns", "mean best", "95 % CI", "median", "IQR",
              f"A12 vs {base}", "U", "p", "p (Holm)"]
    body = []
    for r in comp.rows:
        ci = "-" if r.ci is None else f"{100 * r.ci[0]:.2f} .. {100 * r.ci[1]:.2f} %"
        body.append([r.label, str(r.budget), f"{r.n}" + ("" if r.n == r.of else f" of {r.of}"), _pct(r.mean), ci,
                     _pct(r.median), f"{100 * r.q1:.2f} .. {100 * r.q3:.2f} %"] + _versus_cells(r.versus_baseline))
    return header, body


def pairwise_table(comp: Comparison, budget: int) -> tuple[list[str], list[list[str]]]:
    """Every pair of algorithms at one budget: A12 of the first against the second, U, p and Holm's p."""
    header = ["first", "second", "campaigns", "A12 (first > second)", "U", "p", "p (Holm)"]
    body = [[v.first, v.second, f"{v.n_first} vs {v.n_second}"] + _versus_cells(v)
            for v in comp.pairwise if v.budget == budget]
    return header, body


def reach_table(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    """Per algorithm: campaigns that reached the target, the median evaluations to it, each campaign's."""
    header = ["algorithm", "reached", "median evaluations", "per campaign"]
    body = []
    for r in comp.reach:
        med = "not reached by half" if r.median is None else f"{r.median:g}"
        each = ", ".join("-" if e is None else str(e) for e in r.evaluations)
        body.append([r.label, f"{r.reached} of {len(r.evaluations)}", med, each])
    return header, body


METHODS = ("Each algorithm's campaigns (seeds) are its trials; compared is each campaign's best Diff within its "
           "first n evaluations (0 when it had none), at each budget n some campaign reached. Mean with Student's "
           "t 95 % interval, median and quartiles (IQR) over the campaigns; the Mann-Whitney U test (two-sided; "
           "exact for samples of at most 8 without ties, else normal with tie and continuity corrections; U of "
           "the first sample) and the Vargha-Delaney A12 (P(X > Y) + P(X = Y) / 2: 0.5 no effect, 0.56 / 0.64 / "
           "0.71 small / medium / large); p-values Holm-corrected per budget, the comparisons against {base} "
           "one family and all pairs another (docs/search.md).")


def comparison_section(doc: Doc, comp: Comparison) -> None:
    """The report's section "Comparing the algorithms"."""
    doc.h(2, "Comparing the algorithms")
    if not comp.rows:
        doc.p("No campaign has evaluations to compare.")
        return
    doc.p(METHODS.format(base=comp.baseline or "the baseline"))
    header, body = budget_table(comp)
    doc.table(header, body, right=range(1, len(header)))
    if comp.pairwise:
        for n in comp.budgets:
            header, body = pairwise_table(comp, n)
            if body:
                doc.h(3, f"Pairwise at {n} evaluations")
                doc.table(header, body, right=range(2, len(header)))
    if comp.target is not None:
        doc.h(3, f"Evaluations to reach {100 * comp.target:.2f} %")
        doc.p(f"Target: {comp.target_how}. Per campaign the first evaluation whose best-so-far Diff is at or above "
              "it (\"-\": not within the campaign); the median counts those as later than any.")
        header, body = reach_table(comp)
        doc.table(header, body, right=(1, 2))


def comparison_text(comp: Comparison) -> str:
    """The comparison's main table for the terminal (printed by `cpsdiff report`)."""
    if not comp.rows:
        return ""
    header, body = budget_table(comp)
    lines = [text_table(header, body)]
    if comp.target is not None:
        h, b = reach_table(comp)
        lines.append(f"evaluations to reach {100 * comp.target:.2f} % ({comp.target_how}):")
        lines.append(text_table(h[:3], [r[:3] for r in b]))
    return "\n".join(lines)
