"""Min/max decimation: the one envelope kernel behind the Rerun recording and the HTML plots.

A long series is cut into stretches of ``bucket`` samples; each stretch keeps the sample of its
minimum and of its maximum, in time order, so every peak of the full-rate signal survives.
:func:`bucket_extremes` gives those two indices per stretch; the Rerun recording logs the
samples at them (``replay.rerun_log.minmax_indices``), the HTML report draws them at the
stretch's first and last time (``reports.html.minmax_downsample``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["bucket_extremes"]


def bucket_extremes(values: np.ndarray, bucket: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per stretch of ``bucket`` samples, the indices of its extremes in time order.

    NaN samples are ignored. The last stretch is shorter when ``bucket`` does not divide the
    length. Ties go to the first occurrence (``argmin``/``argmax``).

    Parameters
    ----------
    values : ndarray
        One series, in any unit [any] (converted to float64).
    bucket : int
        Samples per stretch, at least 1.

    Returns
    -------
    first, second : ndarray of int64
        Per stretch, the earlier and the later of the indices of its first minimum and first
        maximum (equal for a flat stretch or a single sample).
    finite : ndarray of bool
        Per stretch, whether it holds any finite sample (where not, ``first`` and ``second``
        point at its first sample and mean nothing).

    Examples
    --------
    >>> first, second, finite = bucket_extremes(np.array([0.0, 5.0, -1.0, 2.0, 2.0]), 2)
    >>> first.tolist(), second.tolist(), finite.tolist()
    ([0, 2, 4], [1, 3, 4], [True, True, True])
    """
    v = np.asarray(values, dtype=np.float64)
    n = v.size
    bucket = max(1, int(bucket))
    m = n // bucket
    parts = [_extremes(v[: m * bucket].reshape(m, bucket), 0, bucket)]
    if m * bucket < n:  # the last, shorter stretch
        parts.append(_extremes(v[m * bucket :].reshape(1, -1), m * bucket, bucket))
    first, second, finite = (np.concatenate(p) for p in zip(*parts, strict=True))
    return first, second, finite


def _extremes(
    blocks: np.ndarray, offset: int, bucket: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if blocks.size == 0:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty, np.empty(0, dtype=bool)
    if bool(np.isfinite(blocks).all()):  # the common case: no masked copies of a long series
        lo, hi = blocks.argmin(axis=1), blocks.argmax(axis=1)
        finite = np.ones(blocks.shape[0], dtype=bool)
    else:
        ok = np.isfinite(blocks)
        finite = ok.any(axis=1)
        lo = np.where(ok, blocks, np.inf).argmin(axis=1)
        hi = np.where(ok, blocks, -np.inf).argmax(axis=1)
    base = offset + np.arange(blocks.shape[0], dtype=np.int64) * bucket
    first = (base + np.minimum(lo, hi)).astype(np.int64)
    second = (base + np.maximum(lo, hi)).astype(np.int64)
    return first, second, finite
