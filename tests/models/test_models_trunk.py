"""Trunk model (2.16 / 3.10) against scipy's Radau on the same interpolated inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from models_reference import trunk_inputs, trunk_pressure, trunk_radau
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from replay.errors import ConfigError, ModelInputError
from schemes.models.adapters import TrunkModel
from schemes.models.parameters import TrunkParameters

P = TrunkParameters()


def simulate(t, ay, ax, roll, params=None, variant="extended", **kw):
    """The trunk model through its adapter: ``params`` mapped onto the named parameters."""
    return TrunkModel(params or P).simulate(t, ay, ax, roll, variant, **kw)


def _manoeuvre(name: str):
    """(t, ay, ax, roll) of the test manoeuvres; a few seconds each to keep Radau quick."""
    if name == "step":  # 0.8 g step, then release: stick-slip at both edges
        t = np.arange(0.0, 2.5, 1e-3)
        ay = np.where((t > 0.3) & (t < 1.5), 0.8 * 9.81, 0.0)
        return t, ay, np.zeros_like(t), np.zeros_like(t)
    if name == "sine":  # slalom with roll, sampled at 250 Hz (substeps inside the model)
        t = np.arange(0.0, 2.0, 4e-3)
        return (
            t,
            4.0 * np.sin(2 * np.pi * 0.8 * t),
            1.0 * np.cos(2 * np.pi * 0.4 * t),
            0.03 * np.sin(2 * np.pi * 0.8 * t + 0.3),
        )
    if name == "small_sine":  # friction-dominated: the trunk sticks between reversals
        t = np.arange(0.0, 2.0, 1e-3)
        return t, 0.3 * np.sin(2 * np.pi * 1.0 * t), np.zeros_like(t), np.zeros_like(t)
    if name == "random":  # band-limited random drive on all three inputs
        rng = np.random.default_rng(7)
        t = np.arange(0.0, 1.2, 1e-3)
        b, a = scipy.signal.butter(4, 4.0, fs=1000.0)
        w = scipy.signal.lfilter(b, a, rng.standard_normal((3, t.size)), axis=1)
        w /= np.abs(w).max(axis=1, keepdims=True)
        return t, 5.0 * w[0], 3.0 * w[1], 0.02 * w[2]
    if name == "braking":  # hard braking: N < 0 (trunk leaves the backrest), g_N -> 0.05
        t = np.arange(0.0, 2.2, 1e-3)
        ax = np.where((t > 0.4) & (t < 1.6), -9.0, 0.0)
        return t, 2.5 * np.sin(2 * np.pi * 0.7 * t), ax, np.zeros_like(t)
    if name == "jittered":  # non-uniform time base
        rng = np.random.default_rng(3)
        t = np.cumsum(rng.uniform(0.5e-3, 2.0e-3, 1500))
        t -= t[0]
        return t, 3.0 * np.sin(2 * np.pi * 0.6 * t), np.zeros_like(t), np.zeros_like(t)
    raise KeyError(name)


CASES = [
    (name, "extended") for name in ("step", "sine", "small_sine", "random", "braking", "jittered")
]
CASES += [(name, "original") for name in ("sine", "small_sine", "braking")]


@pytest.mark.parametrize(("name", "variant"), CASES)
def test_against_radau(name, variant):
    t, ay, ax, roll = _manoeuvre(name)
    if name == "braking":
        # the manoeuvre must really detach the trunk: normal force 2.9 negative
        normal = P.m * ax * math.cos(P.alpha) + P.M * P.g * math.sin(P.alpha)
        assert normal.min() < -400.0
    res = simulate(t, ay, ax, roll, P, variant)
    d, v, z, p = trunk_radau(t, ay, ax, roll, P, variant)
    peak = np.abs(p).max()
    assert peak > 100.0  # a real excitation, not a trivially small one
    # the acceptance bound: 0.5 % of the peak pressure (measured: below 1e-4)
    assert np.abs(res.p_lat - p).max() < 5e-3 * peak
    # states too: d to 0.5 % of its peak; the bristle state through the friction force it
    # makes, sigma0 z, to 0.2 % of the peak contact force (measured: 0.07 %, at the sample where
    # the braking ends and g(v) jumps twentyfold; elsewhere far below)
    assert np.abs(res.d - d).max() < 5e-3 * np.abs(d).max()
    assert P.sigma0 * np.abs(res.z - z).max() < 2e-3 * peak * P.A


def test_sanity_one_g():
    """MODEL.md: a sustained 1 g left turn settles at d ~ -0.060 m and p_lat ~ -41 kPa."""
    t = np.arange(0.0, 20.0, 1e-3)
    ay = np.full_like(t, 9.81)
    zero = np.zeros_like(t)
    res = simulate(t, ay, zero, zero)
    assert res.d[-1] == pytest.approx(-0.060, abs=1e-3)
    assert res.p_lat[-1] == pytest.approx(-41e3, abs=1e3)
    # independent check: static equilibrium of 3.10 without friction, found by brentq; the
    # friction force can hold the trunk at most F_s' away (tangent stiffness bound)
    fs = P.K_fric * (math.atan(P.M * P.g * math.sin(P.alpha)) / math.pi + 0.55) * P.F_s

    def residual(d):
        beta = P.K_grav * math.atan(d / math.sqrt(P.h**2 - d**2))
        return -P.m * 9.81 - (P.k2 * d**2 + P.k0) * d + P.M * P.g * math.sin(beta) * math.cos(beta)

    d_eq = brentq(residual, -0.2, 0.0)
    k_tan = 3 * P.k2 * d_eq**2 + P.k0
    assert abs(res.d[-1] - d_eq) <= fs / k_tan * 1.01
    assert abs(res.v[-1]) < 1e-6


@pytest.mark.parametrize("variant", ["original", "extended"])
def test_no_friction_no_gravity_is_a_spring_damper(variant):
    """K_fric = K_grav = 0: 2.16 is the plain nonlinear spring-damper (3.10: with 3.3 damping)."""
    p = dataclasses.replace(P, K_fric=0.0, K_grav=0.0)
    t, ay, ax, roll = _manoeuvre("sine")
    res = simulate(t, ay, ax, roll, p, variant)
    fext, _ = trunk_inputs(ay, ax, roll, p)

    def rhs(tt, y):
        d, v = y
        damping = p.c2 * d**2 if (variant == "original" or d * v > 0) else 0.0
        f = np.interp(tt, t, fext)
        return [v, (f - (p.k2 * d**2 + p.k0) * d - (damping + p.c0) * v) / p.m]

    sol = solve_ivp(rhs, (t[0], t[-1]), [0.0, 0.0], method="Radau", t_eval=t, rtol=1e-9, atol=1e-13)
    assert sol.success
    p_ref = trunk_pressure(sol.y[0], sol.y[1], p, variant)
    # no stiffness left: the 3rd-order substep scheme at 1 ms is far inside 1e-4 of the peak
    assert np.abs(res.p_lat - p_ref).max() < 1e-4 * np.abs(p_ref).max()
    assert np.all(res.z == 0.0)


def test_deterministic_bit_for_bit():
    t, ay, ax, roll = _manoeuvre("random")
    a = simulate(t, ay, ax, roll)
    b = simulate(t.copy(), ay.copy(), ax.copy(), roll.copy())
    for x, y in zip(a, b, strict=True):
        assert x.tobytes() == y.tobytes()


def test_variants_differ_by_gravity_and_hysteresis():
    t, ay, ax, roll = _manoeuvre("sine")
    e = simulate(t, ay, ax, roll, variant="extended")
    o = simulate(t, ay, ax, roll, variant="original")
    assert np.abs(e.p_lat - o.p_lat).max() > 100.0


def test_single_sample_is_rest():
    r = simulate([0.0], [9.81], [0.0], [0.0])
    assert r.d.tolist() == [0.0] and r.p_lat.tolist() == [0.0]


def test_bad_inputs_name_argument_and_index():
    t = np.arange(10) * 1e-3
    z = np.zeros(10)
    bad = z.copy()
    bad[4] = np.nan
    with pytest.raises(ModelInputError, match=r"ay .*index 4"):
        simulate(t, bad, z, z)
    with pytest.raises(ModelInputError, match=r"roll .*index 4"):
        simulate(t, z, z, np.where(np.arange(10) == 4, np.inf, 0.0))
    t2 = t.copy()
    t2[6] = t2[5]
    with pytest.raises(ModelInputError, match=r"t is not strictly increasing.*index 6"):
        simulate(t2, z, z, z)
    with pytest.raises(ModelInputError, match=r"ax has 9 samples but t has 10"):
        simulate(t, z, z[:9], z)
    with pytest.raises(ConfigError, match="variant"):
        simulate(t, z, z, z, variant="both")
    with pytest.raises(ConfigError, match=r"M = -1.0 is out of range"):
        TrunkParameters(M=-1.0)
    with pytest.raises(ConfigError, match=r"h = 0.0 is out of range"):
        TrunkParameters(h=0.0)


def test_displacement_beyond_h_is_an_error():
    # a 5 cm trunk height: a 1 g turn pushes d past h (the gravity term needs |d| < h)
    p = dataclasses.replace(P, h=0.05)
    t = np.arange(0.0, 2.0, 1e-3)
    ay = np.where(t > 1.0, 9.81, 0.0)
    z = np.zeros_like(t)
    with pytest.raises(ModelInputError, match=r"\|d\| >= h = 0.05 m.*first bad index (\d+)") as ei:
        simulate(t, ay, z, z, p)
    idx = int(str(ei.value).split("first bad index ")[1].split(")")[0])
    assert 1000 < idx < 2000


@settings(max_examples=25, deadline=None)
@given(
    amp=st.floats(0.1, 9.0),
    freq=st.floats(0.1, 5.0),
    brake=st.floats(-9.0, 3.0),
    roll=st.floats(-0.05, 0.05),
    variant=st.sampled_from(["extended", "original"]),
)
def test_property_mirror_symmetry(amp, freq, brake, roll, variant):
    """Every force of 2.16 / 3.10 is odd in (d, v, z, a_y, phi): the mirrored manoeuvre gives
    the mirrored trajectory, exactly (negation is exact in floating point)."""
    t = np.arange(0.0, 1.0, 1e-3)
    ay = amp * np.sin(2 * np.pi * freq * t) + 0.3 * amp
    ax = np.full_like(t, brake)
    ph = roll * np.cos(2 * np.pi * freq * t)
    a = simulate(t, ay, ax, ph, variant=variant)
    b = simulate(t, -ay, ax, -ph, variant=variant)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, -y)
