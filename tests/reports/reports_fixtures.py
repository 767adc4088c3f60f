"""In-memory sessions and RunResults for the report tests (no pipeline needed).

The signals are simple closed forms with known turns: raised-cosine lateral acceleration bumps.
The 'schemes' are made from the chassis pressure with a known gain and delay so the metrics'
ranking is known in advance.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
from scipy import signal

from importers.schema import make_session
from replay.results import RunResults

# The Calabogie-like opening (Kink left, Jacques right, Gilles right, Easy left) as
# (centre [s], width [s], peak a_y [m/s^2]); positive a_y = left turn (ISO 8855, y left).
OPENING = ((3.0, 3.0, 6.0), (9.0, 3.0, -8.0), (13.5, 3.5, -7.0), (20.0, 3.0, 4.0))


def bump(t: np.ndarray, centre: float, width: float, peak: float) -> np.ndarray:
    """peak * cos^2(pi x) for |x| < 1/2, x = (t - centre) / width; zero elsewhere."""
    x = (t - centre) / width
    return np.where(np.abs(x) < 0.5, peak * np.cos(np.pi * x) ** 2, 0.0)


def bump_crossings(centre: float, width: float, peak: float, level: float) -> tuple[float, float]:
    """Times where |bump| crosses ``level`` (closed form of bump())."""
    half = np.arccos(np.sqrt(level / abs(peak))) / np.pi * width
    return centre - half, centre + half


def profile(t: np.ndarray, bumps: Any) -> np.ndarray:
    return np.sum([bump(t, *b) for b in bumps], axis=0)


def delay(x: np.ndarray, samples: int) -> np.ndarray:
    if samples == 0:
        return x.copy()
    return np.concatenate((np.full(samples, x[0]), x[:-samples]))


def highpass(t: np.ndarray, x: np.ndarray, tau: float = 20.99) -> np.ndarray:
    """First-order high-pass tau s/(tau s + 1), bilinear (stands in for the tactile filter)."""
    fs = 1.0 / (t[1] - t[0])
    b, a = signal.bilinear([tau, 0.0], [tau, 1.0], fs=fs)
    return np.asarray(signal.lfilter(b, a, x))


def make_run(
    duration: float = 30.0,
    rate: float = 200.0,
    laps: int = 1,
    gains: dict[str, tuple[float, float]] | None = None,
    with_map: bool = True,
    run_info: dict[str, Any] | None = None,
    noise: float = 0.0,
    seed: int = 0,
    bumps: Any = OPENING,
    speed: float = 40.0,
) -> RunResults:
    """A RunResults with the opening repeated ``laps`` times.

    ``gains`` maps scheme id -> (gain, delay [s]): the scheme's bladder pressure is
    ``gain * (chassis_p_lat - cueing_p_lat)`` delayed; a gain of 1 with no delay is perfect.
    """
    gains = gains or {
        "actual": (0.5, 0.15),
        "model_feedforward": (0.95, 0.02),
        "model_mpc": (0.9, 0.0),
    }
    lap_len = duration
    t = np.arange(0.0, duration * laps, 1.0 / rate)
    lap = np.floor(t / lap_len).astype(np.int64)
    tl = t - lap * lap_len
    rng = np.random.default_rng(seed)
    ay = profile(tl, bumps) + noise * rng.standard_normal(t.size)
    dist = tl * speed
    cols: dict[str, Any] = {"t": t}
    for w, scale in (("chassis", 1.0), ("cueing", 0.05)):
        cols[f"{w}_ax"] = np.zeros_like(t)
        cols[f"{w}_ay"] = ay * scale
        cols[f"{w}_az"] = np.zeros_like(t)
        cols[f"{w}_roll"] = np.zeros_like(t)
        cols[f"{w}_pitch"] = np.zeros_like(t)
    cols["chassis_speed"] = np.full_like(t, speed)
    cols["chassis_distance"] = dist
    cols["lap"] = lap
    if with_map:
        heading = np.cumsum(ay / speed) / rate
        cols["chassis_x"] = np.cumsum(speed * np.cos(heading)) / rate
        cols["chassis_y"] = np.cumsum(speed * np.sin(heading)) / rate
    session = make_session(cols, {"source": "synthetic.parquet", "sha256": "ab" * 32})

    # pressure [Pa]: trunk pushed to the right in a left turn -> negative (right bladder)
    k = 67.0 / 0.016 * 0.5
    chassis_p = -k * ay
    cueing_p = -k * ay * 0.05
    models = pa.table(
        {
            "t": t,
            "chassis_p_lat": chassis_p,
            "cueing_p_lat": cueing_p,
            "chassis_p_lat_perceived": highpass(t, chassis_p),
            "cueing_p_lat_perceived": highpass(t, cueing_p),
        }
    )
    schemes = {}
    offset = 2e4
    for scheme_id, (gain, lag_s) in gains.items():
        p0 = delay(gain * (chassis_p - cueing_p), int(round(lag_s * rate)))
        y_total = cueing_p + p0
        cols_s: dict[str, Any] = {
            "t": t,
            "pc_trunk_left": offset + np.maximum(p0, 0.0) * 2.0,
            "pc_trunk_right": offset + np.maximum(-p0, 0.0) * 2.0,
            "p0": p0,
            "p0_delivered": p0,
            "y_total": y_total,
            "y_perceived": highpass(t, y_total),
            "pc_clipped": np.zeros(t.size, dtype=bool),
            "bladder_valid": np.ones(t.size, dtype=bool),
        }
        if scheme_id == "model_mpc":
            solve = np.full(t.size, np.nan)
            solve[::2] = 0.002 + 0.001 * rng.random(solve[::2].size)
            solve[10::400] = 0.008  # a few missed deadlines
            cols_s["solve_time_s"] = solve
        schemes[scheme_id] = pa.table(cols_s)
    info = run_info or {
        "session": {"source": "synthetic.parquet", "sha256": "ab" * 32},
        "config": {"bladder": {"ceiling_pa": 1.5e5}},
        "schemes": list(gains),
    }
    return RunResults(session=session, models=models, schemes=schemes, turns=None, run_info=info)
