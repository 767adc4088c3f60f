"""The recorded seat commands: the VI baseline of MODEL.md, on the synthesized chassis."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from importers.synth import SynthSession
from importers.synth.seat import BAR, vi_baseline_bar


def test_matches_the_schemes_implementation(lap: SynthSession) -> None:
    # independent implementation: schemes/actual.py (another engineer's, configurable)
    from schemes.actual import vi_baseline

    ref = vi_baseline(lap.t, lap.chassis_ax, lap.chassis_ay, lap.chassis_az)
    names = [
        "pc_leg_left",
        "pc_trunk_left",
        "pc_back_left",
        "pc_back_right",
        "pc_trunk_right",
        "pc_leg_right",
        "pc_seat_left",
        "pc_seat_right",
    ]
    for j, name in enumerate(names):
        # same formula, same coefficients: rounding only
        assert np.abs(lap.recorded_pc[:, j] - ref[name]).max() < 1e-6, name


def test_steady_state_against_the_formula() -> None:
    # a sustained right turn at 0.5 g with 0.2 g braking: the driver is pushed left (f_y =
    # +0.5 g) and forward (f_x = +0.2 g); the low-passes have unit DC gain
    n = 5000
    g = 9.81
    ax, ay, az = np.full(n, -0.2 * g), np.full(n, -0.5 * g), np.zeros(n)
    pc = vi_baseline_bar(ax, ay, az, 1000.0)[-1]
    trunk = 1.4 * 1.27 * 0.5**0.8
    leg = 1.4 * 0.3 * 0.5**1.1
    back = 0.2 + 1.4 * 0.7 * 0.2**1.1
    skew = back * 0.1 * (2 / np.pi) * np.arctan(0.5 / 0.2)
    expected = [leg, trunk, back + skew, back - skew, 0.0, 0.0, 0.0, 0.0]
    # the slowest pole (3.5 Hz) has decayed to e^-110 after 5 s: exact to rounding
    assert pc == pytest.approx(expected, abs=1e-12)


def test_filters_are_first_order_butterworth() -> None:
    # against scipy.signal.butter (bilinear with pre-warping) for the lateral 3.5 Hz axis
    rng = np.random.default_rng(3)
    ay = rng.normal(0.0, 0.1, 4000)
    z = np.zeros_like(ay)
    pc = vi_baseline_bar(z, ay, z, 1000.0)
    b, a = signal.butter(1, 3.5, fs=1000.0)
    fy = signal.lfilter(b, a, -ay / 9.81)
    trunk = 1.4 * 1.27 * np.sign(fy) * np.abs(fy) ** 0.8
    assert np.abs(pc[:, 1] - np.clip(trunk, 0, 1.5)).max() < 1e-12
    assert np.abs(pc[:, 4] - np.clip(-trunk, 0, 1.5)).max() < 1e-12


def test_recorded_range(lap: SynthSession) -> None:
    bar = lap.recorded_pc / BAR
    assert bar.min() >= 0.0 and bar.max() <= 1.5
    # a 0.85 g car: the trunk pair reaches about 1.4·1.27·0.85^0.8 ≈ 1.56 → clipped at 1.5
    assert bar[:, 1].max() > 1.3 and bar[:, 4].max() > 1.3
    # the gain of bladders 7/8 is 0 in the 2018 model: they stay at their 0 offset
    assert np.all(bar[:, 6:] == 0.0)
