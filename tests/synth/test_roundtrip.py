"""Round trip: synthesize → MCAP → importers.load_session gives back the generator's signals.

Tolerance, and why: the importer puts every topic on the 1 kHz clock by linear interpolation
(its metadata says so; the vehicle topic is 500 Hz, the seat topic 100 Hz, the platform topic
already 1 kHz). So

- at the instants a topic was sampled, the imported value is the written one: equal to the
  generator's up to the ``%.9g`` text formatting (relative 5e-9; we allow 1e-8, plus 1e-10 of
  the channel's range for the importer's float clock);
- between them, linear interpolation over a step ``h`` errs by at most ``h²/8 · max|x''|``
  (the classic bound), with ``x''`` taken from the generator's own 1 kHz signal around that
  interval (second differences; a 1 % margin plus the formatting error).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from importers import load_session
from importers.synth import (
    DECIMATION,
    PLATFORM_TOPIC,
    SEAT_TOPIC,
    VEHICLE_TOPIC,
    SynthSession,
    write_demo_session,
)

TOPIC_OF = {
    **{
        c: VEHICLE_TOPIC
        for c in (
            "chassis_ax",
            "chassis_ay",
            "chassis_az",
            "chassis_roll",
            "chassis_pitch",
            "chassis_speed",
            "chassis_yaw_rate",
            "chassis_x",
            "chassis_y",
            "chassis_distance",
        )
    },
    **{
        c: PLATFORM_TOPIC
        for c in ("cueing_ax", "cueing_ay", "cueing_az", "cueing_roll", "cueing_pitch")
    },
    **{f"recorded_pc_{n}": SEAT_TOPIC for n in range(1, 9)},
}


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_demo_session(tmp_path_factory.mktemp("rt") / "demo.mcap", "opening", 0)


def interpolation_bound(x: np.ndarray, dec: int, dt: float) -> np.ndarray:
    """Per-sample bound of the error of linear interpolation between every ``dec``-th sample."""
    n = x.size
    d2 = np.zeros(n)
    d2[1:-1] = np.abs(x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    # max |x''| over the interval that holds each sample (its two knots included, ±1 sample)
    k = np.arange(n) // dec
    knots = np.arange(0, n, dec)
    seg_max = np.maximum.reduceat(d2, knots)
    pad = np.concatenate([[0.0], seg_max, [0.0]])
    local = np.maximum(np.maximum(pad[1:-1], pad[:-2]), pad[2:])[k]
    h = dec * dt
    return local * h * h / 8.0


@pytest.mark.parametrize("time_source", ["log_time", "header"])
def test_round_trip(demo_file: Path, opening: SynthSession, time_source: str) -> None:
    session = load_session(demo_file, time_source=time_source)
    truth = opening.columns()
    t = session.t
    # same clock: 1 kHz from the first message, whichever time source (latency is constant)
    assert t.size == truth["t"].size
    assert np.abs(t - truth["t"]).max() < 1e-9
    assert session.metadata.get("platform_simulated") is False
    dt = 1.0 / opening.rate_hz
    for name, topic in TOPIC_OF.items():
        got, want = session.column(name), truth[name]
        dec = DECIMATION[topic]
        # %.9g formatting, plus 1e-10 of the channel's range: the importer's clock is float
        # seconds from integer nanoseconds, so a sample may blend in its neighbour with a
        # weight of ~1e-14
        fmt = 1e-8 * np.abs(want) + 1e-10 * np.abs(want).max() + 1e-12
        own = np.arange(0, t.size, dec)
        err = np.abs(got - want)
        assert np.all(err[own] <= fmt[own]), f"{name}: at its own samples"
        bound = 1.01 * interpolation_bound(want, dec, dt) + fmt
        worst = int(np.argmax(err - bound))
        assert np.all(err <= bound), (
            f"{name}: error {err[worst]:.3g} > bound {bound[worst]:.3g} at sample {worst}"
        )
    # the lap counter is integer: previous-sample hold; one lap in the opening
    assert np.array_equal(session.column("lap"), truth["lap"])


def test_resampling_is_what_the_bound_assumes(demo_file: Path) -> None:
    # the tolerance above rests on linear interpolation of the upsampled topics
    info = load_session(demo_file).metadata["resampling"]["channels"]
    assert "linear interpolation" in info["chassis_ay"]["action"]
    assert info["chassis_ay"]["source_rate_hz"] == pytest.approx(500.0)
    assert info["recorded_pc_2"]["source_rate_hz"] == pytest.approx(100.0)
    assert info["cueing_roll"]["source_rate_hz"] == pytest.approx(1000.0)
