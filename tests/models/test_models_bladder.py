"""Bladder forward (2.32) and inverse (2.34-2.35) against numpy.roots and each other."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import ConfigError, ModelInputError
from schemes.models.adapters import BladderModel
from schemes.models.parameters import BladderParameters

P = BladderParameters()


def bladder_forward(delta_r, eps=0.0, params=None):
    """2.32 through its adapter."""
    return BladderModel(params or P).forward(delta_r, eps)


def bladder_inverse(p0, eps=0.0, params=None):
    """2.34-2.35 through its adapter."""
    return BladderModel(params or P).inverse(p0, eps)


def contact_from_inner(pc, eps=0.0, params=None):
    """2.35 then 2.32 through its adapter."""
    return BladderModel(params or P).contact_from_inner(pc, eps)


def _roots_reference(p0: float, eps: float, p: BladderParameters) -> float:
    """The positive real root of 2.34 as printed, by numpy.roots (companion eigenvalues)."""
    g2 = 4.0 * p.G_bl**2
    r = np.roots([g2, g2 * eps, -(math.pi**2) * p0**2, -(math.pi**2) * p0**2 * p.r0])
    real = r[np.abs(r.imag) <= 1e-9 * np.abs(r).max()].real
    pos = real[real > 0]
    assert pos.size == 1  # Descartes: exactly one positive root
    return float(pos[0])


@pytest.mark.parametrize(("p0", "pc_bar"), [(41e3, 1.09), (20e3, 0.74), (5e3, 0.41)])
def test_model_md_figures(p0, pc_bar):
    inv = bladder_inverse(p0, 0.0)
    # MODEL.md quotes two decimals in bar
    assert inv.pc / 1e5 == pytest.approx(pc_bar, abs=0.006)
    assert bool(inv.valid)


def test_against_numpy_roots_over_operating_range():
    p0 = np.logspace(-2, math.log10(2.5e5), 120)  # from 0.01 Pa to beyond the ceiling
    for eps in (0.0, 1e-5, 1e-3, 5e-3, 0.02, 0.06):
        dr = bladder_inverse(p0, eps).delta_r
        ref = np.array([_roots_reference(x, eps, P) for x in p0])
        # numpy.roots (eigenvalues of the companion matrix) is itself only accurate to ~1e-10
        # relative here; the coefficients span 30 orders of magnitude
        assert np.abs(dr - ref).max() / 1.0 <= 1e-8 * ref.max()
        assert np.all(np.abs(dr / ref - 1.0) < 1e-6)


def test_round_trip_relative_1e9():
    p0 = np.concatenate([np.logspace(-9, 5.5, 400), [1e-90, 1e-30]])
    for eps in (0.0, 1e-9, 1e-4, 1e-3, 1e-2, 0.05):
        inv = bladder_inverse(p0, eps)
        back = bladder_forward(inv.delta_r, eps)
        assert np.all(np.abs(back / p0 - 1.0) < 1e-9)
        # the cubic residual (divided by 4 G^2) is at round-off level of its largest term
        x = inv.delta_r
        q = (math.pi * p0 / (2 * P.G_bl)) ** 2
        terms = np.abs(np.stack([x**3, eps * x**2, q * x, q * P.r0]))
        resid = x**3 + eps * x**2 - q * x - q * P.r0
        assert np.all(np.abs(resid) <= 1e-13 * terms.max(axis=0))


def test_zero_pressure_and_small_limits():
    inv = bladder_inverse([0.0, 0.0, 1e-300], [0.0, 0.01, 0.0])
    assert inv.delta_r.tolist() == [0.0, 0.0, 0.0]
    assert inv.pc.tolist() == [P.offset_pa] * 3
    # p0 -> 0 asymptotes: eps = 0: dR ~ (q r0)^(1/3); eps > 0: dR ~ q r0 / eps ... (x^2 eps = q r0)
    p0 = 1e-3
    q = (math.pi * p0 / (2 * P.G_bl)) ** 2
    assert bladder_inverse(p0, 0.0).delta_r == pytest.approx((q * P.r0) ** (1 / 3), rel=1e-6)
    assert bladder_inverse(p0, 0.01).delta_r == pytest.approx(math.sqrt(q * P.r0 / 0.01), rel=1e-6)


def test_validity_flag_at_15_mm():
    p_edge = float(bladder_forward(0.015, 0.0))
    inv = bladder_inverse([p_edge * 0.999, p_edge * 1.001], 0.0)
    assert inv.valid.tolist() == [True, False]
    assert inv.delta_r[1] > 0.015  # flagged, not clipped


def test_contact_from_inner():
    # the evaluation's forward path inverts bladder_inverse's pc
    p0 = np.array([0.0, 100.0, 5e3, 41e3, 9e4])
    eps = np.array([0.0, 0.002, 0.0, 0.01, 0.004])
    inv = bladder_inverse(p0, eps)
    assert np.allclose(contact_from_inner(inv.pc, eps), p0, rtol=1e-12, atol=1e-9)
    # below the offset: no growth, so a contact pressure only through compenetration... which
    # the model gives as 0 at dR = 0
    assert contact_from_inner([0.0, 1e4], [0.01, 0.0]).tolist() == [0.0, 0.0]


def test_shapes_broadcast_and_errors():
    inv = bladder_inverse(np.full((2, 3), 1e4), 0.001)
    assert inv.delta_r.shape == (2, 3) and inv.valid.dtype == bool
    with pytest.raises(ModelInputError, match=r"p0 must be >= 0.*index 2"):
        bladder_inverse([1.0, 2.0, -3.0], 0.0)
    with pytest.raises(ModelInputError, match=r"eps must be >= 0.*index 1"):
        bladder_inverse([1.0, 2.0], [0.0, -1e-3])
    with pytest.raises(ModelInputError, match=r"p0 has a non-finite sample.*index 1"):
        bladder_inverse([1.0, np.nan], 0.0)
    with pytest.raises(ModelInputError, match="does not broadcast"):
        bladder_inverse([1.0, 2.0], [0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="G_bl"):
        BladderParameters(G_bl=0.0)
    with pytest.raises(ConfigError, match="ceiling_pa"):
        BladderParameters(ceiling_pa=1e4)


@settings(max_examples=300, deadline=None)
@given(
    p0=st.floats(min_value=1e-6, max_value=1e6),
    eps=st.floats(min_value=0.0, max_value=0.1),
    r0=st.floats(min_value=0.005, max_value=0.2),
    g_bl=st.floats(min_value=1e5, max_value=1e9),
)
def test_property_round_trip(p0, eps, r0, g_bl):
    prm = BladderParameters(r0=r0, G_bl=g_bl)
    dr = bladder_inverse(p0, eps, prm).delta_r
    assert dr > 0
    assert float(bladder_forward(dr, eps, prm)) == pytest.approx(p0, rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    p0=st.floats(min_value=1.0, max_value=2e5),
    k=st.floats(min_value=1.001, max_value=10.0),
    eps=st.floats(min_value=0.0, max_value=0.05),
)
def test_property_monotone(p0, k, eps):
    # more pressure needs more growth; more compenetration needs less
    a = bladder_inverse([p0, p0 * k], eps).delta_r
    assert a[1] > a[0]
    b = bladder_inverse(p0, [eps, eps + 1e-3]).delta_r
    assert b[1] < b[0]
