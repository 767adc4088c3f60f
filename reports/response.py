"""Frequency response of a cueing chain identified from the log (gain, phase, latency).

Motion-cueing research judges a cueing chain by its frequency response (the "objective motion
cueing test" of flight simulators). A log is not a test signal, but a session excites the chain
over some band; there the response can be estimated from the signals themselves:

* ``H(f) = P_uy(f) / P_uu(f)`` from Welch cross- and auto-spectra (``scipy.signal.csd``,
  ``scipy.signal.welch``: Hann segments of ``segment_s``, 50 % overlap, mean removed per
  segment), gain ``|H|`` and phase ``arg H``;
* the coherence ``γ²(f) = |P_uy|² / (P_uu P_yy)`` says how much of the output is linearly
  explained by the input at that frequency (1: all of it; noise, nonlinearity and missing
  excitation lower it).

A frequency counts as **identified** only where both hold: the input is excited there (its PSD
within ``excitation_db`` of its largest value below ``max_hz``; a deterministic chain keeps a
coherence near 1 even where the input holds nothing but round-off, so coherence alone would
report noise) and ``γ² >= coherence_min``. The default 0.6 is the acceptance level of
frequency-domain system identification in flight testing (Tischler & Remple, *Aircraft and
Rotorcraft System Identification*): below it the random error of the gain exceeds about 20 %.
Elsewhere gain and phase are NaN: the session holds too little excitation to say.

Two effective latencies:

* from the phase slope: a weighted least-squares line ``phase(ω) ≈ φ0 - τ ω`` over the widest
  contiguous identified band (weights ``γ²/(1-γ²)``, the inverse variance of the phase
  estimate); ``τ`` is the band's group delay (for a delay ``T_d`` behind a first-order lag ``T``
  it lies between ``T_d`` and ``T_d + T``);
* from the cross-correlation: the lag of the largest ``|ρ|`` of the normalised
  cross-correlation of ``u`` and ``y`` within ``±max_lag_s`` (parabolic sub-sample
  refinement; positive: ``y`` is late), which the low frequencies of a session dominate.

Both signals are first low-passed by the same zero-phase filter and decimated to about
``ANALYSIS_RATE_HZ`` (a filter applied to both sides of ``H = Y/U`` cancels; spectra up to
``max_hz`` stay intact), which keeps an hour-long session fast.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from scipy import signal

from replay.errors import ModelInputError

__all__ = ["ANALYSIS_RATE_HZ", "ChainResponse", "chain_response", "chain_responses"]

ANALYSIS_RATE_HZ = 100.0
"""Rate [Hz] the signals are decimated to before the spectra (at least 4× ``max_hz``)."""

_MIN_SEGMENTS = 5  # Welch averages at least this many segments, else coherence is meaningless
_MIN_BAND_BINS = 3  # a phase slope needs at least this many identified bins in a row


@dataclass(frozen=True)
class ChainResponse:
    """An identified frequency response (arrays over the Welch frequencies up to ``max_hz``).

    Attributes
    ----------
    freq_hz : array
        Frequencies [Hz] (DC excluded).
    gain : array
        ``|H|`` [output unit per input unit]; NaN where not identified.
    phase_deg : array
        ``arg H`` [deg], unwrapped over each identified band; NaN where not identified.
    coherence : array
        ``γ²`` [1] at every frequency.
    excited : bool array
        The input PSD is within ``excitation_db`` of its largest value.
    identified : bool array
        ``excited`` and ``coherence >= coherence_min``.
    latency_phase_s : float
        Group delay from the phase slope [s]; NaN without a band of 3 identified bins.
    latency_xcorr_s : float
        Lag of the peak ``|ρ|`` of the cross-correlation [s]; NaN for a constant signal.
    xcorr_peak : float
        That ``ρ`` (signed: negative for an inverting chain).
    band_hz : tuple of float
        Lowest and highest identified frequency [Hz]; NaN when none is.
    slope_band_hz : tuple of float
        The band of the phase-slope fit [Hz].
    settings : dict
        The parameters of the estimate (segment, rates, thresholds).
    """

    freq_hz: np.ndarray
    gain: np.ndarray
    phase_deg: np.ndarray
    coherence: np.ndarray
    excited: np.ndarray
    identified: np.ndarray
    latency_phase_s: float
    latency_xcorr_s: float
    xcorr_peak: float
    band_hz: tuple[float, float]
    slope_band_hz: tuple[float, float]
    settings: dict[str, float] = field(default_factory=dict)

    def to_json(self, digits: int = 5) -> dict[str, Any]:
        """JSON-ready figures (NaN as None; gain, phase and coherence rounded)."""

        def arr(a: np.ndarray) -> list[float | None]:
            return [None if not math.isfinite(v) else float(f"{v:.{digits}g}") for v in a]

        def num(v: float) -> float | None:
            return None if not math.isfinite(v) else float(f"{v:.{digits}g}")

        return {
            "freq_hz": arr(self.freq_hz),
            "gain": arr(self.gain),
            "phase_deg": arr(self.phase_deg),
            "coherence": arr(self.coherence),
            "latency_phase_s": num(self.latency_phase_s),
            "latency_xcorr_s": num(self.latency_xcorr_s),
            "xcorr_peak": num(self.xcorr_peak),
            "band_hz": [num(self.band_hz[0]), num(self.band_hz[1])],
            "slope_band_hz": [num(self.slope_band_hz[0]), num(self.slope_band_hz[1])],
            "identified_bins": int(np.count_nonzero(self.identified)),
            "settings": dict(self.settings),
        }


def _decimation(fs: float, rate_hz: float) -> int:
    q = max(1, int(round(fs / rate_hz)))
    if q > 1 and fs / q < 0.9 * rate_hz:  # never analyse below the rate asked for
        q -= 1
    return q


def _decimate(x: np.ndarray, q: int) -> np.ndarray:
    # polyphase FIR (linear phase, centred): the same filter on every signal cancels in Y/U
    return x if q <= 1 else np.asarray(signal.resample_poly(x, 1, q), dtype=np.float64)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    # einsum's own loop: BLAS threads spin on a busy machine for these single dot products
    return float(np.einsum("i,i->", a, b))


@numba.njit(cache=True, nogil=True)
def _lag_dots(u: np.ndarray, y: np.ndarray, k0: int, nk: int) -> np.ndarray:
    """``sum_i u[i] y[i + k]`` for ``k = k0 .. k0 + nk - 1``, streaming the data once."""
    n = u.size
    out = np.zeros(nk)
    # samples where every lag stays inside y: one pass, all lags together
    lo = min(max(0, -k0), n)
    hi = max(lo, min(n, n - (k0 + nk - 1)))
    for i in range(lo, hi):
        ui = u[i]
        base = i + k0
        for j in range(nk):
            out[j] += ui * y[base + j]
    # the ends, lag by lag
    for j in range(nk):
        k = k0 + j
        for i in range(max(0, -k), min(lo, n, n - k)):
            out[j] += u[i] * y[i + k]
        for i in range(max(hi, 0, -k), min(n, n - k)):
            out[j] += u[i] * y[i + k]
    return out


def _parabola(rho: np.ndarray, j: int) -> float:
    if 0 < j < rho.size - 1:
        a, b, c = np.abs(rho[j - 1 : j + 2])
        denom = a - 2.0 * b + c
        if denom < 0:
            return float(0.5 * (a - c) / denom)
    return 0.0


def _xcorr_latency(
    u: np.ndarray, y: np.ndarray, fs: float, ud: np.ndarray, yd: np.ndarray, fs_d: float,
    max_lag_s: float, norm_f: float,
) -> tuple[float, float]:  # fmt: skip
    """Peak |ρ| lag: found on the decimated pair, refined on the full-rate one near it.

    ``norm_f``: ``sqrt(|u|² |y|²)`` of the full-rate (mean-free) pair, computed once per signal.
    """
    uc = ud - ud.mean()
    yc = yd - yd.mean()
    norm = math.sqrt(_dot(uc, uc) * _dot(yc, yc))
    if norm == 0.0:
        return math.nan, math.nan
    max_lag = max(1, min(int(round(max_lag_s * fs_d)), ud.size - 1))
    full = signal.correlate(yc, uc, mode="full", method="fft") / norm  # index n-1: lag 0
    mid = ud.size - 1
    rho = full[mid - max_lag : mid + max_lag + 1]
    j = int(np.argmax(np.abs(rho)))
    coarse = (j - max_lag + _parabola(rho, j)) / fs_d
    if fs_d == fs:
        return coarse, float(rho[j])
    # a few direct dot products at the full rate around the coarse peak (the decimated grid
    # is 10 ms coarse and the parabola is biased on a one-sided impulse response)
    uf, yf = u, y  # mean-free already (chain_responses)
    q = int(round(fs / fs_d))
    centre = int(round(coarse * fs))
    lags = np.arange(centre - q // 2 - 2, centre + q // 2 + 3)
    lags = lags[np.abs(lags) < u.size]
    rho_f = _lag_dots(uf, yf, int(lags[0]), int(lags.size)) / norm_f
    jf = int(np.argmax(np.abs(rho_f)))
    return (lags[jf] + _parabola(rho_f, jf)) / fs, float(rho_f[jf])


class _Welch:
    """Welch spectra exactly as ``scipy.signal.welch``/``csd`` compute them (Hann window,
    ``nperseg // 2`` overlap, mean removed per segment, density scaling, one-sided), with each
    signal's segment FFTs taken once and shared by every chain it is in (scipy would redo them
    per call, segment by segment: most of the time of an hour-long run). The tests check the
    figures against ``scipy.signal.welch`` and ``csd``."""

    def __init__(self, fs: float, nperseg: int) -> None:
        self.nperseg = nperseg
        self.step = nperseg - nperseg // 2
        self.window = signal.get_window("hann", nperseg)
        self.scale = 1.0 / (fs * float(self.window @ self.window))
        self.freq = np.fft.rfftfreq(nperseg, 1.0 / fs)
        self._fft: dict[str, np.ndarray] = {}
        self._auto: dict[str, np.ndarray] = {}

    def _segments(self, name: str, x: np.ndarray) -> np.ndarray:
        if name not in self._fft:
            seg = np.lib.stride_tricks.sliding_window_view(x, self.nperseg)[:: self.step]
            seg = (seg - seg.mean(axis=1, keepdims=True)) * self.window
            self._fft[name] = np.fft.rfft(seg, axis=1)
        return self._fft[name]

    def _one_sided(self, p: np.ndarray) -> np.ndarray:
        p = p * self.scale
        if self.nperseg % 2:
            p[1:] *= 2.0
        else:
            p[1:-1] *= 2.0
        return p

    def auto(self, name: str, x: np.ndarray) -> np.ndarray:
        if name not in self._auto:
            spec = self._segments(name, x)
            self._auto[name] = self._one_sided(np.mean(spec.real**2 + spec.imag**2, axis=0))
        return self._auto[name]

    def cross(self, u_name: str, u: np.ndarray, y_name: str, y: np.ndarray) -> np.ndarray:
        su = self._segments(u_name, u)
        sy = self._segments(y_name, y)
        return self._one_sided(np.mean(np.conj(su) * sy, axis=0))


def _check(t: np.ndarray, name: str, x: Any) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != t.shape:
        raise ModelInputError(
            f"chain_response: {name} has shape {arr.shape}, expected {t.shape} like t"
        )
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ModelInputError(
            f"chain_response: {name} is not finite at sample {int(bad[0])} (t = {t[bad[0]]} s)"
        )
    return arr


def chain_response(
    t: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    *,
    segment_s: float = 10.0,
    coherence_min: float = 0.6,
    excitation_db: float = 30.0,
    max_hz: float = 10.0,
    max_lag_s: float = 1.0,
) -> ChainResponse:
    """Gain, phase, coherence and latency of the chain ``u → y`` from sampled signals.

    Parameters
    ----------
    t : array
        Time [s], uniform.
    u, y : arrays
        Input and output of the chain, the length of ``t`` [any units; the gain is in output
        units per input unit].
    segment_s : float
        Welch segment length [s] (frequency resolution ``1/segment_s``); shortened so that at
        least five segments are averaged.
    coherence_min : float
        Identified where ``γ² >= coherence_min`` [1] (and excited).
    excitation_db : float
        Excited where the input PSD is within this many dB of its peak below ``max_hz`` [dB].
    max_hz : float
        Highest frequency reported [Hz].
    max_lag_s : float
        Largest lag of the cross-correlation search [s].

    Returns
    -------
    ChainResponse

    Raises
    ------
    ModelInputError
        Arrays of different lengths, fewer than two samples or non-finite values.
    """
    return chain_responses(
        t,
        {"u": u, "y": y},
        {"u->y": ("u", "y")},
        segment_s=segment_s,
        coherence_min=coherence_min,
        excitation_db=excitation_db,
        max_hz=max_hz,
        max_lag_s=max_lag_s,
    )["u->y"]


def chain_responses(
    t: np.ndarray,
    signals: Mapping[str, np.ndarray],
    pairs: Mapping[str, tuple[str, str]],
    *,
    segment_s: float = 10.0,
    coherence_min: float = 0.6,
    excitation_db: float = 30.0,
    max_hz: float = 10.0,
    max_lag_s: float = 1.0,
) -> dict[str, ChainResponse]:
    """:func:`chain_response` of several chains sharing signals (each decimated once).

    Parameters
    ----------
    t : array
        Time [s], uniform.
    signals : mapping
        Named signals, each the length of ``t``.
    pairs : mapping
        ``name -> (input signal name, output signal name)``.
    segment_s : float
        Welch segment length [s], as :func:`chain_response`.
    coherence_min : float
        Coherence threshold of an identified bin [1].
    excitation_db : float
        Excitation window below the input PSD's peak [dB].
    max_hz : float
        Highest frequency reported [Hz].
    max_lag_s : float
        Largest lag of the cross-correlation search [s].

    Returns
    -------
    dict
        ``name -> ChainResponse`` in the order of ``pairs``.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2:
        raise ModelInputError(f"chain_response: {t.size} sample(s), need at least 2")
    used = list(dict.fromkeys(n for pair in pairs.values() for n in pair))
    inputs = {u for u, _ in pairs.values()}
    fs = float((t.size - 1) / (t[-1] - t[0]))
    q = _decimation(fs, max(ANALYSIS_RATE_HZ, 4.0 * max_hz))
    fs_d = fs / q
    # every estimate removes the mean; full-rate mean-free copies are kept only of the inputs
    # (shared by many chains): an output's is made for its chains and dropped (an hour of
    # seven schemes would otherwise hold another 300 MB)
    means: dict[str, float] = {}
    energy: dict[str, float] = {}
    dec: dict[str, np.ndarray] = {}
    kept: dict[str, np.ndarray] = {}
    for name in used:
        x = _check(t, name, signals[name])
        means[name] = float(x.mean())
        x_c = x - means[name]
        energy[name] = _dot(x_c, x_c)
        dec[name] = _decimate(x_c, q)
        if name in inputs:
            kept[name] = x_c

    def centred(name: str) -> np.ndarray:
        if name in kept:
            return kept[name]
        return np.asarray(signals[name], dtype=np.float64) - means[name]

    n_d = min(x.size for x in dec.values())
    # at least _MIN_SEGMENTS half-overlapping segments
    nperseg = min(int(round(segment_s * fs_d)), int(2 * n_d // (_MIN_SEGMENTS + 1)))
    settings = {
        "segment_s": nperseg / fs_d,
        "analysis_rate_hz": fs_d,
        "coherence_min": coherence_min,
        "excitation_db": excitation_db,
        "max_hz": max_hz,
    }
    welch = _Welch(fs_d, nperseg) if nperseg >= 16 else None

    out: dict[str, ChainResponse] = {}
    for key, (u_name, y_name) in pairs.items():
        lat_x, rho = _xcorr_latency(
            centred(u_name), centred(y_name), fs, dec[u_name], dec[y_name], fs_d, max_lag_s,
            math.sqrt(energy[u_name] * energy[y_name]),
        )  # fmt: skip
        if welch is None:
            empty = np.empty(0)
            out[key] = ChainResponse(
                empty, empty, empty, empty, empty.astype(bool), empty.astype(bool),
                math.nan, lat_x, rho, (math.nan, math.nan), (math.nan, math.nan), settings,
            )  # fmt: skip
            continue
        puu = welch.auto(u_name, dec[u_name])
        pyy = welch.auto(y_name, dec[y_name])
        puy = welch.cross(u_name, dec[u_name], y_name, dec[y_name])  # H = P_uy / P_uu
        out[key] = _estimate(welch.freq, puu, pyy, puy, lat_x, rho, settings)
    return out


def _estimate(
    f: np.ndarray,
    puu: np.ndarray,
    pyy: np.ndarray,
    puy: np.ndarray,
    lat_x: float,
    rho: float,
    settings: dict[str, float],
) -> ChainResponse:
    max_hz = settings["max_hz"]
    keep = (f > 0) & (f <= max_hz)
    f, puu, pyy, puy = f[keep], puu[keep], pyy[keep], puy[keep]
    with np.errstate(invalid="ignore", divide="ignore"):
        coh = np.where(puu * pyy > 0, np.abs(puy) ** 2 / (puu * pyy), 0.0)
        h = puy / puu
    peak = float(puu.max()) if puu.size else 0.0
    floor = peak * 10.0 ** (-settings["excitation_db"] / 10.0)
    excited = (puu > 0) & (puu >= floor) & (peak > 0)
    identified = excited & (coh >= settings["coherence_min"]) & np.isfinite(h)
    gain = np.where(identified, np.abs(h), np.nan)
    phase = np.full(f.shape, np.nan)
    runs = _runs(identified)
    # each identified band is unwrapped from the principal branch at its lowest bin (across a
    # gap the number of turns is unknown)
    for a, b in runs:
        phase[a:b] = np.unwrap(np.angle(h[a:b]))
    latency = math.nan
    slope_band = (math.nan, math.nan)
    if runs:
        a, b = max(runs, key=lambda r: (r[1] - r[0], -r[0]))
        if b - a >= _MIN_BAND_BINS:
            w = np.clip(coh[a:b], 0.0, 0.999)
            w = w / (1.0 - w)
            omega = 2.0 * np.pi * f[a:b]
            design = np.column_stack([np.ones(b - a), omega]) * np.sqrt(w)[:, None]
            coef, *_ = np.linalg.lstsq(design, phase[a:b] * np.sqrt(w), rcond=None)
            latency = float(-coef[1])
            slope_band = (float(f[a]), float(f[b - 1]))
    band = (
        (float(f[identified][0]), float(f[identified][-1]))
        if identified.any()
        else (math.nan, math.nan)
    )
    return ChainResponse(
        freq_hz=f,
        gain=gain,
        phase_deg=np.degrees(phase),
        coherence=coh,
        excited=excited,
        identified=identified,
        latency_phase_s=latency,
        latency_xcorr_s=lat_x,
        xcorr_peak=rho,
        band_hz=band,
        slope_band_hz=slope_band,
        settings=settings,
    )
