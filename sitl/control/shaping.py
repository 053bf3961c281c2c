"""Jerk-limited kinematic input shaping, after ArduPilot's AP_Math/control.cpp (re-derived).

Follows libraries/AP_Math/control.cpp (shape_accel, shape_vel_accel, shape_pos_vel_accel and their
_xy forms) at ArduPilot 90700977.

A desired (pos, vel, accel) state is moved toward an input each step so that acceleration changes
no faster than jerk_max, acceleration stays within limits and the approach to a position target
follows a square-root profile. Used by the ArduCopter stack for takeoff, landing, hold and brake.
"""
from __future__ import annotations

import math

from .mathutil import sqrt_controller


def shape_accel(accel_input: float, accel: float, jerk_max: float, dt: float) -> float:
    """Move accel toward accel_input by at most jerk_max*dt."""
    if jerk_max > 0.0 and dt > 0.0:
        step = jerk_max * dt
        d = accel_input - accel
        if d > step:
            d = step
        elif d < -step:
            d = -step
        return accel + d
    return accel_input


def shape_vel_accel(vel_input: float, accel_input: float, vel: float, accel: float,
                    accel_min: float, accel_max: float, jerk_max: float, dt: float) -> float:
    """New acceleration that brings vel to vel_input with limited accel and jerk (accel_min < 0)."""
    err = vel_input - vel
    kpa = jerk_max / accel_max if err > 0.0 else jerk_max / -accel_min
    a = sqrt_controller(err, kpa, jerk_max, dt)
    a = accel_min if a < accel_min else (accel_max if a > accel_max else a)
    a += accel_input
    a = accel_min if a < accel_min else (accel_max if a > accel_max else a)
    return shape_accel(a, accel, jerk_max, dt)


def shape_pos_vel_accel(pos_input: float, vel_input: float, accel_input: float,
                        pos: float, vel: float, accel: float,
                        vel_min: float, vel_max: float, accel_min: float, accel_max: float,
                        jerk_max: float, dt: float) -> float:
    """New acceleration that brings pos to pos_input (and vel to vel_input) within the limits."""
    err = pos_input - pos
    if err > 0.0:
        atc = -0.5 * accel_min
        kpv = 0.5 * jerk_max / -accel_min
    else:
        atc = 0.5 * accel_max
        kpv = 0.5 * jerk_max / accel_max
    v = sqrt_controller(err, kpv, atc, dt)
    v = vel_min if v < vel_min else (vel_max if v > vel_max else v)
    v += vel_input
    v = vel_min if v < vel_min else (vel_max if v > vel_max else v)
    return shape_vel_accel(v, accel_input, vel, accel, accel_min, accel_max, jerk_max, dt)


def shape_pos_vel_accel_2d(px_in: float, py_in: float, px: float, py: float, vx: float, vy: float,
                           ax: float, ay: float, vel_max: float, accel_max: float, jerk_max: float,
                           dt: float) -> tuple[float, float]:
    """Horizontal version with limits on vector magnitudes (input velocity/accel zero)."""
    ex = px_in - px
    ey = py_in - py
    n = math.sqrt(ex * ex + ey * ey)
    kpv = 0.5 * jerk_max / accel_max
    if n > 1e-9:
        s = sqrt_controller(n, kpv, 0.5 * accel_max, dt) / n
        tvx, tvy = ex * s, ey * s
    else:
        tvx = tvy = 0.0
    sp = math.sqrt(tvx * tvx + tvy * tvy)
    if sp > vel_max > 0.0:
        tvx *= vel_max / sp
        tvy *= vel_max / sp
    # velocity -> acceleration (magnitude-limited), then jerk limit on the vector
    wx = tvx - vx
    wy = tvy - vy
    m = math.sqrt(wx * wx + wy * wy)
    kpa = jerk_max / accel_max
    if m > 1e-9:
        s = sqrt_controller(m, kpa, jerk_max, dt) / m
        tax, tay = wx * s, wy * s
    else:
        tax = tay = 0.0
    am = math.sqrt(tax * tax + tay * tay)
    if am > accel_max:
        tax *= accel_max / am
        tay *= accel_max / am
    dx = tax - ax
    dy = tay - ay
    dm = math.sqrt(dx * dx + dy * dy)
    step = jerk_max * dt
    if dm > step:
        dx *= step / dm
        dy *= step / dm
    return ax + dx, ay + dy
