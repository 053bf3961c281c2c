"""Real ArduCopter and PX4 SITL binaries: real against real, through the bridges and the clock gate.

The binaries come from CPSDIFF_ARDUCOPTER / CPSDIFF_PX4, else from the shared builds next to the
repository (../shared/autopilots, see its README), so CI flies them on every change; without
either, these tests skip with one line saying how to enable them. A real run is not
bit-reproducible, so they assert statuses, bands and spreads, never exact figures.

* smoke (3 flights) and Fig. 3's horizontal mission, real ArduCopter against real PX4: both ok; the
  flight time is the span from the first armed to the disarmed HEARTBEAT on the vehicle clock, the
  mean current is consistent with it, and the Diff's spread over the flights is reported;
* both families read a mission back as they store it (ArduCopter: whole centimetres, whole seconds),
  the built-in ArduCopter-like too;
* an 8-evaluation random campaign on the paper's input space, real against real, two workers (two
  PX4s at once, at instances other than 0): 8 stored, no `error`, every mission stored as held (the
  docs test flies two more real campaigns, the README's, with their confirmation);
* SIGKILL of the harness in the middle of a real campaign: nothing left behind, --resume completes it;
* launchers and SPEC checks without running anything.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.config import load_scenario
from harness.families.arducopter import ARDUPILOT
from harness.families.px4 import PX4 as PX4_DIALECT
from harness.errors import InputError
from harness.flying.launch import ControllerSpec, InstancePool, parse_spec
from harness.model import Command, Input, MissionItem, Status
from tests.support import ENABLE_HINT, REPO, real_autopilot, real_processes

SMOKE = load_scenario(os.path.join(REPO, "scenarios", "smoke.yaml"))
FIG3 = os.path.join(REPO, "scenarios", "fig3.yaml")
ARDUCOPTER = real_autopilot("arducopter")
PX4 = real_autopilot("px4")
CPSDIFF = [sys.executable, "-m", "harness.cli"]
need_both = pytest.mark.skipif(not (ARDUCOPTER and PX4), reason=ENABLE_HINT)
need_ac = pytest.mark.skipif(not ARDUCOPTER, reason=ENABLE_HINT)


def _cli(*args: str, timeout: float = 900.0, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*CPSDIFF, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout, **kw)


def _heartbeat_span(tlog: str) -> tuple[float, float, float]:
    """(armed, disarmed, motor-on) on the vehicle clock: the latest SERVO_OUTPUT_RAW time before the
    first armed HEARTBEAT and before the disarmed one after it (how a ground station reading the log
    sees it), and the time a motor was above PWM 1000 (each interval after a sample with one)."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(tlog, dialect="ardupilotmega")
    clock, armed_at, disarmed_at, armed = 0.0, None, None, False
    on_s, last = 0.0, None
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        if msg.get_srcSystem() == 255:
            continue
        t = msg.get_type()
        if t == "SERVO_OUTPUT_RAW":
            now_s = msg.time_usec / 1e6
            if last is not None and last[1] and now_s > last[0] and disarmed_at is None:
                on_s += now_s - last[0]
            if last is None or now_s > last[0]:
                last = (now_s, max(msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw) > 1000)
            clock = max(clock, now_s)
        elif t == "HEARTBEAT" and msg.get_srcComponent() == 1:
            now = bool(msg.base_mode & 128)
            if now and not armed and armed_at is None:
                armed_at = clock
            if armed and not now and armed_at is not None and disarmed_at is None:
                disarmed_at = clock
            armed = now
    assert armed_at is not None and disarmed_at is not None, f"{tlog}: no armed .. disarmed HEARTBEATs"
    return armed_at, disarmed_at, on_s


def _check_run(side: dict, tlog: str) -> None:
    assert side["status"] == "ok", (side["controller"], side["status"], side["reason"])
    armed, disarmed, motor_on = _heartbeat_span(tlog)
    # the flight time is the motors' on-time inside the window, which opens at the accepted arm
    # command or the armed HEARTBEAT (1 Hz) and closes at the disarm HEARTBEAT: within a few samples
    # of the log's own on-time (PX4 spins up as it accepts MISSION_START, before the window opens on
    # its acknowledgement), and never more than the span (ArduCopter spins 2 s after arming)
    assert side["flight_time_s"] == pytest.approx(motor_on, abs=0.15), (side["flight_time_s"], motor_on)
    assert side["flight_time_s"] <= disarmed - armed + 1.05, (side["flight_time_s"], armed, disarmed)
    assert side["mean_current_a"] == pytest.approx(side["consumed_mah"] * 3.6 / side["flight_time_s"], rel=1e-6)
    assert 15.0 < side["mean_current_a"] < 40.0, side["mean_current_a"]      # an IRIS+ flying, not idling
    assert side["sample_gaps"] == 0


@need_both
def test_real_arducopter_against_real_px4_smoke_three_flights(tmp_path):
    out = tmp_path / "smoke"
    r = _cli("fly", "--scenario", "scenarios/smoke.yaml", "--a", f"arducopter:{ARDUCOPTER}", "--b", f"px4:{PX4}",
             "--repeats", "3", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout)
    assert len(d["repeats"]) == 3
    for i, run in enumerate(d["repeats"], 1):
        _check_run(run["a"], str(out / str(i) / "a" / "flight.tlog"))
        _check_run(run["b"], str(out / str(i) / "b" / "flight.tlog"))
        assert 8.0 < run["a"]["flight_time_s"] < 120.0 and 8.0 < run["b"]["flight_time_s"] < 120.0
        assert run["diff"] is not None and run["diff"] > 0.0
        # the bridges held the vehicle at rest through each boot (no JSBSim step until the motors ran):
        # ArduCopter's 45 s of settle at 800 Hz, PX4's 10 s at 250 Hz (measured 37,700 and 2,503 frames)
        for side, rate, lo, hi in (("a", 800.0, 40.0, 60.0), ("b", 250.0, 5.0, 20.0)):
            exit_line = (out / str(i) / side / "physics.stderr.log").read_text().rsplit("exit steps=", 1)[1]
            rested = int(exit_line.split("rested=", 1)[1].split()[0])
            assert lo < rested / rate < hi, (side, exit_line)
    assert d["diff_n"] == 3 and d["diff_std"] is not None
    # ArduCopter draws more on this mission (slower landing), by 10 to 60 % (measured 22-33 %)
    assert 0.10 < d["diff_mean"] < 0.60, d["diff_mean"]
    # five flights: 0.08 points (2.1 points while a LAND in place was sent to ArduCopter with a position)
    assert d["diff_std"] < 0.01, d["diff_std"]
    print(f"\nsmoke, real ArduCopter vs real PX4, 3 flights: Diff {d['diff_mean'] * 100:.2f} % "
          f"+- {d['diff_std'] * 100:.2f} points; A {d['a_consumed_mah_mean']:.1f} +- {d['a_consumed_mah_std']:.1f} mAh, "
          f"B {d['b_consumed_mah_mean']:.1f} +- {d['b_consumed_mah_std']:.1f} mAh")


@need_both
def test_real_arducopter_against_real_px4_fig3_horizontal(tmp_path):
    out = tmp_path / "horizontal"
    r = _cli("fly", "--scenario", FIG3, "--mission", "horizontal", "--a", f"arducopter:{ARDUCOPTER}",
             "--b", f"px4:{PX4}", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout)
    _check_run(d["a"], str(out / "a" / "flight.tlog"))
    _check_run(d["b"], str(out / "b" / "flight.tlog"))
    # a kilometre of waypoints: minutes of flight and a good share of the pack on both
    for side in (d["a"], d["b"]):
        assert 100.0 < side["flight_time_s"] < 400.0 and 600.0 < side["consumed_mah"] < 2600.0, side
        assert side["distance_m"] > 500.0
    assert d["diff"] is not None and 0.05 < d["diff"] < 1.0, d["diff"]


# ---------------------------------------------------------------------- mission storage
QUANTISED = (MissionItem(Command.TAKEOFF, alt_m=9.67747),
             MissionItem(Command.WAYPOINT, 40.42225, -86.93215, 10.005, param1=2.7),
             MissionItem(Command.LOITER_TIME, 40.42222, -86.93218, 7.123456, param1=3.99999),
             MissionItem(Command.WAYPOINT, 40.42223, -86.93222, 0.29, param1=0.4),
             MissionItem(Command.LAND))


def _read_back(spec_text: str, tmp_path, instance: int) -> list[MissionItem]:
    from harness.station.gcs import GroundStation
    from harness.flying.launch import launch
    from harness.station.link import Link

    spec = parse_spec(spec_text)
    link = Link()
    launched = launch(spec, instance, link.address[1], 0, SMOKE.home, None, str(tmp_path / "log"))
    try:
        g = GroundStation(link, clock=launched.clock, events=launched.events)
        g.connect(60.0)
        g.request_streams()
        g.wait_ready()
        g.upload(QUANTISED, SMOKE.home)
        return list(g.verify(QUANTISED, SMOKE.home))
    finally:
        launched.stop()
        link.close()


@pytest.mark.parametrize("which", ["builtin", "real"])
def test_arducopter_reads_back_whole_centimetres_and_whole_seconds(which, tmp_path):
    if which == "real" and not ARDUCOPTER:
        pytest.skip(ENABLE_HINT)
    spec = "builtin:arducopter" if which == "builtin" else f"arducopter:{ARDUCOPTER}"
    held = _read_back(spec, tmp_path, 230 if which == "builtin" else 231)
    assert [it.command for it in held] == [it.command for it in QUANTISED]
    alts = [it.alt_m for it in held]
    # truncated, as ArduCopter keeps them: 9.67747 -> 9.67, 10.005 -> 10.00, 7.123456 -> 7.12, 0.29 -> 0.29
    assert alts[:4] == pytest.approx([9.67, 10.0, 7.12, 0.29], abs=1e-6)
    assert [it.param1 for it in held[1:4]] == [2.0, 3.0, 0.0]                 # whole seconds, truncated
    assert held == [ARDUPILOT.held(it) for it in QUANTISED] or all(
        abs(h.alt_m - ARDUPILOT.held(q).alt_m) < 1e-9 and h.param1 == ARDUPILOT.held(q).param1
        for h, q in zip(held, QUANTISED))


def test_px4_builtin_keeps_single_precision(tmp_path):
    held = _read_back("builtin:px4", tmp_path, 232)
    assert [it.alt_m for it in held[:4]] == pytest.approx([9.67747, 10.005, 7.123456, 0.29], abs=1e-6)
    assert [it.param1 for it in held[1:4]] == pytest.approx([2.7, 3.99999, 0.4], abs=1e-6)
    assert all(abs(h.alt_m - PX4_DIALECT.held(q).alt_m) < 1e-9 for h, q in zip(held, QUANTISED))


# ---------------------------------------------------------------------- a real campaign
def _stored(db: Path) -> list:
    """Every stored evaluation of the store's campaigns (StoredEvaluation, idx order)."""
    from harness.campaigns.store import Store

    with Store(db) as store:
        rows = [se for c in store.campaigns() for se in store.evaluations(c.id)]
        for se in rows:
            se.evaluation.b.log_dir = str(store.log_dir(se, "b") or se.evaluation.b.log_dir)
        return rows


@need_both
def test_real_campaign_paper_space_two_workers(tmp_path):
    db = tmp_path / "real.db"
    r = _cli("search", "--scenario", "scenarios/paper-real.yaml", "--a", f"arducopter:{ARDUCOPTER}",
             "--b", f"px4:{PX4}", "--algorithm", "random", "--iterations", "8", "--seed", "1",
             "--db", str(db), "--workers", "2", "--no-confirm", "--json", timeout=1800.0)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = _stored(db)
    assert [se.idx for se in rows] == list(range(8))
    statuses = [(se.status_a, se.status_b) for se in rows]
    assert "error" not in {s for pair in statuses for s in pair}, [(se.evaluation.a.reason, se.evaluation.b.reason)
                                                                   for se in rows]
    assert sum(s == ("ok", "ok") for s in statuses) >= 6, statuses
    instances = set()
    for se in rows:
        ev = se.evaluation
        sent = ev.input.mission.items
        for run, dialect, arducopter in ((ev.a, ARDUPILOT, True), (ev.b, PX4_DIALECT, False)):
            if run.status is not Status.OK:
                continue
            held = [MissionItem(**it) for it in run.held_items]
            assert len(held) == len(sent)
            for h, s in zip(held, sent):
                want = dialect.held(s)
                assert h.command == s.command and abs(h.alt_m - want.alt_m) < 1e-6 and abs(h.param1 - want.param1) < 1e-6
                if arducopter:                                     # whole centimetres, whole seconds
                    assert abs(round(h.alt_m * 100) - h.alt_m * 100) < 1e-3
                    if h.command in (Command.WAYPOINT, Command.LOITER_TIME):
                        assert h.param1 == int(h.param1)
        px4_log = Path(ev.b.log_dir) / "px4.stdout.log"
        if px4_log.exists():
            first = px4_log.read_text(errors="replace").splitlines()[0]     # "INFO  [px4] instance: N"
            instances.add(int(first.rsplit(":", 1)[1]))
    # two workers: two PX4 instances at once, neither of them instance 0 (system id instance + 1)
    assert len(instances) >= 2 and 0 not in instances, instances


@need_both
def test_sigkill_of_a_real_campaign_leaves_nothing_and_resume_completes(tmp_path):
    db = tmp_path / "kill.db"
    args = ["search", "--scenario", "scenarios/paper-real.yaml", "--a", f"arducopter:{ARDUCOPTER}",
            "--b", f"px4:{PX4}", "--algorithm", "random", "--iterations", "3", "--seed", "5", "--db", str(db),
            "--workers", "1", "--no-confirm", "--instance-base", "60"]
    env = dict(os.environ)
    proc = subprocess.Popen([*CPSDIFF, *args], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=env, start_new_session=True)
    runs = str(db) + ".runs"
    deadline = time.monotonic() + 600.0
    # kill it in the middle of its second evaluation: one stored, real processes running
    while time.monotonic() < deadline:
        if db.exists() and len(_stored_safe(db)) >= 1 and real_processes(runs):
            break
        time.sleep(0.5)
    else:
        proc.kill()
        pytest.fail("the campaign never got to its second evaluation")
    time.sleep(3.0)
    assert real_processes(runs), "nothing was flying when the harness was killed"
    socks_before = {p for p in os.listdir("/tmp") if p.startswith("px4-sock-")}
    proc.send_signal(signal.SIGKILL)
    proc.wait(10.0)
    t0 = time.monotonic()
    while real_processes(runs) and time.monotonic() - t0 < 10.0:
        time.sleep(0.2)
    assert not real_processes(runs), f"left behind after 10 s: {real_processes(runs)}"
    ours = {f"px4-sock-{i}" for i in range(60, 100)}
    left = {p for p in os.listdir("/tmp") if p.startswith("px4-sock-")} & ours
    assert not left, (left, socks_before)
    r = _cli(*args, "--resume", "--json", timeout=900.0)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = _stored(db)
    assert [se.idx for se in rows] == [0, 1, 2]                  # none lost, none doubled
    assert not real_processes(runs)


def _stored_safe(db: Path) -> list:
    try:
        return _stored(db)
    except (sqlite3.Error, InputError, OSError):
        return []


# ---------------------------------------------------------------------- launchers, without running them
def _fake_exe(path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy("/bin/true", path)             # an executable program (the SPEC check wants one)
    path.chmod(0o755)
    return str(path)


def test_arducopter_command_line(tmp_path):
    from harness.families.arducopter import ARDUCOPTER_PARAMS, arducopter_command, arducopter_rate
    from harness.flying.launch import launch

    exe = _fake_exe(tmp_path / "bin" / "arducopter")
    user = tmp_path / "mine.parm"
    user.write_text("WPNAV_SPEED 700\n")
    spec = parse_spec(f"arducopter:{exe}?WPNAV_ACCEL=250&params={user}&SIM_RATE_HZ=1200")
    work = tmp_path / "work"
    work.mkdir()
    cmd = arducopter_command(spec, 7, 45678, SMOKE.home, str(work))
    assert cmd[0] == exe and cmd[cmd.index("--model") + 1] == "JSON:127.0.0.1"
    assert cmd[cmd.index("--instance") + 1] == "7" and "--wipe" in cmd
    assert cmd[cmd.index("--serial0") + 1] == "udpclient:127.0.0.1:45678"
    assert cmd[cmd.index("--rate") + 1] == "1200" and arducopter_rate(spec) == 1200.0
    defaults = cmd[cmd.index("--defaults") + 1].split(",")
    # the run's folder holds every file it was given, in --defaults order (later ones win)
    assert defaults == [str(work / "defaults-1-frame.parm"), str(work / "defaults-2-params.parm"),
                        str(work / "defaults-3-overrides.parm")]
    assert (work / "defaults-1-frame.parm").read_text() == ARDUCOPTER_PARAMS.read_text()
    assert (work / "defaults-2-params.parm").read_text() == user.read_text()
    overrides = (work / "defaults-3-overrides.parm").read_text()
    assert "WPNAV_ACCEL 250.0" in overrides and "SIM_RATE_HZ 1200.0" in overrides
    text = ARDUCOPTER_PARAMS.read_text()
    for line in ("FRAME_CLASS 1", "FRAME_TYPE 1", "SIM_RATE_HZ 800", "MOT_PWM_MIN 1000", "MOT_PWM_MAX 2000"):
        assert line in text
    with pytest.raises(InputError, match="0..255"):
        launch(parse_spec(f"arducopter:{exe}"), 300, 45678, 0, SMOKE.home, None, str(tmp_path / "log"))
    with pytest.raises(InputError, match="no such executable|no such file"):
        parse_spec(f"arducopter:{tmp_path}/nothing")
    with pytest.raises(InputError, match="no such file"):
        parse_spec(f"arducopter:{exe}?params={tmp_path}/missing.parm")


def test_specs_take_the_build_folder_or_the_binary_and_refuse_anything_else(tmp_path):
    exe = _fake_exe(tmp_path / "ardupilot" / "build" / "sitl" / "bin" / "arducopter")
    for target in (exe, tmp_path / "ardupilot", tmp_path / "ardupilot" / "build" / "sitl",
                   tmp_path / "ardupilot" / "build" / "sitl" / "bin"):
        assert parse_spec(f"arducopter:{target}").target == exe
    script = tmp_path / "script.sh"
    script.write_text("#!/bin/sh\nexit 0\n")
    script.chmod(0o755)
    bad = {f"arducopter:{tmp_path / 'nothing'}": "no such file",
           f"arducopter:{tmp_path / 'empty'}": "a folder without an ArduCopter SITL binary",
           f"arducopter:{script}": "not an executable program",
           f"arducopter:{tmp_path}": "a folder without an ArduCopter SITL binary",
           f"px4:{tmp_path}": "no PX4 SITL build there",
           f"px4:{tmp_path / 'ardupilot'}": "no PX4 SITL build there"}
    (tmp_path / "empty").mkdir()
    build = tmp_path / "px4" / "build" / "px4_sitl_default"
    _fake_exe(build / "bin" / "px4")
    bad[f"px4:{build}"] = "no etc/init.d-posix/rcS"
    for text, message in bad.items():
        with pytest.raises(InputError, match=message) as e:
            parse_spec(text, "--a")
        assert "\n" not in str(e.value) and str(e.value).startswith("--a: ")
    (build / "etc" / "init.d-posix" / "airframes").mkdir(parents=True)
    (build / "etc" / "init.d-posix" / "rcS").write_text("#!/bin/sh\n")
    with pytest.raises(InputError, match="no airframe 10016"):
        parse_spec(f"px4:{build}")
    (build / "etc" / "init.d-posix" / "airframes" / "10016_none_iris").write_text("#!/bin/sh\n")
    for target in (build, build / "bin" / "px4", tmp_path / "px4"):
        spec = parse_spec(f"px4:{target}")
        from harness.families.px4 import px4_build
        assert px4_build(spec.target)[0] == str(build)
    for text, message in ((f"px4:{build}?settle=-1", "settle"), (f"px4:{build}?gate=2", "gate"),
                          ("builtin:px4?gate=0", "unknown option")):
        with pytest.raises(InputError, match=message):
            parse_spec(text)


def test_px4_launcher_prepares_a_private_etc_bin_and_fresh_rootfs(tmp_path):
    from harness.families.px4 import PX4_PARAMS, prepare_px4

    build = tmp_path / "px4_sitl_default"
    exe = _fake_exe(build / "bin" / "px4")
    (build / "bin" / "px4-commander").write_text("px4")             # a link copied as its target's name
    (build / "bin" / "px4-alias.sh").write_text("#!/bin/sh\n")
    posix = build / "etc" / "init.d-posix"
    (posix / "airframes").mkdir(parents=True)
    (posix / "airframes" / "10016_none_iris").write_text("#!/bin/sh\n")
    (posix / "rcS").write_text("#!/bin/sh\n")
    (posix / "px4-rc.params").write_text("#!/bin/sh\n")
    (posix / "px4-rc.mavlink").write_text(
        "udp_gcs_port_local=$((18570+px4_instance))\n"
        "mavlink start -x -u $udp_gcs_port_local -r 4000000 -f $mavlink_network_interface_arg\n"
        "mavlink stream -r 50 -s ATTITUDE -u $udp_gcs_port_local\n")
    os.chmod(posix / "px4-rc.params", 0o444)                            # a read-only build
    qgc = tmp_path / "my.params"
    qgc.write_text("# Onboard parameters\n1\t1\tMPC_XY_CRUISE\t8.0\t9\n")
    spec = parse_spec(f"px4:{build}?params={qgc}&MPC_Z_VEL_MAX_UP=2&rate=200")
    assert spec.option("rate") == "200"
    work = tmp_path / "run"
    work.mkdir()
    cmd, env = prepare_px4(spec, 3, 45679, str(work))
    assert cmd == [str(work / "bin" / "px4"), "-d", "-i", "3", "-w", str(work / "rootfs"), str(work / "etc")]
    assert os.path.realpath(work / "bin" / "px4") == os.path.realpath(exe)
    assert os.readlink(work / "bin" / "px4-commander") == "px4"       # a real link again
    assert os.path.realpath(work / "bin" / "px4-alias.sh") == str(build / "bin" / "px4-alias.sh")
    assert env["PX4_SYS_AUTOSTART"] == "10016" and env["PX4_SIM_MODEL"] == "none_iris"
    assert (work / "rootfs").is_dir() and not any((work / "rootfs").iterdir())
    params = (work / "etc" / "init.d-posix" / "px4-rc.params").read_text()
    assert "param set MPC_XY_CRUISE 8.0" in params and "param set MPC_Z_VEL_MAX_UP 2" in params
    assert "param set EKF2_DECL_TYPE 0" in params and PX4_PARAMS.is_file()
    assert env["PX4_PARAM_MPC_XY_CRUISE"] == "8.0" and env["PX4_PARAM_MPC_Z_VEL_MAX_UP"] == "2"  # PX4 main's way
    assert env["PX4_PARAM_EKF2_DECL_TYPE"] == "0"
    mav = (work / "etc" / "init.d-posix" / "px4-rc.mavlink").read_text().splitlines()
    assert mav[1].endswith("-o 45679") and mav[2].endswith("-u $udp_gcs_port_local")
    assert (build / "etc" / "init.d-posix" / "px4-rc.params").read_text() == "#!/bin/sh\n"   # build untouched


def test_stale_px4_socket_is_removed_and_a_live_one_marks_the_instance_busy(tmp_path):
    import socket as so

    from harness.families.px4 import px4_socket
    from harness.flying.launch import instance_ports_free
    from harness.families.runfiles import remove_stale_socket, socket_alive

    # an instance whose ports nobody holds (Ray's workers, ending after test_ray, listen on TCP ports
    # 10002-19999, where some of every instance's are): the socket is then the only thing that can mark it
    for inst in range(497, 490, -1):
        path = px4_socket(inst)
        if os.path.exists(path):
            os.unlink(path)
        if instance_ports_free(inst):
            break
    else:
        pytest.skip("no instance of 491-497 with its ports free")
    live = so.socket(so.AF_UNIX, so.SOCK_STREAM)
    live.bind(path)
    live.listen(1)
    try:
        assert socket_alive(path) and not remove_stale_socket(path)
        assert not instance_ports_free(inst)
    finally:
        live.close()
    assert os.path.exists(path) and not socket_alive(path)          # what a SIGKILLed PX4 leaves
    assert remove_stale_socket(path) and not os.path.exists(path)
    assert instance_ports_free(inst)


# ---------------------------------------------------------------------- parameters that never took
def _fly_smoke(spec: str | ControllerSpec, tmp_path, instance: int):
    from harness.flying.run import RunOptions, fly_one

    mission = SMOKE.mission("smoke")
    opts = RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog())
    spec = parse_spec(spec) if isinstance(spec, str) else spec
    return fly_one(spec, Input(mission), SMOKE.home, opts, str(tmp_path), instance).result


def test_a_builtin_parameter_it_does_not_know_is_rejected_naming_it(tmp_path):
    # the SPEC check refuses it before anything starts; a spec built past that check is rejected at start
    with pytest.raises(InputError, match="unknown parameter NO_SUCH_PARAM for the built-in arducopter"):
        parse_spec("builtin:arducopter?NO_SUCH_PARAM=5")
    from dataclasses import replace

    r = _fly_smoke(replace(parse_spec("builtin:arducopter"), params=(("NO_SUCH_PARAM", 5.0),)), tmp_path, 233)
    assert r.status is Status.REJECTED and "NO_SUCH_PARAM" in r.reason, (r.status, r.reason)


@need_ac
def test_real_arducopter_ignoring_a_renamed_parameter_is_rejected_naming_it(tmp_path):
    # the waypoint speed is WPNAV_SPEED (cm/s) up to mid-2025 (the shared build, 90700977) and WP_SPD
    # (m/s) on later masters; ArduCopter ignores the name it does not have without a word
    old = _fly_smoke(f"arducopter:{ARDUCOPTER}?WPNAV_SPEED=500", tmp_path / "old", 234)
    new = _fly_smoke(f"arducopter:{ARDUCOPTER}?WP_SPD=5", tmp_path / "new", 235)
    assert {old.status, new.status} == {Status.OK, Status.REJECTED}, (old.status, old.reason, new.status, new.reason)
    bad, name = (old, "WPNAV_SPEED") if old.status is Status.REJECTED else (new, "WP_SPD")
    assert name in bad.reason and "no such parameter" in bad.reason, bad.reason


# ---------------------------------------------------------------------- what of the autopilots runs (issue 13)
_STOCK_RC_MAVLINK = """#!/bin/sh
udp_offboard_port_local=$((14580+px4_instance))
udp_offboard_port_remote=$((14540+px4_instance))
udp_onboard_payload_port_local=$((14280+px4_instance))
udp_onboard_payload_port_remote=$((14030+px4_instance))
udp_onboard_gimbal_port_local=$((13030+px4_instance))
udp_onboard_gimbal_port_remote=$((13280+px4_instance))
udp_gcs_port_local=$((18570+px4_instance))

# GCS link
mavlink start -x -u $udp_gcs_port_local -r 4000000 -f
mavlink stream -r 50 -s POSITION_TARGET_LOCAL_NED -u $udp_gcs_port_local
mavlink stream -r 50 -s SERVO_OUTPUT_RAW_0 -u $udp_gcs_port_local

# API/Offboard link
mavlink start -x -u $udp_offboard_port_local -r 4000000 -f -m onboard -o $udp_offboard_port_remote
mavlink stream -r 10 -s ATTITUDE -u $udp_offboard_port_local

# Onboard link to gimbal
mavlink start -x -u $udp_onboard_gimbal_port_local -r 400000 -f -m gimbal -o $udp_onboard_gimbal_port_remote

if [ "$PX4_SIMULATOR" = "sihsim" ]; then
	mavlink start -x -u 19450 -r 400000 -m custom -o 19410
fi
"""


def _active(lines: list[str], prefix: str) -> list[str]:
    return [ln.strip() for ln in lines if ln.strip().startswith(prefix)]


@pytest.mark.parametrize("mode", ["lean", "gcs", "stock"])
def test_px4_mavlink_option_says_which_links_run(mode, tmp_path):
    """mavlink=lean (default): the GCS link alone, no stream lines; gcs: with its stream lines; stock: as built."""
    from harness.families.px4 import prepare_px4, px4_mavlink_script

    build = tmp_path / "px4_sitl_default"
    _fake_exe(build / "bin" / "px4")
    posix = build / "etc" / "init.d-posix"
    (posix / "airframes").mkdir(parents=True)
    (posix / "airframes" / "10016_none_iris").write_text("#!/bin/sh\n")
    (posix / "rcS").write_text("#!/bin/sh\n")
    (posix / "px4-rc.params").write_text("#!/bin/sh\n")
    (posix / "px4-rc.mavlink").write_text(_STOCK_RC_MAVLINK)
    spec = parse_spec(f"px4:{build}" + ("" if mode == "lean" else f"?mavlink={mode}"))
    work = tmp_path / "run"
    work.mkdir()
    prepare_px4(spec, 3, 45679, str(work))
    script = work / "etc" / "init.d-posix" / "px4-rc.mavlink"
    lines = script.read_text().splitlines()
    starts, streams = _active(lines, "mavlink start"), _active(lines, "mavlink stream")
    assert starts[0] == "mavlink start -x -u $udp_gcs_port_local -r 4000000 -f -o 45679"
    if mode == "stock":
        assert len(starts) == 4 and len(streams) == 3
        assert lines == px4_mavlink_script(_STOCK_RC_MAVLINK.splitlines(), 45679, "stock")
    else:
        assert len(starts) == 1
        assert streams == ([] if mode == "lean" else [s for s in _active(_STOCK_RC_MAVLINK.splitlines(), "mavlink stream")
                                                       if s.endswith("$udp_gcs_port_local")])
        assert any(ln.strip().startswith(": # cpsdiff (mavlink=") and "-m gimbal" in ln for ln in lines)
    # still a valid shell script (the if-block keeps a command: the no-op ':')
    assert subprocess.run(["sh", "-n", str(script)], capture_output=True).returncode == 0
    with pytest.raises(InputError, match="mavlink="):
        parse_spec(f"px4:{build}?mavlink=all")


def test_native_logs_option_reaches_both_launchers(tmp_path):
    """Campaigns (native logs off): ArduCopter LOG_BACKEND_TYPE 0, PX4 SDLOG_BACKEND 0; on: neither is set."""
    from harness.families.arducopter import arducopter_command
    from harness.families.px4 import _px4_param_lines

    exe = _fake_exe(tmp_path / "bin" / "arducopter")
    spec = parse_spec(f"arducopter:{exe}")
    for native in (False, True):
        work = tmp_path / f"ac{native}"
        work.mkdir()
        defaults = arducopter_command(spec, 7, 45678, SMOKE.home, str(work), native_logs=native)
        defaults = defaults[defaults.index("--defaults") + 1].split(",")
        assert (str(work / "defaults-2-nolog.parm") in defaults) is not native
        if not native:
            assert "LOG_BACKEND_TYPE 0" in (work / "defaults-2-nolog.parm").read_text()
    build = tmp_path / "px4_sitl_default"
    _fake_exe(build / "bin" / "px4")
    (build / "etc" / "init.d-posix" / "airframes").mkdir(parents=True)
    (build / "etc" / "init.d-posix" / "airframes" / "10016_none_iris").write_text("#!/bin/sh\n")
    (build / "etc" / "init.d-posix" / "rcS").write_text("#!/bin/sh\n")
    px4 = parse_spec(f"px4:{build}")
    assert "param set SDLOG_BACKEND 0" in _px4_param_lines(px4, native_logs=False)
    assert not any("SDLOG_BACKEND" in ln for ln in _px4_param_lines(px4, native_logs=True))


def _fly_smoke_logged(spec_text: str, tmp_path, instance: int, native_logs: bool):
    from harness.flying.run import RunOptions, fly_one

    mission = SMOKE.mission("smoke")
    opts = RunOptions(budgets=SMOKE.budgets.to_watchdog(mission, SMOKE.home), energy=SMOKE.energy,
                      fence=SMOKE.fence.to_watchdog(), seed=SMOKE.seed, native_logs=native_logs)
    return fly_one(parse_spec(spec_text), Input(mission), SMOKE.home, opts, str(tmp_path), instance).result


def _vehicle_messages(tlog: str) -> dict[str, list[float]]:
    """Vehicle time (s, of the latest SERVO_OUTPUT_RAW) of every message the vehicle sent, by type."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(tlog, dialect="ardupilotmega")
    clock, seen = 0.0, {}
    while True:
        msg = m.recv_match()
        if msg is None:
            return seen
        if msg.get_srcSystem() == 255:
            continue
        t = msg.get_type()
        if t == "SERVO_OUTPUT_RAW":
            clock = max(clock, msg.time_usec / 1e6)
        if t == "UNKNOWN_410":             # PX4's EVENT (not in the ardupilotmega dialect)
            t = "EVENT"
        seen.setdefault(t, []).append(clock)


@pytest.mark.skipif(not PX4, reason=ENABLE_HINT)
def test_real_px4_lean_flies_smoke_with_what_the_harness_reads_and_keeps_its_ulog(tmp_path):
    """PX4 with only its GCS link (mavlink=lean, the default) flies smoke.yaml; --native-logs still gives a ULog."""
    r = _fly_smoke_logged(f"px4:{PX4}", tmp_path, 36, native_logs=True)
    assert r.status is Status.OK, (r.status, r.reason)
    assert any(p.endswith(".ulg") for p in r.native_logs), r.native_logs
    out = (tmp_path / "px4.stdout.log").read_text(errors="replace")
    assert out.count("[mavlink] mode:") == 1, [ln for ln in out.splitlines() if "[mavlink] mode:" in ln]
    seen = _vehicle_messages(str(tmp_path / "flight.tlog"))
    for t in ("HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "HOME_POSITION", "GLOBAL_POSITION_INT", "ATTITUDE",
              "EXTENDED_SYS_STATE", "MISSION_CURRENT", "MISSION_ITEM_REACHED", "MISSION_REQUEST_INT",
              "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT", "COMMAND_ACK", "PARAM_VALUE"):
        assert t in seen, (t, sorted(seen))
    assert "STATUSTEXT" in seen or "EVENT" in seen
    # SERVO_OUTPUT_RAW at the 50 Hz the ground station asks for, through the flight
    t = [x for x in seen["SERVO_OUTPUT_RAW"] if x > 15.0]
    assert len(t) > 40 * (t[-1] - t[0]), len(t)
    assert 8.0 < r.flight_time_s < 120.0 and 15.0 < r.mean_current_a < 40.0


@need_ac
def test_real_arducopter_native_logs_keep_its_dataflash_log(tmp_path):
    r = _fly_smoke_logged(f"arducopter:{ARDUCOPTER}", tmp_path, 37, native_logs=True)
    assert r.status is Status.OK, (r.status, r.reason)
    assert any(p.lower().endswith(".bin") for p in r.native_logs), r.native_logs


@pytest.mark.skipif(not PX4, reason=ENABLE_HINT)
def test_real_px4_takes_cpsdiff_and_spec_parameters_and_no_ulog_in_campaigns(tmp_path):
    """PX4 main's rcS no longer sources px4-rc.params (it reads PX4_PARAM_<NAME> from the environment):
    cpsdiff's frame parameters, a SPEC's ?NAME=value and SDLOG_BACKEND 0 (native logs off) must all take."""
    r = _fly_smoke_logged(f"px4:{PX4}?MPC_XY_CRUISE=7", tmp_path, 38, native_logs=False)
    assert r.status is Status.OK, (r.status, r.reason)          # the harness read MPC_XY_CRUISE back as 7
    out = (tmp_path / "px4.stdout.log").read_text(errors="replace")
    for name, new in (("EKF2_DECL_TYPE", "0"), ("SDLOG_BACKEND", "0"), ("MPC_XY_CRUISE", "7.0000")):
        assert re.search(rf"{name}: curr: \S+ -> new: {re.escape(new)}\b", out), name
    assert "[logger]" not in out
    assert not list(tmp_path.rglob("*.ulg")) and r.native_logs == []
