"""Scenario YAML: defaults, the shipped scenarios, mission building, fence checks, one-line errors."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from aircraft.geo import ned_from_geodetic
from harness.config import (PAPER_HOME, FixedGrammar, Scenario, StateMachineGrammar, field_paths, hover_item,
                            load_scenario, load_scenario_text)
from harness.station.energy import EnergyModel
from harness.errors import InputError
from harness.model import Command, Mission, MissionItem

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"


def test_empty_file_is_all_defaults():
    sc = load_scenario_text("", "empty.yaml")
    assert sc.name == "empty"
    assert sc.home == PAPER_HOME
    assert sc.controllers.a == "builtin:arducopter" and sc.controllers.b == "builtin:px4"
    assert sc.energy == EnergyModel()
    assert sc.budgets.sim_time_s == "auto"
    assert sc.space is None and sc.missions == {}
    assert sc.search.ar.k == 30 and sc.search.confirm.top_k == 3 and sc.search.confirm.repeats == 3
    assert sc.search_seed == sc.seed == 0


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_load_and_their_missions_fit_their_fences(path):
    sc = load_scenario(path)
    assert sc.name == path.stem and sc.source == str(path)
    if "../" in path.read_text().split("controllers:", 1)[-1].split("\n\n", 1)[0]:
        # paths in a scenario are read against its folder: the stored text names them absolute, and says so
        assert sc.text.startswith(f"# {path.name} with its SPECs' paths read against its folder\n")
        assert all(os.path.isabs(spec.split(":", 1)[1].split("?")[0]) for spec in (sc.controllers.a, sc.controllers.b))
    else:
        assert sc.text == path.read_text()
    for name in sc.missions:
        m = sc.mission(name)
        assert sc.fence_contains(m) is None, name
        assert m.items[0].command == Command.TAKEOFF and m.items[-1].command == Command.LAND
        assert sc.sim_time_budget(m) > 0


def test_paper_scenario_is_the_papers_space():
    sc = load_scenario(SCENARIOS / "paper.yaml")
    assert sc.fence.lat_deg.as_tuple() == (40.4220, 40.4224)
    assert sc.fence.lon_deg.as_tuple() == (-86.9325, -86.9319)
    assert sc.fence.alt_m.as_tuple() == (5.0, 20.0)
    g = sc.space.grammar
    assert isinstance(g, FixedGrammar) and g.lengths == (6, 6)
    assert g.positions[0] == ("TAKEOFF",) and g.positions[-1] == ("LAND",)
    assert all(p == ("WAYPOINT", "LOITER_TIME") for p in g.positions[1:-1])
    assert sc.space.delay_s.as_tuple() == (0.0, 5.0)
    assert sc.space.wind is None and sc.space.gust is None
    assert sc.fence.point_outside(sc.home.lat_deg, sc.home.lon_deg, None) is None


def test_grammar_and_wind_scenarios():
    g = load_scenario(SCENARIOS / "grammar.yaml").space.grammar
    assert isinstance(g, StateMachineGrammar) and g.lengths == (3, 12) and g.weights["HOVER"] == 1.0
    w = load_scenario(SCENARIOS / "wind.yaml").space
    assert w.wind.speed_mps.as_tuple() == (0.0, 8.0) and w.gust.start_s.as_tuple() == (5.0, 60.0)


def test_fig3_missions_have_the_papers_shape():
    sc = load_scenario(SCENARIOS / "fig3.yaml")
    home = sc.home
    h = sc.mission("horizontal")
    n, e, _ = ned_from_geodetic(home, h.items[1].lat_deg, h.items[1].lon_deg, home.alt_m)
    assert n == pytest.approx(1000.0, abs=1e-6) and e == pytest.approx(0.0, abs=1e-6)
    assert h.items[0].alt_m == 20.0 and h.items[1].alt_m == 20.0
    z = sc.mission("zigzag")
    legs = [ned_from_geodetic(home, it.lat_deg, it.lon_deg, home.alt_m)[:2] for it in z.items[1:-1]]
    assert len(legs) == 6
    assert [round(x) for x, _ in legs] == [100, 200, 300, 400, 500, 600]
    assert [round(y) for _, y in legs] == [-50, 50, -50, 50, -50, 50]
    assert all(it.alt_m == 20.0 for it in z.items[1:-1])  # altitude carries over
    land = z.items[-1]
    assert (land.lat_deg, land.lon_deg) == (z.items[-2].lat_deg, z.items[-2].lon_deg)  # lands in place
    with pytest.raises(InputError, match=r"fig3.yaml: missions: no mission named 'nope' \(known: horizontal, zigzag\)"):
        sc.mission("nope")


def test_hover_becomes_a_waypoint_with_hold_at_the_previous_position():
    sc = load_scenario_text("""
missions:
  m:
    - {command: TAKEOFF, alt: 12}
    - {command: hover, time: 3}
    - {command: WAYPOINT, lat: 40.4223, lon: -86.9321, hold: 1.5}
    - {command: HOVER, time: 2}
    - {command: CHANGE_SPEED, speed: 4}
    - {command: LOITER_TIME, north: 5, east: 5, alt: 15, time: 4}
    - {command: RTL}
""", "h.yaml")
    m = sc.mission("m")
    assert [it.command for it in m.items] == [22, 16, 16, 16, 178, 19, 20]
    assert m.items[1] == MissionItem(Command.WAYPOINT, PAPER_HOME.lat_deg, PAPER_HOME.lon_deg, 12.0, param1=3.0)
    assert m.items[3] == MissionItem(Command.WAYPOINT, 40.4223, -86.9321, 12.0, param1=2.0)
    assert m.items[3] == hover_item(m.items[2], 2.0)
    assert m.items[4].param2 == 4.0 and m.items[5].param1 == 4.0 and m.items[5].alt_m == 15.0


def test_fence_contains_reports_the_first_offending_item():
    sc = load_scenario(SCENARIOS / "paper.yaml")
    inside = Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0),
                      MissionItem(Command.WAYPOINT, 40.4224, -86.9319, 20.0),  # on the edge counts as inside
                      MissionItem(Command.LAND, 0.0, 0.0, 0.0)))
    assert sc.fence_contains(inside) is None
    north = Mission(inside.items[:1] + (MissionItem(Command.WAYPOINT, 40.4230, -86.9322, 10.0),))
    assert sc.fence_contains(north) == "item 1 (WAYPOINT): lat 40.4230000 is outside fence.lat_deg [40.4220000, 40.4224000]"
    high = Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 25.0),))
    assert "item 0 (TAKEOFF): alt 25 m is outside fence.alt_m [5, 20]" == sc.fence_contains(high)


def test_conversion_to_run_time_budgets_and_fence():
    sc = load_scenario(SCENARIOS / "smoke.yaml")
    m = sc.mission("smoke")
    b = sc.budgets.to_watchdog(m, sc.home)
    assert b.wall_time_s == 120 and b.sim_time_s == pytest.approx(sc.sim_time_budget(m))
    f = sc.fence.to_watchdog()
    assert f.lat_deg == (40.4220, 40.4226) and f.alt_m == (5.0, 20.0)
    fixed = load_scenario_text("budgets: {sim_time_s: 90}")
    assert fixed.sim_time_budget(m) == 90.0


M = "missions: {m: [{command: TAKEOFF, alt: 10}, "       # the start of a mission, for the cases below


def bad(text: str) -> str:
    with pytest.raises(InputError) as info:
        load_scenario_text(text, "scenarios/x.yaml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("scenarios/x.yaml")
    return msg


@pytest.mark.parametrize("text, expect", [
    ("fence: {lat_deg: [40.5, 40.4]}", "scenarios/x.yaml: fence.lat_deg: min 40.5 is above max 40.4"),
    ("fence: {lat_deg: [40.4, 95]}", "fence.lat_deg: [40.4, 95] is outside the allowed [-90, 90]"),
    ("fence: {lat: [40.4, 40.5]}", "fence.lat: unknown key (known: lat_deg, lon_deg, alt_m)"),
    ("fance: {}", "scenarios/x.yaml: fance: unknown key"),
    ("budgets: {wall_time_s: fast}", "budgets.wall_time_s: expected a number, got 'fast'"),
    ("budgets: {wall_time_s: 1e3}", "budgets.wall_time_s: expected a number, got '1e3' (YAML reads it as text"),
    ("budgets: {wall_time_s: 1e3}", "got '1e3' (YAML reads it as text: write 1.0e+3)"),
    ("budgets: {wall_time_s: 1.0e3}", "got '1.0e3' (YAML reads it as text: write 1.0e+3)"),
    ("budgets: {wall_time_s: -2.5E3}", "got '-2.5E3' (YAML reads it as text: write -2.5e+3)"),
    ("budgets: {wall_time_s: '30'}", "got '30' (YAML reads it as text: write the number without quotes)"),
    ("budgets: {wall_time_s: 1.0e400}", "budgets.wall_time_s: expected a number, got '1.0e400' (not a finite number)"),
    ("budgets: {wall_time_s: 1.0e+400}", "budgets.wall_time_s: must be finite, got inf"),
    ("budgets: {wall_time_s: 1" + "0" * 400 + "}", "budgets.wall_time_s: 1000000"),
    ("seed: 1" + "0" * 5000, "scenarios/x.yaml: yaml: a number has more than 4300 digits"),
    ("seed: " + "[" * 100_000, "scenarios/x.yaml: yaml: nested too deeply"),
    ("seed: " + "[" * 60 + "]" * 60, "seed: expected an integer, got [[[["),
    ("seed: " + "[" * 65 + "]" * 65, "scenarios/x.yaml: yaml: nested too deeply (more than 64 levels"),
    ("seed:\n" + "".join(" " * (i + 1) + "- \n" for i in range(100)), "yaml: nested too deeply"),
    ("seed: 9223372036854775808", "seed: 9223372036854775808 is too large (a seed is a whole number 0 .. 2**63 - 1)"),
    ("seed: -1", "seed: -1 is negative"),
    ("search: {seed: 9223372036854775808}", "search.seed: 9223372036854775808 is too large"),
    ("budgets: {wall_time_s: -1}", "budgets.wall_time_s: must be positive, got -1"),
    ("budgets: {sim_time_s: soon}", "budgets.sim_time_s: expected a number or 'auto', got 'soon'"),
    ("budgets: {tilt_max_deg: 200}", "budgets.tilt_max_deg: must be in (0, 180]"),
    ("seed: true", "seed: expected an integer, got true"),
    ("energy: {pwm_min: 2000, pwm_max: 1000}", "energy.pwm_max: 1000 must be above pwm_min 2000"),
    ("energy: {motors: 4, channels: [1, 2]}", "energy.channels: 2 channels given for 4 motors"),
    ("home: {lat: 40.4, lon: -86.9}", "home.alt: missing"),
    ("home: {lat: 140.4, lon: -86.9, alt: 0}", "home.lat: 140.4 is outside [-90, 90]"),
    ("controllers: {a: ''}", "controllers.a: '' is not a SPEC"),
    ("controllers: {b: 'builtin:betaflight'}", "controllers.b: unknown built-in 'betaflight'"),
    ("space: {delay_s: [1, 0]}", "space.delay_s: min 1 is above max 0"),
    ("space: {}", "fence.lat_deg: required when a search space is given"),
    ("fence: {lat_deg: [1, 2], lon_deg: [1, 2], alt_m: [5, 20]}\nspace: {}",
     "home: the home position is outside the fence: lat 40.4222000 is outside fence.lat_deg"),
    ("space: {grammar: {kind: tree}}", "space.grammar.kind: expected 'fixed' or 'state_machine', got 'tree'"),
    ("space: {grammar: {kind: state_machine, min_length: 5, max_length: 4}}", "space.grammar.max_length: 4 is below min_length 5"),
    ("space: {grammar: {kind: state_machine, weights: {JUMP: 1}}}", "space.grammar.weights.JUMP: unknown command"),
    ("space: {grammar: {kind: state_machine, land_probability: 1.5}}", "space.grammar.land_probability: must be a probability"),
    ("space: {grammar: {kind: fixed, positions: [[WAYPOINT], [LAND]]}}", "space.grammar.positions[0]: a mission starts on the ground"),
    ("space: {grammar: {kind: fixed, positions: [[TAKEOFF], [FLIP], [LAND]]}}", "space.grammar.positions[1]: unknown command 'FLIP'"),
    ("space: {grammar: fixed, wind: {speed_mps: [0, 80]}}", "space.wind.speed_mps: [0, 80] is outside the allowed [0, 30]"),
    ("space: {gust: {duration_s: [a, 2]}}", "space.gust.duration_s: expected a number, got 'a'"),
    ("space: {grammar: fixed, gust: {duration_s: [0, 2]}}", "space.gust.duration_s: min 0 s: a gust lasts more than 0 s"),
    ("space: {grammar: fixed, gust: {duration_s: [1, 700]}}", "space.gust.duration_s: [1, 700] is outside the allowed [0, 600]"),
    ("space: {grammar: fixed, gust: {speed_mps: [0, 31]}}", "space.gust.speed_mps: [0, 31] is outside the allowed [0, 30]"),
    ("search: {workers: 0}", "search.workers: must be at least 1, got 0"),
    ("search: {hcrr: {step: 2}}", "search.hcrr.step: must be in (0, 1]"),
    ("missions: {m: [{command: TAKEOFF}]}", "missions.m[0].alt: TAKEOFF needs an altitude"),
    ("missions: {m: [{command: JUMP}]}", "missions.m[0].command: unknown command 'JUMP'"),
    ("missions: {m: [{command: TAKEOFF, alt: 10}, {command: WAYPOINT, north: 5, speed: 3}, {command: LAND}]}",
     "missions.m[1].speed: not used by WAYPOINT"),
    ("missions: {m: [{command: TAKEOFF, alt: 10}, {command: WAYPOINT, lat: 40.4, lon: -86.9, north: 3}]}",
     "missions.m[1].north: give either lat/lon or north/east, not both"),
    ("missions: {m: [{command: WAYPOINT, north: 5, alt: 10}, {command: LAND}]}",
     "missions.m[0].command: WAYPOINT while on the ground"),
    ("missions: {m: [{command: TAKEOFF, alt: 10}, {command: WAYPOINT, north: 5}]}",
     "missions.m[1].command: the mission ends in the air"),
    ("missions: {m: [{command: TAKEOFF, alt: 10}, {command: WAYPOINT, north: 5, alt: x}]}",
     "missions.m[1].alt: expected a number, got 'x'"),
    ("missions: {m: []}", "missions.m: empty mission"),
    (M + "{command: WAYPOINT, north: 5, hold: -2}, {command: LAND}]}", "missions.m[1].hold: hold -2 s is negative"),
    (M + "{command: WAYPOINT, north: 5, hold: 3601}, {command: LAND}]}", "missions.m[1].hold: hold 3601 s is above 3600 s"),
    (M + "{command: HOVER, time: -1}, {command: LAND}]}", "missions.m[1].time: hold -1 s is negative"),
    (M + "{command: LOITER_TIME, time: 4000}, {command: LAND}]}", "missions.m[1].time: loiter time 4000 s is above"),
    (M + "{command: CHANGE_SPEED, speed: -1}, {command: LAND}]}", "missions.m[1].speed: speed -1 m/s is outside (0, 30]"),
    (M + "{command: CHANGE_SPEED, speed: 31}, {command: LAND}]}", "missions.m[1].speed: speed 31 m/s is outside (0, 30]"),
    (M + "{command: WAYPOINT, north: 5, alt: 1001}, {command: LAND}]}",
     "missions.m[1].alt: alt 1001 m is above 1000 m"),
    (M + "{command: WAYPOINT, north: 5, alt: 0}, {command: LAND}]}", "missions.m[1].alt: alt 0 m must be above 0 m"),
    (M + "{command: WAYPOINT, lat: 95, lon: 0}, {command: LAND}]}", "missions.m[1].lat: 95.0 is not a valid coordinate"),
    (M + "{command: WAYPOINT, north: 0, east: 1.0e+300}, {command: LAND}]}", "missions.m[1].east: "),
    (M + "{command: LAND}, {command: CHANGE_SPEED, speed: 3}]}", "missions.m[2].command: DO_CHANGE_SPEED after the last"),
    ("missions: {m: [{command: CHANGE_SPEED, speed: 3}, {command: TAKEOFF, alt: 10}, {command: LAND}]}",
     "missions.m[0].command: DO_CHANGE_SPEED while on the ground: a mission starts with TAKEOFF"),
    (M + "{command: HOVER, time: 1}, " * 699 + "{command: LAND}]}", "missions.m: 701 items: at most 700"),
    ("name: a\nname: b\n", "scenarios/x.yaml:2: yaml: duplicate key 'name'"),
    ("fence: [1, 2\n", "scenarios/x.yaml:2: yaml: "),
    ("- just\n- a list\n", "scenarios/x.yaml: a scenario file must be a mapping"),
    # issue 24 item 5: complex keys, grammar sizes, names
    ("name: x\n? [a, b]\n: 1\n", "scenarios/x.yaml:2: yaml: a key must be a name, not a list"),
    ("budgets: {[1, 2]: 3}", "scenarios/x.yaml:1: yaml: a key must be a name, not a list"),
    ("budgets: {{a: 1}: 3}", "scenarios/x.yaml:1: yaml: a key must be a name, not a mapping"),
    ("missions:\n  m:\n    - {? [x]: 1}\n", "scenarios/x.yaml:3: yaml: a key must be a name, not a list"),
    ("space: {grammar: {kind: state_machine, max_length: 100000}}",
     "space.grammar.max_length: 100000 is above 100, the longest mission a search space generates"),
    ("space: {grammar: {kind: state_machine, min_length: 101, max_length: 101}}", "space.grammar.max_length: 101 is above 100"),
    ("space: {grammar: {kind: fixed, positions: [[TAKEOFF]" + ", [WAYPOINT]" * 99 + ", [LAND]]}}",
     "space.grammar.positions: 101 is above 100"),
    ("name: ../../tmp/x", "scenarios/x.yaml: name: '../../tmp/x' is not a plain name"),
    ("name: /etc/x", "scenarios/x.yaml: name: '/etc/x' is not a plain name"),
    ("name: a b", "name: 'a b' is not a plain name"),
    ("name: .hidden", "name: '.hidden' is not a plain name"),
    ("name: " + "n" * 65, "name: 'nnnnnnnn"),
    ("controllers: {a: 'builtin:px4?MPC_XY_CRUISE=0'}", "controllers.a: parameter MPC_XY_CRUISE=0 is outside its range 3..20"),
    ("controllers: {b: 'builtin:arducopter?WPNAV_SPEED=-500'}", "controllers.b: parameter WPNAV_SPEED=-500 is outside"),
    ("controllers: {b: 'builtin:px4?MPC_XY_CRUISE=8&MPC_XY_CRUISE=9'}", "controllers.b: parameter MPC_XY_CRUISE is given twice"),
])
def test_bad_scenarios_give_one_line_naming_file_and_field(text, expect):
    assert expect in bad(text)


def test_docs_name_every_field():
    doc = (REPO / "docs" / "scenarios.md").read_text()
    documented = set(re.findall(r"`([a-z_<>.\[\]0-9]+)`", doc))
    missing = [p for p in field_paths() if p not in documented]
    assert not missing, f"docs/scenarios.md does not document: {missing}"


def test_altitude_ceiling_is_the_fence_when_it_has_one():
    high = "missions: {m: [{command: TAKEOFF, alt: 5000}, {command: LAND}]}"
    assert "missions.m[0].alt: alt 5000 m is above 1000 m" in bad(high)
    sc = load_scenario_text("fence: {alt_m: [0, 6000]}\n" + high, "tall.yaml")
    assert sc.mission_alt_limit is None and sc.mission("m").items[0].alt_m == 5000.0
    low = load_scenario_text("fence: {alt_m: [5, 20]}\n" + high, "low.yaml")     # fence_contains says why
    assert low.fence_contains(low.mission("m")) == "item 0 (TAKEOFF): alt 5000 m is outside fence.alt_m [5, 20]"
    assert load_scenario_text("", "open.yaml").mission_alt_limit == 1000.0


@pytest.mark.parametrize("step, item, problem", [
    ("{command: WAYPOINT, north: 0, hold: -2}", MissionItem(Command.WAYPOINT, 40.4222, -86.9322, 10.0, param1=-2.0),
     "hold -2 s is negative"),
    ("{command: LOITER_TIME, time: 4000}", MissionItem(Command.LOITER_TIME, 40.4222, -86.9322, 10.0, param1=4000.0),
     "loiter time 4000 s is above 3600 s"),
    ("{command: CHANGE_SPEED, speed: -1}", MissionItem(Command.DO_CHANGE_SPEED, param1=1, param2=-1.0, param3=-1),
     "speed -1 m/s is outside (0, 30] m/s"),
    ("{command: WAYPOINT, north: 0, alt: 2000}", MissionItem(Command.WAYPOINT, 40.4222, -86.9322, 2000.0),
     "alt 2000 m is above 1000 m"),
])
def test_scenario_missions_and_mission_files_follow_one_rule(tmp_path, step, item, problem):
    """The same mission refused the same way as a scenario's YAML steps and as a mission file."""
    from harness.station.missionfile import load_mission, save_mission
    from harness.model import Home

    yaml_msg = bad(f"missions: {{m: [{{command: TAKEOFF, alt: 10}}, {step}, {{command: LAND}}]}}")
    said = yaml_msg.split(": ", 2)[2]                     # FILE: FIELD: PROBLEM
    assert said.startswith(problem), yaml_msg
    mission = Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0), item,
                       MissionItem(Command.LAND, 40.4222, -86.9322, 0.0)))
    for ext in (".plan", ".waypoints"):
        path = tmp_path / f"m{ext}"
        save_mission(path, mission, Home(40.4222, -86.9322, 180.0))
        with pytest.raises(InputError) as info:
            load_mission(path)
        assert str(info.value).split(": ", 2)[2] == said, str(info.value)


def test_the_longest_grammar_and_plain_names_are_taken():
    """The bounds refuse only what is beyond them: a 100-item grammar loads, a file-name-safe name is kept,
    and a file without a name gets its stem made file-name-safe."""
    sc = load_scenario_text("fence: {lat_deg: [40.4220, 40.4224], lon_deg: [-86.9325, -86.9319], alt_m: [5, 20]}\n"
                            "space: {grammar: {kind: state_machine, max_length: 100}}\nname: my-run_2.b\n", "x.yaml")
    assert sc.space.grammar.lengths == (3, 100) and sc.name == "my-run_2.b"
    assert load_scenario_text("", "/some/where/my scenario (copy).yaml").name == "my-scenario-copy"
    assert load_scenario_text("", "<text>").name == ""


def test_paths_in_a_scenario_are_read_against_its_folder(tmp_path, monkeypatch):
    """A real SPEC's binary and params=FILE in a scenario name the same files from whatever folder cpsdiff runs in."""
    exe = tmp_path / "builds" / "arducopter"
    exe.parent.mkdir()
    exe.write_bytes(open("/bin/true", "rb").read())
    exe.chmod(0o755)
    (tmp_path / "builds" / "mine.parm").write_text("WPNAV_SPEED 700\n")
    (tmp_path / "scen").mkdir()
    text = (SCENARIOS / "smoke.yaml").read_text().replace(
        "home:", "controllers: {a: 'arducopter:../builds/arducopter?params=../builds/mine.parm', b: 'builtin:px4'}\n"
                 "search: {promote: {a: 'arducopter:../builds', b: 'builtin:px4'}}\nhome:")
    (tmp_path / "scen" / "s.yaml").write_text(text)
    for here in (tmp_path, tmp_path / "scen", tmp_path / "builds"):
        monkeypatch.chdir(here)
        sc = load_scenario(os.path.relpath(tmp_path / "scen" / "s.yaml", here))
        assert sc.controllers.a == f"arducopter:{exe}?params={tmp_path / 'builds' / 'mine.parm'}"
        assert sc.controllers.b == "builtin:px4"
        assert sc.search.promote.a == "arducopter:" + str(exe.parent)


def test_a_stored_scenario_is_the_same_whatever_its_comments_layout_or_spec_spelling(tmp_path):
    """A campaign resumes with the scenario it started with: the same values and programs, however the text
    says them (comments, layout, a build folder or its binary, given in the file or by --a/--b)."""
    from harness.config import load_scenario_text, same_scenario, with_controllers

    exe = tmp_path / "build" / "bin" / "arducopter"
    exe.parent.mkdir(parents=True)
    exe.write_bytes(open("/bin/true", "rb").read())
    exe.chmod(0o755)
    base = (SCENARIOS / "smoke.yaml").read_text()
    in_file = base.replace("home:", f"controllers: {{a: 'arducopter:{exe}', b: 'builtin:px4'}}\nhome:")
    stored = load_scenario_text(in_file, "s.yaml").text
    by_flag = load_scenario_text(with_controllers(base, {"a": f"arducopter:{tmp_path / 'build'}"}), "s.yaml")
    assert by_flag.text != stored and same_scenario(stored, by_flag)
    assert same_scenario(stored, load_scenario_text("# a comment\n" + in_file.replace("seed: 0", "seed:   0"), "s.yaml"))
    assert not same_scenario(stored, load_scenario_text(in_file.replace("seed: 0", "seed: 1"), "s.yaml"))
    assert not same_scenario(stored, load_scenario_text(base, "s.yaml"))                 # other programs
    assert not same_scenario("name: [", load_scenario_text(base, "s.yaml"))             # unreadable: not the same
