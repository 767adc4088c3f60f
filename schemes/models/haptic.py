"""Haptic "driver integrated with the seat" pressure models (4.4, 4.5).

The trunk is taken as rigidly coupled to the seat, so the lateral pressure is the inertial plus
tilt force over the contact area:

    p*_lat = (m a_y,drv - m g phi) / A                     (4.4)

and 4.5 is the same with ``a_y,drv`` low-pass filtered by a causal Butterworth (default 2nd
order at 10 Hz: the thesis's "62.8 Hz" is 62.8 rad/s). ``phi`` is not filtered. The small-angle
tilt term ``m g phi`` is the thesis's.

References
----------
Thesis section 4.1 (4.4, 4.5); docs/MODEL.md "Haptic ... models".
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.signal

from schemes.models._validate import FloatArray, as_float_array, check_same_length, check_time
from schemes.models.filters import lti_filter

__all__ = ["butterworth_lowpass", "haptic_pressure", "haptic_pressure_filtered"]


def haptic_pressure(ay: Any, roll: Any, *, m: float, g: float, A: float) -> FloatArray:
    """Unfiltered haptic lateral pressure ``p*_lat = (m a_y,drv - m g phi) / A`` (4.4).

    Parameters
    ----------
    ay : array_like
        Lateral seat acceleration of the world [m/s^2]; ``a_y,drv = -ay``.
    roll : array_like
        Roll angle of the world [rad].
    m : float
        Inertial trunk mass [kg] (the trunk's ``m``).
    g : float
        Gravitational acceleration [m/s^2].
    A : float
        Contact area of the trunk on the side bladder [m^2].

    Returns
    -------
    numpy.ndarray
        p*_lat [Pa], positive = pressing the left side.
    """
    a = as_float_array("ay", ay)
    r = as_float_array("roll", roll)
    check_same_length("ay", a.size, roll=r)
    return (m * -a - m * g * r) / A


def butterworth_lowpass(
    t: Any, x: Any, cutoff_hz: float, order: int, *, name: str = "x"
) -> FloatArray:
    """Causal analog Butterworth low-pass, discretized exactly (first-order hold) for ``t``.

    Parameters
    ----------
    t : array_like
        Uniform sample times [s].
    x : array_like
        Signal [any unit; the output has the same].
    cutoff_hz : float
        -3 dB cut-off [Hz].
    order : int
        Filter order.
    name : str
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray
        Filtered signal, starting from rest.
    """
    b, a = scipy.signal.butter(order, 2.0 * np.pi * cutoff_hz, btype="low", analog=True)
    return lti_filter(t, x, b, a, method="foh", initial="rest", name=name)


def haptic_pressure_filtered(
    t: Any,
    ay: Any,
    roll: Any,
    *,
    m: float,
    g: float,
    A: float,
    cutoff_hz: float,
    order: int,
) -> FloatArray:
    """Haptic lateral pressure with ``a_y,drv`` low-pass filtered (4.5).

    Parameters
    ----------
    t : array_like
        Uniform sample times [s] (the filter is discretized for their step).
    ay : array_like
        Lateral seat acceleration of the world [m/s^2].
    roll : array_like
        Roll angle [rad] (not filtered).
    m : float
        Inertial trunk mass [kg].
    g : float
        Gravitational acceleration [m/s^2].
    A : float
        Contact area of the trunk on the side bladder [m^2].
    cutoff_hz : float
        -3 dB cut-off of the Butterworth low-pass on ``a_y,drv`` [Hz] (10 Hz: the thesis's
        62.8 rad/s).
    order : int
        Order of the Butterworth low-pass.

    Returns
    -------
    numpy.ndarray
        p^*_lat [Pa].

    Notes
    -----
    The Butterworth filter is the analog prototype discretized exactly (first-order hold) for
    the step of ``t`` and starts from rest, like the trunk model; a session that starts in a
    turn shows the filter's step response over the first ~0.1 s.
    """
    tt = check_time(t)
    a = as_float_array("ay", ay)
    r = as_float_array("roll", roll)
    check_same_length("t", tt.size, ay=a, roll=r)
    a_drv_f = butterworth_lowpass(tt, -a, cutoff_hz, order, name="ay")
    return (m * a_drv_f - m * g * r) / A
