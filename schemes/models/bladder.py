"""Inflatable side bladder: contact pressure from radial growth and its exact inverse.

A bladder of rest radius ``r0`` grown by ``dR`` and pressed by the trunk with compenetration
``eps`` gives the contact pressure (2.32)

    p0 = (2 G_bl dR / pi) * sqrt((dR + eps) / (dR + r0)).

The inverse (2.34) is the unique positive root of

    4 G_bl^2 dR^3 + 4 G_bl^2 eps dR^2 - pi^2 p0^2 dR - pi^2 p0^2 r0 = 0

(one sign change, Descartes), and the inner pressure is ``pc = offset + K_bl dR`` (2.35 with the
0.2 bar offset). The model assumes ``dR < 1.5 cm``; beyond it samples are flagged, not hidden.

References
----------
Thesis section 2.3 (2.18-2.35); docs/MODEL.md "Inflatable bladder model" (G_bl = 1.7e7 Pa/m).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba
import numpy as np

from replay.errors import ModelInputError
from schemes.models._validate import FloatArray, as_float_array

__all__ = ["BladderInverse", "bladder_forward", "bladder_inverse", "contact_from_inner"]

_MAX_NEWTON = 60
_P0_ZERO = 1e-100  # [Pa] below this p0 counts as 0 (q = (pi p0 / 2G)^2 would underflow)


class BladderInverse(NamedTuple):
    """Result of :func:`bladder_inverse`."""

    delta_r: FloatArray
    """Radial growth of the bladder dR [m] (>= 0)."""
    pc: FloatArray
    """Inner pressure ``offset + K_bl dR`` [Pa], not clipped to the ceiling."""
    valid: np.ndarray
    """``dR < max_delta_r``: inside the validity range of the model (bool)."""


def _nonneg(name: str, x: Any) -> FloatArray:
    arr = as_float_array(name, x, ndim1=False)
    neg = arr < 0
    if neg.any():
        idx = np.unravel_index(int(np.argmax(neg)), arr.shape)
        where = idx[0] if len(idx) == 1 else idx
        raise ModelInputError(f"{name} must be >= 0 [Pa or m]; got {arr[idx]!r} at index {where}")
    return arr


def _broadcast(a: FloatArray, b: FloatArray, na: str, nb: str) -> tuple[FloatArray, FloatArray]:
    try:
        x, y = np.broadcast_arrays(a, b)
    except ValueError:
        raise ModelInputError(
            f"{nb} has shape {b.shape}, which does not broadcast with {na} of shape {a.shape}"
        ) from None
    return x, y


def bladder_forward(delta_r: Any, eps: Any = 0.0, *, G_bl: float, r0: float) -> FloatArray:
    """Contact pressure of a bladder from its radial growth (2.32).

    ``p0 = (2 G_bl dR / pi) sqrt((dR + eps) / (dR + r0))``.

    Parameters
    ----------
    delta_r : array_like
        Radial growth dR [m], >= 0.
    eps : array_like, default 0
        Compenetration of the trunk into the bladder [m], >= 0 (``max(d, 0)`` for the left
        bladder, ``max(-d, 0)`` for the right one, 2.28-2.29).
    G_bl : float
        Contact stiffness of the bladder [Pa/m].
    r0 : float
        Rest radius of the bladder [m].

    Returns
    -------
    numpy.ndarray
        Contact pressure p0 [Pa].
    """
    dr, e = _broadcast(_nonneg("delta_r", delta_r), _nonneg("eps", eps), "delta_r", "eps")
    return (2.0 * G_bl * dr / np.pi) * np.sqrt((dr + e) / (dr + r0))


@numba.njit(cache=True, nogil=True)
def _positive_root(q: FloatArray, eps: FloatArray, r0: float) -> FloatArray:  # pragma: no cover
    """Unique positive root of ``f(x) = x^3 + eps x^2 - q x - q r0`` (q > 0, eps >= 0).

    ``f`` is convex for x > 0 and ``f(0) < 0``, so Newton's method started at an upper bound of
    the root decreases monotonically onto it; iteration stops when a step no longer decreases
    x (machine precision). Upper bounds: for ``x >= max(sqrt(2q), cbrt(2 q r0))``,
    ``x^3 >= q x + q r0`` so ``f(x) >= 0``; with eps > 0 also the positive root of
    ``eps x^2 = q x + q r0`` bounds it. Compiled loop, one sample at a time.
    """
    out = np.empty(q.shape[0])
    for i in range(q.shape[0]):
        qi = q[i]
        ei = eps[i]
        x = max(math.sqrt(2.0 * qi), (2.0 * qi * r0) ** (1.0 / 3.0))
        if ei > 0.0:
            xe = (qi + math.sqrt(qi * qi + 4.0 * ei * qi * r0)) / (2.0 * ei)
            if xe < x:  # also false when xe overflowed to inf
                x = xe
        for _ in range(_MAX_NEWTON):
            f = ((x + ei) * x - qi) * x - qi * r0
            df = (3.0 * x + 2.0 * ei) * x - qi
            if not (df > 0.0):
                break
            step = f / df
            xn = x - step
            # convexity keeps x >= root; a non-positive step or no decrease means converged
            if not (step > 0.0) or not (xn < x):
                break
            x = xn
        out[i] = x
    return out


def bladder_inverse(
    p0: Any,
    eps: Any = 0.0,
    *,
    G_bl: float,
    r0: float,
    K_bl: float,
    offset_pa: float,
    max_delta_r: float,
) -> BladderInverse:
    """Radial growth and inner pressure that give the contact pressure ``p0`` (2.34-2.35).

    Parameters
    ----------
    p0 : array_like
        Desired contact pressure [Pa], >= 0 (a negative value is an error: a bladder only pushes).
    eps : array_like, default 0
        Compenetration [m], >= 0; broadcast against ``p0``.
    G_bl : float
        Contact stiffness of the bladder [Pa/m] (2.32).
    r0 : float
        Rest radius of the bladder [m].
    K_bl : float
        Inner pressure per unit radial growth [Pa/m] (2.35).
    offset_pa : float
        Inner pressure offset [Pa] (0.2 bar).
    max_delta_r : float
        Validity limit of the model on dR [m].

    Returns
    -------
    BladderInverse
        ``delta_r`` [m] (0 where ``p0 = 0``, or below 1e-100 Pa), ``pc = offset_pa + K_bl * delta_r`` [Pa] and
        ``valid = delta_r < max_delta_r``.

    Notes
    -----
    The cubic of 2.34 is solved by Newton's method from an upper bound, which converges
    monotonically (the cubic is convex for dR > 0) to machine precision; it agrees with
    :func:`numpy.roots` and round-trips through :func:`bladder_forward` to ~1e-15 relative.
    """
    pr, e = _broadcast(_nonneg("p0", p0), _nonneg("eps", eps), "p0", "eps")
    shape = pr.shape
    pr = pr.ravel()
    e = np.ascontiguousarray(e).ravel()
    # divide 2.34 by 4 G^2: x^3 + eps x^2 - q x - q r0 = 0, q = (pi p0 / (2 G))^2
    q = (np.pi * pr / (2.0 * G_bl)) ** 2
    dr = np.zeros(pr.shape)
    pos = pr > _P0_ZERO
    if pos.any():
        dr[pos] = _positive_root(
            np.ascontiguousarray(q[pos]), np.ascontiguousarray(e[pos]), float(r0)
        )
    out: FloatArray = dr.reshape(shape)
    return BladderInverse(out, offset_pa + K_bl * out, out < max_delta_r)


def contact_from_inner(
    pc: Any, eps: Any = 0.0, *, G_bl: float, r0: float, K_bl: float, offset_pa: float
) -> FloatArray:
    """Contact pressure delivered by a bladder at inner pressure ``pc`` (2.35 then 2.32).

    ``dR = max(pc - offset_pa, 0) / K_bl`` and ``p0 = bladder_forward(dR, eps)``: below the
    offset the bladder does not touch the trunk beyond its compenetration.

    Parameters
    ----------
    pc : array_like
        Inner pressure [Pa] (finite; values below the offset give dR = 0).
    eps : array_like, default 0
        Compenetration [m], >= 0.
    G_bl : float
        Contact stiffness of the bladder [Pa/m] (2.32).
    r0 : float
        Rest radius of the bladder [m].
    K_bl : float
        Inner pressure per unit radial growth [Pa/m] (2.35).
    offset_pa : float
        Inner pressure offset [Pa].

    Returns
    -------
    numpy.ndarray
        Contact pressure p0 [Pa].
    """
    arr = as_float_array("pc", pc, ndim1=False)
    return bladder_forward(np.maximum(arr - offset_pa, 0.0) / K_bl, eps, G_bl=G_bl, r0=r0)
