"""The ground truth of the demo session: every signal the MCAP carries, on one 1 kHz clock."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from importers.synth.seat import BAR, vi_baseline_bar
from importers.synth.track import get_track
from importers.synth.vehicle import VehicleParameters, drive, speed_profile
from importers.synth.washout import WashoutParameters, simulate_platform
from replay.errors import ConfigError

BASE_RATE_HZ = 1000.0
MAX_DURATION_S = 4 * 3600.0


@dataclass(frozen=True)
class SynthSession:
    """The generator's signals, sampled at :data:`BASE_RATE_HZ` (SI, ISO 8855 axes).

    The MCAP's platform topic carries every sample, the vehicle topic every 2nd (500 Hz), the
    seat topic every 10th (100 Hz). ``recorded_pc`` is (n, 8), bladders 1..8 [Pa].
    """

    track: str
    seed: int
    rate_hz: float
    t: np.ndarray
    chassis_ax: np.ndarray
    chassis_ay: np.ndarray
    chassis_az: np.ndarray
    chassis_roll: np.ndarray
    chassis_pitch: np.ndarray
    chassis_yaw: np.ndarray
    chassis_speed: np.ndarray
    chassis_yaw_rate: np.ndarray
    chassis_x: np.ndarray
    chassis_y: np.ndarray
    chassis_distance: np.ndarray
    lap: np.ndarray
    cueing_ax: np.ndarray
    cueing_ay: np.ndarray
    cueing_az: np.ndarray
    cueing_roll: np.ndarray
    cueing_pitch: np.ndarray
    recorded_pc: np.ndarray
    lap_time_s: float

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    def columns(self) -> dict[str, np.ndarray]:
        """Canonical session columns (``importers.schema`` names) at the base rate."""
        out: dict[str, np.ndarray] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) and f.name not in ("recorded_pc", "chassis_yaw"):
                out[f.name] = v
        for j in range(8):
            out[f"recorded_pc_{j + 1}"] = self.recorded_pc[:, j]
        return out


def _check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ConfigError(f"seed = {seed!r} must be a non-negative integer")
    return int(seed)


def synthesize(
    track: str = "opening",
    seed: int = 0,
    duration_s: float | None = None,
    *,
    vehicle: VehicleParameters | None = None,
    washout: WashoutParameters | None = None,
) -> SynthSession:
    """Synthesize the demo session's signals.

    Parameters
    ----------
    track : str
        A key of ``TRACKS`` ("opening": 30 s from the line; "lap": one flying lap).
    seed : int
        Seed of the road and engine vibration (same seed, same signals, bit for bit).
    duration_s : float, optional
        Session length [s]; default the track's (30 s, or one lap). Longer sessions keep
        lapping (the speed profile repeats, the vibration does not).
    vehicle, washout : VehicleParameters, WashoutParameters, optional
        The car and the platform (default: their defaults).

    Returns
    -------
    SynthSession
    """
    vehicle = vehicle if vehicle is not None else VehicleParameters()
    washout = washout if washout is not None else WashoutParameters()
    tr = get_track(track)
    seed = _check_seed(seed)
    geom = tr.sample(0.5)
    profile = speed_profile(geom, vehicle)
    if duration_s is None:
        duration_s = (
            tr.default_duration_s if tr.default_duration_s is not None else profile.lap_time
        )
    if (
        isinstance(duration_s, bool)
        or not isinstance(duration_s, (int, float))
        or not math.isfinite(duration_s)
        or not 0.05 <= duration_s <= MAX_DURATION_S
    ):
        raise ConfigError(
            f"duration_s = {duration_s!r} must be a number of seconds in [0.05, {MAX_DURATION_S:g}]"
        )
    # a fixed sample count: the clock is i / rate exactly, whatever the duration's rounding
    rng = np.random.default_rng(seed)
    veh = drive(geom, profile, float(duration_s), BASE_RATE_HZ, rng, vehicle)
    cue = simulate_platform(veh.t, veh.ax, veh.ay, veh.az, veh.roll, veh.pitch, washout)
    pc = vi_baseline_bar(veh.ax, veh.ay, veh.az, BASE_RATE_HZ) * BAR
    return SynthSession(
        track=tr.name,
        seed=seed,
        rate_hz=BASE_RATE_HZ,
        t=veh.t,
        chassis_ax=veh.ax,
        chassis_ay=veh.ay,
        chassis_az=veh.az,
        chassis_roll=veh.roll,
        chassis_pitch=veh.pitch,
        chassis_yaw=veh.yaw,
        chassis_speed=veh.speed,
        chassis_yaw_rate=veh.yaw_rate,
        chassis_x=veh.x,
        chassis_y=veh.y,
        chassis_distance=veh.distance,
        lap=veh.lap,
        cueing_ax=cue["cueing_ax"],
        cueing_ay=cue["cueing_ay"],
        cueing_az=cue["cueing_az"],
        cueing_roll=cue["cueing_roll"],
        cueing_pitch=cue["cueing_pitch"],
        recorded_pc=pc,
        lap_time_s=profile.lap_time,
    )
