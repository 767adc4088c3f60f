"""Chain response identified from signals, against the analytic response of a known chain."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from replay.errors import ModelInputError
from reports.response import chain_response

FS = 1000.0
LAG_S = 0.2  # first-order lag T [s]
DELAY_S = 0.08  # transport delay [s], 80 samples at 1 kHz


def _lag_and_delay(u: np.ndarray) -> np.ndarray:
    """y = e^{-s DELAY} / (1 + s LAG) u, discretized by scipy (bilinear) and an integer shift."""
    b, a, _ = signal.cont2discrete(([1.0], [LAG_S, 1.0]), 1.0 / FS, method="bilinear")
    lagged = signal.lfilter(np.ravel(b), np.ravel(a), u)
    shift = int(round(DELAY_S * FS))
    return np.concatenate((np.zeros(shift), lagged[:-shift]))


def _analytic(f: np.ndarray) -> np.ndarray:
    _, h = signal.freqs([1.0], [LAG_S, 1.0], worN=2.0 * np.pi * f)
    return h * np.exp(-2j * np.pi * f * DELAY_S)


def test_first_order_lag_and_delay_recovered():
    rng = np.random.default_rng(3)
    n = int(300 * FS)
    t = np.arange(n) / FS
    u = rng.standard_normal(n)
    y = _lag_and_delay(u) + 0.02 * rng.standard_normal(n)  # a little measurement noise
    r = chain_response(t, u, y, max_hz=10.0)
    ok = r.identified
    # white input: every bin up to 10 Hz is excited and coherent
    assert ok.sum() == ok.size and ok.size >= 90
    h = _analytic(r.freq_hz)
    # Welch's random error (Bendat & Piersol): sigma ≈ sqrt(1-γ²)/(|γ| sqrt(2 n_d)), relative for
    # |H| and in radians for the phase, n_d = 59 half-overlapping 10 s segments; bound 4 sigma
    # plus 1 % (0.6°) for the bias of a 0.08 s delay inside a 10 s Hann segment
    sigma = np.sqrt(1 - r.coherence) / (np.sqrt(r.coherence) * np.sqrt(2 * 59))
    rel = np.abs(r.gain / np.abs(h) - 1)
    assert (rel <= 4 * sigma + 0.01).all(), rel.max()
    dphi = np.radians(r.phase_deg) - np.unwrap(np.angle(h))
    assert (np.abs(dphi) <= 4 * sigma + 0.01).all(), np.abs(dphi).max()
    assert np.median(rel) < 0.02
    # group delay of the chain, DELAY + LAG/(1 + (ωLAG)²), averaged over the band with the
    # estimator's own weights, lies between DELAY (high f) and DELAY + LAG (DC)
    omega = 2 * np.pi * r.freq_hz
    group = DELAY_S + LAG_S / (1 + (omega * LAG_S) ** 2)
    assert group.min() < r.latency_phase_s < group.max()
    # the straight-line fit of the analytic phase over the same bins: within 5 ms of it
    w = np.clip(r.coherence, 0, 0.999)
    w = w / (1 - w)
    slope = np.polyfit(omega, np.unwrap(np.angle(h)), 1, w=np.sqrt(w))[0]
    assert r.latency_phase_s == pytest.approx(-slope, abs=0.005)
    # white input: the cross-correlation peaks where the impulse response does, at the delay
    # (10 ms resolution at the 100 Hz analysis rate, parabola-refined; 8 ms bound)
    assert r.latency_xcorr_s == pytest.approx(DELAY_S, abs=0.008)
    assert r.xcorr_peak > 0


def test_no_excitation_above_a_frequency_reports_nothing_there():
    rng = np.random.default_rng(4)
    n = int(300 * FS)
    t = np.arange(n) / FS
    # input with nothing above ~2 Hz: order-10 Butterworth at 2 Hz (−35 dB by 3 Hz)
    sos = signal.butter(10, 2.0, fs=FS, output="sos")
    u = signal.sosfilt(sos, rng.standard_normal(n))
    y = _lag_and_delay(u)  # noise-free: the coherence alone would stay ~1 everywhere
    r = chain_response(t, u, y, max_hz=10.0, excitation_db=30.0)
    above = r.freq_hz > 3.0
    assert not r.identified[above].any()
    assert np.isnan(r.gain[above]).all() and np.isnan(r.phase_deg[above]).all()
    below = r.freq_hz < 1.5
    assert r.identified[below].all()
    np.testing.assert_allclose(r.gain[below], np.abs(_analytic(r.freq_hz[below])), rtol=0.05)
    assert r.band_hz[1] <= 3.0
    js = r.to_json()
    assert js["gain"][-1] is None and js["identified_bins"] == int(r.identified.sum())


def test_output_unrelated_to_input_is_not_identified():
    rng = np.random.default_rng(5)
    n = int(120 * FS)
    t = np.arange(n) / FS
    r = chain_response(t, rng.standard_normal(n), rng.standard_normal(n))
    # 23 averages of independent noise: E[γ²] ≈ 1/23; a bin above 0.6 has odds far below 1e-6
    assert not r.identified.any()
    assert np.isnan(r.latency_phase_s)


def test_inverting_chain_has_negative_xcorr_peak_and_half_turn_phase():
    rng = np.random.default_rng(6)
    n = int(120 * FS)
    t = np.arange(n) / FS
    u = rng.standard_normal(n)
    r = chain_response(t, u, -2.0 * u)
    assert r.xcorr_peak == pytest.approx(-1.0, abs=1e-6)
    assert r.latency_xcorr_s == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(r.gain, 2.0, rtol=1e-6)
    np.testing.assert_allclose(np.abs(r.phase_deg), 180.0, atol=1e-4)
    assert r.latency_phase_s == pytest.approx(0.0, abs=1e-6)


def test_bad_input_is_named():
    t = np.arange(100) / FS
    u = np.ones(100)
    u[7] = np.nan
    with pytest.raises(ModelInputError, match="u is not finite at sample 7"):
        chain_response(t, u, np.ones(100))
    with pytest.raises(ModelInputError, match="y has shape"):
        chain_response(t, np.ones(100), np.ones(99))


@pytest.mark.parametrize("nperseg", [64, 101, 1000])
def test_shared_welch_spectra_equal_scipy(nperseg: int):
    """The segment FFTs are shared between chains; the spectra are scipy's welch and csd."""
    from reports.response import _Welch

    rng = np.random.default_rng(nperseg)
    u = rng.standard_normal(12_345) + 3.0  # a mean, removed per segment like scipy's detrend
    y = np.convolve(u, [0.5, 0.3, 0.2], mode="same") + rng.standard_normal(u.size)
    kw = {"fs": 100.0, "nperseg": nperseg, "window": "hann", "detrend": "constant"}
    w = _Welch(100.0, nperseg)
    f, puu = signal.welch(u, **kw)
    _, pyy = signal.welch(y, **kw)
    _, puy = signal.csd(u, y, **kw)
    np.testing.assert_allclose(w.freq, f, rtol=1e-15)
    np.testing.assert_allclose(w.auto("u", u), puu, rtol=1e-10)
    np.testing.assert_allclose(w.auto("y", y), pyy, rtol=1e-10)
    np.testing.assert_allclose(w.cross("u", u, "y", y), puy, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("k0, nk", [(-7, 15), (0, 1), (95, 12), (-130, 40)])
def test_lag_dots_equal_numpy_correlate(k0: int, nk: int):
    from reports.response import _lag_dots

    rng = np.random.default_rng(nk)
    u, y = rng.standard_normal(120), rng.standard_normal(120)
    full = np.correlate(y, u, mode="full")  # index n-1 + k: sum_i u[i] y[i + k]
    expected = [full[u.size - 1 + k] if abs(k) < u.size else 0.0 for k in range(k0, k0 + nk)]
    np.testing.assert_allclose(_lag_dots(u, y, k0, nk), expected, rtol=1e-12, atol=1e-12)
