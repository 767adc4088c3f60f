"""Haptic pressure models (4.4, 4.5) against closed forms and scipy.signal.lsim."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal

from replay.errors import ModelInputError
from schemes.models.adapters import HapticModel
from schemes.models.parameters import HapticParameters, TrunkParameters

P = TrunkParameters()


def haptic_pressure(ay, roll, trunk=None):
    """4.4 through its adapter."""
    return HapticModel(trunk or P).pressure(ay, roll)


def haptic_pressure_filtered(t, ay, roll, trunk=None, haptic=None):
    """4.5 through its adapter."""
    return HapticModel(trunk or P, haptic or HapticParameters()).pressure_filtered(t, ay, roll)


def test_unfiltered_closed_form():
    # 1 g left turn: driver pushed right, p* = -m g / A = -67 * 9.81 / 0.016 = -41 078 Pa
    p = haptic_pressure([9.81, 0.0, 0.0], [0.0, 0.05, 0.0], P)
    assert p[0] == pytest.approx(-67.0 * 9.81 / 0.016, rel=1e-15)
    assert p[1] == pytest.approx(-67.0 * 9.81 * 0.05 / 0.016, rel=1e-15)  # small-angle tilt
    assert p[2] == 0.0
    q = haptic_pressure([1.0], [0.0], dataclasses.replace(P, m=50.0, A=0.02))
    assert q[0] == pytest.approx(-50.0 / 0.02)


@pytest.mark.parametrize(("order", "cutoff"), [(2, 10.0), (1, 3.0), (4, 25.0)])
def test_filtered_against_lsim(order, cutoff):
    t = np.arange(0.0, 4.0, 1e-3)
    rng = np.random.default_rng(order)
    ay = np.cumsum(rng.standard_normal(t.size)) * 0.05 + np.where(t > 1.0, 5.0, 0.0)
    roll = 0.02 * np.sin(2.0 * t)
    hp = HapticParameters(cutoff_hz=cutoff, order=order)
    p = haptic_pressure_filtered(t, ay, roll, P, hp)
    b, a = scipy.signal.butter(order, 2 * np.pi * cutoff, analog=True)
    _, a_f, _ = scipy.signal.lsim((b, a), -ay, t)
    ref = (P.m * a_f - P.m * P.g * roll) / P.A
    # exact discretization of the same analog filter: round-off only
    assert np.abs(p - ref).max() < 1e-8 * np.abs(ref).max()


def test_filtered_settles_to_unfiltered_and_has_10hz_cutoff():
    t = np.arange(0.0, 2.0, 1e-3)
    ay = np.full_like(t, 9.81)
    roll = np.full_like(t, 0.01)
    p = haptic_pressure_filtered(t, ay, roll)
    assert p[-1] == pytest.approx(haptic_pressure(ay, roll)[-1], rel=1e-9)
    # the default low-pass at 10 Hz: a 10 Hz sine comes out at 1/sqrt(2)
    t = np.arange(0.0, 3.0, 1e-3)
    ay = np.sin(2 * np.pi * 10.0 * t)
    y = haptic_pressure_filtered(t, ay, np.zeros_like(t)) * P.A / -P.m
    amp = np.abs(y[t > 2.0]).max()
    assert amp == pytest.approx(2**-0.5, rel=2e-3)  # sampled peak of a 1 kHz-sampled sine


def test_errors():
    t = np.arange(5) * 1e-3
    with pytest.raises(ModelInputError, match="roll has 4 samples but t has 5"):
        haptic_pressure_filtered(t, np.zeros(5), np.zeros(4))
    with pytest.raises(ModelInputError, match=r"ay has a non-finite sample.*index 2"):
        haptic_pressure([0.0, 0.0, np.inf], [0.0, 0.0, 0.0])
    with pytest.raises(ModelInputError, match="uniformly sampled"):
        haptic_pressure_filtered([0.0, 0.001, 0.003], np.zeros(3), np.zeros(3))
