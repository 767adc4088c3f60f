"""One adapter per model family: a parameter set mapped onto a model's named parameters.

The model functions (:mod:`~schemes.models.trunk`, :mod:`~schemes.models.haptic`,
:mod:`~schemes.models.bladder`, :mod:`~schemes.models.filters`,
:mod:`~schemes.models.policies`) take each physical parameter by name, in SI units, and know
nothing of the TOML tables; the adapters here hold one validated parameter set
(:mod:`schemes.models.parameters`) and pass its fields on, the way pvlib's
``Array.get_cell_temperature`` maps ``temperature_model_parameters`` onto
``pvlib.temperature.sapm_cell``. A caller with a configuration writes
``TrunkModel(config.trunk).simulate(t, ay, ax, roll)``; a caller with numbers calls
:func:`~schemes.models.trunk.simulate_trunk` directly. Mapping a parameter is written once,
here, so no call site picks fields by hand or falls back to a default of its own.

>>> import numpy as np
>>> t = np.arange(5) * 1e-3
>>> res = TrunkModel().simulate(t, np.full(5, 2.0), np.zeros(5), np.zeros(5))
>>> res.p_lat.shape
(5,)
>>> float(BladderModel().forward(0.01, 0.0)) > 0
True
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from replay.errors import ConfigError
from schemes.models._validate import FloatArray
from schemes.models.bladder import (
    BladderInverse,
    bladder_forward,
    bladder_inverse,
    contact_from_inner,
)
from schemes.models.filters import specific_force_y, tactile_highpass, valve_lag, vestibular_filter
from schemes.models.haptic import haptic_pressure, haptic_pressure_filtered
from schemes.models.parameters import (
    BladderParameters,
    FilterParameters,
    HapticParameters,
    TrunkParameters,
)
from schemes.models.policies import POLICIES
from schemes.models.trunk import (
    TrunkResult,
    contact_pressure,
    external_force,
    friction_scale,
    simulate_trunk,
)

__all__ = ["BladderModel", "FilterModel", "HapticModel", "PolicyModel", "TrunkModel"]

# the TrunkParameters fields the lateral model reads (L, the driver's height, is not one)
TRUNK_MODEL_FIELDS = (
    "M", "m", "h", "A", "alpha", "sigma0", "sigma1", "v_s", "F_s", "F_d",
    "K_grav", "K_fric", "k2", "k0", "c2", "c0", "g",
)  # fmt: skip


@dataclass(frozen=True)
class TrunkModel:
    """The lateral trunk model (2.16 / 3.10) with one :class:`TrunkParameters` set.

    Attributes
    ----------
    params : TrunkParameters
        Appendix A values by default.
    """

    params: TrunkParameters = field(default_factory=TrunkParameters)

    def kwargs(self) -> dict[str, float]:
        """The named physical parameters of :func:`~schemes.models.trunk.simulate_trunk`.

        Returns
        -------
        dict
            Field name -> value in SI units (angles in radians).
        """
        return {name: float(getattr(self.params, name)) for name in TRUNK_MODEL_FIELDS}

    def simulate(
        self, t: Any, ay: Any, ax: Any, roll: Any, variant: str = "extended", max_step: float = 1e-3
    ) -> TrunkResult:
        """:func:`~schemes.models.trunk.simulate_trunk` with these parameters.

        Parameters
        ----------
        t : array_like
            Sample times [s], strictly increasing.
        ay : array_like
            Lateral seat acceleration of the world [m/s^2]; ``a_y,drv = -ay``.
        ax : array_like
            Longitudinal seat acceleration of the world [m/s^2].
        roll : array_like
            Roll angle of the world [rad].
        variant : {"extended", "original"}
            3.10 or 2.16.
        max_step : float
            Longest integration substep [s].

        Returns
        -------
        TrunkResult
            ``d`` [m], ``v`` [m/s], ``z`` [m], ``p_lat`` [Pa].
        """
        return simulate_trunk(t, ay, ax, roll, **self.kwargs(), variant=variant, max_step=max_step)

    def contact_pressure(self, d: Any, v: Any, variant: str = "extended") -> FloatArray:
        """:func:`~schemes.models.trunk.contact_pressure` (2.17 / 3.9) with these parameters.

        Parameters
        ----------
        d : array_like
            Lateral trunk displacement [m].
        v : array_like
            Lateral trunk velocity [m/s].
        variant : {"extended", "original"}
            3.9 or 2.17.

        Returns
        -------
        numpy.ndarray
            ``p_lat`` [Pa].
        """
        p = self.params
        return contact_pressure(
            np.asarray(d, dtype=np.float64),
            np.asarray(v, dtype=np.float64),
            k2=p.k2,
            c2=p.c2,
            M=p.M,
            h=p.h,
            K_grav=p.K_grav,
            g=p.g,
            A=p.A,
            variant=variant,
        )

    def external_force(self, ay: Any, roll: Any) -> FloatArray:
        """:func:`~schemes.models.trunk.external_force` (2.1, 2.13) with these parameters.

        Parameters
        ----------
        ay : array_like
            Lateral seat acceleration of the world [m/s^2].
        roll : array_like
            Roll angle of the world [rad].

        Returns
        -------
        numpy.ndarray
            ``m a_y,drv - m g sin(phi)`` [N].
        """
        p = self.params
        return external_force(
            np.asarray(ay, dtype=np.float64), np.asarray(roll, dtype=np.float64), m=p.m, g=p.g
        )

    def friction_scale(self, ax: Any) -> FloatArray:
        """:func:`~schemes.models.trunk.friction_scale` (2.9-2.10) with these parameters.

        Parameters
        ----------
        ax : array_like
            Longitudinal seat acceleration of the world [m/s^2].

        Returns
        -------
        numpy.ndarray
            ``g_N`` [1].
        """
        p = self.params
        return friction_scale(np.asarray(ax, dtype=np.float64), m=p.m, M=p.M, alpha=p.alpha, g=p.g)


@dataclass(frozen=True)
class HapticModel:
    """The haptic "driver integrated with the seat" pressures (4.4, 4.5).

    Attributes
    ----------
    trunk : TrunkParameters
        Gives ``m``, ``g`` and ``A``.
    haptic : HapticParameters
        The Butterworth low-pass of 4.5.
    """

    trunk: TrunkParameters = field(default_factory=TrunkParameters)
    haptic: HapticParameters = field(default_factory=HapticParameters)

    def pressure(self, ay: Any, roll: Any) -> FloatArray:
        """:func:`~schemes.models.haptic.haptic_pressure` (4.4) with these parameters.

        Parameters
        ----------
        ay : array_like
            Lateral seat acceleration of the world [m/s^2].
        roll : array_like
            Roll angle of the world [rad].

        Returns
        -------
        numpy.ndarray
            ``p*_lat`` [Pa].
        """
        p = self.trunk
        return haptic_pressure(ay, roll, m=p.m, g=p.g, A=p.A)

    def pressure_filtered(self, t: Any, ay: Any, roll: Any) -> FloatArray:
        """:func:`~schemes.models.haptic.haptic_pressure_filtered` (4.5) with these parameters.

        Parameters
        ----------
        t : array_like
            Uniform sample times [s].
        ay : array_like
            Lateral seat acceleration of the world [m/s^2].
        roll : array_like
            Roll angle of the world [rad].

        Returns
        -------
        numpy.ndarray
            ``p*_lat`` with ``a_y,drv`` low-pass filtered [Pa].
        """
        p, h = self.trunk, self.haptic
        return haptic_pressure_filtered(
            t, ay, roll, m=p.m, g=p.g, A=p.A, cutoff_hz=h.cutoff_hz, order=h.order
        )


@dataclass(frozen=True)
class BladderModel:
    """The inflatable side bladder (2.32, 2.34-2.35) with one :class:`BladderParameters` set.

    Attributes
    ----------
    params : BladderParameters
        Appendix A values (G_bl = 1.7e7 Pa/m) by default.
    """

    params: BladderParameters = field(default_factory=BladderParameters)

    def forward(self, delta_r: Any, eps: Any = 0.0) -> FloatArray:
        """:func:`~schemes.models.bladder.bladder_forward` (2.32) with these parameters.

        Parameters
        ----------
        delta_r : array_like
            Radial growth dR [m], >= 0.
        eps : array_like
            Compenetration of the trunk into the bladder [m], >= 0.

        Returns
        -------
        numpy.ndarray
            Contact pressure p0 [Pa].
        """
        return bladder_forward(delta_r, eps, G_bl=self.params.G_bl, r0=self.params.r0)

    def inverse(self, p0: Any, eps: Any = 0.0) -> BladderInverse:
        """:func:`~schemes.models.bladder.bladder_inverse` (2.34-2.35) with these parameters.

        Parameters
        ----------
        p0 : array_like
            Desired contact pressure [Pa], >= 0.
        eps : array_like
            Compenetration [m], >= 0.

        Returns
        -------
        BladderInverse
            ``delta_r`` [m], ``pc`` [Pa], ``valid``.
        """
        p = self.params
        return bladder_inverse(
            p0,
            eps,
            G_bl=p.G_bl,
            r0=p.r0,
            K_bl=p.K_bl,
            offset_pa=p.offset_pa,
            max_delta_r=p.max_delta_r,
        )

    def contact_from_inner(self, pc: Any, eps: Any = 0.0) -> FloatArray:
        """:func:`~schemes.models.bladder.contact_from_inner` (2.35, 2.32) with these parameters.

        Parameters
        ----------
        pc : array_like
            Inner pressure [Pa].
        eps : array_like
            Compenetration [m], >= 0.

        Returns
        -------
        numpy.ndarray
            Contact pressure p0 [Pa].
        """
        p = self.params
        return contact_from_inner(pc, eps, G_bl=p.G_bl, r0=p.r0, K_bl=p.K_bl, offset_pa=p.offset_pa)


@dataclass(frozen=True)
class FilterModel:
    """The perception and actuator filters (3.13, 3.17, 3.19) with one discretization.

    Attributes
    ----------
    params : FilterParameters
        ``tau_hp``, ``tau_lp`` and the discretization method.
    """

    params: FilterParameters = field(default_factory=FilterParameters)

    def tactile(self, t: Any, p: Any, step: float | None = None) -> FloatArray:
        """:func:`~schemes.models.filters.tactile_highpass` ``W_hp`` (3.17) with ``tau_hp``.

        Parameters
        ----------
        t : array_like
            Uniform sample times [s].
        p : array_like
            Pressure [Pa].
        step : float, optional
            The step of ``t`` [s] when the caller has checked it already.

        Returns
        -------
        numpy.ndarray
            Perceived pressure [Pa].
        """
        f = self.params
        return tactile_highpass(t, p, f.tau_hp, method=f.discretization, step=step)

    def valve(self, t: Any, pc: Any, step: float | None = None) -> FloatArray:
        """:func:`~schemes.models.filters.valve_lag` ``W_lp`` (3.19) with ``tau_lp``.

        Parameters
        ----------
        t : array_like
            Uniform sample times [s].
        pc : array_like
            Commanded pressure [Pa].
        step : float, optional
            The step of ``t`` [s] when the caller has checked it already.

        Returns
        -------
        numpy.ndarray
            Delivered pressure [Pa].
        """
        f = self.params
        return valve_lag(t, pc, f.tau_lp, method=f.discretization, step=step)

    def vestibular(self, t: Any, ay: Any, roll: Any, g: float) -> FloatArray:
        """Perceived lateral specific force: :func:`~schemes.models.filters.vestibular_filter`
        (3.13) of :func:`~schemes.models.filters.specific_force_y`.

        Parameters
        ----------
        t : array_like
            Uniform sample times [s].
        ay : array_like
            Lateral seat acceleration of the world [m/s^2].
        roll : array_like
            Roll angle of the world [rad].
        g : float
            Gravitational acceleration [m/s^2] (the trunk set's ``g``).

        Returns
        -------
        numpy.ndarray
            Perceived specific force [m/s^2].
        """
        f_y = specific_force_y(ay, roll, g)
        return vestibular_filter(t, f_y, method=self.params.discretization)


@dataclass(frozen=True)
class PolicyModel:
    """A pressure-generation policy (3.12, 3.14, 3.15) chosen by name.

    Attributes
    ----------
    name : str
        A key of :data:`schemes.models.policies.POLICIES`: ``straight``, ``consistency`` or
        ``split_splice``.
    """

    name: str

    def __post_init__(self) -> None:
        if self.name not in POLICIES:
            raise ConfigError(
                f"policy = {self.name!r} is not one of {', '.join(map(repr, POLICIES))}"
            )

    @property
    def function(self) -> Callable[[Any, Any, Any], FloatArray]:
        """The policy function of :mod:`schemes.models.policies`."""
        return POLICIES[self.name]

    def apply(self, p_ch: Any, p_cu: Any, f_vest_ch: Any = None) -> FloatArray:
        """The contact pressure the seat is asked for, ``p0``.

        Parameters
        ----------
        p_ch : array_like
            Chassis-world (reference) contact pressure [Pa].
        p_cu : array_like
            Cueing-world contact pressure [Pa].
        f_vest_ch : array_like, optional
            Chassis-world perceived specific force [m/s^2]; ``consistency`` needs it.

        Returns
        -------
        numpy.ndarray
            p0 [Pa], signed.
        """
        return np.asarray(self.function(p_ch, p_cu, f_vest_ch), dtype=np.float64)
