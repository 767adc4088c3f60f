"""Lateral trunk model of the seated driver with LuGre friction (2.16 original, 3.10 extended).

State: ``d`` (lateral displacement of the trunk centre of mass relative to the seat), ``v = d'``
and the LuGre bristle state ``z``:

    m v' = m a_y,drv - K(d) d - C(d, v) v - F_fric + F_tilt [+ F_grav]
    K(d) = k2 d^2 + k0                                            (2.4; 3.10 prints d'^2: typo)
    C    = c2 d^2 + c0                          original (2.5)
    C    = c_hyst + c0, c_hyst = c2 d^2 if d v > 0 else 0   extended (3.3)
    F_tilt = -m g sin(phi)                                        (2.13)
    F_grav = M g sin(b) cos(b), b = K_grav atan(d / sqrt(h^2 - d^2))   extended (3.4-3.8)
    z'   = v - sigma0 |v| z / g(v),  g(v) = F_d' + (F_s' - F_d') exp(-(v / v_s)^2)   (LuGre)
    F_fric = sigma0 z + sigma1 z'
    N = m a_x cos(alpha) + M g sin(alpha),  g_N = atan(N) / pi + 0.55      (2.9-2.10)
    F_s' = K_fric g_N F_s,  F_d' = K_fric g_N F_d                          (2.11-2.12)

and the contact pressure ``p_lat = ((K - k0) d + (C - c0) v) / A [+ F_grav / A]`` (2.17 / 3.9).
``a_y,drv = -a_y``: the inputs are the world's seat acceleration and roll.

Numerical method
----------------
The continuous-time inputs are the piecewise-linear interpolants, between samples, of the
per-sample external force ``m a_y,drv - m g sin(phi)`` and of the friction scale ``g_N(N)``
(so a reference integrator can be given exactly the same inputs). The bristle equation is
stiff (``sigma0 |v| / g`` reaches 1e3-1e5 1/s when the trunk is unloaded by braking) but linear
in ``z`` for a frozen ``v``; it is advanced with its exact exponential solution inside each
stage of Kutta's third-order Runge-Kutta step for ``(d, v)`` (stage times 0, h/2, h; an
exponential integrator of Lawson type), and over the whole step with the Simpson means of ``v``
and of the rate ``sigma0 |v| / g``, so the step is stable at any stiffness. Each sample
interval is split into equal substeps no longer than ``max_step`` and short against the local
mechanical time constants (``h * rate <= 0.5``). Agreement with ``solve_ivp`` Radau (rtol 1e-9)
on the same inputs is ~1e-5 of the peak pressure at 1 kHz (tests/models/test_models_trunk.py). The
loop is compiled with numba (no fast-math), so results are bit-for-bit repeatable.

References
----------
Thesis sections 2.1 (2.1-2.17) and 3.1 (3.3-3.10); C. Canudas de Wit, H. Olsson, K. J. Astrom,
P. Lischinsky, "A new model for control of systems with friction", IEEE TAC 40(3), 1995;
docs/MODEL.md "Lateral trunk model".
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba
import numpy as np

from replay.errors import ConfigError, ModelInputError
from schemes.models._validate import FloatArray, as_float_array, check_same_length, check_time

__all__ = [
    "VARIANTS",
    "TrunkResult",
    "contact_pressure",
    "external_force",
    "friction_scale",
    "simulate_trunk",
]

VARIANTS = ("extended", "original")


class TrunkResult(NamedTuple):
    """Trajectories of :func:`simulate_trunk`, one value per input sample (float64)."""

    d: FloatArray
    """Lateral trunk displacement [m], positive = to the left."""
    v: FloatArray
    """Lateral trunk velocity [m/s]."""
    z: FloatArray
    """LuGre bristle deflection [m]."""
    p_lat: FloatArray
    """Lateral contact pressure [Pa], positive = pressing the left side (2.17 / 3.9)."""


def external_force(ay: FloatArray, roll: FloatArray, *, m: float, g: float) -> FloatArray:
    """Inertial plus tilt force on the trunk ``m a_y,drv - m g sin(phi)`` (2.1, 2.13).

    Parameters
    ----------
    ay : numpy.ndarray
        Lateral seat acceleration of the world [m/s^2]; ``a_y,drv = -ay``.
    roll : numpy.ndarray
        Roll angle of the world [rad], positive = left side up.
    m : float
        Inertial trunk mass [kg] (2.16).
    g : float
        Gravitational acceleration [m/s^2].

    Returns
    -------
    numpy.ndarray
        The external lateral force [N].
    """
    return m * -ay - m * g * np.sin(roll)


def friction_scale(ax: FloatArray, *, m: float, M: float, alpha: float, g: float) -> FloatArray:
    """Friction scale ``g_N(N) = atan(N)/pi + 0.55``, ``N = m a_x cos(alpha) + M g sin(alpha)``.

    Equations 2.9-2.10; ``N`` [N] is the normal force of the trunk on the backrest and may be
    negative (the trunk detaches under braking), where ``g_N`` tends to 0.05.

    Parameters
    ----------
    ax : numpy.ndarray
        Longitudinal seat acceleration of the world [m/s^2].
    m : float
        Inertial trunk mass [kg].
    M : float
        Gravitational trunk mass [kg] (2.9).
    alpha : float
        Backrest inclination from the vertical [rad].
    g : float
        Gravitational acceleration [m/s^2].

    Returns
    -------
    numpy.ndarray
        ``g_N`` [1], between 0.05 and 1.05.
    """
    n = m * ax * math.cos(alpha) + M * g * math.sin(alpha)
    return np.arctan(n) / math.pi + 0.55


@numba.njit(cache=True, nogil=True, inline="always")
def _phi1_step(x: float) -> float:  # pragma: no cover - compiled
    # (1 - exp(-x)) / x, accurate for small x and equal to 1 at x = 0
    if x < 1e-8:
        return 1.0 - 0.5 * x
    return -math.expm1(-x) / x


@numba.njit(cache=True, nogil=True, inline="always")
def _stage(
    d: float, v: float, z0: float, tau: float, fext: float, gn: float, prm: FloatArray, ext: bool
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    inv_m, M, h, k2, k0, c2, c0 = prm[15], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6]
    s0, s1, inv_vs, fs, fd, kg, g = prm[7], prm[8], prm[16], prm[10], prm[11], prm[12], prm[13]
    # LuGre: exact solution of z' = v - a z over tau with v, a frozen at this stage
    if fd > 0.0:
        r = v * inv_vs
        r2 = r * r
        # beyond r2 = 50 the Stribeck term is 2e-22 of F_s - F_d, below the rounding of g(v)
        gv = gn * (fd + (fs - fd) * math.exp(-r2)) if r2 < 50.0 else gn * fd
        a = s0 * abs(v) / gv
        zs = z0 + (v - a * z0) * tau * _phi1_step(a * tau)
        ffric = s0 * zs + s1 * (v - a * zs)
    else:
        a = 0.0
        zs = 0.0
        ffric = 0.0
    d2 = d * d
    if ext:
        ch = c2 * d2 if d * v > 0.0 else 0.0
        beta = kg * math.asin(d / h)  # atan(d / sqrt(h^2 - d^2)) = asin(d / h)
        fgrav = M * g * 0.5 * math.sin(2.0 * beta)
    else:
        ch = c2 * d2
        fgrav = 0.0
    acc = (fext - (k2 * d2 + k0) * d - (ch + c0) * v - ffric + fgrav) * inv_m
    return acc, zs, a


@numba.njit(cache=True, nogil=True, inline="always")
def _pressure(d: float, v: float, prm: FloatArray, ext: bool) -> float:  # pragma: no cover
    # 2.17 / 3.9: the spring and damping forces beyond their linear parts, over the area
    k2, c2, M, h, kg, g, area = prm[3], prm[5], prm[1], prm[2], prm[12], prm[13], prm[14]
    d2 = d * d
    if ext:
        ch = c2 * d2 if d * v > 0.0 else 0.0
        fgrav = M * g * 0.5 * math.sin(2.0 * kg * math.asin(d / h))
        return (k2 * d2 * d + ch * v + fgrav) / area
    return (k2 * d2 * d + c2 * d2 * v) / area


@numba.njit(cache=True, nogil=True)
def _run(
    t: FloatArray,
    fext: FloatArray,
    gn: FloatArray,
    prm: FloatArray,
    ext: bool,
    max_step: float,
    out_d: FloatArray,
    out_v: FloatArray,
    out_z: FloatArray,
    out_p: FloatArray,
) -> tuple[int, int]:  # pragma: no cover - compiled
    m, h, k2, k0, c2, c0, s0, s1 = prm[0], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7], prm[8]
    n = t.shape[0]
    d = 0.0
    v = 0.0
    z = 0.0
    out_d[0] = d
    out_v[0] = v
    out_z[0] = z
    out_p[0] = 0.0
    for k in range(n - 1):
        dt = t[k + 1] - t[k]
        # substeps: <= max_step and short against the local mechanical rates (RK3 stability)
        d2 = d * d
        rate = (c2 * d2 + c0 + s1) / m + math.sqrt((3.0 * k2 * d2 + k0 + s0) / m)
        f0, df = fext[k], fext[k + 1] - fext[k]
        g0, dg = gn[k], gn[k + 1] - gn[k]
        nsub = max(math.ceil(dt / max_step), math.ceil(dt * rate / 0.5), 1)
        hs = dt / nsub
        for j in range(nsub):
            l0 = j / nsub
            lm = (j + 0.5) / nsub
            l1 = (j + 1.0) / nsub
            # Kutta's third-order tableau: c = (0, 1/2, 1), b = (1/6, 2/3, 1/6)
            v1 = v
            acc1, _z1, a1 = _stage(d, v1, z, 0.0, f0 + l0 * df, g0 + l0 * dg, prm, ext)
            v2 = v + 0.5 * hs * acc1
            acc2, _z2, a2 = _stage(
                d + 0.5 * hs * v1, v2, z, 0.5 * hs, f0 + lm * df, g0 + lm * dg, prm, ext
            )
            v3 = v + hs * (2.0 * acc2 - acc1)
            acc3, _z3, a3 = _stage(
                d + hs * (2.0 * v2 - v1), v3, z, hs, f0 + l1 * df, g0 + l1 * dg, prm, ext
            )
            vbar = (v1 + 4.0 * v2 + v3) / 6.0
            abar = (a1 + 4.0 * a2 + a3) / 6.0
            d = d + hs * vbar
            v = v + hs * (acc1 + 4.0 * acc2 + acc3) / 6.0
            # bristle state: exact solution of z' = vbar - abar z over the substep
            if prm[11] > 0.0:
                z = z + (vbar - abar * z) * hs * _phi1_step(abar * hs)
            if not (abs(d) < h):
                return (1, k + 1) if math.isfinite(d) else (2, k + 1)
            if not (math.isfinite(v) and math.isfinite(z)):
                return 2, k + 1
        out_d[k + 1] = d
        out_v[k + 1] = v
        out_z[k + 1] = z
        out_p[k + 1] = _pressure(d, v, prm, ext)
    return 0, 0


def contact_pressure(
    d: FloatArray,
    v: FloatArray,
    *,
    k2: float,
    c2: float,
    M: float,
    h: float,
    K_grav: float,
    g: float,
    A: float,
    variant: str = "extended",
) -> FloatArray:
    """Lateral contact pressure ``((K - k0) d + (C - c0) v) / A [+ F_grav / A]`` (2.17 / 3.9).

    Parameters
    ----------
    d : numpy.ndarray
        Lateral trunk displacement [m].
    v : numpy.ndarray
        Lateral trunk velocity [m/s].
    k2 : float
        Cubic stiffness coefficient [N/m^3] (2.4).
    c2 : float
        Quadratic damping coefficient [N*s/m^3] (2.5; hysteretic in the extended model, 3.3).
    M : float
        Gravitational trunk mass [kg] (3.4-3.8).
    h : float
        Height of the trunk centre of mass above the pivot [m] (3.5).
    K_grav : float
        Gain of the gravity tilt angle beta [1] (3.6).
    g : float
        Gravitational acceleration [m/s^2].
    A : float
        Contact area of the trunk on the side bladder [m^2].
    variant : {"extended", "original"}
        3.9 (hysteresis damping and gravity force) or 2.17.

    Returns
    -------
    numpy.ndarray
        ``p_lat`` [Pa], positive = pressing the left side.
    """
    d2 = d * d
    if variant == "extended":
        ch = np.where(d * v > 0.0, c2 * d2, 0.0)
        fgrav = M * g * 0.5 * np.sin(2.0 * K_grav * np.arcsin(d / h))
        return (k2 * d2 * d + ch * v + fgrav) / A
    return (k2 * d2 * d + c2 * d2 * v) / A


def simulate_trunk(
    t: Any,
    ay: Any,
    ax: Any,
    roll: Any,
    *,
    M: float,
    m: float,
    h: float,
    A: float,
    alpha: float,
    sigma0: float,
    sigma1: float,
    v_s: float,
    F_s: float,
    F_d: float,
    K_grav: float,
    K_fric: float,
    k2: float,
    k0: float,
    c2: float,
    c0: float,
    g: float,
    variant: str = "extended",
    max_step: float = 1e-3,
) -> TrunkResult:
    """Simulate the lateral trunk model on one world's inputs, from rest.

    The physical parameters are named one by one (Appendix A); a parameter set is mapped onto
    them by :class:`schemes.models.adapters.TrunkModel`.

    Parameters
    ----------
    t : array_like
        Sample times [s], finite and strictly increasing (need not be uniform).
    ay : array_like
        Lateral seat acceleration of the world [m/s^2], gravity excluded; ``a_y,drv = -ay``.
    ax : array_like
        Longitudinal seat acceleration of the world [m/s^2] (sets the backrest normal force, 2.9).
    roll : array_like
        Roll angle of the world [rad], positive = left side up (2.13).
    M : float
        Gravitational trunk mass [kg] (2.9, 3.4-3.8).
    m : float
        Inertial trunk mass [kg] (2.16).
    h : float
        Height of the trunk centre of mass above the pivot [m]; ``|d| < h`` (3.5).
    A : float
        Contact area of the trunk on the side bladder [m^2] (2.17).
    alpha : float
        Backrest inclination from the vertical [rad] (2.9).
    sigma0 : float
        LuGre bristle stiffness [N/m].
    sigma1 : float
        LuGre bristle damping [N*s/m].
    v_s : float
        Stribeck velocity [m/s].
    F_s : float
        Static friction force before scaling [N] (2.11).
    F_d : float
        Dynamic (Coulomb) friction force before scaling [N] (2.12).
    K_grav : float
        Gain of the gravity tilt angle beta [1] (3.6).
    K_fric : float
        Gain of the friction forces [1] (2.11-2.12).
    k2 : float
        Cubic stiffness coefficient [N/m^3], ``K = k2 d^2 + k0`` (2.4).
    k0 : float
        Linear stiffness [N/m] (2.4).
    c2 : float
        Quadratic damping coefficient [N*s/m^3], ``C = c2 d^2 + c0`` (2.5, 3.3).
    c0 : float
        Linear damping [N*s/m] (2.5).
    g : float
        Gravitational acceleration [m/s^2].
    variant : {"extended", "original"}
        ``extended`` (3.10: hysteresis damping 3.3 and gravity 3.4-3.8, pressure 3.9) or
        ``original`` (2.16, pressure 2.17).
    max_step : float
        Longest integration substep [s]; each sample interval is split into equal substeps.

    Returns
    -------
    TrunkResult
        ``d`` [m], ``v`` [m/s], ``z`` [m], ``p_lat`` [Pa] at the sample times.

    Raises
    ------
    ModelInputError
        Non-finite or mismatched inputs, non-monotonic ``t``, or a trunk displacement reaching
        ``|d| >= h`` (the model has no meaning there; names the first sample).
    ConfigError
        Unknown ``variant`` or a bad ``max_step``.
    """
    if variant not in VARIANTS:
        raise ConfigError(f"variant = {variant!r} is not one of {', '.join(map(repr, VARIANTS))}")
    if not (isinstance(max_step, (int, float)) and math.isfinite(max_step) and max_step > 0):
        raise ConfigError(f"max_step = {max_step!r} must be a positive finite time [s]")
    tt = check_time(t)
    a_y = as_float_array("ay", ay)
    a_x = as_float_array("ax", ax)
    phi = as_float_array("roll", roll)
    check_same_length("t", tt.size, ay=a_y, ax=a_x, roll=phi)
    fext = np.ascontiguousarray(external_force(a_y, phi, m=m, g=g))
    gn = np.ascontiguousarray(friction_scale(a_x, m=m, M=M, alpha=alpha, g=g))
    n = tt.size
    d = np.empty(n)
    v = np.empty(n)
    z = np.empty(n)
    p_lat = np.empty(n)
    status, idx = _run(
        np.ascontiguousarray(tt),
        fext,
        gn,
        # the kernel's parameter vector (indices fixed by _stage, _pressure and _run)
        np.array(
            [
                m,
                M,
                h,
                k2,
                k0,
                c2,
                c0,
                sigma0,
                sigma1,
                v_s,
                K_fric * F_s,
                K_fric * F_d,
                K_grav,
                g,
                A,
                1.0 / m,
                1.0 / v_s,
            ],
            dtype=np.float64,
        ),  # fmt: skip
        variant == "extended",
        float(max_step),
        d,
        v,
        z,
        p_lat,
    )
    if status == 1:
        raise ModelInputError(
            f"the trunk displacement reached |d| >= h = {h} m between t[{idx - 1}] and "
            f"t[{idx}] = {tt[idx]!r} s (first bad index {idx}): the inputs ay/roll around that "
            "sample are far beyond what a seated driver can take"
        )
    if status == 2:
        raise ModelInputError(
            f"the trunk model diverged (non-finite state) at index {idx}, t = {tt[idx]!r} s: "
            "check ay, ax and roll around that sample and the trunk parameters"
        )
    return TrunkResult(d, v, z, p_lat)
