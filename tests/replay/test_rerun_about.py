"""The recording's /about page says when the platform motion is asreplay's own model.

A vehicle-only log has its platform simulated by the built-in washout; the cueing world and
the platform-only baseline in the viewer are then a model, and the viewer must say so.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from importers import load_session
from replay.config import RunConfig
from replay.pipeline import run_results
from replay.rerun_log import write_recording


def _about(path: Path) -> str:
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/about":
            rb = chunk.to_record_batch()
            return str(rb.column("TextDocument:text").to_pylist()[-1][0])
    raise AssertionError("no /about in the recording")


def _csv(path: Path, platform: bool) -> Path:
    t = np.arange(401) / 200.0
    cols = {
        "t": t,
        "chassis_ax": 0.5 * np.sin(t),
        "chassis_ay": 4.0 * np.sin(2.0 * t),
        "chassis_az": 0.0 * t,
        "chassis_roll": 0.01 * np.sin(2.0 * t),
        "chassis_pitch": 0.0 * t,
    }
    if platform:
        for k in ("ax", "ay", "az", "roll", "pitch"):
            cols[f"cueing_{k}"] = 0.3 * cols[f"chassis_{k}"]
    lines = [",".join(cols)] + [
        ",".join(repr(float(v[i])) for v in cols.values()) for i in range(t.size)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_about_says_the_platform_was_simulated(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the importer's own note about it
        session = load_session(_csv(tmp_path / "veh.csv", platform=False), rate_hz=200.0)
    assert session.metadata["platform_simulated"] is True
    results = run_results(session, RunConfig(), ["actual"], None)
    info = write_recording(results, tmp_path / "veh.rrd")
    assert "Platform simulated" in _about(info.path)


def test_about_of_a_recorded_platform_says_nothing_of_it(tmp_path: Path) -> None:
    session = load_session(_csv(tmp_path / "full.csv", platform=True), rate_hz=200.0)
    assert session.metadata["platform_simulated"] is False
    results = run_results(session, RunConfig(), ["actual"], None)
    info = write_recording(results, tmp_path / "full.rrd")
    assert "simulated" not in _about(info.path).lower()
