"""Physical models of the thesis: pure functions on SI float64 NumPy arrays.

- :mod:`schemes.models.parameters`: Appendix A parameter sets.
- :mod:`schemes.models.trunk`: lateral trunk model with LuGre friction (2.16, 3.10).
- :mod:`schemes.models.haptic`: haptic "driver integrated with the seat" pressure (4.4, 4.5).
- :mod:`schemes.models.filters`: vestibular (3.13), tactile (3.17) and valve (3.19) filters.
- :mod:`schemes.models.bladder`: bladder forward (2.32) and inverse (2.34-2.35) models.
- :mod:`schemes.models.policies`: Straight, Consistency, Split&Splice (3.12-3.15).
- :mod:`schemes.models.adapters`: one adapter per family (``TrunkModel``, ``HapticModel``,
  ``BladderModel``, ``FilterModel``, ``PolicyModel``) mapping a parameter set onto the named
  physical parameters the model functions take.
"""

from schemes.models.adapters import (
    BladderModel,
    FilterModel,
    HapticModel,
    PolicyModel,
    TrunkModel,
)
from schemes.models.bladder import (
    BladderInverse,
    bladder_forward,
    bladder_inverse,
    contact_from_inner,
)
from schemes.models.filters import (
    discretize,
    lti_filter,
    specific_force_y,
    tactile_highpass,
    valve_lag,
    vestibular_filter,
)
from schemes.models.haptic import haptic_pressure, haptic_pressure_filtered
from schemes.models.parameters import (
    BladderParameters,
    FilterParameters,
    HapticParameters,
    TrunkParameters,
)
from schemes.models.policies import POLICIES, consistency, split_splice, straight
from schemes.models.trunk import TrunkResult, contact_pressure, simulate_trunk

__all__ = [
    "POLICIES",
    "BladderInverse",
    "BladderModel",
    "BladderParameters",
    "FilterModel",
    "FilterParameters",
    "HapticModel",
    "HapticParameters",
    "PolicyModel",
    "TrunkModel",
    "TrunkParameters",
    "TrunkResult",
    "bladder_forward",
    "bladder_inverse",
    "consistency",
    "contact_from_inner",
    "contact_pressure",
    "discretize",
    "haptic_pressure",
    "haptic_pressure_filtered",
    "lti_filter",
    "simulate_trunk",
    "specific_force_y",
    "split_splice",
    "straight",
    "tactile_highpass",
    "valve_lag",
    "vestibular_filter",
]
