"""Energy integration from SERVO_OUTPUT_RAW samples: the paper's model and stream edge cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.station.energy import EnergyIntegrator, EnergyModel, distance_flown

S = 1_000_000  # us per second


def feed_constant(integ: EnergyIntegrator, pwm: int, seconds: float, rate_hz: float, t0: int = 0) -> int:
    """Feed constant-PWM samples from t0 for `seconds` at `rate_hz`; returns the last time."""
    n = int(round(seconds * rate_hz))
    t = t0
    for k in range(n + 1):
        t = t0 + int(round(k * S / rate_hz))
        integ.add(t, [pwm] * 8)
    return t


def test_constant_pwm_gives_current_times_time():
    integ = EnergyIntegrator()
    feed_constant(integ, 1500, 60.0, 50.0)
    s = integ.summary()
    # 50 A x 0.5 duty x 60 s = 1500 A s = 416.666... mAh
    assert s.consumed_mah == pytest.approx(25.0 * 60.0 / 3.6, rel=1e-15)
    assert s.mean_current_a == pytest.approx(25.0)
    assert s.peak_current_a == 25.0
    assert s.flight_time_s == pytest.approx(60.0)
    assert s.duration_s == pytest.approx(60.0)
    assert s.pack_pct == pytest.approx(100 * 25.0 * 60.0 / 3.6 / 5100)
    assert s.samples == 3001 and s.gaps == 0


def test_duty_is_mean_of_clipped_motors_and_ignores_other_channels():
    m = EnergyModel()
    # motors 1..4: 2100 clips to 1, 900 clips to 0, 1250 -> 0.25, 1750 -> 0.75; channels 5.. ignored
    assert m.duty([2100, 900, 1250, 1750, 2000, 2000, 0, 0]) == pytest.approx(0.5)
    assert m.current_a([2000] * 4) == 50.0
    alt = EnergyModel(motors=2, channels=(5, 6))
    assert alt.duty([1000, 1000, 1000, 1000, 2000, 1500]) == pytest.approx(0.75)
    with pytest.raises(ValueError):
        EnergyModel(pwm_min=2000, pwm_max=1000)
    with pytest.raises(ValueError):
        EnergyModel(motors=4, channels=(1, 2))


def test_left_riemann_sum_uses_the_earlier_sample():
    integ = EnergyIntegrator()
    integ.add(0, [2000] * 4)  # 50 A for 1 s
    integ.add(1 * S, [1000] * 4)  # 0 A for 1 s
    integ.add(2 * S, [2000] * 4)  # last sample: contributes nothing
    s = integ.summary()
    assert s.consumed_mah == pytest.approx(50.0 / 3.6)
    assert s.flight_time_s == pytest.approx(1.0)  # only the first interval had motors on
    assert s.mean_current_a == pytest.approx(25.0)


def test_dropped_samples_lose_no_time():
    full, sparse = EnergyIntegrator(), EnergyIntegrator()
    for k in range(0, 1001):  # 10 s at 100 Hz
        t = k * 10_000
        full.add(t, [1600] * 4)
        if (k % 7 == 0 and not 500 < k < 700) or k == 1000 or 300 <= k < 310:  # drop most, one 2 s gap
            sparse.add(t, [1600] * 4)
    a, b = full.summary(), sparse.summary()
    assert b.consumed_mah == pytest.approx(a.consumed_mah, rel=1e-15)
    assert b.duration_s == pytest.approx(10.0)
    assert a.gaps == 0 and b.gaps > 0
    assert b.max_interval_s == pytest.approx(2.03)


def test_gap_holds_previous_current():
    integ = EnergyIntegrator(gap_s=0.1)
    integ.add(0, [2000] * 4)
    integ.add(5 * S, [1000] * 4)  # 5 s gap: 50 A held across it
    s = integ.summary()
    assert s.consumed_mah == pytest.approx(250 / 3.6)
    assert s.gaps == 1


def test_duplicates_and_out_of_order_are_dropped_and_counted():
    integ = EnergyIntegrator()
    assert integ.add(0, [1500] * 4)
    assert integ.add(1 * S, [1500] * 4)
    assert not integ.add(1 * S, [2000] * 4)  # duplicate time: first wins
    assert not integ.add(S // 2, [2000] * 4)  # earlier: dropped
    assert integ.add(2 * S, [1500] * 4)
    s = integ.summary()
    assert (s.samples, s.duplicates, s.out_of_order) == (3, 1, 1)
    assert s.consumed_mah == pytest.approx(25 * 2 / 3.6)
    assert s.peak_current_a == 25.0


def test_uint32_wrap_around_is_unwrapped():
    start = (1 << 32) - 3 * S  # 3 s before the wrap
    wrapped, plain = EnergyIntegrator(), EnergyIntegrator()
    for k in range(0, 601):  # 6 s at 100 Hz across the wrap
        t = start + k * 10_000
        wrapped.add(t % (1 << 32), [1700] * 4)
        plain.add(k * 10_000, [1700] * 4)
    a, b = wrapped.summary(), plain.summary()
    assert a.duration_s == pytest.approx(6.0)
    assert a.consumed_mah == b.consumed_mah
    assert a.out_of_order == 0
    # a late sample from before the wrap is still recognised as out of order
    assert not wrapped.add((1 << 32) - 1 * S, [1700] * 4)
    assert wrapped.summary().out_of_order == 1


def test_per_item_split_sums_to_total_and_splits_inside_intervals():
    integ = EnergyIntegrator()
    integ.add(0, [2000] * 4)
    integ.mark_item(1, S // 2)  # ahead of the last sample: pending, splits the next interval
    integ.add(1 * S, [1500] * 4)
    integ.add(2 * S, [1300] * 4)
    integ.mark_item(2, 2 * S)  # exactly at a sample
    integ.mark_item(2, 2 * S)  # repeats ignored
    integ.add(3 * S, [1400] * 4)
    s = integ.summary()
    assert s.item_seqs == [1, 2]
    assert s.per_item_mah == pytest.approx([25 / 3.6, (25 + 25) / 3.6, 15 / 3.6])
    assert math.fsum(s.per_item_mah) == s.consumed_mah
    assert integ.consumed_mah == s.consumed_mah


def test_per_item_split_many_items_sums_exactly():
    rng = np.random.default_rng(4)
    integ = EnergyIntegrator()
    t = 0
    seq = 1
    for k in range(5000):
        t += int(rng.integers(1_000, 40_000))
        integ.add(t, list(rng.integers(900, 2100, size=8)))
        if rng.random() < 0.01:
            integ.mark_item(seq, t - int(rng.integers(0, 30_000)))  # some late, some at samples
            seq += 1
    s = integ.summary()
    assert len(s.per_item_mah) == len(s.item_seqs) + 1 == seq
    assert math.fsum(s.per_item_mah) == s.consumed_mah
    assert sum(s.per_item_mah) == pytest.approx(s.consumed_mah, rel=1e-12)


def test_marks_before_samples_and_after_the_end():
    integ = EnergyIntegrator()
    integ.mark_item(0)  # before any sample: empty piece
    integ.add(0, [2000] * 4)
    integ.add(S, [2000] * 4)
    integ.mark_item(5, 10 * S)  # never reached by a sample
    s = integ.summary()
    assert s.item_seqs == [0, 5]
    assert s.per_item_mah == pytest.approx([0.0, 50 / 3.6, 0.0])
    assert math.fsum(s.per_item_mah) == s.consumed_mah


def test_summary_is_repeatable_while_streaming():
    integ = EnergyIntegrator()
    integ.add(0, [1500] * 4)
    integ.mark_item(1, S)
    first = integ.summary()
    assert first == integ.summary()
    integ.add(2 * S, [1500] * 4)
    assert integ.summary().per_item_mah == pytest.approx([25 / 3.6, 25 / 3.6])


def test_run_fields_match_run_result():
    from harness.model import RunResult, Status

    integ = EnergyIntegrator()
    feed_constant(integ, 1500, 1.0, 10.0)
    r = RunResult(status=Status.OK, **integ.summary().run_fields())
    assert r.consumed_mah == pytest.approx(25 / 3.6)
    assert r.samples == 11


def test_distance_flown():
    assert distance_flown([]) == 0.0
    assert distance_flown([(0, 0, 0)]) == 0.0
    assert distance_flown([(0, 0, 0), (3, 4, 0), (3, 4, -12)]) == pytest.approx(17.0)
    assert distance_flown(np.zeros((5, 3))) == 0.0
    with pytest.raises(ValueError):
        distance_flown([(0, 0), (1, 1)])


def test_duration_counts_from_the_window_opening_whether_or_not_a_sample_falls_on_it():
    """open_at(t): a sample at t or none until t + dt give the same duration; energy is from samples only."""
    on_time = EnergyIntegrator()
    on_time.open_at(5 * S)
    on_time.add(5 * S, [1000] * 4)             # armed at rest, seen on the opening
    feed_constant(on_time, 1500, 10.0, 400.0, t0=5 * S + 2500)
    late = EnergyIntegrator()
    late.open_at(5 * S)
    feed_constant(late, 1500, 10.0, 400.0, t0=5 * S + 2500)   # the first sample one step later
    a, b = on_time.summary(), late.summary()
    assert a.duration_s == b.duration_s == pytest.approx(10.0025)
    assert a.consumed_mah == b.consumed_mah
    wrapped = EnergyIntegrator()                # across the uint32 wrap of time_usec
    wrapped.open_at((1 << 32) - 1000)
    feed_constant(wrapped, 1500, 1.0, 400.0, t0=(1 << 32) + 1500)
    assert wrapped.summary().duration_s == pytest.approx(1.0025)
    after = EnergyIntegrator()                  # an opening after the first sample changes nothing
    feed_constant(after, 1500, 1.0, 400.0)
    after.open_at(0)
    assert after.summary().duration_s == pytest.approx(1.0)
