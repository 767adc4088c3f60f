"""The adapters map every field of a parameter set onto the model functions' named parameters.

A field an adapter forgot would silently keep the function's caller-side value (there is no
default left to fall back on, so a forgotten keyword is a TypeError), or be passed to the wrong
name; each test changes fields one at a time and checks the output against the model written
out here by hand or against the named function called with hand-written keywords.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal

from replay.errors import ConfigError
from schemes.models.adapters import (
    TRUNK_MODEL_FIELDS,
    BladderModel,
    FilterModel,
    HapticModel,
    PolicyModel,
    TrunkModel,
)
from schemes.models.parameters import (
    BladderParameters,
    FilterParameters,
    HapticParameters,
    TrunkParameters,
)
from schemes.models.policies import consistency
from schemes.models.trunk import simulate_trunk


def _drive() -> tuple[np.ndarray, ...]:
    t = np.arange(0.0, 1.5, 1e-3)
    ay = 7.0 * np.sin(2 * np.pi * 0.8 * t)
    ax = -3.0 * np.sin(2 * np.pi * 0.5 * t)
    roll = 0.03 * np.sin(2 * np.pi * 0.8 * t)
    return t, ay, ax, roll


def test_the_trunk_adapter_passes_every_field_the_model_reads() -> None:
    fields = {f.name for f in dataclasses.fields(TrunkParameters)}
    assert set(TRUNK_MODEL_FIELDS) == fields - {"L"}  # L: the driver's height, not in 2.16
    t, ay, ax, roll = _drive()
    base = TrunkParameters(sigma1=5.0)  # sigma1 = 0 by default: a change must show
    ref = TrunkModel(base).simulate(t, ay, ax, roll).p_lat
    for name in TRUNK_MODEL_FIELDS:
        value = getattr(base, name)
        changed = dataclasses.replace(base, **{name: value * 1.2 if value else 0.1})
        out = TrunkModel(changed).simulate(t, ay, ax, roll).p_lat
        assert np.abs(out - ref).max() > 0, f"{name} does not reach simulate_trunk"


def test_the_trunk_adapter_equals_the_named_call() -> None:
    t, ay, ax, roll = _drive()
    p = TrunkParameters(m=70.0, M=52.0, K_fric=0.2, c0=250.0, sigma1=3.0)
    named = simulate_trunk(
        t, ay, ax, roll,
        M=52.0, m=70.0, h=0.45, A=0.016, alpha=math.radians(10.0), sigma0=1.0e4, sigma1=3.0,
        v_s=0.005, F_s=45.0, F_d=30.0, K_grav=0.03, K_fric=0.2, k2=3.0e6, k0=100.0, c2=1.0e6,
        c0=250.0, g=9.81, variant="original",
    )  # fmt: skip
    via = TrunkModel(p).simulate(t, ay, ax, roll, "original")
    for a, b in zip(named, via, strict=True):
        assert np.array_equal(a, b)


def test_the_trunk_pressure_and_forces_by_hand() -> None:
    p = TrunkParameters(k2=2.0e6, c2=5.0e5, M=40.0, h=0.5, K_grav=0.05, A=0.02, m=60.0)
    d = np.array([0.01, -0.02, 0.015])
    v = np.array([0.1, 0.05, -0.1])
    ch = np.where(d * v > 0, p.c2 * d**2, 0.0)
    beta = p.K_grav * np.arctan(d / np.sqrt(p.h**2 - d**2))
    fgrav = p.M * p.g * np.sin(beta) * np.cos(beta)
    ext = (p.k2 * d**3 + ch * v + fgrav) / p.A  # 3.9
    np.testing.assert_allclose(TrunkModel(p).contact_pressure(d, v), ext, rtol=1e-12)
    orig = (p.k2 * d**3 + p.c2 * d**2 * v) / p.A  # 2.17
    np.testing.assert_allclose(TrunkModel(p).contact_pressure(d, v, "original"), orig, rtol=1e-12)
    ay, roll, ax = np.array([3.0]), np.array([0.02]), np.array([-4.0])
    assert TrunkModel(p).external_force(ay, roll)[0] == pytest.approx(
        -p.m * 3.0 - p.m * p.g * math.sin(0.02)
    )
    n = p.m * -4.0 * math.cos(p.alpha) + p.M * p.g * math.sin(p.alpha)
    assert TrunkModel(p).friction_scale(ax)[0] == pytest.approx(math.atan(n) / math.pi + 0.55)


def test_the_haptic_adapter_by_hand() -> None:
    trunk = TrunkParameters(m=60.0, A=0.02, g=9.8)
    ay, roll = np.array([5.0, -2.0]), np.array([0.01, 0.0])
    expected = (60.0 * -ay - 60.0 * 9.8 * roll) / 0.02  # 4.4
    np.testing.assert_allclose(HapticModel(trunk).pressure(ay, roll), expected, rtol=1e-14)
    # 4.5: the Butterworth of the chosen order and cut-off, by scipy.signal.lsim
    t = np.arange(0.0, 1.0, 1e-3)
    a = 4.0 * np.sin(2 * np.pi * 3.0 * t)
    haptic = HapticParameters(cutoff_hz=4.0, order=3)
    b, den = scipy.signal.butter(3, 2 * np.pi * 4.0, analog=True)
    _, a_f, _ = scipy.signal.lsim((b, den), -a, t)
    got = HapticModel(trunk, haptic).pressure_filtered(t, a, np.zeros_like(t))
    np.testing.assert_allclose(got, 60.0 * a_f / 0.02, rtol=0, atol=1e-6 * np.abs(got).max())


def test_the_bladder_adapter_by_hand() -> None:
    p = BladderParameters(r0=0.05, G_bl=2.0e7, K_bl=8.0e6, offset_pa=1.5e4, max_delta_r=0.004)
    dr, eps = 0.005, 0.002
    p0 = 2 * p.G_bl * dr / math.pi * math.sqrt((dr + eps) / (dr + p.r0))  # 2.32
    model = BladderModel(p)
    assert float(model.forward(dr, eps)) == pytest.approx(p0, rel=1e-14)
    inv = model.inverse(p0, eps)
    assert float(inv.delta_r) == pytest.approx(dr, rel=1e-12)
    assert float(inv.pc) == pytest.approx(p.offset_pa + p.K_bl * dr, rel=1e-12)  # 2.35
    assert not bool(inv.valid)  # 5 mm > max_delta_r = 4 mm
    assert float(model.contact_from_inner(p.offset_pa + p.K_bl * dr, eps)) == pytest.approx(
        p0, rel=1e-12
    )


@pytest.mark.parametrize("method", ["foh", "zoh"])
def test_the_filter_adapter_uses_its_time_constants_and_method(method: str) -> None:
    f = FilterParameters(tau_hp=3.0, tau_lp=0.05, discretization=method)
    t = np.arange(0.0, 2.0, 1e-3)
    u = np.sin(2 * np.pi * 1.5 * t)
    for got, ss in (
        (FilterModel(f).tactile(t, u), scipy.signal.tf2ss([3.0, 0.0], [3.0, 1.0])),  # W_hp
        (FilterModel(f).valve(t, u), scipy.signal.tf2ss([1.0], [0.05, 1.0])),  # W_lp
    ):
        if method == "foh":  # exact for the linear interpolant, like lsim
            _, ref, _ = scipy.signal.lsim(ss, u, t)
        else:  # exact for the held input
            _, ref, _ = scipy.signal.dlsim((*scipy.signal.cont2discrete(ss, 1e-3, "zoh"),), u)
        np.testing.assert_allclose(got, np.ravel(ref), rtol=0, atol=1e-9)


def test_the_policy_adapter() -> None:
    p_ch, p_cu, f = np.array([1e4, -2e3]), np.array([4e3, 1e3]), np.array([1.0, -1.0])
    np.testing.assert_array_equal(
        PolicyModel("consistency").apply(p_ch, p_cu, f), consistency(p_ch, p_cu, f)
    )
    with pytest.raises(ConfigError, match="'straigth' is not one of"):
        PolicyModel("straigth")
