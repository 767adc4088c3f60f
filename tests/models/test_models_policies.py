"""Compensation policies (3.12, 3.14, 3.15): every sign case, by table, and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from replay.errors import ModelInputError
from schemes.models.policies import POLICIES, consistency, split_splice, straight

# (p_ch, p_cu, f_vest_ch, straight, consistency, split_splice), worked out by hand from MODEL.md
TABLE = [
    # same side, chassis larger: every policy subtracts (consistency needs f_vest on that side)
    (5.0, 3.0, 1.0, 2.0, 2.0, 2.0),
    (-5.0, -3.0, -1.0, -2.0, -2.0, -2.0),
    # same side, vestibular cue on the other side: consistency keeps p_ch
    (5.0, 3.0, -1.0, 2.0, 5.0, 2.0),
    (-5.0, -3.0, 1.0, -2.0, -5.0, -2.0),
    (5.0, 3.0, 0.0, 2.0, 5.0, 2.0),
    # same side, platform already larger: straight reverses, consistency keeps p_ch, S&S gives 0
    (3.0, 5.0, 1.0, -2.0, 3.0, 0.0),
    (-3.0, -5.0, -1.0, 2.0, -3.0, 0.0),
    # opposite sides: straight adds, consistency keeps p_ch, S&S keeps p_ch (the cueing part on
    # the other side is never cancelled)
    (5.0, -3.0, 1.0, 8.0, 5.0, 5.0),
    (-5.0, 3.0, -1.0, -8.0, -5.0, -5.0),
    (3.0, -5.0, 1.0, 8.0, 3.0, 3.0),
    (-3.0, 5.0, -1.0, -8.0, -3.0, -3.0),
    # zeros
    (0.0, 3.0, 1.0, -3.0, 0.0, 0.0),
    (0.0, -3.0, -1.0, 3.0, 0.0, 0.0),
    (4.0, 0.0, 1.0, 4.0, 4.0, 4.0),  # sign(0) != sign(4): consistency keeps p_ch = 4 anyway
    (-4.0, 0.0, -1.0, -4.0, -4.0, -4.0),
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    # equal magnitudes, same side: >= holds, the difference is 0
    (3.0, 3.0, 1.0, 0.0, 0.0, 0.0),
    (-3.0, -3.0, -1.0, 0.0, 0.0, 0.0),
]


@pytest.mark.parametrize(("p_ch", "p_cu", "f", "s", "c", "ss"), TABLE)
def test_sign_table(p_ch, p_cu, f, s, c, ss):
    assert straight(p_ch, p_cu) == s
    assert consistency(p_ch, p_cu, f) == c
    assert split_splice(p_ch, p_cu) == ss


def test_vectorized_table_and_registry():
    arr = np.array(TABLE)
    p_ch, p_cu, f = arr[:, 0], arr[:, 1], arr[:, 2]
    for name, col in (("straight", 3), ("consistency", 4), ("split_splice", 5)):
        np.testing.assert_array_equal(POLICIES[name](p_ch, p_cu, f), arr[:, col])


def test_errors():
    with pytest.raises(ModelInputError, match="p_cu has shape"):
        straight([1.0, 2.0], [1.0])
    with pytest.raises(ModelInputError, match=r"p_ch has a non-finite sample.*index 1"):
        split_splice([1.0, np.nan], [0.0, 0.0])
    with pytest.raises(ModelInputError, match="f_vest_ch has shape"):
        consistency([1.0], [1.0], [1.0, 2.0])


pressures = hnp.arrays(
    np.float64, st.integers(1, 50), elements=st.floats(-2e5, 2e5, allow_subnormal=False)
)


@settings(max_examples=300, deadline=None)
@given(p_ch=pressures, data=st.data())
def test_split_splice_invariants(p_ch, data):
    p_cu = data.draw(hnp.arrays(np.float64, p_ch.shape, elements=st.floats(-2e5, 2e5)))
    p0 = split_splice(p_ch, p_cu)
    # never more than the chassis pressure, never on the other side of it
    assert np.all(np.abs(p0) <= np.abs(p_ch))
    assert np.all(p0 * p_ch >= 0.0)
    assert np.all(p0[p_ch == 0.0] == 0.0)
    # where both are on the same side and the chassis is larger it is the straight difference
    same = (np.sign(p_ch) == np.sign(p_cu)) & (np.abs(p_ch) >= np.abs(p_cu))
    np.testing.assert_array_equal(p0[same], (p_ch - p_cu)[same])
    # platform cues on the other side are left alone: p0 = p_ch
    opp = np.sign(p_ch) * np.sign(p_cu) < 0
    np.testing.assert_array_equal(p0[opp], p_ch[opp])


@settings(max_examples=200, deadline=None)
@given(p_ch=pressures, data=st.data())
def test_consistency_invariants(p_ch, data):
    p_cu = data.draw(hnp.arrays(np.float64, p_ch.shape, elements=st.floats(-2e5, 2e5)))
    f = data.draw(hnp.arrays(np.float64, p_ch.shape, elements=st.floats(-20, 20)))
    p0 = consistency(p_ch, p_cu, f)
    # either the straight difference or the chassis pressure, and never beyond |p_ch|
    assert np.all((p0 == p_ch - p_cu) | (p0 == p_ch))
    assert np.all(np.abs(p0) <= np.abs(p_ch))
