"""Controller SPECs and the processes behind them: start one autopilot (and its physics), stop it for sure.

SPEC grammar: ``kind:target?KEY=value&KEY=value``.

==============================  ================================================================
``builtin:NAME``                a built-in autopilot, NAME ``arducopter`` or ``px4`` (aliases
                                ``arducopterlike``, ``ardupilot``, ``px4like``), physics in-process
``builtin:NAME?physics=LINK``   the same built-in flying through a ``cpsdiff physics`` bridge over
                                LINK = ``ardupilot-json`` or ``px4-hil``, as a real binary would
``arducopter:PATH``             a real ArduCopter SITL binary (``build/sitl/bin/arducopter``),
                                through the ardupilot-json bridge
``px4:PATH``                    a real PX4 SITL build (the ``build/px4_sitl_default`` folder or its
                                ``bin/px4``), through the px4-hil bridge
==============================  ================================================================

Keys: UPPER-CASE keys are the autopilot's own parameters, numbers (``?WPNAV_SPEED=800``), set at
start; for ``builtin`` they must be parameters the built-in knows. Lower-case keys are options:

* ``physics=ardupilot-json|px4-hil`` (builtin only);
* ``params=FILE`` (alias ``defaults=FILE``; arducopter, px4): a parameter file loaded after
  cpsdiff's own frame parameters and before the ``?NAME=value`` overrides. ArduCopter: a .parm file
  (``NAME VALUE`` per line, as ``--defaults`` reads it). PX4: ``NAME VALUE`` per line (or a QGC
  .params file: tab-separated vehicle, component, name, value, type), written as ``param set``
  lines into the run's copy of px4-rc.params;
* ``rate=HZ`` (px4): the bridge's lockstep rate (default 250, PX4's IMU_INTEG_RATE);
* ``mavlink=lean|gcs|stock`` (px4): which of PX4's MAVLink set-up runs (see prepare_px4): ``lean``
  (default) the GCS instance only, at PX4's normal-mode rates (the ground station asks for the
  rates it needs); ``gcs`` the GCS instance with the stock 50 Hz stream lines; ``stock`` all four
  instances of PX4's px4-rc.mavlink (GCS, API/offboard on UDP 14540 + N, camera payload, gimbal);
* ``speedup=X`` (arducopter): SIM_SPEEDUP (default 1000, i.e. as fast as the lockstep goes);
* ``pipeline=1`` (arducopter): the bridge's ``--pipeline`` mode (physics stepped while ArduCopter
  computes the next frame; one physics step of actuator latency; faster on two free cores).

Each run gets a clean working folder inside its log folder (ArduCopter: eeprom.bin, logs/,
terrain/ start empty, and ``-w`` wipes the EEPROM too; PX4: a fresh rootfs and a private copy of
the build's etc/), so nothing leaks from one run into the next. Every process is started in its
own session (process group) with stdout/stderr in the run's log folder, and ``Launched.stop()``
ends every group: SIGTERM, then SIGKILL after a grace period.
"""
from __future__ import annotations

import fcntl
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence
from urllib.parse import parse_qsl

from aircraft.geo import Home
from aircraft.wind import Wind
from harness.station.clock import GatedClock, WallClock
from harness.errors import InputError
from harness.station.link import port_free

BUILTIN_ALIASES = {"arducopter": "arducopter", "arducopterlike": "arducopter", "ardupilot": "arducopter",
                   "px4": "px4", "px4like": "px4"}
BUILTIN_MAVLINK_BASE = 15760     # must match sitl/ports.py: the built-in's own UDP port is base + 10 x instance
STRIDE = 10
KINDS = ("builtin", "arducopter", "px4")
LINKS = ("ardupilot-json", "px4-hil")
PARAMS_DIR = Path(__file__).resolve().parents[2] / "sitl" / "params"
ARDUCOPTER_PARAMS = PARAMS_DIR / "arducopter-iris.parm"
PX4_PARAMS = PARAMS_DIR / "px4-iris.params"
ARDUCOPTER_SPEEDUP = 1000.0
ARDUCOPTER_RATE_HZ = 800.0
ARDUCOPTER_MAX_INSTANCE = 255    # SITL stores --instance in a uint8
# Through the clock gate a real autopilot's flight starts at a fixed time on its clock, after its
# estimator has converged in every run (see GroundStation.start_mission): seen with the shared
# builds, ArduCopter master's EKF3 uses GPS (arming allowed) about 42 s after boot, PX4 main's
# pre-arm checks pass about 5 s after boot. `?settle=S` overrides it.
ARDUCOPTER_SETTLE_S = 45.0
PX4_SETTLE_S = 10.0
PX4_AUTOSTART = 10016            # 10016_none_iris: quad-X Iris for an external simulator
PX4_RATE_HZ = 250.0

# option keys each kind takes (lower-case keys; upper-case keys are autopilot parameters)
_OPTIONS = {"builtin": ("physics",),
            "arducopter": ("params", "defaults", "speedup", "pipeline", "gate", "settle"),
            "px4": ("params", "defaults", "rate", "gate", "settle", "mavlink")}
PX4_MAVLINK = ("lean", "gcs", "stock")   # ?mavlink=: what of PX4's px4-rc.mavlink runs (prepare_px4)


@dataclass(frozen=True)
class ControllerSpec:
    """A parsed controller SPEC."""

    kind: str
    target: str
    params: tuple[tuple[str, float], ...] = ()
    text: str = ""
    options: tuple[tuple[str, str], ...] = ()

    @property
    def label(self) -> str:
        return self.text or f"{self.kind}:{self.target}"

    def option(self, name: str, default: str | None = None) -> str | None:
        for k, v in self.options:
            if k == name:
                return v
        return default

    @property
    def physics(self) -> str:
        """The physics link this controller flies through ('inprocess' for a plain built-in)."""
        if self.kind == "arducopter":
            return "ardupilot-json"
        if self.kind == "px4":
            return "px4-hil"
        return self.option("physics", "inprocess") or "inprocess"

    @property
    def family(self) -> str:
        """'arducopter' or 'px4'."""
        return self.target if self.kind == "builtin" else self.kind


def parse_spec(text: str, where: str = "controller") -> ControllerSpec:
    """Parse `kind:target?K=v&...`; InputError naming `where` if malformed."""
    body, _, query = text.partition("?")
    kind, sep, target = body.partition(":")
    if not sep or not target:
        raise InputError(f"{where}: {text!r} is not a SPEC (expected kind:target, e.g. builtin:arducopter)")
    if kind not in KINDS:
        raise InputError(f"{where}: unknown controller kind {kind!r} in {text!r} (known: {', '.join(KINDS)})")
    params: list[tuple[str, float]] = []
    options: list[tuple[str, str]] = []
    for name, value in parse_qsl(query, keep_blank_values=True):
        if name[:1].islower():
            if name not in _OPTIONS[kind]:
                raise InputError(f"{where}: unknown option {name!r} for {kind} in {text!r} "
                                 f"(known: {', '.join(_OPTIONS[kind])}; parameters are UPPER-CASE)")
            options.append(("params" if name == "defaults" else name, value))
            continue
        try:
            number = float(value)
        except ValueError:
            raise InputError(f"{where}: parameter {name}={value!r} is not a number") from None
        if not math.isfinite(number):
            raise InputError(f"{where}: parameter {name}={value!r} is not a finite number")
        if not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name):
            raise InputError(f"{where}: {name!r} is not a parameter name (upper case, at most 16 characters)")
        params.append((name, number))
    opts = dict(options)
    if opts.get("gate", "1") not in ("0", "1"):
        raise InputError(f"{where}: gate={opts['gate']!r}: expected 1 (hold the clock during set-up) or 0")
    if kind == "builtin":
        if target not in BUILTIN_ALIASES:
            raise InputError(f"{where}: unknown built-in {target!r} (known: arducopter, px4)")
        target = BUILTIN_ALIASES[target]
        link = opts.get("physics", "inprocess")
        if link not in LINKS + ("inprocess",):
            raise InputError(f"{where}: physics={link!r}: unknown physics link (known: inprocess, "
                             f"{', '.join(LINKS)})")
    else:
        target = os.path.abspath(os.path.expanduser(target))
        if kind == "arducopter":
            target = arducopter_binary(target, where)
            if "speedup" in opts:
                try:
                    if float(opts["speedup"]) <= 0:
                        raise ValueError
                except ValueError:
                    raise InputError(f"{where}: speedup={opts['speedup']!r} is not a positive number") from None
        else:
            build, _ = px4_build(target, where)
            check_px4_params(build, params, where)
            if opts.get("mavlink", "lean") not in PX4_MAVLINK:
                raise InputError(f"{where}: mavlink={opts['mavlink']!r}: expected one of {', '.join(PX4_MAVLINK)}")
            if "rate" in opts:
                try:
                    if not 50.0 <= float(opts["rate"]) <= 2000.0:
                        raise ValueError
                except ValueError:
                    raise InputError(f"{where}: rate={opts['rate']!r} is not a rate in 50..2000 Hz") from None
        if "settle" in opts:
            _number_option(opts["settle"], "settle", 0.0, 600.0, where)
        if "params" in opts:
            path = os.path.abspath(os.path.expanduser(opts["params"]))
            if not os.path.isfile(path):
                raise InputError(f"{where}: params={opts['params']}: no such file")
            options = [(k, path if k == "params" else v) for k, v in options]
    return ControllerSpec(kind, target, tuple(params), text, tuple(options))


def _number_option(text: str, name: str, lo: float, hi: float, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not lo <= value <= hi:
        raise InputError(f"{where}: {name}={text!r} is not a number in {lo:g}..{hi:g}")
    return value


def _is_elf_executable(path: str) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(4) == b"\x7fELF" and os.access(path, os.X_OK)
    except OSError:
        return False


# where an ArduCopter SITL binary sits below a folder a user may give: the binary's folder, the
# waf build folder, the board folder, the source tree
_ARDUCOPTER_PLACES = ("arducopter", "bin/arducopter", "sitl/bin/arducopter", "build/sitl/bin/arducopter")


def arducopter_binary(path: str, where: str = "controller") -> str:
    """The ArduCopter SITL executable of a SPEC target: the binary itself or a folder holding it.

    One line (InputError) for anything else: a missing path, a folder without the binary, a file
    that is not an executable program.
    """
    p = os.path.abspath(path)
    if os.path.isdir(p):
        for rel in _ARDUCOPTER_PLACES:
            cand = os.path.join(p, rel)
            if os.path.isfile(cand):
                p = cand
                break
        else:
            raise InputError(f"{where}: {path}: a folder without an ArduCopter SITL binary (looked for "
                             f"{', '.join(_ARDUCOPTER_PLACES)}; build one with ./waf configure --board sitl && "
                             f"./waf copter)")
    if not os.path.exists(p):
        raise InputError(f"{where}: {path}: no such file (an ArduCopter SITL binary, "
                         f"e.g. ardupilot/build/sitl/bin/arducopter, or its folder)")
    if not _is_elf_executable(p):
        raise InputError(f"{where}: {p}: not an executable program (an ArduCopter SITL binary, "
                         f"e.g. ardupilot/build/sitl/bin/arducopter)")
    return p


def px4_build(path: str, where: str = "controller") -> tuple[str, str]:
    """(build folder, bin/px4) of a PX4 SITL build given as its folder (or the source tree) or its px4 binary.

    One line (InputError) for a path that is not a usable build: no bin/px4 program, no etc/
    startup scripts beside it, or no airframe 10016_none_iris (the one for an external simulator).
    """
    p = os.path.abspath(path)
    if os.path.isdir(p) and not os.path.exists(os.path.join(p, "bin", "px4")) \
            and os.path.exists(os.path.join(p, "build", "px4_sitl_default", "bin", "px4")):
        p = os.path.join(p, "build", "px4_sitl_default")          # the source tree
    if os.path.isdir(p):
        build, binary = p, os.path.join(p, "bin", "px4")
    else:
        binary = p
        build = os.path.dirname(os.path.dirname(p))
    if not os.path.exists(binary):
        raise InputError(f"{where}: {path}: no PX4 SITL build there (expected bin/px4: "
                         f"PX4-Autopilot/build/px4_sitl_default or its bin/px4)")
    if not _is_elf_executable(binary):
        raise InputError(f"{where}: {binary}: not an executable program (a PX4 SITL build's bin/px4)")
    if not os.path.isfile(os.path.join(build, "etc", "init.d-posix", "rcS")):
        raise InputError(f"{where}: {build}: not a PX4 SITL build folder (no etc/init.d-posix/rcS beside bin/)")
    airframes = os.path.join(build, "etc", "init.d-posix", "airframes")
    if not any(n.startswith(f"{PX4_AUTOSTART}_") for n in (os.listdir(airframes) if os.path.isdir(airframes) else ())):
        raise InputError(f"{where}: {build}: this PX4 build has no airframe {PX4_AUTOSTART}_none_iris "
                         f"(etc/init.d-posix/airframes), which cpsdiff flies through its simulator link")
    return build, binary


def px4_parameter_metadata(build: str) -> dict[str, dict]:
    """A PX4 build's parameter metadata by name (parameters.json.xz beside bin/ or in etc/extras), {} if absent."""
    import json
    import lzma
    for path in (os.path.join(build, "parameters.json.xz"), os.path.join(build, "etc", "extras", "parameters.json.xz")):
        try:
            with lzma.open(path, "rt") as f:
                return {p["name"]: p for p in json.load(f).get("parameters", []) if "name" in p}
        except (OSError, ValueError, lzma.LZMAError, TypeError):
            continue
    return {}


def check_px4_params(build: str, params: Sequence[tuple[str, float]], where: str) -> None:
    """One line (InputError) for a SPEC parameter this PX4 build does not have or a value outside its range.

    From the build's own metadata (what QGroundControl shows): min/max, the allowed values of an
    enumeration, whole numbers for integer parameters. Without metadata nothing is checked here;
    the ground station still reads every override back after boot.
    """
    if not params:
        return
    meta = px4_parameter_metadata(build)
    if not meta:
        return
    for name, value in params:
        m = meta.get(name)
        if m is None:
            raise InputError(f"{where}: parameter {name}: this PX4 build has no such parameter")
        lo, hi = m.get("min"), m.get("max")
        if lo is not None and value < float(lo) or hi is not None and value > float(hi):
            raise InputError(f"{where}: parameter {name}={value:g} is outside its range {lo}..{hi}"
                             f"{' ' + m['units'] if m.get('units') else ''}")
        if m.get("type") == "Int32" and not float(value).is_integer():
            raise InputError(f"{where}: parameter {name}={value:g}: must be a whole number")
        allowed = [v.get("value") for v in m.get("values", []) if "value" in v]
        if allowed and value not in allowed and not m.get("bitmask"):
            raise InputError(f"{where}: parameter {name}={value:g}: not one of {', '.join(str(a) for a in allowed)}")


def px4_private_bin(build: str, binary: str, bin_dir: str) -> str:
    """A private bin/ for one PX4 run: px4 and its px4-<module> command links; returns its px4.

    PX4's startup scripts run every module as `px4-<module>`, a symlink to px4 found through the
    folder of argv[0]. A build folder that was copied without its symlinks (each link turned into
    a file holding the text "px4") cannot start; the private folder has real links whatever the
    build's state, and leaves the build untouched.
    """
    os.makedirs(bin_dir, exist_ok=True)
    own = os.path.join(bin_dir, "px4")
    os.symlink(os.path.realpath(binary), own)
    src_bin = os.path.dirname(binary)
    for name in sorted(os.listdir(src_bin)):
        if name == "px4" or not name.startswith("px4-"):
            continue
        src = os.path.join(src_bin, name)
        dst = os.path.join(bin_dir, name)
        if os.path.islink(src) or (os.path.isfile(src) and os.path.getsize(src) <= 16
                                   and open(src, "rb").read().strip() == b"px4"):
            os.symlink("px4", dst)                 # a module command: px4 dispatches on argv[0]
        else:
            os.symlink(os.path.realpath(src), dst)  # px4-alias.sh and other helpers
    return own


@dataclass
class Launched:
    """The processes of one controller, each in its own process group, and how to talk to its clock.

    `clock` is the ground station's end of the bridge's clock gate (harness/station/clock.py) when there
    is a bridge, else a wall clock; `events` PX4's event metadata (to read its refusals); `stale`
    the files an abruptly ended autopilot leaves behind (PX4's /tmp/px4-sock-N), removed by stop().
    """

    procs: list[subprocess.Popen] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    log_dir: str = ""
    clock: object = field(default_factory=WallClock)
    events: object = None
    stale: list[str] = field(default_factory=list)
    settle_s: float = 0.0      # through the gate, the flight starts at this vehicle time at the earliest
    lock: int | None = None    # the fd holding this instance's lock (lock_instance), closed by stop()
    warm: bool = False         # a process was forked by a warm pool (harness/flying/warm.py), not started fresh

    def dead(self) -> str | None:
        """Why the controller is no longer running (a process exited), or None."""
        for p, name in zip(self.procs, self.names):
            rc = p.poll()
            if rc is not None:
                how = f"killed by signal {-rc}" if rc < 0 else f"exited with code {rc}"
                return f"{name} process {how}"
        return None

    def stop(self, grace_s: float = 3.0) -> None:
        """End every process group: SIGCONT (a stopped process cannot die politely), SIGTERM, then SIGKILL.

        The clock gate opens first: an autopilot waiting for its physics obeys no SIGTERM.
        """
        try:
            self.clock.close()
        except OSError:
            pass
        for p in self.procs:
            for sig in (signal.SIGCONT, signal.SIGTERM):
                try:
                    os.killpg(p.pid, sig)
                except (ProcessLookupError, PermissionError):
                    pass
        deadline = time.monotonic() + grace_s
        for p in self.procs:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self.procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
        for path in self.stale:
            remove_stale_socket(path)
        if self.lock is not None:
            os.close(self.lock)
            self.lock = None


SETPRIV = shutil.which("setpriv")


def _die_with_parent(sig: int) -> None:
    """In the child before exec: PR_SET_PDEATHSIG (fallback when util-linux's setpriv is missing)."""
    import ctypes
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, sig)
    except (OSError, AttributeError):
        pass


def _start(cmd: list[str], log_dir: str, name: str, cwd: str | None = None,
           env: dict[str, str] | None = None, death_signal: str = "KILL") -> subprocess.Popen:
    """Start one process in its own session, logs in log_dir, ended by the kernel if its parent dies.

    `death_signal` (KILL, or TERM for our own processes, which clean up on it) is delivered when
    the thread that started it ends: a harness that is SIGKILLed leaves no autopilot behind (a
    real binary waiting for its physics obeys nothing but SIGKILL).
    """
    os.makedirs(log_dir, exist_ok=True)
    out = open(os.path.join(log_dir, f"{name}.stdout.log"), "wb")
    err = open(os.path.join(log_dir, f"{name}.stderr.log"), "wb")
    preexec = None
    if SETPRIV:
        cmd = [SETPRIV, f"--pdeathsig={death_signal}", "--", *cmd]
    else:
        sig = getattr(signal, f"SIG{death_signal}")
        preexec = lambda: _die_with_parent(sig)      # noqa: E731
    try:
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=err, start_new_session=True,
                                cwd=cwd or log_dir, env=env, preexec_fn=preexec)
    finally:
        out.close()
        err.close()


SHARED_AUTOPILOTS = Path(__file__).resolve().parents[3] / "shared" / "autopilots"
_SHARED = {"arducopter": ("CPSDIFF_ARDUCOPTER", "arducopter-master", "bin/arducopter"),
           "px4": ("CPSDIFF_PX4", "px4-main", "bin/px4")}


def real_autopilot(kind: str) -> str | None:
    """Where the real `kind` ('arducopter' or 'px4') binary is for tests and benchmarks, or None.

    CPSDIFF_ARDUCOPTER / CPSDIFF_PX4 when set, else the shared builds next to the repository
    (../shared/autopilots/arducopter-master, ../shared/autopilots/px4-main) when they are there.
    """
    env, folder, probe = _SHARED[kind]
    if os.environ.get(env):
        return os.environ[env]
    path = SHARED_AUTOPILOTS / folder
    return str(path) if os.access(path / probe, os.X_OK) else None


def px4_socket(instance: int) -> str:
    """The UNIX socket a PX4 SITL instance serves its px4-<module> commands on."""
    return f"/tmp/px4-sock-{instance}"


def socket_alive(path: str) -> bool:
    """True if a process accepts connections on this UNIX socket."""
    import socket as _socket
    if not os.path.exists(path):
        return False
    s = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    s.settimeout(0.2)
    try:
        s.connect(path)
        return True
    except (ConnectionRefusedError, FileNotFoundError):
        return False             # nobody listens: stale
    except OSError:
        return True              # a busy listener (full backlog, timeout) is still a listener
    finally:
        s.close()


def remove_stale_socket(path: str) -> bool:
    """Remove a UNIX socket nobody serves any more (a SIGKILLed PX4's); True if removed."""
    if os.path.lexists(path) and not socket_alive(path):
        try:
            os.unlink(path)
            return True
        except OSError:
            return False
    return False


def _wind_args(wind: Wind | None) -> list[str]:
    if wind is None or not (wind.speed_mps > 0 or wind.gust is not None):
        return []
    args = ["--wind", f"{wind.direction_deg!r},{wind.speed_mps!r}"]
    if wind.gust is not None:
        g = wind.gust
        args += ["--gust", f"{g.direction_deg!r},{g.speed_mps!r},{g.duration_s!r},{g.start_s!r}"]
    return args


def _home_arg(home: Home) -> str:
    return f"{home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r}"


def builtin_command(spec: ControllerSpec, instance: int, gcs_port: int, seed: int, home: Home,
                    wind: Wind | None, speedup: float) -> list[str]:
    """The command line of a built-in SITL process (its physics in-process, or through a bridge)."""
    cmd = [sys.executable, "-m", "sitl", "--autopilot", spec.target, "--instance", str(instance),
           "--gcs", f"udp:127.0.0.1:{gcs_port}", "--seed", str(seed), "--home", _home_arg(home)]
    cmd += ["--idle-clock", "frozen"]    # physics stops at rest: a flight does not depend on the GCS's pace
    if speedup > 0:
        cmd += ["--speedup", repr(speedup)]
    if spec.physics == "inprocess":
        cmd += _wind_args(wind)          # through a bridge the wind lives in the bridge
    else:
        cmd += ["--physics", spec.physics]
    for name, value in spec.params:
        cmd += ["--param", f"{name}={value!r}"]
    return cmd


def bridge_command(link: str, instance: int, home: Home, wind: Wind | None, rate_hz: float | None = None,
                   seed: int = 0, pipeline: bool = False, gate: tuple[str, int] | None = None,
                   json_numbers: str = "exact") -> list[str]:
    """The command line of `cpsdiff physics` serving one link for one instance (held by `gate` if given).

    `json_numbers` (ardupilot-json): "float32" for a real ArduCopter, whose parser keeps floats (the
    values it reads are the same, the reply is cheaper to write); "exact" for the built-ins' client.
    """
    cmd = [sys.executable, "-m", "aircraft.bridge", "--link", link, "--instance", str(instance),
           "--home", _home_arg(home), "--seed", str(seed)]
    if rate_hz:
        cmd += ["--rate", repr(float(rate_hz))]
    if pipeline:
        cmd.append("--pipeline")
    if json_numbers != "exact":
        cmd += ["--json-numbers", json_numbers]
    if gate is not None:
        cmd += ["--gate", f"{gate[0]}:{gate[1]}"]
    return cmd + _wind_args(wind)


def _fresh_dir(path: str) -> str:
    if os.path.lexists(path):
        shutil.rmtree(path) if os.path.isdir(path) and not os.path.islink(path) else os.remove(path)
    os.makedirs(path)
    return path


def arducopter_rate(spec: ControllerSpec) -> float:
    """The physics rate of an ArduCopter run: its SIM_RATE_HZ override, else 800 (as in arducopter-iris.parm).

    The bridge is started at this rate rather than following the servo packets' frame_rate: SITL's
    first packets may carry its compiled-in default (1200) before the parameter is applied, and
    SITL then follows 1 / the reply timestamps' step, so a fixed physics rate pins both.
    """
    for name, value in spec.params:
        if name == "SIM_RATE_HZ":
            return float(value)
    return ARDUCOPTER_RATE_HZ


def arducopter_command(spec: ControllerSpec, instance: int, gcs_port: int, home: Home, workdir: str,
                       speedup: float = 0.0, native_logs: bool = True) -> list[str]:
    """`arducopter` for lockstep against the bridge: JSON model, instance ports, clean EEPROM, UDP to the GCS.

    Writes the run's override file (the SPEC's ?NAME=value) into `workdir`. --defaults reads the
    files left to right, later ones winning: cpsdiff's frame parameters, the SPEC's params=FILE,
    the overrides.
    """
    defaults = [str(ARDUCOPTER_PARAMS)]
    if not native_logs:                # no DataFlash log (a user's params=FILE may still ask for one)
        quiet = os.path.join(workdir, "nolog.parm")
        with open(quiet, "w") as f:
            f.write("# cpsdiff: no DataFlash log for this run (native_logs off)\nLOG_BACKEND_TYPE 0\n")
        defaults.append(quiet)
    user = spec.option("params")
    if user:
        defaults.append(user)
    if spec.params:
        path = os.path.join(workdir, "overrides.parm")
        with open(path, "w") as f:
            f.write("# ?NAME=value overrides of the controller SPEC\n")
            for name, value in spec.params:
                f.write(f"{name} {value!r}\n")
        defaults.append(path)
    pace = speedup if speedup > 0 else float(spec.option("speedup", str(ARDUCOPTER_SPEEDUP)))
    return [spec.target, "--model", "JSON:127.0.0.1", "--instance", str(instance), "--rate", f"{arducopter_rate(spec):g}",
            "--home", f"{home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r},0",
            "--defaults", ",".join(defaults), "--serial0", f"udpclient:127.0.0.1:{gcs_port}",
            "--speedup", repr(pace), "--wipe"]


def _px4_param_lines(spec: ControllerSpec, native_logs: bool = True) -> list[str]:
    """`param set NAME VALUE` lines: cpsdiff's PX4 parameters, the SPEC's params=FILE, then ?NAME=value.

    Without native logs SDLOG_BACKEND 0 comes right after cpsdiff's own (rc.logging then starts no
    logger; a user's params=FILE may still ask for one).
    """
    lines = _px4_file_lines(str(PX4_PARAMS))
    if not native_logs:
        lines.append("param set SDLOG_BACKEND 0")
    if spec.option("params"):
        lines += _px4_file_lines(spec.option("params"))
    for name, value in spec.params:
        v = int(value) if float(value).is_integer() else value
        lines.append(f"param set {name} {v}")
    return lines


def _px4_file_lines(path: str) -> list[str]:
    """`param set` lines of a parameter file: NAME VALUE per line, or a QGroundControl .params file."""
    lines: list[str] = []
    with open(path) as f:
        for raw in f:
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.split("\t") if "\t" in line else line.split()
            if len(parts) >= 4 and parts[0].isdigit() and parts[1].isdigit():   # QGC .params row
                name, value = parts[2], parts[3]
            elif len(parts) >= 2:
                name, value = parts[0], parts[1]
            else:
                raise InputError(f"{path}: cannot read parameter line {raw.strip()!r} (expected NAME VALUE)")
            if not re.fullmatch(r"[A-Z][A-Z0-9_]*", name):
                raise InputError(f"{path}: {name!r} is not a PX4 parameter name")
            try:
                float(value)
            except ValueError:
                raise InputError(f"{path}: {name} {value!r} is not a number") from None
            lines.append(f"param set {name} {value}")
    return lines


_PX4_GCS_LINE = re.compile(r"^(\s*mavlink start .*-u \$udp_gcs_port_local\b.*?)\s*(-o \S+)?\s*$")
_PX4_GCS_PORT = re.compile(r"-u \$udp_gcs_port_local\b")


def px4_mavlink_script(lines: Sequence[str], gcs_port: int, mavlink: str = "lean") -> list[str]:
    """PX4's px4-rc.mavlink for one run: the GCS link sends to `gcs_port`; `mavlink` says what else runs.

    * ``stock``: everything as the build has it (the GCS link, the API/offboard link to UDP 14540 + N,
      the camera-payload and gimbal links, and the GCS link's 50 Hz streams of POSITION_TARGET_LOCAL_NED,
      LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE(_QUATERNION, _TARGET), SERVO_OUTPUT_RAW,
      RC_CHANNELS, OPTICAL_FLOW_RAD);
    * ``gcs``: only the GCS link (each other ``mavlink start`` and its ``mavlink stream`` lines become the
      shell's no-op ``:``, so an if-block stays a valid if-block), with its stock stream lines;
    * ``lean``: the GCS link only, without the stream lines: PX4's normal-mode set (HEARTBEAT,
      SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE, HOME_POSITION, MISSION_CURRENT, ... at 0.5-15 Hz;
      STATUSTEXT, events, COMMAND_ACK, the mission protocol and MISSION_ITEM_REACHED as they happen),
      and the ground station raises what it integrates (SERVO_OUTPUT_RAW 50 Hz, GLOBAL_POSITION_INT and
      ATTITUDE 10 Hz) with SET_MESSAGE_INTERVAL, as it does on every autopilot.

    Each MAVLink instance is a sender and a receiver thread woken by the lockstep clock: CPU for every
    simulated second. ValueError if there is no GCS line to point at the ground station.
    """
    out: list[str] = []
    done = False
    for line in lines:
        cmd = line.strip()
        m = _PX4_GCS_LINE.match(line)
        if m and not done:
            out.append(f"{m.group(1)} -o {gcs_port}")
            done = True
            continue
        if mavlink != "stock" and cmd.startswith("mavlink "):
            gcs = bool(_PX4_GCS_PORT.search(cmd))
            if (cmd.startswith("mavlink start") and not gcs) or (cmd.startswith("mavlink stream")
                                                                 and (not gcs or mavlink == "lean")):
                indent = line[:len(line) - len(line.lstrip())]
                out.append(f"{indent}: # cpsdiff (mavlink={mavlink}) does not run: {cmd}")
                continue
        out.append(line)
    if not done:
        raise ValueError("no GCS 'mavlink start ... -u $udp_gcs_port_local' line to point at the ground station")
    return out


def prepare_px4(spec: ControllerSpec, instance: int, gcs_port: int, workdir: str,
                native_logs: bool = True) -> tuple[list[str], dict[str, str]]:
    """A fresh rootfs and private etc/ for one PX4 run; returns (command, environment).

    The etc/ copy gets the run's parameters appended to init.d-posix/px4-rc.params (rcS sources it
    after the airframe), and its px4-rc.mavlink rewritten by px4_mavlink_script: the GCS link pointed
    at the harness port (`-o PORT`; by default every instance sends to 14550) and, unless the SPEC
    says ``mavlink=stock``, PX4's other MAVLink instances left out.
    """
    build, binary = px4_build(spec.target)
    etc = os.path.join(workdir, "etc")
    shutil.copytree(os.path.join(build, "etc"), etc, symlinks=False)
    for root, dirs, files in os.walk(etc):         # a read-only build gives read-only copies
        for name in dirs + files:
            path = os.path.join(root, name)
            os.chmod(path, os.stat(path).st_mode | 0o200)
    binary = px4_private_bin(build, binary, os.path.join(workdir, "bin"))
    rc_params = os.path.join(etc, "init.d-posix", "px4-rc.params")
    with open(rc_params, "a") as f:
        f.write("\n# cpsdiff: frame parameters, params=FILE, ?NAME=value overrides\n")
        for line in _px4_param_lines(spec, native_logs):
            f.write(line + "\n")
    rc_mavlink = os.path.join(etc, "init.d-posix", "px4-rc.mavlink")
    if os.path.isfile(rc_mavlink):
        with open(rc_mavlink) as f:
            text = f.read().splitlines()
        try:
            text = px4_mavlink_script(text, gcs_port, spec.option("mavlink", "lean") or "lean")
        except ValueError as exc:
            raise InputError(f"{rc_mavlink}: {exc}") from None
        with open(rc_mavlink, "w") as f:
            f.write("\n".join(text) + "\n")
    rootfs = _fresh_dir(os.path.join(workdir, "rootfs"))
    env = dict(os.environ)
    env["PX4_SYS_AUTOSTART"] = str(PX4_AUTOSTART)
    env["PX4_SIM_MODEL"] = "none_iris"
    env.pop("PX4_SIMULATOR", None)
    env.pop("PX4_GZ_MODEL", None)
    return [binary, "-d", "-i", str(instance), "-w", rootfs, etc], env


def launch(spec: ControllerSpec, instance: int, gcs_port: int, seed: int, home: Home, wind: Wind | None,
           log_dir: str, speedup: float = 0.0, native_logs: bool = True, warm=None) -> Launched:
    """Start the processes of a controller; they send MAVLink to 127.0.0.1:gcs_port.

    The physics bridge (when there is one) starts first; the autopilot comes first in `procs`, so
    it is signalled first when the run ends (ArduCopter only obeys SIGTERM while physics answers).
    `warm` (a harness.flying.warm.WarmPool) forks the built-in SITL and bridge processes from its warm
    server instead of starting fresh interpreters; real binaries always start fresh.
    """
    lock = lock_instance(instance)
    if lock is None:
        raise InstanceBusy(f"SITL instance {instance} is held by another run on this machine")
    launched = Launched([], [], log_dir, lock=lock)

    def start(cmd: list[str], name: str, cwd: str | None = None, env: dict[str, str] | None = None,
              death_signal: str = "KILL"):
        if warm is not None and env is None:
            try:
                proc = warm.spawn(cmd, log_dir, name, cwd=cwd)
            except RuntimeError:             # harness.flying.warm.WarmUnavailable: this one starts fresh
                proc = None
            if proc is not None:
                launched.warm = True
                return proc
        return _start(cmd, log_dir, name, cwd=cwd, env=env, death_signal=death_signal)

    if spec.kind == "builtin" and spec.physics == "inprocess":
        cmd = builtin_command(spec, instance, gcs_port, seed, home, wind, speedup)
        try:
            proc = start(cmd, "sitl")
        except BaseException:
            os.close(lock)
            raise
        launched.procs, launched.names = [proc], [f"{spec.target} SITL"]
        return launched
    default_settle = {"arducopter": ARDUCOPTER_SETTLE_S, "px4": PX4_SETTLE_S}.get(spec.kind, 0.0)
    launched.settle_s = float(spec.option("settle", str(default_settle)))
    piped = spec.kind == "arducopter" and spec.option("pipeline", "0") not in ("0", "", "false", "no")
    gate = None
    # The built-ins freeze their own physics at rest (a gate would never see a step to hold); a
    # real binary runs its clock from boot and is held by the gate during set-up.
    if spec.kind != "builtin" and spec.option("gate", "1") != "0" and not piped:
        launched.clock = GatedClock()
        gate = launched.clock.address

    def started(proc: subprocess.Popen, name: str, autopilot: bool) -> None:
        if autopilot:
            launched.procs.insert(0, proc)
            launched.names.insert(0, name)
        else:
            launched.procs.append(proc)
            launched.names.append(name)

    try:
        if spec.kind == "builtin":
            started(start(bridge_command(spec.physics, instance, home, wind, rate_hz=400.0, seed=seed, gate=gate),
                          "physics", death_signal="TERM"), "physics bridge", False)
            started(start(builtin_command(spec, instance, gcs_port, seed, home, wind, speedup), "sitl"),
                    f"{spec.target} SITL ({spec.physics})", True)
        elif spec.kind == "arducopter":
            if not 0 <= instance <= ARDUCOPTER_MAX_INSTANCE:
                # SITL keeps -I in a uint8: instance 300 would use the ports of instance 44
                raise InputError(f"{spec.label}: ArduCopter SITL instances are 0..{ARDUCOPTER_MAX_INSTANCE}, "
                                 f"got {instance} (use an InstancePool below 256)")
            workdir = _fresh_dir(os.path.join(log_dir, "arducopter"))
            started(start(bridge_command("ardupilot-json", instance, home, wind, rate_hz=arducopter_rate(spec),
                                         seed=seed, pipeline=piped, gate=gate, json_numbers="float32"),
                          "physics", death_signal="TERM"), "physics bridge", False)
            started(_start(arducopter_command(spec, instance, gcs_port, home, workdir, speedup, native_logs),
                           log_dir, "arducopter", cwd=workdir), "arducopter SITL", True)
        else:
            workdir = _fresh_dir(os.path.join(log_dir, "px4"))
            rate = float(spec.option("rate", str(PX4_RATE_HZ)))
            sock = px4_socket(instance)
            remove_stale_socket(sock)              # a SIGKILLed PX4 of an earlier run leaves it behind
            launched.stale.append(sock)
            started(start(bridge_command("px4-hil", instance, home, wind, rate_hz=rate, seed=seed, gate=gate)
                          + ["--stale", sock], "physics", death_signal="TERM"), "physics bridge", False)
            cmd, env = prepare_px4(spec, instance, gcs_port, workdir, native_logs)
            from harness.station.px4_events import EventCatalog
            launched.events = EventCatalog.for_px4_build(px4_build(spec.target)[0])
            started(_start(cmd, log_dir, "px4", cwd=os.path.join(workdir, "rootfs"), env=env), "px4 SITL", True)
    except BaseException:
        launched.stop(0.5)
        raise
    return launched


def instance_ports_free(i: int) -> bool:
    """True if no port any kind of controller would use as instance i is taken."""
    udp = (BUILTIN_MAVLINK_BASE + STRIDE * i,    # built-in MAVLink
           9002 + STRIDE * i,                    # ardupilot-json physics
           5501 + STRIDE * i,                    # ArduCopter SITL RC input
           18570 + i, 14580 + i)                 # PX4 GCS and API links
    tcp = (4560 + i,                             # px4-hil physics
           5760 + STRIDE * i, 5762 + STRIDE * i, 5763 + STRIDE * i)   # ArduCopter serial ports
    return (all(port_free(p) for p in udp) and all(port_free(p, tcp=True) for p in tcp)
            and not socket_alive(px4_socket(i)))


class InstanceBusy(RuntimeError):
    """The instance was taken by another run between the pool's check and the launch: try another."""


INSTANCE_LOCKS = Path(tempfile.gettempdir()) / "cpsdiff-instances"


def lock_instance(instance: int) -> int | None:
    """Hold instance `instance` on this machine (an flock, released by closing the fd), or None if held.

    Two campaigns on one machine (or a campaign beside a `cpsdiff fly`) then never start two
    controllers on one instance's ports, whatever their instance ranges: the one that comes second
    takes another instance instead of failing to bind.
    """
    if not INSTANCE_LOCKS.is_dir():
        INSTANCE_LOCKS.mkdir(parents=True, exist_ok=True)
        try:
            os.chmod(INSTANCE_LOCKS, 0o1777)       # every user's runs share the machine's ports
        except OSError:
            pass
    fd = os.open(INSTANCE_LOCKS / f"instance-{instance}.lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def instance_unlocked(instance: int) -> bool:
    """True if no run on this machine holds the instance right now."""
    fd = lock_instance(instance)
    if fd is None:
        return False
    os.close(fd)
    return True


class InstancePool:
    """Hands out SITL instance numbers whose ports are free and that no other run holds, from a range of this
    worker's own (thread-safe: both sides of a paired run take from one pool)."""

    def __init__(self, start: int = 0, count: int = 40):
        self.start, self.count = start, count
        self._next = 0
        self._lock = threading.Lock()

    def __getstate__(self) -> dict:
        d = dict(self.__dict__)
        d.pop("_lock", None)
        return d

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        self._lock = threading.Lock()

    def take(self) -> int:
        with self._lock:
            for _ in range(self.count):
                i = self.start + self._next
                self._next = (self._next + 1) % self.count
                if instance_unlocked(i) and instance_ports_free(i):
                    return i
        from harness.errors import NoFreeInstance
        raise NoFreeInstance(f"no free SITL instance in {self.start}..{self.start + self.count - 1}")
