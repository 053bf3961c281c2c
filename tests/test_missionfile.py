"""QGC WPL 110 and QGC .plan import/export: round trips and one-line errors for bad files."""
from __future__ import annotations

import json
import math

import pytest

from harness.errors import InputError
from harness.station.missionfile import load_mission, plan_document, save_mission, save_plan, save_waypoints
from harness.model import Command, Home, Mission, MissionItem

HOME = Home(40.4222, -86.9322, 180.0)
MISSION = Mission((
    MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0),
    MissionItem(Command.WAYPOINT, 40.42231234567891, -86.93201, 12.5, param1=2.5),
    MissionItem(Command.DO_CHANGE_SPEED, param1=1, param2=3.0, param3=-1),
    MissionItem(Command.LOITER_TIME, 40.4223, -86.9324, 15.0, param1=4.0),
    MissionItem(Command.LAND, 40.4223, -86.9324, 0.0),
), name="m")


@pytest.mark.parametrize("ext", [".waypoints", ".plan"])
@pytest.mark.parametrize("home", [HOME, None])
def test_round_trip(tmp_path, ext, home):
    path = tmp_path / f"m{ext}"
    save_mission(path, MISSION, home)
    mission, got_home = load_mission(path)
    assert mission.items == MISSION.items
    assert mission.name == "m"
    assert got_home == home


def test_waypoints_layout_matches_mission_planner(tmp_path):
    path = tmp_path / "m.waypoints"
    save_waypoints(path, MISSION, HOME)
    lines = path.read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    home = lines[1].split("\t")
    assert home[:4] == ["0", "1", "0", "16"] and float(home[8]) == 40.4222 and float(home[10]) == 180.0
    first = lines[2].split("\t")
    assert len(first) == 12 and first[:4] == ["1", "0", "3", "22"] and first[11] == "1"


def test_reads_a_mavproxy_style_file_with_amsl_frame(tmp_path):
    path = tmp_path / "mp.waypoints"
    path.write_text(
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t40.422200\t-86.932200\t180.000000\t1\n"
        "1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t10.000000\t1\n"
        "2\t0\t0\t16\t3.000000\t0.000000\t0.000000\t0.000000\t40.422300\t-86.932100\t195.000000\t1\n"
        "3 0 3 21 0 0 0 0 0 0 0 1\r\n"
        "\n")
    mission, home = load_mission(path)
    assert home == Home(40.4222, -86.9322, 180.0)
    assert [it.command for it in mission.items] == [22, 16, 21]
    assert mission.items[1].alt_m == pytest.approx(15.0)  # AMSL 195 - home 180
    assert mission.items[1].hold_s == 3.0


def test_plan_layout_matches_qgc(tmp_path):
    doc = plan_document(MISSION, HOME, firmware="px4")
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    m = doc["mission"]
    assert (m["firmwareType"], m["vehicleType"], m["version"]) == (12, 2, 2)
    assert m["plannedHomePosition"] == [40.4222, -86.9322, 180.0]
    assert m["items"][0]["frame"] == 3 and m["items"][0]["AltitudeMode"] == 1
    assert m["items"][2]["frame"] == 2 and "Altitude" not in m["items"][2]
    assert [it["doJumpId"] for it in m["items"]] == [1, 2, 3, 4, 5]
    assert all(len(it["params"]) == 7 and it["type"] == "SimpleItem" for it in m["items"])
    assert plan_document(MISSION, HOME)["mission"]["firmwareType"] == 3
    with pytest.raises(ValueError):
        plan_document(MISSION, HOME, firmware="inav")


def test_plan_null_params_are_nan_and_written_back_as_null(tmp_path):
    path = tmp_path / "q.plan"
    doc = plan_document(MISSION, HOME)
    doc["mission"]["items"][1]["params"][3] = None  # QGC's "unset yaw"
    path.write_text(json.dumps(doc))
    mission, _ = load_mission(path)
    assert math.isnan(mission.items[1].param4)
    save_plan(path, mission, HOME)
    assert json.loads(path.read_text())["mission"]["items"][1]["params"][3] is None


def one_line_error(path) -> str:
    with pytest.raises(InputError) as info:
        load_mission(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path))
    return msg


def good_lines() -> list[str]:
    return [
        "QGC WPL 110",
        "0\t1\t0\t16\t0\t0\t0\t0\t40.4222\t-86.9322\t180\t1",
        "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10\t1",
        "2\t0\t3\t16\t0\t0\t0\t0\t40.4223\t-86.9322\t10\t1",
        "3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1",
    ]


def test_good_lines_are_a_good_mission(tmp_path):
    path = tmp_path / "good.waypoints"
    path.write_text("\n".join(good_lines()) + "\n")
    mission, _ = load_mission(path)
    assert [it.command for it in mission.items] == [22, 16, 21]


@pytest.mark.parametrize("edit, expect", [
    (lambda L: ["QGC WPL 120"] + L[1:], ":1: header: expected 'QGC WPL 110'"),
    (lambda L: L[:3] + ["2\t0\t3\t16\t0\t0\t0\t0\t40.4x23\t-86.9322\t10\t1"], ":4: lat: expected a number, got '40.4x23'"),
    (lambda L: L[:3] + ["2\t0\t3\t16\t0\t0\t0\t0\t40.4223\t-86.9322\t10"], ":4: line: expected 12 tab-separated fields"),
    (lambda L: L[:3] + ["2\t0\t10\t16\t0\t0\t0\t0\t40.4223\t-86.9322\t10\t1"], ":4: frame: terrain-relative frame 10"),
    (lambda L: L[:3] + ["2\t0\t7\t16\t0\t0\t0\t0\t40.4223\t-86.9322\t10\t1"], ":4: frame: unknown frame 7"),
    (lambda L: L[:3] + ["5\t0\t3\t16\t0\t0\t0\t0\t40.4223\t-86.9322\t10\t1"], ":4: seq: expected 2, got 5"),
    (lambda L: L[:3] + ["2\t0\t3\t206\t0\t0\t0\t0\t40.4223\t-86.9322\t10\t1"], ":4: command: unsupported command 206"),
    (lambda L: L[:3] + ["2\t0\t3\t16\t0\t0\t0\t0\t140.4\t-86.9322\t10\t1"] + L[4:], ":4: lat: 140.4 is not a valid coordinate"),
    (lambda L: L[:3] + ["2\t0\t3\t16.5\t0\t0\t0\t0\t40.4\t-86.9322\t10\t1"] + L[4:], ":4: command: expected an integer"),
    (lambda L: L[:3] + ["2\t0\t3\t16\t0\t0\t0\t0\t40.4\t-86.9322\t" + "9" * 5000 + "\t1"] + L[4:],
     ":4: alt: inf is not a finite number"),
    (lambda L: L[:1] + ["0\t1\t0\t16\t0\t0\t0\t0\t95\t-86.9322\t180\t1"] + L[2:], ":2: lat: home lat 95.0 is outside"),
    (lambda L: L[:3] + ["2\t0\t3\t16\t0\t0\t0\t0\t40.4223\t-86.9322\t10\t0"], ":4: autocontinue: 0 is not supported"),
    (lambda L: [L[0], "0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1", "1\t0\t0\t16\t0\t0\t0\t0\t40.4\t-86.9\t190\t1"],
     ":3: frame: frame 0 gives altitude AMSL but the file has no home"),
    (lambda L: L[:1], ":2: home: missing"),
])
def test_bad_waypoints_give_one_line_naming_file_line_and_field(tmp_path, edit, expect):
    path = tmp_path / "bad.waypoints"
    path.write_text("\n".join(edit(good_lines())) + "\n")
    assert expect in one_line_error(path)


def good_plan() -> dict:
    return plan_document(MISSION, HOME)


def _set(doc, keys, value):
    node = doc
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return doc


@pytest.mark.parametrize("keys, value, expect", [
    (("fileType",), "Mission", ": fileType: expected \"Plan\""),
    (("mission", "version"), 1, ": mission.version: expected 2"),
    (("mission", "items", 1, "frame"), 10, ": mission.items[1].frame: terrain-relative frame 10"),
    (("mission", "items", 1, "frame"), 99, ": mission.items[1].frame: unknown frame 99"),
    (("mission", "items", 1, "params", 4), "40.4", ": mission.items[1].params[4]: expected a number"),
    (("mission", "items", 1, "params"), [0, 0, 0], ": mission.items[1].params: expected 7 values"),
    (("mission", "items", 1, "type"), "ComplexItem", ": mission.items[1].type: \"ComplexItem\" is not supported"),
    (("mission", "items", 0, "command"), 84, ": mission.items[0].command: unsupported command 84"),
    (("mission", "plannedHomePosition"), [1, 2], ": mission.plannedHomePosition: expected [lat, lon, alt]"),
])
def test_bad_plans_give_one_line_naming_file_and_field(tmp_path, keys, value, expect):
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(_set(good_plan(), keys, value), indent=2))
    assert expect in one_line_error(path)


def test_bad_json_and_unknown_extension(tmp_path):
    path = tmp_path / "broken.plan"
    path.write_text('{\n  "fileType": "Plan",\n  oops\n}\n')
    assert ":3: json: " in one_line_error(path)
    other = tmp_path / "m.kml"
    other.write_text("x")
    assert ": extension: unknown mission file type '.kml'" in one_line_error(other)


# -- the mission rule (harness.config.mission_problem), the same for both formats and for YAML ---------
T = MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0)
W = MissionItem(Command.WAYPOINT, 40.4223, -86.9322, 10.0, param1=1.0)
L = MissionItem(Command.LAND, 40.4223, -86.9322, 0.0)
S = MissionItem(Command.DO_CHANGE_SPEED, param1=1.0, param2=3.0, param3=-1.0)


def _with(it: MissionItem, **kw) -> MissionItem:
    return MissionItem(**{**it.__dict__, **kw})


# (items, (.waypoints line or None, its column), .plan field, the problem both report)
RULE = [
    ((), (None, "mission"), "mission.items", "empty mission"),
    ((W, L), (3, "command"), "mission.items[0].command", "WAYPOINT while on the ground: a mission starts with TAKEOFF"),
    ((S, T, L), (3, "command"), "mission.items[0].command", "DO_CHANGE_SPEED while on the ground"),
    ((L, T, L), (3, "command"), "mission.items[0].command", "LAND while on the ground"),
    ((T, W), (4, "command"), "mission.items[1].command", "the mission ends in the air: end it with LAND or RTL"),
    ((T, L, S), (5, "command"), "mission.items[2].command", "DO_CHANGE_SPEED after the last landing"),
    ((T, L, W, L), (5, "command"), "mission.items[2].command", "WAYPOINT while on the ground: a flight starts"),
    ((T, W, T, L), (5, "command"), "mission.items[2].command", "TAKEOFF while airborne (LAND first)"),
    ((T, _with(W, param1=-2.0), L), (4, "param1"), "mission.items[1].params[0]", "hold -2 s is negative"),
    ((T, _with(W, param1=math.nan), L), (4, "param1"), "mission.items[1].params[0]", "hold is not a number (nan)"),
    ((T, _with(W, param1=math.inf), L), (4, "param1"), "mission.items[1].params[0]", "inf is not a finite number"),
    ((T, _with(W, param1=3600.5), L), (4, "param1"), "mission.items[1].params[0]", "hold 3600.5 s is above 3600 s"),
    ((T, _with(W, command=19, param1=-1.0), L), (4, "param1"), "mission.items[1].params[0]",
     "loiter time -1 s is negative"),
    ((T, _with(S, param2=-3.0), L), (4, "param2"), "mission.items[1].params[1]", "speed -3 m/s is outside (0, 30] m/s"),
    ((T, _with(S, param2=31.0), L), (4, "param2"), "mission.items[1].params[1]", "speed 31 m/s is outside (0, 30] m/s"),
    ((T, _with(W, param4=-math.inf), L), (4, "param4"), "mission.items[1].params[3]", "-inf is not a finite number"),
    ((_with(T, alt_m=1e7), W, L), (3, "alt"), "mission.items[0].params[6]", "alt 1e+07 m is above 1000 m"),
    ((_with(T, alt_m=-1.0), W, L), (3, "alt"), "mission.items[0].params[6]", "alt -1 m must be above 0 m"),
    ((T, _with(W, lon_deg=-186.9), L), (4, "lon"), "mission.items[1].params[5]", "-186.9 is not a valid coordinate"),
    ((T,) + (W,) * 699 + (L,), (None, "mission"), "mission.items", "701 items: at most 700"),
]


@pytest.mark.parametrize("ext", [".waypoints", ".plan"])
@pytest.mark.parametrize("items, wpl, plan_field, problem", RULE)
def test_the_mission_rule_names_the_line_or_json_path(tmp_path, ext, items, wpl, plan_field, problem):
    path = tmp_path / f"m{ext}"
    if ext == ".plan":                   # json writes Infinity as QGC files may hold it (save_plan refuses to)
        path.write_text(json.dumps(plan_document(Mission(items), HOME)))
    else:
        save_mission(path, Mission(items), HOME)
    msg = one_line_error(path)
    if ext == ".plan":
        assert msg.startswith(f"{path}: {plan_field}: {problem}"), msg
    else:
        line, column = wpl
        where = f"{path}:{line}" if line is not None else f"{path}"
        assert msg.startswith(f"{where}: {column}: {problem}"), msg


def test_the_altitude_ceiling_is_the_callers(tmp_path):
    path = tmp_path / "high.plan"
    save_mission(path, Mission((_with(T, alt_m=1000.0), _with(W, alt_m=5000.0), L)), HOME)
    assert "mission.items[1].params[6]: alt 5000 m is above 1000 m" in one_line_error(path)
    mission, _ = load_mission(path, max_alt_m=None)             # a scenario's fence.alt_m checks it instead
    assert mission.items[1].alt_m == 5000.0


def test_plan_specials_give_one_line(tmp_path):
    def load_text(name: str, text: str) -> str:
        path = tmp_path / name
        path.write_text(text)
        return one_line_error(path)

    assert ": json: nested too deeply" in load_text("deep.plan", "[" * 100_000 + "]" * 100_000)
    doc = plan_document(Mission((T, W, L)), HOME)
    doc["mission"]["items"][1]["params"][4] = 10 ** 400
    assert ": mission.items[1].params[4]: 1000000" in load_text("big.plan", json.dumps(doc))
    doc["mission"]["items"][1]["params"][4] = "N"
    assert ": json: a number has more than 4300 digits" in load_text("huge.plan", json.dumps(doc).replace('"N"', "7" * 5000))
    for value, expect in ((16.5, "16.5 is not a whole command number"), ("16", "expected a command number, got '16'"),
                          (True, "expected a command number, got True"), (16.0, None)):
        doc = plan_document(Mission((T, W, L)), HOME)
        doc["mission"]["items"][1]["command"] = value
        if expect is None:
            path = tmp_path / "whole.plan"
            path.write_text(json.dumps(doc))
            assert load_mission(path)[0].items[1].command == 16
        else:
            assert f": mission.items[1].command: {expect}" in load_text("cmd.plan", json.dumps(doc))
