"""The `surrogate` search: its legs, its ridge regression, its model of per-item charges, determinism and resume.

The search logic runs on synthetic evaluations (charges per item a known function of the leg), and
a `cpsdiff search --algorithm surrogate` process on the built-in pair is SIGKILLed in the middle of a
campaign whose model has taken over, then resumed: the stored inputs are the proposals an
uninterrupted campaign makes (replayed offline), each index once. The search is also in the
parametrised tests of tests/test_search.py (same seed, failures, foreign inputs, resume replays).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.campaigns import search
from harness.campaigns.search import legs as leglib
from harness.campaigns.search.ridge import Moments, fit
from harness.campaigns.space import InputSpace
from harness.campaigns.store import Store
from harness.config import load_scenario
from harness.model import Evaluation, Input, RunResult, Status
from tests.support import sigkill_when, sitl_gone, stored_count

REPO = Path(__file__).resolve().parents[1]
PAPER = load_scenario(REPO / "scenarios" / "paper.yaml")
SP = InputSpace.from_scenario(PAPER)
GSP = InputSpace.from_scenario(load_scenario(REPO / "scenarios" / "grammar.yaml"))
CPSDIFF = [sys.executable, "-m", "harness.cli"]
BASE = 400          # SITL instance numbers of the resume test (2 workers x 10: 400..419)
FAST = {"pool": 300, "local": 30}


def test_the_legs_of_vectors_are_those_of_their_decoded_inputs():
    rng = np.random.default_rng(3)
    X = rng.random((200, SP.dim))
    fast = leglib.legs(SP, X)
    slow = leglib.of_inputs(SP, [SP.decode(x) for x in X])
    for field in ("cmd", "north", "east", "up", "hold"):
        assert np.allclose(getattr(fast, field), getattr(slow, field), rtol=0, atol=1e-9), field
    f = leglib.features(fast)
    assert f.shape == (200, SP.slots, leglib.feature_count(SP))
    assert np.allclose(f, leglib.features(slow), rtol=0, atol=1e-9)
    lg = leglib.of_inputs(GSP, [GSP.sample(rng) for _ in range(50)])      # variable length: slots past the end
    g = leglib.features(lg)
    assert g.shape[2] == leglib.feature_count(GSP) and not lg.items.all()
    assert (g[~lg.items] == 0).all()


def test_ridge_from_running_sums_is_the_scaled_least_squares_and_exact_for_sums():
    rng = np.random.default_rng(0)
    F = np.column_stack([rng.normal(5, 2, 60), rng.normal(-1, 0.1, 60), np.ones(60), np.zeros(60)])
    y = 3.0 + F[:, 0] * 2.0 - F[:, 1] * 4.0 + rng.normal(0, 0.1, 60)
    m = Moments.empty(4)
    m.add(F[:25], y[:25])
    m.add(F[25:], y[25:])
    r = fit(m, lam=0.5)
    s = np.sqrt((F[:, :3] ** 2).mean(axis=0))
    Z = F[:, :3] / s
    w = np.linalg.solve(Z.T @ Z + 0.5 * np.eye(3), Z.T @ y)
    assert np.allclose(r.weights[:3], w, rtol=1e-9) and r.weights[3] == 0.0      # the column of zeros: 0
    assert np.allclose(r.predict(F), Z @ w, rtol=1e-9)
    assert r.predict(F[:7].sum(axis=0)) == pytest.approx(r.predict(F[:7]).sum(), rel=1e-12)   # a sum of rows
    draws = r.draws(np.random.default_rng(1), 400)
    assert np.array_equal(draws[:, 0], r.weights)
    assert np.allclose(draws[:, 1:].mean(axis=1), r.weights, atol=0.02)


def charges(inp: Input) -> tuple[list[float], list[float]]:
    """Made-up per-item charges, linear in the leg: A pays more per metre and per hold second than B."""
    lg = leglib.of_inputs(SP, [inp])
    f = leglib.features(lg)[0]
    base = f[:, 2 * len(leglib.COMMANDS):2 * len(leglib.COMMANDS) + len(leglib.BASE)]
    d, up, hold = base[:, 0], base[:, 2], base[:, 8]
    items = lg.items[0]
    a = (10.0 + 1.2 * d + 6.0 * hold + 2.0 * up)[items]
    b = (10.0 + 0.6 * d + 3.0 * hold + 2.0 * up)[items]
    return a.tolist(), b.tolist()


def evaluation(inp: Input) -> Evaluation:
    a, b = charges(inp)
    return Evaluation(inp, RunResult(Status.OK, consumed_mah=sum(a), per_item_mah=a),
                      RunResult(Status.OK, consumed_mah=sum(b), per_item_mah=b))


def drive(alg, n: int, batch: int = 2) -> list[Evaluation]:
    out: list[Evaluation] = []
    while len(out) < n:
        inputs = alg.ask(min(batch, n - len(out)))
        evs = [evaluation(i) for i in inputs]
        alg.tell(inputs, evs)
        out += evs
    return out


def test_the_model_learns_the_charges_per_item_and_finds_large_diffs():
    X = np.random.default_rng(9).random((50, SP.dim))
    want = np.array([evaluation(SP.decode(x)).diff for x in X])
    exact = search.create("surrogate", SP, 1, {**FAST, "lam": 1e-6}, batch=2)
    drive(exact, 30)
    got = exact._predictor()(leglib.features(leglib.legs(SP, X)))[0]
    assert np.max(np.abs(got - want)) < 1e-3                  # linear charges, (almost) no penalty: learnt
    alg = search.create("surrogate", SP, 1, FAST, batch=2)
    hist = drive(alg, 30)
    got = alg._predictor()(leglib.features(leglib.legs(SP, X)))[0]
    assert np.mean(np.abs(got - want)) < 0.01                 # the default penalty shrinks a little
    rnd = drive(search.create("random", SP, 1, batch=2), 30)
    assert max(e.diff for e in hist) > max(e.diff for e in rnd) + 0.05
    assert all(SP.check(e.input) is None for e in hist)
    assert len({e.input for e in hist}) == len(hist)           # min_dist: nothing flown twice


def test_same_seed_same_proposals_with_charges():
    runs = [[e.input for e in drive(search.create("surrogate", SP, seed, FAST, batch=2), 16)] for seed in (5, 5, 6)]
    assert runs[0] == runs[1] and runs[0] != runs[2]


def test_a_killed_surrogate_campaign_resumes_to_the_same_proposals(tmp_path):
    """Built-in pair, 2 workers, the model from the 3rd proposal on; SIGKILL once 4 are stored, then --resume."""
    db = tmp_path / "kill.db"
    n = 8
    args = CPSDIFF + ["search", "--scenario", str(REPO / "scenarios" / "paper.yaml"), "--algorithm", "surrogate",
                      "--param", "init=2", "--param", "pool=300", "--param", "local=30", "--iterations", str(n),
                      "--seed", "4", "--db", str(db), "--workers", "2", "--no-confirm", "--instance-base", str(BASE),
                      "--instances-per-worker", "10"]
    sigkill_when(args, tmp_path, tmp_path / "first.log", lambda: stored_count(db, "paper-surrogate-seed4") >= 4,
                 timeout=240)
    count = stored_count(db, "paper-surrogate-seed4")
    assert sitl_gone(20.0, instances=range(BASE, BASE + 20)) == []
    out = subprocess.run(args + ["--resume", "--json"], cwd=tmp_path, capture_output=True, timeout=300)
    assert out.returncode == 0, out.stderr.decode()[-2000:]
    summary = json.loads(out.stdout)
    assert summary["evaluations"] == n and summary["replayed"] == count and summary["new_evaluations"] == n - count
    with Store(db) as st:
        c = st.campaign("paper-surrogate-seed4")
        rows = st.evaluations(c.id)
        assert [se.idx for se in rows] == list(range(n))
        alg = search.create("surrogate", SP, 4, c.params["algorithm_params"], batch=2)
        for k in range(0, n, 2):                  # the uninterrupted campaign's proposals, replayed offline
            assert alg.ask(2) == [se.evaluation.input for se in rows[k:k + 2]], k
            alg.tell([se.evaluation.input for se in rows[k:k + 2]], [se.evaluation for se in rows[k:k + 2]])
        assert alg.charged == n and len(alg.told) == n
