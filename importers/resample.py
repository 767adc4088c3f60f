"""Aligning channels of different rates onto one uniform clock.

Method (also written into the session metadata): each channel is checked (finite, strictly
increasing time), then

* downsampled channels (nominal source rate above 1.05 x the target rate) are first low-pass
  filtered at 0.4 x the target rate by a zero-phase 4th-order Butterworth filter
  (``scipy.signal.sosfiltfilt``, designed at the channel's nominal rate) so that content above
  the new Nyquist frequency does not alias;
* every channel is then linearly interpolated (``numpy.interp``) onto
  ``t = t0 + k / rate_hz``, over the time span all channels share; integer channels (``lap``)
  take the last sample at or before each instant instead.

A gap is an interval between two samples longer than both ``max_gap_s`` and 1.5 x the
channel's nominal interval (a 10 Hz channel is not "gappy" at 0.1 s). Gaps are refused unless
``allow_gaps``; allowed gaps are bridged by the same interpolation and listed in the metadata.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from importers.limits import gib, memory_budget_bytes
from replay.errors import ConfigError, SessionError

ANTI_ALIAS_ORDER = 4
ANTI_ALIAS_FRACTION = 0.4  # of the target rate: below the new Nyquist (0.5) with margin
DOWNSAMPLE_MARGIN = 1.05
GAP_FACTOR = 1.5
METHOD = (
    "linear interpolation (numpy.interp) onto a uniform clock over the common time span; "
    "channels sampled faster than the target are first low-pass filtered by a zero-phase "
    f"order-{ANTI_ALIAS_ORDER} Butterworth (scipy.signal.sosfiltfilt) at "
    f"{ANTI_ALIAS_FRACTION} x rate_hz; integer channels use the previous sample"
)


@dataclass
class Track:
    """One channel before resampling: its times [s], values (SI) and where it came from."""

    name: str
    t: np.ndarray
    values: np.ndarray
    origin: str
    integer: bool = False


@dataclass
class Resampled:
    t: np.ndarray
    columns: dict[str, np.ndarray]
    info: dict[str, Any] = field(default_factory=dict)
    gaps: list[dict[str, Any]] = field(default_factory=list)


def check_track(track: Track, where: str) -> None:
    """Time finite and strictly increasing, values finite; errors name the first bad sample."""
    t, v = track.t, track.values
    label = f"{where}: channel {track.name} ({track.origin})"
    if t.size != v.size:
        raise SessionError(f"{label}: {t.size} timestamps but {v.size} values")
    if t.size < 2:
        raise SessionError(f"{label}: {t.size} sample(s); at least 2 are needed")
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        i = int(bad_t[0])
        raise SessionError(f"{label}: timestamp {i} is not finite ({float(t[i])!r})")
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0]) + 1
        raise SessionError(
            f"{label}: time goes backwards at sample {i} (t[{i - 1}] = {t[i - 1]:.9f} s, "
            f"t[{i}] = {t[i]:.9f} s); {back.size} such step(s) (a mapping's [time] "
            'repair = "drop" drops them)'
        )
    dup = np.flatnonzero(dt == 0)
    if dup.size:
        i = int(dup[0]) + 1
        raise SessionError(
            f"{label}: duplicate timestamp at sample {i} (t[{i - 1}] = t[{i}] = {t[i]:.9f} s); "
            f'{dup.size} duplicate(s) (a mapping\'s [time] repair = "drop" drops them)'
        )
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        i = int(bad[0])
        raise SessionError(
            f"{label}: value {float(v[i])!r} at sample {i} (t = {t[i]:.6f} s); "
            f"{bad.size} non-finite sample(s) in all"
        )


def nominal_interval(t: np.ndarray) -> float:
    """Median sampling interval [s] (robust to a few gaps)."""
    step = max(1, t.size // 200_000)  # the median of a subsample is plenty
    return float(np.median(np.diff(t[::step]))) / step if step > 1 else float(np.median(np.diff(t)))


def find_gaps(track: Track, max_gap_s: float) -> list[dict[str, Any]]:
    dt = np.diff(track.t)
    limit = max(max_gap_s, GAP_FACTOR * nominal_interval(track.t))
    idx = np.flatnonzero(dt > limit)
    return [
        {
            "channel": track.name,
            "source": track.origin,
            "sample": int(i) + 1,
            "start_s": float(track.t[i]),
            "end_s": float(track.t[i + 1]),
            "duration_s": float(dt[i]),
        }
        for i in idx
    ]


def _check_memory(n: float, n_tracks: int, rate_hz: float, span_s: float, where: str) -> None:
    """Refuse a clock whose columns cannot fit in memory before numpy is asked for them."""
    # the grid, its offsets and one column per channel, float64
    need = float(n) * 8.0 * (n_tracks + 2)
    budget = memory_budget_bytes()
    if need > budget:
        raise ConfigError(
            f"{where}: rate_hz = {rate_hz:g} Hz over the session's {span_s:.6g} s is {n:.3g} "
            f"samples per channel, {gib(need)} for {n_tracks} channel(s): more than the memory "
            f"budget of {gib(budget)}; lower --rate / [session] rate_hz"
        )


def resample(
    tracks: list[Track],
    rate_hz: float,
    *,
    max_gap_s: float = 0.05,
    allow_gaps: bool = False,
    where: str = "",
) -> Resampled:
    """Resample ``tracks`` onto one uniform clock at ``rate_hz`` [Hz], starting at t = 0.

    The output clock spans the interval every track covers; ``info`` holds the method, the
    absolute start, and per channel its nominal source rate and what was done.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise SessionError(f"rate_hz must be a positive number, not {rate_hz!r}")
    if not tracks:
        raise SessionError(f"{where}: no channels to resample")
    gaps: list[dict[str, Any]] = []
    for tr in tracks:
        check_track(tr, where)
        gaps += find_gaps(tr, max_gap_s)
    if gaps and not allow_gaps:
        g = gaps[0]
        raise SessionError(
            f"{where}: channel {g['channel']} ({g['source']}) has a gap of {g['duration_s']:.4f} s "
            f"at sample {g['sample']} (t = {g['start_s']:.6f} .. {g['end_s']:.6f} s), longer than "
            f"max_gap_s = {max_gap_s} s; {len(gaps)} gap(s) in all (allow_gaps=True / "
            "--allow-gaps bridges them by interpolation)"
        )
    if gaps:
        warnings.warn(
            f"{where}: {len(gaps)} gap(s) longer than {max_gap_s} s bridged by interpolation "
            "(listed in the session metadata)",
            stacklevel=3,
        )
    start = max(float(tr.t[0]) for tr in tracks)
    stop = min(float(tr.t[-1]) for tr in tracks)
    if stop <= start:
        spans = "; ".join(f"{tr.name}: {tr.t[0]:.3f}..{tr.t[-1]:.3f} s" for tr in tracks)
        raise SessionError(f"{where}: the channels share no common time span ({spans})")
    n_float = np.floor((stop - start) * rate_hz * (1 + 1e-12)) + 1
    _check_memory(n_float, len(tracks), rate_hz, stop - start, where)
    n = int(n_float)
    rel = np.arange(n, dtype=np.float64) / rate_hz
    grid = start + rel
    columns: dict[str, np.ndarray] = {}
    per_channel: dict[str, Any] = {}
    for tr in tracks:
        dt = nominal_interval(tr.t)
        src_rate = 1.0 / dt
        action: str
        if tr.integer:
            idx = np.searchsorted(tr.t, grid, side="right") - 1
            columns[tr.name] = tr.values[np.clip(idx, 0, tr.t.size - 1)]
            action = "previous sample"
        else:
            values = tr.values
            if src_rate > DOWNSAMPLE_MARGIN * rate_hz:
                from scipy import signal  # imported here: importers loads without scipy

                sos = signal.butter(
                    ANTI_ALIAS_ORDER, ANTI_ALIAS_FRACTION * rate_hz, fs=src_rate, output="sos"
                )
                values = signal.sosfiltfilt(sos, values)
                action = "anti-alias low-pass, linear interpolation (downsampled)"
            elif src_rate < rate_hz / DOWNSAMPLE_MARGIN:
                action = "linear interpolation (upsampled)"
            else:
                action = "linear interpolation (same rate)"
            columns[tr.name] = np.interp(grid, tr.t, values)
        per_channel[tr.name] = {
            "source": tr.origin,
            "source_rate_hz": round(src_rate, 6),
            "samples": int(tr.t.size),
            "action": action,
        }
    info = {
        "rate_hz": rate_hz,
        "method": METHOD,
        "start_s": start,
        "trimmed_s": {tr.name: [start - float(tr.t[0]), float(tr.t[-1]) - stop] for tr in tracks},
        "channels": per_channel,
        "max_gap_s": max_gap_s,
        "samples": n,
    }
    return Resampled(t=rel, columns=columns, info=info, gaps=gaps)
