"""The land detector of the PX4-like: ground contact, then maybe landed, then landed.

Follows src/modules/land_detector/MulticopterLandDetector.cpp at PX4 02e73e3b: ground contact (a
descent commanded, vertical speed under LNDMC_Z_VEL_MAX, horizontal under LNDMC_XY_VEL_MAX, low thrust
or the vertical integrator pushing down), maybe landed (and rotation under LNDMC_ROT_MAX), landed;
each stage held for its hysteresis. Simplification (sitl/README.md): the stage times are fixed.
"""
from __future__ import annotations

import math

from sitl.core import Estimate

# stage times (MulticopterLandDetector hysteresis, about 1 s in total)
GROUND_CONTACT_S = 0.35
MAYBE_LANDED_S = 0.25
LANDED_S = 0.3


class LandDetector:
    """vehicle_land_detected: landed, maybe landed, ground contact, and since when the vehicle is landed."""

    def __init__(self) -> None:
        self.landed = True
        self.maybe_landed = True
        self.ground_contact = True
        self.landed_since = 0.0
        self._gc_t = self._ml_t = self._ld_t = 0.0

    def arm(self) -> None:
        """Armed: on the ground."""
        self.landed = self.maybe_landed = self.ground_contact = True

    def lift_off(self, t: float) -> None:
        """The takeoff ramp began at time t: no longer landed."""
        self.landed = False
        self.landed_since = t

    def not_flying(self) -> None:
        """Not in the air yet (the takeoff not at its full climb): every stage starts again."""
        self.ground_contact = self.maybe_landed = False
        self._gc_t = self._ml_t = self._ld_t = 0.0

    def update(self, est: Estimate, dt: float, t: float, thrust: float, hover: float, descending: bool,
               integrator_down: bool, params: dict[str, float]) -> bool:
        """One step (50 Hz) in flight; True when it has just decided the vehicle landed."""
        if self.landed:
            self.ground_contact = self.maybe_landed = True
            return False
        v = est.vel_ned
        thr_min = params["MPC_THR_MIN"]
        low_thrust = thrust <= thr_min + (hover - thr_min) * 0.3
        vz_small = abs(v[2]) < params["LNDMC_Z_VEL_MAX"]
        xy_small = math.hypot(v[0], v[1]) < params["LNDMC_XY_VEL_MAX"]
        g0, g1, g2 = est.gyro
        rot = math.degrees(math.sqrt(g0 * g0 + g1 * g1 + g2 * g2))
        gc = descending and vz_small and xy_small and (low_thrust or integrator_down)
        self._gc_t = self._gc_t + dt if gc else 0.0
        self.ground_contact = self._gc_t >= GROUND_CONTACT_S
        ml = self.ground_contact and low_thrust and rot < params["LNDMC_ROT_MAX"]
        self._ml_t = self._ml_t + dt if ml else 0.0
        self.maybe_landed = self._ml_t >= MAYBE_LANDED_S
        self._ld_t = self._ld_t + dt if self.maybe_landed else 0.0
        if self._ld_t >= LANDED_S:
            self.landed = True
            self.landed_since = t
            return True
        return False
