"""`cpsdiff physics`: the JSBSim IRIS+ served to one autopilot process over one physics link.

    cpsdiff physics --link ardupilot-json --instance 0 --home 40.4222,-86.9322,180
    cpsdiff physics --link px4-hil --instance 1 --wind 270,5

One process serves one Vehicle to one autopilot: real ArduCopter (``--model JSON``), real PX4
(simulator_mavlink), or a built-in autopilot started with ``--physics ardupilot-json|px4-hil``.
The links are in :mod:`aircraft.links`; what they share (:class:`PhysicsCore`: the vehicle, restarts,
the wind and gust clock, counters, the silence report) is in :mod:`aircraft.physics`, below both;
this module is the command line that picks a link and serves it.

Simulation time advances only when the autopilot answers (lockstep), so nothing here waits for a
wall clock, except PX4's start-up phase (see aircraft/links/px4_hil.py).

Gust clock: a gust's `start` counts from the first physics step in which any motor runs (the
vehicle's flight start), not from physics time 0. A real autopilot in lockstep advances simulation
time from its boot on, through the ground station's upload and arming, so "time 0" would fall
long before take-off; the motors starting is the one instant every autopilot shares. Until that
instant the vehicle is held at rest without stepping JSBSim (``--rest hold``, the default; see
aircraft/physics.py PhysicsCore.step): a boot costs a reply per frame, not a physics step.

The process ends on SIGTERM / SIGINT (exit 0), when its parent process is gone, or (only if
``--silent-exit S`` is given) when the autopilot has been silent for S wall seconds (exit 3).
Whenever the autopilot falls silent for ``--silent-report`` seconds (default 5) in a run it
prints one line saying so on stderr; that is not an error (a built-in autopilot freezes its
physics while idle on the ground), the harness' stuck detector judges a run.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys

from aircraft.cli_args import add_environment_arguments, environment_from_args, instance_problem
from aircraft.physics import RESTS, BridgeOptions, PhysicsCore, Stopper, remove_when_stale

__all__ = ["PhysicsCore", "BridgeOptions", "Stopper", "remove_when_stale", "add_arguments", "options_from_args", "serve", "run",
           "main"]


# ---------------------------------------------------------------------- command line
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `cpsdiff physics`."""
    p.add_argument("--link", required=True, choices=["ardupilot-json", "px4-hil"],
                   help="ArduPilot SITL's JSON backend (UDP 9002 + 10 x instance) or PX4's simulator "
                        "MAVLink link (TCP 4560 + instance)")
    p.add_argument("--instance", type=int, default=0, help="instance number; the link's port follows it")
    add_environment_arguments(p, "after the motors start")
    p.add_argument("--rate", type=float, default=None,
                   help="physics rate (Hz). Default: ardupilot-json takes the frame_rate of the servo packet "
                        "that starts a run (SIM_RATE_HZ); px4-hil 250")
    p.add_argument("--port", type=int, default=None, help="override the link's port")
    p.add_argument("--seed", type=int, default=0, help="seed of px4-hil's sensor noise (HIL_SENSOR, HIL_GPS)")
    p.add_argument("--no-time-sync", action="store_true",
                   help="ardupilot-json: send no_time_sync 1 (SITL stops pacing to the wall clock, and also "
                        "defaults AHRS_EKF_TYPE to 10, the simulator's own attitude; see docs/real-autopilots.md)")
    p.add_argument("--json-numbers", choices=["exact", "float32"], default="exact",
                   help="ardupilot-json: how the reply writes its numbers: exact (17 significant digits, every "
                        "double reads back exactly; for the built-ins) or float32 (9 digits where ArduPilot SITL "
                        "parses a float, 17 where it parses a double: the values it reads are the same, the text "
                        "is cheaper to write; see aircraft/links/ardupilot_json.py)")
    p.add_argument("--silent-report", type=float, default=5.0, metavar="S",
                   help="say on stderr when the autopilot has been silent this long (0: never)")
    p.add_argument("--silent-exit", type=float, default=0.0, metavar="S",
                   help="end (exit code 3) when the autopilot has been silent this long (default 0: never)")
    p.add_argument("--pipeline", action="store_true",
                   help="ardupilot-json: step the physics while the autopilot computes (answers carry the "
                        "previous frame's PWM: one physics step of actuator latency); off: strict lockstep")
    p.add_argument("--rest", choices=list(RESTS), default="hold",
                   help="until the motors first run after a (re)start: hold the vehicle at rest (the clock "
                        "advances, JSBSim is not stepped: it would move the resting vehicle by less than 1e-7 m "
                        "a minute; default) or step JSBSim every frame as in flight")
    p.add_argument("--prestart-speedup", type=float, default=1.0, metavar="X",
                   help="px4-hil: pace of the start-up phase before PX4's first HIL_ACTUATOR_CONTROLS")
    p.add_argument("--stale", metavar="PATH", action="append", default=[],
                   help="a UNIX socket the autopilot leaves behind when killed (PX4's /tmp/px4-sock-N): "
                        "removed at exit once nobody serves it (repeatable)")
    p.add_argument("--gate", metavar="HOST:PORT", default=None,
                   help="hold simulation time at limits set by the ground station whose gate socket this is "
                        "(starts held at time 0; see aircraft/gate.py)")


def options_from_args(a: argparse.Namespace) -> BridgeOptions:
    home, wind = environment_from_args(a)
    if why := instance_problem(a.instance):
        raise ValueError(f"--instance: {why}")
    if a.rate is not None and not 10.0 <= a.rate <= 5000.0:
        raise ValueError(f"--rate {a.rate:g} out of range 10..5000 Hz")
    gate = None
    if a.gate:
        from aircraft.gate import parse_address
        gate = parse_address(a.gate)
        if a.pipeline:
            raise ValueError("--gate and --pipeline do not go together (a pipelined step runs ahead)")
    return BridgeOptions(gate=gate, stale=tuple(a.stale), link=a.link, instance=a.instance, home=home, wind=wind, rate_hz=a.rate,
                         port=a.port, seed=a.seed, no_time_sync=a.no_time_sync, json_numbers=a.json_numbers,
                         silent_report_s=a.silent_report, silent_exit_s=a.silent_exit,
                         prestart_speedup=a.prestart_speedup, pipeline=a.pipeline, rest=a.rest)


def serve(opts: BridgeOptions, stopper: Stopper | None = None, ready=None) -> int:
    """Build the link's server and serve until stopped; returns the exit code."""
    stopper = stopper or Stopper()
    if opts.link == "ardupilot-json":
        from aircraft.links.ardupilot_json import JsonServer as Server
    elif opts.link == "px4-hil":
        from aircraft.links.px4_hil import HilServer as Server
    else:
        raise ValueError(f"unknown physics link {opts.link!r} (known: ardupilot-json, px4-hil)")
    server = Server(opts)
    try:
        host, port = server.address
        print(f"cpsdiff-physics: link={opts.link} instance={opts.instance} listen={host}:{port} "
              f"{server.describe()} home={opts.home.lat_deg:.7f},{opts.home.lon_deg:.7f},{opts.home.alt_m:g} "
              f"pid={os.getpid()}", flush=True)
        if ready is not None:
            ready(server)
        server.serve(stopper)
    finally:
        server.close()
        for path in opts.stale:
            remove_when_stale(path)
        print(f"cpsdiff-physics: exit {server.core.summary()}", file=sys.stderr, flush=True)
    return stopper.code


def run(a: argparse.Namespace) -> int:
    """`cpsdiff physics` entry: parse, serve until SIGTERM / SIGINT."""
    try:
        opts = options_from_args(a)
    except ValueError as exc:
        print(f"cpsdiff physics: error: {exc}", file=sys.stderr)
        return 2
    stopper = Stopper()

    def _stop(signum, frame):
        stopper.stop = True
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        return serve(opts, stopper)
    except OSError as exc:
        print(f"cpsdiff physics: error: {exc}", file=sys.stderr)
        return 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cpsdiff physics",
                                     description="Serve the JSBSim IRIS+ over one physics link.")
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
