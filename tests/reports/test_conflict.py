"""Platform–seat conflicts on hand-built signals (the thresholds' meaning, sample by sample)."""

from __future__ import annotations

import numpy as np
import pytest

from replay.errors import ModelInputError
from reports.conflict import conflict_intervals, magnitude_rate, platform_seat_conflict

DT = 0.001


def _t(seconds: float) -> np.ndarray:
    return np.arange(int(round(seconds / DT))) * DT


def test_opposite_directions_above_threshold_only():
    t = _t(3.0)
    seat = np.where((t >= 1.0) & (t < 2.0), 3000.0, 0.0)
    platform = np.full(t.size, -2000.0)
    platform[t >= 1.5] = -500.0  # below the 1000 Pa threshold: no cue, no conflict
    c = platform_seat_conflict(t, seat, platform, threshold_pa=1000.0)
    assert np.count_nonzero(c.mask) * DT == pytest.approx(0.5, abs=DT)
    assert c.mask[(t >= 1.0) & (t < 1.5)].all() and not c.mask[t >= 1.5].any()
    assert c.opposite.sum() == c.mask.sum() and not c.diverging.any()
    assert c.strength.max() == pytest.approx(2000.0)  # min(|3000|, |-2000|)
    ((a, b, peak),) = conflict_intervals(t, c.mask, c.strength)
    assert a == pytest.approx(1.0) and b == pytest.approx(1.5 - DT) and peak == 2000.0


def test_same_direction_is_no_conflict_and_cancelling_is():
    t = _t(2.0)
    platform = 2000.0 * np.ones(t.size)
    assert not platform_seat_conflict(t, 0.5 * platform, platform).mask.any()
    assert platform_seat_conflict(t, -platform, platform).mask.all()


def test_rise_while_washing_out():
    t = _t(4.0)
    # platform cue washes out linearly 5000 -> 1000 Pa over 1 s (4000 Pa/s) while the seat
    # rises 1000 -> 5000 Pa; both the same sign
    ramp = np.clip(t - 1.0, 0.0, 1.0)
    platform = 5000.0 - 4000.0 * ramp
    seat = 1000.0 + 4000.0 * ramp
    c = platform_seat_conflict(t, seat, platform, rate_pa_s=2000.0, rate_window_s=0.1)
    # the centred 0.1 s difference sees the full rate from 1.05 to 1.95 s, half of it at the
    # ends (2000 Pa/s reached exactly at 1.0 and 2.0 s)
    got = np.count_nonzero(c.diverging) * DT
    assert got == pytest.approx(1.0, abs=2 * DT)
    assert not c.opposite.any()
    # a slower washout (1000 Pa/s) is below the rate threshold
    slow = platform_seat_conflict(t, seat, platform, rate_pa_s=4001.0)
    assert not slow.mask.any()
    # both rising together is no conflict
    assert not platform_seat_conflict(t, seat, seat).mask.any()


def test_short_conflicts_are_dropped():
    t = _t(2.0)
    seat = np.full(t.size, 2000.0)
    platform = np.full(t.size, 2000.0)
    platform[(t >= 0.5) & (t < 0.55)] = -2000.0  # 50 ms
    platform[(t >= 1.0) & (t < 1.2)] = -2000.0  # 200 ms
    c = platform_seat_conflict(t, seat, platform, min_duration_s=0.1)
    assert [round(a, 3) for a, _, _ in conflict_intervals(t, c.mask, c.strength)] == [1.0]


def test_perceived_pair_counts_too():
    t = _t(2.0)
    seat = np.full(t.size, 2000.0)
    platform = np.full(t.size, 2000.0)
    c = platform_seat_conflict(t, seat, platform, seat, -platform)
    assert c.mask.all()
    with pytest.raises(ModelInputError, match="both seat_perceived and platform_perceived"):
        platform_seat_conflict(t, seat, platform, seat, None)
    with pytest.raises(ModelInputError, match="platform has shape"):
        platform_seat_conflict(t, seat, platform[:-1])


def test_magnitude_rate_is_a_centred_difference():
    t = _t(1.0)
    x = -3000.0 * t  # |x| grows at 3000 Pa/s
    r = magnitude_rate(t, x, 0.1)
    np.testing.assert_allclose(r, 3000.0, rtol=1e-9)


@pytest.mark.parametrize("n, window_s", [(1000, 0.1), (50, 0.1), (7, 0.1), (3000, 0.5)])
def test_magnitude_rate_one_sided_at_the_ends(n: int, window_s: float):
    rng = np.random.default_rng(n)
    t = np.arange(n) * DT
    x = rng.standard_normal(n)
    h = min(max(1, round(window_s / (2 * DT))), n - 1)
    expected = []
    for i in range(n):  # the definition, sample by sample
        hi, lo = min(i + h, n - 1), max(i - h, 0)
        expected.append((abs(x[hi]) - abs(x[lo])) / (t[hi] - t[lo]))
    np.testing.assert_allclose(magnitude_rate(t, x, window_s), expected, rtol=1e-12)
