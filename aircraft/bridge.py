"""`cpsdiff physics`: the JSBSim IRIS+ served to one autopilot process over one physics link.

    cpsdiff physics --link ardupilot-json --instance 0 --home 40.4222,-86.9322,180
    cpsdiff physics --link px4-hil --instance 1 --wind 270,5

One process serves one Vehicle to one autopilot: real ArduCopter (``--model JSON``), real PX4
(simulator_mavlink), or a built-in autopilot started with ``--physics ardupilot-json|px4-hil``.
The links are in :mod:`aircraft.links`; this module holds what both share (:class:`PhysicsCore`:
the vehicle, restarts, the wind and gust clock, counters, the silence report) and the command line.

Simulation time advances only when the autopilot answers (lockstep), so nothing here waits for a
wall clock, except PX4's start-up phase (see aircraft/links/px4_hil.py).

Gust clock: a gust's `start` counts from the first physics step in which any motor runs (the
vehicle's flight start), not from physics time 0. A real autopilot in lockstep advances simulation
time from its boot on, through the ground station's upload and arming, so "time 0" would fall
long before take-off; the motors starting is the one instant every autopilot shares.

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
import time
from dataclasses import dataclass

from aircraft.cli_args import add_environment_arguments, environment_from_args
from aircraft.geo import Home
from aircraft.wind import Gust, Wind

__all__ = ["PhysicsCore", "BridgeOptions", "add_arguments", "options_from_args", "run", "main"]


@dataclass
class BridgeOptions:
    """Everything one bridge process needs."""

    link: str = "ardupilot-json"
    instance: int = 0
    home: Home = Home(40.4222, -86.9322, 180.0)
    wind: Wind | None = None
    rate_hz: float | None = None         # None: ardupilot-json follows the servo packets' frame_rate; px4-hil 250
    host: str = "127.0.0.1"
    port: int | None = None              # None: the link's port for the instance
    seed: int = 0                        # sensor noise of px4-hil's HIL_SENSOR / HIL_GPS
    no_time_sync: bool = False           # ardupilot-json: send no_time_sync 1 (see the link's docs)
    json_numbers: str = "exact"          # ardupilot-json: "exact" (17 digits) or "float32" (what ArduPilot reads)
    silent_report_s: float = 5.0
    silent_exit_s: float = 0.0           # 0: never end because the autopilot is silent
    prestart_speedup: float = 1.0        # px4-hil: pace of the free-running start-up phase (x real time)
    pipeline: bool = False               # ardupilot-json: answer with the previous frame's step (1 step latency)
    gate: tuple[str, int] | None = None  # the ground station's clock-gate socket (aircraft/gate.py); None: no gate
    stale: tuple[str, ...] = ()          # UNIX sockets the autopilot leaves when killed: removed at exit once dead


class PhysicsCore:
    """The served vehicle plus what every link shares: restart, gust clock, counters, silence report."""

    def __init__(self, home: Home, wind: Wind | None = None, rate_hz: float = 400.0, model: str = "iris_plus",
                 log=None):
        from aircraft.vehicle import Vehicle

        self.home = home
        self.wind = wind
        self.model = model
        self.log = log or (lambda text: print(f"cpsdiff-physics: {text}", file=sys.stderr, flush=True))
        self._Vehicle = Vehicle
        self.vehicle = Vehicle(home, rate_hz=rate_hz, wind=self._steady(), model=model)
        self.fresh = True                # no step since the vehicle was built or reset
        self.gust_started = False
        self.steps = 0                   # physics steps in total (all runs)
        self.restarts = 0
        self.duplicates = 0
        self.bad_packets = 0
        self.last_rx_wall = time.monotonic()
        self._silent_reported = False

    # ------------------------------------------------------------------ vehicle
    def _steady(self) -> Wind | None:
        w = self.wind
        if w is None:
            return None
        return Wind(w.direction_deg, w.speed_mps, None)

    @property
    def rate_hz(self) -> float:
        return self.vehicle.rate_hz

    @property
    def dt(self) -> float:
        return self.vehicle.dt

    @property
    def state(self):
        return self.vehicle.state

    def restart(self, rate_hz: float | None = None) -> None:
        """Physics back to rest at home, time 0 (rebuilt at `rate_hz` if that differs)."""
        rate = float(rate_hz) if rate_hz else self.vehicle.rate_hz
        if rate != self.vehicle.rate_hz:
            self.vehicle = self._Vehicle(self.home, rate_hz=rate, wind=self._steady(), model=self.model)
        elif not self.fresh:
            self.vehicle.set_wind(self._steady())
            self.vehicle.reset()
        self.fresh = True
        self.gust_started = False
        self.restarts += 1

    def step(self, motors):
        """One physics step of dt with canonical motor commands 0..1; starts the gust clock with the motors."""
        v = self.vehicle
        if not self.gust_started and (motors[0] > 0.0 or motors[1] > 0.0 or motors[2] > 0.0 or motors[3] > 0.0):
            self.gust_started = True
            w = self.wind
            if w is not None and w.gust is not None:
                g = w.gust
                v.set_wind(Wind(w.direction_deg, w.speed_mps,
                                Gust(g.direction_deg, g.speed_mps, g.duration_s, g.start_s + v.time_s)))
        self.fresh = False
        self.steps += 1
        return v.step(motors)

    @property
    def battery_current_a(self) -> float:
        return self.vehicle.battery_current_a

    @property
    def battery_voltage_v(self) -> float:
        return self.vehicle.battery_voltage_v

    # ------------------------------------------------------------------ silence
    def heard(self) -> None:
        """The autopilot sent something."""
        self.last_rx_wall = time.monotonic()
        if self._silent_reported:
            self._silent_reported = False
            self.log(f"autopilot talking again at sim time {self.vehicle.time_s:.3f} s")

    def silent_for(self) -> float:
        return time.monotonic() - self.last_rx_wall

    def check_silence(self, report_s: float, exit_s: float) -> bool:
        """Report a silence once per episode; True if the process should end (exit_s > 0 exceeded)."""
        quiet = self.silent_for()
        if report_s > 0 and quiet >= report_s and not self._silent_reported:
            self._silent_reported = True
            self.log(f"autopilot silent for {quiet:.1f} s at sim time {self.vehicle.time_s:.3f} s "
                     f"(steps {self.steps})")
        return exit_s > 0 and quiet >= exit_s

    def summary(self) -> str:
        return (f"steps={self.steps} sim_time={self.vehicle.time_s:.3f}s restarts={self.restarts} "
                f"duplicates={self.duplicates} bad_packets={self.bad_packets}")


class Stopper:
    """Why serving should end: a signal, the parent gone, or the silence limit."""

    def __init__(self) -> None:
        self.stop = False
        self.code = 0
        self._parent = os.getppid()
        self._next_check = 0.0

    def orphaned(self) -> bool:
        return self._parent > 1 and os.getppid() != self._parent

    def __call__(self) -> bool:
        """Called once per frame: the parent check (a syscall) runs at most twice a second."""
        if not self.stop:
            now = time.monotonic()
            if now >= self._next_check:
                self._next_check = now + 0.5
                if self.orphaned():
                    self.stop = True
        return self.stop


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
    if not 0 <= a.instance <= 500:
        raise ValueError(f"--instance {a.instance} out of range 0..500")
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
                         prestart_speedup=a.prestart_speedup, pipeline=a.pipeline)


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


def remove_when_stale(path: str, wait_s: float = 2.0) -> bool:
    """Unlink a UNIX socket once nobody accepts on it (waits up to wait_s for its server to die)."""
    import socket
    deadline = time.monotonic() + wait_s
    while os.path.lexists(path):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.settimeout(0.2)
        try:
            s.connect(path)
            alive = True
        except (ConnectionRefusedError, FileNotFoundError):
            alive = False
        except OSError:
            alive = True
        finally:
            s.close()
        if not alive:
            try:
                os.unlink(path)
                return True
            except OSError:
                return False
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return False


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
