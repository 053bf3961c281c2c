"""Results store: round trips, queries, exactly-once adds, schema check, and survival of SIGKILL."""
from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from harness.codec import evaluation_from_dict, evaluation_to_dict, input_from_dict, input_to_dict
from harness.model import Command, Evaluation, Gust, Input, Mission, MissionItem, RunResult, Status, Wind
from harness.campaigns.store import SCHEMA_VERSION, DuplicateEvaluation, Store, StoreError, run_dir

REPO = Path(__file__).resolve().parents[1]


def make_eval(i: int, status_b: Status = Status.OK) -> Evaluation:
    mission = Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0),
                       MissionItem(Command.WAYPOINT, 40.4223 + i * 1e-6, -86.9321, 12.0, param1=i % 5),
                       MissionItem(Command.LAND, 40.4223, -86.9321, 0.0)), name=f"m{i}")
    wind = Wind(10.0 * i % 360, 1.5, Gust(90.0, 3.0, 2.0, 5.0) if i % 2 else None)
    a = RunResult(Status.OK, consumed_mah=100.0 + i, per_item_mah=[1.0, 2.0, 97.0 + i], controller="a")
    b = RunResult(status_b, consumed_mah=100.0 + 2 * i, controller="b")
    return Evaluation(Input(mission, wind), a, b, seed=2**64 - 1 - i, wall_s=1.25)


def test_codec_round_trip():
    ev = make_eval(3)
    assert input_from_dict(input_to_dict(ev.input)) == ev.input
    back = evaluation_from_dict(evaluation_to_dict(ev))
    assert back.input == ev.input and back.a == ev.a and back.b == ev.b and back.seed == ev.seed
    assert back.diff == ev.diff


def test_campaigns_evaluations_and_queries(tmp_path):
    db = tmp_path / "results.db"
    with Store(db) as st:
        c = st.create_campaign("paper-random", scenario_yaml="name: paper\n", algorithm="random", seed=7,
                               params={"iterations": 10})
        assert st.campaign(c.id) == c == st.campaign("paper-random") == st.find_campaign("paper-random")
        assert c.params == {"iterations": 10} and c.status == "running"
        with pytest.raises(StoreError, match="already exists"):
            st.create_campaign("paper-random")
        for i in (0, 1, 2, 4, 5):
            st.add_evaluation(c.id, i, make_eval(i, Status.CRASHED if i == 4 else Status.OK))
        assert st.next_index(c.id) == 3
        assert st.done_indices(c.id) == {0, 1, 2, 4, 5}
        evs = st.evaluations(c.id)
        assert [e.idx for e in evs] == [0, 1, 2, 4, 5]
        assert evs[1].evaluation.input == make_eval(1).input
        assert evs[1].evaluation.a == make_eval(1).a
        assert evs[1].evaluation.seed == 2**64 - 2
        assert evs[3].diff is None and evs[3].status_b == "crashed"
        assert evs[0].diff == 0.0
        assert [e.idx for e in st.best(c.id, 2)] == [5, 2]
        assert st.status_counts(c.id) == {"a": {"ok": 5}, "b": {"crashed": 1, "ok": 4}}
        st.set_status(c.id, "done")
        assert [x.status for x in st.campaigns()] == ["done"]
        assert st.schema_version == SCHEMA_VERSION


def test_second_add_of_an_index_raises_and_keeps_the_first(tmp_path):
    with Store(tmp_path / "r.db") as st:
        c = st.create_campaign("c")
        st.add_evaluation(c.id, 0, make_eval(0))
        with pytest.raises(DuplicateEvaluation):
            st.add_evaluation(c.id, 0, make_eval(9))
        assert st.count(c.id) == 1
        assert st.evaluation(c.id, 0).evaluation.input == make_eval(0).input
        with pytest.raises(StoreError, match="no campaign 99"):
            st.add_evaluation(99, 0, make_eval(0))


def test_run_dirs_and_relative_log_dirs(tmp_path):
    db = tmp_path / "r.db"
    assert run_dir(db, 3, 12, "b") == tmp_path / "r.db.runs" / "3" / "12" / "b"
    with pytest.raises(ValueError):
        run_dir(db, 3, 12, "c")
    with Store(db) as st:
        c = st.create_campaign("c")
        ev = make_eval(0)
        ev.a.log_dir = str(st.run_dir(c.id, 0, "a"))
        ev.b.log_dir = "/elsewhere/b"
        st.add_evaluation(c.id, 0, ev)
        stored = st.evaluation(c.id, 0)
        assert stored.log_dir_a == f"r.db.runs/{c.id}/0/a"
        assert st.log_dir(stored, "a") == st.run_dir(c.id, 0, "a").resolve()
        assert st.log_dir(stored, "b") == Path("/elsewhere/b")


def test_wal_mode_and_newer_schema_is_refused(tmp_path):
    db = tmp_path / "r.db"
    Store(db).close()
    raw = sqlite3.connect(db)
    assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    raw.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION + 1),))
    raw.commit()
    raw.close()
    with pytest.raises(StoreError) as info:
        Store(db)
    msg = str(info.value)
    assert "\n" not in msg and str(db) in msg and f"schema version {SCHEMA_VERSION + 1} is newer" in msg


def test_not_a_store(tmp_path):
    other = tmp_path / "other.db"
    raw = sqlite3.connect(other)
    raw.execute("CREATE TABLE t (x)")
    raw.commit()
    raw.close()
    with pytest.raises(StoreError, match="not a cpsdiff results store"):
        Store(other)
    text = tmp_path / "text.db"
    text.write_text("hello, this is not sqlite at all" * 10)
    with pytest.raises(StoreError, match="not a usable SQLite database"):
        Store(text)


WRITER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from test_store import make_eval
    from harness.campaigns.store import Store
    st = Store(sys.argv[1])
    c = st.find_campaign("k") or st.create_campaign("k")
    i = st.next_index(c.id)
    while True:
        st.add_evaluation(c.id, i, make_eval(i))
        print(i, flush=True)
        i += 1
""")


@pytest.mark.timeout(60)
def test_sigkill_between_evaluations_keeps_every_committed_one(tmp_path):
    db = tmp_path / "k.db"
    script = tmp_path / "writer.py"
    script.write_text(WRITER.format(tests=str(REPO / "tests")))
    reported = -1
    for round_ in range(3):  # kill, resume, kill again: each resume continues where it stopped
        proc = subprocess.Popen([sys.executable, str(script), str(db)], cwd=REPO, stdout=subprocess.PIPE,
                                text=True, start_new_session=True)
        try:
            seen = 0
            for line in proc.stdout:
                reported = int(line)
                seen += 1
                if seen >= 15 + 7 * round_:
                    break
        finally:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            proc.stdout.close()
        with Store(db) as st:
            c = st.campaign("k")
            done = st.done_indices(c.id)
            n = len(done)
            assert done == set(range(n))  # no hole, nothing repeated (UNIQUE)
            assert n >= reported + 1  # every evaluation reported committed is there (maybe one more)
            for e in st.evaluations(c.id):
                want = make_eval(e.idx)
                assert e.evaluation.input == want.input and e.evaluation.a == want.a and e.evaluation.b == want.b
    raw = sqlite3.connect(db)
    assert raw.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    raw.close()


def test_infinite_diff_is_stored_and_ranks_first(tmp_path):
    with Store(tmp_path / "r.db") as st:
        c = st.create_campaign("c")
        st.add_evaluation(c.id, 0, make_eval(3))
        zero = make_eval(1)
        zero.a.consumed_mah = 0.0  # energy_diff is infinite when one side drew nothing
        st.add_evaluation(c.id, 1, zero)
        best = st.best(c.id, 5)
        assert [e.idx for e in best] == [1, 0] and best[0].diff == float("inf")
