"""Per-turn metrics against values computed by hand on small signals."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest
from reports_fixtures import make_run
from scipy import stats

from importers.schema import make_session
from replay.errors import MissingChannelError
from replay.results import RunResults
from reports.metrics import BASELINE, COLUMNS, MetricsConfig, lagged_correlation, turn_metrics
from reports.turns import session_turns

DT = 0.1


def _turn(t_entry: float, t_apex: float, t_exit: float, direction: str = "left") -> pa.Table:
    return pa.table(
        {
            "turn_id": ["T01"],
            "occurrence": [0],
            "lap": pa.array([None], pa.int64()),
            "direction": [direction],
            "t_entry": [t_entry],
            "t_apex": [t_apex],
            "t_exit": [t_exit],
            "s_apex": [math.nan],
        }
    )


def _small_run() -> RunResults:
    """21 samples at 10 Hz; the turn is samples 5..15 (t = 0.5 .. 1.5 s)."""
    n = 21
    t = np.arange(n) * DT
    z = np.zeros(n)
    chassis = z.copy()
    chassis[5:16] = [0, 0, 2000, 3000, 3000, 3000, 2000, 0, 0, -2000, 0]
    y_total = z.copy()
    y_total[5:16] = [1500, 0, 0, 3000, 3000, 500, 2000, 0, 0, 2000, 0]
    perceived_ref = z.copy()
    y_perceived = z.copy()
    y_perceived[5:16] = [3000, -4000, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    pc_left = np.full(n, 20000.0)
    pc_left[5:16] = [20000, 20000, 20000, 20500, 21000, 149800, 149900, 149600, 30000, 20000, 20000]
    pc_right = np.full(n, 20000.0)
    pc_right[12] = 25000.0
    solve = np.full(n, np.nan)
    solve[[3, 6, 8, 10, 18]] = [0.009, 0.002, 0.006, 0.004, 0.007]
    clipped = np.zeros(n, dtype=bool)
    clipped[10:12] = True
    valid = np.ones(n, dtype=bool)
    valid[11] = False
    session = make_session(
        {
            "t": t,
            **{
                f"{w}_{c}": z
                for w in ("chassis", "cueing")
                for c in ("ax", "ay", "az", "roll", "pitch")
            },
        }
    )
    models = pa.table(
        {
            "t": t,
            "chassis_p_lat": chassis,
            "chassis_p_lat_perceived": perceived_ref,
            "cueing_p_lat": 0.5 * chassis,
            "cueing_p_lat_perceived": z,
        }
    )
    scheme = pa.table(
        {
            "t": t,
            "pc_trunk_left": pc_left,
            "pc_trunk_right": pc_right,
            "y_total": y_total,
            "y_perceived": y_perceived,
            "pc_clipped": clipped,
            "bladder_valid": valid,
            "solve_time_s": solve,
        }
    )
    return RunResults(
        session=session,
        models=models,
        schemes={"model_mpc": scheme},
        run_info={"config": {"bladder": {"ceiling_pa": 150000.0}}},
    )


def test_hand_computed_metrics() -> None:
    run = _small_run()
    table = turn_metrics(run, _turn(0.5, 0.8, 1.5))
    rows = {r["scheme"]: r for r in table.to_pylist()}
    assert list(rows) == [BASELINE, "model_mpc"]
    m = rows["model_mpc"]
    assert m["n_samples"] == 11
    # perceived error [3000, -4000, 0 x 9]: RMS = sqrt((9e6 + 16e6) / 11), peak 4000
    assert m["rms_err_perceived"] == pytest.approx(math.sqrt(25e6 / 11), rel=1e-12)
    assert m["peak_err_perceived"] == pytest.approx(4000.0)
    # total error [1500, 0, -2000, 0, 0, -2500, 0, 0, 0, 4000, 0]
    assert m["rms_err_total"] == pytest.approx(
        math.sqrt((1500**2 + 2000**2 + 2500**2 + 4000**2) / 11)
    )
    assert m["peak_err_total"] == pytest.approx(4000.0)
    # false cues: sample 5 (1500 where the chassis has none), sample 14 (wrong side): 0.2 s;
    # missing: sample 7 (chassis 2000, seat 0) and 10 (3000 vs 500): 0.2 s
    assert m["false_cue_s"] == pytest.approx(0.2)
    assert m["missing_cue_s"] == pytest.approx(0.2)
    # the loaded side is left (chassis > 0 at the apex); 20000 at entry, >= 21000 at sample 9
    assert m["onset_delay_s"] == pytest.approx(0.4)
    assert m["pc_peak_pa"] == pytest.approx(149900.0)
    # ceiling 150000 - 500: samples 10, 11, 12 -> 0.3 s; clipped 10, 11 -> 0.2 s; invalid 11
    assert m["ceiling_s"] == pytest.approx(0.3)
    assert m["clipped_s"] == pytest.approx(0.2)
    assert m["invalid_s"] == pytest.approx(0.1)
    tv_left = 500 + 500 + 128800 + 100 + 300 + 119600 + 10000
    tv_right = 5000 + 5000
    assert m["valve_tv_pa"] == pytest.approx(tv_left + tv_right)
    # solves inside the window: 0.002, 0.006, 0.004; p99 by linear interpolation between
    # the 2nd and 3rd of the sorted values at rank 0.99 * 2 = 1.98
    assert m["solve_p99_s"] == pytest.approx(0.004 + 0.98 * 0.002)
    assert m["missed_deadlines"] == 1
    r = stats.pearsonr(
        run.models.column("chassis_p_lat").to_numpy()[5:16],
        [1500, 0, 0, 3000, 3000, 500, 2000, 0, 0, 2000, 0],
    )
    assert m["corr_total"] == pytest.approx(r.statistic, rel=1e-12)

    b = rows[BASELINE]
    # the passive seat feels the platform: half the chassis pressure here
    half_err = np.array([0, 0, 1000, 1500, 1500, 1500, 1000, 0, 0, 1000, 0])
    assert b["rms_err_total"] == pytest.approx(math.sqrt(np.mean(half_err**2)))
    assert b["corr_total"] == pytest.approx(1.0)
    assert b["false_cue_s"] == 0.0
    # the platform's 1000 Pa reaches the 1000 Pa threshold (>=): no missing cue; at 1200 Pa
    # samples 7, 11 and 14 (1000 Pa felt against 2000 Pa) are missing
    assert b["missing_cue_s"] == 0.0
    strict = turn_metrics(run, _turn(0.5, 0.8, 1.5), MetricsConfig(cue_threshold_pa=1200.0))
    assert strict.to_pylist()[0]["missing_cue_s"] == pytest.approx(0.3)
    for key in ("onset_delay_s", "pc_peak_pa", "ceiling_s", "valve_tv_pa", "solve_p99_s"):
        assert math.isnan(b[key])
    assert b["missed_deadlines"] is None


def test_onset_never_reached_is_nan() -> None:
    run = _small_run()
    row = turn_metrics(run, _turn(0.5, 0.8, 1.5), MetricsConfig(onset_rise_pa=2e5)).to_pylist()[1]
    assert math.isnan(row["onset_delay_s"])


@pytest.mark.parametrize("delay_samples", [37.0, -20.0, 12.5])
def test_lag_of_a_shifted_pulse(delay_samples: float) -> None:
    fs = 1000.0
    t = np.arange(0, 4.0, 1 / fs)

    def pulse(shift: float) -> np.ndarray:
        return np.exp(-0.5 * ((t - 2.0 - shift) / 0.2) ** 2)

    ref, late = pulse(0.0), 3.0 * pulse(delay_samples / fs) + 7.0  # scale and offset ignored
    lag, rho = lagged_correlation(ref, late, 1000, 3000, 500)
    # parabolic refinement of a Gaussian correlation peak: error << 0.05 sample
    assert lag == pytest.approx(delay_samples, abs=0.05)
    assert rho == pytest.approx(1.0, abs=1e-3)


def test_lag_reported_in_seconds_on_fixture() -> None:
    # the fixture's model_mpc has no delay; its y_total mixes undelayed platform pressure
    run = make_run(gains={"a": (1.0, 0.0), "b": (1.0, 0.1)}, rate=200.0)
    table = turn_metrics(run, session_turns(run.session)).to_pylist()
    lags = {(r["turn_id"], r["scheme"]): r["lag_s"] for r in table}
    for tid in ("T01", "T02", "T03", "T04"):
        assert lags[(tid, "a")] == pytest.approx(0.0, abs=1e-3)
        # 95 % of y_total delayed 0.1 s, 5 % (the platform) not: peak a little under 0.1 s
        assert 0.085 < lags[(tid, "b")] < 0.1
    # and the perfect scheme a has no error at all
    assert max(r["rms_err_total"] for r in table if r["scheme"] == "a") < 1e-9


def test_columns_documented_and_missing_column_named() -> None:
    run = _small_run()
    table = turn_metrics(run, _turn(0.5, 0.8, 1.5))
    for name in COLUMNS:
        assert name in table.column_names
    broken = RunResults(
        session=run.session,
        models=run.models.drop_columns(["chassis_p_lat_perceived"]),
        schemes=run.schemes,
    )
    with pytest.raises(MissingChannelError, match="models: column 'chassis_p_lat_perceived'"):
        turn_metrics(broken, _turn(0.5, 0.8, 1.5))


def test_readme_lists_every_column() -> None:
    from pathlib import Path

    from reports.metrics import columns_markdown

    readme = (Path(__file__).parents[2] / "reports" / "README.md").read_text()
    assert columns_markdown() in readme  # regenerate the block when COLUMNS change


def test_lag_of_a_constant_window_is_nan() -> None:
    x = np.ones(100)
    y = np.sin(np.arange(100.0))
    assert all(math.isnan(v) for v in lagged_correlation(x, y, 10, 90, 5))  # reference flat
    assert all(math.isnan(v) for v in lagged_correlation(y, x, 10, 90, 5))  # signal flat
