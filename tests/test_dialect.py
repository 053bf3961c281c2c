"""Family dialects: a LAND in place is sent to ArduPilot as its own "land here" (0, 0).

ArduPilot's LAND with a position first flies there and descends once it counts as reached, which
varies run to run by up to 2.5 s even when the position is where the vehicle already is (real
ArduCopter, smoke.yaml: 300.6-312.7 mAh over five flights, 0.15 mAh spread sent as "here").
Unit tests of the rule, then one upload and read-back through the built-in ArduCopter-like.
"""
from __future__ import annotations

import os

import pytest

from harness.config import load_scenario
from harness.families.arducopter import ARDUPILOT
from harness.families.px4 import PX4
from harness.model import Command, MissionItem
from harness.station.gcs import items_from_download, mission_messages
from tests.support import ENABLE_HINT, REPO, real_autopilot

SMOKE = load_scenario(os.path.join(REPO, "scenarios", "smoke.yaml"))
ARDUCOPTER = real_autopilot("arducopter")
HOME = SMOKE.home
WP = (40.4224695, -86.9322)
IN_PLACE = (MissionItem(Command.TAKEOFF, HOME.lat_deg, HOME.lon_deg, 10.0),
            MissionItem(Command.WAYPOINT, WP[0], WP[1], 10.0, param1=2.0),
            MissionItem(Command.LAND, WP[0], WP[1], 0.0))


def _wire(items, dialect):
    return [(m.command, m.x, m.y) for m in mission_messages(items, HOME, dialect)]


def test_a_land_in_place_goes_to_ardupilot_as_here_and_reads_back_where_it_lands():
    wire = _wire(IN_PLACE, ARDUPILOT)
    assert wire[-1] == (int(Command.LAND), 0, 0)
    assert wire[2] == (int(Command.WAYPOINT), round(WP[0] * 1e7), round(WP[1] * 1e7))   # home is item 0
    back = items_from_download(mission_messages(IN_PLACE, HOME, ARDUPILOT), ARDUPILOT, HOME)
    assert (back[-1].lat_deg, back[-1].lon_deg) == pytest.approx(WP, abs=1e-7)
    assert [it.command for it in back] == [it.command for it in IN_PLACE]
    held = ARDUPILOT.held_mission(IN_PLACE)
    assert (held[-1].lat_deg, held[-1].lon_deg) == pytest.approx(WP, abs=1e-7)


def test_px4_keeps_the_land_position():
    assert _wire(IN_PLACE, PX4)[-1] == (int(Command.LAND), round(WP[0] * 1e7), round(WP[1] * 1e7))
    assert PX4.held_mission(IN_PLACE)[-1] == PX4.held(IN_PLACE[-1])


@pytest.mark.parametrize("items, why", [
    (IN_PLACE[:2] + (MissionItem(Command.LAND, WP[0] + 1e-4, WP[1], 0.0),), "elsewhere: fly there, then land"),
    (IN_PLACE[:2] + (MissionItem(Command.RETURN_TO_LAUNCH), MissionItem(Command.LAND, HOME.lat_deg, HOME.lon_deg)),
     "after RTL no item says where the vehicle is"),
])
def test_a_land_anywhere_else_keeps_its_position(items, why):
    last = items[-1]
    assert _wire(items, ARDUPILOT)[-1] == (int(Command.LAND), round(last.lat_deg * 1e7), round(last.lon_deg * 1e7)), why


def test_a_land_given_as_here_reads_back_at_the_position_before_it():
    here = IN_PLACE[:2] + (MissionItem(Command.LAND),)
    assert _wire(here, ARDUPILOT)[-1] == (int(Command.LAND), 0, 0)
    assert ARDUPILOT.held_mission(here) == ARDUPILOT.held_mission(IN_PLACE)


# Holds a search proposes: a CMA-ES campaign (paper.yaml, seed 8) asked for a LOITER_TIME of
# 4.9999999941438595 s, which the wire's float32 carries as 5.0 and ArduPilot keeps as 5 (a
# read-back check that truncated the double expected 4 and stored the evaluation as `error`).
HOLDS = (MissionItem(Command.TAKEOFF, HOME.lat_deg, HOME.lon_deg, 10.0),
         MissionItem(Command.LOITER_TIME, WP[0], WP[1], 10.0, param1=4.9999999941438595),
         MissionItem(Command.WAYPOINT, HOME.lat_deg, WP[1], 10.0, param1=2.9999),
         MissionItem(Command.WAYPOINT, WP[0], HOME.lon_deg, 10.0, param1=0.99999999999),
         MissionItem(Command.LAND, WP[0], HOME.lon_deg, 0.0))


def test_ardupilot_keeps_whole_seconds_of_the_float32_the_wire_carries():
    held = [it.param1 for it in ARDUPILOT.held_mission(HOLDS)[1:4]]
    assert held == [5.0, 2.0, 1.0]
    assert [it.param1 for it in PX4.held_mission(HOLDS)[1:4]] == pytest.approx([5.0, 2.9999, 1.0], abs=1e-6)


def _read_back(spec: str, instance: int, items, log_dir) -> tuple[list, tuple[MissionItem, ...]]:
    """Upload `items` to the autopilot of `spec`, then its raw download and the verified held mission."""
    from harness.flying.launch import launch, parse_spec
    from harness.station.gcs import GroundStation
    from harness.station.link import Link

    link = Link()
    launched = launch(parse_spec(spec), instance, link.address[1], 0, HOME, None, str(log_dir))
    try:
        g = GroundStation(link, clock=launched.clock, events=launched.events)
        g.connect(60.0)
        g.request_streams()
        g.wait_ready()
        g.upload(items, HOME)
        return g.download(), g.verify(items, HOME)
    finally:
        launched.stop()
        link.close()


def test_the_builtin_arducopter_holds_a_land_in_place_as_here(tmp_path):
    raw, held = _read_back("builtin:arducopter", 30, IN_PLACE, tmp_path / "log")
    assert (raw[-1].command, raw[-1].x, raw[-1].y) == (int(Command.LAND), 0, 0)
    assert held == ARDUPILOT.held_mission(IN_PLACE)



@pytest.mark.parametrize("spec", ["builtin:arducopter",
                                  pytest.param(f"arducopter:{ARDUCOPTER}", id="real-arducopter", marks=pytest.mark.skipif(
                                      not ARDUCOPTER, reason=ENABLE_HINT))])
def test_holds_just_under_a_second_read_back_as_the_autopilot_keeps_them(tmp_path, spec):
    """verify() accepts what ArduCopter stores of holds a hair under whole seconds (whole seconds of their float32)."""
    raw, held = _read_back(spec, 31, HOLDS, tmp_path / "log")
    assert [m.param1 for m in raw[2:5]] == [5.0, 2.0, 1.0]      # seq 0 is home

    def modelled(items):        # what Dialect.held models (real ArduCopter also fills LOITER_TIME's param3, LAND's param4)
        return [(int(i.command), i.lat_deg, i.lon_deg, i.alt_m, i.param1) for i in items]
    assert modelled(held) == modelled(ARDUPILOT.held_mission(HOLDS))
