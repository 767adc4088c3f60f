"""The plausibility gate's compiled statistics against the numpy expressions they replace."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from importers.plausibility import SUSTAINED_S, _sustained_max, _sustained_rate_max


def _numpy_sustained(t: np.ndarray, x: np.ndarray) -> tuple[float, int]:
    dt = float((t[-1] - t[0]) / (t.size - 1)) if t.size > 1 else 1.0
    w = max(1, min(x.size, int(round(SUSTAINED_S / dt))))
    c = np.concatenate(([0.0], np.cumsum(x, dtype=np.float64)))
    mean = np.abs((c[w:] - c[:-w]) / w)
    i = int(np.argmax(mean))
    return float(mean[i]), i + w // 2


@settings(max_examples=80, deadline=None)
@given(
    st.integers(3, 3000),
    st.sampled_from([10.0, 100.0, 1000.0, 1024.0]),
    st.booleans(),
    st.integers(0, 2**32 - 1),
)
def test_sustained_statistics_bit_for_bit(n: int, rate: float, exact: bool, seed: int) -> None:
    rng = np.random.default_rng(seed)
    # the importer's clock (arange / rate: steps not all equal in float64) or an exactly
    # uniform one (a power-of-two rate), and values with a sustained excursion
    t = np.arange(n, dtype=np.float64) / rate if not exact else np.arange(n) * 0.0009765625
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-3, 4)
    x[n // 3 : n // 2] += rng.uniform(-50, 50)
    got = _sustained_max(t, x)
    assert got == _numpy_sustained(t, x)
    assert np.float64(got[0]).tobytes() == np.float64(_numpy_sustained(t, x)[0]).tobytes()
    rate_got = _sustained_rate_max(t, x)
    rate_exp = _numpy_sustained(t, np.gradient(x, t))
    assert rate_got[1] == rate_exp[1]
    assert np.float64(rate_got[0]).tobytes() == np.float64(rate_exp[0]).tobytes()


def test_first_maximum_wins_like_argmax() -> None:
    t = np.arange(2000) / 1000.0
    x = np.zeros(2000)
    x[100:300] = 1.0
    x[1000:1200] = 1.0  # the same sustained mean again, later
    assert _sustained_max(t, x) == _numpy_sustained(t, x)
