"""The built-ins' flights pinned: any change that moves a figure says so here.

Smoke and the paper's Fig. 3 horizontal and zigzag missions on both built-ins, through `cpsdiff fly
--json` as a user types it, with every C module and with CPSDIFF_PURE_PYTHON=1 (both must give the
pinned values): the energy, flight time, per-item energy and distance as exact floats, a digest of
each trace.npz's arrays, and the digest earlier work recorded for each mission (sha256 of the
`--json` object without its wall times and log folder, sorted keys: smoke 9211e080d68f, Fig. 3
horizontal 8066eb5ca486, zigzag e0fc9662ab91). Then a 30-evaluation AR campaign on the paper space
(seed 1, 2 workers, no confirmation): a digest of every stored evaluation (its input, seed, both
runs' stored figures without wall time and log folder, its Diff).

A change that is meant to fly differently (a fidelity fix) re-pins these values in the same commit
and says why; `python -m tests.test_pinned_flights` prints the current values in this file's form.
The campaign uses SITL instances 120-139.
"""
from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CPSDIFF = [sys.executable, "-m", "harness.cli"]
FLIGHTS = {"smoke": ("scenarios/smoke.yaml", None),
           "horizontal": ("scenarios/fig3.yaml", "horizontal"),
           "zigzag": ("scenarios/fig3.yaml", "zigzag")}
CAMPAIGN_ARGS = ("--scenario", "scenarios/paper.yaml", "--algorithm", "ar", "--iterations", "30", "--seed", "1",
                 "--workers", "2", "--no-confirm", "--instance-base", "120", "--instances-per-worker", "10")


@dataclass(frozen=True)
class Figures:
    """One side's pinned `--json` figures."""

    consumed_mah: float
    flight_time_s: float
    per_item_mah: list[float]
    distance_m: float


PINNED = {
    'smoke': {
        'a': Figures(consumed_mah=297.8148611111111, flight_time_s=40.6575, per_item_mah=[59.699305555555554, 78.80395833333333, 159.31159722222222], distance_m=51.43057486497938),
        'b': Figures(consumed_mah=235.44336805555554, flight_time_s=33.6975, per_item_mah=[73.70399305555556, 63.02645833333333, 98.67958333333333, 0.03333333333333333], distance_m=50.250592655123725),
    },
    'horizontal': {
        'a': Figures(consumed_mah=1200.4185416666667, flight_time_s=149.6375, per_item_mah=[92.75097222222222, 888.2870138888889, 219.38055555555556], distance_m=1041.9500814636638),
        'b': Figures(consumed_mah=1816.9744791666667, flight_time_s=240.3375, per_item_mah=[119.71315972222222, 1546.9597916666667, 150.26819444444445, 0.03333333333333333], distance_m=1040.4226057617416),
    },
    'zigzag': {
        'a': Figures(consumed_mah=1136.9111805555556, flight_time_s=143.4975, per_item_mah=[92.75097222222222, 130.3975, 134.7776388888889, 136.059375, 135.7461111111111, 136.03131944444445, 152.22145833333335, 218.92680555555555], distance_m=852.0040070799433),
        'b': Figures(consumed_mah=1625.6090625, flight_time_s=215.2575, per_item_mah=[119.71315972222222, 185.39784722222223, 232.57611111111112, 233.7825, 234.5520138888889, 233.9115277777778, 235.90229166666666, 149.74027777777778, 0.03333333333333333], distance_m=855.2523298614237),
    },
}
JSON_DIGESTS = {'smoke': '351a19de35fc', 'horizontal': 'fdb4cb2361e3', 'zigzag': '7d0966f349a4'}
TRACE_DIGESTS = {
    'smoke': {'a': '9712c9f0c2f362c7', 'b': 'db9dee5af55ede3f'},
    'horizontal': {'a': '3884fb3b738066a1', 'b': '827473ab2e173c61'},
    'zigzag': {'a': 'fe4085af2fbf2c98', 'b': '5bbefb398f1423ca'},
}
CAMPAIGN = (
    'bd802079e004', '9517cc0cf403', '21280cd0357a', '893c9cd9c043', 'e4eea02ca5d2', '30a57f70c905',
    'ae8622c3f9ff', 'b77ab55e8e24', 'fc195d0def49', '9e84923092aa', '28124a283f68', '66078a60d66e',
    '56ba931f7e0f', 'd27b72296cc2', '6129e3534cc5', '4d6d177241d7', '88470c2a575a', '3755da58a694',
    '87040c8cdb73', '816771e2c764', '878c4fc84703', 'efd5d4b30a5f', '203a92e8072d', 'f39f219e1805',
    '9c986dcbca9b', '6bdc29c57ceb', '598f9698aeb2', '6bd80013fc75', 'e0ac05e34669', '4c9a19633824',
)


def _env(code: str) -> dict[str, str]:
    """The environment of a run with every C module ("c") or the Python code everywhere ("python")."""
    env = {k: v for k, v in os.environ.items() if k != "CPSDIFF_PURE_PYTHON"}
    if code == "python":
        env["CPSDIFF_PURE_PYTHON"] = "1"
    return env


def json_digest(out: dict[str, Any]) -> str:
    """The recorded digest of a `fly --json` object: sha256 of it without wall times and log folder."""
    d = {k: v for k, v in out.items() if k not in ("wall_s", "logs")}
    for side in "ab":
        d[side] = {k: v for k, v in d[side].items() if k != "wall_s"}
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


def trace_digest(path: Path) -> str:
    """sha256 of a trace.npz's arrays' bytes, in name order."""
    h = hashlib.sha256()
    with np.load(path) as z:
        for name in sorted(z.files):
            h.update(z[name].tobytes())
    return h.hexdigest()[:16]


def evaluation_digests(db: Path) -> tuple[str, ...]:
    """One digest per stored evaluation, in index order: input, seed, both runs (no wall time, log folder), Diff."""
    con = sqlite3.connect(db)
    try:
        rows = con.execute("SELECT input, seed, a, b, diff FROM evaluations ORDER BY idx").fetchall()
    finally:
        con.close()
    out = []
    for inp, seed, a, b, diff in rows:
        sides = {s: {k: v for k, v in json.loads(t).items() if k not in ("wall_s", "log_dir")}
                 for s, t in (("a", a), ("b", b))}
        record = {"input": json.loads(inp), "seed": seed, **sides, "diff": diff}
        out.append(hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:12])
    return tuple(out)


def fly(mission: str, code: str, out: Path) -> dict[str, Any]:
    """`cpsdiff fly --json` of one pinned mission; its JSON object."""
    scenario, name = FLIGHTS[mission]
    args = ["fly", "--scenario", scenario, *(("--mission", name) if name else ()), "--json", "--out", str(out)]
    r = subprocess.run([*CPSDIFF, *args], cwd=REPO, env=_env(code), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout)


def figures(side: dict[str, Any]) -> Figures:
    """A side of a `fly --json` object as pinned figures."""
    return Figures(side["consumed_mah"], side["flight_time_s"], side["per_item_mah"], side["distance_m"])


@pytest.mark.parametrize("code", ["c", "python"])
@pytest.mark.parametrize("mission", list(FLIGHTS))
def test_flight_gives_the_pinned_figures_and_traces(mission, code, tmp_path):
    out = fly(mission, code, tmp_path / "run")
    for side in "ab":
        assert out[side]["status"] == "ok", out[side]["reason"]
        assert figures(out[side]) == PINNED[mission][side], f"{mission} {side} ({code}): a figure moved"
        assert trace_digest(tmp_path / "run" / side / "trace.npz") == TRACE_DIGESTS[mission][side], \
            f"{mission} {side} ({code}): the trace moved"
    assert json_digest(out) == JSON_DIGESTS[mission]


def test_campaign_stores_the_pinned_evaluations(tmp_path):
    db = tmp_path / "c.db"
    r = subprocess.run([*CPSDIFF, "search", *CAMPAIGN_ARGS, "--db", str(db), "--json"], cwd=REPO, env=_env("c"),
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    got = evaluation_digests(db)
    moved = [i for i, (g, p) in enumerate(zip(got, CAMPAIGN)) if g != p]
    assert len(got) == len(CAMPAIGN) and not moved, f"evaluations that moved: {moved}"


def main() -> None:
    """Print the current values (C modules) in this file's form, for a commit that re-pins them."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        pinned, digests, traces = {}, {}, {}
        for mission in FLIGHTS:
            out = fly(mission, "c", Path(tmp) / mission)
            pinned[mission] = {s: figures(out[s]) for s in "ab"}
            digests[mission] = json_digest(out)
            traces[mission] = {s: trace_digest(Path(tmp) / mission / s / "trace.npz") for s in "ab"}
        db = Path(tmp) / "c.db"
        subprocess.run([*CPSDIFF, "search", *CAMPAIGN_ARGS, "--db", str(db)], cwd=REPO, env=_env("c"),
                       check=True, capture_output=True)
        print("PINNED = {")
        for mission, sides in pinned.items():
            print(f"    {mission!r}: {{")
            for s, f in sides.items():
                print(f"        {s!r}: {f!r},")
            print("    },")
        print("}")
        print(f"JSON_DIGESTS = {digests!r}")
        print(f"TRACE_DIGESTS = {traces!r}")
        print(f"CAMPAIGN = {evaluation_digests(db)!r}")


if __name__ == "__main__":
    main()
