"""Common-ground evaluation of a scheme's bladder commands, and the scheme table every scheme returns.

Every scheme ends with inner pressures for bladders 2 (left) and 5 (right). To compare schemes,
each command goes through the same chain (docs/MODEL.md, "Comparing schemes on common ground"):

1. the valve delivers the commanded inner pressure with the lag W_lp(s) = 1/(1 + tau_lp s) (3.19);
2. the bladder forward model (2.32) turns the delivered inner pressure into a contact pressure,
   with dR = max(p_c - offset_bl, 0)/K_bl and the compenetration eps from the cueing trunk
   displacement d (eps_left = max(d, 0), eps_right = max(-d, 0), 2.28-2.29);
3. p0_delivered = p0_left - p0_right (signed like p_lat: positive presses the left side);
4. total platform pressure y_total = p'_lat,cu + p0_delivered, perceived
   y_perceived = W_hp y_total with W_hp(s) = tau_hp s/(1 + tau_hp s) (3.17).

:func:`finish_scheme` applies this to a scheme's commands and builds the table of the
``schemes/<id>.parquet`` contract (docs/ARCHITECTURE.md), so every scheme, the MPC included,
is evaluated by the same code.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pyarrow as pa

from replay.errors import ModelInputError
from schemes.models._validate import check_time, uniform_step
from schemes.models.adapters import BladderModel, FilterModel
from schemes.models.delivery import compenetration, delivered_pressure
from schemes.models.parameters import BladderParameters, FilterParameters

__all__ = [
    "SCHEME_COLUMNS",
    "compenetration",
    "delivered_pressure",
    "evaluate",
    "finish_scheme",
    "inner_pressures",
    "saturate",
]

SCHEME_COLUMNS = (
    "t",
    "pc_trunk_left",
    "pc_trunk_right",
    "p0",
    "p0_delivered",
    "y_total",
    "y_perceived",
    "pc_clipped",
    "bladder_valid",
)
"""Columns every scheme table starts with, in this order (docs/ARCHITECTURE.md)."""


def saturate(pc: np.ndarray, ceiling_pa: float) -> tuple[np.ndarray, np.ndarray]:
    """Saturate an inner-pressure command to ``[0, ceiling_pa]`` [Pa].

    Parameters
    ----------
    pc : array
        Commanded inner pressure [Pa].
    ceiling_pa : float
        The bladders' ceiling [Pa].

    Returns
    -------
    pc : array
        The saturated command [Pa].
    clipped : bool array
        True where the scheme asked for more than the ceiling.
    """
    pc = np.asarray(pc, dtype=np.float64)
    return np.clip(pc, 0.0, ceiling_pa), pc > ceiling_pa


def inner_pressures(
    p0: np.ndarray,
    cueing_d: np.ndarray | None,
    bladder: BladderParameters,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inner pressures of bladders 2 and 5 that deliver a signed contact pressure (2.34-2.35).

    The positive part of ``p0`` goes to the left bladder, the magnitude of the negative part to
    the right one; each side's inverse uses its own compenetration (2.28-2.29). The side that is
    not asked for anything gets dR = 0, i.e. the bladder offset.

    Parameters
    ----------
    p0 : array
        Signed contact pressure the scheme asks for [Pa].
    cueing_d : array or None
        Cueing-world trunk displacement [m]; None means eps = 0 (the haptic schemes, 4.2.2).
    bladder : BladderParameters

    Returns
    -------
    pc_left, pc_right : arrays
        Unsaturated inner pressures [Pa] (``offset + K_bl dR``).
    valid : bool array
        True where both sides' dR stays below ``bladder.max_delta_r``.
    """
    p0 = np.asarray(p0, dtype=np.float64)
    if cueing_d is None:
        eps_l = eps_r = np.zeros_like(p0)
    else:
        eps_l, eps_r = compenetration(cueing_d)
    model = BladderModel(bladder)
    left = model.inverse(np.maximum(p0, 0.0), eps_l)
    right = model.inverse(np.maximum(-p0, 0.0), eps_r)
    valid = np.asarray(left.valid, dtype=bool) & np.asarray(right.valid, dtype=bool)
    return np.asarray(left.pc, dtype=np.float64), np.asarray(right.pc, dtype=np.float64), valid


def evaluate(
    t: np.ndarray,
    pc_left: np.ndarray,
    pc_right: np.ndarray,
    cueing_d: np.ndarray,
    cueing_p_lat: np.ndarray,
    bladder: BladderParameters | None = None,
    filters: FilterParameters | None = None,
) -> dict[str, np.ndarray]:
    """What the driver on the platform gets from commanded inner pressures (common ground).

    Parameters
    ----------
    t : array
        Time [s], strictly increasing.
    pc_left, pc_right : arrays
        Commanded inner pressure of bladders 2 and 5 [Pa].
    cueing_d : array
        Cueing-world trunk displacement of the extended model [m] (for eps, 2.28-2.29).
    cueing_p_lat : array
        Cueing-world contact pressure of the extended trunk model, p'_lat,cu [Pa] (3.9).
    bladder : BladderParameters, optional
        The bladders' forward model (default: :class:`BladderParameters` defaults).
    filters : FilterParameters, optional
        The valve lag and the tactile high-pass (default: :class:`FilterParameters` defaults).

    Returns
    -------
    dict
        ``p0_delivered`` [Pa] (signed), ``y_total`` [Pa], ``y_perceived`` [Pa].

    References
    ----------
    docs/MODEL.md "Comparing schemes on common ground"; thesis (2.32), (3.17), (3.19).
    """
    bladder = bladder if bladder is not None else BladderParameters()
    filters = filters if filters is not None else FilterParameters()
    t = np.asarray(t, dtype=np.float64)
    for name, arr in (
        ("pc_left", pc_left),
        ("pc_right", pc_right),
        ("cueing_d", cueing_d),
        ("cueing_p_lat", cueing_p_lat),
    ):
        if np.shape(arr) != t.shape:
            raise ModelInputError(
                f"evaluate: {name} has shape {np.shape(arr)}, expected {t.shape} like t"
            )
    filter_model = FilterModel(filters)
    step = uniform_step(check_time(t))  # one clock for the three filters: checked once
    p0_delivered = delivered_pressure(t, pc_left, pc_right, cueing_d, bladder, filters, step)
    y_total = np.asarray(cueing_p_lat, dtype=np.float64) + p0_delivered
    y_perceived = filter_model.tactile(t, y_total, step=step)
    return {
        "p0_delivered": p0_delivered,
        "y_total": y_total,
        "y_perceived": np.asarray(y_perceived, dtype=np.float64),
    }


def finish_scheme(
    models: pa.Table,
    *,
    bladder: BladderParameters,
    filters: FilterParameters,
    pc_left: np.ndarray,
    pc_right: np.ndarray,
    p0: np.ndarray | None = None,
    pc_clipped: np.ndarray | None = None,
    bladder_valid: np.ndarray | None = None,
    extra: Mapping[str, np.ndarray] | None = None,
    pc_demand_left: np.ndarray | None = None,
    pc_demand_right: np.ndarray | None = None,
) -> pa.Table:
    """Saturate a scheme's trunk commands, evaluate them and build its scheme table.

    Parameters
    ----------
    models : pa.Table
        The models table of :func:`schemes.world_models.compute_models` (``t``, ``cueing_d``,
        ``cueing_p_lat`` are used).
    bladder : BladderParameters
        The ceiling and the forward model.
    filters : FilterParameters
        The valve lag and the tactile high-pass of the evaluation.
    pc_left, pc_right : arrays
        Inner pressures the scheme asks for, bladders 2 and 5 [Pa], before the ceiling.
    p0 : array, optional
        Signed contact pressure the scheme asks for [Pa]; NaN when the scheme has none.
    pc_clipped : bool array, optional
        Extra clipping flags of the scheme (e.g. its own saturation), OR-ed with the ceiling's.
    bladder_valid : bool array, optional
        Validity of the scheme's own bladder inverse; AND-ed with dR < max_delta_r of the
        commanded inner pressures.
    extra : mapping, optional
        Further columns appended after the standard ones (other bladders, solve times).
    pc_demand_left, pc_demand_right : arrays, optional
        What the scheme demanded before any limit [Pa], when it limits its commands itself
        before this call (the VI baseline); default ``pc_left``, ``pc_right``.

    Returns
    -------
    pa.Table
        ``t, pc_trunk_left, pc_trunk_right, p0, p0_delivered, y_total, y_perceived, pc_clipped,
        bladder_valid``, then ``pc_cut_trunk_left``, ``pc_cut_trunk_right`` (float32: demand
        minus the delivered command [Pa]: positive where the ceiling cut it, negative where the floor
        raised it; the headroom analysis of reports/headroom.py), then ``extra``.
    """
    t = models.column("t").to_numpy()
    n = t.shape[0]
    pcl, clip_l = saturate(pc_left, bladder.ceiling_pa)
    pcr, clip_r = saturate(pc_right, bladder.ceiling_pa)
    if pcl.shape != (n,) or pcr.shape != (n,):
        raise ModelInputError(
            f"finish_scheme: pc arrays have shapes {pcl.shape}, {pcr.shape}; expected ({n},)"
        )
    clipped = clip_l | clip_r
    if pc_clipped is not None:
        clipped = clipped | np.asarray(pc_clipped, dtype=bool)
    dr = np.maximum(np.maximum(pcl, pcr) - bladder.offset_pa, 0.0) / bladder.K_bl
    valid = dr < bladder.max_delta_r
    if bladder_valid is not None:
        valid = valid & np.asarray(bladder_valid, dtype=bool)
    ev = evaluate(
        t,
        pcl,
        pcr,
        models.column("cueing_d").to_numpy(),
        models.column("cueing_p_lat").to_numpy(),
        bladder,
        filters,
    )
    p0_arr = np.full(n, np.nan) if p0 is None else np.asarray(p0, dtype=np.float64)
    cols: dict[str, Any] = {
        "t": t,
        "pc_trunk_left": pcl,
        "pc_trunk_right": pcr,
        "p0": p0_arr,
        "p0_delivered": ev["p0_delivered"],
        "y_total": ev["y_total"],
        "y_perceived": ev["y_perceived"],
        "pc_clipped": clipped,
        "bladder_valid": valid,
        # float32 (0.01 Pa resolution at the ceiling's 1.5e5 Pa): mostly zeros, and two
        # float64 columns per scheme would add 400 MB to an hour-long run
        "pc_cut_trunk_left": (
            np.asarray(pc_left if pc_demand_left is None else pc_demand_left, dtype=np.float64)
            - pcl
        ).astype(np.float32),
        "pc_cut_trunk_right": (
            np.asarray(pc_right if pc_demand_right is None else pc_demand_right, dtype=np.float64)
            - pcr
        ).astype(np.float32),
    }
    for name, values in (extra or {}).items():
        if name in cols:
            raise ModelInputError(f"finish_scheme: extra column {name!r} is a standard column")
        cols[name] = np.asarray(values)
    return pa.table({k: pa.array(v) for k, v in cols.items()})
