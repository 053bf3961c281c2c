"""PX4: the built-in `builtin:px4` and real SITL builds (`px4:PATH`, px4-hil link, PX4's own event metadata).

Facts from ../shared/PROTOCOLS.md and the real builds: DO_SET_MODE takes main and sub mode as
separate params, MISSION_START switches to AUTO.MISSION and arms, mission items are numbered from
0 and kept as float32, SYS_STATUS sets its pre-arm health bit without the present bit, and an
integer parameter's bits travel in PARAM_VALUE's float. Refusals come as EVENT messages.
"""
from __future__ import annotations

import os
import re
import shutil
from typing import Sequence

from harness.errors import InputError, read_input_bytes
from harness.families.base import PARAMS_DIR, ControllerSpec, Family, Starter, bridge_command, is_elf_executable
from harness.families.runfiles import fresh_dir, remove_stale_socket
from harness.families.dialect import MAV_AUTOPILOT_PX4, Dialect
from harness.families.startup import Fatal
from harness.model import Status

PX4_PARAMS = PARAMS_DIR / "px4-iris.params"
# Through the clock gate the flight starts at a fixed time on PX4's clock: seen with the shared
# builds, PX4 main's pre-arm checks pass about 5 s after boot. `?settle=S` overrides it.
PX4_SETTLE_S = 10.0
PX4_AUTOSTART = 10016            # 10016_none_iris: quad-X Iris for an external simulator
PX4_RATE_HZ = 250.0
PX4_MAVLINK = ("lean", "gcs", "stock")   # ?mavlink=: what of PX4's px4-rc.mavlink runs (prepare_px4)

PX4 = Dialect(
    name="px4", autopilot=MAV_AUTOPILOT_PX4, home_is_item0=False, arm_mode=None,
    mission_modes=("AUTO.MISSION",),
    modes={"MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "ACRO": (5, 0), "OFFBOARD": (6, 0),
           "STABILIZED": (7, 0), "AUTO.READY": (4, 1), "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3),
           "AUTO.MISSION": (4, 4), "AUTO.RTL": (4, 5), "AUTO.LAND": (4, 6)},
    storage="float32", prearm_health_only=True, param_bytewise=True, mode_layout="px4",
)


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
    if not is_elf_executable(binary):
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


def px4_socket(instance: int) -> str:
    """The UNIX socket a PX4 SITL instance serves its px4-<module> commands on."""
    return f"/tmp/px4-sock-{instance}"


def _px4_params(spec: ControllerSpec, native_logs: bool = True) -> list[tuple[str, str]]:
    """(NAME, VALUE) in order: cpsdiff's PX4 parameters, the SPEC's params=FILE, then ?NAME=value.

    Without native logs SDLOG_BACKEND 0 comes right after cpsdiff's own (rc.logging then starts no
    logger; a user's params=FILE may still ask for one).
    """
    params = _px4_file_params(str(PX4_PARAMS))
    if not native_logs:
        params.append(("SDLOG_BACKEND", "0"))
    if spec.option("params"):
        params += _px4_file_params(spec.option("params"))
    for name, value in spec.params:
        params.append((name, str(int(value) if float(value).is_integer() else value)))
    return params


def _param_set_lines(params: list[tuple[str, str]]) -> list[str]:
    """`param set NAME VALUE` lines, as px4-rc.params takes them."""
    return [f"param set {name} {value}" for name, value in params]


def _px4_param_lines(spec: ControllerSpec, native_logs: bool = True) -> list[str]:
    """`param set NAME VALUE` lines of _px4_params, for px4-rc.params."""
    return _param_set_lines(_px4_params(spec, native_logs))


def _px4_file_params(path: str) -> list[tuple[str, str]]:
    """(NAME, VALUE) of a parameter file: NAME VALUE per line, or a QGroundControl .params file."""
    params: list[tuple[str, str]] = []
    # read as every input file is (harness/errors.py read_input_bytes: a FIFO cannot block the launch)
    for raw in read_input_bytes(path).decode("utf-8", errors="replace").splitlines():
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
        params.append((name, value))
    return params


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

    The run's parameters go two ways, since PX4 changed how rcS takes them: appended to the etc/
    copy's init.d-posix/px4-rc.params (which rcS sources after the airframe up to early 2026) and as
    PX4_PARAM_<NAME>=<value> in the environment (which PX4 main's rcS sets there instead; it no
    longer sources px4-rc.params). Its px4-rc.mavlink is rewritten by px4_mavlink_script: the GCS link pointed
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
    params = _px4_params(spec, native_logs)
    with open(rc_params, "a") as f:
        f.write("\n# cpsdiff: frame parameters, params=FILE, ?NAME=value overrides\n")
        for line in _param_set_lines(params):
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
    rootfs = fresh_dir(os.path.join(workdir, "rootfs"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("PX4_PARAM_")}
    for name, value in params:               # in order: a later one wins
        env["PX4_PARAM_" + name] = value
    env["PX4_SYS_AUTOSTART"] = str(PX4_AUTOSTART)
    env["PX4_SIM_MODEL"] = "none_iris"
    env.pop("PX4_SIMULATOR", None)
    env.pop("PX4_GZ_MODEL", None)
    return [binary, "-d", "-i", str(instance), "-w", rootfs, etc], env



class Px4(Family):
    """PX4: built-in (sitl/px4/) and real SITL builds, through the px4-hil link."""

    name = "px4"
    dialect = PX4
    builtin = "px4"
    aliases = ("px4like",)
    kind = "px4"
    link = "px4-hil"
    options = ("params", "defaults", "rate", "gate", "settle", "mavlink", "rest")
    params_file = PX4_PARAMS
    settle_s = PX4_SETTLE_S
    shared_build = ("CPSDIFF_PX4", "px4-main", "bin/px4")
    # its start-up script (rcS) failing on what the harness prepared (the etc/ copy, the airframe, the
    # rootfs), or another PX4 on this instance; the script's own exit line comes after the cause
    fatal = (Fatal(r"^Error: no autostart file found", Status.ERROR),
             Fatal(r"^ERROR \[init\] Unknown model", Status.ERROR),
             Fatal(r"PX4 server already running for instance", Status.ERROR, retry=True),
             Fatal(r"^ERROR \[px4\] Startup script returned", Status.DIED))

    def check_target(self, target: str, opts: dict[str, str], params: Sequence[tuple[str, float]],
                     where: str) -> str:
        """A usable build, parameters it has (its metadata), `mavlink=` and `rate=` in range."""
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
        return target

    def launch(self, run: Starter) -> None:
        """The px4-hil bridge (which removes PX4's socket at exit), then `px4` on a fresh rootfs and etc/."""
        spec, instance = run.spec, run.instance
        workdir = run.work_dir("px4")
        rate = float(spec.option("rate", str(PX4_RATE_HZ)))
        sock = px4_socket(instance)
        remove_stale_socket(sock)              # a SIGKILLed PX4 of an earlier run leaves it behind
        run.launched.stale.append(sock)
        run.started(run.start(bridge_command("px4-hil", instance, run.home, run.wind, rate_hz=rate, seed=run.seed,
                                             gate=run.gate, rest=spec.option("rest"))
                              + ["--stale", sock], "physics", death_signal="TERM"),
                    "physics bridge", False)
        cmd, env = prepare_px4(spec, instance, run.gcs_port, workdir, run.native_logs)
        run.launched.events = self.events(spec)
        run.started(run.start_fresh(cmd, "px4", cwd=os.path.join(workdir, "rootfs"), env=env), "px4 SITL", True)

    def events(self, spec: ControllerSpec) -> object:
        """The build's event metadata (its refusals are EVENT messages, not STATUSTEXT)."""
        from harness.families.px4_events import EventCatalog
        return EventCatalog.for_px4_build(px4_build(spec.target)[0])

    def ports(self, instance: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """PX4's GCS and API links (UDP); px4-hil physics (TCP)."""
        return (18570 + instance, 14580 + instance), (4560 + instance,)

    def stale_sockets(self, instance: int) -> tuple[str, ...]:
        """PX4's command socket: a live one means a PX4 runs as this instance."""
        return (px4_socket(instance),)
