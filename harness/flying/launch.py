"""Controller SPECs and the processes behind them: start one autopilot (and its physics), stop it for sure.

Generic: each family (harness/families/) says which SPEC kind, options, ports and launcher it has;
the table below lists the families that come with cpsdiff.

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
  lines into the run's copy of px4-rc.params and as PX4_PARAM_<NAME> variables (PX4 main's way);
* ``rate=HZ`` (px4): the bridge's lockstep rate (default 250, PX4's IMU_INTEG_RATE);
* ``mavlink=lean|gcs|stock`` (px4): which of PX4's MAVLink set-up runs (see harness/families/px4.py: prepare_px4): ``lean``
  (default) the GCS instance only, at PX4's normal-mode rates (the ground station asks for the
  rates it needs); ``gcs`` the GCS instance with the stock 50 Hz stream lines; ``stock`` all four
  instances of PX4's px4-rc.mavlink (GCS, API/offboard on UDP 14540 + N, camera payload, gimbal);
* ``speedup=X`` (arducopter): SIM_SPEEDUP (default 1000, i.e. as fast as the lockstep goes);
* ``pipeline=1`` (arducopter): the bridge's ``--pipeline`` mode (physics stepped while ArduCopter
  computes the next frame; one physics step of actuator latency; faster on two free cores);
* ``pdef=FILE`` (arducopter): ArduPilot's parameter metadata (apm.pdef.json or apm.pdef.xml, also
  .xml.gz / .xml.xz) the ``?NAME=value`` overrides are checked against before anything starts
  (default: such a file beside the binary or in the folder above it; none: checked after boot only);
* ``rest=hold|step`` (arducopter, px4): the bridge's ``--rest``: until the motors first run, hold
  the vehicle at rest without stepping JSBSim (``hold``, default: the boot costs a reply per
  frame) or step JSBSim every frame (``step``, as before 2026-12-18).

Each run gets a clean working folder inside its log folder (ArduCopter: eeprom.bin, logs/,
terrain/ start empty, and ``-w`` wipes the EEPROM too; PX4: a fresh rootfs and a private copy of
the build's etc/), so nothing leaks from one run into the next. Every process is started in its
own session (process group) with stdout/stderr in the run's log folder, and ``Launched.stop()``
ends every group: SIGTERM, then SIGKILL after a grace period.
"""
from __future__ import annotations

import fcntl
import os
import re
import tempfile
import threading
import time
from pathlib import Path
from urllib.parse import parse_qsl

from aircraft.geo import Home
from aircraft.physics import RESTS
from aircraft.wind import Wind
from harness.errors import InputError, input_file_problem
from harness.model import Status
from harness.families import builtin_names, by_builtin, by_kind, families, kinds
from harness.families.base import (PARAMS_DIR, SHARED_AUTOPILOTS, ControllerSpec, Starter, bridge_command, builtin_command,
                                   number_option)
from harness.families.startup import Fatal, StartupWatch
from harness.families.runfiles import socket_alive
from harness.flying.processes import Launched, start_process
from harness.station.clock import GatedClock
from harness.station.link import port_free

__all__ = ["ControllerSpec", "Launched", "parse_spec", "launch", "instance_limit", "instance_ports_free", "InstanceBusy",
           "InstancePool", "lock_instance", "instance_unlocked", "real_autopilot", "BUILTIN_MAVLINK_BASE", "STRIDE",
           "LINKS", "SHARED_AUTOPILOTS"]

BUILTIN_MAVLINK_BASE = 15760     # must match sitl/ports.py: the built-in's own UDP port is base + 10 x instance
STRIDE = 10
LINKS = ("ardupilot-json", "px4-hil")
# a built-in SITL refusing a parameter at start (sitl/process.py); its exit is the watch's too
BUILTIN_FATAL = (Fatal(r"unknown parameter", Status.REJECTED),)
BUILTIN_OPTIONS = ("physics",)   # option keys of `builtin:` (lower-case keys; upper-case keys are autopilot parameters)


def _given_once(pairs: list[tuple[str, object]], text: str, where: str, what: str) -> None:
    """InputError naming `where` if a key appears twice in one SPEC (the query would keep one silently)."""
    seen: set[str] = set()
    for name, _ in pairs:
        if name in seen:
            raise InputError(f"{where}: {what} {name} is given twice in {text!r}: give it once")
        seen.add(name)


def _check_builtin_params(target: str, params: list[tuple[str, float]], where: str) -> None:
    """InputError naming `where` for a parameter the built-in `target` does not have, a value its real
    counterpart refuses (sitl/parameters.py: PX4's metadata, ArduPilot's documented ranges), or one
    parameter given under two spellings (WP_SPD and WPNAV_SPEED): checked here, before anything
    starts, so that a value no ground station would send is not flown into a timeout that looks
    like a finding."""
    from sitl.parameters import table    # the built-ins' parameter tables: data, no flight stack

    tab = table(target)
    spelt: dict[str, str] = {}
    for name, value in params:
        if why := tab.problem(name, value):
            raise InputError(f"{where}: {why}")
        kept = tab.spelling(name)[0]        # type: ignore[index]  # problem() said it has one
        if kept in spelt:
            raise InputError(f"{where}: parameter {name} and {spelt[kept]} are one parameter ({kept}): give it once")
        spelt[kept] = name


def parse_spec(text: str, where: str = "controller") -> ControllerSpec:
    """Parse `kind:target?K=v&...`; InputError naming `where` if malformed.

    Every kind: a parameter or option given twice, a value no MAVLink parameter can carry (a
    float32) is refused; `builtin:` parameters are held to the built-in's table (names, ranges);
    a real kind's target and parameters are checked by its family (harness/families/).
    """
    from sitl.parameters import float32_problem
    body, _, query = text.partition("?")
    kind, sep, target = body.partition(":")
    if not sep or not target:
        raise InputError(f"{where}: {text!r} is not a SPEC (expected kind:target, e.g. builtin:arducopter)")
    known = kinds()
    if kind not in known:
        raise InputError(f"{where}: unknown controller kind {kind!r} in {text!r} (known: {', '.join(known)})")
    fam = None if kind == "builtin" else by_kind(kind)
    allowed = BUILTIN_OPTIONS if fam is None else fam.options
    params: list[tuple[str, float]] = []
    options: list[tuple[str, str]] = []
    for name, value in parse_qsl(query, keep_blank_values=True):
        if name[:1].islower():
            if name not in allowed:
                raise InputError(f"{where}: unknown option {name!r} for {kind} in {text!r} "
                                 f"(known: {', '.join(allowed)}; parameters are UPPER-CASE)")
            options.append(("params" if name == "defaults" else name, value))
            continue
        try:
            number = float(value)
        except ValueError:
            raise InputError(f"{where}: parameter {name}={value!r} is not a number") from None
        if not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name):
            raise InputError(f"{where}: {name!r} is not a parameter name (upper case, at most 16 characters)")
        if why := float32_problem(number):         # 1e39: PARAM_VALUE cannot carry it (read back as "no such")
            raise InputError(f"{where}: parameter {name}={value} {why}")
        params.append((name, number))
    _given_once(params, text, where, "parameter")
    _given_once(options, text, where, "option")
    opts = dict(options)
    if opts.get("gate", "1") not in ("0", "1"):
        raise InputError(f"{where}: gate={opts['gate']!r}: expected 1 (hold the clock during set-up) or 0")
    if opts.get("rest", "hold") not in RESTS:
        raise InputError(f"{where}: rest={opts['rest']!r}: expected hold (the vehicle held at rest until the "
                         f"motors run) or step (JSBSim stepped every frame)")
    if fam is None:
        names = builtin_names()
        if target not in names:
            raise InputError(f"{where}: unknown built-in {target!r} (known: {', '.join(dict.fromkeys(names.values()))})")
        target = names[target]
        _check_builtin_params(target, params, where)
        link = opts.get("physics", "inprocess")
        if link not in LINKS + ("inprocess",):
            raise InputError(f"{where}: physics={link!r}: unknown physics link (known: inprocess, "
                             f"{', '.join(LINKS)})")
    else:
        if fam.path_target:
            target = os.path.abspath(os.path.expanduser(target))
        if opts.get("pdef"):                          # a metadata file (arducopter): a path, read where it enters
            opts["pdef"] = os.path.abspath(os.path.expanduser(opts["pdef"]))
            options = [(k, opts["pdef"] if k == "pdef" else v) for k, v in options]
        target = fam.check_target(target, opts, params, where)
        if "settle" in opts:
            number_option(opts["settle"], "settle", 0.0, 600.0, where)
        if "params" in opts:
            path = os.path.abspath(os.path.expanduser(opts["params"]))
            if why := input_file_problem(path):      # a regular file of a sane size: not a FIFO, not /dev/zero
                raise InputError(f"{where}: params={opts['params']}: {why}")
            options = [(k, path if k == "params" else v) for k, v in options]
    if fam is None:
        builtin = by_builtin(target)
        family, physics = (builtin.name if builtin is not None else target), opts.get("physics") or "inprocess"
    else:
        family, physics = fam.name, fam.link or "inprocess"
    return ControllerSpec(kind, target, tuple(params), text, tuple(options), family, physics)


def instance_limit(specs, default: int) -> int:
    """The highest instance number every controller of `specs` can take (a real ArduCopter: 255), else `default`."""
    top = default
    for spec in specs:
        kind = getattr(spec, "kind", "")
        if kind and kind != "builtin":
            limit = by_kind(kind).max_instance
            if limit is not None:
                top = min(top, limit)
    return top


def real_autopilot(kind: str) -> str | None:
    """Where the real `kind` ('arducopter' or 'px4') binary is for tests and benchmarks, or None.

    CPSDIFF_ARDUCOPTER / CPSDIFF_PX4 when set, else the shared builds next to the repository
    (../shared/autopilots/arducopter-master, ../shared/autopilots/px4-main) when they are there.
    """
    env, folder, probe = by_kind(kind).shared_build
    if os.environ.get(env):
        return os.environ[env]
    path = SHARED_AUTOPILOTS / folder
    return str(path) if os.access(path / probe, os.X_OK) else None


def launch(spec: ControllerSpec, instance: int, gcs_port: int, seed: int, home: Home, wind: Wind | None,
           log_dir: str, speedup: float = 0.0, native_logs: bool = True, warm=None) -> Launched:
    """Start the processes of a controller; they send MAVLink to 127.0.0.1:gcs_port.

    A built-in (`builtin:NAME`) is started here (through a physics bridge if its SPEC asks); a real
    binary by its family's launcher (harness/families/). The physics bridge (when there is one)
    starts first; the autopilot comes first in `procs`, so it is signalled first when the run ends
    (ArduCopter only obeys SIGTERM while physics answers). `warm` (a harness.flying.warm.WarmPool)
    forks the built-in SITL and bridge processes from its warm server instead of starting fresh
    interpreters; real binaries always start fresh.
    """
    log_dir = os.path.abspath(log_dir)      # the autopilots run in folders of their own: no relative path reaches them
    lock = lock_instance(instance, wait_s=PROBE_WAIT_S)
    if lock is None:
        raise InstanceBusy(f"SITL instance {instance} is held by another run on this machine")
    launched = Launched([], [], log_dir, lock=lock)
    fam = by_builtin(spec.target) if spec.kind == "builtin" else by_kind(spec.kind)
    fatal = BUILTIN_FATAL if spec.kind == "builtin" else fam.fatal
    launched.watch = StartupWatch(log_dir, fatal, [log_dir, str(PARAMS_DIR)])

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
        return start_process(cmd, log_dir, name, cwd=cwd, env=env, death_signal=death_signal)

    def start_fresh(cmd: list[str], name: str, cwd: str | None = None, env: dict[str, str] | None = None,
                    death_signal: str = "KILL"):
        return start_process(cmd, log_dir, name, cwd=cwd, env=env, death_signal=death_signal)

    if spec.kind == "builtin" and spec.physics == "inprocess":
        cmd = builtin_command(spec, instance, gcs_port, seed, home, wind, speedup)
        try:
            proc = start(cmd, "sitl")
        except BaseException:
            os.close(lock)
            raise
        launched.procs, launched.names = [proc], [f"{spec.target} SITL"]
        return launched
    default_settle = 0.0 if spec.kind == "builtin" else fam.settle_s
    launched.settle_s = float(spec.option("settle", str(default_settle)))
    gate = None
    # The built-ins freeze their own physics at rest (a gate would never see a step to hold); a
    # real binary runs its clock from boot and is held by the gate during set-up.
    if spec.kind != "builtin" and spec.option("gate", "1") != "0" and fam.gated(spec):
        launched.clock = GatedClock()
        gate = launched.clock.address
    run = Starter(spec, instance, gcs_port, seed, home, wind, log_dir, speedup, native_logs, gate, launched,
                  start, start_fresh)
    try:
        if spec.kind == "builtin":
            run.started(start(bridge_command(spec.physics, instance, home, wind, rate_hz=400.0, seed=seed, gate=gate),
                              "physics", death_signal="TERM"), "physics bridge", False)
            run.started(start(builtin_command(spec, instance, gcs_port, seed, home, wind, speedup), "sitl"),
                        f"{spec.target} SITL ({spec.physics})", True)
        else:
            fam.launch(run)
    except BaseException:
        launched.stop(0.5)
        raise
    return launched


def instance_ports_free(i: int) -> bool:
    """True if no port any kind of controller would use as instance i is taken."""
    udp = [BUILTIN_MAVLINK_BASE + STRIDE * i]    # built-in MAVLink
    tcp: list[int] = []
    stale: list[str] = []
    for f in families():                         # each family's real binary and its physics link
        u, t = f.ports(i)
        udp += u
        tcp += t
        stale += f.stale_sockets(i)
    return (all(port_free(p) for p in udp) and all(port_free(p, tcp=True) for p in tcp)
            and not any(socket_alive(s) for s in stale))


class InstanceBusy(RuntimeError):
    """The instance was taken by another run between the pool's check and the launch: try another."""


INSTANCE_LOCKS = Path(tempfile.gettempdir()) / "cpsdiff-instances"
PROBE_WAIT_S = 0.25      # how long a launch waits out another pool's probe of its instance


def lock_instance(instance: int, wait_s: float = 0.0) -> int | None:
    """Hold instance `instance` on this machine (an flock, released by closing the fd), or None if held.

    Two campaigns on one machine (or a campaign beside a `cpsdiff fly`) then never start two
    controllers on one instance's ports, whatever their instance ranges: the one that comes second
    takes another instance instead of failing to bind. `wait_s`: keep trying that long, for a
    lock that is only being probed (InstancePool.take locks an instance for a moment to see that
    it is free, in any run on the machine); a run that holds it holds it for its whole flight.
    """
    deadline = time.monotonic() + wait_s
    while True:
        fd = _try_lock(instance)
        if fd is not None or time.monotonic() >= deadline:
            return fd
        time.sleep(0.005)


def _try_lock(instance: int) -> int | None:
    """One non-blocking attempt at the instance's flock: its fd, or None if someone holds it."""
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
