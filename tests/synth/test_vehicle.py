"""The synthesized car: g-g envelope, kinematic consistency, body motion, the opening's turns."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from importers.synth import TRACKS, SynthSession, VehicleParameters, synthesize
from importers.synth.vehicle import speed_profile
from replay.errors import ConfigError

G = 9.80665


def lowpass(x: np.ndarray, fc: float = 2.0, fs: float = 1000.0) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth: removes road/engine vibration, keeps manoeuvres."""
    return np.asarray(sosfiltfilt(butter(2, fc, fs=fs, output="sos"), x))


def test_speed_profile_respects_the_gg_envelope() -> None:
    p = VehicleParameters()
    geom = TRACKS["lap"].sample(0.5)
    prof = speed_profile(geom, p)
    ay = prof.v**2 * np.abs(geom.curvature)
    # the lateral limit a_y = v² κ <= 0.85 g holds exactly on the distance grid
    assert ay.max() <= p.lateral_limit_g * G * (1 + 1e-9)
    assert ay.max() >= p.lateral_limit_g * G * (1 - 1e-6)
    # longitudinal: a = v dv/ds, by finite differences (an independent derivative)
    a = np.diff(prof.v**2) / (2 * np.diff(prof.s))
    assert a.min() >= -p.braking_limit_g * G * (1 + 1e-9)
    assert a.max() <= p.traction_limit_g * G * (1 + 1e-9)
    # a flying lap: the speed at the line is the same at start and end
    assert prof.v[0] == pytest.approx(prof.v[-1], rel=1e-9)
    # lap time against the distance/speed integral by a different quadrature
    assert prof.lap_time == pytest.approx(np.sum(np.diff(prof.s) / prof.v[1:]), rel=2e-3)


def test_chassis_envelope(lap: SynthSession) -> None:
    ay = lowpass(lap.chassis_ay) / G
    ax = lowpass(lap.chassis_ax) / G
    # DEMO-TRACK.md: lateral peaks about ±0.85 g; the 2 Hz low-pass keeps the manoeuvres and
    # removes most vibration, the residual (and the Gaussian smoothing of the speed) moves the
    # peaks by a few hundredths of a g
    assert 0.7 <= ay.max() <= 0.95
    assert -0.95 <= ay.min() <= -0.7
    # longitudinal from -0.9 g to +0.5 g; same margin for the low-passed vibration
    assert -0.95 <= ax.min() <= -0.8
    assert 0.4 <= ax.max() <= 0.55
    # a GT car on a 5.05 km lap with 20 turns: believable lap time and speeds
    assert 120.0 < lap.lap_time_s < 180.0
    assert 180 / 3.6 < lap.chassis_speed.max() < 280 / 3.6


def test_kinematics_are_consistent(lap: SynthSession) -> None:
    dt = 1.0 / lap.rate_hz
    # distance is the integral of the speed (the lap counter unwraps it)
    total = lap.chassis_distance + (lap.lap - 1) * TRACKS["lap"].length
    # central differences of the trapezoid-integrated distance differ from the speed by
    # jerk·dt²/4: 1e-4 m/s allows a jerk of 400 m/s³ (the smoothed profile peaks near 50)
    assert np.abs(np.gradient(total, dt) - lap.chassis_speed)[1:-1].max() < 1e-4
    # the speed's derivative is the longitudinal acceleration minus the added vibration:
    # compare both low-passed (vibration is 1-30 Hz noise and > 40 Hz engine order; what
    # leaks through the 1 Hz low-pass is ~0.01 m/s²), away from the filter's edge transients
    dv = lowpass(np.gradient(lap.chassis_speed, dt), 1.0)
    assert np.abs(dv - lowpass(lap.chassis_ax, 1.0))[2000:-2000].max() < 0.06
    # position moves along the heading at the speed (independent finite differences)
    vx, vy = np.gradient(lap.chassis_x, dt), np.gradient(lap.chassis_y, dt)
    inner = slice(10, -10)
    assert np.abs(np.hypot(vx, vy) - lap.chassis_speed)[inner].max() < 0.05
    assert np.abs(np.angle(np.exp(1j * (np.arctan2(vy, vx) - lap.chassis_yaw))))[inner].max() < 2e-3
    # yaw rate is the derivative of the yaw: the heading is a cubic Hermite of the exact
    # (piecewise-quadratic) heading on the 0.5 m grid, exact except in the grid cells that
    # hold a curvature knot, where the derivative is off by up to v·ds·|Δκ'|/4 ≈ 0.006 rad/s
    yr = np.gradient(np.unwrap(lap.chassis_yaw), dt)
    err = np.abs(yr - lap.chassis_yaw_rate)[inner]
    assert err.max() < 1e-2
    assert np.percentile(err, 99) < 2e-4
    # the lateral acceleration is the speed times the yaw rate plus road vibration; the
    # vibration's 1-2 Hz part (~0.03 m/s² RMS) passes the 2 Hz low-pass: peaks below 0.2
    ay_kin = lowpass(lap.chassis_speed * lap.chassis_yaw_rate)
    assert np.abs(ay_kin - lowpass(lap.chassis_ay)).max() < 0.2


def test_body_roll_and_pitch_follow_the_gradients(lap: SynthSession) -> None:
    p = VehicleParameters()
    ay = lowpass(lap.chassis_ay, 0.5)
    roll = lowpass(lap.chassis_roll, 0.5)
    # least-squares roll gradient (0.5 Hz: quasi-static, the 1.8 Hz suspension is transparent)
    k = np.dot(ay, roll) / np.dot(ay, ay) * G
    assert math.degrees(k) == pytest.approx(p.roll_gradient_deg_per_g, rel=0.03)
    # roll positive = left side up: the body leans out of a left turn (a_y > 0)
    assert np.corrcoef(ay, roll)[0, 1] > 0.99
    assert np.abs(lap.chassis_roll).max() < math.radians(1.5)
    assert np.abs(lap.chassis_pitch).max() < math.radians(5.0)


def test_vibration_is_seeded() -> None:
    a = synthesize("opening", seed=1, duration_s=2.0)
    b = synthesize("opening", seed=1, duration_s=2.0)
    c = synthesize("opening", seed=2, duration_s=2.0)
    assert np.array_equal(a.chassis_az, b.chassis_az)
    assert not np.array_equal(a.chassis_az, c.chassis_az)
    # the vibration is what differs; the manoeuvre is the same
    assert np.array_equal(a.chassis_speed, c.chassis_speed)
    rms = np.sqrt(np.mean((a.chassis_az - c.chassis_az) ** 2))
    # two independent draws of 0.35 m/s² at 40 m/s (scaled to ~52 m/s), plus engine order
    assert 0.3 < rms < 1.0


def test_opening_has_four_turns_two_each_side(opening: SynthSession) -> None:
    from reports.turns import detect_turns

    assert opening.duration_s == pytest.approx(30.0)
    turns = detect_turns(opening.t, opening.chassis_ay, opening.chassis_distance, opening.lap)
    d = turns.to_pydict()
    assert d["direction"] == ["left", "right", "right", "left"]
    assert not any(d["partial"])
    # different radii and speeds: the four apex speeds (about 46, 17, 21, 50 m/s) differ by
    # more than 2 m/s pairwise
    apex_v = np.interp(d["t_apex"], opening.t, opening.chassis_speed)
    assert np.min(np.diff(np.sort(apex_v))) > 2.0
    # independent count: sign runs of the low-passed a_y beyond 0.3 g
    ay = lowpass(opening.chassis_ay, 1.0) / G
    sign = np.where(ay > 0.3, 1, np.where(ay < -0.3, -1, 0))
    runs = [s for i, s in enumerate(sign) if s and (i == 0 or sign[i - 1] != s)]
    assert runs == [1, -1, -1, 1]


def test_longer_sessions_keep_lapping() -> None:
    s = synthesize("lap", seed=0, duration_s=400.0)
    assert s.t.size == 400_001
    assert s.t[-1] == pytest.approx(400.0, abs=1e-12)
    assert s.lap.max() == 1 + int(400.0 // s.lap_time_s)
    assert s.chassis_distance.min() >= 0
    assert s.chassis_distance.max() < TRACKS["lap"].length
    # lap n+1 repeats lap n's manoeuvre: speed at the same lap distance agrees
    m1, m2 = s.lap == 1, s.lap == 2
    v2 = np.interp(s.chassis_distance[m1], s.chassis_distance[m2], s.chassis_speed[m2])
    assert np.abs(v2 - s.chassis_speed[m1])[2000:-2000].max() < 0.05


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), 1e9, "30"])
def test_bad_duration(bad: object) -> None:
    with pytest.raises(ConfigError, match="duration_s"):
        synthesize("opening", 0, bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [-1, 1.5, "0", True])
def test_bad_seed(bad: object) -> None:
    with pytest.raises(ConfigError, match="seed"):
        synthesize("opening", bad)  # type: ignore[arg-type]
