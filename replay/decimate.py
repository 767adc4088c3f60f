"""Min/max decimation: the one envelope kernel behind the Rerun recording and the HTML plots.

A long series is cut into stretches of ``bucket`` samples; each stretch keeps the sample of its
minimum and of its maximum, in time order, so every peak of the full-rate signal survives.
:func:`bucket_extremes` gives those two indices per stretch; the Rerun recording logs the
samples at them (``replay.rerun_plan.minmax_indices``), the HTML report draws them at the
stretch's first and last time (``reports.html.minmax_downsample``).
"""

from __future__ import annotations

import numba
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
    v = np.ascontiguousarray(values, dtype=np.float64)
    bucket = max(1, int(bucket))
    return _bucket_extremes(v, bucket)


@numba.njit(cache=True, nogil=True)
def _bucket_extremes(
    v: np.ndarray, bucket: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    # one pass over the samples: a (m, bucket) argmin/argmax in NumPy loops per row and
    # costs ~25x this on buckets of 15 samples (benchmarks/rerun.md)
    n = v.size
    m = (n + bucket - 1) // bucket
    first = np.empty(m, dtype=np.int64)
    second = np.empty(m, dtype=np.int64)
    finite = np.zeros(m, dtype=np.bool_)
    for k in range(m):
        a = k * bucket
        b = min(a + bucket, n)
        lo = hi = -1
        vlo = vhi = 0.0
        for i in range(a, b):
            x = v[i]
            if not np.isfinite(x):
                continue
            if lo < 0:
                lo = hi = i
                vlo = vhi = x
            elif x < vlo:  # strict: ties go to the first occurrence
                lo, vlo = i, x
            elif x > vhi:
                hi, vhi = i, x
        if lo < 0:  # no finite sample: the stretch's first index, flagged
            first[k] = second[k] = a
        else:
            finite[k] = True
            first[k] = min(lo, hi)
            second[k] = max(lo, hi)
    return first, second, finite
