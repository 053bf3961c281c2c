"""An autopilot that cannot start ends its run within seconds, with its own line in the reason.

Each real case starts the shared real binary with one thing of its set-up broken the way the
harness (or a user's build) could break it: ArduCopter given a defaults file that is not there
(its PANIC), PX4 whose build lacks its airframe (its start-up script's error), a binary that cannot
be executed (setpriv's line), an "autopilot" that never speaks to its physics bridge. Each must end
in under 15 s of wall time, `error` when the set-up caused it, never waiting out a budget.
"""
from __future__ import annotations

import os
import shutil
import time
from dataclasses import replace

import pytest

from harness import families
from harness.config import load_scenario
from harness.families.arducopter import ArduCopter
from harness.families.px4 import Px4
from harness.families.startup import Fatal, LogTail, StartupWatch
from harness.flying.launch import InstancePool, parse_spec
from harness.flying.run import RunOptions, fly_one
from harness.model import Input, Status
from tests.support import ENABLE_HINT, REPO, real_autopilot

SMOKE = load_scenario(os.path.join(REPO, "scenarios", "smoke.yaml"))
POOL = InstancePool(start=140, count=10)      # 140..149 (real ArduCopter takes 0..255): no other test file uses these
ARDUCOPTER = real_autopilot("arducopter")
PX4 = real_autopilot("px4")
QUICK_S = 15.0


def _fly(spec_text: str, tmp_path, name: str):
    mission = SMOKE.mission("smoke")
    opts = RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog(), native_logs=False)
    t0 = time.monotonic()
    flight = fly_one(parse_spec(spec_text), Input(mission), SMOKE.home, opts, str(tmp_path / name), POOL.take())
    return flight.result, time.monotonic() - t0


class _Mangled:
    """A family whose launcher starts its binary with the command line changed by `mangle(cmd, cwd)`."""

    mangle = staticmethod(lambda cmd, cwd: cmd)

    def launch(self, run):
        fresh = run.start_fresh

        def start_fresh(cmd, name, cwd=None, env=None, death_signal="KILL"):
            return fresh(self.mangle(list(cmd), cwd), name, cwd=cwd, env=env, death_signal=death_signal)
        super().launch(replace(run, start_fresh=start_fresh))


class NoDefaultsCopter(_Mangled, ArduCopter):
    """Real ArduCopter told to load a defaults file the run's folder does not have (the relative-path bug)."""

    name, kind, builtin, aliases, shared_build = "nodefaults", "nodefaults", None, (), None
    mangle = staticmethod(lambda cmd, cwd: [os.path.join(cwd, "missing.parm") if a.startswith(cwd) and a.endswith(".parm")
                                            else a for a in cmd])


class SilentCopter(_Mangled, ArduCopter):
    """A process that lives but never speaks to its physics bridge (nor to the ground station)."""

    name, kind, builtin, aliases, shared_build = "silentcopter", "silentcopter", None, (), None
    mangle = staticmethod(lambda cmd, cwd: ["sleep", "120"])


@pytest.fixture
def family():
    registered = []

    def register(fam):
        registered.append(families.register(fam))
    yield register
    for fam in registered:
        families.unregister(fam.name)


@pytest.mark.skipif(not ARDUCOPTER, reason=ENABLE_HINT)
def test_arducopter_panic_on_a_file_the_harness_gave_is_an_error_within_seconds(tmp_path, family):
    family(NoDefaultsCopter())
    r, wall = _fly(f"nodefaults:{ARDUCOPTER}", tmp_path, "panic")
    assert r.status is Status.ERROR, (r.status, r.reason)
    assert "PANIC: Failed to load defaults from" in r.reason and "missing.parm" in r.reason, r.reason
    assert wall < QUICK_S, wall


@pytest.mark.skipif(not ARDUCOPTER, reason=ENABLE_HINT)
def test_an_autopilot_its_bridge_never_hears_is_an_error_within_seconds(tmp_path, family):
    family(SilentCopter())
    r, wall = _fly(f"silentcopter:{ARDUCOPTER}", tmp_path, "silent")
    assert r.status is Status.ERROR and "heard nothing from the autopilot" in r.reason, (r.status, r.reason)
    assert wall < QUICK_S, wall


def _px4_copy(tmp_path, airframe: str) -> str:
    """A PX4 build folder: the shared build's bin/ and parameters by link, its etc/ copied with the airframe renamed."""
    build = tmp_path / "px4 build"
    build.mkdir()
    os.symlink(os.path.join(PX4, "bin"), build / "bin")
    shutil.copytree(os.path.join(PX4, "etc"), build / "etc")
    frames = build / "etc" / "init.d-posix" / "airframes"
    os.chmod(frames, 0o755)
    os.rename(frames / "10016_none_iris", frames / airframe)
    return str(build)


@pytest.mark.skipif(not PX4, reason=ENABLE_HINT)
def test_px4_start_up_script_error_is_seen_at_once_with_its_line(tmp_path):
    # rcS ignores an airframe file with a dot in its name: "Error: no autostart file found (...)"
    build = _px4_copy(tmp_path, "10016_none_iris.post")
    r, wall = _fly(f"px4:{build}", tmp_path, "px4")
    assert r.status is Status.ERROR, (r.status, r.reason)
    assert "no autostart file found" in r.reason, r.reason
    assert wall < QUICK_S, wall
    # typed as a user types it: the table says why, and the exit status says the harness's set-up failed
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-m", "harness.cli", "fly", "--scenario", "scenarios/smoke.yaml",
                        "--b", f"px4:{build}", "--out", str(tmp_path / "cli")], cwd=REPO, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 3 and "no autostart file found" in p.stdout, (p.returncode, p.stdout[-1500:])


@pytest.mark.skipif(not PX4, reason=ENABLE_HINT)
def test_a_binary_that_cannot_be_executed_is_an_error_with_the_line_that_says_so(tmp_path):
    build = tmp_path / "px4_sitl_default"
    shutil.copytree(os.path.join(PX4, "etc"), build / "etc")
    (build / "bin").mkdir()
    spec = f"px4:{build}"
    (build / "bin" / "px4").write_bytes(b"\x7fELF" + b"\0" * 60)     # ELF magic, nothing a kernel runs
    os.chmod(build / "bin" / "px4", 0o755)
    r, wall = _fly(spec, tmp_path, "noexec")
    assert r.status is Status.ERROR and "exited with code 127" in r.reason and "px4" in r.reason, (r.status, r.reason)
    assert wall < QUICK_S, wall


# -- the watch itself ----------------------------------------------------------------------------
def test_log_tail_gives_whole_lines_and_the_rest_when_flushed(tmp_path):
    path = tmp_path / "p.stdout.log"
    path.write_bytes(b"one\ntw")
    tail = LogTail(str(path))
    assert tail.lines() == ["one"]
    with open(path, "ab") as f:
        f.write(b"o\nthree")
    assert tail.lines() == ["two"]
    assert tail.flush() == ["three"] and tail.lines() == []


def test_a_fatal_line_is_an_error_when_it_names_the_harnesss_paths_else_its_own_status(tmp_path):
    own = str(tmp_path / "run")
    watch = StartupWatch(str(tmp_path), (Fatal(r"^PANIC: ", Status.DIED),), [own])
    (tmp_path / "arducopter.stdout.log").write_text("Starting sketch\nPANIC: scheduler system initialized twice\n")
    found = watch.scan(final=True)
    assert found.status is Status.DIED and found.reason == "arducopter: PANIC: scheduler system initialized twice"
    (tmp_path / "arducopter.stdout.log").write_text(
        "Starting sketch\nPANIC: scheduler system initialized twice\n"
        f"PANIC: Failed to load defaults from {own}/a/nolog.parm\n")
    found = watch.scan(final=True)
    assert found.status is Status.ERROR and "nolog.parm" in found.reason
    (tmp_path / "px4.stderr.log").write_text("setpriv: failed to execute /x/bin/px4: No such file or directory\n")
    assert watch.scan(final=True).status is Status.ERROR
    assert "px4: setpriv" in watch.last_words()


@pytest.mark.skipif(not PX4, reason=ENABLE_HINT)
def test_px4_killed_mid_flight_is_died_and_leaves_no_socket(tmp_path):
    """SIGKILL of PX4 in flight: `died` with the signal in the reason, and no /tmp/px4-sock-N left behind."""
    import signal
    import threading

    from harness.families.px4 import px4_socket

    instance = POOL.take()
    mission = SMOKE.mission("smoke")
    opts = RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog(), native_logs=False)
    out: dict = {}
    run_dir = tmp_path / "killed"
    t = threading.Thread(target=lambda: out.update(r=fly_one(parse_spec(f"px4:{PX4}"), Input(mission), SMOKE.home,
                                                                opts, str(run_dir), instance).result))
    t.start()
    deadline = time.monotonic() + 60.0
    pid = None
    while pid is None and time.monotonic() < deadline:
        for d in os.listdir("/proc"):
            try:
                with open(f"/proc/{d}/cmdline", "rb") as f:
                    cmd = f.read().split(b"\0")
            except OSError:
                continue
            if cmd and cmd[0].endswith(b"/bin/px4") and str(run_dir).encode() in cmd[0]:
                pid = int(d)
        time.sleep(0.2)
    assert pid is not None, "px4 never started"
    while not (run_dir / "flight.tlog").exists() or (run_dir / "flight.tlog").stat().st_size < 80_000:
        assert time.monotonic() < deadline and t.is_alive(), "the flight did not get going"
        time.sleep(0.1)                               # armed and flying: telemetry at 50 Hz
    assert os.path.exists(px4_socket(instance))
    os.kill(pid, signal.SIGKILL)
    t.join(120.0)
    r = out["r"]
    assert r.status is Status.DIED and "killed by signal 9" in r.reason, (r.status, r.reason)
    assert r.armed_sim_s is not None and r.consumed_mah > 0, "killed before it flew"
    assert not os.path.exists(px4_socket(instance))
