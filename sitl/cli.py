"""`cpsdiff sitl` / `python -m sitl`: start one built-in autopilot as its own SITL process.

cpsdiff's own command line (no upstream counterpart).
"""
from __future__ import annotations

import argparse
import sys

from aircraft.cli_args import add_environment_arguments, environment_from_args, port_problem


def parse_endpoint(text: str) -> tuple[str, int]:
    """udp:HOST:PORT -> (host, port), the port a port number (1..65535)."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] != "udp":
        raise argparse.ArgumentTypeError(f"--gcs: expected udp:HOST:PORT, got {text!r}")
    try:
        port = int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"--gcs: bad port in {text!r}") from None
    if why := port_problem(port):
        raise argparse.ArgumentTypeError(f"--gcs: {text!r}: port {why}")
    return parts[1], port


def parse_param(text: str) -> tuple[str, float]:
    """NAME=VALUE -> (name, value)."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--param: expected NAME=VALUE, got {text!r}")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {name}: {value!r} is not a number") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of a built-in SITL process."""
    p.add_argument("--autopilot", required=True, choices=["arducopter", "px4"],
                   help="which built-in: ArduCopter-like or PX4-like")
    p.add_argument("--instance", type=int, default=0, help="instance number; ports are base + 10 x instance")
    p.add_argument("--gcs", type=parse_endpoint, default=None, metavar="udp:HOST:PORT",
                   help="where to send MAVLink (default udp:127.0.0.1:14550 + 10 x instance)")
    p.add_argument("--speedup", type=float, default=0.0,
                   help="pace simulation at X times real time (default 0: as fast as possible while flying "
                        "with --idle-clock frozen; real time, 1, with --idle-clock run)")
    p.add_argument("--idle-clock", choices=["run", "frozen"], default="run",
                   help="run (default, for a person at a ground station): the simulation clock and the "
                        "autopilot's timers (auto-disarm) run at rest too, at --speedup; frozen (what the "
                        "harness asks for): at rest on the ground physics and clock stop, so a flight does "
                        "not depend on how long the ground station took")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    add_environment_arguments(p, "from the start of the flight")
    p.add_argument("--param", type=parse_param, action="append", default=[], metavar="NAME=VALUE",
                   help="set an autopilot parameter at start (repeatable)")
    p.add_argument("--rate", type=float, default=400.0, help="physics and control rate (Hz)")
    p.add_argument("--physics", default="inprocess", choices=["inprocess", "ardupilot-json", "px4-hil"],
                   help="physics in this process (default), or through a `cpsdiff physics` bridge on that link")


def options_from_args(a: argparse.Namespace):
    """SitlOptions from parsed arguments."""
    from sitl.process import SitlOptions

    home, wind = environment_from_args(a)
    return SitlOptions(autopilot=a.autopilot, instance=a.instance, gcs=a.gcs, speedup=a.speedup, seed=a.seed,
                       home=home, wind=wind, params=dict(a.param), rate_hz=a.rate,
                       physics=a.physics, idle_clock=a.idle_clock)


def run(a: argparse.Namespace) -> int:
    """Start the process and serve until SIGINT/SIGTERM."""
    from sitl.parameters import table
    from sitl.process import SitlProcess

    for name, value in a.param:          # a name it does not have, a value no float32 holds: before anything starts
        if why := table(a.autopilot).held_problem(name, value):
            print(f"cpsdiff sitl: error: --param: {why}", file=sys.stderr)
            return 2
    try:
        proc = SitlProcess(options_from_args(a))
    except (ValueError, OSError) as exc:
        print(f"cpsdiff sitl: error: {exc}", file=sys.stderr)
        return 2
    return proc.run()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl", description="Run one built-in autopilot SITL process.")
    add_arguments(parser)
    return run(parser.parse_args(argv))
