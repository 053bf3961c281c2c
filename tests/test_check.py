"""`cpsdiff check` and `cpsdiff suite`: energy regression checks end to end, through the command line and real processes.

* the built-in against itself on the shipped suite: every entry `same`, change exactly 0, exit 0,
  JUnit (parsed: the elements and attributes GitHub's and GitLab's readers need) and Markdown (a row
  per entry), and `cpsdiff report` shows the check;
* a planted regression (the built-in PX4-like at its slowest cruise): `regression` on the entries with
  a leg, `same` on a hover, exit 1, the JUnit failure names the entry and the change;
* a candidate that crashes (tilting beyond the scenario's limit) or times out (a slow cruise against a fixed budget):
  `regression` on that entry whatever the energy; a baseline that fails: `baseline-failed`;
* `cpsdiff suite` from a campaign's confirmed findings and its minimised mission: a suite that
  check flies, whose baseline and candidate energies are the campaign's stored ones (built-ins);
* kill -9 in the middle of a check, then --resume: nothing lost, nothing flown twice;
* the verdicts, the noise floor and racing from stored flights (no flying);
* bad suite files, SPECs (ArduPilot parameter metadata too) and flags: one line naming the file and
  field, exit 2, nothing started or stored;
* real ArduCopter against itself, 3 entries x 3 repeats: no regression; real PX4 with a planted
  change of about 1 % of energy: detected with at most 5 repeats per side (--max-repeats racing).

SITL instances 100..119 (2 workers x 10); real ArduCopter takes instances up to 255. Each test prints
its wall time (pytest -s shows it).
"""
from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from harness.campaigns.check import Settings, Side, judge, noise_floor, plan, results_of
from harness.campaigns.store import Store
from harness.codec import input_to_dict
from harness.model import Evaluation, Input, Mission, MissionItem, RunResult, Status
from tests.support import ENABLE_HINT, real_autopilot, sigkill_when, sitl_processes

REPO = Path(__file__).resolve().parents[1]
CPSDIFF = [sys.executable, "-m", "harness.cli"]
BASE = "100"
INSTANCES = range(100, 120)
SHIPPED = REPO / "scenarios" / "suites" / "gate.yaml"
ARDUCOPTER, PX4 = real_autopilot("arducopter"), real_autopilot("px4")

SHORT = """name: short
seed: 0
home: {lat: 40.4222, lon: -86.9322, alt: 180.0}
budgets: {wall_time_s: 180}
fence: {lat_deg: [40.4218, 40.4230], lon_deg: [-86.9327, -86.9317], alt_m: [3, 20]}
missions:
  hop:
    - {command: TAKEOFF, alt: 5}
    - {command: LAND}
  dash:
    - {command: TAKEOFF, alt: 5}
    - {command: WAYPOINT, north: 40, alt: 5}
    - {command: LAND}
  turn:
    - {command: TAKEOFF, alt: 5}
    - {command: WAYPOINT, north: 20, east: 20, alt: 5}
    - {command: WAYPOINT, north: 0, east: 30, alt: 5}
    - {command: LAND}
  hover:
    - {command: TAKEOFF, alt: 10}
    - {command: LOITER_TIME, north: 0, alt: 10, time: 5}
    - {command: LAND}
"""
# tilting beyond 35 degrees is a crash here (the baseline's cruise tilts less), and the 120 m leg must be
# flown within 60 s of simulation
CRASH = """name: crash
home: {lat: 40.4222, lon: -86.9322, alt: 180.0}
budgets: {wall_time_s: 120, tilt_max_deg: 35}
fence: {lat_deg: [40.4215, 40.4245], lon_deg: [-86.9325, -86.9319], alt_m: [5, 20]}
missions:
  leg: [{command: TAKEOFF, alt: 10}, {command: WAYPOINT, north: 120, alt: 10}, {command: LAND}]
"""
TIMEOUT = """name: timeout
home: {lat: 40.4222, lon: -86.9322, alt: 180.0}
budgets: {wall_time_s: 120, sim_time_s: 60, impact_speed_mps: 10}
fence: {lat_deg: [40.4215, 40.4245], lon_deg: [-86.9325, -86.9319], alt_m: [5, 20]}
missions:
  leg: [{command: TAKEOFF, alt: 10}, {command: WAYPOINT, north: 120, alt: 10}, {command: LAND}]
  long: [{command: TAKEOFF, alt: 10}, {command: WAYPOINT, north: 200, alt: 10}, {command: LAND}]
"""
SLOW = "builtin:px4?MPC_XY_CRUISE=3"                       # the slowest cruise PX4 takes: more energy on a leg
AGGRESSIVE = "builtin:px4?MPC_XY_CRUISE=20&MPC_ACC_HOR=15&MPC_ACC_HOR_MAX=15&MPC_TILTMAX_AIR=70&MPC_JERK_AUTO=80"


def _cli(*args: str, timeout: float = 1800.0, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([*CPSDIFF, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _check(suite: Path, db: Path, *extra: str, workers: str = "2", timeout: float = 1800.0) -> subprocess.CompletedProcess:
    return _cli("check", "--suite", str(suite), "--db", str(db), "--workers", workers, "--instance-base", BASE,
                *extra, timeout=timeout)


def _timed(name: str, t0: float) -> None:
    print(f"\n[{name}: {time.monotonic() - t0:.1f} s]")


def _no_sitl() -> list[int]:
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        left = sitl_processes(instances=INSTANCES)
        if not left:
            return []
        time.sleep(0.2)
    return sitl_processes(instances=INSTANCES)


def _suite(tmp_path: Path, entries: str, scenarios: dict[str, str], name: str = "t") -> Path:
    for key, text in scenarios.items():
        (tmp_path / f"{key}.yaml").write_text(text)
    sc = ", ".join(f"{k}: {k}.yaml" for k in scenarios)
    path = tmp_path / "suite.yaml"
    path.write_text(f"name: {name}\nscenarios: {{{sc}}}\nentries:\n{entries}")
    return path


def _junit(path: Path) -> ET.Element:
    """The JUnit file parsed, with the structure test-report readers need checked."""
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites" and {"name", "tests", "failures", "errors", "skipped", "time"} <= set(root.attrib)
    (suite,) = root.findall("testsuite")
    assert {"name", "tests", "failures", "errors", "skipped", "time", "timestamp"} <= set(suite.attrib)
    props = {p.get("name"): p.get("value") for p in suite.find("properties").findall("property")}
    assert {"baseline", "candidate", "threshold_pct", "repeats", "max_repeats", "db", "check", "exit"} <= set(props)
    cases = suite.findall("testcase")
    assert int(suite.get("tests")) == len(cases) == int(root.get("tests"))
    for tc in cases:
        assert tc.get("classname", "").startswith("cpsdiff.check.") and tc.get("name") and float(tc.get("time")) >= 0
        assert tc.find("system-out") is not None and "baseline:" in tc.find("system-out").text
    assert int(suite.get("failures")) == sum(tc.find("failure") is not None for tc in cases)
    assert int(suite.get("errors")) == sum(tc.find("error") is not None for tc in cases)
    assert int(suite.get("skipped")) == sum(tc.find("skipped") is not None for tc in cases)
    return suite


def _md_rows(path: Path) -> dict[str, list[str]]:
    """The Markdown summary's table: {entry: its cells}."""
    lines = [ln for ln in path.read_text().splitlines() if ln.startswith("| ")]
    assert lines[0].startswith("| entry | verdict |") and set(lines[1].replace("|", "").split()) <= {"---", "---:"}
    return {cells[0]: cells for cells in ([c.strip() for c in ln.strip("|").split(" | ")] for ln in lines[2:])}


# -- the built-ins ---------------------------------------------------------------------------------------------
def test_builtin_against_itself_on_the_shipped_suite_is_same_exactly(tmp_path):
    t0 = time.monotonic()
    db, junit, md = tmp_path / "c.db", tmp_path / "c.xml", tmp_path / "c.md"
    r = _check(SHIPPED, db, "--baseline", "builtin:px4", "--candidate", "builtin:px4", "--repeats", "3",
               "--junit", str(junit), "--markdown", str(md), "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout)
    assert out["deterministic"] and out["repeats"] == 1 and "deterministic" in r.stderr
    names = [e["name"] for e in out["entries"]]
    assert len(names) >= 5 and out["counts"] == {"same": len(names)} and out["exit"] == 0
    for e in out["entries"]:
        assert e["verdict"] == "same" and e["change_pct"] == 0.0 and e["ci_pct"] == [0.0, 0.0], e
        assert e["baseline"]["energy_mah"]["mean"] == e["candidate"]["energy_mah"]["mean"] > 0
        assert e["flights"] == 1 and e["method"] == "exact" and e["a12"] == 0.5
    suite = _junit(junit)
    assert [tc.get("name") for tc in suite.findall("testcase")] == names and suite.get("failures") == "0"
    rows = _md_rows(md)
    assert list(rows) == names and all(c[1] == "same" and c[5] == "+0.00 %" for c in rows.values())
    rep = _cli("report", str(db), "--out", str(tmp_path / "rep"))
    assert rep.returncode == 0, rep.stderr[-2000:]
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "Energy regression checks" in text and all(f"| {n} | same |" in text for n in names)
    assert f"({len(names)} same)" in rep.stdout or f"{len(names)} same" in rep.stdout
    assert _no_sitl() == []
    _timed("built-in against itself, shipped suite", t0)


def test_planted_regression_is_found_on_the_entries_it_affects(tmp_path):
    t0 = time.monotonic()
    suite = _suite(tmp_path, "  - {name: dash, scenario: short, mission: dash}\n"
                             "  - {name: turn, scenario: short, mission: turn}\n"
                             "  - {name: hover, scenario: short, mission: hover}\n", {"short": SHORT})
    db, junit, md = tmp_path / "c.db", tmp_path / "c.xml", tmp_path / "c.md"
    r = _check(suite, db, "--baseline", "builtin:px4", "--candidate", SLOW, "--junit", str(junit), "--markdown", str(md))
    assert r.returncode == 1, r.stderr[-3000:]
    assert "verdicts: 2 regression, 1 same -> exit 1 (a regression)" in r.stdout, r.stdout
    cases = {tc.get("name"): tc for tc in _junit(junit).findall("testcase")}
    for name in ("dash", "turn"):
        fail = cases[name].find("failure")
        assert fail is not None and fail.get("type") == "regression"
        msg = fail.get("message")
        assert msg.startswith(f"{name}: regression: energy +") and "lies above +0.5 %" in msg and "change +" in msg
    assert cases["hover"].find("failure") is None
    rows = _md_rows(md)
    assert rows["dash"][1] == rows["turn"][1] == "**regression**" and rows["hover"][1] == "same"
    assert float(rows["dash"][5].split()[0]) > 0.5 and rows["hover"][5] == "+0.00 %"
    assert md.read_text().startswith("## cpsdiff check `t`: 2 regression, 1 same")
    _timed("planted regression", t0)


def test_a_candidate_that_crashes_or_times_out_is_a_regression(tmp_path):
    t0 = time.monotonic()
    suite = _suite(tmp_path, "  - {name: crash, scenario: crash}\n"
                             "  - {name: timeout, scenario: timeout, mission: leg}\n"
                             "  - {name: too-long, scenario: timeout, mission: long}\n",
                   {"crash": CRASH, "timeout": TIMEOUT})
    hard = _check(suite, tmp_path / "a.db", "--baseline", "builtin:px4", "--candidate", AGGRESSIVE, "--json")
    slow = _check(suite, tmp_path / "b.db", "--baseline", "builtin:px4", "--candidate", SLOW, "--json")
    assert hard.returncode == 1 and slow.returncode == 1, (hard.stderr[-2000:], slow.stderr[-2000:])
    h = {e["name"]: e for e in json.loads(hard.stdout)["entries"]}
    s = {e["name"]: e for e in json.loads(slow.stdout)["entries"]}
    assert h["crash"]["verdict"] == "regression" and h["crash"]["candidate"]["statuses"] == ["crashed"]
    assert "the candidate failed in 1 of 1 flights (crashed 1)" in h["crash"]["reason"]
    assert "tilt" in h["crash"]["candidate"]["failures"][0]
    assert s["timeout"]["verdict"] == "regression" and s["timeout"]["candidate"]["statuses"] == ["timeout"]
    assert s["timeout"]["baseline"]["statuses"] == ["ok"]
    # the 200 m leg does not fit the budget at the baseline's cruise either: nothing to compare, nothing worse
    assert s["too-long"]["verdict"] == h["too-long"]["verdict"] == "baseline-failed"
    assert h["too-long"]["baseline"]["statuses"] == ["timeout"] and h["too-long"]["candidate"]["statuses"] == ["ok"]
    _timed("crash and timeout", t0)


def test_suite_from_a_campaign_is_flown_with_the_campaigns_energies(tmp_path):
    t0 = time.monotonic()
    db = tmp_path / "camp.db"
    r = _cli("search", "--scenario", "scenarios/paper.yaml", "--algorithm", "random", "--iterations", "4", "--seed", "3",
             "--db", str(db), "--workers", "2", "--instance-base", BASE, "--instances-per-worker", "10",
             "--confirm-top", "2", "--confirm-repeats", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    with Store(db) as st:
        (camp,) = st.campaigns()
        best = st.best(camp.id, 1)[0]
    m = _cli("minimize", str(db), "--evaluation", f"{camp.id}:{best.idx}", "--instance-base", BASE, "--json")
    assert m.returncode == 0, m.stderr[-2000:]
    out = tmp_path / "from" / "found.yaml"
    s = _cli("suite", str(db), "--top", "2", "--minimized", "--out", str(out))
    assert s.returncode == 0, s.stderr[-2000:]
    assert "suite camp: 3 entries (2 findings, 1 minimised missions)" in s.stdout, s.stdout
    c = _check(out, tmp_path / "check.db", "--baseline", "builtin:arducopter", "--candidate", "builtin:px4", "--json")
    assert c.returncode in (0, 1), c.stderr[-2000:]
    entries = {e["name"]: e for e in json.loads(c.stdout)["entries"]}
    assert len(entries) == 3 and f"{camp.name}-{best.idx}-min" in entries
    mini = json.loads(m.stdout)
    with Store(db) as st:
        for name, e in entries.items():
            if name.endswith("-min"):
                stored = st.evaluation(mini["campaign_id"], 0)
            else:
                stored = st.evaluation(camp.id, int(name.rsplit("-", 1)[1]))
            assert e["baseline"]["energies_mah"] == [stored.evaluation.a.consumed_mah], name
            assert e["candidate"]["energies_mah"] == [stored.evaluation.b.consumed_mah], name
    _timed("suite from a campaign", t0)


def test_a_check_killed_mid_flight_resumes_without_losing_or_repeating_a_flight(tmp_path):
    t0 = time.monotonic()
    entries = "".join(f"  - {{name: e{i}, scenario: short, mission: {m}}}\n"
                      for i, m in enumerate(("dash", "turn", "hover", "dash", "turn", "hover")))
    # the same mission under two names flies twice: the entries are what is stored, not the missions
    suite = _suite(tmp_path, entries, {"short": SHORT})
    db = tmp_path / "kill.db"
    args = [*CPSDIFF, "check", "--suite", str(suite), "--db", str(db), "--workers", "1", "--instance-base", BASE,
            "--baseline", "builtin:px4", "--candidate", SLOW]

    def two_stored() -> bool:                      # two stored, the third in the air
        if not db.exists():
            return False
        try:
            con = sqlite3.connect(db)
            stored = con.execute("SELECT entry, role, repeat, created FROM check_flights").fetchall()
            con.close()
        except sqlite3.Error:
            return False
        return len(stored) >= 2

    sigkill_when(args, REPO, tmp_path / "first.log", two_stored, timeout=120)
    assert _no_sitl() == [], "autopilot processes outlived the killed check"
    con = sqlite3.connect(db)
    before = con.execute("SELECT id, entry, role, repeat, created FROM check_flights ORDER BY id").fetchall()
    con.close()
    assert 2 <= len(before) < 6
    r = subprocess.run(args + ["--resume", "--json"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["flown"] == 6 - len(before) and out["check"] == "t-1"
    con = sqlite3.connect(db)
    after = con.execute("SELECT id, entry, role, repeat, created FROM check_flights ORDER BY id").fetchall()
    checks = con.execute("SELECT COUNT(*), MAX(status) FROM checks").fetchone()
    con.close()
    assert after[:len(before)] == before                    # nothing lost or rewritten
    assert sorted((e, ro, rp) for _i, e, ro, rp, _c in after) == [(i, "check", 0) for i in range(6)]
    assert checks == (1, "done")
    assert [e["verdict"] for e in out["entries"]] == ["regression", "regression", "same"] * 2
    again = subprocess.run(args + ["--resume", "--json"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert json.loads(again.stdout)["flown"] == 0
    _timed("kill -9 and resume", t0)


# -- the decisions, from stored flights -------------------------------------------------------------------
def _run(mah: float | None, status: Status = Status.OK) -> RunResult:
    return RunResult(status=status, consumed_mah=mah or 0.0, flight_time_s=30.0, reason="" if status is Status.OK
                     else "why")


def test_verdicts_from_sides():
    same = judge(Side.of([_run(100.0), _run(100.1), _run(99.9)]), Side.of([_run(100.05), _run(100.0), _run(99.95)]),
                 0.5, exact=False)
    assert same[0] == "same" and same[2].method == "Fieller"
    up = judge(Side.of([_run(100.0), _run(100.1), _run(99.9)]), Side.of([_run(102.0), _run(102.1), _run(101.9)]),
               0.5, exact=False)
    assert up[0] == "regression" and up[2].lo > 0.5
    down = judge(Side.of([_run(100.0)]), Side.of([_run(97.0)]), 0.5, exact=True)
    assert down[0] == "improvement" and down[2].lo == down[2].hi == pytest.approx(-3.0)
    wide = judge(Side.of([_run(100.0), _run(101.0)]), Side.of([_run(100.6), _run(101.4)]), 0.5, exact=False)
    assert wide[0] == "inconclusive" and "crosses" in wide[1]
    one = judge(Side.of([_run(100.0)]), Side.of([_run(103.0)]), 0.5, exact=False)
    assert one[0] == "inconclusive" and "too few flights" in one[1]
    crash = judge(Side.of([_run(100.0), _run(100.0)]), Side.of([_run(90.0), _run(None, Status.CRASHED)]), 0.5, False)
    assert crash[0] == "regression" and "crashed 1" in crash[1]
    both = judge(Side.of([_run(None, Status.TIMEOUT)]), Side.of([_run(None, Status.TIMEOUT)]), 0.5, True)
    assert both[0] == "baseline-failed"
    err = judge(Side.of([_run(100.0)]), Side.of([_run(None, Status.ERROR)]), 0.5, True)
    assert err[0] == "error" and err[2] is None
    fewer = judge(Side.of([_run(None, Status.CRASHED), _run(100.0), _run(100.0)]),
                  Side.of([_run(100.0), _run(100.0), _run(100.0)]), 0.5, exact=False)
    assert fewer[0] == "same" and "the baseline failed in 1 of 3" in fewer[1]
    floor, ch = noise_floor(Side.of([_run(100.0), _run(100.2)]), Side.of([_run(100.1), _run(100.3)]), exact=False)
    assert floor == pytest.approx(max(abs(ch.lo), abs(ch.hi))) and floor > 0
    assert noise_floor(Side.of([_run(50.0)]), Side.of([_run(50.0)]), exact=True)[0] == 0.0


def _fake_check(tmp_path: Path, energies: dict[tuple[int, str], list[tuple[float, float]]], *, candidate: str = "b",
                name: str = "x-1", db: Path | None = None):
    """A check stored with made-up flights: {(entry, role): [(A mAh, B mAh), ...]}."""
    item = MissionItem(22, 40.4222, -86.9322, 5.0)
    inp = Input(Mission((item, MissionItem(21, 40.4222, -86.9322, 0.0)), "m"))
    entries = [{"name": f"e{i}", "input": input_to_dict(inp), "scenario": "name: s\n"} for i in range(2)]
    st = Store(db or tmp_path / "fake.db")
    rec = st.create_check(name, "x", "/x.yaml", "a", candidate, entries, {})
    for (i, role), pairs in energies.items():
        for r, (a, b) in enumerate(pairs):
            st.add_check_flight(rec.id, i, role, r, Evaluation(inp, _run(a), _run(b)))
    return st, rec


def test_noise_floor_is_stored_and_flagged_and_racing_adds_only_where_inconclusive(tmp_path):
    st, rec = _fake_check(tmp_path, {(0, "check"): [(100.0, 100.2), (100.4, 100.9), (99.9, 100.6)],
                                     (1, "check"): [(200.0, 210.0), (200.2, 210.1), (200.1, 209.9)],
                                     (0, "null"): [(100.0, 100.4), (100.3, 99.8), (100.1, 100.6)]})
    s = Settings(threshold=0.5, repeats=3, max_repeats=5, calibrate=True)
    res = results_of(st, rec, s)
    assert [e.verdict for e in res] == ["inconclusive", "regression"]
    assert res[0].floor is not None and res[0].floor > 0.5 and res[0].below_floor and res[0].floor_flights == 3
    assert res[1].floor is None
    todo, lines = plan(st, rec, s, workers=2)        # entry 1's null flights first (calibrate), no racing yet
    assert {(t.entry, t.role) for t in todo} == {(1, "null")} and len(todo) == 3 and not lines
    todo, lines = plan(st, rec, Settings(threshold=0.5, repeats=3, max_repeats=5), workers=2)
    assert [(t.entry, t.role, t.repeat) for t in todo] == [(0, "check", 3), (0, "check", 4)]   # 2 workers, 1 entry
    assert "racing e0: inconclusive after 3 flights" in lines[0]
    todo, _ = plan(st, rec, Settings(threshold=0.5, repeats=3, max_repeats=4), workers=2)
    assert [(t.entry, t.repeat) for t in todo] == [(0, 3)]                                     # up to max_repeats
    # a later check of the same baseline and entries on the same store shows that calibration's floor
    st2, rec2 = _fake_check(tmp_path, {(0, "check"): [(100.0, 100.1)]}, name="x-2", db=st.path)
    later = results_of(st2, rec2, Settings(threshold=0.5, repeats=1, max_repeats=1))
    assert later[0].floor == res[0].floor and later[0].floor_source == "x-1"
    st.close()
    st2.close()


# -- bad input ------------------------------------------------------------------------------------------
BAD_SUITES = [
    ("entries: []\n", "entries: a suite needs at least one entry"),
    ("entries: [{name: a, scenario: s}]\n", "entries[0].scenario: 's' is not one of the suite's scenarios"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s}]\n", "entries[0].mission: required: scenario s has 4"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: nope}]\n",
     "entries[0].mission: scenario s"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: hop}, {name: a, scenario: s, mission: hop}]\n",
     "entries[1].name: 'a' is the name of an earlier entry"),
    ("scenarios: {s: nothere.yaml}\nentries: [{name: a, scenario: s}]\n", "scenarios.s:"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: hop, wind: [0, 99]}]\n",
     "entries[0].wind: wind speed"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: hop, mission_file: x.plan}]\n",
     "entries[0].mission_file: give one of mission, mission_file and input"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission_file: none.plan}]\n", "none.plan"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, input: {mission: {items: [{command: 22, "
     "lat_deg: 95}]}}}]\n", "entries[0].input.mission.items[0].lat_deg:"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: hop, speed: 3}]\n",
     "entries[0].speed: unknown key"),
    ("scenarios: {s: short.yaml}\nentries: [{name: 'a b', scenario: s, mission: hop}]\n", "entries[0].name:"),
    ("threshold: 200\nscenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: hop}]\n", "threshold:"),
    ("name: ../up\nscenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: hop}]\n", "name:"),
    ("scenarios: {s: short.yaml}\nentries: [{name: a, scenario: s, mission: dash}]\nentries: []\n", "duplicate key"),
]


def test_a_bad_suite_is_one_line_and_nothing_starts(tmp_path):
    """Every case read by load_suite; the first three through the command line too (exit 2, nothing stored)."""
    from harness.campaigns.suite import load_suite
    from harness.errors import InputError

    (tmp_path / "short.yaml").write_text(SHORT)
    for n, (text, expect) in enumerate(BAD_SUITES):
        suite = tmp_path / f"bad{n}.yaml"
        suite.write_text(text)
        with pytest.raises(InputError) as exc:
            load_suite(suite)
        line = str(exc.value)
        assert len(line.splitlines()) == 1 and line.startswith(f"{suite}:") and expect in line, (n, line)
        if n < 3:
            db = tmp_path / "c.db"
            r = _check(suite, db, "--baseline", "builtin:px4", "--candidate", "builtin:px4", timeout=60)
            assert r.returncode == 2 and r.stderr.strip() == f"cpsdiff check: error: {line}", (r.stdout, r.stderr)
            assert not db.exists() and not Path(f"{db}.runs").exists()


def test_bad_specs_and_flags_are_one_line_and_nothing_starts(tmp_path):
    (tmp_path / "short.yaml").write_text(SHORT)
    suite = _suite(tmp_path, "  - {name: hop, scenario: short, mission: hop}\n", {"short": SHORT})
    pdef = tmp_path / "apm.pdef.json"
    pdef.write_text(json.dumps({"json": {"version": 0}, "WPNAV_": {"WPNAV_SPEED": {"Range": {"low": "20",
                                                                                           "high": "2000"}}}}))
    ac = ARDUCOPTER or "/no/arducopter"
    cases = [
        (("--baseline", "builtin:px4", "--candidate", "builtin:px4?NO_SUCH=1"), "--candidate: "),
        (("--baseline", "builtin:nope", "--candidate", "builtin:px4"), "--baseline: unknown built-in"),
        (("--baseline", "builtin:px4", "--candidate", "builtin:px4?MPC_XY_CRUISE=99"), "MPC_XY_CRUISE=99 is outside"),
        (("--baseline", "builtin:px4"), "--candidate: required"),
        (("--baseline", "builtin:px4", "--candidate", "builtin:px4", "--repeats", "0"), "--repeats: must be at least 1"),
        (("--baseline", "builtin:px4", "--candidate", "builtin:px4", "--repeats", "3", "--max-repeats", "2"),
         "--max-repeats: must be at least --repeats (3), got 2"),
        (("--baseline", "builtin:px4", "--candidate", "builtin:px4", "--threshold", "-1"), "--threshold:"),
        (("--baseline", "builtin:px4", "--candidate", "builtin:px4", "--junit", str(tmp_path)), "--junit"),
        (("--baseline", "px4:/no/such/px4", "--candidate", "builtin:px4"), "--baseline: /no/such/px4"),
    ]
    if ARDUCOPTER:
        cases += [(("--baseline", f"arducopter:{ac}", "--candidate", f"arducopter:{ac}?WPNAV_SPEED=5000&pdef={pdef}"),
                   "--candidate: parameter WPNAV_SPEED=5000 is outside its range 20..2000"),
                  (("--baseline", f"arducopter:{ac}", "--candidate", f"arducopter:{ac}?WP_SPD=5&pdef={pdef}"),
                   "--candidate: parameter WP_SPD: this ArduCopter build has no such parameter"),
                  (("--baseline", f"arducopter:{ac}", "--candidate", f"arducopter:{ac}", "--repeats", "1"),
                   "--repeats: a real autopilot is flown at least twice per side")]
    if PX4:
        cases += [(("--baseline", f"px4:{PX4}", "--candidate", f"px4:{PX4}?MPC_NO_SUCH=2"),
                   "--candidate: parameter MPC_NO_SUCH: this PX4 build has no such parameter")]
    for extra, expect in cases:
        db = tmp_path / "c.db"
        r = _check(suite, db, *extra, timeout=60)
        assert r.returncode == 2, (extra, r.stdout, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and expect in r.stderr, (extra, r.stderr)
        assert not db.exists(), extra
    assert sitl_processes(instances=INSTANCES) == []


# -- the real autopilots ------------------------------------------------------------------------------------
@pytest.mark.skipif(not ARDUCOPTER, reason=ENABLE_HINT)
def test_real_arducopter_against_itself_has_no_regression(tmp_path):
    t0 = time.monotonic()
    suite = _suite(tmp_path, "  - {name: hop, scenario: short, mission: hop}\n"
                             "  - {name: dash, scenario: short, mission: dash}\n"
                             "  - {name: turn, scenario: short, mission: turn}\n", {"short": SHORT})
    spec = f"arducopter:{ARDUCOPTER}"
    junit = tmp_path / "ac.xml"
    r = _check(suite, tmp_path / "ac.db", "--baseline", spec, "--candidate", spec, "--repeats", "3", "--json",
               "--junit", str(junit))
    assert r.returncode in (0, 4), r.stderr[-3000:]                  # same, or honestly inconclusive
    out = json.loads(r.stdout)
    print("\n" + "\n".join(f"{e['name']}: {e['verdict']} {e['change_pct']:+.3f} % {e['ci_pct']}" for e in out["entries"]))
    assert out["repeats"] == 3 and all(e["flights"] == 3 for e in out["entries"])
    assert not {e["verdict"] for e in out["entries"]} & {"regression", "improvement", "error"}, out["entries"]
    assert _junit(junit).get("failures") == "0"
    _timed("real ArduCopter against itself, 3 entries x 3", t0)


@pytest.mark.skipif(not PX4, reason=ENABLE_HINT)
def test_real_px4_planted_one_percent_is_detected_within_five_repeats(tmp_path):
    """MPC_LAND_SPEED 0.7 -> 0.67 m/s (a slower descent) costs about 1.1 to 1.4 % on smoke.

    Smoke alone: on the 40 m dash the same change is +0.8 to +1.4 %, and on a machine at a load of 20
    its 95 % interval after 5 flights a side (-0.7 .. +2.3 %) still crossed the threshold: a test of
    the noise of the machine, not of the check (docs/suites.md gives the dash's figures)."""
    t0 = time.monotonic()
    suite = _suite(tmp_path, "  - {name: smoke, scenario: smoke}\n",
                   {"smoke": (REPO / "scenarios" / "smoke.yaml").read_text()})
    r = _check(suite, tmp_path / "px.db", "--baseline", f"px4:{PX4}", "--candidate", f"px4:{PX4}?MPC_LAND_SPEED=0.67",
               "--repeats", "2", "--max-repeats", "5", "--json")
    out = json.loads(r.stdout) if r.stdout else {}
    print("\n" + "\n".join(f"{e['name']}: {e['verdict']} after {e['flights']}: {e['change_pct']:+.3f} % {e['ci_pct']}"
                           for e in out.get("entries", [])))
    assert r.returncode == 1, r.stderr[-3000:]
    for e in out["entries"]:
        assert e["verdict"] == "regression" and e["flights"] <= 5, e
        assert 0.5 < e["change_pct"] < 4.0
    _timed("real PX4 planted change", t0)


def test_docs_name_every_suite_field():
    """docs/suites.md documents each field of a suite: the dotted ones, and each input field by its name."""
    import re

    from harness.campaigns.suite import SuiteYaml
    from harness.config import field_paths

    doc = (REPO / "docs" / "suites.md").read_text()
    documented = set(re.findall(r"`([A-Za-z_<>.\[\]0-9]+)`", doc))
    missing = [p for p in field_paths(SuiteYaml)
               if (p if ".input." not in p else p.rsplit(".", 1)[-1].removesuffix("[]")) not in documented]
    assert not missing, f"docs/suites.md does not document: {missing}"
