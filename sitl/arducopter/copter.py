"""What every mode of the ArduCopter-like reads and drives: ArduCopter's Copter object, cut down.

Follows the members of ArduCopter/Copter.h at ArduPilot 90700977 that the modes use: the parameters,
the controllers (motors, attitude, rate, position, waypoint navigation), the land detector's flags
(ap.land_complete), the mode and the armed state, the clock and the messages to the ground station.
The modes get this object, as ArduCopter's Mode classes reach the vehicle through `copter`.
"""
from __future__ import annotations

from aircraft import native
from sitl.arducopter.attitude import AttitudeControl
from sitl.arducopter.land_detector import LandDetector
from sitl.arducopter.motors import Motors
from sitl.arducopter.poscontrol import PosControl
from sitl.arducopter.rate import RateControl
from sitl.arducopter.wpnav import WpNav
from sitl.control.pid import PID
from sitl.core import Estimate, StackEvents

_pid = native.load("sitl.control._pid")       # the PID in C (setup.py; optional)


class Copter:
    """The parameters, the controllers, the flags and the clock a mode works with."""

    def __init__(self, params: dict[str, float], compiled: bool | None = None) -> None:
        pid_cls = _pid.PID if native.use(_pid, compiled) else PID   # None: unless CPSDIFF_PURE_PYTHON=1
        self.params = params
        self.events = StackEvents()
        self.rate = RateControl(params, pid_cls)
        self.pos = PosControl(params, pid_cls)
        self.att = AttitudeControl(params, compiled)
        self.motors = Motors(params, compiled)
        self.wp = WpNav(self.pos, params)
        self.land = LandDetector()
        self.pid_cls = pid_cls
        self.armed = False
        self.mode = "STABILIZE"
        self.guided_takeoff = False    # a GUIDED takeoff is running
        self.t = 0.0                   # simulation time of the last step
        self.est: Estimate | None = None

    def configure(self) -> None:
        """Every controller reads the parameters again (after a change)."""
        p = self.params
        self.rate.configure(p)
        self.pos.configure(p)
        self.att.configure(p)
        self.motors.configure(p)
        self.wp.configure(p)

    @property
    def landed(self) -> bool:
        return self.land.landed

    def text(self, severity: int, text: str) -> None:
        """A STATUSTEXT for the ground station."""
        self.events.texts.append((severity, text))

    def disarm(self, why: str) -> None:
        """Disarm now (motors off), saying why."""
        self.armed = False
        self.motors.shut_down()
        self.guided_takeoff = False
        self.text(6, why)

    def reset_controllers(self) -> None:
        """The rate and position PIDs forgotten, the attitude target at the vehicle's attitude."""
        self.rate.reset()
        self.pos.reset_xy()
        self.pos.accel_z.reset()
        est = self.est
        if est is not None:
            self.att.euler = list(est.euler)
            self.pos.yaw = est.euler[2]
        self.att.rate = [0.0, 0.0, 0.0]

    def hold_here(self) -> None:
        """Hold at the stopping point (loiter init)."""
        self.pos.hold_here(self.est, self.land.landed)
