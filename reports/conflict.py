"""Platform–seat conflicts: where the seat and the motion platform disagree about the cue.

G-seat studies since the 1970s report that drivers and pilots notice when the seat and the
platform disagree. On common ground the seat's contribution is the delivered contact pressure
``p0_delivered`` and the platform's own cue is the cueing-world trunk pressure ``p'_cu``
(``cueing_p_lat``); both are signed lateral pressures (positive presses the left bladder), so
they can be compared sample by sample. Two kinds of disagreement count, each only where both
pressures are at least ``threshold_pa`` in magnitude (a pressure below it is no cue, so it
cannot contradict anything):

* **opposite**: the two push the driver in opposite directions (signs differ);
* **diverging**: they push the same way but one rises while the other washes out: the
  magnitude of one grows at ``rate_pa_s`` or faster while the other's shrinks at least as
  fast, the rates measured over ``rate_window_s`` (the platform returning to neutral under its
  washout while the seat inflates is the classic case: the vestibular and the tactile channel
  then report opposite trends). The defaults, 2000 Pa/s over 0.5 s, ask for a change of at least
  the 1000 Pa no-cue level in each direction within half a second: a trend that is felt, not
  the few hundred pascals of a trunk breaking away from its friction.

Both tests run on the physical pair (``p0_delivered`` against ``p'_cu``) and on the perceived
pair (W_hp of each: ``y_perceived - cueing_p_lat_perceived`` is exactly W_hp·p0_delivered,
the tactile high-pass being linear); a sample is in conflict when any test says so. Conflicts
shorter than ``min_duration_s`` are dropped (tactile and vestibular onsets take about a tenth of
a second; shorter disagreements are not felt as such). The strength of a conflicting sample is
``min(|seat|, |platform|)`` of the pair in conflict: the pressure that the two sides spend
against each other (opposite), or the smaller of the two contradicting cues (diverging).

Pure functions on NumPy arrays; the thresholds are ``[metrics]`` keys (see
:class:`reports.metrics_config.MetricsConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from replay.errors import ModelInputError

__all__ = ["Conflict", "conflict_intervals", "magnitude_rate", "platform_seat_conflict"]


@dataclass(frozen=True)
class Conflict:
    """Per-sample result of :func:`platform_seat_conflict` (arrays the length of ``t``).

    Attributes
    ----------
    mask : bool array
        In conflict (either kind, either form), after dropping short conflicts.
    opposite : bool array
        Opposite directions (within ``mask``).
    diverging : bool array
        One rises while the other washes out (within ``mask``).
    strength : float array
        ``min(|seat|, |platform|)`` of the pair in conflict [Pa]; 0 outside ``mask``.
    """

    mask: np.ndarray
    opposite: np.ndarray
    diverging: np.ndarray
    strength: np.ndarray


def magnitude_rate(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Rate of change of ``|x|`` [unit of x per s] by a centred difference over ``window_s``.

    ``(|x|[i+h] - |x|[i-h]) / (t[i+h] - t[i-h])`` with ``h = round(window_s / (2 dt))`` (at
    least one sample), one-sided at the ends. The window keeps sample-to-sample noise from
    masquerading as a rising or washing-out cue.

    Parameters
    ----------
    t : array
        Time [s], uniform.
    x : array
        A signed signal [any unit; the rate is in that unit per second].
    window_s : float
        Width of the centred difference [s].

    Returns
    -------
    numpy.ndarray
        ``d|x|/dt`` at every sample [unit of x / s].
    """
    t = np.asarray(t, dtype=np.float64)
    mag = np.abs(np.asarray(x, dtype=np.float64))
    n = t.size
    if n < 2:
        return np.zeros(n)
    dt = float((t[-1] - t[0]) / (n - 1))
    h = min(max(1, int(round(window_s / (2.0 * dt)))), n - 1)
    out = np.empty(n)
    # slices, not fancy indexing: this runs on every sample of an hour, per scheme
    if n > 2 * h:
        out[h : n - h] = (mag[2 * h :] - mag[: n - 2 * h]) / (t[2 * h :] - t[: n - 2 * h])
    head = np.arange(min(h, n))
    tail = np.arange(max(n - h, h), n)
    for idx in (head, tail):
        hi = np.minimum(idx + h, n - 1)
        lo = np.maximum(idx - h, 0)
        out[idx] = (mag[hi] - mag[lo]) / (t[hi] - t[lo])
    return out


@numba.njit(cache=True, nogil=True)
def _pair_kernel(
    t: np.ndarray,
    seat: np.ndarray,
    platform: np.ndarray,
    threshold_pa: float,
    rate_pa_s: float,
    h: int,
    opposite: np.ndarray,
    diverging: np.ndarray,
    strength: np.ndarray,
) -> None:
    # one pass over the session (an hour, per scheme and form): ORs into the outputs
    n = t.size
    for i in range(n):
        s, p = seat[i], platform[i]
        a_s, a_p = abs(s), abs(p)
        if a_s < threshold_pa or a_p < threshold_pa:
            continue
        if (s > 0) != (p > 0):
            opposite[i] = True
            strength[i] = max(strength[i], min(a_s, a_p))
            continue
        hi = min(i + h, n - 1)
        lo = max(i - h, 0)
        span = t[hi] - t[lo]
        rs = (abs(seat[hi]) - abs(seat[lo])) / span
        rp = (abs(platform[hi]) - abs(platform[lo])) / span
        if (rs >= rate_pa_s and rp <= -rate_pa_s) or (rp >= rate_pa_s and rs <= -rate_pa_s):
            diverging[i] = True
            strength[i] = max(strength[i], min(a_s, a_p))


def _half_window(t: np.ndarray, window_s: float) -> int:
    n = t.size
    dt = float((t[-1] - t[0]) / (n - 1)) if n > 1 else 1.0
    return min(max(1, int(round(window_s / (2.0 * dt)))), max(n - 1, 1))


def _drop_short(mask: np.ndarray, min_samples: int) -> np.ndarray:
    if min_samples <= 1 or not mask.any():
        return mask
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    keep = np.zeros_like(mask)
    for a, b in zip(starts, ends, strict=True):
        if b - a >= min_samples:
            keep[a:b] = True
    return keep


def platform_seat_conflict(
    t: np.ndarray,
    seat: np.ndarray,
    platform: np.ndarray,
    seat_perceived: np.ndarray | None = None,
    platform_perceived: np.ndarray | None = None,
    *,
    threshold_pa: float = 1000.0,
    rate_pa_s: float = 2000.0,
    rate_window_s: float = 0.5,
    min_duration_s: float = 0.1,
) -> Conflict:
    """Samples where the seat and the platform push the driver in contradicting ways.

    Parameters
    ----------
    t : array
        Time [s], uniform, strictly increasing.
    seat : array
        The seat's contribution, ``p0_delivered`` [Pa] (signed, positive presses the left side).
    platform : array
        The platform's own cue, ``cueing_p_lat`` (p'_cu) [Pa].
    seat_perceived, platform_perceived : arrays, optional
        Their perceived (W_hp) forms [Pa]; when given, the tests also run on this pair.
    threshold_pa : float
        Both pressures at least this large in magnitude [Pa] (smaller is no cue).
    rate_pa_s : float
        A magnitude rising or washing out at least this fast [Pa/s] (diverging kind).
    rate_window_s : float
        Window of the centred difference that measures the rates [s].
    min_duration_s : float
        Conflicts shorter than this are dropped [s].

    Returns
    -------
    Conflict

    Raises
    ------
    ModelInputError
        Arrays of different lengths.
    """
    t = np.asarray(t, dtype=np.float64)
    arrays = {"seat": seat, "platform": platform}
    if seat_perceived is not None or platform_perceived is not None:
        if seat_perceived is None or platform_perceived is None:
            raise ModelInputError(
                "platform_seat_conflict: give both seat_perceived and platform_perceived"
            )
        arrays |= {"seat_perceived": seat_perceived, "platform_perceived": platform_perceived}
    values = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()}
    for name, arr in values.items():
        if arr.shape != t.shape:
            raise ModelInputError(
                f"platform_seat_conflict: {name} has shape {arr.shape}, expected {t.shape} like t"
            )
    pairs = [("seat", "platform")]
    if "seat_perceived" in values:
        pairs.append(("seat_perceived", "platform_perceived"))
    opposite = np.zeros(t.shape, dtype=bool)
    diverging = np.zeros(t.shape, dtype=bool)
    strength = np.zeros(t.shape)
    h = _half_window(t, rate_window_s)
    for s_key, p_key in pairs:
        # rates as magnitude_rate; a sample of opposite signs is not also tested for trends
        _pair_kernel(
            t, values[s_key], values[p_key], float(threshold_pa), float(rate_pa_s), h,
            opposite, diverging, strength,
        )  # fmt: skip
    dt = float((t[-1] - t[0]) / (t.size - 1)) if t.size > 1 else 1.0
    mask = _drop_short(opposite | diverging, int(np.ceil(min_duration_s / dt - 1e-9)))
    return Conflict(
        mask=mask,
        opposite=opposite & mask,
        diverging=diverging & mask,
        strength=np.where(mask, strength, 0.0),
    )


def conflict_intervals(
    t: np.ndarray, mask: np.ndarray, strength: np.ndarray
) -> list[tuple[float, float, float]]:
    """Contiguous conflicts as ``(t_start [s], t_end [s], peak strength [Pa])``.

    ``t_end`` is the time of the last conflicting sample.

    Parameters
    ----------
    t : array
        Time [s].
    mask : bool array
        Conflicting samples (:attr:`Conflict.mask`).
    strength : array
        Per-sample conflict strength [Pa] (:attr:`Conflict.strength`).

    Returns
    -------
    list of tuple
        ``(t_start [s], t_end [s], peak strength [Pa])`` per run of ``mask``, in time order.
    """
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return [
        (float(t[a]), float(t[b - 1]), float(np.max(strength[a:b])))
        for a, b in zip(starts, ends, strict=True)
    ]
