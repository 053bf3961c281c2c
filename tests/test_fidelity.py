"""`cpsdiff fidelity`: the built-ins measured against their real counterparts.

* the statistics (percentiles, error summaries, Spearman with ties) and the phase split, on numbers
  checked by hand;
* end to end through real SITL processes, deterministic and fast: the built-in pair measured
  against itself (every error 0 up to the ground station's one-sample jitter, rank correlation 1)
  and against a retuned PX4-like (`builtin:px4?MPC_XY_CRUISE=...`: B differs, A does not), stored,
  resumed without flying anything twice, extended with more inputs and repeats, read from a
  campaign database, reported; an existing store gains the new tables without losing anything;
* the real ArduCopter and PX4 (the shared builds, or CPSDIFF_ARDUCOPTER / CPSDIFF_PX4), when they
  are there: two paper-space inputs, two real flights each: statuses, bands and spreads.

Built-in flights use SITL instances 470-489; real ArduCopter stores its instance in a uint8, so the
real flights use 230-249.
"""
from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.config import load_scenario
from harness.model import Command, Home, MissionItem
from harness.campaigns.phases import PHASES, plan, split
from harness.campaigns.stats import ErrorSummary, percentile, ranks, spearman
from harness.campaigns.store import Store
from tests.support import ENABLE_HINT, real_autopilot, real_processes, sitl_processes

REPO = Path(__file__).resolve().parents[1]
CPSDIFF = [sys.executable, "-m", "harness.cli"]
BASE = "470"
REAL_BASE = "230"
JITTER_PCT = 0.05       # built-ins against themselves: one SERVO sample more or less after the disarm
ARDUCOPTER, PX4 = real_autopilot("arducopter"), real_autopilot("px4")
need_real = pytest.mark.skipif(not (ARDUCOPTER and PX4), reason=ENABLE_HINT)
HOME = Home(40.4222, -86.9322, 180.0)


def _cli(*args: str, timeout: float = 1200.0) -> subprocess.CompletedProcess:
    return subprocess.run([*CPSDIFF, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout)


def _fidelity(tmp_path: Path, *args: str, db: str = "f.db", json_out: bool = True) -> subprocess.CompletedProcess:
    return _cli("fidelity", "--db", str(tmp_path / db), "--instance-base", BASE, "--workers", "2",
                *args, *(["--json"] if json_out else []))


# -- statistics, by hand ----------------------------------------------------------------------------
def test_percentile_interpolates_between_closest_ranks_like_numpy():
    assert percentile([1, 2, 3, 4], 90) == pytest.approx(3.7)
    assert percentile([4, 1, 3, 2], 50) == pytest.approx(2.5)
    assert percentile([5.0], 90) == 5.0
    assert percentile([], 90) is None
    rng = np.random.default_rng(3)
    for n in (2, 7, 30):
        xs = list(rng.normal(size=n))
        for q in (0, 10, 50, 90, 100):
            assert percentile(xs, q) == pytest.approx(float(np.percentile(xs, q)), abs=1e-12)
    with pytest.raises(ValueError):
        percentile([1.0], 101)


def test_error_summary_is_of_absolute_values_with_signed_mean_and_median():
    s = ErrorSummary.of([-3.0, 1.0, 2.0])
    assert (s.n, s.median_abs, s.max_abs, s.mean, s.median) == (3, 2.0, 3.0, 0.0, 1.0)
    assert s.p90_abs == pytest.approx(2.8)
    empty = ErrorSummary.of([])
    assert empty.n == 0 and empty.median_abs is None and empty.mean is None


def test_ranks_and_spearman_with_ties():
    assert ranks([10, 20, 20, 30]) == [1.0, 2.5, 2.5, 4.0]
    assert ranks([3, 3, 3]) == [2.0, 2.0, 2.0]
    # x ranks 1, 2.5, 2.5, 4; y ranks 1, 3, 2, 4: sxy 4.5, sxx 4.5, syy 5 -> 4.5 / sqrt(22.5)
    assert spearman([1, 2, 2, 3], [1, 3, 2, 4]) == pytest.approx(4.5 / math.sqrt(22.5))
    assert spearman([1, 2, 3], [10, 20, 30]) == pytest.approx(1.0)
    assert spearman([1, 2, 3], [0.3, 0.2, 0.1]) == pytest.approx(-1.0)
    assert spearman([1, 2, 3], [5, 5, 5]) is None        # one side constant: undefined
    assert spearman([1], [2]) is None
    with pytest.raises(ValueError):
        spearman([1, 2], [1])


# -- the phase split, on a synthetic trace ------------------------------------------------------------
def _north_east(n: float, e: float) -> tuple[float, float]:
    from aircraft.geo import geodetic_from_ned

    lat, lon, _ = geodetic_from_ned(HOME, n, e, 0.0)
    return lat, lon


def _mission() -> list[MissionItem]:
    p1, p2 = _north_east(20, 0), _north_east(20, 20)
    return [MissionItem(Command.TAKEOFF, HOME.lat_deg, HOME.lon_deg, 10.0),
            MissionItem(Command.WAYPOINT, *p1, 10.0, param1=2.0),        # north, then a 90 deg corner
            MissionItem(Command.WAYPOINT, *p2, 10.0, param1=0.0),        # east
            MissionItem(Command.WAYPOINT, *p2, 10.0, param1=3.0),        # HOVER: same place, 3 s
            MissionItem(Command.LAND, *p2, 0.0)]


def test_plan_names_each_leg_from_the_mission_geometry():
    p = plan(_mission(), HOME)
    assert [x.kind for x in p] == ["takeoff", "leg", "leg", "leg", "landing"]
    assert [x.leg for x in p[1:4]] == ["turn", "turn", "hold"]
    assert p[1].hold_s == 2.0
    straight = [MissionItem(Command.TAKEOFF, HOME.lat_deg, HOME.lon_deg, 10.0),
                MissionItem(Command.WAYPOINT, *_north_east(50, 0), 10.0),
                MissionItem(Command.WAYPOINT, *_north_east(100, 10), 10.0),   # an 11 deg bend: still transit
                MissionItem(Command.WAYPOINT, *_north_east(100, 10), 20.0),   # straight up: transit
                MissionItem(Command.LAND)]
    assert [x.leg for x in plan(straight, HOME)[1:4]] == ["transit", "transit", "transit"]


def test_split_puts_every_mAh_and_second_in_one_phase_and_one_item():
    # 10 Hz samples at 20 A (20/3.6 mAh/s): item 0 reached at 5 s, item 1 at 12 s (2 s hold), item 2 at
    # 16 s, item 3 at 20 s (3 s hover); no LAND event: 8 s of landing tail.
    t = np.round(np.arange(0, 280) * 0.1, 6)
    c = t * 20.0 / 3.6
    reached = np.full(len(t), -1)
    for idx, at in enumerate((5.0, 12.0, 16.0, 20.0)):
        reached[t > at + 1e-9] = idx        # the row after the event; the event closes at the row before
    out = split(t, c, reached, _mission(), HOME)
    assert out is not None
    assert out.total_mah == pytest.approx(c[-1] - c[0], abs=1e-9)
    assert out.total_s == pytest.approx(t[-1] - t[0], abs=1e-9)
    per_s = 20.0 / 3.6
    assert out.phases["takeoff"].s == pytest.approx(5.0, abs=1e-9)
    assert out.phases["hold"].s == pytest.approx(2.0 + 4.0, abs=1e-9)      # 2 s hold + the 4 s hover segment
    assert out.phases["hold"].mah == pytest.approx(6.0 * per_s, abs=1e-9)
    assert out.phases["turn"].s == pytest.approx(5.0 + 4.0, abs=1e-9)
    assert out.phases["landing"].s == pytest.approx(27.9 - 20.0, abs=1e-9)
    assert out.phases["transit"].s == pytest.approx(0.0, abs=1e-9)
    assert [round(x.s, 6) for x in out.items] == [5.0, 7.0, 4.0, 4.0, 7.9]
    assert set(out.phases) == set(PHASES)


# -- end to end on the built-ins (deterministic) ------------------------------------------------------
def test_builtins_against_themselves_agree_and_resume_flies_nothing_twice(tmp_path):
    args = ("--scenario", "scenarios/smoke.yaml", "--real-a", "builtin:arducopter", "--real-b", "builtin:px4",
            "--repeats", "2")
    r = _fidelity(tmp_path, *args)
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout)
    assert d["inputs"] == 1 and d["builtin_flights"] == 1 and d["real_flights"] == 2
    for side in ("a", "b"):
        f = d[side]
        assert f["n"] == 1
        for k in ("median_abs_energy_err_pct", "p90_abs_energy_err_pct", "max_abs_energy_err_pct",
                  "median_flight_time_err_pct"):
            assert abs(f[k]) < JITTER_PCT, (side, k, f[k])
        assert f["real_spread_median_pct"] < JITTER_PCT
        assert f["item_n"] == 3 and f["max_abs_item_energy_err_pct"] < 1.0
        phases = f["phases"]
        assert set(phases) == {"takeoff", "transit", "turn", "hold", "landing"}
        assert phases["takeoff"]["real_mah"] > 0 and phases["landing"]["real_mah"] > 0
    row = d["rows"][0]
    assert row["label"] == "smoke" and row["real_diff_n"] == 2
    assert abs(row["builtin_diff"] - row["real_diff_mean"]) < 1e-3
    db = tmp_path / "f.db"
    with Store(db) as store:
        (st,) = store.studies()
        before = [(r.idx, r.pair, r.repeat, r.created) for r in store.fidelity_runs(st.id)]
    assert sorted(x[:3] for x in before) == [(0, "builtin", 0), (0, "real", 0), (0, "real", 1)]

    again = _fidelity(tmp_path, *args)
    assert again.returncode == 2 and "already exists" in again.stderr and len(again.stderr.splitlines()) == 1

    resumed = _fidelity(tmp_path, *args, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "[fidelity" not in resumed.stderr                 # nothing flown
    assert json.loads(resumed.stdout)["a"] == d["a"]
    with Store(db) as store:
        assert [(r.idx, r.pair, r.repeat, r.created) for r in store.fidelity_runs(st.id)] == before

    more = _fidelity(tmp_path, *args[:-1], "3", "--resume")   # one more real repeat: only that is flown
    assert more.returncode == 0, more.stderr[-3000:]
    assert more.stderr.count("[fidelity") == 1 and "real 3/3" in more.stderr
    assert json.loads(more.stdout)["real_flights"] == 3
    assert not sitl_processes(under=str(tmp_path))


def test_a_retuned_px4_like_shows_in_b_only_and_the_ranks_over_sampled_inputs(tmp_path):
    r = _fidelity(tmp_path, "--scenario", "scenarios/paper.yaml", "--sample", "3", "--seed", "1",
                  "--real-a", "builtin:arducopter", "--real-b", "builtin:px4?MPC_XY_CRUISE=3&MPC_Z_V_AUTO_UP=1.5",
                  "--repeats", "1")
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout)
    assert d["inputs"] == 3 and [row["key"] for row in d["rows"]] == [f"sample:paper:1:{i}" for i in range(3)]
    assert d["a"]["n"] == 3 and d["a"]["max_abs_energy_err_pct"] < JITTER_PCT
    b = d["b"]
    assert b["n"] == 3 and b["median_abs_energy_err_pct"] > 1.0          # slower climbs and legs: B differs
    assert b["median_abs_flight_time_err_pct"] > 1.0
    # a slower PX4-like flies longer: the built-in is the faster side, so its flight time error is negative
    assert b["median_flight_time_err_pct"] < 0.0
    share = sum(p["share_of_gap_pct"] for p in b["phases"].values())
    assert share == pytest.approx(100.0 * (sum(row["b"]["builtin_mah"] for row in d["rows"])
                                           - sum(row["b"]["real_mah_mean"] for row in d["rows"]))
                                  / sum(row["b"]["real_mah_mean"] for row in d["rows"]), abs=0.05)
    assert d["diff_n"] == 3 and -1.0 <= d["diff_spearman"] <= 1.0
    # the same inputs a random campaign with seed 1 flies first
    from harness.campaigns.space import InputSpace
    paper = load_scenario(REPO / "scenarios" / "paper.yaml")
    space = InputSpace.from_scenario(paper)
    rng = np.random.default_rng(1)
    with Store(tmp_path / "f.db") as store:
        (st,) = store.studies()
        for fi in store.study_inputs(st.id):
            assert fi.input == space.decode(space.sample_vector(rng))

    out = tmp_path / "report"
    rep = _cli("report", str(tmp_path / "f.db"), "--out", str(out))
    assert rep.returncode == 0, rep.stderr[-3000:]
    md = (out / "report.md").read_text()
    assert "Fidelity: the built-ins against the real autopilots" in md and "Spearman" in md
    assert "| B | hold |" in md
    figs = list(out.glob("fidelity_*.png"))
    assert len(figs) == 1 and figs[0].stat().st_size > 10_000


def test_inputs_from_a_campaign_database_and_more_inputs_on_resume(tmp_path):
    camp = tmp_path / "camp.db"
    s = _cli("search", "--scenario", "scenarios/paper.yaml", "--algorithm", "random", "--iterations", "2",
             "--seed", "4", "--db", str(camp), "--workers", "1", "--no-confirm", "--instance-base", BASE,
             "--instances-per-worker", "10", "--json")
    assert s.returncode == 0, s.stderr[-3000:]
    args = ("--from-db", str(camp), "--real-a", "builtin:arducopter", "--real-b", "builtin:px4", "--repeats", "1")
    r = _fidelity(tmp_path, *args)
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout)
    assert [row["label"] for row in d["rows"]] == ["paper-random-seed4 #0", "paper-random-seed4 #1"]
    with Store(camp) as store:
        stored = [se.evaluation for se in store.evaluations(1)]
    for row, ev in zip(d["rows"], stored):        # the campaign's own flights are what the built-in side repeats
        assert row["a"]["builtin_mah"] == pytest.approx(ev.a.consumed_mah, rel=1e-3)
        assert row["b"]["builtin_mah"] == pytest.approx(ev.b.consumed_mah, rel=1e-3)
    # resumed with one sampled input more (the campaign's first input, under another key): only it is flown,
    # and the deterministic built-in flies it exactly as before
    more = _fidelity(tmp_path, *args, "--scenario", "scenarios/paper.yaml", "--sample", "1", "--seed", "4",
                     "--resume")
    assert more.returncode == 0, more.stderr[-3000:]
    assert more.stderr.count("[fidelity") == 2          # its built-in and its one real flight
    m = json.loads(more.stdout)
    assert [row["key"] for row in m["rows"]][-1] == "sample:paper:4:0" and m["inputs"] == 3
    assert m["rows"][2]["a"]["builtin_mah"] == pytest.approx(m["rows"][0]["a"]["builtin_mah"], rel=1e-4)
    assert m["rows"][:2] == d["rows"]


def test_bad_input_is_one_line_naming_the_flag_or_field(tmp_path):
    cases = [
        (("--scenario", "scenarios/smoke.yaml", "--real-a", "builtin:arducopter", "--real-b", "builtin:arducopter"),
         "--real-b: builtin:arducopter is of family arducopter, not px4"),
        (("--scenario", "scenarios/smoke.yaml", "--sample", "2", "--real-a", "builtin:arducopter",
          "--real-b", "builtin:px4"), "scenarios/smoke.yaml: space: missing"),
        (("--scenario", "scenarios/fig3.yaml", "--mission", "nope", "--real-a", "builtin:arducopter",
          "--real-b", "builtin:px4"), "no mission named 'nope'"),
        (("--scenario", "scenarios/smoke.yaml", "--repeats", "0", "--real-a", "builtin:arducopter",
          "--real-b", "builtin:px4"), "--repeats: must be at least 1"),
        (("--scenario", "scenarios/smoke.yaml", "--real-a", "px4:/no/such/build", "--real-b", "builtin:px4"),
         "--real-a:"),
        (("--real-a", "builtin:arducopter", "--real-b", "builtin:px4"), "--scenario: missing"),
        (("--scenario", "scenarios/smoke.yaml", "--seed", "3", "--real-a", "builtin:arducopter",
          "--real-b", "builtin:px4"), "--seed: only with --sample"),
        (("--scenario", "scenarios/smoke.yaml", "--from-db", str(tmp_path / "none.db"), "--real-a",
          "builtin:arducopter", "--real-b", "builtin:px4"), "no such results store"),
    ]
    for args, expect in cases:
        r = _fidelity(tmp_path, *args, json_out=False)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0], (args, r.stderr)
    assert not (tmp_path / "f.db").exists()          # nothing was created for bad input


def test_an_existing_store_gains_the_tables_and_keeps_its_data(tmp_path):
    from harness.campaigns import store as store_mod

    db = tmp_path / "old.db"
    con = sqlite3.connect(db)                         # a store as an earlier cpsdiff wrote it
    for stmt in filter(str.strip, store_mod._SCHEMA.split(";")):
        con.execute(stmt)
    con.execute(store_mod._CONFIRMATIONS)
    con.execute("INSERT INTO meta VALUES ('schema_version', '1'), ('created', 'then')")
    con.execute("INSERT INTO campaigns (name, scenario, algorithm, seed, params, created, status) VALUES "
                "('old', '', 'random', '1', '{}', 'then', 'done')")
    con.commit()
    con.close()
    with Store(db) as store:
        assert [c.name for c in store.campaigns()] == ["old"]
        assert store.studies() == [] and store.promotions(1) == []
        assert store.schema_version == 1
    tables = {r[0] for r in sqlite3.connect(db).execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert {"campaigns", "evaluations", "confirmations", "fidelity_studies", "fidelity_inputs", "fidelity_runs",
            "promotions"} <= tables
    with Store(db) as store:                         # opening again changes nothing
        assert [c.name for c in store.campaigns()] == ["old"]


# -- the real autopilots ------------------------------------------------------------------------------
def loaded_machine_paper(tmp_path: Path) -> Path:
    """scenarios/paper.yaml with the set-up and stall watchdogs relaxed: a real ArduCopter's 45 s settle
    runs below real time on a loaded 2-core machine (the limits end stuck runs; they change no flight)."""
    sc = tmp_path / "paper.yaml"
    sc.write_text((REPO / "scenarios" / "paper.yaml").read_text()
                  + "\nbudgets: {setup_s: 300, stall_s: 60, wall_time_s: 1800}\n")
    return sc


@need_real
def test_real_pair_a_paper_input_two_flights(tmp_path):
    """One sampled input flown twice on the real pair (the README's fidelity line, which the docs test runs,
    samples more; the Diff correlation over several inputs is tested on the built-ins above)."""
    r = _cli("fidelity", "--scenario", str(loaded_machine_paper(tmp_path)), "--sample", "1", "--seed", "1",
             "--real-a", f"arducopter:{ARDUCOPTER}", "--real-b", f"px4:{PX4}", "--repeats", "2", "--workers", "2",
             "--db", str(tmp_path / "real.db"), "--instance-base", REAL_BASE, "--json", timeout=3000.0)
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout)
    assert d["real_flights"] == 2 and d["builtin_flights"] == 1
    for row in d["rows"]:
        for side in ("a", "b"):
            assert row[side]["builtin_status"] == "ok" and row[side]["real_statuses"] == ["ok", "ok"], row
        assert row["real_diff_n"] == 2 and row["real_diff_std"] is not None
    a, b = d["a"], d["b"]
    assert a["n"] == 1 and b["n"] == 1
    # bands, not figures: the ArduCopter-like within a few % of ArduCopter (1.3 % median measured); the
    # PX4-like within 30 % of PX4 (11 % below, before the gap work); the real flights' own spread small
    assert a["max_abs_energy_err_pct"] < 10.0, a
    assert b["max_abs_energy_err_pct"] < 30.0, b
    for f in (a, b):
        assert f["real_spread_max_pct"] is not None and f["real_spread_max_pct"] < 5.0, f
        assert abs(f["median_flight_time_err_pct"]) < 40.0
        assert f["phases"]["takeoff"]["real_mah"] > 0 and f["phases"]["landing"]["real_mah"] > 0
    assert d["diff_n"] == 1
    assert not real_processes(str(tmp_path))


def test_bench_best_real_diff_reached_by_a_time():
    from harness.benchmarks.fidelity import best_by

    events = [(10.0, 0.20), (30.0, 0.50), (20.0, 0.30)]
    assert best_by(events, 5.0) is None
    assert best_by(events, 10.0) == 0.20
    assert best_by(events, 25.0) == 0.30
    assert best_by(events, math.inf) == 0.50
