"""Promotion (multi-fidelity search): a built-in campaign's best findings flown on another pair.

End to end through real processes. On the built-ins (deterministic and fast) the "real" pair is the
built-in ArduCopter-like against a retuned PX4-like (`builtin:px4?MPC_XY_CRUISE=...`), so the
promoted Diffs differ from the built-in ones by a known direction and repeat exactly:

* `cpsdiff search --promote-a/-b/-top/-repeats`: the top K findings stored with their results on
  that pair (controllers, statuses, energy) next to the built-in Diff; `--resume` flies nothing again;
  a search killed (SIGKILL) in the middle of its promotion leaves no process behind, and `--resume`
  flies only the promotions that were not stored;
* `search.promote` in a scenario YAML does the same by itself; `cpsdiff promote DB` promotes an
  existing campaign (and again: nothing twice); the report lists both Diffs;
* bad input (one of the pair missing, a bad SPEC) is one line naming the file and field, or the flag;
* with the real ArduCopter and PX4 (when they are there): a small built-in campaign promoted to the
  real pair, stored with the real results, and not re-flown on --resume.

Built-in flights use SITL instances 470-489; real ArduCopter stores its instance in a uint8, so the
real flights use 230-249.
"""
from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.campaigns.store import Store
from tests.support import ENABLE_HINT, real_autopilot, real_processes, sitl_gone, sitl_processes

REPO = Path(__file__).resolve().parents[1]
CPSDIFF = [sys.executable, "-m", "harness.cli"]
BASE = "470"
REAL_BASE = "230"
SLOW_B = "builtin:px4?MPC_XY_CRUISE=3"          # the slowest cruise PX4 takes (3..20 m/s)
ARDUCOPTER, PX4 = real_autopilot("arducopter"), real_autopilot("px4")
need_real = pytest.mark.skipif(not (ARDUCOPTER and PX4), reason=ENABLE_HINT)


def _cli(*args: str, timeout: float = 1800.0) -> subprocess.CompletedProcess:
    return subprocess.run([*CPSDIFF, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout)


def _search(db: Path, *extra: str, iterations: int = 4, seed: int = 3) -> list[str]:
    return ["search", "--scenario", "scenarios/paper.yaml", "--algorithm", "random", "--iterations", str(iterations),
            "--seed", str(seed), "--db", str(db), "--workers", "2", "--no-confirm", "--instance-base", BASE,
            "--instances-per-worker", "10", *extra]


def _rows(db: Path) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT campaign_id, idx, spec_a, spec_b, repeat, status_a, status_b, diff, created"
                           " FROM promotions ORDER BY idx, repeat").fetchall()
    finally:
        con.close()


def test_search_promotes_its_top_findings_and_resume_flies_none_again(tmp_path):
    db = tmp_path / "p.db"
    args = _search(db, "--promote-a", "builtin:arducopter", "--promote-b", SLOW_B, "--promote-top", "2",
                   "--promote-repeats", "2")
    r = _cli(*args, "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout)
    promo = d["promotion"]
    assert len(promo) == 2 and all(p["repeats"] == 2 and p["failed"] == 0 for p in promo)
    with Store(db) as store:
        best = [se for se in store.best(1, 2)]
        assert {p["idx"] for p in promo} == {se.idx for se in best}          # the top 2 by built-in Diff
        stored = store.promotions(1)
        assert len(stored) == 4
        for sp in stored:
            se = store.evaluation(1, sp.idx)
            ev = sp.evaluation
            assert (sp.spec_a, sp.spec_b) == ("builtin:arducopter", SLOW_B)
            assert ev.a.controller == "builtin:arducopter" and ev.b.controller == SLOW_B
            assert ev.a.status.value == "ok" and ev.b.status.value == "ok" and sp.diff is not None
            assert ev.input == se.evaluation.input
            # A is the same program: the same energy; B cruises at 2 m/s instead of 5: it differs
            assert ev.a.consumed_mah == pytest.approx(se.evaluation.a.consumed_mah, rel=1e-3)
            assert abs(ev.b.consumed_mah - se.evaluation.b.consumed_mah) > 1.0
            assert Path(ev.a.log_dir, "trace.npz").exists()
    for p in promo:
        assert p["builtin_diff"] == pytest.approx(next(se.diff for se in best if se.idx == p["idx"]))
        assert p["real_diff_std"] < 1e-3                    # deterministic pair: the flights repeat
        assert p["real_diff_mean"] != pytest.approx(p["builtin_diff"], abs=1e-3)
    rows = _rows(db)

    again = _cli(*args, "--resume", "--json")
    assert again.returncode == 0, again.stderr[-3000:]
    assert "[promote" not in again.stderr
    assert json.loads(again.stdout)["promotion"] == promo
    assert _rows(db) == rows                                # not one row more, none re-written

    out = tmp_path / "report"
    rep = _cli("report", str(db), "--out", str(out))
    assert rep.returncode == 0, rep.stderr[-3000:]
    md = (out / "report.md").read_text()
    assert "## Promotion: the findings on the real pair" in md
    for p in promo:
        line = next(ln for ln in md.splitlines() if f"| 1:{p['idx']} |" in ln and "MPC_XY_CRUISE" in ln)
        assert f"{p['builtin_diff'] * 100:.2f} %" in line and f"{p['real_diff_mean'] * 100:.2f} %" in line
    assert not sitl_processes(under=str(tmp_path))


def test_a_search_killed_during_promotion_resumes_only_what_is_missing(tmp_path):
    db = tmp_path / "k.db"
    args = _search(db, "--promote-a", "builtin:arducopter", "--promote-b", SLOW_B, "--promote-top", "2",
                   "--promote-repeats", "3", iterations=2, seed=5)
    args[args.index("--workers") + 1] = "1"
    err = open(tmp_path / "killed.stderr", "w")
    proc = subprocess.Popen([*CPSDIFF, *args], cwd=REPO, stdout=subprocess.DEVNULL, stderr=err,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 900
        while time.monotonic() < deadline and proc.poll() is None:
            if db.exists():
                try:
                    if len(_rows(db)) >= 2:
                        break
                except sqlite3.OperationalError:           # the table does not exist yet
                    pass
            time.sleep(0.5)
        assert proc.poll() is None, ("the search ended before it could be killed: "
                                     + (tmp_path / "killed.stderr").read_text()[-2000:])
        os.kill(proc.pid, signal.SIGKILL)                  # the harness only: its workers and SITLs go by themselves
        proc.wait(30)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(30)
        err.close()
    kept = _rows(db)
    assert 2 <= len(kept) < 6
    assert not sitl_gone(30.0, under=str(tmp_path))

    r = _cli(*args, "--resume", "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr.count("[promote") == 6 - len(kept)
    rows = _rows(db)
    assert len(rows) == 6 and set(kept) <= set(rows)       # what was stored is kept as it was
    assert all(row[5] == "ok" and row[6] == "ok" for row in rows)
    assert {(row[1], row[4]) for row in rows} == {(i, k) for i in {row[1] for row in rows} for k in range(3)}


def test_scenario_promote_section_and_cpsdiff_promote_on_an_existing_campaign(tmp_path):
    text = (REPO / "scenarios" / "paper.yaml").read_text()
    text = text.replace("  confirm: {top_k: 3, repeats: 3}",
                        f"  confirm: {{top_k: 3, repeats: 3}}\n  promote: {{a: builtin:arducopter, b: '{SLOW_B}', "
                        "top_k: 1, repeats: 1}")
    sc = tmp_path / "promoting.yaml"
    sc.write_text(text)
    db = tmp_path / "s.db"
    args = _search(db, iterations=2, seed=6)
    args[args.index("scenarios/paper.yaml")] = str(sc)
    r = _cli(*args, "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    (p,) = json.loads(r.stdout)["promotion"]
    assert p["a"] == "builtin:arducopter" and p["b"] == SLOW_B and p["repeats"] == 1

    # cpsdiff promote on the same campaign, to another pair: the top 2, twice each; then again: nothing flown
    other = "builtin:px4?MPC_XY_CRUISE=4"
    pr = _cli("promote", str(db), "--a", "builtin:arducopter", "--b", other, "--top", "2", "--repeats", "2",
              "--workers", "2", "--instance-base", BASE, "--json")
    assert pr.returncode == 0, pr.stderr[-3000:]
    got = json.loads(pr.stdout)["promoted"]
    assert len(got) == 2 and all(g["b"] == other and g["repeats"] == 2 and g["failed"] == 0 for g in got)
    assert pr.stderr.count("[promote") == 4
    again = _cli("promote", str(db), "--a", "builtin:arducopter", "--b", other, "--top", "2", "--repeats", "2",
                 "--instance-base", BASE, "--json")
    assert again.returncode == 0 and "[promote" not in again.stderr
    assert json.loads(again.stdout)["promoted"] == got
    assert len(_rows(db)) == 1 + 4                          # both pairs' promotions, apart
    # defaults from the stored scenario's search.promote
    dflt = _cli("promote", str(db), "--instance-base", BASE, "--json")
    assert dflt.returncode == 0 and "[promote" not in dflt.stderr
    assert [g["b"] for g in json.loads(dflt.stdout)["promoted"]] == [SLOW_B]


def test_bad_promotion_input_is_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("search:\n  promote: {a: 'builtin:arducopter', top_k: 2}\n")
    r = _cli("search", "--scenario", str(bad), "--db", str(tmp_path / "x.db"))
    assert r.returncode == 2 and r.stderr.strip().endswith(
        "search.promote.b: missing: promotion needs both a and b (the pair the findings are flown on)")
    bad.write_text("search:\n  promote: {a: 'builtin:arducopter', b: 'px4:/no/such/build', repeats: 0}\n")
    r = _cli("search", "--scenario", str(bad), "--db", str(tmp_path / "x.db"))
    assert r.returncode == 2 and f"{bad}: search.promote.b: /no/such/build" in r.stderr
    for extra, expect in ((("--promote-top", "2"), "--promote-top: needs the pair"),
                          (("--promote-a", "builtin:arducopter"), "--promote-b: missing"),
                          (("--promote-a", "builtin:arducopter", "--promote-b", "builtin:nope"), "--promote-b: unknown built-in"),
                          (("--promote-a", "builtin:arducopter", "--promote-b", "builtin:px4", "--promote-repeats", "0"),
                           "--promote-repeats: must be at least 1")):
        r = _cli("search", "--scenario", "scenarios/paper.yaml", "--db", str(tmp_path / "y.db"), *extra)
        assert r.returncode == 2, (extra, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and expect in r.stderr, (extra, r.stderr)
    assert not (tmp_path / "x.db").exists() and not (tmp_path / "y.db").exists()
    r = _cli("promote", str(tmp_path / "none.db"), "--a", "builtin:arducopter", "--b", "builtin:px4")
    assert r.returncode == 2 and "no such results store" in r.stderr


@need_real
def test_a_builtin_campaign_promoted_to_the_real_pair_is_stored_and_survives_resume(tmp_path):
    from tests.test_fidelity import loaded_machine_paper

    db = tmp_path / "real.db"
    args = ["search", "--scenario", str(loaded_machine_paper(tmp_path)), "--algorithm", "random", "--iterations", "3",
            "--seed", "1", "--db", str(db), "--workers", "2", "--no-confirm", "--instance-base", REAL_BASE,
            "--instances-per-worker", "10", "--promote-a", f"arducopter:{ARDUCOPTER}", "--promote-b", f"px4:{PX4}",
            "--promote-top", "1", "--promote-repeats", "2"]
    r = _cli(*args, "--json", timeout=3000.0)
    assert r.returncode == 0, r.stderr[-3000:]
    (p,) = json.loads(r.stdout)["promotion"]
    assert p["repeats"] == 2 and p["statuses"] == ["ok", "ok"], p
    with Store(db) as store:
        stored = store.promotions(1)
        assert len(stored) == 2
        for sp in stored:
            assert sp.evaluation.a.controller.startswith("arducopter:") and sp.evaluation.b.controller.startswith("px4:")
            assert sp.evaluation.a.status.value == "ok" and sp.evaluation.b.status.value == "ok"
            assert 200.0 < sp.evaluation.a.consumed_mah < 1500.0 and 200.0 < sp.evaluation.b.consumed_mah < 1500.0
            assert sp.evaluation.a.native_logs                 # the real runs keep ArduCopter's own log
    # bands: the real Diff is a Diff (0..100 %), and two real flights repeat within a few points
    assert 0.0 <= p["real_diff_mean"] < 1.0 and p["real_diff_std"] < 0.05, p
    rows = _rows(db)
    again = _cli(*args, "--resume", "--json", timeout=600.0)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "[promote" not in again.stderr and _rows(db) == rows
    assert not real_processes(str(tmp_path))
