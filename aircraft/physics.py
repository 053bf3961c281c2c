"""What every physics link shares: the bridge's options, the served vehicle (PhysicsCore), stopping, stale sockets.

Below both aircraft/bridge.py (the `cpsdiff physics` command line, which picks a link) and the links
in aircraft/links/ (which build a PhysicsCore), so neither imports the other.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

from aircraft.geo import Home
from aircraft.wind import Gust, Wind

__all__ = ["BridgeOptions", "PhysicsCore", "Stopper", "remove_when_stale", "RESTS"]

RESTS = ("hold", "step")     # BridgeOptions.rest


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
    rest: str = "hold"                   # "hold": at rest until the motors first run (no JSBSim step); "step": always step
    gate: tuple[str, int] | None = None  # the ground station's clock-gate socket (aircraft/gate.py); None: no gate
    stale: tuple[str, ...] = ()          # UNIX sockets the autopilot leaves when killed: removed at exit once dead


class PhysicsCore:
    """The served vehicle plus what every link shares: restart, gust clock, counters, silence report."""

    def __init__(self, home: Home, wind: Wind | None = None, rate_hz: float = 400.0, model: str = "iris_plus",
                 log=None, rest: str = "hold", compiled: bool | None = None):
        from aircraft.vehicle import Vehicle

        if rest not in RESTS:
            raise ValueError(f"rest={rest!r}: expected one of {', '.join(RESTS)}")
        self.rest_hold = rest == "hold"
        self.resting = self.rest_hold    # held at rest: no motor has run since the vehicle was built or reset
        self.home = home
        self.wind = wind
        self.model = model
        self.log = log or (lambda text: print(f"cpsdiff-physics: {text}", file=sys.stderr, flush=True))
        self._Vehicle = Vehicle
        self.compiled = compiled         # Vehicle's (None: its C step unless CPSDIFF_PURE_PYTHON=1)
        self.vehicle = Vehicle(home, rate_hz=rate_hz, wind=self._steady(), model=model, compiled=compiled)
        self.fresh = True                # no step since the vehicle was built or reset
        self.gust_started = False
        self.steps = 0                   # physics steps in total (all runs), held ones included
        self.rested = 0                  # of which held at rest (no JSBSim step)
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
            self.vehicle = self._Vehicle(self.home, rate_hz=rate, wind=self._steady(), model=self.model,
                                         compiled=self.compiled)
        elif not self.fresh:
            self.vehicle.set_wind(self._steady())
            self.vehicle.reset()
        self.fresh = True
        self.resting = self.rest_hold
        self.gust_started = False
        self.restarts += 1

    def step(self, motors):
        """One physics step of dt with canonical motor commands 0..1; starts the gust clock with the motors.

        Until a motor first runs after a (re)start the vehicle is held at rest (`Vehicle.rest`: the
        clock advances, JSBSim is not stepped) unless the bridge was started with rest "step"; from
        then on every frame steps JSBSim, from the state it rested in.
        """
        v = self.vehicle
        if not self.gust_started:              # no motor has run since the (re)start (resting implies it)
            if not (motors[0] > 0.0 or motors[1] > 0.0 or motors[2] > 0.0 or motors[3] > 0.0):
                if self.resting:
                    self.fresh = False
                    self.steps += 1
                    self.rested += 1
                    return v.rest()
            else:
                self.resting = False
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
        return (f"steps={self.steps} rested={self.rested} sim_time={self.vehicle.time_s:.3f}s restarts={self.restarts} "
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
