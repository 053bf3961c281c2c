"""Compact per-run traces: .npz round trip, builder, bad files."""
from __future__ import annotations

import numpy as np
import pytest

from harness.errors import InputError
from harness.station.telemetry import Trace, TraceBuilder, load_trace, save_trace


def sample_trace(n: int = 50) -> Trace:
    t = np.arange(n) * 0.02
    return Trace(t, np.c_[t, 2 * t, -t], np.full((n, 4), 1500), np.full(n, 25.0), np.cumsum(np.full(n, 0.1)),
                 np.arange(n) // 10)


def test_round_trip(tmp_path):
    tr = sample_trace()
    path = tmp_path / "trace.npz"
    save_trace(path, tr)
    back = load_trace(path)
    assert back == tr
    assert back.pwm.dtype == np.int32 and back.mission_seq.dtype == np.int32
    assert not list(tmp_path.glob("*.tmp"))


def test_empty_and_builder(tmp_path):
    save_trace(tmp_path / "e.npz", Trace.empty())
    assert len(load_trace(tmp_path / "e.npz")) == 0
    b = TraceBuilder()
    b.add(0.0, (0, 0, 0), [1500, 1500, 1500, 1500, 0, 0, 0, 0], 25.0, 0.0, 0)
    b.add(0.1, (1, 0, -1), [1600, 1600, 1600], 30.0, 0.7, 1)
    tr = b.build()
    assert tr.pwm.tolist() == [[1500] * 4, [1600, 1600, 1600, 0]]
    assert tr.mission_seq.tolist() == [0, 1]


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="pos_ned"):
        Trace(np.zeros(3), np.zeros((2, 3)), np.zeros((3, 4)), np.zeros(3), np.zeros(3), np.zeros(3))


def test_bad_files(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="junk.npz"):
        load_trace(junk)
    partial = tmp_path / "partial.npz"
    np.savez_compressed(partial, format=np.int32(1), t_s=np.zeros(2))
    with pytest.raises(InputError, match=r"partial.npz: pos_ned: missing array"):
        load_trace(partial)
    newer = tmp_path / "newer.npz"
    np.savez_compressed(newer, format=np.int32(9))
    with pytest.raises(InputError, match="format 9 is newer"):
        load_trace(newer)
