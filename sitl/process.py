"""The SITL process of a built-in autopilot: physics, sensors, estimator, flight stack and MAVLink in lockstep.

cpsdiff's own (its lockstep is the shape of ArduPilot's and PX4's SITL lockstep, with the clock
regimes below, which neither has).

Two clock regimes keep runs deterministic and cheap:
* flying (the stack is active, or the vehicle is airborne): every loop steps physics by dt and
  advances simulation time; nothing waits for the wall clock unless --speedup paces it;
* idle (on the ground, disarmed or armed waiting for a command): physics is frozen (the vehicle is
  at rest, so freezing is exact) and the process sleeps on its socket, streaming telemetry on
  the wall clock with the frozen timestamp. So however long a ground station takes to upload
  and arm, the flight that follows is the same, bit for bit, for the same inputs and seed.

That frozen idle clock (`--idle-clock frozen`) is for harness-driven runs, and the harness asks for
it. A person at a ground station gets `--idle-clock run` (the command-line default): the clock, and
with it every timer of the flight stack (ArduCopter's DISARM_DELAY, PX4's COM_DISARM_PRFLT), runs at
rest too, paced at --speedup (1, real time, unless another factor is given), as a real SITL does.
"""
from __future__ import annotations

import errno
import os
import signal
import sys
import time
from dataclasses import dataclass, field

from aircraft.geo import Home
from aircraft.wind import Wind
from sitl.core import param_spelling
from sitl.mavlink.family import FAMILIES, Family
from sitl.mavlink.server import MavlinkServer
from sitl.mavlink.telemetry import Telemetry
from sitl.parameters import table
from sitl.ports import builtin_ports

POLL_EVERY_STEPS = 4            # read the socket every 10 ms of simulation time at 400 Hz
PACE_EVERY_STEPS = 8
FLUSH_EVERY_STEPS = 40          # send the batched telemetry every 100 ms of simulation time at 400 Hz
AVIONICS_CURRENT_A = 0.5


@dataclass
class SitlOptions:
    """Everything one built-in SITL process needs to start."""

    autopilot: str = "arducopter"
    instance: int = 0
    gcs: tuple[str, int] | None = None
    bind_host: str = "127.0.0.1"
    speedup: float = 0.0                 # 0 = as fast as the CPU allows
    seed: int = 0
    home: Home = field(default_factory=lambda: Home(40.4222, -86.9322, 180.0))
    wind: Wind | None = None
    params: dict[str, float] = field(default_factory=dict)
    rate_hz: float = 400.0
    capacity_mah: float = 5100.0
    physics: str = "inprocess"           # or "ardupilot-json" / "px4-hil": fly through a bridge process
    idle_clock: str = "frozen"           # "frozen": physics stops at rest (harness runs); "run": it never stops

    def pace(self) -> float:
        """The real-time factor the loop keeps: --speedup, at least real time when the idle clock runs."""
        if self.idle_clock == "run" and self.speedup <= 0:
            return 1.0
        return self.speedup


PHYSICS_LINKS = ("inprocess", "ardupilot-json", "px4-hil")
IDLE_CLOCKS = ("frozen", "run")


class PortInUse(OSError):
    """The instance's MAVLink port is taken: says which port, which instance, and how to pick another."""

    def __init__(self, message: str):
        super().__init__(errno.EADDRINUSE, message)

    def __str__(self) -> str:
        return self.strerror


def make_physics(opts: SitlOptions):
    """The vehicle physics: the JSBSim model in this process, or a client of a bridge process.

    Either way the object offers `step(motors) -> VehicleState`, `state`, `dt` and `close()`.
    """
    if opts.physics == "inprocess":
        from aircraft.vehicle import Vehicle
        return Vehicle(opts.home, rate_hz=opts.rate_hz, wind=opts.wind)
    if opts.physics not in PHYSICS_LINKS:
        raise ValueError(f"unknown physics link {opts.physics!r} (known: {', '.join(PHYSICS_LINKS)})")
    from sitl.physics_client import connect_physics
    return connect_physics(opts.physics, opts.instance, opts.home, opts.rate_hz)


def make_stack(family: Family, home: Home, seed: int):
    """The flight stack of a built-in family."""
    if family.name == "arducopter":
        from sitl.arducopter.stack import ArduCopterStack
        return ArduCopterStack()
    from sitl.px4.stack import Px4Stack
    return Px4Stack()


class SitlProcess:
    """One built-in autopilot with in-process physics, served over MAVLink/UDP."""

    def __init__(self, opts: SitlOptions):
        from aircraft.sensors import Sensors
        from sitl.estimator import Estimator

        if opts.autopilot not in FAMILIES:
            raise ValueError(f"unknown built-in autopilot {opts.autopilot!r} (known: {', '.join(FAMILIES)})")
        if opts.idle_clock not in IDLE_CLOCKS:
            raise ValueError(f"unknown idle clock {opts.idle_clock!r} (known: {', '.join(IDLE_CLOCKS)})")
        for name, value in opts.params.items():         # before anything is built: one line, exit 2
            if why := table(opts.autopilot).held_problem(name, value):
                raise ValueError(why)
        self.opts = opts
        self.family = FAMILIES[opts.autopilot]
        self.vehicle = make_physics(opts)
        self.sensors = Sensors(opts.seed)
        self.estimator = Estimator(opts.home, self.sensors)
        self.stack = make_stack(self.family, opts.home, opts.seed)
        for name, value in opts.params.items():
            spelt = param_spelling(self.stack, name)
            assert spelt is not None              # the table above has every name the stack has
            self.stack.set_param(spelt[0], value * spelt[1])
        ports = builtin_ports(opts.instance)
        gcs = opts.gcs or ("127.0.0.1", ports.gcs)
        self.tm = Telemetry(capacity_mah=opts.capacity_mah)
        self.server = self._serve(opts, ports.mavlink, gcs)
        self.dt_us = int(round(1e6 / opts.rate_hz))
        self.dt = self.dt_us / 1e6
        self.motors: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.stop = False
        self.steps = 0
        self._parent = os.getppid()

    def _serve(self, opts: SitlOptions, port: int, gcs: tuple[str, int]) -> MavlinkServer:
        """The MAVLink endpoint on the instance's port; a taken port is a PortInUse naming port and instance."""
        try:
            return MavlinkServer(self.family, self.stack, opts.home, self.tm, bind=(opts.bind_host, port), gcs=gcs)
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                raise
            close = getattr(self.vehicle, "close", None)
            if close:
                close()
            raise PortInUse(f"udp {opts.bind_host}:{port}, the MAVLink port of instance {opts.instance}, "
                            f"is already in use (another SITL on instance {opts.instance}?); "
                            f"--instance N picks another (ports are base + 10 x N)") from None

    def _orphaned(self) -> bool:
        """True once the process that started us is gone: a SITL never outlives its harness."""
        return self._parent > 1 and os.getppid() != self._parent

    def banner(self) -> str:
        host, port = self.server.address
        gcs = self.server.peers[0] if self.server.peers else None
        return (f"cpsdiff-sitl: autopilot={self.family.name} instance={self.opts.instance} "
                f"mavlink=udp:{host}:{port} gcs=udp:{gcs[0]}:{gcs[1]} physics={self.opts.physics} "
                f"rate={self.opts.rate_hz:g}Hz seed={self.opts.seed} idle_clock={self.opts.idle_clock} "
                f"speedup={self.opts.pace():g} pid={os.getpid()}")

    def _flying(self) -> bool:
        """True while physics must step: in flight, or always when the idle clock runs."""
        return self.opts.idle_clock == "run" or self.stack.active or not self.vehicle.state.on_ground

    def _step(self) -> None:
        """One lockstep frame: physics, sensors and estimate, control, telemetry."""
        vehicle, estimator = self.vehicle, self.estimator
        state = vehicle.step(self.motors)
        est = estimator.update(state)
        dt = self.dt
        self.motors = m = self.stack.update(est, dt)
        tm = self.tm
        tm.time_us += self.dt_us
        tm.est = est
        tm.motors = m                     # pwm and battery_v are derived from these when streamed
        # current the pack supplies to the ESCs: the physics' own figure, else each motor's current
        # times its duty (ESC input side)
        battery = getattr(vehicle, "battery_current_a", None)
        if battery is None:
            battery = sum(c * max(0.0, min(1.0, x)) for c, x in zip(state.motor_current_a, m))
        current = AVIONICS_CURRENT_A + battery
        tm.battery_a = current
        tm.consumed_mah += current * dt / 3.6
        gps = estimator.last_gps
        if gps is not None:
            tm.gps = gps
        self.steps += 1

    def _fly(self) -> None:
        """Free-running lockstep until the vehicle is idle again (or we are told to stop)."""
        server = self.server
        server.realign(self.tm.time_us)
        speedup = self.opts.pace()
        wall0, sim0 = time.monotonic(), self.tm.time_us
        n = 0
        step, tick, tm = self._step, server.tick, self.tm
        while not self.stop:
            step()
            tick(tm.time_us)
            n += 1
            if n % FLUSH_EVERY_STEPS == 0:
                server.flush()
            if n % POLL_EVERY_STEPS == 0:
                server.poll()
                if not self._flying():
                    break
                if n % 4096 == 0 and self._orphaned():
                    self.stop = True
            if speedup > 0 and n % PACE_EVERY_STEPS == 0:
                ahead = (self.tm.time_us - sim0) / 1e6 / speedup - (time.monotonic() - wall0)
                if ahead > 0:
                    server.flush()
                    server.wait(ahead)
        server.tick(self.tm.time_us)
        server.flush()

    def _idle(self) -> None:
        """Physics frozen; sleep on the socket and stream on the wall clock until something starts a flight."""
        server = self.server
        wall0 = time.monotonic()
        base = server.streams.clock_us
        while not self.stop and not self._flying():
            now = base + int((time.monotonic() - wall0) * 1e6)
            server.tick(now)
            server.flush()
            if not self.stack.armed:
                self.motors = (0.0, 0.0, 0.0, 0.0)
                self.tm.motors = self.motors      # PWM 1000
            wait = (server.streams.next_any_us - now) / 1e6
            server.wait(min(max(wait, 0.0), 0.05))
            server.poll()
            if self._orphaned():
                self.stop = True

    def run(self) -> int:
        """Serve until SIGINT/SIGTERM; returns the exit code."""
        def _stop(signum, frame):
            self.stop = True
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
        print(self.banner(), flush=True)
        try:
            while not self.stop:
                if self._flying():
                    self._fly()
                else:
                    self._idle()
        finally:
            s = self.server.stats
            print(f"cpsdiff-sitl: exit sim_time={self.tm.time_us / 1e6:.3f}s steps={self.steps} rx={s.rx} "
                  f"tx={s.tx} datagrams={s.datagrams} bad_packets={s.bad} ignored={s.ignored}",
                  file=sys.stderr, flush=True)
            self.server.close()
            close = getattr(self.vehicle, "close", None)
            if close:
                close()
        return 0
