"""Perception and actuator filters, discretized exactly for the sample time of the data.

- vestibular (otolith) filter of the tangential specific force (3.13),
  ``W(s) = 0.4 (1 + 10 s) / ((1 + 5 s)(1 + 0.016 s))``;
- tactile adaptation high-pass (3.17), ``W_hp(s) = tau_hp s / (1 + tau_hp s)``;
- valve / actuator lag (3.19), ``W_lp(s) = 1 / (1 + tau_lp s)``.

Each transfer function is realized as a state space and discretized exactly (never by
differencing the input): ``"foh"`` (default) is exact for an input that is linear between
samples — the same interpolation as :func:`scipy.signal.lsim` — ``"zoh"`` for a held input,
``"bilinear"`` is Tustin's approximation. The recursion runs as a compiled state-space loop.

References
----------
Thesis sections 3.2.2 (3.13), 3.3 (3.17, 3.19); docs/MODEL.md "Perception filters".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numba
import numpy as np
import scipy.linalg
import scipy.signal

from replay.errors import ConfigError
from schemes.models._validate import (
    FloatArray,
    as_float_array,
    check_same_length,
    check_time,
    uniform_step,
)

__all__ = [
    "DiscreteFilter",
    "discretize",
    "lti_filter",
    "specific_force_y",
    "tactile_highpass",
    "valve_lag",
    "vestibular_filter",
    "VESTIBULAR_NUM",
    "VESTIBULAR_DEN",
]

VESTIBULAR_NUM = (4.0, 0.4)
"""Numerator of 3.13, ``0.4 (10 s + 1)``, descending powers of s."""
VESTIBULAR_DEN = (0.08, 5.016, 1.0)
"""Denominator of 3.13, ``(5 s + 1)(0.016 s + 1)``, descending powers of s."""

METHODS = ("foh", "zoh", "bilinear")


class DiscreteFilter(NamedTuple):
    """Exact discrete realization ``xi[k+1] = Phi xi[k] + G u[k]``, ``y[k] = C xi[k] + D u[k]``.

    ``B1`` maps the first input sample into the initial state (``xi[0] = x(t0) - B1 u[0]``,
    first-order hold); it is zero for the other methods.
    """

    Phi: FloatArray
    G: FloatArray
    C: FloatArray
    D: float
    B1: FloatArray
    A: FloatArray
    B: FloatArray
    dt: float
    method: str


def discretize(
    num: Sequence[float], den: Sequence[float], dt: float, method: str = "foh"
) -> DiscreteFilter:
    """Exact discretization of the SISO transfer function ``num(s)/den(s)`` for step ``dt``.

    Parameters
    ----------
    num, den : sequence of float
        Coefficients in descending powers of s [s^k for the coefficient of s^k, the ratio
        taking the unit of output over input]; ``den`` of degree >= that of ``num``.
    dt : float
        Sample time [s], > 0.
    method : {"foh", "zoh", "bilinear"}
        ``foh`` integrates the state equation exactly for an input linear between samples
        (matrix exponential of the augmented system, as :func:`scipy.signal.lsim`), ``zoh``
        for a held input, ``bilinear`` is Tustin.

    Returns
    -------
    DiscreteFilter
    """
    if method not in METHODS:
        raise ConfigError(f"discretization = {method!r} is not one of {', '.join(METHODS)}")
    if not (dt > 0 and np.isfinite(dt)):
        raise ConfigError(f"dt = {dt!r} must be a positive finite sample time [s]")
    A, B, C, D = scipy.signal.tf2ss(np.asarray(num, float), np.asarray(den, float))
    n = A.shape[0]
    B = B.reshape(n)
    C = C.reshape(n)
    d = float(np.asarray(D).reshape(-1)[0]) if np.size(D) else 0.0
    if n == 0:
        z = np.zeros(0)
        return DiscreteFilter(np.zeros((0, 0)), z, z, d, z, A, B, dt, method)
    if method == "bilinear":
        Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
            (A, B.reshape(n, 1), C.reshape(1, n), np.array([[d]])), dt, method="bilinear"
        )
        return DiscreteFilter(
            Ad, Bd.reshape(n), Cd.reshape(n), float(Dd[0, 0]), np.zeros(n), A, B, dt, method
        )
    # augmented system [x; u; w] with u' = w, w' = 0 (w = slope of the input in the step)
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = A * dt
    M[:n, n] = B * dt
    M[n, n + 1] = 1.0
    E = scipy.linalg.expm(M)
    Phi = E[:n, :n]
    gam_u = E[:n, n]  # response to a unit held input over one step
    gam_w = E[:n, n + 1]  # response to a unit ramp (per step) over one step
    if method == "zoh":
        return DiscreteFilter(Phi, gam_u, C, d, np.zeros(n), A, B, dt, method)
    # x[k+1] = Phi x[k] + (gam_u - gam_w) u[k] + gam_w u[k+1]; xi = x - gam_w u removes u[k+1]
    b0 = gam_u - gam_w
    b1 = gam_w
    return DiscreteFilter(Phi, Phi @ b1 + b0, C, d + float(C @ b1), b1, A, B, dt, method)


@numba.njit(cache=True, nogil=True)
def _ss_run(
    Phi: FloatArray, G: FloatArray, C: FloatArray, D: float, xi0: FloatArray, u: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    n = Phi.shape[0]
    y = np.empty(u.shape[0])
    x = xi0.copy()
    xn = np.empty(n)
    for k in range(u.shape[0]):
        uk = u[k]
        acc = D * uk
        for i in range(n):
            acc += C[i] * x[i]
        y[k] = acc
        for i in range(n):
            s = G[i] * uk
            for j in range(n):
                s += Phi[i, j] * x[j]
            xn[i] = s
        for i in range(n):
            x[i] = xn[i]
    return y


def lti_filter(
    t: Any,
    u: Any,
    num: Sequence[float],
    den: Sequence[float],
    *,
    method: str = "foh",
    initial: str = "rest",
    name: str = "u",
    step: float | None = None,
) -> FloatArray:
    """Filter a uniformly sampled signal through ``num(s)/den(s)``, discretized exactly.

    Parameters
    ----------
    t : array_like
        Uniform sample times [s] (strictly increasing; jitter below 1e-6 of the step is accepted).
    u : array_like
        Input samples, same length as ``t``.
    num, den : sequence of float
        Transfer function coefficients, descending powers of s [s^k for the coefficient of
        s^k].
    method : {"foh", "zoh", "bilinear"}
        See :func:`discretize`.
    initial : {"rest", "steady"}
        ``rest``: the filter state is zero at ``t[0]`` (the input was 0 before, as
        :func:`scipy.signal.lsim` with ``X0=None``); ``steady``: the state is the DC steady state
        of ``u[0]`` (the input held before ``t[0]``; needs a non-integrating filter).
    name : str
        Argument name used in error messages.
    step : float, optional
        The sample time [s] of ``t`` as :func:`uniform_step` gave it for this very ``t``: the
        caller filtering many signals on one clock checks it once (``t`` is not checked again).

    Returns
    -------
    numpy.ndarray
        Output samples at ``t``.
    """
    tt = check_time(t) if step is None else np.asarray(t, dtype=np.float64)
    uu = as_float_array(name, u)
    check_same_length("t", tt.size, **{name: uu})
    dt = uniform_step(tt) if step is None else float(step)
    if initial not in ("rest", "steady"):
        raise ConfigError(f"initial = {initial!r} is not one of 'rest', 'steady'")
    f = discretize(num, den, dt, method)
    n = f.Phi.shape[0]
    if n == 0:
        return f.D * uu
    if initial == "rest":
        x0 = np.zeros(n)
    else:
        try:
            x0 = -np.linalg.solve(f.A, f.B) * uu[0]
        except np.linalg.LinAlgError:
            raise ConfigError("initial = 'steady' needs a filter without a pole at s = 0") from None
        if method == "bilinear":
            # Tustin state is not x; use its own discrete steady state
            x0 = np.linalg.solve(np.eye(n) - f.Phi, f.G) * uu[0]
    xi0 = x0 - f.B1 * uu[0]
    return _ss_run(
        np.ascontiguousarray(f.Phi),
        np.ascontiguousarray(f.G),
        np.ascontiguousarray(f.C),
        float(f.D),
        np.ascontiguousarray(xi0),
        uu,
    )


def specific_force_y(ay: Any, roll: Any, g: float) -> FloatArray:
    """Driver's lateral specific force ``f_y = a_y,drv - g sin(phi) = -a_y - g sin(phi)`` (3.13).

    Parameters
    ----------
    ay : array_like
        Lateral acceleration of the seat in the world frame [m/s^2] (gravity excluded).
    roll : array_like
        Roll angle of that world [rad], positive = left side up.
    g : float
        Gravitational acceleration [m/s^2].

    Returns
    -------
    numpy.ndarray
        f_y [m/s^2], positive when the driver is pushed to the left.
    """
    a = as_float_array("ay", ay)
    r = as_float_array("roll", roll)
    check_same_length("ay", a.size, roll=r)
    return -a - g * np.sin(r)


def vestibular_filter(
    t: Any, f_y: Any, *, method: str = "foh", initial: str = "rest"
) -> FloatArray:
    """Otolith model of the perceived lateral specific force (3.13).

    ``W(s) = 0.4 (1 + 10 s) / ((1 + 5 s)(1 + 0.016 s))`` applied to ``f_y`` (see
    :func:`specific_force_y`).

    Parameters
    ----------
    t : array_like
        Uniform sample times [s].
    f_y : array_like
        Lateral specific force [m/s^2].
    method, initial : str
        See :func:`lti_filter`.

    Returns
    -------
    numpy.ndarray
        Perceived specific force [m/s^2].
    """
    return lti_filter(
        t, f_y, VESTIBULAR_NUM, VESTIBULAR_DEN, method=method, initial=initial, name="f_y"
    )


def _tau(name: str, tau: float) -> float:
    if not (isinstance(tau, (int, float)) and np.isfinite(tau) and tau > 0):
        raise ConfigError(f"{name} = {tau!r} must be a positive finite time constant [s]")
    return float(tau)


def tactile_highpass(
    t: Any,
    p: Any,
    tau_hp: float,
    *,
    method: str = "foh",
    initial: str = "rest",
    step: float | None = None,
) -> FloatArray:
    """Perceived pressure under tactile adaptation, ``W_hp(s) = tau_hp s / (1 + tau_hp s)`` (3.17).

    Parameters
    ----------
    t : array_like
        Uniform sample times [s].
    p : array_like
        Pressure [Pa].
    tau_hp : float
        Adaptation time constant [s].
    method, initial : str
        See :func:`lti_filter`.
    step : float, optional
        The checked sample time of ``t`` [s] (see :func:`lti_filter`).

    Returns
    -------
    numpy.ndarray
        Perceived pressure [Pa].
    """
    tau = _tau("tau_hp", tau_hp)
    return lti_filter(
        t, p, (tau, 0.0), (tau, 1.0), method=method, initial=initial, name="p", step=step
    )


def valve_lag(
    t: Any,
    p: Any,
    tau_lp: float,
    *,
    method: str = "foh",
    initial: str = "rest",
    step: float | None = None,
) -> FloatArray:
    """Valve / actuator first-order lag ``W_lp(s) = 1 / (1 + tau_lp s)`` (3.19).

    Parameters
    ----------
    t : array_like
        Uniform sample times [s].
    p : array_like
        Commanded pressure [Pa].
    tau_lp : float
        Lag time constant [s].
    method, initial : str
        See :func:`lti_filter`.
    step : float, optional
        The checked sample time of ``t`` [s] (see :func:`lti_filter`).

    Returns
    -------
    numpy.ndarray
        Delivered pressure [Pa].
    """
    tau = _tau("tau_lp", tau_lp)
    return lti_filter(t, p, (1.0,), (tau, 1.0), method=method, initial=initial, name="p", step=step)
