"""Input checks shared by the models: every error names the argument and the first bad index."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay.errors import ModelInputError

FloatArray = NDArray[np.float64]


def as_float_array(name: str, x: Any, *, ndim1: bool = True) -> FloatArray:
    """Convert ``x`` to a float64 array and refuse non-finite samples, naming the first one."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ModelInputError(f"{name} must be numeric: {exc}") from None
    if ndim1:
        if arr.ndim == 0:
            arr = arr.reshape(1)
        if arr.ndim != 1:
            raise ModelInputError(f"{name} must be one-dimensional, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = np.unravel_index(int(np.argmax(bad)), arr.shape)
        where = idx[0] if len(idx) == 1 else idx
        raise ModelInputError(f"{name} has a non-finite sample ({arr[idx]!r}) at index {where}")
    return arr


def check_same_length(ref_name: str, n: int, **arrays: FloatArray) -> None:
    """Refuse arrays whose length differs from ``n`` (the length of ``ref_name``)."""
    for name, arr in arrays.items():
        if arr.shape[0] != n:
            raise ModelInputError(
                f"{name} has {arr.shape[0]} samples but {ref_name} has {n}: lengths must match"
            )


def check_time(t: Any, name: str = "t") -> FloatArray:
    """A finite, strictly increasing time vector [s]."""
    arr = as_float_array(name, t)
    if arr.size == 0:
        raise ModelInputError(f"{name} is empty: at least one sample is needed")
    steps = np.diff(arr)
    bad = steps <= 0
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise ModelInputError(
            f"{name} is not strictly increasing: {name}[{i}] = {arr[i]!r} <= "
            f"{name}[{i - 1}] = {arr[i - 1]!r} (first bad index {i})"
        )
    return arr


def uniform_step(t: FloatArray, name: str = "t", rtol: float = 1e-6) -> float:
    """The sample time of a uniformly sampled ``t`` [s].

    The filters are discretized exactly for one sample time, so ``t`` must be uniform; jitter up
    to ``rtol`` of the step (float rounding of ``k/rate``) is accepted.
    """
    if t.size < 2:
        return 1.0  # one sample: the step does not matter, the output is the feedthrough
    steps = np.diff(t)
    dt = float(np.median(steps))  # robust against the one irregular step we want to name
    bad = np.abs(steps - dt) > rtol * dt
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise ModelInputError(
            f"{name} must be uniformly sampled (the filters are discretized exactly for one "
            f"sample time {dt!r} s): step {name}[{i}] - {name}[{i - 1}] = {float(steps[i - 1])!r} s "
            f"at index {i}"
        )
    return dt
