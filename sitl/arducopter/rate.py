"""The rate controller of the ArduCopter-like (400 Hz): a PID per body axis, frozen where the motors limit it.

Follows AC_AttitudeControl_Multi::rate_controller_run (libraries/AC_AttitudeControl/AC_AttitudeControl_Multi.cpp)
with libraries/AC_PID/AC_PID.cpp's PID (target filter FLTT, error filter FLTE, derivative filter FLTD,
IMAX, FF; sitl/control/pid.py, also in C) at ArduPilot 90700977.
"""
from __future__ import annotations

from sitl.control.pid import PID

Vector = tuple[float, float, float]


def _clip1(x: float) -> float:
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


class RateControl:
    """ATC_RAT_RLL_*, ATC_RAT_PIT_*, ATC_RAT_YAW_*: body-rate targets to roll, pitch, yaw outputs (-1..1)."""

    def __init__(self, params: dict[str, float], pid_cls: type = PID) -> None:
        self.roll = pid_cls(0, 0, 0, 0)
        self.pitch = pid_cls(0, 0, 0, 0)
        self.yaw = pid_cls(0, 0, 0, 0)
        self.configure(params)

    def configure(self, p: dict[str, float]) -> None:
        """Read ATC_RAT_* (every parameter change)."""
        for pid, ax in ((self.roll, "RLL"), (self.pitch, "PIT"), (self.yaw, "YAW")):
            pid.kp = p[f"ATC_RAT_{ax}_P"]
            pid.ki = p[f"ATC_RAT_{ax}_I"]
            pid.kd = p[f"ATC_RAT_{ax}_D"]
            pid.imax = p[f"ATC_RAT_{ax}_IMAX"]
            pid.ff = p[f"ATC_RAT_{ax}_FF"]
            pid.set_filters(p[f"ATC_RAT_{ax}_FLTT"], p[f"ATC_RAT_{ax}_FLTE"], p[f"ATC_RAT_{ax}_FLTD"])

    def reset(self) -> None:
        """Forget the integrators and filters (arming, the end of a spool-up)."""
        self.roll.reset()
        self.pitch.reset()
        self.yaw.reset()

    def update(self, target: Vector, gyro: Vector, limit_rp: bool, limit_yaw: bool, dt: float) -> Vector:
        """The outputs for body-rate targets and the measured rates; the limit flags freeze the integrators."""
        return (_clip1(self.roll.update(target[0], gyro[0], dt, limit_rp)),
                _clip1(self.pitch.update(target[1], gyro[1], dt, limit_rp)),
                _clip1(self.yaw.update(target[2], gyro[2], dt, limit_yaw)))
