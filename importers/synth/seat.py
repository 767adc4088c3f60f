"""The recorded seat commands of the demo session: the VI baseline, locally.

A small private copy of the VI baseline of docs/MODEL.md ("The five control outputs", 1; thesis 2.2)
with that section's default numbers, so the synthesizer does not depend on the schemes package
(``schemes.actual`` holds the configurable implementation; the tests check the two agree).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

G = 9.81  # the g the VI model expresses accelerations in (not standard gravity)
BAR = 1e5
# per axis (longitudinal, lateral, vertical): first-order Butterworth cut-offs [Hz] as the
# 2018 model's 5 ms coefficients act when run every 1 ms (docs/MODEL.md)
_CUTOFFS_HZ = (20.0, 3.5, 25.0)
_LIMIT_G = 5.0
_GLOBAL = 1.4
_PC_MAX_BAR = 1.5


def _lowpass1(x: np.ndarray, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    # bilinear transform with pre-warping, zero initial state (the seat starts at rest)
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    b = np.array([k, k]) / (1.0 + k)
    a = np.array([1.0, (k - 1.0) / (k + 1.0)])
    return np.asarray(lfilter(b, a, x))


def _power(f: np.ndarray, k: float, n: float) -> np.ndarray:
    return k * np.sign(f) * np.abs(f) ** n


def vi_baseline_bar(
    ax: np.ndarray, ay: np.ndarray, az: np.ndarray, rate_hz: float, g: float = G
) -> np.ndarray:
    """Inner-pressure commands of bladders 1..8 [bar], shape (n, 8).

    Parameters
    ----------
    ax, ay, az : arrays
        Chassis acceleration, gravity excluded [m/s^2], sampled at ``rate_hz``.
    rate_hz : float
        Sample rate [Hz] the filters run at.
    g : float
        Gravitational acceleration [m/s^2], dividing the accelerations into g.

    Notes
    -----
    Driver accelerations in g (a_drv = -a/g), first-order low-pass per axis, ±5 g saturation;
    trunk (2 left, 5 right) ``±1.4·1.27·sign(f_y)|f_y|^0.8``; legs (1, 6) ``±1.4·0.3·|f_y|^1.1``;
    back (3, 4) ``b = 0.2 + 1.4·0.7·sign(f_x)|f_x|^1.1``, ``b ± 0.1·b·(2/π)·atan(f_y/|f_x|)``;
    seat pan (7, 8) the same with f_z and gain 0; all clipped to [0, 1.5] bar.
    """
    fx, fy, fz = (
        np.clip(_lowpass1(-np.asarray(acc, dtype=np.float64) / g, fc, rate_hz), -_LIMIT_G, _LIMIT_G)
        for acc, fc in zip((ax, ay, az), _CUTOFFS_HZ, strict=True)
    )
    trunk = _power(fy, _GLOBAL * 1.27, 0.8)
    leg = _power(fy, _GLOBAL * 0.3, 1.1)
    out = np.empty((fx.size, 8))
    out[:, 0], out[:, 5] = leg, -leg
    out[:, 1], out[:, 4] = trunk, -trunk
    for (left, right), fv, k, off in (((2, 3), fx, 0.7, 0.2), ((6, 7), fz, 0.0, 0.0)):
        base = off + _power(fv, _GLOBAL * k, 1.1)
        # atan(f_y/|f_v|) as atan2: 0/0 gives the offset, never NaN
        skew = base * 0.1 * (2.0 / np.pi) * np.arctan2(fy, np.abs(fv))
        out[:, left], out[:, right] = base + skew, base - skew
    return np.clip(out, 0.0, _PC_MAX_BAR)
