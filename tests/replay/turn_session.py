"""A made-up session for the replay tests: one left turn on the chassis, and a platform that
gives a delayed third of it plus noise (shared by the pipeline, storage and export tests)."""

from __future__ import annotations

import numpy as np

from importers.schema import Session, make_session

G = 9.81  # [m/s^2]


def left_turn_session(
    duration_s: float,
    seed: int,
    *,
    turn_end_s: float,
    peak_g: float,
    vibration_ms2: float = 0.0,
    source: str,
) -> Session:
    """The turn ramps in from 0.5 s and out by ``turn_end_s`` [s] to ``peak_g`` [g] of lateral
    acceleration, with a 7 Hz vibration of ``vibration_ms2`` [m/s^2] on top (none: 0); 1 kHz."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * 1000) + 1
    t = np.arange(n) / 1000.0
    x = np.clip((t - 0.5) / 0.8, 0, 1) * np.clip((turn_end_s - t) / 0.8, 0, 1)
    ay = peak_g * G * (0.5 - 0.5 * np.cos(np.pi * x))
    if vibration_ms2:
        ay = ay + vibration_ms2 * np.sin(2 * np.pi * 7 * t)
    z = np.zeros(n)
    cols = {
        "t": t,
        "chassis_ax": -1.5 * x,
        "chassis_ay": ay,
        "chassis_az": 0.3 * np.sin(2 * np.pi * 3 * t),
        "chassis_roll": -0.03 * x,
        "chassis_pitch": z,
        "cueing_ax": -0.5 * x,
        "cueing_ay": np.concatenate([z[:120], 0.35 * ay[:-120]]) + 0.3 * rng.standard_normal(n),
        "cueing_az": z,
        "cueing_roll": 0.02 * np.sin(2 * np.pi * 0.3 * t),
        "cueing_pitch": z,
    }
    return make_session(cols, {"source": source})
