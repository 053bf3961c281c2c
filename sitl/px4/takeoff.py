"""The takeoff state machine of the PX4-like: spool up, ready, ramp up the climb, fly.

Follows src/modules/mc_pos_control/Takeoff/Takeoff.cpp at PX4 02e73e3b: COM_SPOOLUP_TIME at idle
after arming, then the MPC_TKO_RAMP_T ramp (its progress 0..1 raises the allowed climb rate from
"zero thrust" to the flight task's limit); a takeoff is detected 0.3 m above where the ramp began.
"""
from __future__ import annotations

from typing import Callable

from sitl.px4.land_detector import LandDetector

# takeoff states (PX4 Takeoff.hpp TakeoffState)
DISARMED, SPOOLUP, READY, RAMPUP, FLIGHT = range(5)


class Takeoff:
    """The takeoff state, its ramp's progress, and whether the vehicle flew since arming."""

    def __init__(self) -> None:
        self.state = DISARMED
        self.t0 = 0.0                  # when the spool-up began
        self.progress = 0.0            # of the ramp, 0..1
        self.alt0 = 0.0                # altitude (up) where the ramp began
        self.flew = False              # a takeoff began since arming (COM_DISARM_PRFLT no longer applies)
        self.airborne = False          # 0.3 m up since then (the rate integrators run)

    def arm(self, t: float) -> None:
        """Armed at time t: spool up, nothing flown yet."""
        self.state = SPOOLUP
        self.t0 = t
        self.airborne = False
        self.flew = False

    def spool_up(self, t: float) -> None:
        """A takeoff asked for while disarmed in the state machine: spool up from time t."""
        if self.state == DISARMED:
            self.state = SPOOLUP
            self.t0 = t

    def landed(self) -> None:
        """The land detector said landed: ready for the next takeoff."""
        self.airborne = False
        self.state = READY

    def update(self, t: float, dt: float, taking_off: bool, alt: float, land: LandDetector,
               params: dict[str, float], text: Callable[[int, str], None]) -> None:
        """One step (50 Hz) at altitude `alt` (up): spool-up done, a takeoff asked for, lift-off, the ramp."""
        if self.state == SPOOLUP and t - self.t0 >= params["COM_SPOOLUP_TIME"]:
            self.state = READY
        if self.state == READY and taking_off:
            self.state = RAMPUP
            self.progress = 0.0
            land.lift_off(t)
            self.flew = True
            self.airborne = False
            self.alt0 = alt
        if not self.airborne and not land.landed and alt > self.alt0 + 0.3:
            self.airborne = True
            text(6, "Takeoff detected")
        if self.state == RAMPUP:
            rt = params["MPC_TKO_RAMP_T"]
            self.progress = 1.0 if rt <= dt else self.progress + dt / rt
            if self.progress >= 1.0:
                self.state = FLIGHT
