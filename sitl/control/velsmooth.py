"""Jerk-limited velocity smoothing, after PX4's VelocitySmoothing (re-derived).

Follows src/lib/motion_planning/VelocitySmoothing.cpp (updateDurations, updateTraj,
timeSynchronization) at PX4 02e73e3b.

Each axis integrates a (jerk, acceleration, velocity, position) state toward a velocity setpoint
with a time-optimal profile of at most three phases: constant jerk, constant acceleration, opposite
jerk. The profile is re-planned every call from the current state, and `time_synchronize` stretches
the faster axes so that all axes reach their setpoints together (PX4's timeSynchronization).
"""
from __future__ import annotations

import math

_sqrt = math.sqrt


def _phase(x: float, v: float, a: float, jerk: float, s: float) -> tuple[float, float, float]:
    """(x, v, a) after s seconds at constant jerk."""
    return (x + (v * s + 0.5 * a * s * s + jerk * s * s * s / 6.0), v + (a * s + 0.5 * jerk * s * s),
            a + jerk * s)


class VelocitySmoothing:
    __slots__ = ("j", "a", "v", "x", "max_jerk", "max_accel", "max_vel", "vel_sp",
                 "T1", "T2", "T3", "direction")

    def __init__(self, a: float = 0.0, v: float = 0.0, x: float = 0.0) -> None:
        self.max_jerk = 1.0
        self.max_accel = 1.0
        self.max_vel = 1.0
        self.reset(a, v, x)

    def reset(self, a: float, v: float, x: float) -> None:
        self.j = 0.0
        self.a = a
        self.v = v
        self.x = x
        self.vel_sp = v
        self.T1 = self.T2 = self.T3 = 0.0
        self.direction = 0

    # ---------------------------------------------------------------- planning
    def _vel_at_zero_acc(self) -> float:
        a = self.a
        if abs(a) < 1e-6:
            return self.v
        jz = -self.max_jerk if a > 0.0 else self.max_jerk
        t = -a / jz
        return self.v + a * t + 0.5 * jz * t * t

    def _saturate_t1(self, a0: float, j: float, t1: float) -> float:
        am = self.max_accel
        acc = a0 + j * t1
        if acc > am:
            t1 = (am - a0) / j
        elif acc < -am:
            t1 = (-am - a0) / j
        return t1

    def update_durations(self, vel_setpoint: float) -> None:
        vm = self.max_vel
        vs = vm if vel_setpoint > vm else (-vm if vel_setpoint < -vm else vel_setpoint)
        self.vel_sp = vs
        dvz = vs - self._vel_at_zero_acc()
        if dvz > 1e-6:
            d = 1
        elif dvz < -1e-6:
            d = -1
        else:
            d = 1 if self.a < -1e-6 else (-1 if self.a > 1e-6 else 0)
        self.direction = d
        if d == 0:
            self.T1 = self.T2 = self.T3 = 0.0
            return
        j = d * self.max_jerk
        a0 = self.a
        dv = vs - self.v
        # T1: time of the jerk phase that peaks the acceleration
        delta = 2.0 * a0 * a0 + 4.0 * j * dv
        t1 = 0.0
        if delta < 0.0:
            delta = 0.0      # rounding at the boundary between directions: a double root
        if True:
            sd = _sqrt(delta)
            t1p = (-a0 + 0.5 * sd) / j
            t1m = (-a0 - 0.5 * sd) / j
            if t1p >= 0.0 and a0 / j + t1p >= 0.0:
                t1 = t1p
            elif t1m >= 0.0 and a0 / j + t1m >= 0.0:
                t1 = t1m
        t1 = max(self._saturate_t1(a0, j, t1), 0.0)
        t3 = max(a0 / j + t1, 0.0)
        den = a0 + j * t1
        t2 = 0.0
        if abs(den) > 1e-6:
            t2 = (-0.5 * t1 * t1 * j - t1 * t3 * j - t1 * a0 + 0.5 * t3 * t3 * j - t3 * a0 + dv) / den
        self.T1, self.T2, self.T3 = t1, max(t2, 0.0), t3

    def total_time(self) -> float:
        return self.T1 + self.T2 + self.T3

    def update_durations_given_total_time(self, t123: float) -> None:
        d = self.direction
        if d == 0:
            return
        j = d * self.max_jerk
        a0 = self.a
        dv = self.vel_sp - self.v
        a = -j
        b = j * t123 - a0
        delta = t123 * t123 * j * j + 2.0 * t123 * a0 * j - a0 * a0 - 4.0 * j * dv
        t1 = 0.0
        if delta >= 0.0:
            sd = _sqrt(delta)
            inv = 1.0 / (2.0 * a)
            t1p = max((-b + sd) * inv, 0.0)
            t1m = max((-b - sd) * inv, 0.0)
            t13p = t1p + a0 / j + t1p
            t13m = t1m + a0 / j + t1m
            if t13p > t123:
                t1 = t1m
            elif t13m > t123:
                t1 = t1p
        t1 = self._saturate_t1(a0, j, t1)
        t3 = max(a0 / j + t1, 0.0)
        self.T1, self.T2, self.T3 = t1, max(t123 - t1 - t3, 0.0), t3

    # ---------------------------------------------------------------- integration
    def update_traj(self, dt: float, time_stretch: float = 1.0) -> None:
        """Integrate the planned profile over dt*time_stretch (phases are followed exactly)."""
        t = dt * time_stretch
        if t <= 0.0:
            return
        jm = self.direction * self.max_jerk
        a, v, x = self.a, self.v, self.x
        T1, T2, T3 = self.T1, self.T2, self.T3
        j = 0.0
        # the three phases (jerk jm, 0, -jm), each for as long as it lasts within t
        for jerk, T in ((jm, T1), (0.0, T2), (-jm, T3)):
            if not t > 0.0:
                break
            s = T if T < t else t
            if s > 0.0:
                x, v, a = _phase(x, v, a, jerk, s)
                j = jerk
                t -= s
        if t > 0.0:
            # profile done: hold the reached velocity (acceleration is zero at the end)
            if T1 + T2 + T3 > 0.0:
                a = 0.0
                v = self.vel_sp
            x += v * t + 0.5 * a * t * t
            v += a * t
            j = 0.0
        self.j, self.a, self.v, self.x = j, a, v, x
        # the phases were consumed: shorten them for consistency until the next re-plan
        used = dt * time_stretch
        rest = []
        for T in (T1, T2, T3):
            u = T if T < used else used
            rest.append(T - u)
            used -= u
        self.T1, self.T2, self.T3 = rest


def time_synchronize(axes) -> None:
    """Stretch every axis to the longest profile so they all reach their setpoints together."""
    longest = 0.0
    for ax in axes:
        t = ax.total_time()
        if t > longest:
            longest = t
    if longest > 1e-6:
        for ax in axes:
            if ax.total_time() < longest:
                ax.update_durations_given_total_time(longest)
