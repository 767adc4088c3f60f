"""Small synthetic canonical sessions for the scheme tests (a few seconds at 1 kHz)."""

from __future__ import annotations

import numpy as np

from importers.schema import Session, make_session

G = 9.81


def smooth_step(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """0 before t0, 1 after t1, a cosine ramp between."""
    x = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def turns_session(duration_s: float = 6.0, rate_hz: float = 1000.0, seed: int = 0) -> Session:
    """A left turn then a right turn on the chassis; the platform gives part of it, late.

    The cueing world has a scaled, delayed lateral acceleration, a roll tilt of the wrong
    sign at times and noise, so that every policy branch (same sign smaller, larger, opposite
    sign) occurs.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    left = smooth_step(t, 0.5, 1.2) - smooth_step(t, 2.4, 3.0)
    right = smooth_step(t, 3.3, 3.9) - smooth_step(t, 5.0, 5.6)
    ay_ch = 0.9 * G * left - 0.6 * G * right + 0.3 * np.sin(2 * np.pi * 7.0 * t)
    ax_ch = -3.0 * smooth_step(t, 0.2, 0.6) * (1 - smooth_step(t, 1.0, 1.4)) + 2.0 * right
    az_ch = 0.5 * np.sin(2 * np.pi * 2.0 * t)
    roll_ch = -0.03 * left + 0.02 * right
    lag = int(0.15 * rate_hz)
    ay_cu = np.concatenate([np.zeros(lag), 0.35 * ay_ch[:-lag]]) + 0.4 * rng.standard_normal(n)
    ax_cu = 0.3 * ax_ch
    roll_cu = 0.05 * np.sin(2 * np.pi * 0.4 * t)  # tilt coordination, sometimes of the wrong sign
    cols = {
        "t": t,
        "chassis_ax": ax_ch,
        "chassis_ay": ay_ch,
        "chassis_az": az_ch,
        "chassis_roll": roll_ch,
        "chassis_pitch": np.zeros(n),
        "cueing_ax": ax_cu,
        "cueing_ay": ay_cu,
        "cueing_az": 0.2 * az_ch,
        "cueing_roll": roll_cu,
        "cueing_pitch": np.zeros(n),
    }
    return make_session(cols, {"source": "synthetic turns_session", "seed": seed})


def step_session(ay_step: float, t_step: float = 0.5, duration_s: float = 3.0) -> Session:
    """Chassis lateral acceleration stepping from 0 to ``ay_step`` [m/s^2] at ``t_step``."""
    n = int(round(duration_s * 1000)) + 1
    t = np.arange(n) / 1000.0
    ay = np.where(np.arange(n) >= int(round(t_step * 1000)), ay_step, 0.0)
    z = np.zeros(n)
    cols = {"t": t}
    for w in ("chassis", "cueing"):
        cols.update(
            {
                f"{w}_ax": z,
                f"{w}_ay": ay if w == "chassis" else 0.2 * ay,
                f"{w}_az": z,
                f"{w}_roll": z,
                f"{w}_pitch": z,
            }
        )
    return make_session(cols, {"source": "synthetic step_session"})
