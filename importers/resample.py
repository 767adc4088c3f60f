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

The interpolation runs compiled (one forward sweep per source clock finds every instant's
sample, shared by the fields of a topic; then one pass per channel, on two threads) and gives
``numpy.interp``'s values bit for bit: the same expressions in the same order (tested).

A gap is an interval between two samples longer than both ``max_gap_s`` and 1.5 x the
channel's nominal interval (a 10 Hz channel is not "gappy" at 0.1 s). Gaps are refused unless
``allow_gaps``; allowed gaps are bridged by the same interpolation and listed in the metadata.
"""

from __future__ import annotations

import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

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


def check_track(track: Track, where: str, clock_checked: bool = False) -> None:
    """Time finite and strictly increasing, values finite; errors name the first bad sample.

    Parameters
    ----------
    track : Track
        The channel: times [s] and values (SI units).
    where : str
        The file (and topic) the channel came from, for the error message.
    clock_checked : bool
        The track's time vector is one already checked for another track (the fields of one
        topic share it), so only the values are checked.

    Raises
    ------
    SessionError
        Lengths differ, fewer than 2 samples, a non-finite or non-increasing time, or a
        non-finite value; the message names the channel, the sample and its time.
    """
    t, v = track.t, track.values
    label = f"{where}: channel {track.name} ({track.origin})"
    if t.size != v.size:
        raise SessionError(f"{label}: {t.size} timestamps but {v.size} values")
    if t.size < 2:
        raise SessionError(f"{label}: {t.size} sample(s); at least 2 are needed")
    if not clock_checked:
        _check_clock(t, label)
    if bool(np.isfinite(v).all()):
        return
    bad = np.flatnonzero(~np.isfinite(v))
    i = int(bad[0])
    raise SessionError(
        f"{label}: value {float(v[i])!r} at sample {i} (t = {t[i]:.6f} s); "
        f"{bad.size} non-finite sample(s) in all"
    )


def _check_clock(t: np.ndarray, label: str) -> None:
    """Time finite and strictly increasing [s]; errors name the first bad sample."""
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


def nominal_interval(t: np.ndarray) -> float:
    """Median sampling interval [s] (robust to a few gaps).

    Parameters
    ----------
    t : array
        Sample times [s], increasing (at least 2).

    Returns
    -------
    float
        The median step [s]; above 200 000 samples, of an evenly spaced subsample (divided by
        its stride), which is plenty for a median.

    Examples
    --------
    >>> round(nominal_interval(np.array([0.0, 0.01, 0.02, 0.5, 0.51])), 9)  # one gap of 0.48 s
    0.01
    """
    step = max(1, t.size // 200_000)  # the median of a subsample is plenty
    return float(np.median(np.diff(t[::step]))) / step if step > 1 else float(np.median(np.diff(t)))


def find_gaps(
    track: Track, max_gap_s: float, interval_s: float | None = None
) -> list[dict[str, Any]]:
    """Gaps of a track: steps longer than ``max_gap_s`` and 1.5 x its nominal interval.

    Parameters
    ----------
    track : Track
        The channel: times [s] and values.
    max_gap_s : float
        The longest step that is not a gap [s] (a step must exceed this and 1.5 x the
        nominal interval).
    interval_s : float, optional
        The track's nominal interval [s] (computed by :func:`nominal_interval` when not
        given; the fields of one topic share it).

    Returns
    -------
    list of dict
        One per gap: ``channel``, ``source``, ``sample`` (index of the sample after the gap),
        ``start_s``, ``end_s`` and ``duration_s`` [s].
    """
    dt = np.diff(track.t)
    nominal = nominal_interval(track.t) if interval_s is None else interval_s
    limit = max(max_gap_s, GAP_FACTOR * nominal)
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


@njit(cache=True, nogil=True)
def _grid_index(t: np.ndarray, start: float, rate_hz: float, n: int) -> np.ndarray:
    """For each instant ``start + k / rate_hz`` (k < n) of the uniform clock, the last sample
    ``j`` with ``t[j] <= instant`` (``t`` strictly increasing, ``t[0] <= start``; past the end,
    the last sample). One forward sweep: the clock is sorted."""
    m = t.size
    out = np.empty(n, dtype=np.int64)
    j = 0
    for k in range(n):
        x = start + k / rate_hz
        while j + 1 < m and t[j + 1] <= x:
            j += 1
        out[k] = j
    return out


@njit(cache=True, nogil=True)
def _interp_uniform(
    t: np.ndarray, v: np.ndarray, start: float, rate_hz: float, index: np.ndarray
) -> np.ndarray:
    """``numpy.interp(start + arange(n) / rate_hz, t, v)`` bit for bit, with the sample index of
    every instant given (:func:`_grid_index`, shared by the channels of one clock).

    The same arithmetic as numpy's ``arr_interp``: the last sample at or past the end, the
    sample itself on an exact hit, else ``slope * (x - t[j]) + v[j]`` with ``slope = (v[j+1] -
    v[j]) / (t[j+1] - t[j])`` (and numpy's retry from the right when that is NaN).
    """
    n = index.size
    last = t.size - 1
    out = np.empty(n, dtype=np.float64)
    for k in range(n):
        x = start + k / rate_hz
        j = index[k]
        if j >= last or t[j] == x:
            out[k] = v[j]
            continue
        slope = (v[j + 1] - v[j]) / (t[j + 1] - t[j])
        r = slope * (x - t[j]) + v[j]
        if np.isnan(r):
            r = slope * (x - t[j + 1]) + v[j + 1]
            if np.isnan(r) and v[j] == v[j + 1]:
                r = v[j]
        out[k] = r
    return out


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

    The output clock spans the interval every track covers; each channel is linearly
    interpolated onto it (bit for bit as ``numpy.interp``; integer channels take the
    previous sample).

    Parameters
    ----------
    tracks : list of Track
        The channels, each on its own clock [s] (fields of one topic share one time array).
    rate_hz : float
        The output rate [Hz], positive.
    max_gap_s : float
        The longest source step that is not a gap [s] (see :func:`find_gaps`).
    allow_gaps : bool
        Bridge gaps by interpolation with a warning instead of refusing the session.
    where : str
        The file the channels came from, for messages.

    Returns
    -------
    Resampled
        The clock ``t`` [s] from 0, the columns by channel name, ``info`` (the method, the
        absolute start, and per channel its nominal source rate and what was done) and the
        gaps found.

    Raises
    ------
    SessionError
        A bad rate, no channels, a bad track (:func:`check_track`), gaps when
        ``allow_gaps`` is false, or channels sharing no common time span.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise SessionError(f"rate_hz must be a positive number, not {rate_hz!r}")
    if not tracks:
        raise SessionError(f"{where}: no channels to resample")
    gaps: list[dict[str, Any]] = []
    # the fields of one topic share their time vector: its checks, nominal interval and
    # sample index on the new clock are computed once
    interval: dict[int, float] = {}
    for tr in tracks:
        shared = id(tr.t) in interval
        check_track(tr, where, clock_checked=shared)
        if not shared:
            interval[id(tr.t)] = nominal_interval(tr.t)
        gaps += find_gaps(tr, max_gap_s, interval[id(tr.t)])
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
    per_channel: dict[str, Any] = {}
    actions: dict[str, str] = {}
    # two threads: the numba kernels, sosfiltfilt and searchsorted release the GIL
    with ThreadPoolExecutor(max_workers=2) as pool:
        clocks = {id(tr.t): np.ascontiguousarray(tr.t, dtype=np.float64) for tr in tracks}
        index = {key: pool.submit(_grid_index, t, start, rate_hz, n) for key, t in clocks.items()}
        at = {key: fut.result() for key, fut in index.items()}
        futures = {}
        for tr in tracks:
            src_rate = 1.0 / interval[id(tr.t)]
            if tr.integer:
                futures[tr.name] = pool.submit(_previous_sample, tr, start, rel)
                actions[tr.name] = "previous sample"
            else:
                if src_rate > DOWNSAMPLE_MARGIN * rate_hz:
                    actions[tr.name] = "anti-alias low-pass, linear interpolation (downsampled)"
                elif src_rate < rate_hz / DOWNSAMPLE_MARGIN:
                    actions[tr.name] = "linear interpolation (upsampled)"
                else:
                    actions[tr.name] = "linear interpolation (same rate)"
                futures[tr.name] = pool.submit(
                    _interpolate, tr, clocks[id(tr.t)], src_rate, rate_hz, start, at[id(tr.t)]
                )
            per_channel[tr.name] = {
                "source": tr.origin,
                "source_rate_hz": round(src_rate, 6),
                "samples": int(tr.t.size),
                "action": actions[tr.name],
            }
        columns = {name: fut.result() for name, fut in futures.items()}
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


def _previous_sample(tr: Track, start: float, rel: np.ndarray) -> np.ndarray:
    """An integer channel on the clock: the last sample at or before each instant."""
    idx = np.searchsorted(tr.t, start + rel, side="right") - 1
    return tr.values[np.clip(idx, 0, tr.t.size - 1)]


def _interpolate(
    tr: Track, t: np.ndarray, src_rate: float, rate_hz: float, start: float, index: np.ndarray
) -> np.ndarray:
    """A channel on the clock: anti-alias filtered first when downsampled, then linearly
    interpolated (``t``: its times as float64 [s]; ``index``: the clock's
    :func:`_grid_index`)."""
    values = tr.values
    if src_rate > DOWNSAMPLE_MARGIN * rate_hz:
        from scipy import signal  # imported here: importers loads without scipy

        sos = signal.butter(
            ANTI_ALIAS_ORDER, ANTI_ALIAS_FRACTION * rate_hz, fs=src_rate, output="sos"
        )
        values = signal.sosfiltfilt(sos, values)
    return _interp_uniform(t, np.ascontiguousarray(values, dtype=np.float64), start, rate_hz, index)
