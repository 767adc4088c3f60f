"""The lagged correlation picks its lags by FFT and correlates them directly: same bits as before.

The reference is the implementation that correlated every lag directly
(``scipy.signal.correlate(..., method="auto")``), kept here verbatim; every window must give
bit-identical ``(lag, rho)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from reports.metrics import lagged_correlation


def _every_lag_directly(
    reference: np.ndarray, signal_full: np.ndarray, i0: int, i1: int, max_lag: int
) -> tuple[float, float]:
    n_total = signal_full.size
    lo = max(-max_lag, -i0)
    hi = min(max_lag, n_total - i1)
    ref = reference[i0:i1]
    n = ref.size
    ref_c = ref - ref.mean()
    ref_norm = math.sqrt(float(ref_c @ ref_c))
    if n < 2 or ref_norm == 0.0 or hi < lo:
        return math.nan, math.nan
    ext = signal_full[i0 + lo : i1 + hi]
    cov = signal.correlate(ext, ref_c, mode="valid", method="auto")
    csum = np.concatenate(([0.0], np.cumsum(ext)))
    csum2 = np.concatenate(([0.0], np.cumsum(ext * ext)))
    win_sum = csum[n:] - csum[:-n]
    win_sum2 = csum2[n:] - csum2[:-n]
    var = np.maximum(win_sum2 - win_sum * win_sum / n, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(
            var > 1e-12 * max(float(win_sum2.max()), 1e-300),
            cov / (ref_norm * np.sqrt(var)),
            np.nan,
        )
    if not np.any(np.isfinite(rho)):
        return math.nan, math.nan
    j = int(np.nanargmax(rho))
    peak = float(rho[j])
    offset = 0.0
    if 0 < j < rho.size - 1 and np.isfinite(rho[j - 1]) and np.isfinite(rho[j + 1]):
        denom = rho[j - 1] - 2.0 * rho[j] + rho[j + 1]
        if denom < 0:
            offset = float(0.5 * (rho[j - 1] - rho[j + 1]) / denom)
    return lo + j + offset, peak


def _same_bits(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return np.array_equal(np.array(a).view(np.uint64), np.array(b).view(np.uint64))


def _turn_like(rng: np.random.Generator, n: int, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """A chassis pressure of turns and a scheme's delayed, scaled, noisy copy with an offset."""
    t = np.arange(n) / fs
    period = rng.uniform(3.0, 9.0)
    k = np.floor(t / period).astype(int)
    amp = rng.uniform(300.0, 4000.0, k[-1] + 1) * rng.choice([-1.0, 1.0], k[-1] + 1)
    phase = (t - k * period) / period
    chassis = amp[k] * np.sin(np.pi * np.clip((phase - 0.1) / 0.7, 0.0, 1.0)) ** 2
    chassis += rng.uniform(0.0, 80.0) * np.sin(2 * np.pi * rng.uniform(2.0, 12.0) * t)
    lag = int(rng.integers(-200, 400))
    seat = rng.uniform(0.2, 1.5) * np.roll(chassis, lag) + rng.uniform(-3e4, 3e4)
    seat += rng.uniform(0.0, 200.0) * rng.standard_normal(n)
    return chassis, seat


def test_turn_shaped_windows_bit_identical() -> None:
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(12):
        fs = float(rng.choice([200.0, 1000.0]))
        chassis, seat = _turn_like(rng, int(60 * fs), fs)
        for _ in range(25):
            length = int(rng.uniform(0.5, 8.0) * fs)
            i0 = int(rng.integers(0, chassis.size - length))
            max_lag = int(round(1.0 * fs))
            args = (chassis, seat, i0, i0 + length, max_lag)
            new, old = lagged_correlation(*args), _every_lag_directly(*args)
            assert _same_bits(new, old), (args[2:], new, old)
            checked += 1
    assert checked == 300


@pytest.mark.parametrize(
    "kind", ["noise", "sine", "offset_sine", "steps", "ties", "edges", "quantised"]
)
def test_awkward_signals_bit_identical(kind: str) -> None:
    rng = np.random.default_rng(abs(hash(kind)) % 2**32)
    n = 6000
    x = np.arange(n, dtype=np.float64)
    if kind == "noise":  # no clear peak: many lags within reach of the maximum
        ref, sig = rng.standard_normal(n), rng.standard_normal(n)
    elif kind == "sine":  # a periodic signal: peaks one period apart, almost equal
        ref = np.sin(2 * np.pi * x / 250.0)
        sig = np.sin(2 * np.pi * (x - 40) / 250.0)
    elif kind == "offset_sine":  # a large offset: the FFT's error relative to rho is large
        ref = np.sin(2 * np.pi * x / 700.0)
        sig = 1e7 + 1e-2 * np.sin(2 * np.pi * (x - 90) / 700.0)
    elif kind == "steps":  # held values: flat stretches of rho
        ref = np.repeat(rng.standard_normal(n // 100), 100)
        sig = np.repeat(rng.standard_normal(n // 50), 50)
    elif kind == "ties":  # rho exactly equal at several lags (a repeated pattern)
        pattern = rng.standard_normal(200)
        ref = np.tile(pattern, n // 200)
        sig = ref.copy()
    elif kind == "edges":  # windows reaching the signal's ends, lags clipped
        ref, sig = np.cumsum(rng.standard_normal(n)), np.cumsum(rng.standard_normal(n))
    else:  # values on a coarse grid, as a quantised sensor gives
        ref = np.round(np.cumsum(rng.standard_normal(n)) * 4) / 4
        sig = np.round(np.roll(ref, 17) * 2) / 2
    for i0, i1, max_lag in [
        (1000, 4000, 1000),
        (0, 3000, 1000),
        (3500, 6000, 1000),
        (10, 600, 500),
        (2000, 2100, 300),
        (100, 5900, 1000),
    ]:
        args = (ref, sig, i0, i1, max_lag)
        new, old = lagged_correlation(*args), _every_lag_directly(*args)
        assert _same_bits(new, old), (kind, i0, i1, new, old)


def test_fft_chosen_windows_unchanged() -> None:
    # long windows and wide lags, where SciPy itself picks the FFT: the call is today's
    rng = np.random.default_rng(3)
    ref = np.cumsum(rng.standard_normal(200_000))
    sig = np.roll(ref, 333) + rng.standard_normal(ref.size)
    args = (ref, sig, 20_000, 180_000, 15_000)
    ext, ref_c = sig[5_000:195_000], ref[20_000:180_000]
    assert signal.choose_conv_method(ext, ref_c, mode="valid") == "fft"
    new, old = lagged_correlation(*args), _every_lag_directly(*args)
    assert _same_bits(new, old)
    assert new[0] == pytest.approx(333.0, abs=0.5)
