"""Parameter sets: Appendix A defaults (as corrected by MODEL.md), ranges, TOML mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from models_reference import trunk_pressure

from replay.errors import ConfigError
from replay.params import describe, from_mapping, to_mapping
from schemes.models.adapters import TrunkModel
from schemes.models.parameters import (
    BladderParameters,
    FilterParameters,
    HapticParameters,
    TrunkParameters,
)


def test_appendix_a_defaults():
    p = TrunkParameters()
    expected = {
        "M": 50.0, "m": 67.0, "h": 0.45, "A": 0.016, "sigma0": 1e4, "sigma1": 0.0,
        "v_s": 0.005, "F_s": 45.0, "F_d": 30.0, "K_grav": 0.03, "K_fric": 0.1, "k2": 3e6,
        "k0": 100.0, "c2": 1e6, "c0": 200.0, "g": 9.81, "L": 0.9,
    }  # fmt: skip
    for key, value in expected.items():
        assert getattr(p, key) == value, key
    assert p.alpha == pytest.approx(math.pi / 18, rel=1e-15)  # 10 degrees, in radians
    b = BladderParameters()
    assert (b.r0, b.K_bl, b.G_bl) == (0.04, 1e7, 1.7e7)
    assert (b.offset_pa, b.ceiling_pa, b.max_delta_r) == (2e4, 1.5e5, 0.015)
    f = FilterParameters()
    assert (f.tau_hp, f.tau_lp, f.discretization) == (20.99, 0.1, "foh")
    h = HapticParameters()
    assert (h.cutoff_hz, h.order) == (10.0, 2)


def test_every_field_documented():
    for cls in (TrunkParameters, BladderParameters, FilterParameters, HapticParameters):
        for name, (_unit, doc) in describe(cls()).items():
            assert doc, f"{cls.__name__}.{name} has no doc"
    assert describe(TrunkParameters())["alpha"][0] == "rad"


def test_ranges_and_mapping():
    with pytest.raises(ConfigError, match="m = 0.0 is out of range"):
        TrunkParameters(m=0.0)
    with pytest.raises(ConfigError, match="alpha"):
        TrunkParameters(alpha=2.0)  # beyond 90 degrees: not a backrest
    with pytest.raises(ConfigError, match="order"):
        HapticParameters(order=0)
    with pytest.raises(ConfigError, match="did you mean 'sigma0'"):
        from_mapping(TrunkParameters, {"sigma_0": 1.0}, "trunk")
    p = from_mapping(TrunkParameters, {"K_fric": 0.2}, "trunk")
    assert p.K_fric == 0.2 and from_mapping(TrunkParameters, to_mapping(p)) == p


def test_vectorized_pressure_equals_the_kernel():
    """The compiled kernel's p_lat and contact_pressure against 2.17 / 3.9 written out in
    tests/models/models_reference.py (F_grav as M g sin(beta) cos(beta), beta from atan,
    where the module uses 0.5 sin(2 beta) and asin: the same value by another formula)."""
    t = np.arange(0.0, 2.0, 1e-3)
    ay = 6.0 * np.sin(2 * np.pi * 0.9 * t)
    for variant in ("extended", "original"):
        r = TrunkModel().simulate(t, ay, np.zeros_like(t), np.zeros_like(t), variant=variant)
        ref = trunk_pressure(r.d, r.v, TrunkParameters(), variant)
        assert np.abs(ref).max() > 1e4  # a real excitation: ~5e4 Pa peak at 0.6 g
        # same value by two formulas: round-off (measured 4e-12 Pa on ~5e4 Pa); 1e-12 relative
        # leaves margin, while K_grav off by 10 % already moves p_lat by 10 Pa
        np.testing.assert_allclose(r.p_lat, ref, rtol=1e-12, atol=1e-9)
        vec = TrunkModel(TrunkParameters()).contact_pressure(r.d, r.v, variant)
        np.testing.assert_allclose(vec, ref, rtol=1e-12, atol=1e-9)
