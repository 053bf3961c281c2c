"""Search algorithms (ask/tell), the campaign runner and the executors, on a synthetic objective.

The objective here is a made-up function of the input (no flights): these tests are about the
search logic (seeding, replay, batching, failures, the store), not about autopilots. The real
campaign through SITL processes is tests/test_campaign.py.
"""
from __future__ import annotations

import dataclasses
import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from harness.campaigns import search
from harness.campaigns.campaign import Progress, parse_params, run_campaign
from harness.config import load_scenario, load_scenario_text
from harness.errors import InputError
from harness.flying.executor import FlightSetup, Job, LocalExecutor, SerialExecutor
from harness.model import Evaluation, Input, Mission, RunResult, Status
from harness.campaigns.space import InputSpace
from harness.campaigns.store import Store

REPO = Path(__file__).resolve().parents[1]
PAPER = load_scenario(REPO / "scenarios" / "paper.yaml")
GRAMMAR = load_scenario(REPO / "scenarios" / "grammar.yaml")
SP = InputSpace.from_scenario(PAPER)
GSP = InputSpace.from_scenario(GRAMMAR)
ALGOS = ["random", "hcrr", "ar", "tpe", "cmaes", "surrogate"]
# AR's default k = 30 is slow for unit tests (the logic is the same); the surrogate's model takes over
# after 4 inputs instead of 10, so the short campaigns here exercise it
FAST = {"ar": {"k": 4}, "surrogate": {"init": 4, "pool": 200, "local": 20}}


def synthetic(sp: InputSpace, inp: Input) -> float | None:
    """A smooth made-up 'Diff' in [0, 1] (peak at a corner of the fence), None for a band of 'crashes'."""
    x = sp.encode(inp)
    real = x[sp.real_mask]
    if 0.4 < real[0] < 0.5:
        return None
    return float(np.exp(-4.0 * np.mean((real - 0.8) ** 2)))


def fake_evaluation(sp: InputSpace, inp: Input) -> Evaluation:
    v = synthetic(sp, inp)
    a = RunResult(Status.OK, consumed_mah=100.0 + 50.0 * (v or 0.0), controller="fake:a")
    b = RunResult(Status.OK if v is not None else Status.CRASHED, consumed_mah=100.0, controller="fake:b",
                  reason="" if v is not None else "synthetic crash")
    return Evaluation(inp, a, b)


def make(name: str, seed: int = 1, batch: int = 1, space: InputSpace = SP, **params):
    return search.create(name, space, seed, {**FAST.get(name, {}), **params}, batch=batch)


def drive(alg, n: int, batch: int = 1, space: InputSpace = SP) -> list[tuple[Input, float | None]]:
    """Ask/tell `alg` with the synthetic objective for n evaluations; the (input, value) history."""
    hist = []
    while len(hist) < n:
        inputs = alg.ask(min(batch, n - len(hist)))
        values = [synthetic(space, i) for i in inputs]
        alg.tell(inputs, values)
        hist += list(zip(inputs, values))
    return hist


# -- the interface -------------------------------------------------------------------------------
def test_registry_and_parameters():
    assert search.names() == sorted(ALGOS)
    with pytest.raises(InputError, match=r"--algorithm: unknown search algorithm 'sa' \(known: ar, cmaes"):
        search.create("sa", SP, 0)
    with pytest.raises(InputError, match=r"ar\.kk: unknown parameter of ar \(known: k, w1, w2\)"):
        search.create("ar", SP, 0, {"kk": 3})
    with pytest.raises(InputError, match=r"ar\.k: must be at least 1, got 0"):
        search.create("ar", SP, 0, {"k": 0})
    with pytest.raises(InputError, match=r"hcrr\.step: must be in \(0, 1\]"):
        search.create("hcrr", SP, 0, {"step": 1.5})
    with pytest.raises(InputError, match=r"tpe\.multivariate: expected true or false"):
        search.create("tpe", SP, 0, {"multivariate": 1})
    with pytest.raises(InputError, match=r"cmaes\.sigma0: expected a number"):
        search.create("cmaes", SP, 0, {"sigma0": "big"})
    assert search.create("hcrr", SP, 0, {"climb": 4.0}).params["climb"] == 4
    assert search.create("hcrr", SP, 0).params == {"restarts": 10, "climb": 9, "step": 0.05}
    assert parse_params(["k=20", "w1=0.25", "liar=false"]) == {"k": 20, "w1": 0.25, "liar": False}
    with pytest.raises(InputError, match=r"--param: 'k' is not KEY=VALUE"):
        parse_params(["k"])


@pytest.mark.parametrize("name", ALGOS)
def test_same_seed_same_proposals_and_every_proposal_is_valid(name):
    for batch in (1, 3):
        h1 = drive(make(name, seed=7, batch=batch), 9, batch)
        h2 = drive(make(name, seed=7, batch=batch), 9, batch)
        assert [i for i, _ in h1] == [i for i, _ in h2]
        assert all(SP.check(i) is None for i, _ in h1)
    h3 = drive(make(name, seed=8), 9)
    assert [i for i, _ in h3] != [i for i, _ in h1]


@pytest.mark.parametrize("name", ALGOS)
def test_failed_evaluations_are_skipped_never_fatal(name):
    alg = make(name, space=GSP)
    for _ in range(4):
        inputs = alg.ask(2)
        alg.tell(inputs, [None] * len(inputs))
    assert alg.best_value is None and alg.n_told == alg.n_asked
    failed = Evaluation(inputs[0], RunResult(Status.TIMEOUT), RunResult(Status.OK, consumed_mah=9.0))
    inputs = alg.ask(1)
    alg.tell(inputs, [failed])
    assert alg.best_value is None
    inputs = alg.ask(1)
    alg.tell(inputs, [0.25])
    assert alg.best_value == 0.25 and alg.best_input == inputs[0]
    alg.tell(alg.ask(1), [math.inf])      # a non-finite Diff cannot be ranked: skipped too
    assert alg.best_value == 0.25


@pytest.mark.parametrize("name", ALGOS)
def test_inputs_the_algorithm_did_not_propose_can_be_told(name):
    alg = make(name)
    rng = np.random.default_rng(0)
    foreign = [SP.sample(rng) for _ in range(3)]
    alg.tell(foreign, [0.1, None, 0.3])
    assert alg.best_value == 0.3
    assert all(SP.check(i) is None for i in alg.ask(2))


def test_optimisers_beat_random_on_a_smooth_objective():
    def best(name, n):
        return np.mean([max(v or 0 for _, v in drive(make(name, seed=s), n)) for s in (1, 2)])
    assert best("tpe", 40) > best("random", 40) + 0.05
    assert best("cmaes", 100) > best("random", 100) + 0.05     # CMA-ES needs a few generations (13 each)


# -- HCRR ----------------------------------------------------------------------------------------
def test_hcrr_restarts_and_climbs_from_the_best_neighbour():
    alg = make("hcrr", restarts=3, climb=3)
    props = []
    for k in range(14):
        [inp] = alg.ask(1)
        c, x = alg._pending[inp][0]
        props.append((c, x))
        value = {0: 0.5, 1: 0.4, 2: 0.7, 3: None}.get(k % 4 if k < 12 else 3)
        centre = alg.climbs[c].centre.copy()
        alg.tell([inp], [value])
        if k % 4 and k < 12:      # a neighbour of the climb's best so far
            assert np.all(np.abs(x - centre)[SP.real_mask] <= 0.05 + 1e-12)
    assert [c for c, _ in props] == [0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2]   # the last climb goes on
    assert len(alg.climbs) == 3
    for c in range(3):
        climb = alg.climbs[c]
        assert climb.best_value == 0.7                  # moved to 0.7 (k=2), not to 0.4 nor to the failure
        assert np.array_equal(climb.best_x, props[4 * c + 2][1])
    starts = [props[4 * c][1] for c in range(3)]       # random restarts, far from each other
    assert min(np.abs(starts[0] - starts[1]).max(), np.abs(starts[1] - starts[2]).max()) > 0.1


def test_hcrr_batched_asks_neighbours_of_the_current_point():
    alg = make("hcrr", batch=3, restarts=2, climb=6)
    first = alg.ask(3)           # the start and two neighbours of it
    xs = [alg._pending[i][0][1] for i in first]
    assert all(np.all(np.abs(x - xs[0])[SP.real_mask] <= 0.05 + 1e-12) for x in xs[1:])
    alg.tell(first, [0.2, 0.6, 0.1])
    nxt = alg.ask(3)
    ys = [alg._pending[i][0][1] for i in nxt]
    assert all(np.all(np.abs(y - xs[1])[SP.real_mask] <= 0.05 + 1e-12) for y in ys)   # around the best, 0.6
    alg.tell(nxt, [0.1, 0.1, 0.1])
    straddle = alg.ask(3)        # position 6 ends climb 0; 7, 8 start climb 1
    assert [alg._pending[i][0][0] for i in straddle] == [0, 1, 1]


# -- AR ------------------------------------------------------------------------------------------
def _told_ar(w1: float, w2: float, k: int = 10, seed: int = 3):
    alg = make("ar", seed=seed, k=k, w1=w1, w2=w2)
    rng = np.random.default_rng(100 + seed)
    evaluated = [SP.sample(rng) for _ in range(6)]
    alg.tell(evaluated, [0.1] * len(evaluated))
    return alg, evaluated


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ar_picks_the_farthest_candidate_when_w2_is_zero(seed):
    alg, evaluated = _told_ar(1.0, 0.0, seed=seed)
    [inp] = alg.ask(1)
    cands = alg.last_pick["candidates"]
    far = [SP.nearest_distance(c, evaluated) for c in cands]      # computed independently
    assert np.allclose(far, alg.last_pick["distance"])
    assert alg.last_pick["chosen"] == int(np.argmax(far))
    assert SP.nearest_distance(inp, evaluated) == pytest.approx(max(far))
    assert len(set(np.round(far, 9))) > 1      # a real choice


@pytest.mark.parametrize("scenario", [PAPER, GRAMMAR])
def test_ar_candidates_carry_the_features_and_sharpness_of_their_decoding(scenario):
    """AR scores a candidate on what its item-by-item build computed: exactly space.features and
    space.walk's sharpness of the vector it returns (so skipping the second decoding changes nothing)."""
    sp = InputSpace.from_scenario(scenario)
    alg = search.create("ar", sp, 5)
    for i in range(4):
        [inp] = alg.ask(1)
        alg.tell([inp], [0.1 * i])
    for _ in range(10):
        x, feats, sharp = alg.build()
        assert np.array_equal(feats, sp.features(x)) and sharp == sp.walk(x).sharpness


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ar_picks_the_sharpest_candidate_when_w1_is_zero(seed):
    alg, _ = _told_ar(0.0, 1.0, seed=seed)
    [inp] = alg.ask(1)
    cands = alg.last_pick["candidates"]
    sharp = [SP.sharpness(SP.decode(c)) for c in cands]            # from the decoded missions' paths
    assert np.allclose(sharp, alg.last_pick["sharpness"])
    assert alg.last_pick["chosen"] == int(np.argmax(sharp))
    assert SP.sharpness(inp) == pytest.approx(max(sharp))


def test_ar_weights_trade_off_and_the_terms_are_normalised():
    from harness.campaigns.search.ar import ar_select, unit_scale

    dist, sharp = np.array([0.1, 0.5, 0.3]), np.array([0.9, 0.2, 0.95])
    assert ar_select(dist, sharp, 1, 0) == 1 and ar_select(dist, sharp, 0, 1) == 2
    assert np.allclose(unit_scale(dist), [0, 1, 0.5])
    # normalised terms: scaling one term's units does not change the pick
    assert ar_select(dist * 1000, sharp, 0.5, 0.5) == ar_select(dist, sharp, 0.5, 0.5)
    assert ar_select(np.full(3, np.inf), sharp, 1, 1) == 2      # no reference yet: distance counts 0


def test_ar_building_waypoints_one_at_a_time_helps_both_strategies():
    rng = np.random.default_rng(9)
    random_inputs = [SP.sample(rng) for _ in range(12)]
    sharp = make("ar", seed=4, k=8, w1=0.0, w2=1.0)
    sharp_inputs = [i for i, _ in drive(sharp, 12)]
    assert np.mean([SP.sharpness(i) for i in sharp_inputs]) > np.mean([SP.sharpness(i) for i in random_inputs]) + 0.1

    def spread(inputs):
        return min(SP.distance(a, b) for j, a in enumerate(inputs) for b in inputs[:j])
    far = make("ar", seed=4, k=8, w1=1.0, w2=0.0)
    assert spread([i for i, _ in drive(far, 12)]) > spread(random_inputs)


def test_ar_batch_members_keep_away_from_each_other():
    alg = make("ar", seed=5, k=8, w1=1.0, w2=0.0, batch=3)
    batch = alg.ask(3)
    assert len(alg.reference) == 3          # each proposal joined the reference set at once
    assert min(SP.distance(a, b) for j, a in enumerate(batch) for b in batch[:j]) > 0.1


# -- CMA-ES and TPE ------------------------------------------------------------------------------
def test_cmaes_popsize_fits_the_batch_and_is_self_seeded():
    alg = make("cmaes", batch=4)
    assert alg.popsize % 4 == 0
    state = np.random.get_state()
    np.random.seed(123)
    a = [i for i, _ in drive(make("cmaes", seed=3), 30)]
    np.random.seed(456)
    b = [i for i, _ in drive(make("cmaes", seed=3), 30)]
    assert a == b                           # numpy's global RNG plays no part
    np.random.set_state(state)
    odd = make("cmaes", popsize=5)
    sizes = []
    while odd.generation < 2:
        inputs = odd.ask(3)
        sizes.append(len(inputs))
        odd.tell(inputs, [synthetic(SP, i) for i in inputs])
    assert sizes == [3, 2, 3, 2]            # a batch never straddles a generation


def test_tpe_categorical_command_genes():
    alg = make("tpe")
    kinds = {type(d).__name__ for n, d in alg.dists.items() if n.endswith(".command")}
    assert kinds == {"CategoricalDistribution"}
    drive(alg, 12)
    assert len(alg.study.trials) == 12


# -- the campaign runner (SerialExecutor with the synthetic objective) ---------------------------
class Interrupting:
    """An evaluator that raises KeyboardInterrupt at its n-th call (like a kill in the middle)."""

    def __init__(self, space: InputSpace, at: int | None = None) -> None:
        self.space, self.at, self.calls = space, at, 0

    def __call__(self, job: Job) -> Evaluation:
        self.calls += 1
        if self.at is not None and self.calls == self.at:
            raise KeyboardInterrupt
        return fake_evaluation(self.space, job.input)


def campaign(db, alg="random", n=8, seed=1, batch=1, at=None, resume=False, scenario=PAPER, **kw):
    ev = Interrupting(InputSpace.from_scenario(scenario), at)
    return run_campaign(scenario, alg, n, seed, db, batch=batch, resume=resume, executor=SerialExecutor(ev),
                        params=FAST.get(alg), warn=lambda m: None, **kw), ev


def stored(db, name):
    with Store(db) as st:
        c = st.campaign(name)
        return [(se.idx, se.evaluation.input, se.diff, se.status_b) for se in st.evaluations(c.id)]


@pytest.mark.parametrize("name", ALGOS)
def test_same_seed_same_campaign(tmp_path, name):
    s1, _ = campaign(tmp_path / "1.db", name, n=8, batch=2)
    s2, _ = campaign(tmp_path / "2.db", name, n=8, batch=2)
    assert stored(tmp_path / "1.db", s1.name) == stored(tmp_path / "2.db", s2.name)
    assert s1.evaluations == 8 and s1.best_diff == s2.best_diff
    assert [r[0] for r in stored(tmp_path / "1.db", s1.name)] == list(range(8))


@pytest.mark.parametrize("name", ALGOS)
@pytest.mark.parametrize("batch, kill_at", [(1, 4), (2, 4), (3, 6)])
def test_resume_replays_to_the_same_campaign(tmp_path, name, batch, kill_at):
    n = 9
    full, _ = campaign(tmp_path / "full.db", name, n=n, batch=batch)
    with pytest.raises(KeyboardInterrupt):
        campaign(tmp_path / "cut.db", name, n=n, batch=batch, at=kill_at)
    with Store(tmp_path / "cut.db") as st:
        c = st.campaign(full.name)
        assert st.count(c.id) == kill_at - 1 and c.status == "interrupted"
    resumed, ev = campaign(tmp_path / "cut.db", name, n=n, batch=batch, resume=True)
    assert ev.calls == n - (kill_at - 1)           # nothing flown twice
    assert resumed.replayed == kill_at - 1 and resumed.new == n - (kill_at - 1) and resumed.diverged == 0
    assert stored(tmp_path / "cut.db", full.name) == stored(tmp_path / "full.db", full.name)


def test_resume_on_the_grammar_space_and_an_extended_campaign(tmp_path):
    db = tmp_path / "g.db"
    with pytest.raises(KeyboardInterrupt):
        campaign(db, "hcrr", n=6, scenario=GRAMMAR, at=3)
    campaign(db, "hcrr", n=6, scenario=GRAMMAR, resume=True)
    more, ev = campaign(db, "hcrr", n=9, scenario=GRAMMAR, resume=True)    # a finished campaign, extended
    assert ev.calls == 3 and more.evaluations == 9
    full, _ = campaign(tmp_path / "full.db", "hcrr", n=9, scenario=GRAMMAR)
    assert stored(db, more.name) == stored(tmp_path / "full.db", full.name)


def test_failed_runs_are_recorded_and_the_campaign_goes_on(tmp_path):
    s, _ = campaign(tmp_path / "f.db", "random", n=30, seed=2)
    rows = stored(tmp_path / "f.db", s.name)
    crashed = [r for r in rows if r[3] == "crashed"]
    assert crashed and all(r[2] is None for r in crashed) and len(rows) == 30
    assert s.status_counts["b"]["crashed"] == len(crashed)
    assert s.status_counts["pair"] == {"ok": 30 - len(crashed), "crashed": len(crashed)}
    assert s.best_diff == max(r[2] for r in rows if r[2] is not None)
    assert s.to_json()["best_input"] is not None


class HalfInvalid(search.Algorithm):
    """Proposes an input that cannot be flown every other time (a buggy algorithm)."""

    name = "half-invalid"

    def _ask(self, n):
        out = []
        for _ in range(n):
            inp = self.space.sample(self.rng)
            if self.n_asked % 2 == 0 and not out:
                inp = Input(Mission(inp.mission.items[:-1]))     # ends in the air
            out.append((inp, None))
        return out


def test_inputs_that_cannot_be_flown_are_rejected_before_flying(tmp_path, monkeypatch):
    monkeypatch.setitem(search.ALGORITHMS, "half-invalid", "tests.test_search:HalfInvalid")
    s, ev = campaign(tmp_path / "h.db", "half-invalid", n=5)
    assert s.rejected >= 5 and ev.calls == 5 and s.evaluations == 5
    assert all(SP.check(r[1]) is None for r in stored(tmp_path / "h.db", s.name))


def test_bad_input_is_one_line_and_loses_nothing(tmp_path):
    db = tmp_path / "b.db"
    s, _ = campaign(db, "hcrr", n=3)
    before = stored(db, s.name)
    with pytest.raises(InputError, match=r"already exists \(3 evaluations stored\): add --resume"):
        campaign(db, "hcrr", n=3)
    with pytest.raises(InputError, match=r"--seed: campaign 'paper-hcrr-seed1' .* has seed 1, not 2"):
        campaign(db, "hcrr", n=3, seed=2, resume=True, name=s.name)
    with pytest.raises(InputError, match=r"--algorithm: campaign .* runs 'hcrr', not 'random'"):
        campaign(db, "random", n=3, resume=True, name=s.name)
    edited = PAPER.text.replace("capacity_mah: 5100", "capacity_mah: 4000")
    assert edited != PAPER.text
    other = load_scenario_text(edited, PAPER.source)
    with pytest.raises(InputError, match=r"paper\.yaml: the scenario differs"):
        campaign(db, "hcrr", n=3, resume=True, scenario=other)
    # a comment or the layout is not the scenario: a campaign resumes with an edited but equal file
    campaign(db, "hcrr", n=3, resume=True, scenario=dataclasses.replace(PAPER, text=PAPER.text + "\n# edited\n"))
    with pytest.raises(InputError, match=r"hcrr\.climb: must be at least 1"):
        run_campaign(PAPER, "hcrr", 3, 1, tmp_path / "c.db", params={"climb": 0}, executor=SerialExecutor(None))
    with pytest.raises(InputError, match=r"--param: campaign .* cannot change on resume"):
        run_campaign(PAPER, "hcrr", 3, 1, db, resume=True, params={"climb": 3}, executor=SerialExecutor(None))
    with pytest.raises(InputError, match=r"--iterations: must be at least 1, got 0"):
        campaign(tmp_path / "d.db", "hcrr", n=0)
    assert stored(db, s.name) == before


def test_the_cli_reports_bad_input_with_exit_2(tmp_path, capsys):
    from harness.cli import main

    old = signal.getsignal(signal.SIGTERM)
    try:
        db = str(tmp_path / "x.db")
        assert main(["search", "--scenario", str(REPO / "scenarios/smoke.yaml"), "--db", db]) == 2
        assert "smoke.yaml: space: missing" in capsys.readouterr().err
        assert main(["search", "--scenario", str(REPO / "scenarios/paper.yaml"), "--algorithm", "ar",
                     "--param", "k=zero", "--db", db]) == 2
        assert "--param: k='zero' is not a number" in capsys.readouterr().err
        assert main(["search", "--scenario", str(REPO / "scenarios/paper.yaml"), "--algorithm", "ar",
                     "--param", "q=1", "--db", db]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "ar.q: unknown parameter of ar" in err
        assert main(["search", "--scenario", str(REPO / "scenarios/paper.yaml"), "--iterations", "0",
                     "--db", db]) == 2
        assert "--iterations: must be at least 1" in capsys.readouterr().err
        assert main(["search", "--scenario", str(REPO / "scenarios/paper.yaml"), "--workers", "30",
                     "--db", db]) == 2
        assert "--workers: 30 workers x 40 SITL instances from 0 do not fit" in capsys.readouterr().err
        assert not Path(db).exists()          # refused before the store was created
    finally:
        signal.signal(signal.SIGTERM, old)


def test_a_campaign_being_run_is_locked(tmp_path):
    db = tmp_path / "l.db"
    seen = []

    def evaluate(job):
        if not seen:
            seen.append(1)
            with pytest.raises(InputError, match="being run by another process"):
                campaign(db, "random", n=2, resume=True)
        return fake_evaluation(SP, job.input)

    run_campaign(PAPER, "random", 2, 1, db, executor=SerialExecutor(evaluate), warn=lambda m: None)
    assert seen


def test_progress_reports_every_stored_evaluation(tmp_path):
    lines: list[Progress] = []
    campaign(tmp_path / "p.db", "random", n=4, progress=lines.append)
    assert [p.done for p in lines] == [1, 2, 3, 4] and lines[-1].eta_s == 0
    assert "[4/4] best Diff" in lines[-1].line() and "ok " in lines[-1].line()


# -- the local process pool ----------------------------------------------------------------------
def fly_reporting_the_pool(setup, job):
    """A stand-in for FlightSetup.fly in the worker: reports its instance range, dies once if asked."""
    from harness.flying import executor

    marker = Path(job.log_dir) / "die-once"
    if marker.exists():
        marker.unlink()
        os._exit(3)
    pool = executor._POOL
    r = RunResult(Status.OK, reason=f"{pool.start},{pool.count},{os.getpid()}", consumed_mah=10.0)
    return Evaluation(job.input, r, RunResult(Status.OK, consumed_mah=10.0 + job.idx))


def test_local_executor_gives_each_worker_its_own_ports_and_retries_a_dead_worker(tmp_path):
    setup = FlightSetup.from_scenario(PAPER)
    rng = np.random.default_rng(0)
    jobs = []
    for i in range(6):
        d = tmp_path / str(i)
        d.mkdir()
        jobs.append(Job(i, SP.sample(rng), str(d)))
    (tmp_path / "4" / "die-once").touch()
    with LocalExecutor(2, setup, instance_base=200, fly=fly_reporting_the_pool) as ex:
        out = list(ex.map(jobs))
    assert sorted(j.idx for j, _ in out) == list(range(6))
    ranges = {tuple(map(int, ev.a.reason.split(",")[:2])) for _, ev in out}
    assert ranges <= {(200, 40), (240, 40)} and all(ev.b.consumed_mah == 10.0 + j.idx for j, ev in out)
    assert all(ev.a.status is Status.OK for _, ev in out)       # the job whose worker died ran again
    with pytest.raises(ValueError, match="do not fit"):
        LocalExecutor(20, setup, instance_base=0)
