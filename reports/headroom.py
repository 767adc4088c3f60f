"""Pressure headroom of a bladder: how close its inner pressure runs to the valve's limits.

The valve delivers inner pressures within ``[VALVE_FLOOR_PA, ceiling]`` (the common-ground
evaluation saturates every command there, ``schemes.evaluation.saturate``; the ceiling is
``[bladder] ceiling_pa``, 1.5 bar). A scheme that runs at the ceiling has no room left to add a
cue; one that asks for more than the ceiling (or less than the floor) loses that part of its
demand. Per bladder and window this module gives the time at the ceiling, the smallest margin
to the ceiling and to the floor, and how much of the demand was cut, from the delivered command
``pc`` and the cut ``pc_cut = demand - pc`` (``pc_cut_trunk_left``/``_right`` of the scheme
tables: positive where the ceiling cut the demand, negative where the floor raised it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["VALVE_FLOOR_PA", "Headroom", "bladder_headroom", "headroom_margin"]

VALVE_FLOOR_PA = 0.0
"""Lowest inner pressure a valve delivers [Pa] (the lower bound of ``evaluation.saturate``)."""


@dataclass(frozen=True)
class Headroom:
    """Headroom figures of one bladder over one window (NaN for an empty window).

    Attributes
    ----------
    at_ceiling_s : float
        Time with ``pc >= ceiling - tolerance`` [s].
    ceiling_margin_pa : float
        Smallest ``ceiling - pc`` [Pa] (0 when it reached the ceiling).
    floor_margin_pa : float
        Smallest ``pc - floor`` [Pa].
    cut_peak_pa : float
        Largest ``|demand - pc|`` [Pa]: the most the limits took off the demand at once.
    cut_pa_s : float
        ``∫ |demand - pc| dt`` [Pa·s]: the demand lost over the window.
    """

    at_ceiling_s: float
    ceiling_margin_pa: float
    floor_margin_pa: float
    cut_peak_pa: float
    cut_pa_s: float

    def as_dict(self) -> dict[str, float]:
        """The figures by attribute name."""
        return asdict(self)


def bladder_headroom(
    pc: np.ndarray,
    pc_cut: np.ndarray | None,
    dt: float,
    ceiling_pa: float,
    *,
    tolerance_pa: float = 500.0,
    floor_pa: float = VALVE_FLOOR_PA,
) -> Headroom:
    """Headroom of one bladder over the samples given.

    Parameters
    ----------
    pc : array
        Delivered inner-pressure command [Pa] (after the valve limits).
    pc_cut : array or None
        ``demand - pc`` [Pa]; None when the scheme table has none (then the cut figures are NaN).
    dt : float
        Sample period [s]; durations and integrals count samples times ``dt`` (as every
        duration of ``turns.parquet``).
    ceiling_pa : float
        The valve ceiling [Pa].
    tolerance_pa : float
        ``pc`` within this of the ceiling counts as at the ceiling [Pa].
    floor_pa : float
        The valve floor [Pa].

    Returns
    -------
    Headroom
    """
    pc = np.asarray(pc, dtype=np.float64)
    if pc.size == 0:
        nan = float("nan")
        return Headroom(nan, nan, nan, nan, nan)
    if pc_cut is None:
        cut_peak = cut_int = float("nan")
    else:
        cut = np.abs(np.asarray(pc_cut, dtype=np.float64))
        cut_peak = float(cut.max())
        cut_int = float(cut.sum()) * dt
    return Headroom(
        at_ceiling_s=float(np.count_nonzero(pc >= ceiling_pa - tolerance_pa)) * dt,
        ceiling_margin_pa=float(ceiling_pa - pc.max()),
        floor_margin_pa=float(pc.min() - floor_pa),
        cut_peak_pa=cut_peak,
        cut_pa_s=cut_int,
    )


def headroom_margin(pc_left: np.ndarray, pc_right: np.ndarray, ceiling_pa: float) -> np.ndarray:
    """Per-sample margin to the ceiling of the fuller trunk bladder [Pa] (the track map's colour).

    ``ceiling - max(pc_left, pc_right)``: 0 where either bladder is at the ceiling.

    Parameters
    ----------
    pc_left, pc_right : arrays
        Delivered inner-pressure commands of bladders 2 and 5 [Pa].
    ceiling_pa : float
        The valve ceiling [Pa].

    Returns
    -------
    numpy.ndarray
        The margin [Pa] per sample.
    """
    return ceiling_pa - np.maximum(
        np.asarray(pc_left, dtype=np.float64), np.asarray(pc_right, dtype=np.float64)
    )
