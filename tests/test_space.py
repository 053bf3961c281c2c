"""The input space: grammar samples are valid, vector round trips, neighbours, distance, validity, .waypoints."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from harness.config import (FixedGrammar, GustSpace, Range, Space, StateMachineGrammar, WindSpace, load_scenario)
from harness.errors import InputError
from harness.model import Command, Gust, Input, Mission, MissionItem, Wind
from harness.campaigns.space import USES, InputSpace, InvalidInput, sharpness

REPO = Path(__file__).resolve().parents[1]
PAPER = load_scenario(REPO / "scenarios" / "paper.yaml")
GRAMMAR = load_scenario(REPO / "scenarios" / "grammar.yaml")
WIND = load_scenario(REPO / "scenarios" / "wind.yaml")


def space_of(scenario, **space_changes) -> InputSpace:
    sp = dataclasses.replace(scenario.space, **space_changes) if space_changes else scenario.space
    return InputSpace(sp, scenario.fence, scenario.home, scenario.source)


def grammar_space(**grammar) -> InputSpace:
    return space_of(GRAMMAR, grammar=StateMachineGrammar(**grammar))


ALL = {"paper": InputSpace.from_scenario(PAPER), "grammar": InputSpace.from_scenario(GRAMMAR),
       "wind": InputSpace.from_scenario(WIND),
       "hover": space_of(PAPER, grammar=FixedGrammar(positions=(("TAKEOFF",), ("WAYPOINT", "HOVER"), ("HOVER",),
                                                                ("LOITER_TIME", "HOVER"), ("LAND", "RTL"))))}


def independent_walk_problem(sp: InputSpace, mission: Mission) -> str | None:
    """The grammar's rules checked directly on the items (not through InputSpace)."""
    items = mission.items
    g = sp.grammar
    if sp.fixed:
        if len(items) != len(g.positions):
            return f"length {len(items)}"
        names = []
        prev = (sp.home.lat_deg, sp.home.lon_deg, 0.0)
        for i, it in enumerate(items):
            allowed = g.positions[i]
            if it.command == Command.WAYPOINT and (it.lat_deg, it.lon_deg, it.alt_m) == prev and "HOVER" in allowed:
                names.append("HOVER" if "WAYPOINT" not in allowed else "WAYPOINT")
            else:
                names.append({22: "TAKEOFF", 16: "WAYPOINT", 19: "LOITER_TIME", 21: "LAND", 20: "RTL"}[it.command])
            if names[-1] not in allowed:
                return f"item {i} {names[-1]} not in {allowed}"
            if it.command in (16, 19):
                prev = (it.lat_deg, it.lon_deg, it.alt_m)
            elif it.command == 22:
                prev = (prev[0], prev[1], it.alt_m)
        return None
    if not g.min_length <= len(items) <= g.max_length:
        return f"length {len(items)} outside [{g.min_length}, {g.max_length}]"
    airborne = False
    for i, it in enumerate(items):
        if it.command == Command.TAKEOFF:
            if airborne:
                return f"item {i}: TAKEOFF while airborne"
            if i > 0 and g.retakeoff_probability == 0:
                return f"item {i}: re-TAKEOFF with retakeoff_probability 0"
            airborne = True
        elif it.command == Command.LAND:
            if not airborne:
                return f"item {i}: LAND on the ground"
            if i + 1 < g.min_length:
                return f"item {i}: LAND before min_length"
            airborne = False
        elif it.command in (Command.WAYPOINT, Command.LOITER_TIME):
            if not airborne:
                return f"item {i}: {it.name} on the ground"
        else:
            return f"item {i}: unexpected {it.name}"
    if airborne:
        return "ends in the air"
    if items[0].command != Command.TAKEOFF:
        return "does not start with TAKEOFF"
    return None


@pytest.mark.parametrize("name", list(ALL))
def test_grammar_yields_only_valid_sequences_inside_the_fence(name):
    sp = ALL[name]
    f, d = sp.fence, sp.space.delay_s
    for seed in range(300):
        inp = sp.sample(np.random.default_rng(seed))
        assert independent_walk_problem(sp, inp.mission) is None, (seed, [it.name for it in inp.mission.items])
        assert sp.check(inp) is None, seed
        assert f.contains(inp.mission) is None
        for it in inp.mission.items:
            if it.command in (Command.WAYPOINT, Command.LOITER_TIME):
                assert f.lat_deg.contains(it.lat_deg) and f.lon_deg.contains(it.lon_deg) and f.alt_m.contains(it.alt_m)
                assert d.contains(it.param1)
            if it.command == Command.TAKEOFF:
                assert f.alt_m.contains(it.alt_m)
        w = inp.wind
        if sp.space.wind is None:
            assert w.speed_mps == 0.0
        else:
            assert sp.space.wind.speed_mps.contains(w.speed_mps) and sp.space.wind.direction_deg.contains(w.direction_deg)
        if sp.space.gust is None:
            assert w.gust is None
        else:
            g = sp.space.gust
            assert g.start_s.contains(w.gust.start_s) and g.duration_s.contains(w.gust.duration_s)


@pytest.mark.parametrize("grammar", [
    dict(min_length=2, max_length=2),
    dict(min_length=3, max_length=12, land_probability=0.15, retakeoff_probability=0.3),
    dict(min_length=4, max_length=9, land_probability=1.0, retakeoff_probability=1.0),
    dict(min_length=3, max_length=7, land_probability=0.0),
    dict(min_length=2, max_length=10, weights={"WAYPOINT": 0, "LOITER_TIME": 1, "HOVER": 0}, retakeoff_probability=0.5),
    dict(min_length=5, max_length=5, weights={"WAYPOINT": 1, "LOITER_TIME": 0, "HOVER": 2}),
])
def test_state_machine_walks_are_valid_for_edge_case_grammars(grammar):
    sp = grammar_space(**grammar)
    g = sp.grammar
    lengths, first_lands, retakeoffs, seen = set(), set(), 0, set()
    for seed in range(400):
        inp = sp.sample(np.random.default_rng(seed))
        assert independent_walk_problem(sp, inp.mission) is None, (seed, [it.name for it in inp.mission.items])
        assert sp.check(inp) is None
        lengths.add(len(inp.mission))
        first_lands.add(next(i for i, it in enumerate(inp.mission.items) if it.command == Command.LAND))
        retakeoffs += sum(it.command == Command.TAKEOFF for it in inp.mission.items[1:])
        seen |= set(sp.commands(inp.mission))
    for c, w in g.weights.items():
        if w == 0 and c != "HOVER":        # a zero-weight command never appears (HOVER reads as WAYPOINT)
            assert c not in seen
    if g.land_probability == 0.0 and g.retakeoff_probability == 0.0:
        assert lengths == {g.max_length}   # LAND only when forced
    if g.land_probability == 1.0:                # LAND as soon as allowed
        assert first_lands == {g.min_length - 1}
    if g.retakeoff_probability > 0 and g.max_length >= 4:
        assert retakeoffs > 0
    else:
        assert retakeoffs == 0


def test_state_machine_walk_follows_its_probabilities():
    sp = grammar_space(min_length=3, max_length=30, land_probability=0.25, retakeoff_probability=0.0,
                       weights={"WAYPOINT": 2, "LOITER_TIME": 1, "HOVER": 1})
    rng = np.random.default_rng(7)
    middles, lands = [], []
    for _ in range(1500):
        cmds = [s for s in sp.walk(sp.sample_vector(rng)).cmds if s != "END"]
        lands.append(len(cmds))
        middles += cmds[1:-1]
    # after the first middle item LAND has probability 0.25 per step: mean length 2 + 1 + 1/0.25 - 1 = 6 (cap 30)
    assert 5.5 < np.mean(lands) < 6.5
    share = {c: middles.count(c) / len(middles) for c in ("WAYPOINT", "LOITER_TIME", "HOVER")}
    assert abs(share["WAYPOINT"] - 0.5) < 0.03 and abs(share["LOITER_TIME"] - 0.25) < 0.03


def test_positions_are_uniform_in_the_fence():
    sp = ALL["paper"]
    rng = np.random.default_rng(3)
    lats = [it.lat_deg for _ in range(400) for it in sp.sample(rng).mission.items[1:5]]
    f = sp.fence.lat_deg
    q = (np.array(lats) - f.min) / f.width
    assert abs(np.mean(q) - 0.5) < 0.03 and 0.0 <= q.min() < 0.02 and 0.98 < q.max() <= 1.0


@pytest.mark.parametrize("name", list(ALL))
def test_vector_round_trip(name):
    sp = ALL[name]
    rng = np.random.default_rng(11)
    for _ in range(200):
        x = rng.random(sp.dim)
        inp = sp.decode(x)
        c = sp.encode(inp)
        assert c.shape == (sp.dim,) and np.all((0 <= c) & (c <= 1))
        back = sp.decode(c)
        assert len(back.mission) == len(inp.mission)
        for a, b in zip(back.mission.items, inp.mission.items):
            assert a.command == b.command
            assert np.allclose([a.lat_deg, a.lon_deg, a.alt_m, a.param1], [b.lat_deg, b.lon_deg, b.alt_m, b.param1],
                               rtol=0, atol=1e-9)
        assert back.wind.gust == inp.wind.gust or np.allclose(
            dataclasses.astuple(back.wind.gust), dataclasses.astuple(inp.wind.gust), atol=1e-9)
        assert np.allclose(sp.encode(back), c, atol=1e-12)          # canonical is a fixed point
        assert np.allclose(sp.features(x), sp.features(inp), atol=1e-12)   # features depend on the input only
        # the real genes an item uses come back as they were; the others are canonical (0.5 / centred)
        cmds = sp.walk(x).cmds
        used = np.array([g.kind == "real" and (g.block >= sp.slots or (
            cmds[g.block] in ("TAKEOFF", "WAYPOINT", "LOITER_TIME") and g.field in USES[cmds[g.block]]))
            for g in sp.genes])
        assert np.allclose(c[used], x[used], atol=1e-12)
        hover = np.array([g.block < sp.slots and cmds[g.block] == "HOVER" for g in sp.genes])
        assert np.all(c[sp.real_mask & ~used & ~hover] == 0.5)


def test_paper_space_layout():
    sp = ALL["paper"]
    assert sp.dim == 21
    assert [g.name for g in sp.genes[:6]] == ["item0.alt", "item1.command", "item1.lat", "item1.lon", "item1.alt",
                                              "item1.delay"]
    assert sp.lengths == (6, 6)
    assert ALL["grammar"].dim == 1 + 11 * 5
    assert ALL["wind"].dim == 21 + 6


def test_neighbours_stay_within_five_percent_and_inside_the_ranges():
    for sp in ALL.values():
        rng = np.random.default_rng(5)
        for _ in range(300):
            x = rng.random(sp.dim)
            x[rng.random(sp.dim) < 0.2] = rng.choice([0.0, 1.0])   # some genes on the bounds
            y = sp.neighbour(x, rng, 0.05)
            assert np.all((0 <= y) & (y <= 1))
            assert np.all(np.abs(y - x)[sp.real_mask] <= 0.05 + 1e-12)
            inp = sp.decode(y)
            assert sp.check(inp) is None
            a, b = sp.walk(x), sp.walk(y)
            # physical values of items whose command did not change moved by at most 5 % of their range
            for i, (ca, cb) in enumerate(zip(a.cmds, b.cmds)):
                if ca == cb and ca in ("WAYPOINT", "LOITER_TIME"):
                    ia, ib = a.items[i], b.items[i]
                    f = sp.fence
                    assert abs(ia.lat_deg - ib.lat_deg) <= 0.05 * f.lat_deg.width + 1e-12
                    assert abs(ia.lon_deg - ib.lon_deg) <= 0.05 * f.lon_deg.width + 1e-12
                    assert abs(ia.alt_m - ib.alt_m) <= 0.05 * f.alt_m.width + 1e-9
                    assert abs(ia.param1 - ib.param1) <= 0.05 * sp.space.delay_s.width + 1e-9


def test_neighbours_change_commands_sometimes():
    sp = ALL["paper"]
    rng = np.random.default_rng(2)
    x = sp.encode(sp.sample(rng))        # canonical: command genes in the middle of their interval
    changed = sum(sp.walk(sp.neighbour(x, rng)).cmds != sp.walk(x).cmds for _ in range(400))
    # each of 4 command genes is redrawn with probability 0.05 and then differs half the time: ~10 %
    assert 15 < changed < 70


def _paper_input(**changes) -> Input:
    h = PAPER.home
    items = [MissionItem(Command.TAKEOFF, h.lat_deg, h.lon_deg, 10.0),
             MissionItem(Command.WAYPOINT, 40.4221, -86.9320, 12.0, param1=1.0),
             MissionItem(Command.LOITER_TIME, 40.4223, -86.9321, 8.0, param1=4.0),
             MissionItem(Command.WAYPOINT, 40.4222, -86.9324, 15.0, param1=0.0),
             MissionItem(Command.LOITER_TIME, 40.4220, -86.9319, 20.0, param1=5.0),
             MissionItem(Command.LAND, 40.4220, -86.9319, 0.0)]
    for i, item in changes.items():
        items[int(i[1:])] = item
    return Input(Mission(tuple(items)))


def test_check_accepts_a_hand_written_paper_mission():
    sp = ALL["paper"]
    assert sp.check(_paper_input()) is None
    inp = _paper_input()
    assert sp.decode(sp.encode(inp)) == inp or sp.check(sp.decode(sp.encode(inp))) is None


@pytest.mark.parametrize("change, why", [
    ({"i1": MissionItem(Command.WAYPOINT, 40.4230, -86.9320, 12.0, param1=1.0)}, "outside fence.lat_deg"),
    ({"i2": MissionItem(Command.LOITER_TIME, 40.4223, -86.9321, 25.0, param1=4.0)}, "outside fence.alt_m"),
    ({"i0": MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 2.0)}, "outside fence.alt_m"),
    ({"i1": MissionItem(Command.WAYPOINT, 40.4221, -86.9320, 12.0, param1=7.5)}, "outside space.delay_s"),
    ({"i3": MissionItem(Command.LAND, 40.4223, -86.9321, 0.0)}, "not allowed at position 3"),
    ({"i0": MissionItem(Command.WAYPOINT, 40.4221, -86.9320, 12.0)}, "not allowed at position 0"),
    ({"i5": MissionItem(Command.WAYPOINT, 40.4220, -86.9319, 12.0)}, "not allowed at position 5"),
    ({"i5": MissionItem(Command.LAND, 40.4221, -86.9321, 0.0)}, "not what the grammar builds"),
    ({"i0": MissionItem(Command.TAKEOFF, 40.4221, -86.9321, 10.0)}, "not what the grammar builds"),
    ({"i1": MissionItem(Command.WAYPOINT, 40.4221, -86.9320, 12.0, param1=1.0, param2=3.0)}, "not what the grammar"),
])
def test_check_rejects_inputs_that_cannot_be_flown(change, why):
    sp = ALL["paper"]
    problem = sp.check(_paper_input(**change))
    assert problem is not None and why in problem, problem
    with pytest.raises(InvalidInput):
        sp.encode(_paper_input(**change))


def test_check_rejects_wrong_lengths_and_environment():
    sp = ALL["paper"]
    inp = _paper_input()
    short = Input(Mission(inp.mission.items[:4] + inp.mission.items[5:]))
    assert "5 items, the grammar makes exactly 6" in sp.check(short)
    assert "searches no wind" in sp.check(dataclasses.replace(inp, wind=Wind(90.0, 3.0)))
    assert "searches no gust" in sp.check(dataclasses.replace(inp, wind=Wind(0.0, 0.0, Gust(0, 2, 2, 5))))
    ws = ALL["wind"]
    good = Wind(90.0, 3.0, Gust(10.0, 2.0, 2.0, 20.0))
    assert ws.check(dataclasses.replace(inp, wind=good)) is None
    assert "wind: speed_mps 9 is outside space.wind.speed_mps [0, 8]" in ws.check(
        dataclasses.replace(inp, wind=Wind(90.0, 9.0, good.gust)))
    assert "gust: start_s 2 is outside space.gust.start_s [5, 60]" in ws.check(
        dataclasses.replace(inp, wind=Wind(90.0, 3.0, Gust(10.0, 2.0, 2.0, 2.0))))
    assert "gust: missing" in ws.check(dataclasses.replace(inp, wind=Wind(90.0, 3.0)))


def test_check_rejects_impossible_state_machine_sequences():
    sp = grammar_space(min_length=3, max_length=6, retakeoff_probability=0.0)
    h = GRAMMAR.home
    T = MissionItem(Command.TAKEOFF, h.lat_deg, h.lon_deg, 10.0)
    W = MissionItem(Command.WAYPOINT, 40.4221, -86.9320, 12.0, param1=1.0)
    L = MissionItem(Command.LAND, 40.4221, -86.9320, 0.0)
    T2 = MissionItem(Command.TAKEOFF, 40.4221, -86.9320, 10.0)
    W2 = MissionItem(Command.WAYPOINT, 40.4222, -86.9321, 9.0)
    L2 = MissionItem(Command.LAND, 40.4222, -86.9321, 0.0)
    assert sp.check(Input(Mission((T, W, L)))) is None
    assert "LAND before min_length" in sp.check(Input(Mission((T, L, T2, L))))
    assert "taking off again is not allowed" in sp.check(Input(Mission((T, W, L, T2, W2, L2))))
    assert "ends in the air" in sp.check(Input(Mission((T, W, W2))))
    assert "TAKEOFF while airborne" in sp.check(Input(Mission((T, W, T2, L))))
    assert "must be LAND" in sp.check(Input(Mission((T, W, W2, W, W2, W2))))
    assert "7 items" in sp.check(Input(Mission((T, W, W2, W, W2, W, L))))
    sp2 = grammar_space(min_length=3, max_length=6, retakeoff_probability=0.5)
    assert sp2.check(Input(Mission((T, W, L, T2, W2, L2)))) is None
    assert "only TAKEOFF may follow a LAND" in sp2.check(Input(Mission((T, W, L, W2, L2))))


def test_distance():
    sp = ALL["paper"]
    rng = np.random.default_rng(4)
    a, b = sp.sample(rng), sp.sample(rng)
    assert sp.distance(a, a) == 0.0
    assert math.isclose(sp.distance(a, b), sp.distance(b, a))
    assert 0 < sp.distance(a, b) <= 1
    # the vector's spelling does not matter: a raw vector and its input are at distance 0
    x = rng.random(sp.dim)
    assert sp.distance(x, sp.decode(x)) < 1e-12
    # changing one command adds exactly one unit: sqrt(1 / units)
    c = sp.encode(a)
    j = sp.genes.index(next(g for g in sp.genes if g.name == "item2.command"))
    c2 = c.copy()
    c2[j] = 1.0 - c2[j]
    assert math.isclose(sp.distance(c, c2), math.sqrt(1.0 / sp.units))
    # HOVER and the WAYPOINT holding in place it becomes are the same input
    hs = ALL["hover"]
    for seed in range(50):
        inp = hs.sample(np.random.default_rng(seed))
        assert hs.distance(inp, hs.decode(hs.encode(inp))) < 1e-12


def test_sharpness_of_simple_paths():
    assert sharpness(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]])) == 0.0
    assert math.isclose(sharpness(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]])), 0.5)
    assert math.isclose(sharpness(np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0]])), 1.0)
    sp = ALL["paper"]
    inp = _paper_input()
    # the path: ground at home, take-off point, four waypoints, then straight down: 6 turns
    p = sp.path(inp)
    assert len(p) == 7 and p[0].tolist() == [0, 0, 0] and p[-1][2] == 0.0
    assert math.isclose(sp.sharpness(inp), sp.walk(sp.encode(inp)).sharpness)


def test_waypoints_round_trip(tmp_path):
    for name in ("paper", "grammar", "hover"):
        sp = ALL[name]
        for seed in range(5):
            inp = sp.sample(np.random.default_rng(seed))
            path = tmp_path / f"{name}{seed}.waypoints"
            sp.save_waypoints(inp, path)
            back = sp.load_waypoints(path, wind=inp.wind)
            assert back == Input(Mission(inp.mission.items), inp.wind)
            assert np.array_equal(sp.encode(back), sp.encode(inp))


def test_loading_a_mission_outside_the_space_names_the_file(tmp_path):
    from harness.station.missionfile import save_waypoints

    sp = ALL["paper"]
    bad = _paper_input(i1=MissionItem(Command.WAYPOINT, 40.4230, -86.9320, 12.0, param1=1.0))
    path = tmp_path / "bad.waypoints"
    save_waypoints(path, bad.mission, sp.home)
    with pytest.raises(InputError, match=r"bad\.waypoints: mission: .*outside fence\.lat_deg"):
        sp.load_waypoints(path)


def test_a_scenario_without_a_space_is_an_input_error():
    smoke = load_scenario(REPO / "scenarios" / "smoke.yaml")
    with pytest.raises(InputError, match=r"smoke\.yaml: space: missing"):
        InputSpace.from_scenario(smoke)


def test_degenerate_ranges_are_fine():
    sp = space_of(WIND, wind=WindSpace(Range(90.0, 90.0), Range(3.0, 3.0)), gust=None,
                  delay_s=Range(2.0, 2.0))
    for seed in range(20):
        inp = sp.sample(np.random.default_rng(seed))
        assert inp.wind == Wind(90.0, 3.0)
        assert sp.check(inp) is None
        assert all(it.param1 == 2.0 for it in inp.mission.items if it.command in (16, 19))
    assert isinstance(GustSpace(), GustSpace) and isinstance(Space(), Space)


@pytest.mark.parametrize("name", sorted(ALL))
def test_the_precomputed_features_and_values_are_the_genes_own(name):
    """The hot paths (per-slot value and feature plans) give exactly what Gene.value and Gene.unit
    give on the decoded items, bit for bit: AR's proposals must not change with its speed."""
    sp = ALL[name]
    attr = {"lat": "lat_deg", "lon": "lon_deg", "alt": "alt_m", "delay": "param1"}
    rng = np.random.default_rng(7)
    for _ in range(200):
        x = sp.sample_vector(rng)
        st = sp.walk(x)
        want = []
        for b in range(sp.blocks):
            cols = sp._block_cols[b]
            if b >= sp.slots:
                want += [float(x[j]) for j in cols]
                continue
            cmd = st.cmds[b]
            if cmd == "HOVER" and "WAYPOINT" in sp.slot_choices[b]:
                cmd = "WAYPOINT"
            used = USES.get(cmd, ())
            it = st.items[b] if cmd != "END" else None
            for j in cols:
                g = sp.genes[j]
                if g.kind == "real":
                    want.append(g.unit(getattr(it, attr[g.field])) if (g.field in used and it is not None) else 0.5)
            tokens = sp._cat_tokens[b]
            want += [1.0 / math.sqrt(2.0) if t == cmd else 0.0 for t in tokens]
        got = sp.features(x)
        assert got.tolist() == want, (name, x)
        for b, item_genes in enumerate(sp._slot_genes[:len(st.items)]):
            it = st.items[b]
            if st.cmds[b] in ("WAYPOINT", "LOITER_TIME"):
                assert it.lat_deg == sp.genes[item_genes["lat"]].value(x[item_genes["lat"]])
                assert it.param1 == sp.genes[item_genes["delay"]].value(x[item_genes["delay"]])
