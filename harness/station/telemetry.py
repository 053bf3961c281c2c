"""Compact per-run arrays for plots and reports (`Trace`), stored as a compressed `.npz` next to the .tlog.

One row per sample on one time base (the harness records a row per SERVO_OUTPUT_RAW sample,
with the latest position and mission item known at that time).
"""
from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

from harness.errors import InputError

TRACE_FORMAT = 1
_ARRAYS = ("t_s", "pos_ned", "pwm", "current_a", "consumed_mah", "mission_seq")


@dataclass
class Trace:
    """A run's time series: time (s), NED position (m), motor PWM (us), current (A), mAh so far, item seq."""

    t_s: np.ndarray
    pos_ned: np.ndarray
    pwm: np.ndarray
    current_a: np.ndarray
    consumed_mah: np.ndarray
    mission_seq: np.ndarray

    def __post_init__(self) -> None:
        self.t_s = np.asarray(self.t_s, dtype=np.float64)
        n = len(self.t_s) if self.t_s.ndim == 1 else -1
        self.pos_ned = np.asarray(self.pos_ned, dtype=np.float64)
        self.pwm = np.asarray(self.pwm, dtype=np.int32)
        self.current_a = np.asarray(self.current_a, dtype=np.float64)
        self.consumed_mah = np.asarray(self.consumed_mah, dtype=np.float64)
        self.mission_seq = np.asarray(self.mission_seq, dtype=np.int32)
        for name, ok in (("t_s", n >= 0),
                         ("pos_ned", self.pos_ned.shape == (n, 3)),
                         ("pwm", self.pwm.ndim == 2 and self.pwm.shape[0] == n),
                         ("current_a", self.current_a.shape == (n,)),
                         ("consumed_mah", self.consumed_mah.shape == (n,)),
                         ("mission_seq", self.mission_seq.shape == (n,))):
            if not ok:
                raise ValueError(f"{name}: shape {getattr(self, name).shape} does not fit {n} samples")

    def __len__(self) -> int:
        return len(self.t_s)

    @classmethod
    def empty(cls, motors: int = 4) -> "Trace":
        """A trace with no samples."""
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, motors)), np.zeros(0), np.zeros(0), np.zeros(0))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trace):
            return NotImplemented
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in _ARRAYS)


@dataclass
class TraceBuilder:
    """Collects trace rows while a flight runs; `build()` makes the Trace."""

    rows: list[tuple[float, tuple[float, float, float], tuple[int, ...], float, float, int]] = field(default_factory=list)

    def add(self, t_s: float, pos_ned: Sequence[float], pwm: Sequence[int], current_a: float,
            consumed_mah: float, mission_seq: int) -> None:
        """Append one row."""
        self.rows.append((float(t_s), tuple(map(float, pos_ned)), tuple(int(p) for p in pwm),
                          float(current_a), float(consumed_mah), int(mission_seq)))

    def build(self, motors: int = 4) -> Trace:
        """The collected rows as a Trace (PWM truncated/padded with 0 to `motors` columns)."""
        if not self.rows:
            return Trace.empty(motors)
        pwm = np.zeros((len(self.rows), motors), dtype=np.int32)
        for i, r in enumerate(self.rows):
            vals = r[2][:motors]
            pwm[i, :len(vals)] = vals
        return Trace(np.array([r[0] for r in self.rows]), np.array([r[1] for r in self.rows]), pwm,
                     np.array([r[3] for r in self.rows]), np.array([r[4] for r in self.rows]),
                     np.array([r[5] for r in self.rows]))


def save_trace(path: str | PathLike[str], trace: Trace) -> None:
    """Write a trace as a compressed .npz, atomically (a killed writer leaves no half file)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, format=np.int32(TRACE_FORMAT), **{k: getattr(trace, k) for k in _ARRAYS})
    os.replace(tmp, path)


def load_trace(path: str | PathLike[str]) -> Trace:
    """Read a trace written by save_trace; InputError naming the file and array if it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if "format" not in z.files:
                raise InputError.at(path, "format", "missing: not a cpsdiff trace")
            fmt = int(z["format"])
            if fmt > TRACE_FORMAT:
                raise InputError.at(path, "format", f"trace format {fmt} is newer than this cpsdiff reads ({TRACE_FORMAT})")
            missing = [k for k in _ARRAYS if k not in z.files]
            if missing:
                raise InputError.at(path, missing[0], "missing array")
            arrays = {k: z[k] for k in _ARRAYS}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError.at(path, "", f"cannot read trace: {exc}") from None
    try:
        return Trace(**arrays)
    except ValueError as exc:
        raise InputError.at(path, "", f"inconsistent array shapes: {exc}") from None
