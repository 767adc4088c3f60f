"""A classical washout motion cueing algorithm for a compact motion platform.

The classical algorithm (Reid & Nahon 1985; Conrad & Schmidt 1970; Nahon & Reid 1990, "Simulator
motion-drive algorithms: a designer's perspective") turns the vehicle's motion into platform
motion in three channels:

1. **translation**: the vehicle's specific force ``f = a - g`` (in its body axes), scaled by
   ``k_t`` and high-passed by a third-order washout filter
   ``s³ / ((s² + 2ζω s + ω²)(s + ω_b))``, gives the platform's translational acceleration; the
   third order brings not only its velocity but also its position back to zero after a
   sustained input;
2. **tilt coordination**: the low-frequency part of the scaled specific force, ``k_tilt``
   times a second-order low-pass ``ω_lp² / (s² + 2ζ_lp ω_lp s + ω_lp²)``, is rendered by tilting
   the platform so that gravity supplies it: ``φ = asin(f_y,lp / g)`` (roll positive = left
   side up gives a leftward specific force), ``θ = -asin(f_x,lp / g)`` (pitch positive = nose
   down gives a backward one). The tilt angle is limited, and its rate is limited below the
   semicircular canals' threshold (about 3 deg/s) so that the driver feels the force but not
   the rotation;
3. **rotation**: the vehicle's roll and pitch, scaled by ``k_r`` and high-passed
   (first-order ``s / (s + ω_r)``), are added to the tilt.

Workspace limits of the platform: the translational acceleration is passed through a limiter
that integrates the platform's velocity and position and brakes it (at ``brake_accel``) so that
it stops before its excursion limit, with velocity and acceleration limits too; the attitude is
clipped to ``angle_max``. The filters are discretized with the bilinear (Tustin) transform and
start at rest in steady state on the first sample.

The defaults are tuned to a compact platform of the kind the public Calabogie data came from
(a VI-grade simulator): sustained platform lateral acceleration within about ±0.35 m/s² and tilt
within about ±0.016 rad on a car cornering at ±0.85 g.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.signal import bilinear, lfilter

from replay.errors import ConfigError, ModelInputError
from replay.params import Validated, param

G = 9.80665
CUEING_KEYS = ("cueing_ax", "cueing_ay", "cueing_az", "cueing_roll", "cueing_pitch")


@dataclass(frozen=True)
class WashoutParameters(Validated):
    """Classical washout gains, filters and the platform's workspace."""

    scale_x: float = param(0.15, "1", "translation scale, longitudinal", ge=0, le=2)
    scale_y: float = param(0.15, "1", "translation scale, lateral", ge=0, le=2)
    scale_z: float = param(0.3, "1", "translation scale, vertical", ge=0, le=2)
    hp_omega: float = param(2.5, "rad/s", "translation washout natural frequency", gt=0)
    hp_damping: float = param(1.0, "1", "translation washout damping ratio", gt=0)
    hp_omega_b: float = param(0.3, "rad/s", "third-order (position) washout break frequency", gt=0)
    tilt_scale: float = param(
        0.016, "1", "tilt-coordination scale of the specific force", ge=0, le=2
    )
    tilt_omega: float = param(5.0, "rad/s", "tilt-coordination low-pass natural frequency", gt=0)
    tilt_damping: float = param(1.0, "1", "tilt-coordination low-pass damping ratio", gt=0)
    tilt_rate_limit: float = param(
        math.radians(3.0), "rad/s", "tilt rate limit (below the canals' threshold)", gt=0
    )
    tilt_max: float = param(0.02, "rad", "largest tilt-coordination angle", gt=0, le=0.5)
    rot_scale: float = param(
        0.15, "1", "rotation scale of the vehicle's roll and pitch", ge=0, le=2
    )
    rot_omega: float = param(1.0, "rad/s", "rotation washout break frequency", gt=0)
    x_max: float = param(0.25, "m", "longitudinal excursion limit", gt=0)
    y_max: float = param(0.25, "m", "lateral excursion limit", gt=0)
    z_max: float = param(0.10, "m", "vertical excursion limit", gt=0)
    v_max: float = param(1.0, "m/s", "platform velocity limit", gt=0)
    a_max: float = param(6.0, "m/s^2", "platform acceleration limit", gt=0)
    brake_accel: float = param(
        3.0, "m/s^2", "deceleration the limiter uses to stop before an excursion limit", gt=0
    )
    angle_max: float = param(0.1, "rad", "roll and pitch limit of the platform", gt=0, le=1)
    g: float = param(G, "m/s^2", "gravitational acceleration", gt=0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.brake_accel > self.a_max:
            raise ConfigError(
                f"brake_accel = {self.brake_accel} must not exceed a_max = {self.a_max} [m/s^2]"
            )


@dataclass(frozen=True)
class PlatformMotion:
    """Everything :func:`simulate_platform_states` computes (SI, ISO 8855 axes).

    ``accel``, ``velocity``, ``position``: (3, n) translational acceleration [m/s^2], velocity
    [m/s], excursion [m] (x, y, z); ``tilt``: (2, n) tilt-coordination roll and pitch [rad];
    ``rotation``: (2, n) rotational-channel roll and pitch [rad]; ``attitude``: (2, n) their
    clipped sum [rad].
    """

    accel: np.ndarray
    velocity: np.ndarray
    position: np.ndarray
    tilt: np.ndarray
    rotation: np.ndarray
    attitude: np.ndarray

    def cueing(self) -> dict[str, np.ndarray]:
        return dict(
            zip(
                CUEING_KEYS,
                (self.accel[0], self.accel[1], self.accel[2], self.attitude[0], self.attitude[1]),
                strict=True,
            )
        )


def _check(t: np.ndarray, channels: dict[str, np.ndarray]) -> float:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ModelInputError(
            f"simulate_platform: t must be 1-D with at least 2 samples, got shape {t.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ModelInputError(f"simulate_platform: t has a non-finite value at sample {bad[0]}")
    dt = np.diff(t)
    step = float(np.median(dt))
    if not step > 0:
        raise ModelInputError("simulate_platform: t must increase")
    # the filters are discretized for one step: the clock must be uniform
    off = np.flatnonzero(np.abs(dt - step) > 1e-6 * step)
    if off.size:
        i = int(off[0]) + 1
        raise ModelInputError(
            f"simulate_platform: t is not uniform at sample {i} (step {float(dt[i - 1]):.9g} s, "
            f"median step {step:.9g} s); resample onto a uniform clock first"
        )
    for name, x in channels.items():
        if x.shape != t.shape:
            raise ModelInputError(f"simulate_platform: {name} has shape {x.shape}, t has {t.shape}")
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise ModelInputError(
                f"simulate_platform: {name} has a non-finite value ({float(x[bad[0]])!r}) at sample "
                f"{bad[0]} (t = {t[bad[0]]:.6f} s); {bad.size} such sample(s)"
            )
    return float(step)


def _filter(b: np.ndarray, a: np.ndarray, x: np.ndarray, dc: float) -> np.ndarray:
    """lfilter starting in steady state on ``x[0]`` (the platform at rest, input held).

    Filters the deviation from ``x[0]`` from a zero state and adds back the DC gain ``dc``
    (0 for the high-passes, 1 for the low-pass) times ``x[0]``: exact, where ``lfilter_zi``
    (or sum(b)/sum(a)) of a third-order high-pass with poles near z = 1 leaves ~1e-7.
    """
    x0 = float(x[0])
    return np.asarray(lfilter(b, a, x - x0)) + dc * x0


def translation_filter(params: WashoutParameters, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete third-order washout ``s³ / ((s² + 2ζωs + ω²)(s + ω_b))`` (bilinear).

    Parameters
    ----------
    params : WashoutParameters
        Break frequencies [rad/s] and damping [1] of the washout.
    rate_hz : float
        Sample rate the filter is discretized for [Hz].

    Returns
    -------
    b, a : numpy.ndarray
        Numerator and denominator of the discrete filter (``scipy.signal.lfilter`` form).
    """
    w, z, wb = params.hp_omega, params.hp_damping, params.hp_omega_b
    den = np.polymul([1.0, 2 * z * w, w * w], [1.0, wb])
    b, a = bilinear([1.0, 0.0, 0.0, 0.0], den, fs=rate_hz)
    return np.asarray(b), np.asarray(a)


def tilt_filter(params: WashoutParameters, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete tilt-coordination low-pass ``ω² / (s² + 2ζωs + ω²)`` (bilinear).

    Parameters
    ----------
    params : WashoutParameters
        Break frequencies [rad/s] and damping [1] of the washout.
    rate_hz : float
        Sample rate the filter is discretized for [Hz].

    Returns
    -------
    b, a : numpy.ndarray
        Numerator and denominator of the discrete filter (``scipy.signal.lfilter`` form).
    """
    w, z = params.tilt_omega, params.tilt_damping
    b, a = bilinear([w * w], [1.0, 2 * z * w, w * w], fs=rate_hz)
    return np.asarray(b), np.asarray(a)


def rotation_filter(params: WashoutParameters, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete rotational washout ``s / (s + ω_r)`` (bilinear).

    Parameters
    ----------
    params : WashoutParameters
        Break frequencies [rad/s] and damping [1] of the washout.
    rate_hz : float
        Sample rate the filter is discretized for [Hz].

    Returns
    -------
    b, a : numpy.ndarray
        Numerator and denominator of the discrete filter (``scipy.signal.lfilter`` form).
    """
    b, a = bilinear([1.0, 0.0], [1.0, params.rot_omega], fs=rate_hz)
    return np.asarray(b), np.asarray(a)


@njit(cache=True)
def _limit_translation(
    a_cmd: np.ndarray, dt: float, p_max: float, v_max: float, a_max: float, a_brake: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Workspace limiter: the commanded acceleration, unless the platform must brake.

    Semi-implicit Euler (v' = v + a·dt, p' = p + v'·dt). The velocity towards a limit is kept
    below sqrt(2·a_brake·distance left) (it can still stop in time) and below distance/dt
    (it cannot cross the limit in one step), so |p| <= p_max always holds.
    """
    n = a_cmd.size
    a_out = np.empty(n)
    v_out = np.empty(n)
    p_out = np.empty(n)
    v = 0.0
    p = 0.0
    for i in range(n):
        a = min(max(a_cmd[i], -a_max), a_max)
        v_new = v + a * dt
        room_pos = max(p_max - p, 0.0)
        room_neg = max(p_max + p, 0.0)
        v_hi = min(v_max, math.sqrt(2.0 * a_brake * room_pos), room_pos / dt)
        v_lo = -min(v_max, math.sqrt(2.0 * a_brake * room_neg), room_neg / dt)
        v_new = min(max(v_new, v_lo), v_hi)
        a_out[i] = (v_new - v) / dt
        v = v_new
        p = p + v * dt
        v_out[i] = v
        p_out[i] = p
    return a_out, v_out, p_out


@njit(cache=True)
def _rate_limit(x: np.ndarray, rate_step: float, x_max: float) -> np.ndarray:
    """Follow ``x`` clipped to ±x_max, moving at most ``rate_step`` per sample."""
    n = x.size
    out = np.empty(n)
    y = min(max(x[0], -x_max), x_max)
    for i in range(n):
        target = min(max(x[i], -x_max), x_max)
        step = min(max(target - y, -rate_step), rate_step)
        y = y + step
        out[i] = y
    return out


def simulate_platform_states(
    t: np.ndarray,
    ax: np.ndarray,
    ay: np.ndarray,
    az: np.ndarray,
    roll: np.ndarray,
    pitch: np.ndarray,
    params: WashoutParameters = WashoutParameters(),
) -> PlatformMotion:
    """Platform motion from vehicle motion; see :func:`simulate_platform`.

    Parameters
    ----------
    t : numpy.ndarray
        Time [s], uniform.
    ax, ay, az : numpy.ndarray
        Vehicle body acceleration, gravity excluded [m/s^2].
    roll, pitch : numpy.ndarray
        Vehicle attitude [rad].
    params : WashoutParameters
        The washout's gains, break frequencies and limits.

    Returns
    -------
    PlatformMotion
        Translational acceleration [m/s^2], velocity [m/s] and excursion [m]; the tilt, the
        rotational channel and their clipped sum, roll and pitch [rad].
    """
    channels = {
        name: np.asarray(x, dtype=np.float64)
        for name, x in (("ax", ax), ("ay", ay), ("az", az), ("roll", roll), ("pitch", pitch))
    }
    dt = _check(np.asarray(t, dtype=np.float64), channels)
    rate = 1.0 / dt
    ax_, ay_, az_, phi, theta = channels.values()
    g = params.g
    # specific force in the vehicle's body axes (gravity (0, 0, -g) seen from the body)
    fx = ax_ - g * np.sin(theta)
    fy = ay_ + g * np.sin(phi) * np.cos(theta)
    fz = az_ + g * np.cos(phi) * np.cos(theta)

    b, a = translation_filter(params, rate)
    accel = np.empty((3, fx.size))
    vel = np.empty_like(accel)
    pos = np.empty_like(accel)
    for j, (f, k, lim) in enumerate(
        (
            (fx, params.scale_x, params.x_max),
            (fy, params.scale_y, params.y_max),
            (fz, params.scale_z, params.z_max),
        )
    ):
        a_cmd = _filter(b, a, k * f, 0.0)
        accel[j], vel[j], pos[j] = _limit_translation(
            a_cmd, dt, lim, params.v_max, params.a_max, params.brake_accel
        )

    bl, al = tilt_filter(params, rate)
    fx_lp = _filter(bl, al, params.tilt_scale * fx, 1.0)
    fy_lp = _filter(bl, al, params.tilt_scale * fy, 1.0)
    tilt_roll_target = np.arcsin(np.clip(fy_lp / g, -1.0, 1.0))
    tilt_pitch_target = -np.arcsin(np.clip(fx_lp / g, -1.0, 1.0))
    step = params.tilt_rate_limit * dt
    tilt = np.vstack(
        [
            _rate_limit(tilt_roll_target, step, params.tilt_max),
            _rate_limit(tilt_pitch_target, step, params.tilt_max),
        ]
    )

    br, ar = rotation_filter(params, rate)
    rotation = np.vstack(
        [
            _filter(br, ar, params.rot_scale * phi, 0.0),
            _filter(br, ar, params.rot_scale * theta, 0.0),
        ]
    )
    attitude = np.clip(tilt + rotation, -params.angle_max, params.angle_max)
    return PlatformMotion(
        accel=accel, velocity=vel, position=pos, tilt=tilt, rotation=rotation, attitude=attitude
    )


def simulate_platform(
    t: np.ndarray,
    ax: np.ndarray,
    ay: np.ndarray,
    az: np.ndarray,
    roll: np.ndarray,
    pitch: np.ndarray,
    params: WashoutParameters = WashoutParameters(),
) -> dict[str, np.ndarray]:
    """Motion of a compact platform driven by a classical washout from the vehicle's motion.

    Parameters
    ----------
    t : array
        Time [s], uniform (the filters are discretized for its step).
    ax, ay, az : arrays
        Vehicle body acceleration, gravity excluded [m/s^2] (ISO 8855: x forward, y left,
        z up).
    roll, pitch : arrays
        Vehicle attitude [rad] (roll positive = left side up, pitch positive = nose down).
    params : WashoutParameters

    Returns
    -------
    dict
        ``cueing_ax, cueing_ay, cueing_az`` (platform translational acceleration, gravity
        excluded) [m/s^2] and ``cueing_roll, cueing_pitch`` [rad], each shaped like ``t``.

    Raises
    ------
    ModelInputError
        ``t`` not uniform or too short, a channel mismatched in length or non-finite (the
        message names the channel and first bad sample).

    References
    ----------
    Reid, L. D., Nahon, M. A. (1985). Flight simulation motion-base drive algorithms: part 1,
    developing and testing the equations. UTIAS Report 296. Thesis section 1 (the motion
    cueing the active seat complements).
    """
    return simulate_platform_states(t, ax, ay, az, roll, pitch, params).cueing()
