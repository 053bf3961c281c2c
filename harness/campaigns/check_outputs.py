"""What `cpsdiff check` writes for people and CI: the table on stdout, JUnit XML and a Markdown summary.

One source, harness/campaigns/check.py's CheckResult, three shapes:

* `format_text`: the table on stdout (one row per entry, the reasons below it, the verdicts and the exit);
* `junit_xml`: one <testcase> per entry (classname `cpsdiff.check.<suite>`): a regression is a
  <failure type="regression"> whose message names the entry, the change, its interval, p and A12;
  an error an <error>; an inconclusive entry <skipped> (no verdict, exit 4); same, improvement and
  baseline-failed pass. Each case's <system-out> holds both sides' figures; the suite's
  <properties> the SPECs and settings. Read by GitHub's test-report actions and GitLab's
  `artifacts:reports:junit`;
* `markdown`: a heading with the verdicts, a line of settings and a table with one row per entry
  (for a CI step summary or a pull-request comment); `table` gives the rows to `cpsdiff report` too.
"""
from __future__ import annotations

import socket
import xml.etree.ElementTree as ET
from datetime import datetime, timezone
from typing import Any, Sequence

EXIT_WORDS = {0: "no regression", 1: "a regression", 3: "a run ended error", 4: "inconclusive"}
_ORDER = ("regression", "error", "inconclusive", "baseline-failed", "improvement", "same", "calibrated")


def _num(x: float | None, fmt: str = ".2f", sign: bool = False) -> str:
    if x is None:
        return "-"
    return f"{x:+{fmt}}" if sign else f"{x:{fmt}}"


def _side(s, key: str, pm: str, digits: int = 1) -> str:
    """`mean +- sd` of a side's ok flights (mean alone for one), `-` for none."""
    if s is None:
        return "-"
    xs = s.energies if key == "energy" else s.flight_times
    if not xs:
        return "-"
    j = s.to_json()["energy_mah" if key == "energy" else "flight_time_s"]
    text = f"{j['mean']:.{digits}f}"
    if j["sd"] is not None:
        text += f" {pm} {j['sd']:.{digits}f}"
    return text


def _interval(e) -> str:
    c = e.change
    if c is None or not c.has_interval:
        return "-"
    if c.method == "exact":
        return "exact"
    return f"{c.lo:+.2f} .. {c.hi:+.2f}"


def _p(e) -> str:
    c = e.change
    if c is None or c.p is None:
        return "-"
    return f"{c.p:.2g}" if c.p >= 1e-4 else "<1e-4"


def _floor(e, md: bool) -> str:
    if e.floor is None:
        return "-"
    text = f"{e.floor:.2f} %"
    if e.below_floor:
        text += " (above the threshold)" if md else " !"
    return text


def _flights(e) -> str:
    ok_b = len(e.baseline.energies)
    ok_c = len(e.candidate.energies) if e.candidate is not None else 0
    n = e.pairs
    return str(n) if ok_b == n and ok_c == n else f"{n} ({ok_b}/{ok_c} ok)"


HEADER = ["entry", "verdict", "flights", "baseline mAh", "candidate mAh", "change", "95 % interval", "p", "A12",
          "baseline s", "candidate s", "noise floor"]
RIGHT = (2, 3, 4, 5, 6, 7, 8, 9, 10, 11)


def table(r, md: bool = True) -> tuple[list[str], list[list[str]]]:
    """The header and one row per entry: verdict, flights, both sides' energy and flight time, change, interval,
    p, A12, noise floor (Markdown: the verdicts that matter in bold)."""
    pm = "±" if md else "+-"
    header = list(HEADER)
    header[6] = f"{int(round(r.settings.level * 100))} % interval"
    if not r.candidate:
        header[4], header[10] = "baseline again mAh", "baseline again s"
    rows = []
    for e in r.entries:
        v = e.verdict
        if md and v in ("regression", "error", "inconclusive"):
            v = f"**{v}**"
        c = e.change
        rows.append([e.name, v, _flights(e), _side(e.baseline, "energy", pm), _side(e.candidate, "energy", pm),
                     "-" if c is None else f"{c.pct:+.2f} %", _interval(e), _p(e), "-" if c is None else f"{c.a12:.2f}",
                     _side(e.baseline, "time", pm), _side(e.candidate, "time", pm), _floor(e, md)])
    return header, rows


def counts_text(r) -> str:
    """The verdicts counted, worst first: `1 regression, 4 same`."""
    c = r.counts()
    return ", ".join(f"{c[k]} {k}" for k in _ORDER if c.get(k)) or "no entry"


def settings_text(r) -> str:
    """The settings line: threshold, interval, flights per side (the deterministic built-ins: once, exact)."""
    s = r.settings
    if s.deterministic:
        flights = ("the built-in autopilots are deterministic: each entry flown once per side, its change exact "
                   "(no interval, no p)")
    else:
        flights = f"{s.repeats} flights per side" + (f", up to {s.max_repeats} where inconclusive"
                                                     if s.max_repeats > s.repeats else "")
    return (f"threshold ±{s.threshold:g} %; {int(round(s.level * 100))} % intervals of the change (Fieller's, Welch df), "
            f"Welch's p, Vargha-Delaney A12; {flights}")


def _aligned(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(str(x[i])) for x in [header, *rows]) for i in range(len(header))]
    out = []
    for row in [header, *rows]:
        out.append("  " + "  ".join(str(v).ljust(w) if i < 2 else str(v).rjust(w)
                                    for i, (v, w) in enumerate(zip(row, widths))).rstrip())
    return out


def format_text(r, junit: str | None = None, markdown: str | None = None) -> str:
    """The check as a table for stdout, with each entry's reason, the verdicts, the exit status and where it is."""
    what = f"baseline {r.baseline} against candidate {r.candidate}" if r.candidate else \
        f"calibration: baseline {r.baseline} against itself"
    lines = [f"check {r.name} (suite {r.suite}, {len(r.entries)} entries): {what}",
             settings_text(r).replace("±", "+-")]
    header, rows = table(r, md=False)
    lines += _aligned(header, rows)
    for e in r.entries:
        if e.verdict not in ("same", "calibrated"):
            lines.append(f"  {e.name}: {e.verdict}: {e.reason}")
    below = [e for e in r.entries if e.below_floor]
    if below:
        lines.append(f"  the threshold {r.settings.threshold:g} % is below the noise floor of "
                     f"{', '.join(f'{e.name} ({e.floor:.2f} %)' for e in below)}: their verdicts can be noise "
                     "(raise --threshold, or fly more --repeats)")
    if r.candidate:
        lines.append(f"verdicts: {counts_text(r)} -> exit {r.exit_code} ({EXIT_WORDS.get(r.exit_code, '?')})")
    else:
        lines.append(f"noise floors stored -> exit {r.exit_code}")
    outs = "".join(f", {k} {v}" for k, v in (("junit", junit), ("markdown", markdown)) if v)
    lines.append(f"stored in {r.db} (check {r.name}){outs}; {r.flown} paired flights flown now, {r.wall_s:.1f} s")
    return "\n".join(lines)


def _message(r, e) -> str:
    """`ENTRY: VERDICT: why` (the change and its interval when the verdict rests on energy), with p and A12."""
    c = e.change
    figures = "" if c is None else f" (change {c.pct:+.2f} %, p {_p(e)}, A12 {c.a12:.2f})"
    return f"{e.name}: {e.verdict}: {e.reason}{figures}"


def _system_out(r, e) -> str:
    def side(label: str, s) -> str:
        if s is None:
            return f"{label}: -"
        j = s.to_json()
        en, ft = j["energy_mah"], j["flight_time_s"]
        return (f"{label}: {j['ok']} of {j['flights']} flights ok; energy {_num(en['mean'])} mAh sd {_num(en['sd'])}; "
                f"flight time {_num(ft['mean'])} s sd {_num(ft['sd'])}; statuses {', '.join(j['statuses'])}")
    lines = [side("baseline", e.baseline), side("candidate", e.candidate), f"verdict: {e.verdict}: {e.reason}"]
    if e.floor is not None:
        lines.append(f"noise floor {e.floor:.3f} % ({e.floor_flights} baseline-against-itself flights)"
                     + (f"; the threshold {r.settings.threshold:g} % is below it" if e.below_floor else ""))
    return "\n".join(lines)


def junit_xml(r) -> str:
    """The check as JUnit XML (module doc)."""
    counts = r.counts()
    fails, errors, skipped = counts.get("regression", 0), counts.get("error", 0), counts.get("inconclusive", 0)
    attrs = {"tests": str(len(r.entries)), "failures": str(fails), "errors": str(errors), "skipped": str(skipped),
             "time": f"{sum(e.wall_s for e in r.entries):.3f}"}
    root = ET.Element("testsuites", {"name": "cpsdiff check", **attrs})
    ts = ET.SubElement(root, "testsuite", {"name": r.suite, **attrs,
                                           "timestamp": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                                           "hostname": socket.gethostname()})
    props = ET.SubElement(ts, "properties")
    s = r.settings
    for k, v in (("baseline", r.baseline), ("candidate", r.candidate), ("threshold_pct", f"{s.threshold:g}"),
                 ("level", f"{s.level:g}"), ("repeats", str(s.repeats)), ("max_repeats", str(s.max_repeats)),
                 ("deterministic", str(s.deterministic).lower()), ("db", r.db), ("check", r.name),
                 ("exit", str(r.exit_code))):
        ET.SubElement(props, "property", {"name": k, "value": v})
    for e in r.entries:
        tc = ET.SubElement(ts, "testcase", {"classname": f"cpsdiff.check.{r.suite}", "name": e.name,
                                            "time": f"{e.wall_s:.3f}"})
        msg = _message(r, e)
        if e.verdict == "regression":
            ET.SubElement(tc, "failure", {"type": "regression", "message": msg}).text = msg
        elif e.verdict == "error":
            ET.SubElement(tc, "error", {"type": "error", "message": msg}).text = msg
        elif e.verdict == "inconclusive":
            ET.SubElement(tc, "skipped", {"message": msg})
        ET.SubElement(tc, "system-out").text = _system_out(r, e)
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown(r) -> str:
    """The check as a Markdown summary: heading, settings, one row per entry, the reasons."""
    head = f"## cpsdiff check `{r.suite}`: {counts_text(r)}" if r.candidate else \
        f"## cpsdiff check `{r.suite}`: noise floors of the baseline"
    what = (f"Baseline `{r.baseline}`, candidate `{r.candidate}`" if r.candidate
            else f"Baseline `{r.baseline}` against itself")
    lines = [head, "", f"{what}; {settings_text(r)}. Exit {r.exit_code} ({EXIT_WORDS.get(r.exit_code, '?')}).", ""]
    header, rows = table(r, md=True)
    lines.append("| " + " | ".join(header) + " |")
    lines.append("| " + " | ".join("---:" if i in RIGHT else "---" for i in range(len(header))) + " |")
    lines += ["| " + " | ".join(_md_cell(v) for v in row) + " |" for row in rows]
    why = [f"* **{e.name}** ({e.verdict}): {_md_cell(e.reason)}" for e in r.entries
           if e.verdict not in ("same", "calibrated")]
    if why:
        lines += ["", *why]
    lines += ["", f"Stored in `{r.db}` (check `{r.name}`)."]
    return "\n".join(lines) + "\n"


def summary_json(r) -> dict[str, Any]:
    """The counts and exit of a check (for callers that need no more)."""
    return {"check": r.name, "counts": r.counts(), "exit": r.exit_code}
