"""Battery draw integrated from SERVO_OUTPUT_RAW motor PWM with the paper's linear model.

Model (CPSDIFF paper, same for every autopilot so the comparison is fair):

* duty_k = mean over the motor channels of clip((pwm - pwm_min) / (pwm_max - pwm_min), 0, 1)
* I_k = current_at_full_a * duty_k
* consumed = sum_k I_k * (t_{k+1} - t_k)   (left Riemann sum; A*s, then mAh = A*s / 3.6)

Time is the sample's own `time_usec` (the autopilot's simulation clock), never wall time.
SERVO_OUTPUT_RAW carries it as a uint32 that wraps after about 71.6 minutes; it is unwrapped
with serial-number arithmetic (a step of less than 2**31 us forward is progress, anything else
is an earlier sample). Rules for imperfect streams:

* a sample with the same time as the last accepted one is a duplicate: ignored (first wins);
* a sample earlier than the last accepted one is out of order: dropped and counted;
* a gap (interval longer than `gap_s`) loses no time: the previous sample's current holds
  across it, exactly as the left Riemann sum says; gaps are counted so a report can flag them.

Energy is accumulated exactly, in integer units (PWM microseconds x time microseconds), so no
rounding error builds up over long flights or many samples; each per-item piece is converted to
mAh once (correctly rounded), and the total is defined as their exact float sum:
`consumed_mah == math.fsum(per_item_mah)` holds exactly.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Iterable, Sequence

import numpy as np

_WRAP = 1 << 32
_HALF = 1 << 31


@dataclass(frozen=True)
class EnergyModel:
    """The paper's battery model: pack capacity, current at 100 % duty, PWM range and motor channels.

    `channels` are 1-based servo channel numbers (SERVO1 = 1); empty means 1..`motors`.
    """

    capacity_mah: float = 5100.0
    current_at_full_a: float = 50.0
    pwm_min: int = 1000
    pwm_max: int = 2000
    motors: int = 4
    channels: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not self.capacity_mah > 0:
            raise ValueError(f"capacity_mah: must be positive, got {self.capacity_mah}")
        if not self.current_at_full_a >= 0:
            raise ValueError(f"current_at_full_a: must not be negative, got {self.current_at_full_a}")
        if int(self.pwm_min) != self.pwm_min or int(self.pwm_max) != self.pwm_max:
            raise ValueError("pwm_min/pwm_max: must be whole microseconds")
        if not self.pwm_max > self.pwm_min:
            raise ValueError(f"pwm_max: {self.pwm_max} must be above pwm_min {self.pwm_min}")
        if self.motors < 1:
            raise ValueError(f"motors: must be at least 1, got {self.motors}")
        if self.channels:
            if len(self.channels) != self.motors:
                raise ValueError(f"channels: {len(self.channels)} channels given for {self.motors} motors")
            if any(c < 1 for c in self.channels) or len(set(self.channels)) != len(self.channels):
                raise ValueError(f"channels: must be distinct numbers from 1, got {list(self.channels)}")

    @property
    def motor_channels(self) -> tuple[int, ...]:
        """The 1-based servo channels that drive motors."""
        return tuple(self.channels) if self.channels else tuple(range(1, self.motors + 1))

    @property
    def pwm_range(self) -> int:
        """pwm_max - pwm_min, in microseconds."""
        return int(self.pwm_max) - int(self.pwm_min)

    def clipped_sum(self, pwms: Sequence[int]) -> int:
        """Sum over the motors of clip(pwm - pwm_min, 0, range), in whole microseconds (exact)."""
        lo, span = int(self.pwm_min), self.pwm_range
        total = 0
        for ch in self.motor_channels:
            if ch > len(pwms):
                raise ValueError(f"servo channel {ch} missing: only {len(pwms)} PWM values given")
            v = int(round(float(pwms[ch - 1]))) - lo
            total += span if v > span else (v if v > 0 else 0)
        return total

    def duty(self, pwms: Sequence[int]) -> float:
        """Mean motor duty in [0, 1] for one set of servo outputs."""
        return self.clipped_sum(pwms) / (self.motors * self.pwm_range)

    def current_a(self, pwms: Sequence[int]) -> float:
        """Pack current (A) the model draws at these servo outputs."""
        return self.current_at_full_a * self.duty(pwms)

    def mah(self, units: int) -> float:
        """Convert exact integer units (PWM-us above min x time-us, summed over motors) to mAh."""
        amp_s = Fraction(self.current_at_full_a) * units / (self.motors * self.pwm_range * 10**6)
        return float(amp_s / Fraction(36, 10))


@dataclass
class EnergySummary:
    """What a flight drew: totals, current figures, the per-item split and stream-quality counts.

    `per_item_mah[i]` for i < len(item_seqs) is the energy from the previous item-reached event
    (or the first sample) up to the event of item `item_seqs[i]`; the last entry is what was
    drawn after the last event (for a mission with no events it is the whole flight).
    `flight_time_s` is motor-on time: the time during which the mean duty is above the
    integrator's `active_duty` (default 0: any motor above pwm_min, which for ArduPilot and PX4
    means armed and spinning; disarmed outputs sit at or below pwm_min).
    `mean_current_a` is the time-weighted mean over the whole record (charge / duration).
    """

    consumed_mah: float = 0.0
    pack_pct: float = 0.0
    flight_time_s: float = 0.0
    duration_s: float = 0.0
    mean_current_a: float = 0.0
    peak_current_a: float = 0.0
    per_item_mah: list[float] = field(default_factory=lambda: [0.0])
    item_seqs: list[int] = field(default_factory=list)
    gaps: int = 0
    max_interval_s: float = 0.0
    samples: int = 0
    duplicates: int = 0
    out_of_order: int = 0

    def run_fields(self) -> dict[str, Any]:
        """The RunResult fields this summary fills (consumed_mah, pack_pct, ... sample_gaps, samples)."""
        return {
            "consumed_mah": self.consumed_mah,
            "pack_pct": self.pack_pct,
            "flight_time_s": self.flight_time_s,
            "mean_current_a": self.mean_current_a,
            "peak_current_a": self.peak_current_a,
            "per_item_mah": list(self.per_item_mah),
            "sample_gaps": self.gaps,
            "samples": self.samples,
        }


class EnergyIntegrator:
    """Streaming integrator: feed it samples and item-reached events live, ask for a summary any time."""

    def __init__(self, model: EnergyModel | None = None, gap_s: float = 0.1, active_duty: float = 0.0) -> None:
        self.model = model or EnergyModel()
        self.gap_us = int(round(gap_s * 1e6))
        self._active_units = active_duty * self.model.motors * self.model.pwm_range
        self._raw_last: int | None = None  # last accepted raw time_usec, mod 2**32
        self._t_first = 0  # unwrapped us
        self._t_last = 0
        self._units_last = 0  # clipped sum of the last accepted sample
        self._peak_units = 0
        self._closed_mah: list[float] = []  # mAh of closed pieces (they never change)
        self._seqs: list[int] = []
        self._open = 0  # energy units of the piece still open
        self._pending: deque[tuple[int, int]] = deque()  # (seq, unwrapped us) marks ahead of _t_last
        self._origin_raw: int | None = None  # the flight window's start (open_at), mod 2**32
        self._active_us = 0
        self.samples = 0
        self.duplicates = 0
        self.out_of_order = 0
        self.gaps = 0
        self._max_interval_us = 0

    # -- feeding -------------------------------------------------------------------------------
    def add(self, time_usec: int, pwms: Sequence[int]) -> bool:
        """Feed one SERVO_OUTPUT_RAW sample; returns False if it was a duplicate or out of order."""
        units = self.model.clipped_sum(pwms)
        raw = int(time_usec) % _WRAP
        if self._raw_last is None:
            self._raw_last, self._t_first, self._t_last = raw, raw, raw
            if self._origin_raw is not None and (lead := (raw - self._origin_raw) % _WRAP) < _HALF:
                self._t_first = raw - lead
            self._units_last = self._peak_units = units
            self.samples = 1
            return True
        delta = (raw - self._raw_last) % _WRAP
        if delta == 0:
            self.duplicates += 1
            return False
        if delta >= _HALF:
            self.out_of_order += 1
            return False
        t_new = self._t_last + delta
        self._integrate_to(t_new)
        if delta > self.gap_us:
            self.gaps += 1
        self._max_interval_us = max(self._max_interval_us, delta)
        if self._units_last > self._active_units:
            self._active_us += delta
        self._raw_last, self._t_last, self._units_last = raw, t_new, units
        self._peak_units = max(self._peak_units, units)
        self.samples += 1
        return True

    def open_at(self, time_usec: int) -> None:
        """The flight window opens at `time_usec` (same clock as the samples): the duration counts from there.

        Whether a sample falls exactly on the opening (a frozen idle clock streams the opening
        time) or one step later depends on wall-clock timing; counting from the opening makes the
        duration the same either way. Energy is integrated from the first sample only.
        """
        if self._raw_last is None:
            self._origin_raw = int(time_usec) % _WRAP

    def _integrate_to(self, t_new: int) -> None:
        """Add the held current from the last sample to `t_new`, splitting at pending item marks."""
        cursor, rate = self._t_last, self._units_last
        while self._pending and self._pending[0][1] <= t_new:
            seq, t_mark = self._pending.popleft()
            self._open += rate * (t_mark - cursor)
            self._close(seq)
            cursor = t_mark
        self._open += rate * (t_new - cursor)

    def _close(self, seq: int) -> None:
        self._closed_mah.append(self.model.mah(self._open))
        self._seqs.append(seq)
        self._open = 0

    def mark_item(self, seq: int, time_usec: int | None = None) -> None:
        """Record MISSION_ITEM_REACHED(seq) at `time_usec` (same clock as the samples; None = now).

        A mark earlier than the last accepted sample is applied at that sample (energy already
        integrated is not moved back); a mark ahead of it splits the next interval at its time.
        A repeat of the most recent seq is ignored (autopilots re-send the event).
        """
        last_seq = self._pending[-1][0] if self._pending else (self._seqs[-1] if self._seqs else None)
        if last_seq == seq:
            return
        if self._raw_last is None or time_usec is None:
            t_mark = self._t_last
        else:
            delta = (int(time_usec) % _WRAP - self._raw_last) % _WRAP
            t_mark = self._t_last + delta if delta < _HALF else self._t_last
        if self._pending:
            t_mark = max(t_mark, self._pending[-1][1])
        if t_mark <= self._t_last and not self._pending:
            self._close(seq)
        else:
            self._pending.append((seq, t_mark))

    # -- reading -------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Seconds of simulation time covered so far (first to last accepted sample)."""
        return (self._t_last - self._t_first) / 1e6

    @property
    def consumed_mah(self) -> float:
        """Energy drawn so far (mAh)."""
        return math.fsum([*self._closed_mah, self.model.mah(self._open)])

    def summary(self) -> EnergySummary:
        """Everything measured so far; callable at any time, does not change the integrator."""
        m = self.model
        pieces = [*self._closed_mah, m.mah(self._open)]
        seqs = list(self._seqs)
        for seq, _ in self._pending:  # marks after the last sample: the flight ended before them
            seqs.append(seq)
            pieces.append(0.0)
        consumed = math.fsum(pieces)
        duration_s = (self._t_last - self._t_first) / 1e6
        charge_as = consumed * 3.6
        return EnergySummary(
            consumed_mah=consumed,
            pack_pct=100.0 * consumed / m.capacity_mah,
            flight_time_s=self._active_us / 1e6,
            duration_s=duration_s,
            mean_current_a=charge_as / duration_s if duration_s > 0 else 0.0,
            peak_current_a=m.current_at_full_a * self._peak_units / (m.motors * m.pwm_range) if self.samples else 0.0,
            per_item_mah=pieces,
            item_seqs=seqs,
            gaps=self.gaps,
            max_interval_s=self._max_interval_us / 1e6,
            samples=self.samples,
            duplicates=self.duplicates,
            out_of_order=self.out_of_order,
        )


def distance_flown(points_ned: Iterable[Sequence[float]] | np.ndarray) -> float:
    """Length (m) of a trajectory given as N points (north, east, down): the sum of its 3-D segments."""
    pts = np.asarray(points_ned, dtype=float)
    if pts.size == 0:
        return 0.0
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_ned: expected an N x 3 array, got shape {pts.shape}")
    if len(pts) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
