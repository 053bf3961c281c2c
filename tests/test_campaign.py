"""End to end: search campaigns on scenarios/paper.yaml through real autopilot processes.

Every algorithm flies a tiny campaign (the built-in ArduCopter-like and PX4-like SITL processes,
JSBSim physics, MAVLink ground station), and a `cpsdiff search` process is SIGKILLed in the middle
of a parallel campaign and resumed: every index 0..N-1 is stored exactly once, the resumed run is
the campaign an uninterrupted one would have been, and no autopilot process is left behind.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from harness.campaigns import search
from harness.campaigns.campaign import run_campaign
from harness.config import load_scenario
from harness.flying.executor import FlightSetup, LocalExecutor
from harness.model import Status
from harness.campaigns.space import InputSpace
from harness.campaigns.store import Store
from tests.support import sigkill_when, sitl_gone, stored_count

REPO = Path(__file__).resolve().parents[1]
PAPER = load_scenario(REPO / "scenarios" / "paper.yaml")
CPSDIFF = [sys.executable, "-m", "harness.cli"]
BASE = 320          # SITL instance numbers of these tests (other suites use the default 0..39)


def wait_no_sitl(timeout: float = 20.0) -> list[int]:
    """Built-in SITL processes with an instance number of these tests still alive after `timeout` s."""
    return sitl_gone(timeout, instances=range(BASE, BASE + 80))


def test_every_algorithm_flies_a_tiny_campaign(tmp_path):
    db = tmp_path / "all.db"
    sizes = {"random": 1, "hcrr": 2, "ar": 1, "tpe": 1, "cmaes": 1}     # hcrr: a start, then a neighbour
    with LocalExecutor(1, FlightSetup.from_scenario(PAPER), instance_base=BASE) as ex:
        for name, n in sizes.items():
            s = run_campaign(PAPER, name, n, 1, db, executor=ex, params={"k": 5} if name == "ar" else None,
                             warn=lambda m: None)
            assert s.evaluations == n and s.new == n
    with Store(db) as st:
        for c in st.campaigns():
            for se in st.evaluations(c.id):
                ev = se.evaluation
                assert (ev.a.status, ev.b.status) == (Status.OK, Status.OK), (c.name, ev.a.reason, ev.b.reason)
                assert ev.a.consumed_mah > 0 and ev.b.consumed_mah > 0 and se.diff is not None
                assert ev.a.controller == "builtin:arducopter" and ev.b.controller == "builtin:px4"
                assert len(ev.a.per_item_mah) >= len(ev.input.mission)
                for side in ("a", "b"):
                    assert (st.log_dir(se, side) / "trace.npz").exists()
                assert st.log_dir(se, "a") == st.run_dir(c.id, se.idx, "a").resolve()
    assert wait_no_sitl() == []


def test_killed_search_resumes_without_repeating_or_losing_an_evaluation(tmp_path):
    db = tmp_path / "kill.db"
    n = 4
    args = CPSDIFF + ["search", "--scenario", str(REPO / "scenarios" / "paper.yaml"), "--algorithm", "ar",
                      "--param", "k=5", "--iterations", str(n), "--seed", "3", "--db", str(db), "--workers", "2",
                      "--instance-base", str(BASE)]
    # killed once the first batch is stored, the second in the air
    sigkill_when(args, tmp_path, tmp_path / "first.log", lambda: stored_count(db, "paper-ar-seed3") >= 2, timeout=90)
    count = stored_count(db, "paper-ar-seed3")
    assert 2 <= count < n
    assert wait_no_sitl() == [], "autopilot processes outlived the killed campaign"
    out = subprocess.run(args + ["--resume", "--json"], cwd=tmp_path, capture_output=True, timeout=120)
    assert out.returncode == 0, out.stderr.decode()[-2000:]
    summary = json.loads(out.stdout)
    assert {"best_diff", "best_input", "evaluations", "status_counts", "wall_s"} <= set(summary)
    assert summary["evaluations"] == n and summary["replayed"] == count and summary["new_evaluations"] == n - count
    assert b"resumed campaign" in out.stderr
    with Store(db) as st:
        c = st.campaign("paper-ar-seed3")
        rows = st.evaluations(c.id)
        assert [se.idx for se in rows] == list(range(n))       # each index exactly once, none lost
        assert c.status == "done" and c.params["batch"] == 2
        assert summary["best_diff"] == max(se.diff for se in rows if se.diff is not None)
        # the resumed campaign is the one an uninterrupted run makes: replay the algorithm offline
        alg = search.create("ar", InputSpace.from_scenario(PAPER), 3, c.params["algorithm_params"], batch=2)
        for k in range(0, n, 2):
            assert alg.ask(2) == [se.evaluation.input for se in rows[k:k + 2]]
            alg.tell([se.evaluation.input for se in rows[k:k + 2]], [se.evaluation for se in rows[k:k + 2]])
        assert all(st.log_dir(se, "a").exists() for se in rows)
    assert wait_no_sitl() == []
