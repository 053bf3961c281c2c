"""Bad input through the real `cpsdiff` command line: one line, exit code 2, nothing started or stored.

Every case runs `python -m harness.cli ...` as a user would and checks that it
* exits with code 2 and prints exactly one line on stderr, `cpsdiff COMMAND: error: ...`, naming
  the file or flag and the field at fault, and nothing on stdout;
* starts no process: a `sitecustomize` on the child's PYTHONPATH records every Python process that
  starts (SITL, bridge and worker processes are Python) and every subprocess / exec / fork / spawn
  any of them makes (real autopilot binaries), and the process table is watched while it runs for
  built-in SITL processes working in the case's folder (tests/support.py sitl_processes);
* creates or changes no file: the case's folder (the store, the log folder) is the same afterwards.

No case gets as far as a flight, so each takes about as long as the command's imports. A full disk
during a campaign is simulated in this process (a store write raising ENOSPC) with a fake executor.
"""
from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import shutil
import signal
import sqlite3
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import pytest

from harness.station.missionfile import plan_document
from harness.model import Command, Evaluation, Home, Input, Mission, MissionItem, RunResult, Status
from tests.support import sitl_processes

REPO = Path(__file__).resolve().parents[1]
CPSDIFF = [sys.executable, "-m", "harness.cli"]
SMOKE = str(REPO / "scenarios" / "smoke.yaml")        # a fence, a named mission
PAPER = str(REPO / "scenarios" / "paper.yaml")        # an input space
HOME = Home(40.4222, -86.9322, 180.0)
# Root is not stopped by permission bits; without its capabilities (setpriv) it is, like any user.
WITHOUT_CAPABILITIES = ["setpriv", "--inh-caps=-all", "--bounding-set=-all", "--"]

# Loaded by every Python process the case starts (the child's PYTHONPATH starts with its folder).
SITECUSTOMIZE = '''
import os, sys
_log = os.environ.get("CPSDIFF_TEST_PROCESS_LOG")
if _log:
    with open(_log, "a") as f:
        f.write(f"start {os.getpid()} {os.getppid()}\\n")
    _EVENTS = {"subprocess.Popen", "os.posix_spawn", "os.exec", "os.fork", "os.forkpty", "os.system", "os.spawn"}
    def _hook(event, args):
        if event in _EVENTS:
            with open(_log, "a") as f:
                f.write(f"{event} {os.getpid()} {args!r:.300}\\n")
    sys.addaudithook(_hook)
if os.environ.get("CPSDIFF_TEST_PORTS_BUSY"):        # every SITL instance's ports "in use"
    import harness.flying.launch
    harness.flying.launch.instance_ports_free = lambda instance: False
'''


# -- running a case ----------------------------------------------------------------------------------
@dataclass
class Outcome:
    """What one run of the command line did."""

    code: int
    stdout: str
    stderr: str
    processes: list[str]          # the probe's lines: "start PID PPID" per Python process, one per spawn
    sitl: set[int] = field(default_factory=set)


@pytest.fixture(scope="module")
def probe(tmp_path_factory) -> Path:
    """A folder with the sitecustomize every child Python process loads."""
    folder = tmp_path_factory.mktemp("probe")
    (folder / "sitecustomize.py").write_text(SITECUSTOMIZE)
    return folder


def snapshot(folder: Path) -> dict[str, tuple]:
    """Every file and folder under `folder`: kind, size and content hash (a symlink's target, a FIFO's
    or device's kind: nothing is read through them, so a FIFO cannot block the snapshot)."""
    out: dict[str, tuple] = {}
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder)] = ("dir",)
        for f in files:
            p = os.path.join(root, f)
            mode = os.lstat(p).st_mode
            if stat.S_ISLNK(mode):
                out[os.path.relpath(p, folder)] = ("link", os.readlink(p))
                continue
            if not stat.S_ISREG(mode):
                out[os.path.relpath(p, folder)] = ("special", stat.S_IFMT(mode))
                continue
            try:
                data = Path(p).read_bytes()
            except OSError:
                data = b"<unreadable>"
            out[os.path.relpath(p, folder)] = ("file", len(data), hashlib.sha256(data).hexdigest())
    return out


def cpsdiff(args: list[str], work: Path, probe: Path, env: dict[str, str] | None = None,
            prefix: list[str] | None = None, timeout: float = 60.0, command: list[str] = CPSDIFF) -> Outcome:
    """Run `cpsdiff ARGS` from the repository (cwd=REPO), watching for processes working under `work`."""
    log_dir = Path(tempfile.mkdtemp(prefix="cpsdiff-proclog-"))
    log = log_dir / "processes.log"
    log.touch()
    child_env = dict(os.environ, CPSDIFF_TEST_PROCESS_LOG=str(log),
                     PYTHONPATH=os.pathsep.join([str(probe), str(REPO)]), **(env or {}))
    seen: set[int] = set()
    proc = None
    try:
        with open(log_dir / "stdout", "wb") as out, open(log_dir / "stderr", "wb") as err:   # files: never a full pipe
            proc = subprocess.Popen((prefix or []) + command + args, cwd=REPO, env=child_env, stdout=out,
                                    stderr=err, start_new_session=True)
        deadline = time.monotonic() + timeout
        while proc.poll() is None:
            seen.update(sitl_processes(under=str(work)))
            if time.monotonic() > deadline:
                pytest.fail(f"cpsdiff {' '.join(args)} still running after {timeout} s: it started something")
            time.sleep(0.05)
        seen.update(sitl_processes(under=str(work)))
        result = Outcome(proc.returncode, (log_dir / "stdout").read_text(errors="replace"),
                         (log_dir / "stderr").read_text(errors="replace"), log.read_text().splitlines(), seen)
    finally:
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        shutil.rmtree(log_dir, ignore_errors=True)
    return result


def assert_refused(out: Outcome, command: str, expect: tuple[str, ...]) -> str:
    """Exit 2, one line on stderr naming what `expect` lists, nothing on stdout, no process started."""
    lines = out.stderr.splitlines()
    assert out.code == 2, (out.code, out.stderr[-3000:])
    assert len(lines) == 1 and out.stderr.endswith("\n"), out.stderr[-3000:]
    line = lines[0]
    assert line.startswith(f"cpsdiff {command}: error: "), line
    for text in expect:
        assert text in line, (text, line)
    assert out.stdout == "", out.stdout[-2000:]
    started = [p for p in out.processes if p.startswith("start ")]
    assert len(started) == 1 and len(out.processes) == 1, out.processes     # only the command itself
    assert not out.sitl, f"SITL processes started: {out.sitl}"
    return line


def test_the_probe_sees_every_process_a_command_starts(tmp_path, probe):
    """The checks below can fail: a command that starts a Python process and a binary is seen doing so."""
    code = "import subprocess, sys; subprocess.run([sys.executable, '-c', 'pass']); subprocess.run(['true'])"
    out = cpsdiff(["-c", code], tmp_path, probe, command=[sys.executable])
    assert out.code == 0, out.stderr
    assert [p.split()[0] for p in out.processes] == ["start", "subprocess.Popen", "start", "subprocess.Popen"]


# -- mission files -----------------------------------------------------------------------------------
T = MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0)
W = MissionItem(Command.WAYPOINT, 40.4223, -86.9322, 10.0, param1=1.0)
L = MissionItem(Command.LAND, 40.4223, -86.9322, 0.0)


def wpl(*rows: tuple) -> str:
    """A QGC WPL 110 file: home, then one (command, param1, lat, lon, alt[, param2]) per item, frame 3."""
    lines = ["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t40.4222\t-86.9322\t180\t1"]
    for seq, (cmd, p1, lat, lon, alt, *p2) in enumerate(rows, start=1):
        lines.append("\t".join(str(v) for v in (seq, 0, 3, cmd, p1, p2[0] if p2 else 0, 0, 0, lat, lon, alt, 1)))
    return "\n".join(lines) + "\n"


def plan(items: tuple[MissionItem, ...], edit: Callable[[dict], None] | None = None) -> str:
    """A QGroundControl .plan of `items`, changed by `edit` (json writes NaN and Infinity as such)."""
    doc = plan_document(Mission(items), HOME)
    if edit:
        edit(doc)
    return json.dumps(doc, indent=1)


def _param(i: int, k: int, value: object) -> Callable[[dict], None]:
    def edit(doc: dict) -> None:
        doc["mission"]["items"][i]["params"][k] = value
    return edit


def _command(i: int, value: object) -> Callable[[dict], None]:
    def edit(doc: dict) -> None:
        doc["mission"]["items"][i]["command"] = value
    return edit


TAKE, WPT, LAND = ((22, 0, 0, 0, 10), (16, 1, 40.4223, -86.9322, 10), (21, 0, 0, 0, 0))
CALM = "name: calm\n"          # no fence: altitudes are held to 0 .. 1000 m above home

# (case id, file name, its text, the scenario's text (None: smoke.yaml, with a fence), what the line names)
MISSION_FILES = [
    ("empty-waypoints", "empty.waypoints", wpl(), CALM, ("empty.waypoints: mission: empty mission",)),
    ("empty-plan", "empty.plan", plan(()), CALM, ("empty.plan: mission.items: empty mission",)),
    ("no-takeoff", "no-takeoff.waypoints", wpl(WPT, LAND), CALM,
     ("no-takeoff.waypoints:3: command: WAYPOINT while on the ground: a mission starts with TAKEOFF",)),
    ("land-first", "land-first.plan", plan((L, T, L)), CALM,
     ("land-first.plan: mission.items[0].command: LAND while on the ground",)),
    ("no-land", "no-land.waypoints", wpl(TAKE, WPT), CALM,
     ("no-land.waypoints:4: command: the mission ends in the air",)),
    ("takeoff-airborne", "twice.plan", plan((T, W, T, L)), CALM,
     ("twice.plan: mission.items[2].command: TAKEOFF while airborne",)),
    ("negative-hold", "my.plan", plan((T, W, L), _param(1, 0, -2)), CALM,
     ("my.plan: mission.items[1].params[0]: hold -2 s is negative",)),
    ("nan-hold", "nan.waypoints", wpl(TAKE, (16, "nan", 40.4223, -86.9322, 10), LAND), CALM,
     ("nan.waypoints:4: param1: hold is not a number",)),
    ("null-hold", "null.plan", plan((T, W, L), _param(1, 0, None)), CALM,
     ("null.plan: mission.items[1].params[0]: hold is not a number",)),
    ("infinite-hold", "inf.plan", plan((T, W, L), _param(1, 0, math.inf)), CALM,
     ("inf.plan: mission.items[1].params[0]: inf is not a finite number",)),
    ("long-hold", "long.waypoints", wpl(TAKE, (16, 4000, 40.4223, -86.9322, 10), LAND), CALM,
     ("long.waypoints:4: param1: hold 4000 s is above 3600 s",)),
    ("negative-loiter", "loiter.waypoints", wpl(TAKE, (19, -1, 40.4223, -86.9322, 10), LAND), CALM,
     ("loiter.waypoints:4: param1: loiter time -1 s is negative",)),
    ("negative-speed", "speed.plan",
     plan((T, MissionItem(Command.DO_CHANGE_SPEED, param1=1, param2=3, param3=-1), W, L), _param(1, 1, -3)), CALM,
     ("speed.plan: mission.items[1].params[1]: speed -3 m/s is outside (0, 30] m/s",)),
    ("10000-items", "many.waypoints", wpl(TAKE, *[WPT] * 9998, LAND), CALM,
     ("many.waypoints: mission: 10000 items: at most 700",)),
    ("10000-km-no-fence", "high.plan", plan((T, W, L), _param(0, 6, 1e7)), CALM,
     ("high.plan: mission.items[0].params[6]: alt 1e+07 m is above 1000 m",)),
    ("10000-km-fence", "high.plan", plan((T, W, L), _param(0, 6, 1e7)), None,
     ("high.plan: mission high: item 0 (TAKEOFF): alt 1e+07 m is outside fence.alt_m [5, 20]",)),
    ("fractional-command", "frac.plan", plan((T, W, L), _command(1, 16.5)), CALM,
     ("frac.plan: mission.items[1].command: 16.5 is not a whole command number",)),
    ("unsupported-command", "jump.plan", plan((T, W, L), _command(1, 177)), CALM,
     ("jump.plan: mission.items[1].command: unsupported command 177",)),
    ("latitude", "lat.plan", plan((T, W, L), _param(1, 4, 95.0)), CALM,
     ("lat.plan: mission.items[1].params[4]: 95.0 is not a valid coordinate",)),
    ("deep-plan", "deep.plan", "[" * 100_000 + "]" * 100_000, CALM, ("deep.plan: json: nested too deeply",)),
    ("integer-beyond-float", "big.plan", plan((T, W, L), _param(1, 4, 10 ** 400)), CALM,
     ("big.plan: mission.items[1].params[4]: 1000000", "is too large for a number")),
    ("integer-5000-digits", "huge.plan", plan((T, W, L), _param(1, 4, "N")).replace('"N"', "7" * 5000), CALM,
     ("huge.plan: json: a number has more than 4300 digits",)),
]


@pytest.mark.parametrize("name, text, scenario, expect", [c[1:] for c in MISSION_FILES],
                         ids=[c[0] for c in MISSION_FILES])
def test_bad_mission_file_is_refused_before_anything_starts(tmp_path, probe, name, text, scenario, expect):
    work = tmp_path / "work"
    work.mkdir()
    (work / name).write_text(text)
    sc = SMOKE
    if scenario is not None:
        (work / "scenario.yaml").write_text(scenario)
        sc = str(work / "scenario.yaml")
    before = snapshot(work)
    out = cpsdiff(["fly", "--scenario", sc, "--mission-file", str(work / name), "--out", str(work / "out")],
                  work, probe)
    assert_refused(out, "fly", expect)
    assert snapshot(work) == before


# -- values on the command line -------------------------------------------------------------------
FLY = ["fly", "--scenario", SMOKE, "--mission", "smoke"]
SITL = ["sitl", "--autopilot", "px4", "--instance", "397"]
PHYSICS = ["physics", "--link", "px4-hil", "--instance", "397"]
BIG_SEED = str(2 ** 63)

# (case id, arguments (the test adds --out / --db in its folder where the command takes one), what the line names)
VALUES = [
    ("fly-wind-nan", FLY + ["--wind", "nan,5"], ("--wind: wind direction nan is not a finite number",)),
    ("fly-wind-1e9", FLY + ["--wind", "0,1e9"], ("--wind: wind speed 1000000000.0 m/s is outside 0 .. 30 m/s",)),
    ("fly-wind-shape", FLY + ["--wind", "270"], ("--wind: expected DIR,SPEED",)),
    ("fly-gust-negative-duration", FLY + ["--gust", "0,5,-1,10"], ("--gust: gust duration -1.0 s is outside (0, 600] s",)),
    ("fly-gust-long", FLY + ["--gust", "0,5,700,10"], ("--gust: gust duration 700.0 s is outside (0, 600] s",)),
    ("fly-gust-speed", FLY + ["--gust", "0,40,3,10"], ("--gust: gust speed 40.0 m/s is outside 0 .. 30 m/s",)),
    ("fly-gust-start", FLY + ["--gust", "0,5,3,-1"], ("--gust: gust start -1.0 s is outside 0 .. 86400 s",)),
    ("fly-seed-negative", FLY + ["--seed", "-5"], ("--seed: -5 is negative",)),
    ("fly-seed-2**63", FLY + ["--seed", BIG_SEED], ("--seed: 9223372036854775808 is too large",)),
    ("fly-seed-fraction", FLY + ["--seed", "1.5"], ("--seed: invalid int value: '1.5'",)),
    ("fly-speedup-negative", FLY + ["--speedup", "-1"], ("--speedup: -1.0 is negative",)),
    ("fly-speedup-nan", FLY + ["--speedup", "nan"], ("--speedup: nan is not a finite number",)),
    ("sitl-wind-nan", SITL + ["--wind", "nan,5"], ("--wind: wind direction nan is not a finite number",)),
    ("sitl-gust-negative-duration", SITL + ["--gust", "0,5,-1,10"], ("--gust: gust duration -1.0 s",)),
    ("sitl-seed-negative", SITL + ["--seed", "-5"], ("--seed: -5 is negative",)),
    ("sitl-speedup-negative", SITL + ["--speedup", "-1"], ("--speedup: -1.0 is negative",)),
    ("sitl-home", SITL + ["--home", "95,0,180"], ("--home: lat 95.0 is outside [-90, 90]",)),
    ("physics-wind-1e9", PHYSICS + ["--wind", "0,1e9"], ("--wind: wind speed 1000000000.0 m/s",)),
    ("physics-seed-2**63", PHYSICS + ["--seed", BIG_SEED], ("--seed: 9223372036854775808 is too large",)),
    ("search-seed-negative", ["search", "--scenario", PAPER, "--seed", "-5"], ("--seed: -5 is negative",)),
    ("search-seed-2**63", ["search", "--scenario", PAPER, "--seed", BIG_SEED], ("--seed: 9223372036854775808 is too large",)),
    # port numbers (issue 24 item 5, class 3)
    ("sitl-gcs-port-70000", SITL + ["--gcs", "udp:127.0.0.1:70000"],
     ("--gcs: 'udp:127.0.0.1:70000': port 70000 is not a port number (1..65535)",)),
    ("sitl-gcs-port-negative", SITL + ["--gcs", "udp:127.0.0.1:-1"], ("--gcs: 'udp:127.0.0.1:-1': port -1 is not",)),
    ("sitl-instance-10000", SITL + ["--instance", "10000"], ("--instance: 10000 is outside 0..500",)),
    ("sitl-instance-negative", SITL + ["--instance", "-1"], ("--instance: -1 is outside 0..500",)),
    ("physics-port-70000", PHYSICS + ["--port", "70000"], ("--port: 70000 is not a port number (0..65535)",)),
    ("physics-port-negative", PHYSICS + ["--port", "-3"], ("--port: -3 is not a port number",)),
    ("physics-instance-9999", PHYSICS + ["--instance", "9999"], ("--instance: 9999 is outside 0..500",)),
    ("physics-gate-port-70000", PHYSICS + ["--gate", "127.0.0.1:70000"],
     ("--gate '127.0.0.1:70000': port 70000 is not a port number",)),
    ("physics-gate-port-text", PHYSICS + ["--gate", "127.0.0.1:abc"], ("--gate '127.0.0.1:abc': expected HOST:PORT",)),
    # built-in parameters the real autopilot refuses (class 7)
    ("sitl-param-unknown", SITL + ["--param", "NOPE=3"], ("--param: unknown parameter NOPE for the built-in px4",)),
    ("sitl-param-1e39", SITL + ["--param", "MPC_XY_CRUISE=1e39"],
     ("--param: parameter MPC_XY_CRUISE=1e+39 is too large for a MAVLink parameter",)),
    ("fly-px4-cruise-negative", FLY + ["--a", "builtin:px4?MPC_XY_CRUISE=-5"],
     ("--a: parameter MPC_XY_CRUISE=-5 is outside its range 3..20 m/s (PX4 main 02e73e3b",)),
    ("fly-px4-cruise-0", FLY + ["--b", "builtin:px4?MPC_XY_CRUISE=0"], ("--b: parameter MPC_XY_CRUISE=0 is outside its range 3..20",)),
    ("fly-arducopter-speed-negative", FLY + ["--a", "builtin:arducopter?WPNAV_SPEED=-500"],
     ("--a: parameter WPNAV_SPEED=-500 is outside its range 10..2000 cm/s (ArduCopter's documented @Range)",)),
    ("fly-arducopter-renamed", FLY + ["--a", "builtin:arducopter?WP_SPD=50"], ("--a: parameter WP_SPD=50 is outside its range 0.1..20 m/s",)),
    ("fly-px4-enumeration", FLY + ["--b", "builtin:px4?RTL_CONE_ANG=30"], ("--b: parameter RTL_CONE_ANG=30 is not one of 0, 25, 45",)),
    ("fly-arducopter-bitmask-fraction", FLY + ["--a", "builtin:arducopter?MIS_OPTIONS=1.5"],
     ("--a: parameter MIS_OPTIONS=1.5 must be a whole number",)),
    ("fly-builtin-unknown", FLY + ["--a", "builtin:px4?MPC_XY_CRUIS=8"],
     ("--a: unknown parameter MPC_XY_CRUIS for the built-in px4 (did you mean MPC_XY_CRUISE?)",)),
    ("fly-builtin-1e39", FLY + ["--b", "builtin:px4?MPC_XY_CRUISE=1e39"],
     ("--b: parameter MPC_XY_CRUISE=1e39 is too large for a MAVLink parameter (a float32",)),
    ("fly-real-1e39", FLY + ["--b", "px4:/nonexistent/px4?MPC_XY_CRUISE=1e39"], ("--b: parameter MPC_XY_CRUISE=1e39 is too large",)),
    ("fly-builtin-twice", FLY + ["--a", "builtin:px4?MPC_XY_CRUISE=8&MPC_XY_CRUISE=9"],
     ("--a: parameter MPC_XY_CRUISE is given twice in 'builtin:px4?MPC_XY_CRUISE=8&MPC_XY_CRUISE=9'",)),
    ("fly-builtin-two-spellings", FLY + ["--a", "builtin:arducopter?WP_SPD=5&WPNAV_SPEED=500"],
     ("--a: parameter WPNAV_SPEED and WP_SPD are one parameter (WPNAV_SPEED)",)),
    ("fly-real-twice", FLY + ["--b", "arducopter:/nonexistent/arducopter?WPNAV_SPEED=500&WPNAV_SPEED=600"],
     ("--b: parameter WPNAV_SPEED is given twice",)),
    ("fly-option-twice", FLY + ["--b", "builtin:px4?physics=px4-hil&physics=px4-hil"], ("--b: option physics is given twice",)),
    ("search-builtin-out-of-range", ["search", "--scenario", PAPER, "--a", "builtin:px4?MPC_XY_CRUISE=0"],
     ("--a: parameter MPC_XY_CRUISE=0 is outside its range",)),
    # counts of every subcommand, checked before the scenario or the store is read (class 8)
    ("fly-repeats-0", ["fly", "--scenario", "/nonexistent/s.yaml", "--repeats", "0"], ("--repeats: must be at least 1, got 0",)),
    ("fly-repeats-negative", FLY + ["--repeats", "-2"], ("--repeats: must be at least 1, got -2",)),
    ("search-iterations-0", ["search", "--scenario", "/nonexistent/s.yaml", "--iterations", "0"],
     ("--iterations: must be at least 1, got 0",)),
    ("search-workers-0", ["search", "--scenario", PAPER, "--workers", "0"], ("--workers: must be at least 1, got 0",)),
    ("search-instance-base-501", ["search", "--scenario", PAPER, "--instance-base", "501"],
     ("--instance-base: must be in 0..500, got 501",)),
    ("search-promote-repeats-0", ["search", "--scenario", PAPER, "--promote-repeats", "0"],
     ("--promote-repeats: must be at least 1, got 0",)),
    ("confirm-repeats-0", ["confirm", "/nonexistent/r.db", "--repeats", "0"], ("--repeats: must be at least 1, got 0",)),
    ("confirm-top-k-negative", ["confirm", "/nonexistent/r.db", "--top-k", "-1"], ("--top-k: must be 0 or more, got -1",)),
    ("confirm-workers-0", ["confirm", "/nonexistent/r.db", "--workers", "0"], ("--workers: must be at least 1, got 0",)),
    ("promote-top-negative", ["promote", "/nonexistent/r.db", "--top", "-1"], ("--top: must be 0 or more, got -1",)),
    ("promote-repeats-0", ["promote", "/nonexistent/r.db", "--repeats", "0"], ("--repeats: must be at least 1, got 0",)),
    ("fidelity-repeats-0", ["fidelity", "--scenario", "/nonexistent/s.yaml", "--real-a", "builtin:arducopter",
                            "--real-b", "builtin:px4", "--repeats", "0"], ("--repeats: must be at least 1, got 0",)),
    ("fidelity-workers-0", ["fidelity", "--scenario", "/nonexistent/s.yaml", "--real-a", "builtin:arducopter",
                            "--real-b", "builtin:px4", "--workers", "0"], ("--workers: must be at least 1, got 0",)),
    ("fidelity-sample-negative", ["fidelity", "--scenario", "/nonexistent/s.yaml", "--real-a", "builtin:arducopter",
                                  "--real-b", "builtin:px4", "--sample", "-1"], ("--sample: must be 0 or more, got -1",)),
    ("minimize-instance-base-negative", ["minimize", "/nonexistent/r.db", "--evaluation", "0", "--instance-base", "-1"],
     ("--instance-base: must be 0 or more, got -1",)),
]


@pytest.mark.parametrize("args, expect", [c[1:] for c in VALUES], ids=[c[0] for c in VALUES])
def test_bad_value_on_the_command_line_is_refused_before_anything_starts(tmp_path, probe, args, expect):
    work = tmp_path / "work"
    work.mkdir()
    if args[0] == "fly":
        args = args + ["--out", str(work / "out")]
    if args[0] == "search":
        args = args + ["--db", str(work / "s.db")]
    out = cpsdiff(args, work, probe, timeout=30.0)      # a process that did start would still be running
    assert_refused(out, args[0], expect)
    assert snapshot(work) == {}


def test_bad_seed_leaves_a_stored_campaign_as_it_was(tmp_path, probe):
    from harness.campaigns.store import Store

    work = tmp_path / "work"
    work.mkdir()
    db = work / "stored.db"
    with Store(db) as st:
        st.create_campaign("paper-random-seed3", "name: paper\n", "random", 3)
    before = snapshot(work)
    out = cpsdiff(["search", "--scenario", PAPER, "--seed", "-5", "--db", str(db), "--resume"], work, probe)
    assert_refused(out, "search", ("--seed: -5 is negative",))
    assert snapshot(work) == before


# -- files that cannot be read, paths that cannot be used, a machine that is full ---------------------
DEEP_YAML = "seed: " + "[" * 100_000 + "\n"

# (case id, files to write into the folder, arguments ({work} is the folder), the command, what the line names)
FILES = [
    ("deep-yaml-fly", {"deep.yaml": DEEP_YAML}, ["fly", "--scenario", "{work}/deep.yaml", "--out", "{work}/out"],
     ("deep.yaml: yaml: nested too deeply",)),
    ("deep-yaml-search", {"deep.yaml": DEEP_YAML}, ["search", "--scenario", "{work}/deep.yaml", "--db", "{work}/s.db"],
     ("deep.yaml: yaml: nested too deeply",)),
    ("yaml-1e3-hint", {"x.yaml": "budgets: {wall_time_s: 1e3}\n"}, ["fly", "--scenario", "{work}/x.yaml"],
     ("x.yaml: budgets.wall_time_s: expected a number, got '1e3' (YAML reads it as text: write 1.0e+3)",)),
    ("yaml-1.0e400", {"x.yaml": "budgets: {wall_time_s: 1.0e400}\n"}, ["fly", "--scenario", "{work}/x.yaml"],
     ("x.yaml: budgets.wall_time_s: expected a number, got '1.0e400' (not a finite number)",)),
    ("yaml-integer-beyond-float", {"x.yaml": "budgets: {wall_time_s: 1" + "0" * 400 + "}\n"},
     ["fly", "--scenario", "{work}/x.yaml"], ("x.yaml: budgets.wall_time_s: 100000", "is too large for a number")),
    ("db-is-a-folder", {"results.db/keep": ""}, ["search", "--scenario", PAPER, "--db", "{work}/results.db"],
     ("--db {work}/results.db: is a folder, not a file",)),
    ("db-under-a-file", {"plain": "x"}, ["search", "--scenario", PAPER, "--db", "{work}/plain/sub/r.db"],
     ("--db {work}/plain/sub/r.db: {work}/plain is a file, not a folder",)),
    ("out-is-a-file", {"out": "x"}, ["fly", "--scenario", SMOKE, "--out", "{work}/out"],
     ("--out {work}/out: exists and is not a folder",)),
    ("out-under-a-file", {"plain": "x"}, ["fly", "--scenario", SMOKE, "--out", "{work}/plain/logs"],
     ("--out {work}/plain/logs: {work}/plain is a file, not a folder",)),
    ("no-free-instance", {}, ["fly", "--scenario", SMOKE, "--out", "{work}/out"],
     ("no free SITL instance in 0..39: every instance in the range has a port in use",)),
    # a mapping key that is a list or a mapping (issue 24 item 5, class 4)
    ("yaml-complex-key", {"x.yaml": "name: x\n? [a, b]\n: 1\n"}, ["fly", "--scenario", "{work}/x.yaml"],
     ("x.yaml:2: yaml: a key must be a name, not a list",)),
    ("yaml-flow-list-key", {"x.yaml": "budgets: {[1, 2]: 3}\n"}, ["fly", "--scenario", "{work}/x.yaml"],
     ("x.yaml:1: yaml: a key must be a name, not a list",)),
    # a grammar longer than a search generates (class 5)
    ("grammar-100000", {"g.yaml": (REPO / "scenarios" / "grammar.yaml").read_text().replace("max_length: 12",
                                                                                          "max_length: 100000")},
     ["search", "--scenario", "{work}/g.yaml", "--db", "{work}/s.db"],
     ("g.yaml: space.grammar.max_length: 100000 is above 100, the longest mission a search space generates",)),
    # a scenario's name is a plain word (class 6)
    ("name-up-and-out", {"n.yaml": "name: ../../tmp/x\n"}, ["fly", "--scenario", "{work}/n.yaml", "--out", "{work}/out"],
     ("n.yaml: name: '../../tmp/x' is not a plain name",)),
    # a scenario's SPEC with a value the real autopilot refuses, named by its field (class 7)
    ("scenario-spec-out-of-range", {"c.yaml": "controllers: {a: 'builtin:px4?MPC_XY_CRUISE=0'}\n"},
     ["fly", "--scenario", "{work}/c.yaml", "--out", "{work}/out"],
     ("c.yaml: controllers.a: parameter MPC_XY_CRUISE=0 is outside its range 3..20 m/s",)),
]


@pytest.mark.parametrize("files, args, expect", [c[1:] for c in FILES], ids=[c[0] for c in FILES])
def test_unreadable_input_and_unusable_paths_get_one_line(request, tmp_path, probe, files, args, expect):
    work = tmp_path / "work"
    work.mkdir()
    for name, text in files.items():
        (work / name).parent.mkdir(parents=True, exist_ok=True)
        (work / name).write_text(text)
    before = snapshot(work)
    args = [a.replace("{work}", str(work)) for a in args]
    env = {"CPSDIFF_TEST_PORTS_BUSY": "1"} if request.node.callspec.id == "no-free-instance" else None
    out = cpsdiff(args, work, probe, env=env)
    assert_refused(out, args[0], tuple(e.replace("{work}", str(work)) for e in expect))
    assert snapshot(work) == before


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _dev_zero(path: Path) -> None:
    path.symlink_to("/dev/zero")


def _sparse_17_mib(path: Path) -> None:
    with open(path, "wb") as f:          # no data on disk: the size alone is refused, before reading
        f.truncate(17 * 2 ** 20)


def _fake_arducopter(work: Path) -> str:
    exe = work / "bin" / "arducopter"
    exe.parent.mkdir()
    shutil.copy("/bin/true", exe)         # an executable program, as an ArduCopter SPEC's target must be
    exe.chmod(0o755)
    return str(exe)


# (case id, the special file made in the folder (name, how), arguments ({work}: the folder), what the line names)
SPECIAL_FILES = [
    ("fifo-scenario-fly", ("s.yaml", _fifo), ["fly", "--scenario", "{work}/s.yaml", "--out", "{work}/out"],
     ("s.yaml: cannot read: is a FIFO (named pipe), not a regular file",)),
    ("fifo-scenario-search", ("s.yaml", _fifo), ["search", "--scenario", "{work}/s.yaml", "--db", "{work}/s.db"],
     ("s.yaml: cannot read: is a FIFO (named pipe), not a regular file",)),
    ("fifo-mission-file", ("m.plan", _fifo), ["fly", "--scenario", SMOKE, "--mission-file", "{work}/m.plan",
                                              "--out", "{work}/out"], ("m.plan: cannot read: is a FIFO",)),
    ("dev-zero-scenario", None, ["fly", "--scenario", "/dev/zero", "--out", "{work}/out"],
     ("/dev/zero: cannot read: is a character device, not a regular file",)),
    ("symlink-to-dev-zero-scenario", ("z.yaml", _dev_zero), ["fly", "--scenario", "{work}/z.yaml", "--out", "{work}/out"],
     ("z.yaml: cannot read: is a character device, not a regular file",)),
    ("symlink-to-dev-zero-mission-file", ("z.waypoints", _dev_zero),
     ["fly", "--scenario", SMOKE, "--mission-file", "{work}/z.waypoints", "--out", "{work}/out"],
     ("z.waypoints: cannot read: is a character device",)),
    ("17-mib-scenario", ("big.yaml", _sparse_17_mib), ["fly", "--scenario", "{work}/big.yaml", "--out", "{work}/out"],
     ("big.yaml: cannot read: 17.0 MiB is larger than an input file may be (16 MiB)",)),
    ("17-mib-mission-file", ("big.plan", _sparse_17_mib),
     ["fly", "--scenario", SMOKE, "--mission-file", "{work}/big.plan", "--out", "{work}/out"],
     ("big.plan: cannot read: 17.0 MiB is larger than an input file may be",)),
    ("fifo-space", ("space.yaml", _fifo), ["fidelity", "--scenario", SMOKE, "--sample", "1", "--space", "{work}/space.yaml",
                                           "--real-a", "builtin:arducopter", "--real-b", "builtin:px4",
                                           "--db", "{work}/f.db"], ("space.yaml: cannot read: is a FIFO",)),
    ("fifo-params-file", ("p.parm", _fifo), ["fly", "--scenario", SMOKE, "--a", "arducopter:{work}/bin/arducopter?params={work}/p.parm",
                                            "--out", "{work}/out"],
     ("--a: params={work}/p.parm: is a FIFO (named pipe), not a regular file",)),
    ("fifo-db-search", ("s.db", _fifo), ["search", "--scenario", PAPER, "--db", "{work}/s.db"],
     ("--db {work}/s.db: is a FIFO (named pipe), not a regular file",)),
    ("fifo-db-report", ("r.db", _fifo), ["report", "{work}/r.db", "--out", "{work}/report"],
     ("r.db: is a FIFO (named pipe), not a regular file",)),
    ("fifo-db-confirm", ("r.db", _fifo), ["confirm", "{work}/r.db"], ("r.db: is a FIFO (named pipe), not a regular file",)),
]


@pytest.mark.parametrize("special, args, expect", [c[1:] for c in SPECIAL_FILES], ids=[c[0] for c in SPECIAL_FILES])
def test_special_input_files_are_refused_before_they_are_read(tmp_path, probe, special, args, expect):
    """A FIFO (which would block the read forever), /dev/zero (which would fill memory) or a file over
    16 MiB, as any input file: one line naming it, nothing started, nothing written."""
    work = tmp_path / "work"
    work.mkdir()
    _fake_arducopter(work)
    if special is not None:
        name, make = special
        make(work / name)
    before = snapshot(work)
    args = [a.replace("{work}", str(work)) for a in args]
    out = cpsdiff(args, work, probe, timeout=30.0)      # a blocked read would still be running
    assert_refused(out, args[0], tuple(e.replace("{work}", str(work)) for e in expect))
    assert snapshot(work) == before


def test_a_default_store_never_leaves_results(tmp_path, probe):
    """A scenario named to steer results/<name>-<algorithm>.db elsewhere is refused by its name, and the
    default store's path is built to stay in results/ whatever the name."""
    from harness.campaigns.store import default_store
    from harness.errors import InputError

    work = tmp_path / "work"
    work.mkdir()
    escape = os.path.relpath(work / "x", REPO / "results")         # results/<escape>-random.db would be in work/
    (work / "n.yaml").write_text((REPO / "scenarios" / "paper.yaml").read_text().replace("name: paper\n", f"name: {escape}\n"))
    results = REPO / "results"
    before, had = snapshot(work), (snapshot(results) if results.exists() else None)
    out = cpsdiff(["search", "--scenario", str(work / "n.yaml")], work, probe)     # no --db: the default store
    assert_refused(out, "search", ("n.yaml: name: '../", "is not a plain name"))
    assert snapshot(work) == before
    assert (snapshot(results) if results.exists() else None) == had
    assert default_store("paper", "ar") == str(results / "paper-ar.db")
    with pytest.raises(InputError, match=r"name: .*: the default store .* would be outside"):
        default_store(escape, "random")


@pytest.mark.parametrize("command", ["search", "fly"])
def test_a_path_without_permission_gets_one_line(tmp_path, probe, command):
    """--db / --out in a folder this user cannot write (as root: run without root's capabilities)."""
    prefix = None
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: permission bits do not stop root")
        prefix = WITHOUT_CAPABILITIES
    work = tmp_path / "work"
    locked = work / "locked"
    locked.mkdir(parents=True)
    os.chmod(locked, 0o555)
    try:
        before = snapshot(work)
        if command == "search":
            args, flag = ["search", "--scenario", PAPER, "--db", str(locked / "r.db")], f"--db {locked}/r.db"
        else:
            args, flag = ["fly", "--scenario", SMOKE, "--out", str(locked / "logs")], f"--out {locked}/logs"
        out = cpsdiff(args, work, probe, prefix=prefix)
        assert_refused(out, command, (f"{flag}: no permission to create it in {locked}",))
        assert snapshot(work) == before
    finally:
        os.chmod(locked, 0o755)


# -- a disk that fills during a campaign (in this process: a store write that fails) ----------------
class FakeExecutor:
    """Stands in for LocalExecutor: 'flies' each job at once with a made-up result (no process starts)."""

    def __init__(self, workers: int, setup, instance_base: int = 0, **_kw) -> None:
        self.workers = workers

    def map(self, jobs):
        for job in jobs:
            mah = 100.0 + 10.0 * sum(it.alt_m for it in job.input.mission.items)
            yield job, Evaluation(job.input, RunResult(Status.OK, consumed_mah=mah, controller="fake:a"),
                                  RunResult(Status.OK, consumed_mah=100.0, controller="fake:b"))

    def close(self) -> None:
        pass


@pytest.mark.parametrize("full", [OSError(errno.ENOSPC, "No space left on device"),
                                  sqlite3.OperationalError("database or disk is full")], ids=["ENOSPC", "SQLITE_FULL"])
def test_a_full_disk_during_a_campaign_is_one_line_and_resume_goes_on(tmp_path, monkeypatch, capfd, full):
    from harness import cli
    from harness.flying import executor
    from harness.campaigns.store import Store

    db = tmp_path / "full.db"
    argv = ["search", "--scenario", PAPER, "--algorithm", "random", "--iterations", "5", "--seed", "2",
            "--db", str(db), "--workers", "1", "--no-confirm"]
    monkeypatch.setattr(executor, "LocalExecutor", FakeExecutor)
    real_add = Store.add_evaluation
    calls = []

    def add_until_full(self, campaign_id, idx, evaluation):
        calls.append(idx)
        if len(calls) > 2:
            raise full
        return real_add(self, campaign_id, idx, evaluation)

    monkeypatch.setattr(Store, "add_evaluation", add_until_full)
    sigterm = signal.getsignal(signal.SIGTERM)
    try:
        assert cli.main(argv) == 2
        err = capfd.readouterr().err
        lines = err.splitlines()
        assert "Traceback" not in err and [ln for ln in lines if "error" in ln] == lines[-1:], err
        assert lines[-1] == (f"cpsdiff search: error: {db}: the disk is full; every finished evaluation is stored: "
                             "free some space, then continue with --resume")
        with Store(db) as st:
            (camp,) = st.campaigns()
            kept = st.evaluations(camp.id)
        assert [se.idx for se in kept] == [0, 1]
        monkeypatch.setattr(Store, "add_evaluation", real_add)     # space freed
        assert cli.main(argv + ["--resume"]) == 0
        capfd.readouterr()
    finally:
        signal.signal(signal.SIGTERM, sigterm)
    with Store(db) as st:
        rows = st.evaluations(camp.id)
        assert [se.idx for se in rows] == [0, 1, 2, 3, 4] and st.campaign(camp.id).status == "done"
        assert [(se.evaluation.input, se.created) for se in rows[:2]] == [(se.evaluation.input, se.created) for se in kept]


# -- a disk that is full before, or fills during, a flight or a campaign (issue 24 item 5, class 2) ------
@pytest.fixture
def full_disk(tmp_path):
    """A 600 kB tmpfs filled to the last byte; skipped (saying why) where a tmpfs cannot be mounted."""
    mnt = tmp_path / "full"
    mnt.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a full disk is a small tmpfs, and mounting one needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs to fill: {r.stderr.strip() or r.returncode}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def fill(folder: Path) -> None:
    """Write into `folder` until its file system is full (ENOSPC)."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        while True:
            os.write(fd, b"\0" * 65536)
    except OSError as exc:
        assert exc.errno == errno.ENOSPC, exc
    finally:
        os.close(fd)


@pytest.mark.parametrize("command", ["fly", "search", "search-resume"])
def test_a_full_disk_is_one_line_before_anything_starts(full_disk, probe, command):
    """--out / --db on a full disk: one line saying the disk is full, nothing started, what was stored kept."""
    from harness.campaigns.store import Store

    if command == "search-resume":
        with Store(full_disk / "stored.db") as st:
            st.create_campaign("paper-random-seed3", "name: paper\n", "random", 3)
    fill(full_disk)
    before = snapshot(full_disk)
    if command == "fly":
        args, flag = ["fly", "--scenario", SMOKE, "--out", str(full_disk / "logs")], f"--out {full_disk / 'logs'}"
    elif command == "search":
        args, flag = ["search", "--scenario", PAPER, "--db", str(full_disk / "new.db")], f"--db {full_disk / 'new.db'}"
    else:
        args = ["search", "--scenario", PAPER, "--seed", "3", "--db", str(full_disk / "stored.db"), "--resume"]
        flag = f"--db {full_disk / 'stored.db'}"
    out = cpsdiff(args, full_disk, probe)
    assert_refused(out, "search" if command.startswith("search") else "fly", (f"{flag}: the disk is full (",))
    assert snapshot(full_disk) == before


def test_a_flight_that_fills_the_disk_is_one_line_not_a_keyerror(tmp_path, monkeypatch, capfd):
    """A side whose flight raises (its logs fill the disk) is carried out of fly_pair and reported in one
    line naming --out: not `KeyError: 'a'`, not a thread's traceback; the other side is told to stop."""
    from harness import cli
    from harness.flying import run
    from harness.station.telemetry import Trace

    stopped = []

    def flight(spec, inp, home, opts, log_dir, instance, stop=None, listener=None, **kw):
        if spec.target == "arducopter":
            raise OSError(errno.ENOSPC, "No space left on device")        # a write() names no file
        stopped.append(stop.wait(10.0))
        return run.Flight(RunResult(Status.ERROR, reason="stopped", controller=spec.label), Trace.empty())

    monkeypatch.setattr(run, "fly_one", flight)
    out = tmp_path / "logs"
    sigterm = signal.getsignal(signal.SIGTERM)
    try:
        assert cli.main(["fly", "--scenario", SMOKE, "--out", str(out)]) == 2
    finally:
        signal.signal(signal.SIGTERM, sigterm)
    captured = capfd.readouterr()
    assert captured.err == f"cpsdiff fly: error: {out}: the disk is full\n", captured.err
    assert captured.out == "" and stopped == [True]


def _full_disk_fly(setup, job):
    """A worker's flight whose logs fill the disk (module level: the worker process imports it)."""
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_worker_whose_disk_fills_ends_the_campaign_in_one_line(tmp_path, monkeypatch, capfd):
    """A full disk in a worker ends the campaign with the one line (no worker traceback, not a stored `error`
    evaluation per job); any other failure of a job is still recorded and the campaign goes on."""
    from harness import cli
    from harness.flying import executor

    class FullDiskExecutor(executor.LocalExecutor):
        def __init__(self, workers, setup, instance_base=0, **kw):
            super().__init__(workers, setup, instance_base, fly=_full_disk_fly, **kw)

    monkeypatch.setattr(executor, "LocalExecutor", FullDiskExecutor)
    db = tmp_path / "full.db"
    sigterm = signal.getsignal(signal.SIGTERM)
    try:
        assert cli.main(["search", "--scenario", PAPER, "--iterations", "3", "--seed", "2", "--db", str(db),
                         "--workers", "1", "--no-confirm"]) == 2
    finally:
        signal.signal(signal.SIGTERM, sigterm)
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Exception in thread" not in err, err
    assert err.splitlines()[-1] == (f"cpsdiff search: error: {db}: the disk is full; every finished evaluation is "
                                    "stored: free some space, then continue with --resume"), err
    from harness.campaigns.store import Store
    with Store(db) as st:
        (camp,) = st.campaigns()
        assert st.evaluations(camp.id) == []


def test_executors_raise_a_full_disk_and_record_anything_else(monkeypatch):
    """In the worker (_worker_fly) and in the serial executor: ENOSPC ends the map, another error is stored."""
    from harness.flying import executor
    from harness.config import load_scenario

    setup = replace(executor.FlightSetup.from_scenario(load_scenario(PAPER)), warm=False)
    job = executor.Job(0, Input(Mission((T, W, L))), "/nonexistent/logs")
    for raised, stored in ((OSError(errno.ENOSPC, "No space left on device"), None), (RuntimeError("bug"), "bug")):
        def fly(self, job, pool=None, warm=None, raised=raised):
            raise raised
        monkeypatch.setattr(executor.FlightSetup, "fly", fly)
        serial = executor.SerialExecutor(lambda j: setup.fly(j))
        if stored is None:
            with pytest.raises(OSError):
                executor._worker_fly(setup, job)
            with pytest.raises(OSError):
                list(serial.map([job]))
        else:
            assert stored in executor._worker_fly(setup, job).a.reason
            ((_, ev),) = list(serial.map([job]))
            assert ev.a.status is Status.ERROR and stored in ev.a.reason


# -- the built-ins' parameter tables the SPEC checks use (class 7) ---------------------------------------
def test_builtin_parameter_tables_cover_every_parameter_and_take_every_default():
    """Each built-in's table has a range for every parameter it knows and none other, every default is a
    value its range takes, and the flight stacks fly by the same defaults."""
    import sitl.arducopter.stack
    import sitl.px4.stack
    from sitl.parameters import table

    for name, stack in (("arducopter", sitl.arducopter.stack.ArduCopterStack), ("px4", sitl.px4.stack.Px4Stack)):
        tab = table(name)
        assert set(tab.ranges) == set(tab.defaults) == set(stack().params), name
        assert {p: tab.problem(p, v) for p, v in tab.defaults.items() if tab.problem(p, v)} == {}, name
        for alias, r in tab.renamed.items():
            assert tab.problem(alias, tab.defaults[r.name] / r.factor) is None, alias


def test_the_px4_like_ranges_are_the_builds_metadata():
    """The PX4-like's ranges are the min / max (and enumeration values) of the PX4 build it follows."""
    import lzma

    from sitl.parameters import table

    path = Path(__file__).resolve().parents[2] / "shared" / "autopilots" / "px4-main" / "parameters.json.xz"
    if not path.exists():
        pytest.skip(f"no PX4 metadata at {path}")
    with lzma.open(path, "rt") as f:
        meta = {p["name"]: p for p in json.load(f)["parameters"]}
    for name, r in table("px4").ranges.items():
        if name not in meta:                      # MPC_USE_HTE: gone from this build, a boolean before
            assert name == "MPC_USE_HTE" and (r.lo, r.hi, r.whole) == (0.0, 1.0, True)
            continue
        m = meta[name]
        assert (r.lo, r.hi) == (m.get("min"), m.get("max")), name
        assert r.whole == (m["type"] == "Int32"), name
        assert r.values == tuple(v["value"] for v in m.get("values", ())), name
