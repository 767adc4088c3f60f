"""Model-based feedforward (thesis 3.2): trunk models on both worlds -> policy -> bladder inverse.

p'_ch and p'_cu are the extended trunk model's contact pressures (3.9) on the chassis and the
cueing world; a compensation policy (3.12 straight, 3.14 consistency conditions, 3.15
Split&Splice) gives the signed contact pressure p0 the bladders must add; the bladder inverse
(2.34-2.35), with the compenetration from the cueing trunk displacement (2.28-2.29), gives the
inner pressures of bladders 2 (p0 > 0) and 5 (p0 < 0). Commands are saturated to
``[0, ceiling]`` and ``pc_clipped`` says where the policy asked for more.

Three scheme ids: ``model_feedforward`` (Split&Splice, the default; the policy is a key of its
table), ``model_feedforward_straight`` and ``model_feedforward_consistency``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from replay.params import Validated, param
from schemes.evaluation import inner_pressures
from schemes.models.adapters import PolicyModel
from schemes.models.policies import POLICIES
from schemes.spec import SchemeInputs, SchemeOutput, SchemeSpec

__all__ = [
    "MODEL_FEEDFORWARD",
    "MODEL_FEEDFORWARD_CONSISTENCY",
    "MODEL_FEEDFORWARD_STRAIGHT",
    "FeedforwardConfig",
    "ModelFeedforwardConfig",
    "feedforward_p0",
    "run_model_feedforward",
    "run_model_feedforward_consistency",
    "run_model_feedforward_straight",
]


@dataclass(frozen=True)
class FeedforwardConfig(Validated):
    """Settings of a model-based feedforward scheme whose policy is fixed by its id."""

    pressure_model: str = param(
        "extended",
        "",
        "trunk model giving p'_ch and p'_cu: extended (3.10, 3.9) or original (2.16, 2.17)",
        choices=("extended", "original"),
    )
    compenetration: bool = param(
        True,
        "",
        "use the cueing trunk displacement as the bladder compenetration eps (2.28-2.29); "
        "false: eps = 0",
    )


@dataclass(frozen=True)
class ModelFeedforwardConfig(Validated):
    """Settings of ``model_feedforward`` (Split&Splice by default)."""

    policy: str = param(
        "split_splice",
        "",
        "compensation policy: split_splice (3.15), consistency (3.14) or straight (3.12)",
        choices=tuple(POLICIES),
    )
    pressure_model: str = param(
        "extended",
        "",
        "trunk model giving p'_ch and p'_cu: extended (3.10, 3.9) or original (2.16, 2.17)",
        choices=("extended", "original"),
    )
    compenetration: bool = param(
        True,
        "",
        "use the cueing trunk displacement as the bladder compenetration eps (2.28-2.29); "
        "false: eps = 0",
    )


def feedforward_p0(models: pa.Table, policy: str, pressure_model: str = "extended") -> np.ndarray:
    """Signed contact pressure p0 [Pa] of a policy on the models' chassis and cueing pressures.

    Parameters
    ----------
    models : pa.Table
        The world models (``<world>_p_lat`` or ``<world>_p_lat_original``, ``chassis_f_vest``).
    policy : str
        A key of :data:`schemes.models.policies.POLICIES` (3.12, 3.14, 3.15).
    pressure_model : str
        ``extended`` (3.10, 3.9) or ``original`` (2.16, 2.17) trunk model pressures.
    """
    suffix = "p_lat" if pressure_model == "extended" else "p_lat_original"
    p_ch = models.column(f"chassis_{suffix}").to_numpy()
    p_cu = models.column(f"cueing_{suffix}").to_numpy()
    f_vest = models.column("chassis_f_vest").to_numpy()
    return PolicyModel(policy).apply(p_ch, p_cu, f_vest)


def _feedforward(
    inputs: SchemeInputs, policy: str, pressure_model: str, use_eps: bool
) -> SchemeOutput:
    models = inputs.models
    p0 = feedforward_p0(models, policy, pressure_model)
    d = models.column("cueing_d").to_numpy() if use_eps else None
    pc_l, pc_r, valid = inner_pressures(p0, d, inputs.bladder)
    return SchemeOutput(pc_left=pc_l, pc_right=pc_r, p0=p0, bladder_valid=valid)


def run_model_feedforward(inputs: SchemeInputs, params: ModelFeedforwardConfig) -> SchemeOutput:
    """Scheme ``model_feedforward``: the policy of ``[model_feedforward]`` (Split&Splice).

    Parameters
    ----------
    inputs : SchemeInputs
        The models' trunk pressures and ``chassis_f_vest``, the bladder inverse.
    params : ModelFeedforwardConfig
        The ``[model_feedforward]`` table.

    Returns
    -------
    SchemeOutput
        ``p0`` is the policy's signed contact pressure [Pa].
    """
    return _feedforward(inputs, params.policy, params.pressure_model, params.compenetration)


def run_model_feedforward_straight(inputs: SchemeInputs, params: FeedforwardConfig) -> SchemeOutput:
    """Scheme ``model_feedforward_straight``: p0 = p'_ch - p'_cu (3.12).

    Parameters
    ----------
    inputs : SchemeInputs
        The models' trunk pressures, the bladder inverse.
    params : FeedforwardConfig
        The ``[model_feedforward_straight]`` table.

    Returns
    -------
    SchemeOutput
        ``p0`` is the policy's signed contact pressure [Pa].
    """
    return _feedforward(inputs, "straight", params.pressure_model, params.compenetration)


def run_model_feedforward_consistency(
    inputs: SchemeInputs, params: FeedforwardConfig
) -> SchemeOutput:
    """Scheme ``model_feedforward_consistency``: the consistency conditions (3.14).

    Parameters
    ----------
    inputs : SchemeInputs
        The models' trunk pressures and ``chassis_f_vest``, the bladder inverse.
    params : FeedforwardConfig
        The ``[model_feedforward_consistency]`` table.

    Returns
    -------
    SchemeOutput
        ``p0`` is the policy's signed contact pressure [Pa].
    """
    return _feedforward(inputs, "consistency", params.pressure_model, params.compenetration)


MODEL_FEEDFORWARD = SchemeSpec(
    id="model_feedforward",
    params=ModelFeedforwardConfig,
    run=run_model_feedforward,
    doc="model-based feedforward, Split&Splice (3.2)",
)
"""Declaration of the scheme ``model_feedforward``."""

MODEL_FEEDFORWARD_STRAIGHT = SchemeSpec(
    id="model_feedforward_straight",
    params=FeedforwardConfig,
    run=run_model_feedforward_straight,
    doc="model-based feedforward, straight policy (3.12)",
)
"""Declaration of the scheme ``model_feedforward_straight``."""

MODEL_FEEDFORWARD_CONSISTENCY = SchemeSpec(
    id="model_feedforward_consistency",
    params=FeedforwardConfig,
    run=run_model_feedforward_consistency,
    doc="model-based feedforward, consistency conditions (3.14)",
)
"""Declaration of the scheme ``model_feedforward_consistency``."""
