"""The rate controller of the PX4-like (400 Hz): the filtered gyro and its derivative, a PID per body axis.

Follows src/modules/mc_rate_control/MulticopterRateControl.cpp with src/lib/rate_control/rate_control.cpp
(torque = K (P e + I - D dgyro) + FF sp per axis, MC_*RATE_P/I/D/FF/K; the integrator limited by
MC_RR/PR/YR_INT_LIM, faded for errors near 400 deg/s, frozen in the direction the allocator saturates
and until lift-off) and the gyro filters of src/modules/sensors/vehicle_angular_velocity/
VehicleAngularVelocity.cpp (IMU_GYRO_CUTOFF, IMU_DGYRO_CUTOFF) at PX4 02e73e3b. Simplification
(sitl/README.md): the gyro filters are first order (upstream second order).

The controller also runs in C, with the allocation, where `make setup` built sitl/px4/_px4rate.c
(`rate_and_allocate`), bit for bit this Python (tests/test_flight_stacks.py compares both).
"""
from __future__ import annotations

from sitl.control.mathutil import lp_alpha

Vector = tuple[float, float, float]
I_FADE_RATE = 6.981317         # rad/s (400 deg/s): the integrator's gain fades to 0 at this error


def integrate_axis(i: float, e: float, ki: float, lim: float, sat_pos: bool, sat_neg: bool, dt: float) -> float:
    """One axis's integrator after a step of error e: frozen toward a saturated side, faded, within +-lim."""
    if sat_pos and e > 0.0:
        e = 0.0
    if sat_neg and e < 0.0:
        e = 0.0
    f = e / I_FADE_RATE
    f = 1.0 - f * f
    if f < 0.0:
        f = 0.0
    v = i + f * ki * e * dt
    return lim if v > lim else (-lim if v < -lim else v)


class RateControl:
    """The filtered gyro (its derivative for D) and the body-rate PID's integrators."""

    def __init__(self, params: dict[str, float], rate_hz: float) -> None:
        self.dt = 1.0 / rate_hz
        self.gyro = (0.0, 0.0, 0.0)        # low-passed gyro (its previous value feeds the derivative)
        self.ang_acc = (0.0, 0.0, 0.0)     # its derivative, low-passed
        self.integral = (0.0, 0.0, 0.0)
        self.configure(params)

    def configure(self, p: dict[str, float]) -> None:
        """Read MC_*RATE_*, MC_*_INT_LIM and the gyro cutoffs (every parameter change)."""
        self.k = (p["MC_ROLLRATE_K"], p["MC_PITCHRATE_K"], p["MC_YAWRATE_K"])
        self.p = (p["MC_ROLLRATE_P"], p["MC_PITCHRATE_P"], p["MC_YAWRATE_P"])
        self.i = (p["MC_ROLLRATE_I"], p["MC_PITCHRATE_I"], p["MC_YAWRATE_I"])
        self.d = (p["MC_ROLLRATE_D"], p["MC_PITCHRATE_D"], p["MC_YAWRATE_D"])
        self.ff = (p["MC_ROLLRATE_FF"], p["MC_PITCHRATE_FF"], p["MC_YAWRATE_FF"])
        self.int_lim = (p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"])
        self.a_gyro = lp_alpha(p["IMU_GYRO_CUTOFF"], self.dt)
        self.a_dgyro = lp_alpha(p["IMU_DGYRO_CUTOFF"], self.dt)

    def reset(self) -> None:
        """Forget the integrators (arming, idle on the ground)."""
        self.integral = (0.0, 0.0, 0.0)

    def filter_gyro(self, gyro: Vector, dt: float) -> None:
        """The gyro low-pass and its derivative (IMU_GYRO_CUTOFF, IMU_DGYRO_CUTOFF), every step."""
        f0, f1, f2 = self.gyro
        a0, a1, a2 = self.ang_acc
        ag = self.a_gyro
        ad = self.a_dgyro
        g0, g1, g2 = gyro
        inv_dt = 1.0 / dt
        gi = f0 + (g0 - f0) * ag
        a0 += ((gi - f0) * inv_dt - a0) * ad
        f0 = gi
        gi = f1 + (g1 - f1) * ag
        a1 += ((gi - f1) * inv_dt - a1) * ad
        f1 = gi
        gi = f2 + (g2 - f2) * ag
        a2 += ((gi - f2) * inv_dt - a2) * ad
        f2 = gi
        self.gyro = (f0, f1, f2)
        self.ang_acc = (a0, a1, a2)

    def update(self, rate_sp: Vector, integrate: bool, sat_pos: list[bool], sat_neg: list[bool],
               dt: float) -> Vector:
        """The torques (-1..1) toward the rate setpoint; the integrators step too where `integrate`."""
        e = tuple(s - g for s, g in zip(rate_sp, self.gyro))
        torque = tuple(k * (p * x + i - d * a) + ff * s for k, p, x, i, d, a, ff, s
                       in zip(self.k, self.p, e, self.integral, self.d, self.ang_acc, self.ff, rate_sp))
        if integrate:
            self.integral = tuple(integrate_axis(i, x, ki, lim, sat_pos[a], sat_neg[a], dt) if ki != 0.0 else i
                                  for a, (i, x, ki, lim) in enumerate(zip(self.integral, e, self.i, self.int_lim)))
        return tuple(-1.0 if t < -1.0 else (1.0 if t > 1.0 else t) for t in torque)
