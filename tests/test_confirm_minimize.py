"""Confirmation (re-flying findings) and minimisation (ddmin to the critical sub-mission).

Through real flights: one short mission of scenarios/paper.yaml (TAKEOFF, WAYPOINT, LOITER_TIME,
LAND) is flown by the built-in autopilots and stored as a campaign's evaluation; it is confirmed
(2 re-flights: with the deterministic built-ins the Diff repeats, spread 0 up to JITTER below) and then
minimised (ddmin over its two middle items: at most three candidate flights). The ddmin algorithm
and the sub-mission rules are checked without flights.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from harness.campaigns import confirm
from harness.cli import main
from harness.config import load_scenario
from harness.flying.executor import FlightSetup, Job
from harness.flying.launch import InstancePool
from harness.campaigns.minimize import ddmin, minimize, rebuild, sub_mission
from harness.station.missionfile import load_mission
from harness.model import Command, Home, Input, Mission, MissionItem
from harness.campaigns.store import Store

REPO = Path(__file__).resolve().parents[1]
PAPER = load_scenario(REPO / "scenarios" / "paper.yaml")
HOME = PAPER.home
BASE = 420
# The built-ins fly bit-identically, but the ground station ends a flight when it sees the vehicle
# disarmed, checking every 50 ms of pumping (harness/station/gcs.py wait_for): now and then one more
# SERVO_OUTPUT_RAW sample after the disarm is integrated (about 0.02 mAh of ~500), which moves the
# Diff by < 1e-4. In a 25-campaign study 3 of 109 findings re-flew with that jitter (<= 6.7e-5).
JITTER = 2e-4

LAT, LON = HOME.lat_deg, HOME.lon_deg
MISSION = Mission((MissionItem(Command.TAKEOFF, LAT, LON, 6.0),
                   MissionItem(Command.WAYPOINT, LAT + 0.00012, LON, 6.0, param1=0.0),
                   MissionItem(Command.LOITER_TIME, LAT + 0.00012, LON + 0.00012, 8.0, param1=2.0),
                   MissionItem(Command.LAND, LAT + 0.00012, LON + 0.00012, 0.0)))


# -- without flights -----------------------------------------------------------------------------
def test_ddmin_finds_a_one_minimal_subset():
    seen = []

    def needs_2_and_5(s):
        seen.append(s)
        return {2, 5} <= set(s)

    assert ddmin(range(8), needs_2_and_5) == (2, 5)
    assert ddmin([1, 2, 3, 4], lambda s: 3 in s) == (3,)
    assert ddmin([1, 2, 3, 4], lambda s: True) == ()           # the bare TAKEOFF + LAND is tried last
    assert ddmin([7], lambda s: bool(s)) == (7,)
    assert ddmin([], lambda s: True) == ()


def test_sub_missions_stay_valid_takeoff_land_sequences():
    sub = sub_mission(MISSION, [1], HOME)                      # drop the LOITER_TIME before LAND
    assert [it.command for it in sub.items] == [Command.TAKEOFF, Command.WAYPOINT, Command.LAND]
    assert (sub.items[-1].lat_deg, sub.items[-1].lon_deg) == (MISSION.items[1].lat_deg, MISSION.items[1].lon_deg)
    bare = sub_mission(MISSION, [], HOME)                      # LAND where TAKEOFF was
    assert [it.command for it in bare.items] == [Command.TAKEOFF, Command.LAND]
    assert (bare.items[1].lat_deg, bare.items[1].lon_deg) == (LAT, LON)
    two = (MissionItem(Command.TAKEOFF, LAT, LON, 5.0), MissionItem(Command.LAND, LAT, LON),
           MissionItem(Command.TAKEOFF, LAT, LON, 5.0), MissionItem(Command.LAND, LAT, LON))
    assert rebuild(two, HOME) is not None
    assert rebuild(two[:1] + two[2:], HOME) is None             # TAKEOFF while airborne
    assert rebuild(two[:3], HOME) is None                       # ends in the air
    assert rebuild((MissionItem(Command.WAYPOINT, LAT, LON, 5.0),) + two[1:2], HOME) is None


def test_confirm_is_idempotent_and_bad_ids_are_one_line(tmp_path, capsys):
    from harness.model import Evaluation, RunResult, Status

    db = tmp_path / "s.db"
    with Store(db) as st:
        c = st.create_campaign("c", PAPER.text, "random", 1)
        ok = RunResult(status=Status.OK, consumed_mah=100.0)
        st.add_evaluation(c.id, 0, Evaluation(Input(MISSION), ok, RunResult(status=Status.OK, consumed_mah=150.0)))
        for r in range(2):
            st.add_confirmation(c.id, 0, r, Evaluation(Input(MISSION), ok,
                                                       RunResult(status=Status.OK, consumed_mah=140.0 + 20 * r)))

    class NoFlights:
        def map(self, jobs):
            raise AssertionError(f"nothing should be flown, got {list(jobs)}")

        def close(self):
            pass

    (f,) = confirm.confirm_campaign(db, c.id, top_k=1, repeats=2, executor=NoFlights())
    assert f.original_diff == 0.5 and f.diffs == [0.4, 0.6] and math.isclose(f.mean, 0.5)
    assert math.isclose(f.std, math.sqrt(0.02)) and (f.min, f.max) == (0.4, 0.6) and f.confirmed
    for argv, needle in ((["minimize", str(db), "--evaluation", "c:9"], "no evaluation 9"),
                         (["minimize", str(db), "--evaluation", "nope:0"], "no campaign 'nope'"),
                         (["minimize", str(db), "--evaluation", "0", "--share", "0"], "--share"),
                         (["confirm", str(db), "--campaign", "zzz"], "no campaign"),
                         (["minimize", str(tmp_path / "none.db"), "--evaluation", "0"], "no such results store")):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and needle in err, (argv, err)


# -- through real flights ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    db = tmp_path_factory.mktemp("cm") / "found.db"
    with Store(db) as st:
        c = st.create_campaign("found", PAPER.text, "random", 1)
        d = st.run_dir(c.id, 0, "a").parent
        ev = FlightSetup.from_scenario(PAPER).fly(Job(0, Input(MISSION), str(d)), InstancePool(BASE, 40))
        assert ev.diff is not None, (ev.a.reason, ev.b.reason)
        st.add_evaluation(c.id, 0, ev)
    return db, c.id, ev


def test_confirmation_of_the_deterministic_builtins_has_zero_spread(flown):
    db, cid, ev = flown
    lines = []
    (f,) = confirm.confirm_campaign(db, cid, top_k=1, repeats=2, workers=2, instance_base=BASE, progress=lines.append)
    assert f.repeats == 2 and f.failed == 0 and len(lines) == 2
    assert all(abs(d - ev.diff) <= JITTER for d in f.diffs) and f.std <= JITTER
    assert f.min <= f.mean <= f.max and f.max - f.min <= JITTER
    with Store(db) as st:
        rows = st.confirmations(cid)
        assert [(r.idx, r.repeat) for r in rows] == [(0, 0), (0, 1)]
        assert all(r.evaluation.a.consumed_mah == ev.a.consumed_mah for r in rows)


def test_minimize_keeps_the_share_with_a_valid_shorter_mission(flown, tmp_path):
    db, cid, ev = flown
    steps = []
    r = minimize(db, f"{cid}:0", 0.9, instance_base=BASE, out=tmp_path, log=steps.append)
    items = r.mission.items
    assert items[0].command == Command.TAKEOFF and items[-1].command == Command.LAND
    assert len(items) <= len(MISSION) and rebuild(items, HOME) is not None
    assert r.evaluation.diff is not None and r.evaluation.diff >= 0.9 * ev.diff
    assert r.original_diff == ev.diff and 1 <= r.flights <= 3 and len(steps) == r.flights + 1
    with Store(db) as st:
        c = st.campaign(r.campaign)
        assert c.algorithm == "minimize" and c.status == "done" and c.params["source_idx"] == 0
        (se,) = st.evaluations(c.id)
        assert se.diff == r.evaluation.diff and se.evaluation.input.mission.items == items
    for p in r.files:
        mission, home = load_mission(p)
        assert [it.command for it in mission.items] == [it.command for it in items]
        assert home == Home(HOME.lat_deg, HOME.lon_deg, HOME.alt_m)


def test_search_confirm_top_and_repeats_override_the_scenario(tmp_path, capsys):
    """`--confirm-top K --confirm-repeats R` re-fly K findings R times whatever the scenario's search.confirm says."""
    import json

    rc = main(["search", "--scenario", str(REPO / "scenarios" / "paper.yaml"), "--algorithm", "random",
               "--iterations", "2", "--seed", "5", "--db", str(tmp_path / "c.db"), "--workers", "2",
               "--instance-base", str(BASE), "--confirm-top", "1", "--confirm-repeats", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert [len(f["statuses"]) for f in out["confirmation"]] == [1]       # the scenario says 3 x 3
    assert main(["search", "--scenario", str(REPO / "scenarios" / "paper.yaml"), "--db", str(tmp_path / "d.db"),
                 "--confirm-repeats", "0"]) == 2
    assert "--confirm-repeats: must be at least 1, got 0" in capsys.readouterr().err
