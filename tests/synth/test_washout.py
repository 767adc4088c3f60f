"""The classical washout: filters against scipy, washout, tilt-rate and workspace limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from importers.synth import SynthSession, WashoutParameters, simulate_platform
from importers.synth.washout import CUEING_KEYS, simulate_platform_states
from replay.errors import ConfigError, ModelInputError

G = 9.80665
RATE = 1000.0


def clock(duration: float) -> np.ndarray:
    return np.arange(int(duration * RATE) + 1) / RATE


def zeros_like(t: np.ndarray) -> np.ndarray:
    return np.zeros_like(t)


def test_translation_channel_matches_the_continuous_filter() -> None:
    """Small lateral input (no limiter action) against scipy.signal.lsim of the transfer function."""
    p = WashoutParameters()
    t = clock(20.0)
    ay = 1.0 * np.sin(2 * np.pi * 0.4 * t) * np.exp(-(((t - 8.0) / 3.0) ** 2))
    z = zeros_like(t)
    out = simulate_platform(t, z, ay, z, z, z, p)
    w, zeta, wb = p.hp_omega, p.hp_damping, p.hp_omega_b
    den = np.polymul([1.0, 2 * zeta * w, w * w], [1.0, wb])
    _, ref, _ = signal.lsim((p.scale_y * np.array([1.0, 0, 0, 0]), den), ay, t)
    # bilinear at 1 kHz against the continuous system: relative error ~ (ω·dt)² ≈ 1e-5, and
    # lsim's own first-order hold; 1e-4 of the peak leaves room for both
    assert np.abs(out["cueing_ay"] - ref).max() < 1e-4 * np.abs(ref).max()
    assert np.abs(ref).max() > 0.05  # the input is not trivially filtered away


def test_at_rest_stays_at_rest() -> None:
    # a car standing still: specific force (0, 0, g). The filters start in steady state on
    # the first sample, so gravity gives no vertical transient and nothing moves
    t = clock(5.0)
    z = zeros_like(t)
    out = simulate_platform(t, z, z, z, z, z)
    for key in CUEING_KEYS:
        assert np.abs(out[key]).max() < 1e-12, key
    # on a 5 % hill: a sustained forward specific force -g·sin(θ) (uphill, nose up, θ < 0),
    # cued by tilt only, rate-limited from the start value (a steady state too)
    theta = np.full_like(t, -math.atan(0.05))
    m = simulate_platform_states(t, z, z, z, z, theta)
    assert np.abs(m.accel).max() < 1e-9
    fx = -G * math.sin(theta[0])
    assert m.tilt[1][-1] == pytest.approx(
        -math.asin(WashoutParameters().tilt_scale * fx / G), rel=1e-9
    )


def test_translation_washes_out_under_a_step() -> None:
    p = WashoutParameters()
    t = clock(60.0)
    ay = np.where(t >= 1.0, 2.0, 0.0)  # a sustained 0.2 g turn
    z = zeros_like(t)
    m = simulate_platform_states(t, z, ay, z, z, z, p)
    a, v, pos = m.accel[1], m.velocity[1], m.position[1]
    # the onset cue: k·step at the step, then back to zero (high-pass)
    assert a.max() == pytest.approx(p.scale_y * 2.0, rel=0.02)
    late = t > 45.0
    # third order: acceleration, velocity and position all return to zero; the slowest pole
    # is ω_b = 0.3 rad/s, so after 44 s they are below e^(-0.3·44) ≈ 2e-6 of their scale
    assert np.abs(a[late]).max() < 1e-4
    assert np.abs(v[late]).max() < 1e-4
    assert np.abs(pos[late]).max() < 1e-4
    assert np.abs(pos).max() < p.y_max  # the limiter never engaged
    # the tilt channel carries the sustained part: asin(k_tilt·f/g)
    assert m.tilt[0][-1] == pytest.approx(math.asin(p.tilt_scale * 2.0 / G), rel=1e-6)


def test_tilt_rate_and_angle_limits() -> None:
    p = WashoutParameters(tilt_scale=0.5, tilt_max=0.05)
    t = clock(10.0)
    ay = np.where(t >= 1.0, 8.0, 0.0)  # would ask for asin(0.5·8/g) = 0.42 rad
    z = zeros_like(t)
    m = simulate_platform_states(t, z, ay, z, z, z, p)
    rate = np.diff(m.tilt[0]) * RATE
    # rate limit: never faster than the limit (a float epsilon margin)
    assert np.abs(rate).max() <= p.tilt_rate_limit * (1 + 1e-9)
    # and the limit is reached (the test would pass trivially otherwise)
    assert np.abs(rate).max() == pytest.approx(p.tilt_rate_limit, rel=1e-9)
    assert np.abs(m.tilt[0]).max() == pytest.approx(p.tilt_max, abs=1e-12)
    # tilt sign: a sustained left acceleration (a_y > 0) is cued with roll > 0, left side up
    assert m.tilt[0][-1] > 0
    # pitch: sustained braking (a_x < 0) is cued nose down (pitch > 0, ISO 8855)
    m2 = simulate_platform_states(t, -ay, z, z, z, z, p)
    assert m2.tilt[1][-1] == pytest.approx(p.tilt_max, abs=1e-12)
    out = simulate_platform(t, z, ay, z, z, z, p)
    assert np.abs(out["cueing_roll"]).max() <= p.angle_max


def _semi_implicit(a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and position of the platform from its acceleration (the limiter's scheme)."""
    v = np.cumsum(a) * dt
    return v, np.cumsum(v) * dt


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_workspace_limits(axis: int) -> None:
    p = WashoutParameters(scale_x=1.0, scale_y=1.0, scale_z=1.0)
    t = clock(30.0)
    big = 8.0 * np.sign(np.sin(2 * np.pi * 0.15 * t))  # 0.8 g square wave: far beyond reach
    z = zeros_like(t)
    acc = [z, z, z]
    acc[axis] = big
    out = simulate_platform(t, acc[0], acc[1], acc[2], z, z, p)
    a = out[CUEING_KEYS[axis]]
    lim = (p.x_max, p.y_max, p.z_max)[axis]
    v, x = _semi_implicit(a, 1.0 / RATE)
    # independent integration of the output acceleration stays within the workspace
    assert np.abs(x).max() <= lim * (1 + 1e-9)
    assert np.abs(x).max() > 0.9 * lim  # the limiter was needed
    assert np.abs(v).max() <= p.v_max * (1 + 1e-9)
    # the acceleration stays within the platform's limit except on the few samples where the
    # limiter stops the platform at the last millimetre (room/dt bound)
    assert np.mean(np.abs(a) > p.a_max * (1 + 1e-9)) < 1e-3


def test_demo_cueing_is_realistic(lap: SynthSession) -> None:
    # DEMO-TRACK.md: sustained platform lateral acceleration within about ±0.35 m/s² (a 1 s
    # moving average stands for "sustained"), roll (tilt coordination) within about ±0.016 rad
    sustained = np.convolve(lap.cueing_ay, np.ones(1000) / 1000, mode="valid")
    assert np.abs(sustained).max() <= 0.35
    assert np.abs(sustained).max() > 0.1  # there is some lateral cueing
    assert np.abs(lap.cueing_roll).max() <= 0.016
    assert np.abs(lap.cueing_roll).max() > 0.01
    # the platform's roll follows the car's turns: positive in left turns
    assert np.corrcoef(lap.cueing_roll, lap.chassis_ay)[0, 1] > 0.9


def test_works_on_another_uniform_clock() -> None:
    # the importer calls it on whatever rate it resampled to, e.g. 200 Hz
    t = np.arange(2001) / 200.0
    ay = np.where(t >= 1.0, 2.0, 0.0)
    z = zeros_like(t)
    out = simulate_platform(t, z, ay, z, z, z)
    ref = simulate_platform(clock(10.0), *(np.interp(clock(10.0), t, x) for x in (z, ay, z, z, z)))
    # same continuous filters at 200 Hz and 1 kHz (bilinear): the sustained tilt agrees exactly
    assert out["cueing_roll"][-1] == pytest.approx(ref["cueing_roll"][-1], rel=1e-6)
    assert set(out) == set(CUEING_KEYS)


def test_bad_inputs() -> None:
    t = clock(1.0)
    z = zeros_like(t)
    t_bad = t.copy()
    t_bad[500:] += 0.0005
    with pytest.raises(ModelInputError, match="not uniform at sample 500"):
        simulate_platform(t_bad, z, z, z, z, z)
    ay = z.copy()
    ay[7] = np.nan
    with pytest.raises(ModelInputError, match=r"ay has a non-finite value \(nan\) at sample 7"):
        simulate_platform(t, z, ay, z, z, z)
    with pytest.raises(ModelInputError, match="roll has shape"):
        simulate_platform(t, z, z, z, z[:-1], z)
    with pytest.raises(ModelInputError, match="at least 2 samples"):
        simulate_platform(t[:1], z[:1], z[:1], z[:1], z[:1], z[:1])
    with pytest.raises(ConfigError, match="brake_accel"):
        WashoutParameters(brake_accel=10.0, a_max=5.0)
    with pytest.raises(ConfigError, match="tilt_rate_limit"):
        WashoutParameters(tilt_rate_limit=0.0)
