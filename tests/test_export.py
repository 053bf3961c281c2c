"""`cpsdiff export` and harness/api.py: a store with every table (written without flights) read back by pandas.

The store holds two campaigns (a failed evaluation among them), a confirmation, a promotion, a
fidelity study with a built-in and a real flight, and a check with a paired flight. Each format is
read back with pandas and must have exactly the documented columns (harness/analysis/frames.py,
which docs/data.md lists) and the stored values; the worked analysis of docs/ runs on it.
"""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from harness.analysis import frames
from harness.api import TABLES, open_results
from harness.cli import main
from harness.errors import InputError
from harness.model import Command, Evaluation, Input, Mission, MissionItem, RunResult, Status
from harness.campaigns.store import Store

REPO = Path(__file__).resolve().parents[1]
PAPER = (REPO / "scenarios" / "paper.yaml").read_text()
HOME = (40.4222, -86.9322)


def mission(k: int) -> Mission:
    return Mission((MissionItem(Command.TAKEOFF, *HOME, 10.0),
                    MissionItem(Command.WAYPOINT, 40.4223, -86.9321, 12.0 + k, param1=1.0),
                    MissionItem(Command.LOITER_TIME, 40.4221, -86.9320, 8.0, param1=2.5),
                    MissionItem(Command.LAND)))


def run(mah: float, status: Status = Status.OK, items: int = 4) -> RunResult:
    per = [mah / items] * items
    return RunResult(status, consumed_mah=mah, flight_time_s=mah / 8, distance_m=90.0, per_item_mah=per,
                     controller="builtin:x", reason="" if status is Status.OK else "tilt 50 deg", samples=100)


# (campaign, idx) -> (A mAh, B mAh, B's status): the Diffs are 0.25, 0.10, none (B crashed), 0.40
EVALS = {("paper-random-seed1", 0): (400.0, 500.0, Status.OK), ("paper-random-seed1", 1): (400.0, 440.0, Status.OK),
         ("paper-random-seed1", 2): (400.0, 10.0, Status.CRASHED), ("paper-tpe-seed1", 0): (500.0, 700.0, Status.OK)}


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    db = tmp_path_factory.mktemp("export") / "every table.db"
    with Store(db) as st:
        ids = {}
        for name, alg in (("paper-random-seed1", "random"), ("paper-tpe-seed1", "tpe")):
            ids[name] = st.create_campaign(name, PAPER, alg, 1, params={"iterations": 3, "batch": 2,
                                                                           "algorithm_params": {"k": 1},
                                                                           "scenario": "paper"}).id
        for (name, idx), (a, b, sb) in EVALS.items():
            st.add_evaluation(ids[name], idx, Evaluation(Input(mission(idx)), run(a), run(b, sb), seed=1, wall_s=2.5))
        rid, tid = ids["paper-random-seed1"], ids["paper-tpe-seed1"]
        st.add_confirmation(rid, 0, 0, Evaluation(Input(mission(0)), run(400.0), run(500.0), seed=1))
        st.add_promotion(tid, 0, "arducopter:/ac", "px4:/px4", 0, Evaluation(Input(mission(0)), run(480.0),
                                                                            run(600.0), seed=1))
        study = st.create_study("fid", PAPER, "builtin:arducopter", "builtin:px4", "arducopter:/ac", "px4:/px4")
        st.add_study_inputs(study.id, [("mission:m0", "m0", Input(mission(0)), PAPER)])
        st.add_fidelity_run(study.id, 0, "builtin", 0, Evaluation(Input(mission(0)), run(400.0), run(500.0)))
        st.add_fidelity_run(study.id, 0, "real", 0, Evaluation(Input(mission(0)), run(410.0), run(520.0)))
        ck = st.create_check("gate", "gate", "/s.yaml", "builtin:px4", "builtin:px4?X=1",
                             [{"name": "fig3-horizontal", "input": {}, "scenario": PAPER}], {"repeats": 1})
        st.add_check_flight(ck.id, 0, "check", 0, Evaluation(Input(mission(0)), run(400.0), run(420.0)))
    return db


ROWS = {"campaigns": 2, "evaluations": 4, "sides": 8, "items": 16, "confirmations": 1, "promotions": 1,
        "fidelity_studies": 1, "fidelity_runs": 2, "checks": 1, "check_flights": 1}


def read(path: Path, fmt: str) -> pd.DataFrame:
    if fmt == "csv":
        return pd.read_csv(path)
    if fmt == "parquet":
        return pd.read_parquet(path)
    return pd.read_json(path, lines=True) if path.stat().st_size else pd.DataFrame()


@pytest.mark.parametrize("fmt", ["csv", "parquet", "jsonl"])
def test_every_table_is_read_back_by_pandas_with_the_documented_columns(store, tmp_path, fmt, capsys):
    out = tmp_path / "tables"
    assert main(["export", str(store), "--format", fmt, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert set(TABLES) == set(ROWS)
    for name in TABLES:
        df = read(out / f"{name}.{fmt}", fmt)
        assert list(df.columns) == frames.TABLES[name].names, name
        assert len(df) == ROWS[name], name
        assert f"{name}: {ROWS[name]} rows" in printed
    ev = read(out / f"evaluations.{fmt}", fmt).sort_values(["campaign", "idx"])
    diffs = ev["diff"].tolist()
    assert diffs[:2] == [0.25, 0.1] and math.isnan(diffs[2]) and diffs[3] == 0.4
    assert ev["best_so_far"].tolist() == [0.25, 0.25, 0.25, 0.4]
    assert ev["pair_status"].tolist() == ["ok", "ok", "crashed", "ok"]
    assert ev["items"].tolist() == [4] * 4 and ev["loiters"].tolist() == [1] * 4
    assert json.loads(ev["input"].iloc[0])["mission"]["items"][0]["command"] == int(Command.TAKEOFF)
    items = read(out / f"items.{fmt}", fmt)
    assert items["command"].tolist()[:4] == ["TAKEOFF", "WAYPOINT", "LOITER_TIME", "LAND"]
    first = items[(items.campaign == "paper-random-seed1") & (items.idx == 0)]
    assert first["diff_mah"].tolist() == [25.0] * 4
    sides = read(out / f"sides.{fmt}", fmt)
    crashed = sides[(sides.status == "crashed")]
    assert crashed["reason"].tolist() == ["tilt 50 deg"] and crashed["side"].tolist() == ["b"]
    pr = read(out / f"promotions.{fmt}", fmt)
    assert pr["search_diff"].tolist() == [0.4] and pr["diff"].tolist() == [0.25] and pr["spec_b"].tolist() == ["px4:/px4"]
    fr = read(out / f"fidelity_runs.{fmt}", fmt)
    assert fr["pair"].tolist() == ["builtin", "real"] and fr["key"].tolist() == ["mission:m0"] * 2
    cf = read(out / f"check_flights.{fmt}", fmt)
    assert cf["entry_name"].tolist() == ["fig3-horizontal"] and cf["change_pct"].round(9).tolist() == [5.0]


def test_the_api_and_its_best_so_far(store):
    res = open_results(store, store)                     # the same store twice is read once
    assert len(res.paths) == 1 and len(res.evaluations()) == 4
    bsf = res.best_so_far(at=(1, 2, 3, 10))
    random = bsf[bsf.algorithm == "random"]
    assert random["budget"].tolist() == [1, 2, 3] and random["best"].tolist() == [0.25, 0.25, 0.25]
    assert bsf[bsf.algorithm == "tpe"]["best"].tolist() == [0.4]
    c = res.campaigns()
    assert c["evaluations"].tolist() == [3, 1] and c["iterations"].tolist() == [3, 3]
    assert json.loads(c["params"].iloc[0]) == {"k": 1}
    assert len(res.stored(store, 1)) == 3


def test_docs_name_every_column_of_every_table():
    text = (REPO / "docs" / "data.md").read_text()
    for name, t in frames.TABLES.items():
        m = re.search(rf"^### `{name}`\n(.*?)(?=^### |\Z)", text, re.S | re.M)
        assert m, f"docs/data.md: no section ### `{name}`"
        listed = re.findall(r"^\| `([a-z0-9_]+)` \|", m.group(1), re.M)
        assert listed == t.names, name


def test_the_worked_analysis_runs(store):
    p = subprocess.run([sys.executable, str(REPO / "docs" / "analysis_example.py"), str(store)], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "best Diff within the first" in p.stdout and "per mission item" in p.stdout


def test_bad_input_is_one_line_exit_2(store, tmp_path, capsys):
    bad = tmp_path / "notes.db"
    bad.write_text("hello")
    assert main(["export", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(bad) in err
    assert main(["export", str(store), "--out", str(tmp_path / "o"), "--table", "nope"]) == 2
    assert "--table" in capsys.readouterr().err
    with pytest.raises(InputError):
        open_results(tmp_path / "missing.db")
