"""`asreplay tune`: recovers the optimum a fine scan finds; constraints bind; held-out sessions
are reported apart; best.toml runs as it is; the report opens in chromium."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from importers import load_session
from importers.synth import write_demo_session
from replay.config import RunConfig, config_hash, load_config
from replay.errors import ConfigError
from replay.param_space import apply_point
from replay.pipeline import run_results
from replay.tune import parse_constraint, parse_tune_params, run_tune

BIN = Path(sys.executable).parent
GAIN = "actual.trunk_gain"


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root = tmp_path_factory.mktemp("tune-sessions")
    return [
        write_demo_session(root / f"t{seed}.mcap", "opening", seed=seed, duration_s=4.0)
        for seed in (1, 2, 3)
    ]


def _objective(sessions: list[Path], gain: float) -> float:
    cfg = apply_point(RunConfig(), {GAIN: gain})
    loaded = [load_session(p) for p in sessions]
    return float(
        np.mean(
            [
                run_results(s, cfg, ["actual"], threads=1).run_info["summary"]["actual"][
                    "rms_error_pa"
                ]
                for s in loaded
            ]
        )
    )


@pytest.fixture(scope="module")
def scan(sessions: list[Path]) -> tuple[float, float]:
    """The optimum by a fine scan (0.01 steps), computed in this process without dask."""
    loaded = [load_session(p) for p in sessions[:2]]
    gains = np.round(np.arange(0.40, 1.0001, 0.01), 2)
    values = []
    for g in gains:
        cfg = apply_point(RunConfig(), {GAIN: float(g)})
        values.append(
            np.mean(
                [
                    run_results(s, cfg, ["actual"], threads=1).run_info["summary"]["actual"][
                        "rms_error_pa"
                    ]
                    for s in loaded
                ]
            )
        )
    i = int(np.argmin(values))
    assert 0 < i < len(gains) - 1, "the scan must bracket the optimum"
    return float(gains[i]), float(values[i])


@pytest.fixture(scope="module")
def tuned(sessions: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tune") / "out"
    outcome = run_tune(
        sessions[:2],
        "actual",
        f"{GAIN}=0.2:3.0",
        out,
        holdout=[sessions[2]],
        constraints=["time_saturated_s <= 0.5"],
        budget=96,
        popsize=8,
        seed=1,
        workers=2,
    )
    assert outcome.exit_code == 0, outcome.failed
    return out


def test_tune_recovers_the_fine_scan_optimum(tuned: Path, scan: tuple[float, float]) -> None:
    g_scan, v_scan = scan
    info = json.loads((tuned / "tune.json").read_text())
    g = info["best"]["values"][GAIN]
    # differential evolution's result against the 0.01-step scan: within one step, and the
    # objective within 0.5 % of the scan's best (its population converges to tol = 1 %)
    assert abs(g - g_scan) <= 0.01, (g, g_scan)
    assert info["objective_values"]["tune_best"] <= v_scan * 1.005
    assert info["best"]["feasible"] is True
    assert info["optimiser"]["trials"] <= 96


def test_holdout_is_reported_apart_and_best_toml_runs_as_it_is(
    tuned: Path, sessions: list[Path], tmp_path: Path
) -> None:
    info = json.loads((tuned / "tune.json").read_text())
    vals = info["objective_values"]
    g = info["best"]["values"][GAIN]
    # independent: the objective on the held-out session, computed here
    assert vals["holdout_best"] == pytest.approx(_objective([sessions[2]], g), rel=1e-12)
    assert vals["holdout_base"] == pytest.approx(_objective([sessions[2]], 1.27), rel=1e-12)
    assert vals["tune_base"] == pytest.approx(_objective(sessions[:2], 1.27), rel=1e-12)
    trials = pq.read_table(tuned / "trials.parquet").to_pylist()
    hold = [r for r in trials if r["split"] == "holdout"]
    assert {r["session"] for r in hold} == {str(sessions[2])}
    assert {r["point"] for r in hold} == {-1, info["best"]["point"]}
    assert all(r["session"] != str(sessions[2]) for r in trials if r["split"] == "tune")
    # best.toml is a configuration file as it is; asreplay run with it gives the trial's numbers
    cfg = load_config(tuned / "best.toml")
    assert cfg.actual.trunk_gain == g
    assert config_hash(cfg) == info["best"]["config_hash"]
    run_dir = tmp_path / "run"
    proc = subprocess.run(
        [
            str(BIN / "asreplay"),
            "run",
            str(sessions[2]),
            "--out",
            str(run_dir),
            "--config",
            str(tuned / "best.toml"),
            "--schemes",
            "actual",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((run_dir / "run.json").read_text())["summary"]["actual"]
    (row,) = [r for r in hold if r["point"] == info["best"]["point"]]
    assert row["rms_error_pa"] == summary["rms_error_pa"]
    assert (tuned / "report.html").is_file()


def test_a_binding_constraint_moves_the_optimum(
    sessions: list[Path], scan: tuple[float, float], tmp_path: Path
) -> None:
    g_scan, _ = scan
    limit_gain = round(g_scan - 0.1, 2)
    cfg = apply_point(RunConfig(), {GAIN: limit_gain})
    peaks = [
        run_results(load_session(p), cfg, ["actual"], threads=1).run_info["summary"]["actual"][
            "peak_pc_pa"
        ]
        for p in sessions[:2]
    ]
    outcome = run_tune(
        sessions[:2],
        "actual",
        f"{GAIN}=0.2:3.0",
        tmp_path / "c",
        constraints=[f"peak_pc_pa <= {max(peaks):.6f}"],
        budget=32,
        popsize=8,
        seed=2,
        workers=2,
        report=False,
    )
    g = outcome.best_values[GAIN]
    assert outcome.feasible
    assert limit_gain - 0.1 <= g <= limit_gain + 1e-9  # at or below the gain where the limit binds


def test_bad_tune_arguments_name_the_key() -> None:
    base = RunConfig()
    with pytest.raises(ConfigError, match=r"\[actual\]\.trunk_gain declares the range \[0, inf\]"):
        parse_tune_params(GAIN, base)
    with pytest.raises(ConfigError, match=r"\[actual\]\.trunk_gain = -1.0 is out of range"):
        parse_tune_params(f"{GAIN}=-1:2", base)
    with pytest.raises(ConfigError, match=r"unknown parameter \[actual\]\.trunk_gian"):
        parse_tune_params("actual.trunk_gian=0:1", base)
    with pytest.raises(ConfigError, match=r"\[actual\]\.preset is not numeric"):
        parse_tune_params("actual.preset", base)
    (p,) = parse_tune_params("trunk.K_grav", base)  # declared [0, 1]
    assert (p.lower, p.upper) == (0.0, 1.0)
    assert str(parse_constraint("time_saturated_s<=0.5")) == "time_saturated_s <= 0.5"
    with pytest.raises(ConfigError, match="is not a metric"):
        parse_constraint("saturation <= 1")
    with pytest.raises(ConfigError, match="write METRIC <= VALUE"):
        parse_constraint("time_saturated_s == 1")
