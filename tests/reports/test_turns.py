"""Turn detection on constructed inputs whose turns are known in closed form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from reports_fixtures import OPENING, bump_crossings, profile

from replay.errors import ConfigError, ModelInputError
from replay.params import from_mapping
from reports.turns import TURN_COLUMNS, TurnConfig, detect_turns, lowpass_ay

RATE = 1000.0
# A filter far above the bumps' bandwidth (their spectrum is < 2 Hz) so crossings are the
# closed-form ones; the remaining error is the filter's ripple, well below a sample.
SHARP = TurnConfig(lowpass_hz=40.0)


def _t(duration: float) -> np.ndarray:
    return np.arange(0.0, duration, 1.0 / RATE)


def test_opening_four_turns_two_each_side_at_closed_form_times() -> None:
    t = _t(24.0)
    table = detect_turns(t, profile(t, OPENING), config=SHARP).to_pylist()
    assert [r["direction"] for r in table] == ["left", "right", "right", "left"]
    assert [r["turn_id"] for r in table] == ["T01", "T02", "T03", "T04"]
    for row, (centre, width, peak) in zip(table, OPENING, strict=True):
        entry, exit_ = bump_crossings(centre, width, peak, SHARP.exit_ay)
        # 2 ms: one sample of quantisation plus the 40 Hz filter's ripple on a 3 s bump
        assert row["t_entry"] == pytest.approx(entry, abs=2e-3)
        assert row["t_exit"] == pytest.approx(exit_, abs=2e-3)
        assert row["t_apex"] == pytest.approx(centre, abs=2e-3)
        assert row["peak_ay"] == pytest.approx(peak, rel=1e-3)
        assert row["duration_s"] == pytest.approx(exit_ - entry, abs=3e-3)
        assert not row["partial"] and not row["chicane"]
        assert np.isnan(row["s_apex"]) and row["lap"] is None


def test_opening_survives_noise_with_default_filter() -> None:
    t = _t(24.0)
    rng = np.random.default_rng(1)
    # 1.5 m/s^2 white noise at 1 kHz: single samples far above exit_ay and enter_ay
    ay = profile(t, OPENING) + 1.5 * rng.standard_normal(t.size)
    table = detect_turns(t, ay).to_pylist()
    assert [r["direction"] for r in table] == ["left", "right", "right", "left"]
    clean = detect_turns(t, profile(t, OPENING)).to_pylist()
    for noisy, ref in zip(table, clean, strict=True):
        # the 1 Hz low-pass leaves ~0.05 m/s^2 of noise: crossings move by < 0.1 s on these slopes
        assert noisy["t_entry"] == pytest.approx(ref["t_entry"], abs=0.1)
        assert noisy["t_exit"] == pytest.approx(ref["t_exit"], abs=0.1)
        assert noisy["t_apex"] == pytest.approx(ref["t_apex"], abs=0.15)


def test_raw_noise_without_filter_would_chatter() -> None:
    # the same noise with the filter off makes many spurious turns: the filter matters
    t = _t(24.0)
    rng = np.random.default_rng(1)
    ay = profile(t, OPENING) + 1.5 * rng.standard_normal(t.size)
    raw = detect_turns(
        t, ay, config=TurnConfig(lowpass_hz=50.0, min_duration_s=0.0, merge_gap_s=0.0)
    )
    assert raw.num_rows > 4  # 10 with this seed: the 4 turns split by noise dips


def test_lowpass_is_zero_phase_butterworth() -> None:
    from scipy import signal

    t = _t(10.0)
    x = np.sin(2 * np.pi * 0.3 * t)
    y = lowpass_ay(t, x, TurnConfig(lowpass_hz=1.0, lowpass_order=2))
    # forward-backward: the gain is |H|^2 of the 2nd-order Butterworth and no phase shift
    _, h = signal.freqz(*signal.butter(2, 1.0, fs=RATE), worN=[0.3], fs=RATE)
    mid = slice(2000, 8000)  # away from the edges' transients
    assert np.max(np.abs(y[mid] - abs(h[0]) ** 2 * x[mid])) < 1e-3


def test_hysteresis_no_chatter_between_thresholds() -> None:
    t = _t(12.0)
    # rises to 5, then oscillates between 1.2 and 1.9 (between exit 1 and enter 2) for 6 s
    ay = np.where(t < 2, 5 * np.sin(np.pi * t / 4) ** 2, 1.55 + 0.35 * np.sin(2 * np.pi * 2 * t))
    ay = np.where(t > 9, np.maximum(1.55 * (10 - t), 0), ay)
    table = detect_turns(t, ay, config=SHARP).to_pylist()
    assert len(table) == 1
    assert table[0]["t_exit"] == pytest.approx(10 - 1 / 1.55, abs=5e-3)
    # a signal that never reaches enter_ay is no turn at all
    assert detect_turns(t, np.full_like(t, 1.9), config=SHARP).num_rows == 0


def test_double_apex_dip_merges_but_a_real_straight_does_not() -> None:
    t = _t(20.0)
    short = profile(t, ((5.0, 3.0, 5.0), (7.6, 3.0, 5.0)))  # dip to ~0.2 at 6.3 s, briefly
    lo, hi = bump_crossings(5.0, 3.0, 5.0, 1.0)[1], bump_crossings(7.6, 3.0, 5.0, 1.0)[0]
    assert 0 < hi - lo < SHARP.merge_gap_s  # the construction really has a short dip
    merged = detect_turns(t, short, config=SHARP).to_pylist()
    assert len(merged) == 1
    assert merged[0]["t_entry"] == pytest.approx(bump_crossings(5.0, 3.0, 5.0, 1.0)[0], abs=2e-3)
    assert merged[0]["t_exit"] == pytest.approx(bump_crossings(7.6, 3.0, 5.0, 1.0)[1], abs=2e-3)
    # Jacques -> Gilles: same side, 0.8 s of straight (a_y = 0) between, 1.7 s from exit to
    # entry: two turns, one complex
    linked = detect_turns(t, profile(t, ((5.0, 3.0, -5.0), (8.8, 3.0, -5.0))), config=SHARP)
    rows = linked.to_pylist()
    assert [r["direction"] for r in rows] == ["right", "right"]
    assert rows[0]["complex"] == rows[1]["complex"] == rows[0]["turn_id"]
    assert not rows[0]["chicane"]


def test_chicane_is_two_linked_turns() -> None:
    t = _t(20.0)
    ay = profile(t, ((5.0, 2.0, 6.0), (7.0, 2.0, -6.0), (15.0, 3.0, 5.0)))
    rows = detect_turns(t, ay, config=SHARP).to_pylist()
    assert [r["direction"] for r in rows] == ["left", "right", "left"]
    assert rows[0]["complex"] == rows[1]["complex"] == "T01"
    assert rows[0]["chicane"] and rows[1]["chicane"]
    assert rows[2]["complex"] == "T03" and not rows[2]["chicane"]
    # halves meet at the zero crossing, 6.0 s; each ends at the exit_ay level
    assert rows[0]["t_exit"] == pytest.approx(bump_crossings(5.0, 2.0, 6.0, 1.0)[1], abs=2e-3)


def test_session_starting_and_ending_mid_turn() -> None:
    t = _t(10.0)
    ay = profile(t, ((0.5, 3.0, -6.0), (9.5, 3.0, 6.0)))  # already at -5.6 at t = 0
    rows = detect_turns(t, ay, config=SHARP).to_pylist()
    assert [r["direction"] for r in rows] == ["right", "left"]
    assert rows[0]["t_entry"] == 0.0 and rows[0]["partial"]
    assert rows[0]["t_apex"] == pytest.approx(0.5, abs=2e-3)
    assert rows[1]["t_exit"] == pytest.approx(t[-1]) and rows[1]["partial"]


def test_short_spike_dropped_by_min_duration() -> None:
    t = _t(10.0)
    ay = profile(t, ((2.0, 0.6, 8.0), (6.0, 3.0, 5.0)))
    rows = detect_turns(t, ay, config=SHARP).to_pylist()
    assert len(rows) == 1 and rows[0]["t_apex"] == pytest.approx(6.0, abs=2e-3)
    kept = detect_turns(t, ay, config=dataclasses.replace(SHARP, min_duration_s=0.2))
    assert kept.num_rows == 2


def test_same_corner_same_id_across_laps() -> None:
    # three laps at different speeds: the same corners at shifted times and slightly shifted
    # apex distances; lap 2 misses the Kink (too slow to reach enter_ay)
    pieces_t, pieces_a, pieces_s, pieces_lap = [], [], [], []
    t0 = 0.0
    speeds = (40.0, 38.0, 42.0)
    for lap, v in enumerate(speeds):
        bumps = [(c * 40.0 / v, w * 40.0 / v, a) for c, w, a in OPENING]
        if lap == 1:
            bumps[0] = (bumps[0][0], bumps[0][1], 1.5)
        tl = np.arange(0.0, 24.0 * 40.0 / v, 1.0 / RATE)
        pieces_t.append(t0 + tl)
        pieces_a.append(profile(tl, bumps))
        # an apex-distance jitter of up to 15 m between laps (different lines)
        pieces_s.append(tl * v + 15.0 * lap * (lap - 1.5))
        pieces_lap.append(np.full(tl.size, lap + 1))
        t0 += tl[-1] + 1.0 / RATE
    t = np.concatenate(pieces_t)
    rows = detect_turns(
        t,
        np.concatenate(pieces_a),
        distance=np.concatenate(pieces_s),
        lap=np.concatenate(pieces_lap),
        config=SHARP,
    ).to_pylist()
    ids = [(r["lap"], r["turn_id"], r["direction"]) for r in rows]
    assert ids == [
        (1, "T01", "left"), (1, "T02", "right"), (1, "T03", "right"), (1, "T04", "left"),
        (2, "T02", "right"), (2, "T03", "right"), (2, "T04", "left"),
        (3, "T01", "left"), (3, "T02", "right"), (3, "T03", "right"), (3, "T04", "left"),
    ]  # fmt: skip
    for r in rows:
        assert r["s_apex"] == pytest.approx(
            {"T01": 120, "T02": 360, "T03": 540, "T04": 800}[r["turn_id"]], abs=20
        )


def test_without_distance_ids_count_within_each_lap() -> None:
    t = _t(48.0)
    lap = (t >= 24.0).astype(np.int64)
    ay = profile(t % 24.0, OPENING)
    rows = detect_turns(t, ay, lap=lap, config=SHARP).to_pylist()
    assert [r["turn_id"] for r in rows] == ["T01", "T02", "T03", "T04"] * 2
    assert [r["lap"] for r in rows] == [0] * 4 + [1] * 4


def test_columns_documented_and_empty_input() -> None:
    t = _t(5.0)
    table = detect_turns(t, np.zeros_like(t))
    assert table.num_rows == 0
    assert set(table.column_names) == set(TURN_COLUMNS)


def test_bad_inputs_named() -> None:
    t = _t(2.0)
    ay = np.zeros_like(t)
    ay[37] = np.nan
    with pytest.raises(ModelInputError, match="ay has a non-finite value at sample 37"):
        detect_turns(t, ay)
    with pytest.raises(ModelInputError, match="ay has 3 samples, t has 2000"):
        detect_turns(t, [1.0, 2.0, 3.0])
    t_bad = t.copy()
    t_bad[5] = t_bad[4]
    with pytest.raises(ModelInputError, match="not strictly increasing at sample 5"):
        detect_turns(t_bad, np.zeros_like(t))
    with pytest.raises(ConfigError, match="exit_ay"):
        TurnConfig(enter_ay=1.0, exit_ay=2.0)
    with pytest.raises(ConfigError, match="did you mean 'enter_ay'"):
        from_mapping(TurnConfig, {"enter_a": 2.0}, "turns")


def test_demo_opening_is_four_turns_two_each_side() -> None:
    # the built-in Calabogie-like demo: Kink (left), Jacques (right), Gilles (right, linked to
    # Jacques), Easy (left): the acceptance criterion, on the synthesizer's own signals
    from importers.synth import session as synth  # imported, not importorskip: never skipped

    s = synth.synthesize("opening", 0)
    rows = detect_turns(s.t, s.chassis_ay, distance=s.chassis_distance, lap=s.lap).to_pylist()
    assert [r["direction"] for r in rows] == ["left", "right", "right", "left"]
    assert [r["turn_id"] for r in rows] == ["T01", "T02", "T03", "T04"]
    # Jacques and Gilles: two turns, one complex; the Kink and Easy stand alone
    assert [r["complex"] for r in rows] == ["T01", "T02", "T02", "T04"]
    assert not any(r["chicane"] or r["partial"] for r in rows)
    assert all(abs(r["peak_ay"]) > 4.0 for r in rows)  # real corners, not vibration


def test_match_corners_keeps_ids_when_a_corner_is_missed() -> None:
    from reports.turns import corner_table, match_corners

    t = _t(24.0)
    full = detect_turns(t, profile(t, OPENING), distance=t * 40.0, config=SHARP)
    # no Kink, and a new left kink at 22.5 s (900 m) this track's reference does not have
    other = ((3.0, 3.0, 1.0), *OPENING[1:], (22.5, 2.0, 3.0))
    missed = detect_turns(t, profile(t, other), distance=t * 40.0 + 7.0, config=SHARP)
    assert missed.column("turn_id").to_pylist() == ["T01", "T02", "T03", "T04"]
    renamed, added = match_corners(missed, corner_table(full), 60.0)
    assert renamed.column("turn_id").to_pylist() == ["T02", "T03", "T04", "T05"]
    assert [(c["turn_id"], c["direction"], round(c["s_ref"])) for c in added] == [
        ("T05", "left", 907)
    ]
    # the first session of a track defines the reference; without distance nothing changes
    same, first = match_corners(full, [], 60.0)
    assert same is full and [c["turn_id"] for c in first] == ["T01", "T02", "T03", "T04"]
    no_s = detect_turns(t, profile(t, other), config=SHARP)
    assert match_corners(no_s, corner_table(full), 60.0) == (no_s, [])
