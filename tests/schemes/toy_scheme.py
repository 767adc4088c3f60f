"""A toy scheme, as a contributor would add one: this module and one registry line.

``toy_half`` asks the bladders for a fraction of the straight policy's contact pressure
(p0 = gain (p'_ch - p'_cu), 3.12), through the bladder inverse with eps = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.params import Validated, param
from schemes.evaluation import inner_pressures
from schemes.spec import SchemeInputs, SchemeOutput, SchemeSpec


@dataclass(frozen=True)
class ToyHalfParams(Validated):
    """Settings of ``toy_half``."""

    gain: float = param(0.5, "1", "fraction of the straight policy's p0 asked for", ge=0, le=1)


def run_toy_half(inputs: SchemeInputs, params: ToyHalfParams) -> SchemeOutput:
    """p0 = gain (p'_ch - p'_cu) [Pa], bladders 2/5 from the inverse (eps = 0)."""
    models = inputs.models
    p0 = params.gain * (
        models.column("chassis_p_lat").to_numpy() - models.column("cueing_p_lat").to_numpy()
    )
    pc_l, pc_r, valid = inner_pressures(p0, None, inputs.bladder)
    return SchemeOutput(
        pc_left=pc_l,
        pc_right=pc_r,
        p0=p0,
        bladder_valid=valid,
        extra={"p0_double": np.asarray(2.0 * p0)},
    )


TOY_HALF = SchemeSpec(
    id="toy_half", params=ToyHalfParams, run=run_toy_half, doc="half the straight policy"
)
