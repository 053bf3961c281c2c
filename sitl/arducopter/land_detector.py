"""The land detector of the ArduCopter-like: landed once every sign of a touchdown has held for a second.

Follows ArduCopter/land_detector.cpp (Copter::update_land_detector) at ArduPilot 90700977: the
throttle at its lower limit, the throttle mix at its minimum, vertical acceleration under 1 m/s/s and
climb rate under 1 m/s, all for LAND_DETECTOR_TRIGGER_SEC; "maybe landed" after
LAND_DETECTOR_MAYBE_TRIGGER_SEC.
"""
from __future__ import annotations

TRIGGER_S = 1.0
MAYBE_S = 0.2
ACCEL_MAX = 1.0          # m/s/s


class LandDetector:
    """The landed flag (ap.land_complete) and "maybe landed" (ap.land_complete_maybe)."""

    def __init__(self) -> None:
        self.landed = True
        self.maybe = False
        self.count = 0.0

    def grounded(self) -> None:
        """On the ground, motors not in the full range: the detector waits."""
        self.count = 0.0
        self.maybe = self.landed

    def update(self, dt: float, throttle_at_lower_limit: bool, mix_at_min: bool, accel_up: float, climb_rate: float,
               taking_off: bool) -> bool:
        """One step in the air (100 Hz); True when it has just decided the vehicle landed."""
        if self.landed:
            return False
        touched = False
        if (throttle_at_lower_limit and mix_at_min and abs(accel_up) <= ACCEL_MAX and abs(climb_rate) < 1.0
                and not taking_off):
            self.count += dt
            if self.count >= TRIGGER_S:
                self.landed = touched = True
        else:
            self.count = 0.0
        self.maybe = self.landed or self.count >= MAYBE_S
        return touched
