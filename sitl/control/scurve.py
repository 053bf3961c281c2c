"""Jerk-limited straight-line legs with corner blending, after ArduPilot's SCurve (re-derived).

Follows libraries/AP_Math/SCurve.cpp (calculate_track, the segments) and AC_WPNav.cpp's
advance_wp_target_along_track at ArduPilot 90700977.

A leg runs from an origin to a destination with a jerk-limited speed profile: a rise (a jerk
pulse, constant acceleration, the opposite pulse), cruise, and the mirror image to a stop. As in
ArduPilot each jerk pulse ramps its jerk up and down as a raised cosine limited by the snap
(rising, constant, falling: jerk x pi / (2 snap) for each ramp), so a leg takes longer than with
piecewise constant jerk (snap 0 here, which is also kept); a short leg flies the quickest such
profile that fits in it (its top speed found by bisection).

`advance_legs` blends a finishing leg into the next one as ArduPilot's advance_target_along_track
does: once this leg is decelerating and the next leg's acceleration phase would overlap it, the
turn mid-point is tested against the waypoint radius, the leg speeds, the cornering acceleration
and the vertical acceleration limit; if it passes, the next leg starts while this one finishes,
and the sum of both targets cuts the corner without stopping.
"""
from __future__ import annotations

import math

from .mathutil import kinematic_limit

_sqrt = math.sqrt


def _seg_eval(s: float, h: float, c: float, w: float, p0: float, v0: float, a0: float) -> tuple[float, float, float]:
    """Position, speed, acceleration s into a segment: constant jerk h (c = 0), or a raised-cosine
    jerk ramp of peak 2 h (c = -1 rising from 0, c = +1 falling to 0, frequency w = pi / duration)."""
    if c == 0.0:
        return (p0 + v0 * s + 0.5 * a0 * s * s + h * s * s * s / 6.0,
                v0 + a0 * s + 0.5 * h * s * s,
                a0 + h * s)
    k = 1.0 / w
    ws = w * s
    sn = math.sin(ws)
    return (p0 + v0 * s + 0.5 * a0 * s * s + h * (s * s * s / 6.0 + c * k * k * s - c * k * k * k * sn),
            v0 + a0 * s + h * (0.5 * s * s + c * k * k * (1.0 - math.cos(ws))),
            a0 + h * (s + c * k * sn))


class SCurve:
    __slots__ = ("ox", "oy", "oz", "ux", "uy", "uz", "dx", "dy", "dz", "length", "vmax", "amax",
                 "jmax", "accel_z_max", "speed_max", "segs", "time", "t_end", "t_accel_end", "t_decel_start")

    def __init__(self) -> None:
        self.init()

    def init(self) -> None:
        self.ox = self.oy = self.oz = 0.0
        self.ux = self.uy = self.uz = 0.0
        self.dx = self.dy = self.dz = 0.0
        self.length = 0.0
        self.vmax = self.amax = self.jmax = self.accel_z_max = self.speed_max = 0.0
        self.segs: list[tuple[float, float, float, float, float, float]] = []
        self.time = 0.0
        self.t_end = 0.0
        self.t_accel_end = 0.0
        self.t_decel_start = 0.0

    def calculate_track(self, origin, destination, speed_xy: float, speed_up: float, speed_down: float,
                        accel_xy: float, accel_z: float, jerk: float, snap: float = 0.0) -> None:
        """Plan the leg origin -> destination (NED metres) within the given limits.

        With `snap` > 0 each change of acceleration ramps its jerk up and down as a raised cosine
        lasting jerk x pi / (2 snap) (ArduPilot's jerk profile); 0 is constant jerk (infinite snap).
        """
        self.init()
        ox, oy, oz = origin
        dx = destination[0] - ox
        dy = destination[1] - oy
        dz = destination[2] - oz
        self.ox, self.oy, self.oz = ox, oy, oz
        self.dx, self.dy, self.dz = dx, dy, dz
        length = _sqrt(dx * dx + dy * dy + dz * dz)
        if length < 1e-6:
            return
        self.length = length
        self.ux, self.uy, self.uz = dx / length, dy / length, dz / length
        vm = kinematic_limit(dx, dy, dz, speed_xy, speed_up, speed_down)
        am = kinematic_limit(dx, dy, dz, accel_xy, accel_z, accel_z)
        jm = jerk
        self.vmax, self.amax, self.jmax, self.accel_z_max = vm, am, jm, accel_z
        if vm <= 0.0 or am <= 0.0 or jm <= 0.0:
            self.length = 0.0
            return
        self._build(length, vm, am, jm, snap)

    @staticmethod
    def _accel_phase(v: float, am: float, jm: float, tr: float, snap: float) -> tuple[float, float, float, float]:
        """The quickest rise from rest to speed v: (jerk, cosine ramp time, constant-jerk time, constant-accel time).

        The rise is a jerk pulse up to the peak acceleration (ramp, constant jerk, ramp), that
        acceleration held, and the mirror pulse down to zero acceleration.
        """
        t2max = am / jm - tr
        if t2max >= 0.0 and v >= am * (2.0 * tr + t2max):
            return jm, tr, t2max, v / am - 2.0 * tr - t2max
        if v >= 2.0 * jm * tr * tr:
            # peak acceleration below am, no constant part: v = jm (tr + t2) (2 tr + t2)
            return jm, tr, 0.5 * (_sqrt(tr * tr + 4.0 * v / jm) - 3.0 * tr), 0.0
        # a tiny rise: shorter ramps at the same snap (jerk 2 snap tr / pi), nothing constant
        tr = (v * math.pi / (4.0 * snap)) ** (1.0 / 3.0) if snap > 0.0 else 0.0
        return 2.0 * snap * tr / math.pi, tr, 0.0, 0.0

    def _build(self, L: float, vm: float, am: float, jm: float, snap: float) -> None:
        tr = jm * math.pi / (2.0 * snap) if snap > 0.0 else 0.0

        def half(v: float) -> tuple[float, tuple[float, float, float, float]]:
            ph = self._accel_phase(v, am, jm, tr, snap)
            _, r, t2, t4 = ph
            return v * (2.0 * (2.0 * r + t2) + t4) * 0.5, ph      # distance: the rise is symmetric

        vp = vm
        d_acc, ph = half(vm)
        if 2.0 * d_acc > L:
            lo, hi = 0.0, vm
            for _ in range(48):
                mid = 0.5 * (lo + hi)
                if 2.0 * half(mid)[0] > L:
                    hi = mid
                else:
                    lo = mid
            vp = lo
            d_acc, ph = half(vp)
        j, r, t2, t4 = ph
        tc = max(0.0, (L - 2.0 * d_acc) / vp) if vp > 0.0 else 0.0
        w = math.pi / r if r > 0.0 else 0.0
        h = 0.5 * j

        def pulse(sign: float) -> tuple:
            # (duration, jerk factor, cosine kind, frequency): kind -1 rising jerk, +1 falling, 0 constant
            return ((r, sign * h, -1.0, w), (t2, sign * j, 0.0, 0.0), (r, sign * h, 1.0, w))
        phases = (pulse(1.0) + ((t4, 0.0, 0.0, 0.0),) + pulse(-1.0) + ((tc, 0.0, 0.0, 0.0),)
                  + pulse(-1.0) + ((t4, 0.0, 0.0, 0.0),) + pulse(1.0))
        segs = []
        t = p = v = a = 0.0
        for dur, hh, c, ww in phases:
            if dur <= 0.0:
                continue
            segs.append((t + dur, hh, c, ww, t, p, v, a))
            p, v, a = _seg_eval(dur, hh, c, ww, p, v, a)
            t += dur
        self.segs = segs
        self.speed_max = vp
        self.t_end = t
        self.t_accel_end = 2.0 * (2.0 * r + t2) + t4
        self.t_decel_start = self.t_accel_end + tc

    # ---------------------------------------------------------------- evaluation
    def eval(self, t: float) -> tuple[float, float, float]:
        """Distance along the leg, speed and acceleration at time t."""
        segs = self.segs
        if not segs:
            return 0.0, 0.0, 0.0
        if t >= self.t_end:
            return self.length, 0.0, 0.0
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        for te, h, c, w, t0, p0, v0, a0 in segs:
            if t < te:
                return _seg_eval(t - t0, h, c, w, p0, v0, a0)
        return self.length, 0.0, 0.0

    def advance(self, dt: float) -> None:
        t = self.time + dt
        self.time = t if t < self.t_end else self.t_end

    def finished(self) -> bool:
        return self.time >= self.t_end

    def remaining(self) -> float:
        return self.t_end - self.time

    def started(self) -> bool:
        return self.time > 0.0

    def add_from(self, t: float, acc: list) -> None:
        """Add this leg's target (relative to its origin) at time t to acc = [px,py,pz,vx,vy,vz,ax,ay,az]."""
        p, v, a = self.eval(t)
        ux, uy, uz = self.ux, self.uy, self.uz
        acc[0] += ux * p
        acc[1] += uy * p
        acc[2] += uz * p
        acc[3] += ux * v
        acc[4] += uy * v
        acc[5] += uz * v
        acc[6] += ux * a
        acc[7] += uy * a
        acc[8] += uz * a

    def add_to(self, t: float, acc: list) -> None:
        """As add_from, but relative to the destination (position minus the leg's full length)."""
        self.add_from(t, acc)
        acc[0] -= self.dx
        acc[1] -= self.dy
        acc[2] -= self.dz


def advance_legs(prev: SCurve, this: SCurve, nxt: SCurve, wp_radius: float, accel_corner: float,
                 fast: bool, dt: float) -> tuple[list, bool]:
    """Advance the three legs by dt; returns ([pos NED, vel, accel] target list, this-leg finished).

    The position is absolute (this leg's origin added). Finished is true once the turn mid-point
    into the next leg has been passed, or when this leg has run to its end.
    """
    acc = [this.ox, this.oy, this.oz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    if prev.segs and not prev.finished():
        prev.advance(dt)
        prev.add_to(prev.time, acc)
    this.advance(dt)
    this.add_from(this.time, acc)
    finished = this.finished()
    if fast and nxt.segs:
        if nxt.time <= 0.0:
            remain = this.remaining()
            if this.time >= this.t_decel_start and remain <= nxt.t_accel_end:
                # turn mid-point test, positions relative to the waypoint
                half = 0.5 * remain
                tp = [-this.dx, -this.dy, -this.dz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
                this.add_from(this.time + half, tp)
                nxt.add_from(half, tp)
                speed_min = min(this.speed_max, nxt.speed_max)
                az_lim = min(this.accel_z_max, nxt.accel_z_max)
                if (tp[0] * tp[0] + tp[1] * tp[1] + tp[2] * tp[2] < wp_radius * wp_radius
                        and tp[3] * tp[3] + tp[4] * tp[4] + tp[5] * tp[5] < speed_min * speed_min
                        and tp[6] * tp[6] + tp[7] * tp[7] < accel_corner * accel_corner
                        and abs(tp[8]) < az_lim):
                    nxt.advance(dt)
                    nxt.add_from(nxt.time, acc)
        else:
            nxt.advance(dt)
            nxt.add_from(nxt.time, acc)
            if nxt.time >= this.remaining():
                finished = True
    return acc, finished
