"""What the bladders deliver for given inner-pressure commands: the common ground's steps 1-3.

Kept apart from :mod:`schemes.evaluation` (which re-exports both functions) so that the run
folder's storage (:mod:`replay.storage`), which may use the models but not the schemes, can
rebuild a scheme's ``p0_delivered`` from its stored commands with the very same code.
"""

from __future__ import annotations

import numpy as np

from schemes.models.adapters import BladderModel, FilterModel
from schemes.models.parameters import BladderParameters, FilterParameters

__all__ = ["compenetration", "delivered_pressure"]


def compenetration(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Compenetration of the trunk into the left and right bladders (2.28-2.29).

    Parameters
    ----------
    d : array
        Lateral trunk displacement [m], positive towards the left bladder.

    Returns
    -------
    eps_left, eps_right : arrays
        ``max(d, 0)`` and ``max(-d, 0)`` [m].
    """
    d = np.asarray(d, dtype=np.float64)
    return np.maximum(d, 0.0), np.maximum(-d, 0.0)


def delivered_pressure(
    t: np.ndarray,
    pc_left: np.ndarray,
    pc_right: np.ndarray,
    cueing_d: np.ndarray,
    bladder: BladderParameters,
    filters: FilterParameters,
    step: float | None = None,
) -> np.ndarray:
    """``p0_delivered`` [Pa]: the valve lag and the bladder forward model of both sides (1-3).

    The one code path of the evaluation's ``p0_delivered``, so that a run folder can rebuild
    the column bit for bit from the commands it stores (:mod:`replay.storage`).

    Parameters
    ----------
    t : array
        Uniform time [s].
    pc_left, pc_right : arrays
        Saturated inner-pressure commands of bladders 2 and 5 [Pa].
    cueing_d : array
        Cueing-world trunk displacement [m] (the compenetration, 2.28-2.29).
    bladder, filters : parameter sets
        The forward model; the valve lag ``tau_lp`` [s] and its discretization.
    step : float, optional
        The sample period of ``t`` [s] when already checked (else it is checked here).

    Returns
    -------
    numpy.ndarray
        ``p0_left - p0_right`` [Pa], signed like ``p_lat``.
    """
    filter_model = FilterModel(filters)
    bladder_model = BladderModel(bladder)
    pc_l = np.asarray(pc_left, dtype=np.float64)
    pc_r = np.asarray(pc_right, dtype=np.float64)
    lag_l = filter_model.valve(t, pc_l, step=step)
    lag_r = filter_model.valve(t, pc_r, step=step)
    eps_l, eps_r = compenetration(cueing_d)
    p0_l = np.asarray(bladder_model.contact_from_inner(lag_l, eps_l), dtype=np.float64)
    p0_r = np.asarray(bladder_model.contact_from_inner(lag_r, eps_r), dtype=np.float64)
    return np.asarray(p0_l - p0_r, dtype=np.float64)
