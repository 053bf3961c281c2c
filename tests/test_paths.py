"""Every entry point with relative paths, from the repository root and from another folder, with spaces and a
non-ASCII letter in every folder name, on real ArduCopter against real PX4: every run ok.

The README's commands run from the repository root are the docs test's (tests/doccmds.py, `make docs-test`;
it flies `make real` (cpsdiff fly on the real pair, outputs under runs/) and the README's real promote and
fidelity lines, so the root half here leaves those out);
this is the other half: a user's own folder, their own scenario beside it, the shared builds named by
relative paths, and output folders with spaces. It is what broke both real families before: PX4's
start-up script split a run folder at its space, and ArduCopter was told to load parameter files by
paths relative to a folder it did not run in.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import ENABLE_HINT, REPO, real_autopilot

ARDUCOPTER = real_autopilot("arducopter")
PX4 = real_autopilot("px4")
BASE = "150"           # SITL instances 150..229 (real ArduCopter takes 0..255): no other test file uses these

# one waypoint: minimize has one item to try, so the whole chain stays a few real flights
TINY = """\
name: tiny
seed: 1
home: {lat: 40.4222, lon: -86.9322, alt: 180.0}
controllers: {a: "builtin:arducopter", b: "builtin:px4"}
budgets: {wall_time_s: 240}
fence: {lat_deg: [40.4220, 40.4224], lon_deg: [-86.9325, -86.9319], alt_m: [5, 20]}
missions:
  tiny:
    - {command: TAKEOFF, alt: 8}
    - {command: WAYPOINT, north: 15, alt: 8}
    - {command: LAND}
space:
  grammar:
    kind: fixed
    positions: [[TAKEOFF], [WAYPOINT], [LAND]]
  delay_s: [0, 2]
search:
  algorithm: random
  iterations: 1
  confirm: {top_k: 1, repeats: 1}
  promote: {top_k: 1, repeats: 1}
  workers: 1
"""


def _cpsdiff(cwd: Path, *args: str, timeout: float = 900.0) -> dict:
    p = subprocess.run([sys.executable, "-m", "harness.cli", *args], cwd=cwd, capture_output=True, text=True,
                       timeout=timeout)
    assert p.returncode == 0, f"cpsdiff {' '.join(args)}: exit {p.returncode}\n{p.stderr[-3000:]}\n{p.stdout[-2000:]}"
    return json.loads(p.stdout) if "--json" in args else {}


@pytest.fixture(params=["another folder", "the repository root"])
def where(request, tmp_path):
    """(the folder the commands run in, the folder under it every relative path of theirs points into)."""
    if request.param == "another folder":
        yield tmp_path / "my wörk dir", Path(".")
        return
    inside = Path("runs") / f"test paths {tmp_path.name} é"          # runs/ is the repository's ignored outputs
    try:
        yield Path(REPO), inside
    finally:
        shutil.rmtree(Path(REPO) / inside, ignore_errors=True)


@pytest.mark.skipif(not (ARDUCOPTER and PX4), reason=ENABLE_HINT)
def test_every_entry_point_with_relative_paths_and_spaces_on_the_real_pair(where):
    cwd, rel = where
    here = cwd / rel                                   # where the outputs go; every path below is relative to cwd
    (here / "scen arios").mkdir(parents=True)
    (here / "scen arios" / "tiny.yaml").write_text(TINY)
    ac = "arducopter:" + os.path.relpath(ARDUCOPTER, cwd)
    px4 = "px4:" + os.path.relpath(PX4, cwd)
    scen = str(rel / "scen arios" / "tiny.yaml")
    common = ("--instance-base", BASE)

    def at(name: str) -> str:
        return str(rel / name)

    # from the repository root the docs test (tests/doccmds.py, CI's step after this suite) runs `make real` (fly
    # on the real pair, relative outputs) and the README's real promote and fidelity lines as typed; the root
    # half here flies the rest
    root = cwd == Path(REPO)
    fly = {} if root else _cpsdiff(cwd, "fly", "--scenario", scen, "--mission", "tiny", "--a", ac, "--b", px4,
                   "--out", at("out put/fly é"), "--json")
    if not root:
        assert (fly["a"]["status"], fly["b"]["status"]) == ("ok", "ok"), (fly["a"]["reason"], fly["b"]["reason"])
        assert Path(fly["logs"]) == here / "out put" / "fly é"
        assert (here / "out put" / "fly é" / "b" / "px4" / "rootfs").is_dir()            # moved back in place
        assert not (here / "out put" / "fly é" / "b" / "px4").is_symlink()

    s = _cpsdiff(cwd, "search", "--scenario", scen, "--a", ac, "--b", px4, "--db", at("res ults/tiny real.db"),
                 "--seed", "2", *common, "--json")
    assert s["evaluations"] == 1 and s["status_counts"]["pair"] == {"ok": 1}, s["status_counts"]
    assert s["confirmation"][0]["statuses"] == ["ok"], s["confirmation"]

    c = _cpsdiff(cwd, "confirm", at("res ults/tiny real.db"), "--top-k", "1", "--repeats", "2", *common, "--json")
    assert [f["statuses"] for f in c["findings"]] == [["ok", "ok"]], c     # the search's re-flight and this one

    m = _cpsdiff(cwd, "minimize", at("res ults/tiny real.db"), "--evaluation", "best", "--share", "0.5",
                 "--out", at("mini mal"), *common, "--json")
    assert all(step["status"] == "ok" for step in m["steps"] if step["flown"]), m["steps"]
    assert any(p.suffix == ".plan" for p in (here / "mini mal").iterdir())

    stores = [at("res ults/tiny real.db")]
    if not root:
        p = _cpsdiff(cwd, "promote", at("res ults/tiny real.db"), "--a", ac, "--b", px4, "--top", "1", "--repeats",
                     "1", *common, "--json")
        assert [x["statuses"] for x in p["promoted"]] == [["ok"]], p

        f = _cpsdiff(cwd, "fidelity", "--scenario", scen, "--mission", "tiny", "--real-a", ac, "--real-b", px4,
                     "--repeats", "1", "--db", at("res ults/fidelity é.db"), "--workers", "1", *common, "--json")
        rows = f["rows"]
        assert all(r[side]["builtin_status"] == "ok" and r[side]["real_statuses"] == ["ok"]
                   for r in rows for side in ("a", "b")), rows
        stores.append(at("res ults/fidelity é.db"))

    _cpsdiff(cwd, "report", *stores, "--out", at("the report"))
    assert (here / "the report" / "report.md").is_file() and (here / "the report" / "best.plan").is_file()
    assert not any(here.joinpath(n).exists() for n in ("results", "runs")), "a default leaked into the folder"
    assert cwd == Path(REPO) or not list(Path(REPO).glob("res ults*")), "a path was taken relative to the repository"
