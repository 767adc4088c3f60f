"""The resampler's compiled interpolation against numpy.interp, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from importers.resample import Track, _grid_index, _interp_uniform, resample


def _numpy(t: np.ndarray, v: np.ndarray, start: float, rate_hz: float, n: int) -> np.ndarray:
    return np.interp(start + np.arange(n, dtype=np.float64) / rate_hz, t, v)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(2, 400),
    st.sampled_from([10.0, 100.0, 333.0, 1000.0, 2400.0]),
    st.sampled_from([50.0, 500.0, 1000.0, 4000.0]),
    st.floats(0.0, 0.9),
    st.integers(0, 2**32 - 1),
)
def test_matches_numpy_interp_bit_for_bit(
    m: int, src_hz: float, rate_hz: float, jitter: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    # strictly increasing, irregular source times; values over many magnitudes
    t = 1.7e3 + np.cumsum(rng.uniform(1.0 - jitter, 1.0 + jitter, m)) / src_hz
    v = rng.standard_normal(m) * 10.0 ** rng.integers(-6, 6, m)
    start = float(t[int(rng.integers(0, max(m // 4, 1)))])
    n = int(np.floor((t[-1] - start) * rate_hz * (1 + 1e-12))) + 1
    got = _interp_uniform(t, v, start, rate_hz, _grid_index(t, start, rate_hz, n))
    exp = _numpy(t, v, start, rate_hz, n)
    assert got.tobytes() == exp.tobytes()


def test_exact_hits_last_sample_and_overflowing_slopes() -> None:
    # the clock lands exactly on samples, runs to the last one, and one step overflows to
    # inf - inf (numpy's retry from the right, then the equal-neighbour rule)
    t = np.arange(9, dtype=np.float64) / 100.0
    v = np.array([0.0, 1.0, 1e308, -1e308, 5.0, 5.0, -2.0, 3.0, 3.0])
    for rate in (100.0, 250.0, 1000.0):
        n = int(np.floor(0.08 * rate * (1 + 1e-12))) + 1
        got = _interp_uniform(t, v, 0.0, rate, _grid_index(t, 0.0, rate, n))
        np.testing.assert_array_equal(got, _numpy(t, v, 0.0, rate, n))


@pytest.mark.parametrize("rate_hz", [100.0, 1000.0])
def test_resample_columns_equal_numpy_interp(rate_hz: float) -> None:
    """The whole resampler: shared clocks, an integer channel and a downsampled channel."""
    rng = np.random.default_rng(3)
    tv = np.arange(5001) / 500.0 + 0.0013
    tp = np.arange(10001) / 1000.0
    ts = np.arange(1001) / 100.0 + 0.004
    tracks = [
        Track("a", tv, rng.standard_normal(tv.size), "/v.a"),
        Track("b", tv, rng.standard_normal(tv.size), "/v.b"),
        Track("c", tp, rng.standard_normal(tp.size), "/p.c"),
        Track("d", ts, rng.standard_normal(ts.size), "/s.d"),
        Track("lap", tv, np.repeat([1.0, 2.0], [2500, 2501]), "/v.lap", integer=True),
    ]
    out = resample(tracks, rate_hz)
    start = float(ts[0])
    grid = start + out.t
    from scipy import signal

    for tr in tracks:
        if tr.integer:
            idx = np.clip(np.searchsorted(tr.t, grid, side="right") - 1, 0, tr.t.size - 1)
            exp = tr.values[idx]
        else:
            values = tr.values
            src = 1.0 / float(np.median(np.diff(tr.t)))
            if src > 1.05 * rate_hz:
                sos = signal.butter(4, 0.4 * rate_hz, fs=src, output="sos")
                values = signal.sosfiltfilt(sos, values)
            exp = np.interp(grid, tr.t, values)
        assert out.columns[tr.name].tobytes() == exp.tobytes(), tr.name
