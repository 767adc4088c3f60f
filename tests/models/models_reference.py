"""Straightforward reference implementations for the model tests and benchmarks.

Written independently of ``schemes.models`` from MODEL.md, in plain Python/NumPy, and solved
with scipy's general-purpose tools (``solve_ivp`` Radau, ``numpy.roots``, ``scipy.signal.lsim``).
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from scipy.integrate import solve_ivp

from schemes.models.parameters import TrunkParameters


def trunk_inputs(ay, ax, roll, p: TrunkParameters):
    """Per-sample external force [N] and friction scale g_N (2.1, 2.9-2.10, 2.13)."""
    fext = p.m * (-np.asarray(ay)) - p.m * p.g * np.sin(roll)
    normal = p.m * np.asarray(ax) * math.cos(p.alpha) + p.M * p.g * math.sin(p.alpha)
    gn = np.arctan(normal) / math.pi + 0.55
    return fext, gn


def trunk_rhs_factory(t, ay, ax, roll, p: TrunkParameters, variant: str, friction: bool = True):
    """Right-hand side of 2.16 / 3.10 with LuGre friction, inputs interpolated linearly."""
    fext_s, gn_s = trunk_inputs(ay, ax, roll, p)
    # plain-Python linear interpolation (as np.interp, clamped at the ends): a scalar np.interp
    # call per evaluation would dominate the reference's run time
    tl, fl, gl = list(map(float, t)), list(map(float, fext_s)), list(map(float, gn_s))
    last = len(tl) - 1

    def interp(tt):
        i = min(max(bisect.bisect_right(tl, tt) - 1, 0), last - 1) if last > 0 else 0
        if last == 0:
            return fl[0], gl[0]
        w = min(max((tt - tl[i]) / (tl[i + 1] - tl[i]), 0.0), 1.0)
        return fl[i] + w * (fl[i + 1] - fl[i]), gl[i] + w * (gl[i + 1] - gl[i])

    def rhs(tt, y):
        d, v, z = y
        fext, gn = interp(tt)
        K = p.k2 * d**2 + p.k0
        if variant == "extended":
            C = (p.c2 * d**2 if d * v > 0 else 0.0) + p.c0
            beta = p.K_grav * math.atan(d / math.sqrt(p.h**2 - d**2))
            fgrav = p.M * p.g * math.sin(beta) * math.cos(beta)
        else:
            C = p.c2 * d**2 + p.c0
            fgrav = 0.0
        if friction:
            fs = p.K_fric * gn * p.F_s
            fd = p.K_fric * gn * p.F_d
            gv = fd + (fs - fd) * math.exp(-((v / p.v_s) ** 2))
            zdot = v - p.sigma0 * abs(v) * z / gv
            ffric = p.sigma0 * z + p.sigma1 * zdot
        else:
            zdot = 0.0
            ffric = 0.0
        vdot = (fext - K * d - C * v - ffric + fgrav) / p.m
        return [v, vdot, zdot]

    return rhs


def trunk_pressure(d, v, p: TrunkParameters, variant: str):
    """Contact pressure 2.17 (original) / 3.9 (extended) [Pa]."""
    d = np.asarray(d)
    v = np.asarray(v)
    if variant == "extended":
        ch = np.where(d * v > 0, p.c2 * d**2, 0.0)
        beta = p.K_grav * np.arctan(d / np.sqrt(p.h**2 - d**2))
        fgrav = p.M * p.g * np.sin(beta) * np.cos(beta)
        return (p.k2 * d**2 * d + ch * v + fgrav) / p.A
    return (p.k2 * d**2 * d + p.c2 * d**2 * v) / p.A


def trunk_radau(
    t,
    ay,
    ax,
    roll,
    p: TrunkParameters,
    variant: str,
    friction: bool = True,
    rtol: float = 1e-9,
    max_step: float | None = None,
):
    """solve_ivp Radau reference of the trunk model from rest, sampled at ``t``."""
    rhs = trunk_rhs_factory(t, ay, ax, roll, p, variant, friction)
    sol = solve_ivp(
        rhs,
        (t[0], t[-1]),
        [0.0, 0.0, 0.0],
        method="Radau",
        t_eval=t,
        rtol=rtol,
        atol=[1e-12, 1e-11, 1e-13],
        max_step=float(np.min(np.diff(t))) if max_step is None else max_step,
    )
    assert sol.success, sol.message
    d, v, z = sol.y
    return d, v, z, trunk_pressure(d, v, p, variant)
