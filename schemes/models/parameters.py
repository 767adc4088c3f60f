"""Parameter sets of the physical models (thesis Appendix A, as corrected by docs/MODEL.md).

Every field is SI (angles in radians) and carries its unit, a one-line doc and its physical
range; an out-of-range value raises :class:`replay.errors.ConfigError` naming the key.

References
----------
Thesis "Feedforward control of an active seat for dynamic driving simulators", Appendix A;
``docs/MODEL.md`` ("Parameters (Appendix A)").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from replay.errors import ConfigError
from replay.params import Validated, param

__all__ = ["BladderParameters", "FilterParameters", "HapticParameters", "TrunkParameters"]


@dataclass(frozen=True)
class TrunkParameters(Validated):
    """Seated-driver lateral trunk model with LuGre friction (2.16 / 3.10, Appendix A)."""

    M: float = param(50.0, "kg", "gravitational trunk mass (3.4-3.8, 2.9)", gt=0)
    m: float = param(67.0, "kg", "inertial trunk mass (= 4/3 M), 2.16", gt=0)
    h: float = param(0.45, "m", "height of the trunk centre of mass above the pivot (3.5)", gt=0)
    L: float = param(
        0.9, "m", "height of the driver (Appendix A; not used by the lateral model)", gt=0
    )
    A: float = param(0.016, "m^2", "contact area of the trunk on the side bladder (2.17)", gt=0)
    alpha: float = param(
        math.radians(10.0),
        "rad",
        "backrest inclination from the vertical (2.9)",
        ge=0,
        lt=math.pi / 2,
    )
    sigma0: float = param(1.0e4, "N/m", "LuGre bristle stiffness", gt=0)
    sigma1: float = param(0.0, "N*s/m", "LuGre bristle damping", ge=0)
    v_s: float = param(0.005, "m/s", "Stribeck velocity", gt=0)
    F_s: float = param(45.0, "N", "static (stiction) friction force before scaling (2.11)", ge=0)
    F_d: float = param(30.0, "N", "dynamic (Coulomb) friction force before scaling (2.12)", gt=0)
    K_grav: float = param(0.03, "1", "gain of the gravity tilt angle beta (3.6)", ge=0, le=1)
    K_fric: float = param(0.1, "1", "gain of the friction forces (2.11-2.12)", ge=0)
    k2: float = param(3.0e6, "N/m^3", "cubic stiffness coefficient, K = k2 d^2 + k0 (2.4)", ge=0)
    k0: float = param(100.0, "N/m", "linear stiffness, K = k2 d^2 + k0 (2.4)", ge=0)
    c2: float = param(
        1.0e6, "N*s/m^3", "quadratic damping coefficient, C = c2 d^2 + c0 (2.5)", ge=0
    )
    c0: float = param(200.0, "N*s/m", "linear damping, C = c2 d^2 + c0 (2.5)", ge=0)
    g: float = param(9.81, "m/s^2", "gravitational acceleration", gt=0)


@dataclass(frozen=True)
class BladderParameters(Validated):
    """Inflatable side bladder (2.18-2.35), with G_bl read as 1.7e7 Pa/m (docs/MODEL.md)."""

    r0: float = param(0.04, "m", "rest radius of the bladder (2.32)", gt=0)
    K_bl: float = param(1.0e7, "Pa/m", "inner pressure per unit radial growth (2.35)", gt=0)
    G_bl: float = param(1.7e7, "Pa/m", "contact stiffness of the bladder (2.32)", gt=0)
    offset_pa: float = param(2.0e4, "Pa", "inner pressure offset of the bladder (0.2 bar)", ge=0)
    ceiling_pa: float = param(1.5e5, "Pa", "maximum inner pressure the valves deliver", gt=0)
    max_delta_r: float = param(0.015, "m", "validity limit of the model: dR < this", gt=0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.ceiling_pa <= self.offset_pa:
            raise ConfigError(
                f"ceiling_pa = {self.ceiling_pa!r} must be > offset_pa = {self.offset_pa!r} [Pa]"
            )


MIN_TIME_CONSTANT_S = 1e-6


@dataclass(frozen=True)
class FilterParameters(Validated):
    """Perception and actuator filters (3.13, 3.17, 3.19)."""

    # at least 1 µs: a shorter time constant overflows the exact discretization (a NaN in
    # every pressure) and is physically a pass-through at any session rate anyway
    tau_hp: float = param(
        20.99, "s", "tactile adaptation high-pass time constant (3.17)", ge=MIN_TIME_CONSTANT_S
    )
    tau_lp: float = param(
        0.1, "s", "valve / actuator lag time constant (3.19)", ge=MIN_TIME_CONSTANT_S
    )
    discretization: str = param(
        "foh",
        "",
        "exact discretization of the filters: foh (exact for piecewise-linear input), "
        "zoh (exact for piecewise-constant input) or bilinear (Tustin)",
        choices=("foh", "zoh", "bilinear"),
    )


@dataclass(frozen=True)
class HapticParameters(Validated):
    """Low-pass of the haptic 'driver integrated with the seat' model (4.5)."""

    cutoff_hz: float = param(
        10.0,
        "Hz",
        "cut-off of the Butterworth low-pass on a_y,drv (62.8 rad/s in the thesis)",
        gt=0,
    )
    order: int = param(2, "1", "order of the Butterworth low-pass", ge=1, le=8)
