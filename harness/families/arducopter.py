"""ArduCopter: the built-in `builtin:arducopter` and real SITL binaries (`arducopter:PATH`, ardupilot-json link).

Facts from ../shared/PROTOCOLS.md and the real builds: a mission is flown from GUIDED -> arm ->
MISSION_START(0, 0); home is mission item 0; altitudes are stored as whole centimetres and hold
times as whole seconds; SITL keeps --instance in a uint8.
"""
from __future__ import annotations

import os
import re
from typing import Sequence

from harness.errors import InputError, input_file_problem, read_input_bytes
from harness.families.base import PARAMS_DIR, ControllerSpec, Family, Starter, bridge_command, is_elf_executable
from harness.families.dialect import MAV_AUTOPILOT_ARDUPILOTMEGA, Dialect
from harness.families.startup import Fatal
from harness.model import Status

ARDUCOPTER_PARAMS = PARAMS_DIR / "arducopter-iris.parm"
ARDUCOPTER_SPEEDUP = 1000.0
ARDUCOPTER_RATE_HZ = 800.0
ARDUCOPTER_MAX_INSTANCE = 255    # SITL stores --instance in a uint8
# Through the clock gate a real autopilot's flight starts at a fixed time on its clock, after its
# estimator has converged in every run (see GroundStation.start_mission): seen with the shared
# builds, ArduCopter master's EKF3 uses GPS (arming allowed) about 42 s after boot. `?settle=S` overrides it.
ARDUCOPTER_SETTLE_S = 45.0

ARDUPILOT = Dialect(
    name="ardupilot", autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA, home_is_item0=True, arm_mode="GUIDED",
    mission_modes=("AUTO",),
    modes={"STABILIZE": (0, 0), "ACRO": (1, 0), "ALT_HOLD": (2, 0), "AUTO": (3, 0), "GUIDED": (4, 0),
           "LOITER": (5, 0), "RTL": (6, 0), "CIRCLE": (7, 0), "LAND": (9, 0), "POSHOLD": (16, 0),
           "BRAKE": (17, 0), "SMART_RTL": (21, 0)},
    storage="ardupilot", land_here_as_zero=True,
)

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
    if not is_elf_executable(p):
        raise InputError(f"{where}: {p}: not an executable program (an ArduCopter SITL binary, "
                         f"e.g. ardupilot/build/sitl/bin/arducopter)")
    return p


# ArduPilot's parameter metadata (Tools/autotest/param_metadata/param_parse.py writes apm.pdef.xml and
# apm.pdef.json; autotest.ardupilot.org/Parameters/ArduCopter/ publishes them, .xml also compressed),
# looked for beside the binary and in the folder above it, or named by ?pdef=FILE
PDEF_NAMES = ("apm.pdef.json", "apm.pdef.xml", "apm.pdef.xml.gz", "apm.pdef.xml.xz")


def _range_of(text: str | None) -> tuple[float, float] | None:
    try:
        lo, hi = (float(x) for x in str(text).split()[:2])
        return lo, hi
    except (TypeError, ValueError):
        return None


def _values_of(pairs: dict | list | None) -> tuple[float, ...]:
    out = []
    for code in (pairs or ()):
        try:
            out.append(float(code))
        except (TypeError, ValueError):
            continue
    return tuple(out)


def arducopter_metadata(path: str) -> dict[str, dict]:
    """ArduPilot parameter metadata by name from an apm.pdef.json or apm.pdef.xml[.gz|.xz] file: each name's
    `range` (low, high) or None, `values` (the documented codes; () for none) and `bitmask`; InputError if
    the file cannot be read as one."""
    import gzip
    import json
    import lzma
    import xml.etree.ElementTree as ET

    data = read_input_bytes(path)
    try:
        if path.endswith(".gz"):
            data = gzip.decompress(data)
        elif path.endswith(".xz"):
            data = lzma.decompress(data)
    except (OSError, lzma.LZMAError, EOFError) as exc:
        raise InputError(f"{path}: cannot read: not a compressed file ({exc})") from None
    out: dict[str, dict] = {}
    if path.endswith(".json"):
        try:
            doc = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise InputError(f"{path}: not ArduPilot parameter metadata (JSON: {exc})") from None
        groups = doc.values() if isinstance(doc, dict) else ()
        for group in groups:
            if not isinstance(group, dict):
                continue
            for name, m in group.items():
                if isinstance(m, dict) and re.fullmatch(r"[A-Z][A-Z0-9_]*", str(name).split(":")[-1]):
                    rng = m.get("Range")
                    out[str(name).split(":")[-1]] = {
                        "range": _range_of(f"{rng.get('low')} {rng.get('high')}") if isinstance(rng, dict) else None,
                        "values": _values_of(m.get("Values")), "bitmask": bool(m.get("Bitmask"))}
    else:
        if b"<!DOCTYPE" in data[:4096] or b"<!ENTITY" in data[:4096]:
            raise InputError(f"{path}: not ArduPilot parameter metadata (a DOCTYPE or ENTITY declaration)")
        try:
            root = ET.fromstring(data)
        except ET.ParseError as exc:
            raise InputError(f"{path}: not ArduPilot parameter metadata (XML: {exc})") from None
        for el in root.iter("param"):
            name = (el.get("name") or "").split(":")[-1]
            if not name:
                continue
            fields = {f.get("name"): (f.text or "") for f in el.findall("field")}
            out[name] = {"range": _range_of(fields.get("Range")),
                         "values": _values_of([v.get("code") for v in el.iter("value")]),
                         "bitmask": "Bitmask" in fields or el.find("bitmask") is not None}
    if not out:
        raise InputError(f"{path}: not ArduPilot parameter metadata (no parameter in it)")
    return out


def arducopter_metadata_file(binary: str, opts: dict[str, str]) -> str | None:
    """The metadata file for a binary: ?pdef=FILE, else an apm.pdef.* beside it or in the folder above, else None."""
    if opts.get("pdef"):
        return opts["pdef"]
    here = os.path.dirname(binary)
    for folder in (here, os.path.dirname(here)):
        for name in PDEF_NAMES:
            cand = os.path.join(folder, name)
            if os.path.isfile(cand):
                return cand
    return None


def check_arducopter_params(binary: str, opts: dict[str, str], params: Sequence[tuple[str, float]],
                            where: str) -> None:
    """One line (InputError) for a SPEC parameter the build's metadata does not list or a value outside its
    documented range or values, before anything starts; nothing is checked without metadata (the ground
    station still reads every override back after boot). SITL's own SIM_* parameters are not held to it
    (a vehicle's metadata may leave them out)."""
    path = arducopter_metadata_file(binary, opts)
    if path is None or not params:
        return
    meta = arducopter_metadata(path)
    for name, value in params:
        m = meta.get(name)
        if m is None:
            if name.startswith("SIM_"):
                continue
            raise InputError(f"{where}: parameter {name}: this ArduCopter build has no such parameter "
                             f"(its metadata {path})")
        rng = m["range"]
        if rng is not None and not rng[0] <= value <= rng[1]:
            raise InputError(f"{where}: parameter {name}={value:g} is outside its range {rng[0]:g}..{rng[1]:g} "
                             f"(its metadata {path})")
        if m["values"] and not m["bitmask"] and rng is None and value not in m["values"]:
            raise InputError(f"{where}: parameter {name}={value:g}: not one of "
                             f"{', '.join(f'{v:g}' for v in m['values'])} (its metadata {path})")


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


def arducopter_command(spec: ControllerSpec, instance: int, gcs_port: int, home, workdir: str,
                       speedup: float = 0.0, native_logs: bool = True) -> list[str]:
    """`arducopter` for lockstep against the bridge: JSON model, instance ports, clean EEPROM, UDP to the GCS.

    Writes the run's parameter files into `workdir` (an absolute path without commas: ArduPilot splits
    --defaults at them) and names them there: cpsdiff's frame parameters, no DataFlash log unless
    native logs are kept, the SPEC's params=FILE, the ?NAME=value overrides. --defaults reads them
    left to right, later ones winning; the run's folder keeps what it was given.
    """
    files = [("frame.parm", _text(ARDUCOPTER_PARAMS))]
    if not native_logs:                # no DataFlash log (a user's params=FILE may still ask for one)
        files.append(("nolog.parm", "# cpsdiff: no DataFlash log for this run (native_logs off)\nLOG_BACKEND_TYPE 0\n"))
    user = spec.option("params")
    if user:
        files.append(("params.parm", _text(user)))
    if spec.params:
        files.append(("overrides.parm", "# ?NAME=value overrides of the controller SPEC\n"
                      + "".join(f"{name} {value!r}\n" for name, value in spec.params)))
    defaults = []
    for n, (name, text) in enumerate(files, 1):
        path = os.path.join(workdir, f"defaults-{n}-{name}")
        with open(path, "w") as f:
            f.write(text)
        defaults.append(path)
    pace = speedup if speedup > 0 else float(spec.option("speedup", str(ARDUCOPTER_SPEEDUP)))
    return [spec.target, "--model", "JSON:127.0.0.1", "--instance", str(instance), "--rate", f"{arducopter_rate(spec):g}",
            "--home", f"{home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r},0",
            "--defaults", ",".join(defaults), "--serial0", f"udpclient:127.0.0.1:{gcs_port}",
            "--speedup", repr(pace), "--wipe"]


def _text(path) -> str:
    """A parameter file's text (checked when the SPEC was parsed; read as every input file is, so a file
    swapped for a FIFO since cannot block the launch)."""
    return read_input_bytes(path).decode("utf-8", errors="replace")


def pipelined(spec: ControllerSpec) -> bool:
    """True if the SPEC asks for the bridge's --pipeline mode (`?pipeline=1`)."""
    return spec.option("pipeline", "0") not in ("0", "", "false", "no")


class ArduCopter(Family):
    """ArduCopter: built-in (sitl/arducopter/) and real SITL binaries, through the ardupilot-json link."""

    name = "arducopter"
    dialect = ARDUPILOT
    builtin = "arducopter"
    aliases = ("arducopterlike", "ardupilot")
    kind = "arducopter"
    link = "ardupilot-json"
    options = ("params", "defaults", "speedup", "pipeline", "gate", "settle", "rest", "pdef")
    params_file = ARDUCOPTER_PARAMS
    settle_s = ARDUCOPTER_SETTLE_S
    max_instance = ARDUCOPTER_MAX_INSTANCE
    shared_build = ("CPSDIFF_ARDUCOPTER", "arducopter-master", "bin/arducopter")
    # AP_HAL_SITL's panic(): "PANIC: ..." then (with SITL_PANIC_EXIT, set by launch) exit; without it
    # the process sleeps forever and never asks its physics for a step
    fatal = (Fatal(r"^PANIC: ", Status.DIED),)

    def check_target(self, target: str, opts: dict[str, str], params: Sequence[tuple[str, float]],
                     where: str) -> str:
        """The binary (or the one in a folder); `speedup=` a positive number; the parameters against the
        build's metadata where it has some (?pdef=FILE or an apm.pdef.* beside the binary)."""
        target = arducopter_binary(target, where)
        if opts.get("pdef"):
            if why := input_file_problem(opts["pdef"]):
                raise InputError(f"{where}: pdef={opts['pdef']}: {why}")
            if not opts["pdef"].endswith(PDEF_NAMES[:2] + (".xml.gz", ".xml.xz")):
                raise InputError(f"{where}: pdef={opts['pdef']}: expected an apm.pdef.json or apm.pdef.xml "
                                 "(.gz, .xz) file")
        check_arducopter_params(target, opts, params, where)
        if "speedup" in opts:
            try:
                if float(opts["speedup"]) <= 0:
                    raise ValueError
            except ValueError:
                raise InputError(f"{where}: speedup={opts['speedup']!r} is not a positive number") from None
        return target

    def gated(self, spec: ControllerSpec) -> bool:
        """Whether the clock gate may hold it: not in pipeline mode (a pipelined step runs ahead)."""
        return not pipelined(spec)

    def launch(self, run: Starter) -> None:
        """The ardupilot-json bridge (float32 numbers, the run's rate), then `arducopter` in a clean folder."""
        spec, instance = run.spec, run.instance
        if not 0 <= instance <= ARDUCOPTER_MAX_INSTANCE:
            # SITL keeps -I in a uint8: instance 300 would use the ports of instance 44
            raise InputError(f"{spec.label}: ArduCopter SITL instances are 0..{ARDUCOPTER_MAX_INSTANCE}, "
                             f"got {instance} (use an InstancePool below 256)")
        workdir = run.work_dir("arducopter")
        run.started(run.start(bridge_command("ardupilot-json", instance, run.home, run.wind,
                                             rate_hz=arducopter_rate(spec), seed=run.seed, pipeline=pipelined(spec),
                                             gate=run.gate, json_numbers="float32",
                                             rest=spec.option("rest")),
                              "physics", death_signal="TERM"), "physics bridge", False)
        env = dict(os.environ, SITL_PANIC_EXIT="1")      # a PANIC ends the process instead of hanging it
        run.started(run.start_fresh(arducopter_command(spec, instance, run.gcs_port, run.home, workdir, run.speedup,
                                                       run.native_logs), "arducopter", cwd=workdir, env=env),
                    "arducopter SITL", True)

    def ports(self, instance: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """ardupilot-json physics and SITL's RC input (UDP); its serial ports (TCP)."""
        return (9002 + 10 * instance, 5501 + 10 * instance), \
               (5760 + 10 * instance, 5762 + 10 * instance, 5763 + 10 * instance)

