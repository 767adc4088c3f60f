"""Perception and actuator filters against scipy.signal (lsim, freqresp, cont2discrete)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest
import scipy.signal

from replay.errors import ConfigError, ModelInputError
from schemes.models.filters import (
    discretize,
    lti_filter,
    specific_force_y,
    tactile_highpass,
    valve_lag,
    vestibular_filter,
)

# the transfer functions written out from the thesis, independently of the module's constants
VEST = (np.polymul([0.4], [10.0, 1.0]), np.polymul([5.0, 1.0], [0.016, 1.0]))  # 3.13
HP = ([20.99, 0.0], [20.99, 1.0])  # 3.17
LP = ([1.0], [0.1, 1.0])  # 3.19

FILTERS: dict[str, tuple[Any, tuple[Any, Any]]] = {
    "vestibular": (lambda t, u, **kw: vestibular_filter(t, u, **kw), VEST),
    "tactile": (lambda t, u, **kw: tactile_highpass(t, u, 20.99, **kw), HP),
    "valve": (lambda t, u, **kw: valve_lag(t, u, 0.1, **kw), LP),
}


def _signals(t):
    return {
        "step": np.where(t >= 0.25, 1.0, 0.0),
        "ramp": 2.0 * t,
        "mixed": np.sin(3.0 * t) + 0.5 * np.sign(np.sin(0.7 * t)) + 0.1 * t,
    }


@pytest.mark.parametrize("which", list(FILTERS))
@pytest.mark.parametrize("signal", ["step", "ramp", "mixed"])
def test_foh_equals_lsim(which, signal):
    """FOH is exact for the piecewise-linear input that lsim also assumes."""
    fn, (num, den) = FILTERS[which]
    t = np.arange(0.0, 30.0, 1e-3)
    u = _signals(t)[signal]
    y = fn(t, u)
    _, y_ref, _ = scipy.signal.lsim((num, den), u, t)
    # both integrate the same ODE exactly for the same interpolant; the difference is round-off
    # of two matrix exponentials accumulated over 30 000 steps
    assert np.abs(y - y_ref).max() < 1e-9 * max(1.0, np.abs(y_ref).max())


@pytest.mark.parametrize("which", list(FILTERS))
def test_zoh_equals_lsim_held_input(which):
    fn, (num, den) = FILTERS[which]
    t = np.arange(0.0, 10.0, 2e-3)
    u = _signals(t)["mixed"]
    y = fn(t, u, method="zoh")
    _, y_ref, _ = scipy.signal.lsim((num, den), u, t, interp=False)
    assert np.abs(y - y_ref).max() < 1e-9 * np.abs(y_ref).max()


@pytest.mark.parametrize("which", list(FILTERS))
def test_bilinear_close_to_exact(which):
    fn, (num, den) = FILTERS[which]
    t = np.arange(0.0, 10.0, 1e-3)
    u = np.sin(2.0 * t) + 0.3 * np.sin(11.0 * t)
    y = fn(t, u, method="bilinear")
    _, y_ref, _ = scipy.signal.lsim((num, den), u, t)
    # Tustin's error is O((w dt)^2) for smooth input; at w dt <= 0.011 that is ~1e-4 (plus the
    # D-term start for the high-pass and the vestibular 1/0.016 s pole)
    assert np.abs(y - y_ref).max() < 2e-3 * np.abs(y_ref).max()


@pytest.mark.parametrize("method", ["foh", "zoh", "bilinear"])
@pytest.mark.parametrize("which", list(FILTERS))
def test_discrete_response_matches_scipy_discretization(which, method):
    """Our realization's H(z) equals scipy.signal.cont2discrete's (dfreqresp)."""
    _, (num, den) = FILTERS[which]
    dt = 1e-3
    f = discretize(num, den, dt, method)
    w = np.logspace(-3, np.log10(np.pi / dt) - 0.01, 60)
    z = np.exp(1j * w * dt)
    n = f.Phi.shape[0]
    h_ours = np.array([f.C @ np.linalg.solve(zk * np.eye(n) - f.Phi, f.G) + f.D for zk in z])
    with warnings.catch_warnings():
        # scipy warns on the ~1e-17 leading numerator coefficient of ZOH: harmless here
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        bd, ad, _ = scipy.signal.cont2discrete((num, den), dt, method=method)
        _, h_ref = scipy.signal.dfreqresp((np.ravel(bd), ad, dt), w=w * dt)
    # same map, different algebra (state space vs polynomial): round-off, relative to |H|
    assert np.abs(h_ours - h_ref).max() < 1e-8 * np.abs(h_ref).max()


@pytest.mark.parametrize("which", list(FILTERS))
def test_frequency_response_against_freqresp(which):
    """Steady-state gain and phase of the filter on sines vs the continuous H(jw) (freqresp)."""
    fn, (num, den) = FILTERS[which]
    dt = 1e-3
    for w in (0.2, 2.0, 20.0, 60.0):
        # settle at least 5 time constants of the slowest pole (20.99 s for the high-pass)
        t = np.arange(0.0, 130.0 + 10 * 2 * np.pi / w, dt)
        y = fn(t, np.sin(w * t))
        keep = t > 130.0
        basis = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep])])
        (a, b), *_ = np.linalg.lstsq(basis, y[keep], rcond=None)
        _, h = scipy.signal.freqresp((num, den), w=[w])
        # FOH passes the linear interpolant of the sampled sine; its deviation from the sine is
        # ~(w dt)^2 / 12 relative (3e-4 at 60 rad/s), plus the residual transient
        assert complex(a, b) == pytest.approx(h[0], rel=5e-4, abs=1e-4 * abs(h[0]))


def test_steady_initial_state():
    t = np.arange(0.0, 1.0, 1e-3)
    u = np.full_like(t, 3.0)
    # a held input from the start: the lag stays at the input, the high-pass at 0
    assert np.abs(valve_lag(t, u, 0.1, initial="steady") - 3.0).max() < 1e-12
    assert np.abs(tactile_highpass(t, u, 20.99, initial="steady")).max() < 1e-12
    # from rest, the first output sample is the lsim value (0 for a strictly proper filter)
    assert abs(valve_lag(t, u, 0.1)[0]) < 1e-15


def test_specific_force_sign():
    # a 1 g left turn pushes the driver right: f_y = -9.81; 0.1 rad roll left-side-up adds -g sin
    f = specific_force_y([9.81, 0.0], [0.0, 0.1], 9.81)
    assert f[0] == -9.81
    assert f[1] == pytest.approx(-9.81 * np.sin(0.1), rel=1e-15)


def test_generic_filter_and_errors():
    t = np.arange(0.0, 1.0, 1e-3)
    with pytest.raises(ModelInputError, match=r"uniformly sampled.*index 501"):
        tt = t.copy()
        tt[501:] += 0.5e-3
        valve_lag(tt, np.zeros_like(tt), 0.1)
    with pytest.raises(ModelInputError, match=r"p has a non-finite sample.*index 7"):
        valve_lag(t, np.where(np.arange(t.size) == 7, np.nan, 0.0), 0.1)
    with pytest.raises(ModelInputError, match="f_y has 999 samples but t has 1000"):
        vestibular_filter(t, np.zeros(999))
    with pytest.raises(ConfigError, match="tau_lp"):
        valve_lag(t, np.zeros_like(t), -1.0)
    with pytest.raises(ConfigError, match="discretization"):
        lti_filter(t, np.zeros_like(t), [1.0], [1.0, 1.0], method="euler")
    # a pure gain has no state: output = gain * input
    assert np.array_equal(lti_filter(t, t, [2.0], [1.0]), 2.0 * t)
    # float jitter in k * dt is accepted
    t_jit = np.arange(1000) / 1000.0 + 1e5
    assert valve_lag(t_jit, np.ones(1000), 0.1).shape == (1000,)
