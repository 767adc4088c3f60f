"""A quasi-steady-state vehicle on a track: g-g limited speed profile, body motion, vibration.

The speed profile is the classic minimum-lap-time construction for a point mass (e.g.
Brayshaw & Harrison 2005; Lot & Biral 2014): the lateral acceleration along the path is
``a_y = v² κ``; a friction ellipse ``(a_x/a_x,max)² + (a_y/a_y,max)² ≤ 1`` limits the
longitudinal acceleration left over; a forward pass accelerates as hard as traction, power,
drag and grade allow, a backward pass brakes as late as the braking limit allows, and the speed
is the minimum of the two and of ``sqrt(a_y,max/|κ|)``. On a closed track the passes run over
three laps so that the middle lap is periodic (a flying lap).

The profile is then put on a uniform clock, the distance travelled is smoothed with a Gaussian
of ``smoothing_s`` (a driver's and the tyres' finite jerk; the derivatives are exact
derivatives of the smoothed distance, so speed, distance and acceleration stay consistent), and
the body's roll and pitch follow the accelerations through second-order suspension dynamics with
the roll and pitch gradients. Road vibration is seeded, band-limited noise scaled with speed;
engine vibration is the first engine order of a six-speed gearbox's rpm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.interpolate import CubicHermiteSpline
from scipy.ndimage import gaussian_filter1d
from scipy.signal import bilinear, butter, lfilter, lfilter_zi, sosfilt

from importers.synth.track import TrackGeometry
from replay.params import Validated, param

G = 9.80665


@dataclass(frozen=True)
class VehicleParameters(Validated):
    """A GT-class car and its driver, for the demo session."""

    lateral_limit_g: float = param(0.85, "g", "peak lateral acceleration (tyre grip)", gt=0, le=3)
    braking_limit_g: float = param(0.9, "g", "peak braking deceleration", gt=0, le=3)
    traction_limit_g: float = param(0.5, "g", "peak traction acceleration", gt=0, le=3)
    power_to_mass: float = param(250.0, "W/kg", "wheel power over mass", gt=0)
    drag_per_mass: float = param(3.5e-4, "1/m", "aerodynamic drag rho*Cd*A/(2m)", ge=0)
    ellipse_floor: float = param(
        0.1,
        "1",
        "share of the longitudinal limit left at the grip limit (keeps exits moving)",
        ge=0,
        le=1,
    )
    smoothing_s: float = param(0.12, "s", "Gaussian smoothing of the distance (finite jerk)", gt=0)
    roll_gradient_deg_per_g: float = param(1.2, "deg/g", "body roll per lateral g", ge=0)
    pitch_gradient_deg_per_g: float = param(0.8, "deg/g", "body pitch per longitudinal g", ge=0)
    suspension_hz: float = param(1.8, "Hz", "body roll/pitch natural frequency", gt=0)
    suspension_damping: float = param(0.6, "1", "body roll/pitch damping ratio", gt=0)
    road_rms: float = param(0.35, "m/s^2", "vertical road vibration RMS at 40 m/s", ge=0)
    road_lateral_share: float = param(
        0.3, "1", "lateral and longitudinal road vibration / vertical", ge=0
    )
    road_band_hz: tuple[float, float] = param((1.0, 30.0), "Hz", "road vibration band")
    engine_amplitude: float = param(0.05, "m/s^2", "engine vibration amplitude", ge=0)
    gear_top_speeds: tuple[float, ...] = param(
        (22.0, 33.0, 44.0, 55.0, 67.0, 85.0), "m/s", "speed at the rev limit in each gear"
    )
    rev_limit_rpm: float = param(7200.0, "rpm", "engine speed at each gear's top speed", gt=0)
    idle_rpm: float = param(2500.0, "rpm", "lowest engine speed on track", gt=0)
    g: float = param(G, "m/s^2", "gravitational acceleration", gt=0)


@dataclass(frozen=True)
class SpeedProfile:
    """Speed along one lap's distance grid: ``s`` [m], ``v`` [m/s], lap time [s]."""

    s: np.ndarray
    v: np.ndarray
    t: np.ndarray
    lap_time: float


@njit(cache=True)
def _gg_passes(
    v_lim: np.ndarray,
    kappa: np.ndarray,
    grade: np.ndarray,
    ds: float,
    v0: float,
    ay_max: float,
    a_trac: float,
    a_brake: float,
    power_to_mass: float,
    drag: float,
    g: float,
    floor2: float,
) -> np.ndarray:
    """Forward (traction, power, drag, grade) then backward (braking) pass on the ellipse."""
    n = v_lim.size
    fwd = np.empty(n)
    fwd[0] = v0
    for i in range(n - 1):
        v = fwd[i]
        e = math.sqrt(max(1.0 - (v * v * kappa[i] / ay_max) ** 2, floor2))
        a = min(a_trac, power_to_mass / max(v, 1.0)) * e
        a -= drag * v * v + g * grade[i]
        # downhill, gravity could add to the tyres' traction: the envelope bounds the result
        a = min(a, a_trac * e)
        fwd[i + 1] = min(v_lim[i + 1], math.sqrt(max(v * v + 2.0 * a * ds, 1.0)))
    bwd = np.empty(n)
    bwd[-1] = fwd[-1]
    for i in range(n - 1, 0, -1):
        v = bwd[i]
        e = math.sqrt(max(1.0 - (v * v * kappa[i] / ay_max) ** 2, floor2))
        bwd[i - 1] = min(fwd[i - 1], math.sqrt(v * v + 2.0 * a_brake * e * ds))
    return bwd


def speed_profile(
    geom: TrackGeometry,
    params: VehicleParameters = VehicleParameters(),
    start_speed: float | None = None,
) -> SpeedProfile:
    """The g-g limited speed over ``geom`` (forward-backward pass).

    Parameters
    ----------
    geom : TrackGeometry
        The sampled track.
    params : VehicleParameters
        Grip limits [g], power to mass [W/kg], drag and the smoothing of the distance.
    start_speed : float, optional
        Speed at ``s = 0`` for an open track [m/s] (a closed track is periodic).
    """
    g = params.g
    ay_max = params.lateral_limit_g * g
    kappa = np.abs(geom.curvature[:-1] if geom.closed else geom.curvature)
    grade = geom.grade[:-1] if geom.closed else geom.grade
    ds = float(geom.s[1] - geom.s[0])
    reps = 3 if geom.closed else 1
    kappa_r = np.tile(kappa, reps)
    grade_r = np.tile(grade, reps)
    # the fastest any corner allows; the top speed comes from power against drag
    v_lim = np.sqrt(ay_max / np.maximum(kappa_r, 1e-9))
    v_top = (params.power_to_mass / max(params.drag_per_mass, 1e-12)) ** (1 / 3)
    v_lim = np.minimum(v_lim, v_top)
    v0 = v_lim[0] if start_speed is None else min(start_speed, v_lim[0])
    bwd = _gg_passes(
        v_lim,
        kappa_r,
        grade_r,
        ds,
        float(v0),
        ay_max,
        params.traction_limit_g * g,
        params.braking_limit_g * g,
        params.power_to_mass,
        params.drag_per_mass,
        g,
        params.ellipse_floor**2,
    )
    m = len(kappa)
    v_lap = bwd[m * (reps // 2) : m * (reps // 2 + 1) + 1] if geom.closed else bwd
    t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (v_lap[1:] + v_lap[:-1]))])
    return SpeedProfile(s=geom.s.copy(), v=v_lap, t=t, lap_time=float(t[-1]))


@dataclass(frozen=True)
class VehicleSignals:
    """Chassis signals on a uniform clock (SI; ISO 8855: x forward, y left, z up)."""

    t: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    az: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    x: np.ndarray
    y: np.ndarray
    distance: np.ndarray
    lap: np.ndarray


def drive(
    geom: TrackGeometry,
    profile: SpeedProfile,
    duration_s: float,
    rate_hz: float,
    rng: np.random.Generator,
    params: VehicleParameters = VehicleParameters(),
) -> VehicleSignals:
    """Drive ``geom`` at ``profile`` for ``duration_s``, laps repeated, sampled at ``rate_hz``.

    Parameters
    ----------
    geom : TrackGeometry
        The sampled track.
    profile : SpeedProfile
        The speed over ``geom`` (:func:`speed_profile`).
    duration_s : float
        Length of the drive [s].
    rate_hz : float
        Sample rate of the output [Hz].
    rng : numpy.random.Generator
        Source of the road and steering vibration (seeded by the caller).
    params : VehicleParameters
        The vehicle (roll and pitch gradients, suspension, road vibration).

    Returns
    -------
    VehicleSignals
        Time [s], accelerations [m/s^2], roll, pitch and yaw [rad], yaw rate [rad/s], speed
        [m/s], position and lap distance [m], lap number.
    """
    dt = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz)) + 1
    pad = int(math.ceil(5 * params.smoothing_s * rate_hz)) + 2
    i = np.arange(-pad, n + pad, dtype=np.float64)
    tt = i * dt
    T, L = profile.lap_time, geom.length
    # the profile's speed at the time within the lap, smoothed; distance and acceleration
    # follow from the smoothed speed (smoothing the distance itself would lose precision:
    # the kernel's rounding times 10^5 m swamps the second derivative)
    k = np.floor(tt / T)
    v_raw = np.interp(tt - k * T, profile.t, profile.v)
    v_all = gaussian_filter1d(v_raw, params.smoothing_s * rate_hz, mode="nearest")
    core = slice(pad, pad + n)
    v = v_all[core]
    ax = np.gradient(v_all, dt)[core]
    t = np.arange(n) * dt
    s_tot = np.empty(n)
    s_tot[0] = np.interp(0.0, profile.t, profile.s)
    np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, out=s_tot[1:])
    s_tot[1:] += s_tot[0]
    lap_idx = np.floor(s_tot / L)
    d = s_tot - lap_idx * L
    kappa = np.interp(d, geom.s, geom.curvature)
    ay = v * v * kappa
    yaw_rate = v * kappa
    heading = CubicHermiteSpline(geom.s, geom.heading, geom.curvature)(d)
    # cubic Hermite with the heading as the tangent: the position's direction of motion is
    # the yaw (a linear interpolation would follow the 0.5 m chords, ~10 mrad off in hairpins)
    x = CubicHermiteSpline(geom.s, geom.x, np.cos(geom.heading))(d)
    y = CubicHermiteSpline(geom.s, geom.y, np.sin(geom.heading))(d)
    grade = np.interp(d, geom.s, geom.grade)
    kv = np.interp(d, geom.s, geom.vertical_curvature)
    az = v * v * kv

    # body attitude: quasi-static gradients through second-order suspension dynamics;
    # roll positive = left side up, i.e. the body leans out of a left turn (a_y > 0);
    # pitch positive = nose down (ISO 8855), so braking (a_x < 0) pitches it positive and
    # the road grade (uphill > 0) pitches it negative
    g = params.g
    roll_static = math.radians(params.roll_gradient_deg_per_g) * ay / g
    pitch_static = -math.radians(params.pitch_gradient_deg_per_g) * ax / g
    roll = _second_order(roll_static, params.suspension_hz, params.suspension_damping, rate_hz)
    pitch = _second_order(pitch_static, params.suspension_hz, params.suspension_damping, rate_hz)
    pitch = pitch - np.arctan(grade)

    # road vibration: band-limited noise, RMS proportional to speed
    lo, hi = params.road_band_hz
    sos = butter(2, [lo, min(hi, 0.45 * rate_hz)], btype="bandpass", fs=rate_hz, output="sos")
    noise = sosfilt(sos, rng.standard_normal((3, n + 2000)), axis=1)[:, 2000:]
    noise /= np.sqrt(np.mean(noise**2, axis=1, keepdims=True))
    scale = params.road_rms * v / 40.0
    az = az + scale * noise[2]
    ay = ay + params.road_lateral_share * scale * noise[1]
    ax_meas = ax + params.road_lateral_share * scale * noise[0]

    # engine vibration: first order of the crank, gear chosen by speed
    tops = np.asarray(params.gear_top_speeds)
    gear = np.minimum(np.searchsorted(tops, v), len(tops) - 1)
    rpm = np.clip(params.rev_limit_rpm * v / tops[gear], params.idle_rpm, params.rev_limit_rpm)
    phase = 2 * np.pi * np.cumsum(rpm / 60.0) * dt + rng.uniform(0, 2 * np.pi)
    ax_meas = ax_meas + params.engine_amplitude * np.sin(phase)
    az = az + 0.7 * params.engine_amplitude * np.sin(phase + 1.0)

    return VehicleSignals(
        t=t,
        ax=ax_meas,
        ay=ay,
        az=az,
        roll=roll,
        pitch=pitch,
        yaw=np.angle(np.exp(1j * heading)),
        speed=v,
        yaw_rate=yaw_rate,
        x=x,
        y=y,
        distance=d,
        lap=(lap_idx + 1).astype(np.int64),
    )


def _second_order(x: np.ndarray, f_hz: float, zeta: float, rate_hz: float) -> np.ndarray:
    """``ω² / (s² + 2ζωs + ω²)`` (bilinear), starting at rest at ``x[0]``."""
    w = 2 * math.pi * f_hz
    b, a = bilinear([w * w], [1.0, 2 * zeta * w, w * w], fs=rate_hz)
    y, _ = lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])
    return np.asarray(y)
