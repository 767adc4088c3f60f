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

import numpy as np

from replay.params import Validated, param
from schemes.actual import OTHER_BLADDERS, VI_BASELINE, VIBaseline
from schemes.spec import SchemeInputs, SchemeOutput, SchemeSpec

__all__ = ["ACTUAL_ENHANCED", "ActualEnhancedConfig", "enhance", "run_actual_enhanced"]


@dataclass(frozen=True)
class ActualEnhancedConfig(Validated):
    """Parameters of the enhanced actual control (4.6); the VI part is ``[actual]``'s."""

    V: float = param(10.0, "1", "contact-to-inner pressure conversion gain (4.6)", ge=0)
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
        Contact-to-inner conversion gain [1].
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


def run_actual_enhanced(inputs: SchemeInputs, params: ActualEnhancedConfig) -> SchemeOutput:
    """Scheme ``actual_enhanced`` (4.6) on all eight bladders.

    Parameters
    ----------
    inputs : SchemeInputs
        ``inputs.shared["vi_baseline"]`` (the ``[actual]`` VI part) and the models'
        ``cueing_p_star_filtered`` or ``cueing_p_star`` are used.
    params : ActualEnhancedConfig
        The ``[actual_enhanced]`` table.

    Returns
    -------
    SchemeOutput
        ``p0`` None, the other six bladders as in ``actual``; the demand is (4.6) applied to
        the VI demand before its saturation.
    """
    vi: VIBaseline = inputs.shared[VI_BASELINE.name]
    column = "cueing_p_star_filtered" if params.pressure_model == "filtered" else "cueing_p_star"
    left, right = enhance(
        vi.pressures["pc_trunk_left"],
        vi.pressures["pc_trunk_right"],
        inputs.models.column(column).to_numpy(),
        params.V,
        vi.trunk_offset_pa,
    )
    # the same correction on the VI demand before its limits: what this scheme demanded
    demand_left, demand_right = enhance(
        vi.trunk_demand_left,
        vi.trunk_demand_right,
        inputs.models.column(column).to_numpy(),
        params.V,
        vi.trunk_offset_pa,
    )
    return SchemeOutput(
        pc_left=left,
        pc_right=right,
        pc_clipped=vi.trunk_clipped,
        extra={name: vi.pressures[name] for name in OTHER_BLADDERS},
        pc_demand_left=demand_left,
        pc_demand_right=demand_right,
    )


ACTUAL_ENHANCED = SchemeSpec(
    id="actual_enhanced",
    params=ActualEnhancedConfig,
    run=run_actual_enhanced,
    doc="enhanced actual control (4.6)",
    stages=(VI_BASELINE,),
)
"""Declaration of the scheme ``actual_enhanced``."""
