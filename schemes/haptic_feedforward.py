"""Haptic feedforward (thesis 4.2.2): the "driver integrated with the seat" pressures -> policy.

p*_lat (4.5 by default, or 4.4) on the chassis and the cueing world, a compensation policy
(Split&Splice by default) -> the signed contact pressure p0 -> the bladder inverse with the
driver's displacement on the seat taken as zero (eps = 0) -> inner pressures of bladders 2 and 5,
saturated to ``[0, ceiling]``.
"""

from __future__ import annotations

from dataclasses import dataclass

from replay.params import Validated, param
from schemes.evaluation import inner_pressures
from schemes.models.adapters import PolicyModel
from schemes.models.policies import POLICIES
from schemes.spec import SchemeInputs, SchemeOutput, SchemeSpec

__all__ = ["HAPTIC_FEEDFORWARD", "HapticFeedforwardConfig", "run_haptic_feedforward"]


@dataclass(frozen=True)
class HapticFeedforwardConfig(Validated):
    """Settings of ``haptic_feedforward`` (4.2.2)."""

    pressure_model: str = param(
        "filtered",
        "",
        "haptic pressure on each world: filtered (4.5) or unfiltered (4.4)",
        choices=("filtered", "unfiltered"),
    )
    policy: str = param(
        "split_splice",
        "",
        "compensation policy: split_splice (3.15), consistency (3.14) or straight (3.12)",
        choices=tuple(POLICIES),
    )


def run_haptic_feedforward(inputs: SchemeInputs, params: HapticFeedforwardConfig) -> SchemeOutput:
    """Scheme ``haptic_feedforward`` (4.2.2).

    Parameters
    ----------
    inputs : SchemeInputs
        The models' ``<world>_p_star_filtered`` (or ``<world>_p_star``) and ``chassis_f_vest``
        and the bladder inverse are used.
    params : HapticFeedforwardConfig
        The ``[haptic_feedforward]`` table.

    Returns
    -------
    SchemeOutput
        ``p0`` is the policy's signed contact pressure [Pa].
    """
    models = inputs.models
    col = "p_star_filtered" if params.pressure_model == "filtered" else "p_star"
    p_ch = models.column(f"chassis_{col}").to_numpy()
    p_cu = models.column(f"cueing_{col}").to_numpy()
    f_vest = models.column("chassis_f_vest").to_numpy()
    p0 = PolicyModel(params.policy).apply(p_ch, p_cu, f_vest)
    pc_l, pc_r, valid = inner_pressures(p0, None, inputs.bladder)  # eps = 0 (4.2.2)
    return SchemeOutput(pc_left=pc_l, pc_right=pc_r, p0=p0, bladder_valid=valid)


HAPTIC_FEEDFORWARD = SchemeSpec(
    id="haptic_feedforward",
    params=HapticFeedforwardConfig,
    run=run_haptic_feedforward,
    doc="haptic feedforward (4.2.2)",
)
"""Declaration of the scheme ``haptic_feedforward``."""
