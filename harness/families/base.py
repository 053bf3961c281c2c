"""The interface of an autopilot family: how to launch it for a SPEC, how to speak to it, when it is ready.

A family is one subclass of :class:`Family` (the pattern of QGroundControl's FirmwarePlugin: one
plugin per firmware, chosen by name from the SPEC and by HEARTBEAT.autopilot on the wire), registered
by name in harness/families/registry.py. What a family holds:

* ``name``, ``builtin`` / ``aliases``: ``builtin:NAME`` SPECs start the built-in ``python -m sitl
  --autopilot BUILTIN`` (physics in-process or through a bridge); None for a family without one;
* ``kind``, ``link``, ``options``: the SPEC kind of its real binary (``arducopter:PATH``), the physics
  link that binary flies through, and the lower-case SPEC options it takes;
* ``dialect``: what the ground station needs to drive it (harness/families/dialect.py);
* ``params_file``: cpsdiff's frame parameters for it (sitl/params/);
* the readiness rule: ``settle_s`` (through the clock gate the flight starts at this vehicle time)
  on top of the ground station's generic one (3-D fix, home, pre-arm as ``dialect`` reports it);
* ``check_target`` (SPEC validation, one-line InputErrors) and ``launch`` (its processes).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, ClassVar, Sequence

from aircraft.geo import Home
from aircraft.wind import Wind
from harness.errors import InputError
from harness.families.dialect import Dialect
from harness.families.startup import Fatal

PARAMS_DIR = Path(__file__).resolve().parents[2] / "sitl" / "params"
SHARED_AUTOPILOTS = Path(__file__).resolve().parents[3] / "shared" / "autopilots"


@dataclass(frozen=True)
class ControllerSpec:
    """A parsed controller SPEC, with its family and physics link as parse_spec resolved them (the registry's)."""

    kind: str
    target: str
    params: tuple[tuple[str, float], ...] = ()
    text: str = ""
    options: tuple[tuple[str, str], ...] = ()
    family: str = ""        # the name of its family ('arducopter', 'px4', or a registered one)
    physics: str = "inprocess"   # the physics link it flies through ('inprocess' for a plain built-in)

    @property
    def label(self) -> str:
        return self.text or f"{self.kind}:{self.target}"

    def option(self, name: str, default: str | None = None) -> str | None:
        for k, v in self.options:
            if k == name:
                return v
        return default



@dataclass
class Starter:
    """What a family's launch gets from the launcher: the run's set-up and how to start and record processes.

    `log_dir` is absolute. `start` may fork from the warm pool (harness/flying/warm.py) when `env` is
    None; `start_fresh` always starts a new process. `started(proc, name, autopilot)` records it in the Launched (the
    autopilot first, so it is signalled first when the run ends).
    """

    spec: ControllerSpec
    instance: int
    gcs_port: int
    seed: int
    home: Home
    wind: Wind | None
    log_dir: str
    speedup: float
    native_logs: bool
    gate: tuple[str, int] | None
    launched: object                      # harness.flying.processes.Launched
    start: Callable[..., subprocess.Popen]
    start_fresh: Callable[..., subprocess.Popen]

    def work_dir(self, name: str) -> str:
        """A fresh working folder `log_dir/name` for the autopilot, by a path its start-up takes as is (no
        space, comma or non-ASCII letter: else made in the temporary folder and moved back when the run
        ends; harness/families/runfiles.py: work_dir)."""
        from harness.families.runfiles import work_dir
        place = os.path.join(self.log_dir, name)
        path, tmp = work_dir(place)
        if tmp is not None:
            self.launched.moved.append((tmp, place))
            if self.launched.watch is not None:
                self.launched.watch.own.append(tmp)      # a line naming it names the harness's set-up
        return path

    def started(self, proc: subprocess.Popen, name: str, autopilot: bool) -> None:
        """Record a started process (the autopilot goes first in the stop order)."""
        launched = self.launched
        if autopilot:
            launched.procs.insert(0, proc)
            launched.names.insert(0, name)
        else:
            launched.procs.append(proc)
            launched.names.append(name)


class Family:
    """One autopilot family; subclass it and register an instance (harness.families.register)."""

    name: ClassVar[str] = ""
    dialect: ClassVar[Dialect]
    builtin: ClassVar[str | None] = None          # `python -m sitl --autopilot` name, None: no built-in
    aliases: ClassVar[tuple[str, ...]] = ()       # other names `builtin:NAME` accepts
    kind: ClassVar[str | None] = None             # SPEC kind of the real binary, None: built-in only
    link: ClassVar[str | None] = None             # physics link of the real binary (ardupilot-json, px4-hil)
    options: ClassVar[tuple[str, ...]] = ()       # lower-case SPEC options of `kind`
    params_file: ClassVar[Path | None] = None     # cpsdiff's frame parameters (sitl/params/)
    settle_s: ClassVar[float] = 0.0               # readiness: through the gate, fly from this vehicle time on
    max_instance: ClassVar[int | None] = None     # highest SITL instance number the binary takes
    shared_build: ClassVar[tuple[str, str, str] | None] = None   # (env variable, folder, probe) for real_autopilot
    path_target: ClassVar[bool] = True            # the SPEC target is a path (made absolute)
    fatal: ClassVar[tuple[Fatal, ...]] = ()     # lines by which its binary says it will not fly (harness/families/startup.py)

    def check_target(self, target: str, opts: dict[str, str], params: Sequence[tuple[str, float]],
                     where: str) -> str:
        """The SPEC target resolved (e.g. the binary inside a folder); InputError naming `where` if unusable."""
        return target

    def launch(self, run: Starter) -> None:
        """Start the processes of a real controller (and its physics bridge) through `run`."""
        raise InputError(f"{run.spec.label}: family {self.name} has no launcher for kind {self.kind}")

    def gated(self, spec: ControllerSpec) -> bool:
        """Whether the clock gate may hold its real binary during set-up (`?gate=0` turns it off anyway)."""
        return True

    def events(self, spec: ControllerSpec) -> object:
        """The autopilot's event metadata for the ground station (PX4's EVENT messages), None if it has none."""
        return None

    def ports(self, instance: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(UDP, TCP) ports its real binary uses as `instance`, beyond the built-in's own."""
        return (), ()

    def stale_sockets(self, instance: int) -> tuple[str, ...]:
        """UNIX sockets whose live server means `instance` is taken (PX4's command socket)."""
        return ()


# -- helpers every family's launcher uses --------------------------------------------------------
def number_option(text: str, name: str, lo: float, hi: float, where: str) -> float:
    """A SPEC option's number, checked to lie in lo..hi (one-line InputError otherwise)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not lo <= value <= hi:
        raise InputError(f"{where}: {name}={text!r} is not a number in {lo:g}..{hi:g}")
    return value


def is_elf_executable(path: str) -> bool:
    """True if `path` is an executable ELF program."""
    try:
        with open(path, "rb") as f:
            return f.read(4) == b"\x7fELF" and os.access(path, os.X_OK)
    except OSError:
        return False


def wind_args(wind: Wind | None) -> list[str]:
    """`--wind` / `--gust` arguments of `python -m sitl` and `cpsdiff physics` (none in calm air)."""
    if wind is None or not (wind.speed_mps > 0 or wind.gust is not None):
        return []
    args = ["--wind", f"{wind.direction_deg!r},{wind.speed_mps!r}"]
    if wind.gust is not None:
        g = wind.gust
        args += ["--gust", f"{g.direction_deg!r},{g.speed_mps!r},{g.duration_s!r},{g.start_s!r}"]
    return args


def home_arg(home: Home) -> str:
    """`--home LAT,LON,ALT` with every digit kept."""
    return f"{home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r}"


def builtin_command(spec: ControllerSpec, instance: int, gcs_port: int, seed: int, home: Home,
                    wind: Wind | None, speedup: float, autopilot: str | None = None) -> list[str]:
    """The command line of a built-in SITL process (its physics in-process, or through a bridge)."""
    cmd = [sys.executable, "-m", "sitl", "--autopilot", autopilot or spec.target, "--instance", str(instance),
           "--gcs", f"udp:127.0.0.1:{gcs_port}", "--seed", str(seed), "--home", home_arg(home)]
    cmd += ["--idle-clock", "frozen"]    # physics stops at rest: a flight does not depend on the GCS's pace
    if speedup > 0:
        cmd += ["--speedup", repr(speedup)]
    if spec.physics == "inprocess":
        cmd += wind_args(wind)           # through a bridge the wind lives in the bridge
    else:
        cmd += ["--physics", spec.physics]
    for name, value in spec.params:
        cmd += ["--param", f"{name}={value!r}"]
    return cmd


def bridge_command(link: str, instance: int, home: Home, wind: Wind | None, rate_hz: float | None = None,
                   seed: int = 0, pipeline: bool = False, gate: tuple[str, int] | None = None,
                   json_numbers: str = "exact", rest: str | None = None) -> list[str]:
    """The command line of `cpsdiff physics` serving one link for one instance (held by `gate` if given).

    `rest`: the bridge's --rest (hold the vehicle at rest until the motors first run, or step JSBSim);
    None or empty (a SPEC without ``rest=``): the bridge's default, hold.

    `json_numbers` (ardupilot-json): "float32" for a real ArduCopter, whose parser keeps floats (the
    values it reads are the same, the reply is cheaper to write); "exact" for the built-ins' client.
    """
    cmd = [sys.executable, "-m", "aircraft.bridge", "--link", link, "--instance", str(instance),
           "--home", home_arg(home), "--seed", str(seed)]
    if rate_hz:
        cmd += ["--rate", repr(float(rate_hz))]
    if pipeline:
        cmd.append("--pipeline")
    if json_numbers != "exact":
        cmd += ["--json-numbers", json_numbers]
    if gate is not None:
        cmd += ["--gate", f"{gate[0]}:{gate[1]}"]
    if rest and rest != "hold":
        cmd += ["--rest", rest]
    return cmd + wind_args(wind)
