"""The report's section on energy regression checks (`cpsdiff report`, harness/analysis/report.py).

Per check stored (harness/campaigns/check.py): the baseline and candidate, the settings, and the
table `cpsdiff check --markdown` writes (harness/campaigns/check_outputs.py): one row per entry with
its verdict, both sides' energy and flight time, the change with its interval, p, A12 and the
noise floor next to it; then why each entry that is not `same` got its verdict.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from harness.analysis.writers import Doc
from harness.paths import distinct


def load_checks(dbs: Sequence[str | Path]) -> list:
    """Every check of the stores (harness.campaigns.check.CheckResult), judged as its last run was, in store order."""
    from harness.campaigns.check import stored_check
    from harness.campaigns.store import Store

    out = []
    for db in distinct(dbs):
        with Store(db) as store:
            out += [stored_check(store, rec) for rec in store.checks()]
    return out


def check_section(doc: Doc, checks: Sequence) -> None:
    """The checks as one section of the report: a table per check."""
    from harness.campaigns.check_outputs import EXIT_WORDS, RIGHT, counts_text, settings_text, table

    doc.h(2, "Energy regression checks (cpsdiff check)")
    doc.p("Each entry of a suite flown on a baseline (A) and a candidate (B): energy and flight time mean ± sd over "
          "the ok flights, the candidate's change in % of the baseline's with its confidence interval, Welch's p, "
          "Vargha-Delaney A12 (P(candidate > baseline)) and the noise floor (the baseline against itself, "
          "`--calibrate`) next to the verdict (docs/suites.md).")
    for r in checks:
        doc.h(3, f"{r.name} (suite `{r.suite}`): {counts_text(r)}")
        what = (f"Baseline `{r.baseline}`, candidate `{r.candidate}`" if r.candidate
                else f"Calibration: baseline `{r.baseline}` against itself")
        doc.p(f"{what}, in `{r.db}` ({r.status}, {r.flown} paired flights); {settings_text(r)}. "
              f"Exit {r.exit_code} ({EXIT_WORDS.get(r.exit_code, '?')}).")
        header, rows = table(r, md=True)
        doc.table(header, rows, right=RIGHT)
        why = [f"**{e.name}** ({e.verdict}): {e.reason}" for e in r.entries if e.verdict not in ("same", "calibrated")]
        if why:
            doc.ul(why)


def check_lines(checks: Sequence) -> str:
    """One line per check for stdout."""
    from harness.campaigns.check_outputs import counts_text

    return "\n".join(f"check {r.name} ({r.suite}): {counts_text(r)}, exit {r.exit_code}" for r in checks)
