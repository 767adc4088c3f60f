"""Conflict and headroom through the real pipeline and turn metrics, against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest
from reports_fixtures import OPENING, profile

from importers.schema import make_session
from replay.config import RunConfig
from replay.pipeline import run_results
from replay.results import RunResults
from reports.headroom import bladder_headroom
from reports.metrics import MetricsConfig, turn_metrics
from reports.seat_checks import headroom_summary, scheme_conflict
from reports.turns import session_turns
from schemes.actual import ActualConfig, vi_baseline
from schemes.evaluation import finish_scheme, inner_pressures
from schemes.models.parameters import BladderParameters

G = 9.80665
RATE = 1000.0
WRONG = 1  # Jacques: the second turn of the opening


def _wrong_tilt_session() -> tuple[object, np.ndarray]:
    """The opening's four turns; the platform tilt-coordinates 30 % of a_y, wrongly in Jacques.

    A roll φ acts on the trunk like a lateral acceleration g·sin φ (F_tilt = -m g sin φ beside
    m·a_y,drv = -m a_y), so a helpful tilt has the sign of a_y; in Jacques it has the other.
    """
    t = np.arange(int(24 * RATE)) / RATE
    ay = profile(t, OPENING)
    sign = np.ones_like(t)
    centre, width, _ = OPENING[WRONG]
    sign[np.abs(t - centre) < width / 2] = -1.0
    z = np.zeros_like(t)
    cols = {
        "t": t,
        "chassis_ax": z,
        "chassis_ay": ay,
        "chassis_az": z,
        "chassis_roll": z,
        "chassis_pitch": z,
        "cueing_ax": z,
        "cueing_ay": z,
        "cueing_az": z,
        "cueing_roll": np.arcsin(np.clip(0.3 * sign * ay / G, -1, 1)),
        "cueing_pitch": z,
    }
    return make_session(cols), t


@pytest.fixture(scope="module")
def wrong_tilt_run() -> RunResults:
    session, _ = _wrong_tilt_session()
    config = RunConfig()
    run = run_results(session, config, ["model_feedforward_straight"], threads=1)
    models = run.models
    # a seat that only reinforces the platform's own cue: p0 = 0.5 p'_cu (both ways)
    p0 = 0.5 * models.column("cueing_p_lat").to_numpy()
    pcl, pcr, valid = inner_pressures(p0, models.column("cueing_d").to_numpy(), config.bladder)
    run.schemes["follows_platform"] = finish_scheme(
        models,
        bladder=config.bladder,
        filters=config.filters,
        pc_left=pcl,
        pc_right=pcr,
        p0=p0,
        bladder_valid=valid,
    )
    run.turns = turn_metrics(run, session_turns(run.session, config.turns), config.metrics)
    return run


def test_wrong_tilt_in_one_turn_is_a_conflict_in_that_turn_only(wrong_tilt_run: RunResults):
    rows = wrong_tilt_run.turns.to_pylist()
    occurrences = sorted({r["occurrence"] for r in rows})
    assert len(occurrences) == 4
    straight = {r["occurrence"]: r for r in rows if r["scheme"] == "model_feedforward_straight"}
    for occ, r in straight.items():
        if occ == WRONG:
            # p0 = p_ch - p_cu presses with the car, the platform against it: most of the turn
            assert r["conflict_s"] > 0.5 * r["duration_s"], r
            assert r["conflict_peak_pa"] > 1000.0
        else:
            assert r["conflict_s"] == 0.0, r
            assert r["conflict_peak_pa"] == 0.0
    for r in rows:
        if r["scheme"] in ("follows_platform", "platform_only"):
            assert r["conflict_s"] == 0.0, r


def test_conflict_in_the_turn_matches_the_sample_test(wrong_tilt_run: RunResults):
    """The turn's conflict_s counts the samples where the seat and the platform have opposite
    signs, both beyond 1000 Pa (computed here with plain NumPy from the tables)."""
    run = wrong_tilt_run
    models, table = run.models, run.schemes["model_feedforward_straight"]
    t = models.column("t").to_numpy()
    seat = table.column("p0_delivered").to_numpy()
    plat = models.column("cueing_p_lat").to_numpy()
    seat_p = (
        table.column("y_perceived").to_numpy() - models.column("cueing_p_lat_perceived").to_numpy()
    )
    plat_p = models.column("cueing_p_lat_perceived").to_numpy()
    opposite = ((np.abs(seat) >= 1e3) & (np.abs(plat) >= 1e3) & (seat * plat < 0)) | (
        (np.abs(seat_p) >= 1e3) & (np.abs(plat_p) >= 1e3) & (seat_p * plat_p < 0)
    )
    r = next(
        r
        for r in run.turns.to_pylist()
        if r["scheme"] == "model_feedforward_straight" and r["occurrence"] == WRONG
    )
    window = (t >= r["t_entry"] - 1e-9) & (t <= r["t_exit"] + 1e-9)
    c = scheme_conflict(models, table, MetricsConfig())
    # no washout in this session: every conflict is of the opposite kind
    assert np.count_nonzero(c.diverging) == 0
    assert r["conflict_s"] == pytest.approx(np.count_nonzero(opposite & window) / RATE, abs=0.1)
    assert r["conflict_s"] == pytest.approx(np.count_nonzero(c.mask & window) / RATE, abs=1e-9)
    both = np.minimum(np.abs(seat), np.abs(plat))
    assert r["conflict_peak_pa"] >= both[window & opposite].max() - 1e-9
    assert wrong_tilt_run.run_info["summary"]["model_feedforward_straight"]["conflict_s"] == (
        pytest.approx(np.count_nonzero(c.mask) / RATE)
    )


# --- headroom: a short session with a known ceiling hit -------------------------------------

DT = 0.01
CEILING = 150000.0


def _ceiling_run() -> RunResults:
    """3 s at 100 Hz; the left bladder's demand is a triangle 0.2 -> 1.8 -> 0.2 bar peaking at
    t = 1.5 s (1 s half-width): above the 1.5 bar ceiling for |t - 1.5| < 0.1875 s."""
    n = 301
    t = np.arange(n) * DT
    z = np.zeros(n)
    tri = np.maximum(0.0, 1.0 - np.abs(t - 1.5) / 1.0)
    demand_left = 20000.0 + 160000.0 * tri
    demand_right = np.full(n, 20000.0)
    models = pa.table(
        {
            "t": t,
            "chassis_p_lat": z,
            "chassis_p_lat_perceived": z,
            "cueing_p_lat": z,
            "cueing_p_lat_perceived": z,
            "cueing_d": z,
        }
    )
    config = RunConfig()
    assert config.bladder.ceiling_pa == CEILING == BladderParameters().ceiling_pa
    scheme = finish_scheme(
        models,
        bladder=config.bladder,
        filters=config.filters,
        pc_left=demand_left,
        pc_right=demand_right,
    )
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
    return RunResults(
        session=session,
        models=models,
        schemes={"model_feedforward": scheme},
        run_info={"config": {"bladder": {"ceiling_pa": CEILING}}},
    )


def _one_turn(t_entry: float, t_exit: float) -> pa.Table:
    return pa.table(
        {
            "turn_id": ["T01"],
            "occurrence": [0],
            "lap": pa.array([None], pa.int64()),
            "direction": ["left"],
            "t_entry": [t_entry],
            "t_apex": [1.5],
            "t_exit": [t_exit],
            "s_apex": [math.nan],
        }
    )


# by hand (samples t = k/100):
# cut: demand - 1.5 bar = 30000 - 1600|j| Pa for |j| <= 18 samples from the apex (37 samples)
CUT_PA_S = (37 * 30000.0 - 1600.0 * 2 * (18 * 19 / 2)) * DT  # 5628 Pa·s
# at the ceiling (pc >= 1.5 bar - 500 Pa): demand >= 149500, |t - 1.5| <= 0.190625: 39 samples
AT_CEILING_S = 39 * DT


def test_headroom_of_a_known_ceiling_hit():
    run = _ceiling_run()
    table = run.schemes["model_feedforward"]
    cut = table.column("pc_cut_trunk_left").to_numpy()
    assert cut.max() == pytest.approx(30000.0) and cut.min() == 0.0
    row = next(
        r
        for r in turn_metrics(run, _one_turn(0.5, 2.5)).to_pylist()
        if r["scheme"] != "platform_only"
    )
    assert row["at_ceiling_left_s"] == pytest.approx(AT_CEILING_S, abs=1e-12)
    assert row["headroom_left_pa"] == 0.0
    assert row["floor_margin_left_pa"] == pytest.approx(20000.0)  # tri = 0 at t = 0.5
    assert row["cut_peak_left_pa"] == pytest.approx(30000.0)
    assert row["cut_left_pa_s"] == pytest.approx(CUT_PA_S, rel=1e-12)
    assert row["at_ceiling_right_s"] == 0.0
    assert row["headroom_right_pa"] == pytest.approx(130000.0)
    assert row["cut_right_pa_s"] == 0.0 and row["cut_peak_right_pa"] == 0.0
    # the existing clipped_s counts the 37 samples above the ceiling
    assert row["clipped_s"] == pytest.approx(37 * DT)
    # a window that misses the hit: headroom 1.5 bar - demand at its nearest sample (t = 1.0)
    early = next(
        r
        for r in turn_metrics(run, _one_turn(0.2, 1.0)).to_pylist()
        if r["scheme"] != "platform_only"
    )
    assert early["headroom_left_pa"] == pytest.approx(CEILING - (20000.0 + 160000.0 * 0.5))
    assert early["cut_left_pa_s"] == 0.0 and early["at_ceiling_left_s"] == 0.0
    # session figures (run.json): the same hit, and the floor margin of 0.2 bar
    s = headroom_summary(table, DT, CEILING, MetricsConfig())
    assert s["headroom_min_pa"] == 0.0 and s["floor_margin_min_pa"] == pytest.approx(20000.0)
    assert s["at_ceiling_s"] == pytest.approx(AT_CEILING_S)
    assert s["cut_pa_s"] == pytest.approx(CUT_PA_S) and s["cut_peak_pa"] == pytest.approx(30000.0)
    assert s["headroom"]["right"]["ceiling_margin_pa"] == pytest.approx(130000.0)


def test_floor_cut_counts_as_cut():
    pc = np.array([0.0, 0.0, 5000.0])
    h = bladder_headroom(pc, np.array([-2000.0, -500.0, 0.0]), 0.5, CEILING)
    assert h.floor_margin_pa == 0.0 and h.cut_peak_pa == 2000.0 and h.cut_pa_s == 1250.0
    assert h.ceiling_margin_pa == CEILING - 5000.0 and h.at_ceiling_s == 0.0
    assert math.isnan(bladder_headroom(pc, None, 0.5, CEILING).cut_pa_s)


def test_the_vi_stage_carries_the_demand_its_saturation_cut():
    # a = 30 m/s^2 laterally asks the VI trunk pair for far more than 1.5 bar on one side and
    # less than 0 on the other: the shared VI stage keeps that demand, and the tables of
    # actual and actual_enhanced measure their cut from it, not from the saturated commands
    t = np.arange(4000) / RATE
    z = np.zeros_like(t)
    cols = {
        "t": t,
        **{
            f"{w}_{c}": z
            for w in ("chassis", "cueing")
            for c in ("ax", "ay", "az", "roll", "pitch")
        },
    }
    cols["chassis_ay"] = 30.0 * np.sin(np.pi * t / 4)
    run = run_results(make_session(cols), RunConfig(), ["actual", "actual_enhanced"], threads=1)
    vi = vi_baseline(t, z, cols["chassis_ay"], z, ActualConfig())
    actual = run.schemes["actual"]
    for side in ("left", "right"):
        expected = vi[f"trunk_demand_{side}"] - actual.column(f"pc_trunk_{side}").to_numpy()
        cut = actual.column(f"pc_cut_trunk_{side}").to_numpy()
        np.testing.assert_allclose(cut, expected.astype(np.float32), rtol=0, atol=0.02)
    assert actual.column("pc_cut_trunk_right").to_numpy().max() > 2e5  # above the ceiling
    assert actual.column("pc_cut_trunk_left").to_numpy().min() < -4e5  # below the floor
    # actual_enhanced: 4.6 on the demand, whose floor is the offset, so only the ceiling cuts
    enhanced = run.schemes["actual_enhanced"].column("pc_cut_trunk_right").to_numpy()
    assert enhanced.max() > 2e5
    assert run.run_info["summary"]["actual"]["cut_pa_s"] > 0
