"""Enhanced actual control (thesis 4.2.1, eq. 4.6): the VI baseline minus what the platform gives.

The haptic "driver integrated with the seat" pressure of the cueing world, p*_lat,cu (4.5 by
default, or 4.4), is split into its positive part (pressing the left side, bladder 2) and its
negative part (right side, bladder 5); each is multiplied by the contact-to-inner conversion
gain V and subtracted from that side's VI command (pressures in pascals):

    p_c,left  = max(offset_left,  p_c,left^VI  - V p*_lat,cu^+)
    p_c,right = max(offset_right, p_c,right^VI - V |p*_lat,cu^-|)

the lower saturation being that bladder's VI offset (``[actual].trunk_offset_bar``). The other
six bladders are the VI baseline's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from importers.schema import Session
from replay.params import Validated, param
from schemes.actual import BAR, OTHER_BLADDERS, vi_outputs
from schemes.evaluation import finish_scheme

if TYPE_CHECKING:
    from replay.config import RunConfig

__all__ = ["ActualEnhancedConfig", "actual_enhanced", "enhance"]


@dataclass(frozen=True)
class ActualEnhancedConfig(Validated):
    """Parameters of the enhanced actual control (4.6); the VI part is ``[actual]``'s."""

    V: float = param(10.0, "", "contact-to-inner pressure conversion gain (4.6)", ge=0)
    pressure_model: str = param(
        "filtered",
        "",
        "haptic pressure of the cueing world: filtered (4.5) or unfiltered (4.4)",
        choices=("filtered", "unfiltered"),
    )


def enhance(
    pc_left_vi: np.ndarray,
    pc_right_vi: np.ndarray,
    p_star_cu: np.ndarray,
    V: float,
    offset_pa: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Equation 4.6 for both trunk bladders.

    Parameters
    ----------
    pc_left_vi, pc_right_vi : arrays
        VI baseline inner pressures of bladders 2 and 5 [Pa].
    p_star_cu : array
        Haptic lateral pressure of the cueing world [Pa], positive on the left side.
    V : float
        Contact-to-inner conversion gain.
    offset_pa : float
        Lower saturation (the VI offset of the trunk pair) [Pa].

    Returns
    -------
    pc_left, pc_right : arrays [Pa]
    """
    p = np.asarray(p_star_cu, dtype=np.float64)
    left = np.maximum(offset_pa, np.asarray(pc_left_vi) - V * np.maximum(p, 0.0))
    right = np.maximum(offset_pa, np.asarray(pc_right_vi) - V * np.maximum(-p, 0.0))
    return left, right


def actual_enhanced(session: Session, models: pa.Table, config: RunConfig | Any) -> pa.Table:
    """Scheme ``actual_enhanced`` (4.6) on all eight bladders, evaluated on common ground.

    Parameters
    ----------
    session : Session
    models : pa.Table
        ``cueing_p_star_filtered`` or ``cueing_p_star`` is used.
    config : RunConfig
        ``config.actual_enhanced``, ``config.actual`` (the VI part), ``config.bladder``.

    Returns
    -------
    pa.Table
        The scheme table (``p0`` NaN) with the other six bladders as in ``actual``.
    """
    cfg: ActualEnhancedConfig = config.actual_enhanced
    vi = vi_outputs(session, config.actual, config.bladder.ceiling_pa)
    column = "cueing_p_star_filtered" if cfg.pressure_model == "filtered" else "cueing_p_star"
    left, right = enhance(
        vi["pc_trunk_left"],
        vi["pc_trunk_right"],
        models.column(column).to_numpy(),
        cfg.V,
        config.actual.trunk_offset_bar * BAR,
    )
    # the same correction on the VI demand before its limits: what this scheme demanded
    demand_left, demand_right = enhance(
        vi["trunk_demand_left"],
        vi["trunk_demand_right"],
        models.column(column).to_numpy(),
        cfg.V,
        config.actual.trunk_offset_bar * BAR,
    )
    return finish_scheme(
        models,
        config,
        pc_left=left,
        pc_right=right,
        p0=None,
        pc_clipped=vi["trunk_clipped"],
        extra={name: vi[name] for name in OTHER_BLADDERS},
        pc_demand_left=demand_left,
        pc_demand_right=demand_right,
    )
