"""ArduCopter: the built-in `builtin:arducopter` and real SITL binaries (`arducopter:PATH`, ardupilot-json link).

Facts from ../shared/PROTOCOLS.md and the real builds: a mission is flown from GUIDED -> arm ->
MISSION_START(0, 0); home is mission item 0; altitudes are stored as whole centimetres and hold
times as whole seconds; SITL keeps --instance in a uint8.
"""
from __future__ import annotations

import os
from typing import Sequence

from harness.errors import InputError, read_input_bytes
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
    """ArduCopter: built-in (sitl/arducopter.py) and real SITL binaries, through the ardupilot-json link."""

    name = "arducopter"
    dialect = ARDUPILOT
    builtin = "arducopter"
    aliases = ("arducopterlike", "ardupilot")
    kind = "arducopter"
    link = "ardupilot-json"
    options = ("params", "defaults", "speedup", "pipeline", "gate", "settle", "rest")
    params_file = ARDUCOPTER_PARAMS
    settle_s = ARDUCOPTER_SETTLE_S
    max_instance = ARDUCOPTER_MAX_INSTANCE
    shared_build = ("CPSDIFF_ARDUCOPTER", "arducopter-master", "bin/arducopter")
    # AP_HAL_SITL's panic(): "PANIC: ..." then (with SITL_PANIC_EXIT, set by launch) exit; without it
    # the process sleeps forever and never asks its physics for a step
    fatal = (Fatal(r"^PANIC: ", Status.DIED),)

    def check_target(self, target: str, opts: dict[str, str], params: Sequence[tuple[str, float]],
                     where: str) -> str:
        """The binary (or the one in a folder); `speedup=` must be a positive number."""
        target = arducopter_binary(target, where)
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

