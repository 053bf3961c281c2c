"""What the PX4-like's modules share: each module's published state, the vehicle's status, the clock.

Stands in for PX4's uORB at PX4 02e73e3b: every module of this package reads the others' topics
through this object (vehicle_status: armed and the navigation state; vehicle_land_detected;
takeoff_status; trajectory_setpoint; vehicle_attitude_setpoint; the hover thrust estimate;
vehicle_rates_setpoint; position_setpoint_triplet, topics.py), as PX4's modules subscribe to them.
"""
from __future__ import annotations

from sitl.core import Estimate, StackEvents
from sitl.px4.control_allocator import Px4Allocator
from sitl.px4.flight_tasks import FlightTask
from sitl.px4.hover_thrust_estimator import HoverThrustEstimator
from sitl.px4.land_detector import LandDetector
from sitl.px4.mc_att_control import AttitudeControl
from sitl.px4.mc_pos_control import PositionControl
from sitl.px4.mc_rate_control import RateControl
from sitl.px4.takeoff import Takeoff
from sitl.px4.topics import Point, Triplet


class Px4Modules:
    """The modules of the stack, the status they share, the clock and the messages to the ground station."""

    def __init__(self, params: dict[str, float], rate_hz: float, pos_div: int, compiled: bool | None = None) -> None:
        self.params = params
        self.events = StackEvents()
        self.armed = False
        self.mode = "AUTO.LOITER"
        self.arm_t = 0.0                 # when it armed
        self.t = 0.0                     # simulation time of the last step
        self.est: Estimate | None = None
        self.triplet = Triplet(cruise=params["MPC_XY_CRUISE"])
        self.land = LandDetector()
        self.takeoff = Takeoff()
        self.hover = HoverThrustEstimator(params)
        self.flight_task = FlightTask()
        self.pos_control = PositionControl(params, 1.0 / rate_hz * pos_div)   # the position loop's period
        self.att_control = AttitudeControl(params, compiled)
        self.rate_control = RateControl(params, rate_hz)
        self.allocator = Px4Allocator((0.1, -0.1, 0.1, -0.1), (0.1, -0.1, -0.1, 0.1), (0.05, 0.05, -0.05, -0.05))
        self.configure()

    def configure(self) -> None:
        """Every module reads the parameters again (after a change)."""
        p = self.params
        self.allocator.configure(tuple(p[f"CA_ROTOR{i}_PX"] for i in range(4)),
                                 tuple(p[f"CA_ROTOR{i}_PY"] for i in range(4)),
                                 tuple(p[f"CA_ROTOR{i}_KM"] for i in range(4)))
        self.rate_control.configure(p)
        self.att_control.configure(p)
        self.pos_control.configure(p)

    def text(self, severity: int, text: str) -> None:
        """A STATUSTEXT for the ground station."""
        self.events.texts.append((severity, text))

    def pos(self) -> Point:
        """The vehicle's position (NED from home), the origin before the first estimate."""
        est = self.est
        return est.pos_ned if est is not None else (0.0, 0.0, 0.0)
