"""`cpsdiff report` from stores built by real campaigns, the search's confirmation hook, and bad input.

Two tiny campaigns on scenarios/paper.yaml go through `cpsdiff search` processes (built-in
ArduCopter-like and PX4-like SITL processes, JSBSim): random with the end-of-campaign confirmation
(the scenario copy sets search.confirm to top_k 1 x repeats 2 to keep it short), ar with
--no-confirm. The report must write every figure, report.md (+ html) with its tables, and the
best mission as .waypoints / .plan that load back. The summary's numbers are checked exactly on a
synthetic store (no flights).
"""
from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from harness.analysis import report
from harness.cli import main
from harness.codec import input_to_dict
from harness.station.missionfile import load_mission
from harness.model import Command, Evaluation, Input, Mission, MissionItem, RunResult, Status
from harness.campaigns.store import Store

REPO = Path(__file__).resolve().parents[1]
CPSDIFF = [sys.executable, "-m", "harness.cli"]
BASE = 420          # SITL instance numbers of these tests (2 workers: 420..499)
JITTER = 2e-4       # see tests/test_confirm_minimize.py


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    text = (REPO / "scenarios" / "paper.yaml").read_text()
    short = text.replace("confirm: {top_k: 3, repeats: 3}", "confirm: {top_k: 1, repeats: 2}")
    assert short != text
    scenario = d / "paper-short-confirm.yaml"
    scenario.write_text(short)

    def search(alg: str, *extra: str) -> dict:
        p = subprocess.run(CPSDIFF + ["search", "--scenario", str(scenario), "--algorithm", alg, "--iterations", "2",
                                      "--seed", "1", "--db", str(d / f"{alg}.db"), "--workers", "2",
                                      "--instance-base", str(BASE), "--json", *extra],
                           cwd=d, capture_output=True, timeout=300)
        assert p.returncode == 0, p.stderr.decode()[-3000:]
        return json.loads(p.stdout)

    return d, search("random"), search("ar", "--param", "k=5", "--no-confirm")


def test_search_confirms_its_best_inputs_at_the_end(stores):
    d, rnd, ar = stores
    assert "confirmation" not in ar
    (f,) = rnd["confirmation"]                      # top_k 1
    assert f["repeats"] == 2 and f["failed"] == 0 and f["original_diff"] == rnd["best_diff"]
    # deterministic built-ins: the same Diff again (up to JITTER, see tests/test_confirm_minimize.py)
    assert f["std"] <= JITTER and all(abs(d - f["original_diff"]) <= JITTER for d in f["diffs"])
    with Store(d / "random.db") as st:
        c = st.campaign(rnd["campaign"])
        rows = st.confirmations(c.id)
        assert [(r.idx, r.repeat) for r in rows] == [(rnd["best_idx"], 0), (rnd["best_idx"], 1)]
        for r in rows:
            assert input_to_dict(r.evaluation.input) == rnd["best_input"]
            assert (st.log_dir(r, "a") / "trace.npz").exists()
            assert st.log_dir(r, "a") == st.confirm_dir(c.id, r.idx, r.repeat).resolve() / "a"
    with Store(d / "ar.db") as st:
        assert st.confirmations(st.campaign(ar["campaign"]).id) == []


def test_report_writes_every_figure_the_tables_and_the_best_mission(stores, capsys):
    d, rnd, ar = stores
    out = d / "out"
    assert main(["report", str(d / "random.db"), str(d / "ar.db"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "random" in printed and "ar" in printed and "final best Diff" in printed
    for name in report.FIGURES:
        w, h = png_size(out / name)
        assert w >= 800 and h >= 400 and (out / name).stat().st_size > 10_000, name
    md = (out / "report.md").read_text()
    for needle in ("## Summary", "| random |", "| ar |", "## Confirmation", "## Status counts", "A (mAh)",
                   "B (mAh)", "## Best inputs and their per-item consumption", "fig13_trajectories.png",
                   "fig4_5_pwm_battery.png", "best.waypoints"):
        assert needle in md, needle
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(report.FIGURES) and "<table>" in html
    # the finding is the best *confirmed* input: random's (ar ran with --no-confirm); its mission is exported
    best = rnd["best_input"]["mission"]
    for ext in (".waypoints", ".plan"):
        mission, home = load_mission(out / f"best{ext}")
        assert [it.command for it in mission.items] == [it["command"] for it in best["items"]]
        for it, ref in zip(mission.items, best["items"]):
            assert (it.lat_deg, it.lon_deg, it.alt_m, it.param1) == (ref["lat_deg"], ref["lon_deg"], ref["alt_m"],
                                                                     ref["param1"])
        assert home is not None and (home.lat_deg, home.lon_deg) == (40.4222, -86.9322)
    for alg, summary in (("random", rnd), ("ar", ar)):
        mission, _ = load_mission(out / "missions" / f"{alg}-best.waypoints")
        assert len(mission) == len(summary["best_input"]["mission"]["items"])
        assert mission.items[0].command == Command.TAKEOFF and mission.items[-1].command == Command.LAND


def _ok(mah: float) -> RunResult:
    return RunResult(status=Status.OK, consumed_mah=mah, per_item_mah=[mah / 2, mah / 2], controller="x")


def test_summary_averages_best_so_far_at_30_and_100(tmp_path):
    """Synthetic store (no flights): two seeds of one algorithm; the table's numbers are exact."""
    db = tmp_path / "s.db"
    inp = Input(Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0), MissionItem(Command.LAND))))
    with Store(db) as st:
        for seed, top30, top100 in ((1, 0.30, 0.50), (2, 0.10, 0.20)):
            c = st.create_campaign(f"c{seed}", "", "ar", seed)
            for i in range(100):
                d = top30 if i == 29 else top100 if i == 99 else 0.01
                if i == 50:
                    ev = Evaluation(inp, RunResult(status=Status.CRASHED), _ok(100.0))
                else:
                    ev = Evaluation(inp, _ok(100.0), _ok(100.0 * (1 + d)))
                st.add_evaluation(c.id, i, ev)
    camps, minimized = report.load([db])
    assert minimized == []
    points, rows = report.summary(report.group(camps))
    assert points == [10, 30, 100]
    (r,) = rows
    assert r.label == "ar" and r.campaigns == 2 and r.evaluations == 200
    assert math.isclose(r.at[30][0], 20.0) and r.at[30][1] == 2
    assert math.isclose(r.at[100][0], 35.0) and math.isclose(r.best, 50.0)
    res = report.write_report([db], tmp_path / "out", dpi=60)      # no traces stored: figures still drawn
    assert all(p.exists() and p.stat().st_size > 0 for p in res.figures)
    assert "mean best Diff @ 30" in res.summary_text and "35.00 %" in res.summary_text
    assert "crashed" in (tmp_path / "out" / "report.md").read_text()


def test_campaigns_that_tie_on_their_best_diff_make_a_report(tmp_path):
    """random and hcrr start from the same first input: two campaigns whose best Diffs are equal (make compare
    ITER=2 SEEDS=1 crashed comparing them)."""
    inp = Input(Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0), MissionItem(Command.LAND))))
    dbs = []
    for alg in ("random", "hcrr"):
        db = tmp_path / f"{alg}.db"
        with Store(db) as st:
            c = st.create_campaign(f"paper-{alg}-seed1", "", alg, 1)
            st.add_evaluation(c.id, 0, Evaluation(inp, _ok(100.0), _ok(125.0)))
        dbs.append(db)
    res = report.write_report(dbs, tmp_path / "out", dpi=60)
    text = (tmp_path / "out" / "report.md").read_text()
    assert "25.00 %" in text and all(p.exists() for p in res.figures)


def test_bad_input_is_one_line_naming_the_file(tmp_path, capsys):
    bad = tmp_path / "notes.db"
    bad.write_text("hello")
    assert main(["report", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(bad) in err and "not a cpsdiff results store" in err
    import sqlite3

    foreign = tmp_path / "foreign.db"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    assert main(["report", str(foreign), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(foreign) in err and "meta" in err
    assert main(["report", str(tmp_path / "missing.db"), "--out", str(tmp_path / "o")]) == 2
    assert "no such results store" in capsys.readouterr().err
    assert not (tmp_path / "missing.db").exists()            # a reader never creates a store
    empty = tmp_path / "empty.db"
    Store(empty).close()
    assert main(["report", str(empty), "--out", str(tmp_path / "o")]) == 2
    assert "no campaign stored" in capsys.readouterr().err
