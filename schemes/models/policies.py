"""Compensation policies: how the chassis and cueing pressures become one seat command.

With ``p_ch`` the lateral contact pressure the driver would feel in the real vehicle (chassis
world) and ``p_cu`` what the motion platform already gives (cueing world), each policy returns
the contact pressure ``p0`` the seat should add (signed like ``p_lat``: positive presses the
left side).

References
----------
Thesis sections 3.2.1-3.2.3, equations 3.12 (Straight), 3.14 (Consistency conditions) and 3.15
(Split&Splice); docs/MODEL.md "Compensation policies".
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from replay.errors import ModelInputError
from schemes.models._validate import FloatArray, as_float_array

__all__ = ["POLICIES", "consistency", "split_splice", "straight"]


def _pair(p_ch: Any, p_cu: Any) -> tuple[FloatArray, FloatArray]:
    a = as_float_array("p_ch", p_ch, ndim1=False)
    b = as_float_array("p_cu", p_cu, ndim1=False)
    if a.shape != b.shape:
        raise _shape_error("p_cu", b.shape, a.shape)
    return a, b


def _shape_error(name: str, got: tuple[int, ...], want: tuple[int, ...]) -> Exception:
    return ModelInputError(f"{name} has shape {got} but p_ch has shape {want}: they must match")


def straight(p_ch: Any, p_cu: Any, f_vest_ch: Any = None) -> FloatArray:
    """Straight policy, ``p0 = p_ch - p_cu`` (3.12).

    Parameters
    ----------
    p_ch, p_cu : array_like
        Chassis and cueing lateral pressure [Pa].
    f_vest_ch : ignored
        Accepted so that every entry of :data:`POLICIES` has one call form.

    Returns
    -------
    numpy.ndarray
        Contact pressure to add ``p0`` [Pa].
    """
    a, b = _pair(p_ch, p_cu)
    return a - b


def consistency(p_ch: Any, p_cu: Any, f_vest_ch: Any) -> FloatArray:
    """Consistency-conditions policy (3.14).

    ``p0 = p_ch - p_cu`` where ``sign(p_ch) = sign(p_cu)``, ``|p_ch| >= |p_cu|`` and
    ``sign(p_ch) = sign(f_vest_ch)`` (the vestibular-filtered chassis specific force, 3.13, agrees
    with the pressure's side); otherwise ``p0 = p_ch``. Signs are those of :func:`numpy.sign`, so
    an exact zero is its own side.

    Parameters
    ----------
    p_ch, p_cu : array_like
        Chassis and cueing lateral pressure [Pa].
    f_vest_ch : array_like
        Vestibular-filtered lateral specific force of the chassis world [m/s^2] (same sign
        convention as ``p_lat``: positive when the trunk is pushed left).

    Returns
    -------
    numpy.ndarray
        Contact pressure to add ``p0`` [Pa].
    """
    a, b = _pair(p_ch, p_cu)
    f = as_float_array("f_vest_ch", f_vest_ch, ndim1=False)
    if f.shape != a.shape:
        raise _shape_error("f_vest_ch", f.shape, a.shape)
    s = np.sign(a)
    ok = (s == np.sign(b)) & (np.abs(a) >= np.abs(b)) & (s == np.sign(f))
    return np.where(ok, a - b, a)


def split_splice(p_ch: Any, p_cu: Any, f_vest_ch: Any = None) -> FloatArray:
    """Split&Splice policy (3.15), the default.

    Each signal is split into its positive part ``p+ = max(p, 0)`` and negative part
    ``p- = min(p, 0)``; per part ``p0± = p_ch± - p_cu±`` where ``|p_ch±| >= |p_cu±|``, else 0;
    ``p0 = p0+ + p0-``. Hence ``p0`` is always between 0 and ``p_ch``.

    Parameters
    ----------
    p_ch, p_cu : array_like
        Chassis and cueing lateral pressure [Pa].
    f_vest_ch : ignored
        Accepted so that every entry of :data:`POLICIES` has one call form.

    Returns
    -------
    numpy.ndarray
        Contact pressure to add ``p0`` [Pa].
    """
    a, b = _pair(p_ch, p_cu)
    a_pos, a_neg = np.maximum(a, 0.0), np.minimum(a, 0.0)
    b_pos, b_neg = np.maximum(b, 0.0), np.minimum(b, 0.0)
    pos = np.where(a_pos >= b_pos, a_pos - b_pos, 0.0)
    neg = np.where(-a_neg >= -b_neg, a_neg - b_neg, 0.0)
    return pos + neg


PolicyFn = Callable[[Any, Any, Any], FloatArray]

POLICIES: dict[str, PolicyFn] = {
    "straight": straight,
    "consistency": consistency,
    "split_splice": split_splice,
}
"""Policy id -> function ``(p_ch, p_cu, f_vest_ch) -> p0``; only ``consistency`` uses f_vest_ch."""
