"""Scalar and quaternion helpers for the flight stacks: plain floats and tuples, no numpy.

Follows libraries/AP_Math/control.cpp (sqrt_controller, kinematic_limit) at ArduPilot 90700977 and
the quaternion conventions of PX4's src/lib/matrix (Quaternion, Dcm: Quatf(src, dst) for two
vectors) at PX4 02e73e3b.

Everything here runs inside 400 Hz loops in pure Python, so functions take and return floats or
small tuples and avoid attribute lookups. Quaternions are (w, x, y, z), rotating body FRD into NED.
"""
from __future__ import annotations

import math

GRAVITY = 9.80665
_sqrt = math.sqrt
_atan2 = math.atan2
_asin = math.asin
_pi = math.pi
_tau = 2.0 * math.pi


def constrain(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    if -_pi <= a < _pi:
        return a
    return (a + _pi) % _tau - _pi


def lp_alpha(cutoff_hz: float, dt: float) -> float:
    """First-order low-pass coefficient for a cutoff (Hz) at a sample period; 1 disables the filter."""
    if cutoff_hz <= 0.0 or dt <= 0.0:
        return 1.0
    rc = 1.0 / (_tau * cutoff_hz)
    return dt / (dt + rc)


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """ArduPilot's square-root controller (AP_Math/control.cpp, re-derived).

    Linear (gain p) for small errors, then the square root of the error so the correction never asks
    for more than `second_ord_lim` of the next derivative; never overshoots the error within dt.
    """
    if second_ord_lim <= 0.0:
        out = error * p
    elif p == 0.0:
        out = _sqrt(2.0 * second_ord_lim * abs(error))
        if error < 0.0:
            out = -out
    else:
        lin = second_ord_lim / (p * p)
        if error > lin:
            out = _sqrt(2.0 * second_ord_lim * (error - 0.5 * lin))
        elif error < -lin:
            out = -_sqrt(2.0 * second_ord_lim * (-error - 0.5 * lin))
        else:
            out = error * p
    if dt > 0.0:
        # |error| (the sign of a zero error cannot matter: out is then zero and never beyond lim)
        lim = (error if error > 0.0 else -error) / dt
        if out > lim:
            return lim
        if out < -lim:
            return -lim
    return out


def sqrt_controller_2d(ex: float, ey: float, p: float, second_ord_lim: float, dt: float) -> tuple[float, float]:
    """The square-root controller applied to the length of a 2-D error vector."""
    n = _sqrt(ex * ex + ey * ey)
    if n <= 1e-9:
        return ex * p, ey * p
    s = sqrt_controller(n, p, second_ord_lim, dt) / n
    return ex * s, ey * s


def kinematic_limit(dx: float, dy: float, dz: float, max_xy: float, max_up: float, max_down: float) -> float:
    """Largest magnitude along direction (dx, dy, dz) (NED) within horizontal and vertical limits.

    As ArduPilot's kinematic_limit: the horizontal part stays under max_xy, an upward (negative z)
    part under max_up and a downward part under max_down.
    """
    n = _sqrt(dx * dx + dy * dy + dz * dz)
    if n <= 1e-9:
        return 0.0
    xy = _sqrt(dx * dx + dy * dy) / n
    z = dz / n
    lim = 1e12
    if xy > 1e-9 and max_xy > 0.0:
        lim = max_xy / xy
    if z < -1e-9 and max_up > 0.0:
        lim = min(lim, max_up / -z)
    elif z > 1e-9 and max_down > 0.0:
        lim = min(lim, max_down / z)
    return 0.0 if lim >= 1e12 else lim


# ---------------------------------------------------------------- quaternions (w, x, y, z)

def q_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def q_conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def q_normalize(q):
    w, x, y, z = q
    n = _sqrt(w * w + x * x + y * y + z * z)
    if n <= 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    inv = 1.0 / n
    return (w * inv, x * inv, y * inv, z * inv)


def q_from_euler(roll: float, pitch: float, yaw: float):
    """Quaternion of a 3-2-1 (yaw, pitch, roll) Euler rotation, body FRD -> NED."""
    cr = math.cos(0.5 * roll)
    sr = math.sin(0.5 * roll)
    cp = math.cos(0.5 * pitch)
    sp = math.sin(0.5 * pitch)
    cy = math.cos(0.5 * yaw)
    sy = math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def q_to_euler(q) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = _atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = _asin(s if -1.0 < s < 1.0 else (1.0 if s >= 1.0 else -1.0))
    yaw = _atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def q_rotate(q, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """Rotate a body vector into NED with quaternion q."""
    w, x, y, z = q
    # t = 2 * cross(q.xyz, v)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def q_rotate_inv(q, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """Rotate a NED vector into the body frame (inverse of q_rotate)."""
    return q_rotate((q[0], -q[1], -q[2], -q[3]), vx, vy, vz)


def q_dcm_z(q) -> tuple[float, float, float]:
    """Third column of the body->NED rotation matrix: the body z axis expressed in NED."""
    w, x, y, z = q
    return (2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


def q_from_two_vectors(ax: float, ay: float, az: float, bx: float, by: float, bz: float):
    """Shortest rotation taking unit vector a onto unit vector b (as PX4's Quatf(src, dst))."""
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    d = ax * bx + ay * by + az * bz
    if d < -0.99999:
        # opposite: rotate 180 deg about any axis orthogonal to a
        if abs(ax) < 0.9:
            ox, oy, oz = 0.0, az, -ay
        else:
            ox, oy, oz = -az, 0.0, ax
        n = _sqrt(ox * ox + oy * oy + oz * oz)
        return (0.0, ox / n, oy / n, oz / n)
    w = 1.0 + d
    n = _sqrt(w * w + cx * cx + cy * cy + cz * cz)
    return (w / n, cx / n, cy / n, cz / n)
