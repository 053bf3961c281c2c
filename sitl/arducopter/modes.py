"""The modes of the ArduCopter-like that hold or stop, and the table of modes with their arming rules.

Follows ArduCopter/mode.cpp (Copter::set_mode, the modes' names and numbers of mode.h),
mode_loiter.cpp and mode_guided.cpp (a hold at the stopping point: LOIT_SPEED, LOIT_BRK_ACCEL,
PSC_JERK_XY), mode_brake.cpp (BRAKE_MODE_DECEL_RATE 750 cm/s/s), mode_althold.cpp and
mode_stabilize.cpp (no pilot: sticks centred, the position loops off) at ArduPilot 90700977. No RC
is modelled.
"""
from __future__ import annotations

from sitl.arducopter.copter import Copter
from sitl.control.shaping import shape_vel_accel
from sitl.core import Estimate

MODES = ("STABILIZE", "ALT_HOLD", "AUTO", "GUIDED", "LOITER", "RTL", "LAND", "BRAKE")
ARMABLE = ("STABILIZE", "ALT_HOLD", "GUIDED", "LOITER")     # AUTO only with AUTO_OPTIONS bit 0
BRAKE_DECEL = 7.5            # BRAKE_MODE_DECEL_RATE 750 cm/s/s


class ModeBrake:
    """BRAKE: stop as hard as the mode allows, then hold."""

    def __init__(self, copter: Copter) -> None:
        self.copter = copter

    def start(self) -> None:
        """Brake from the vehicle's position and velocity, at its altitude."""
        c = self.copter
        est = c.est
        if est is None:
            return
        pos = c.pos
        pos.pd = list(est.pos_ned)
        pos.vd = [est.vel_ned[0], est.vel_ned[1], 0.0]
        pos.ad = [0.0, 0.0, 0.0]
        pos.hold_z = est.pos_ned[2]

    def run(self, est: Estimate, dt: float) -> None:
        """One step: each horizontal axis decelerated to a stop, the altitude held."""
        pos = self.copter.pos
        pd, vd, ad = pos.pd, pos.vd, pos.ad
        for i in (0, 1):
            a = shape_vel_accel(0.0, 0.0, vd[i], ad[i], -BRAKE_DECEL, BRAKE_DECEL, pos.jerk_xy * 2.0, dt)
            pd[i] += vd[i] * dt + 0.5 * a * dt * dt
            vd[i] += a * dt
            ad[i] = a
        pos.hold_xy = (pd[0], pd[1])
        pos.shape_z(pos.hold_z, dt)


def run_alt_hold(copter: Copter, dt: float) -> None:
    """ALT_HOLD with centred sticks: the altitude held, level (no horizontal position control)."""
    copter.pos.shape_z(copter.pos.hold_z, dt)
    copter.pos.xy_active = False


def run_stabilize(copter: Copter) -> None:
    """STABILIZE with centred sticks: level at the hover throttle (no position control)."""
    copter.pos.xy_active = False
    copter.pos.z_active = False
