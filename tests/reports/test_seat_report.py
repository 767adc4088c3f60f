"""The conflict, headroom and chain-response sections of the session report, in chromium."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from browser import CANVAS_CHECK, Browser, find_chromium
from reports_fixtures import OPENING, highpass, make_run

from replay.results import RunResults
from reports.html import run_metrics, write_session_report
from reports.metrics import MetricsConfig
from reports.seat_checks_html import seat_checks_sections
from reports.seat_checks_view import _responses
from reports.turns import session_turns

CHROMIUM = find_chromium()
WRONG = 1  # the second corner of the opening


def _wrong_platform_run() -> RunResults:
    """make_run's opening, lapped twice; in the second corner the platform's cue is reversed
    and six times larger (30 % of the car's pressure, the other way); the seats keep theirs."""
    run = make_run(laps=2)
    models = run.models
    t = models.column("t").to_numpy()
    tl = np.mod(t, 30.0)
    centre, width, _ = OPENING[WRONG]
    inside = np.abs(tl - centre) < width / 2
    cue = models.column("cueing_p_lat").to_numpy().copy()
    cue[inside] *= -6.0
    cue_perc = highpass(t, cue)
    models = models.set_column(
        models.schema.get_field_index("cueing_p_lat"), "cueing_p_lat", pa.array(cue)
    )
    models = models.set_column(
        models.schema.get_field_index("cueing_p_lat_perceived"),
        "cueing_p_lat_perceived",
        pa.array(cue_perc),
    )
    schemes = {}
    for sid, table in run.schemes.items():
        y_total = cue + table.column("p0").to_numpy()
        for name, values in (("y_total", y_total), ("y_perceived", highpass(t, y_total))):
            table = table.set_column(table.schema.get_field_index(name), name, pa.array(values))
        schemes[sid] = table
    return RunResults(session=run.session, models=models, schemes=schemes, run_info=run.run_info)


def run_responses(run: RunResults) -> dict:
    return _responses(run, MetricsConfig())


def test_sections_name_the_conflicting_turn_only():
    run = _wrong_platform_run()
    metrics, cfg = run_metrics(run)
    html, data = seat_checks_sections(run, metrics, cfg)
    rows = metrics.to_pylist()
    wrong = {r["occurrence"] for r in rows if r["turn_id"] == "T02"}
    assert len(wrong) == 2  # the corner, on both laps
    for r in rows:
        if r["scheme"] == "platform_only":
            assert r["conflict_s"] == 0.0
        elif r["occurrence"] in wrong:
            assert r["conflict_s"] > 0.5, r
        else:
            assert r["conflict_s"] == 0.0, r
    # one ring per lap in the corner, for every scheme
    for sid in run.schemes:
        assert len(data["map"]["schemes"][sid]["conflicts"]) == 2, sid
    assert html.count('class="worse"') == 2 * len(run.schemes)
    # the Bode data: every identified bin has a gain, the rest is null (a gap)
    gain = next(p for p in data["plots"] if p["id"] == "bode-reference_to_perceived-gain")
    assert [s["label"] for s in gain["series"]] == ["platform_only", *run.schemes]
    ay_gain = next(p for p in data["plots"] if p["id"] == "bode-ay_to_perceived-gain")
    assert [s["label"] for s in ay_gain["series"]] == ["reference", "platform_only", *run.schemes]


def test_known_gain_and_delay_of_the_fixture_schemes():
    """make_run's seats deliver y = cueing + g·(chassis - cueing) delayed by d, cueing = 0.05
    chassis: the reference → delivered chain is 0.05 + 0.95·g·e^{-sd} (for 'actual' g = 0.5,
    d = 150 ms: the two paths beat, checked only for model_feedforward and model_mpc)."""
    run = make_run(laps=4)
    metrics, cfg = run_metrics(run)
    resp = run_responses(run)
    for sid, (g, d) in (("model_feedforward", (0.95, 0.02)), ("model_mpc", (0.9, 0.0))):
        chain = resp[sid]["reference_to_perceived"]
        f = np.array(chain["freq_hz"])
        got = np.array([np.nan if v is None else v for v in chain["gain"]])
        ok = np.isfinite(got)
        assert ok.sum() >= 5, sid
        expected = np.abs(0.05 + 0.95 * g * np.exp(-2j * np.pi * f * d))
        np.testing.assert_allclose(got[ok], expected[ok], rtol=0.02)
        # the cross-correlation peaks at the delay of the dominant (delayed) path
        assert chain["latency_xcorr_s"] == pytest.approx(d, abs=0.003)


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    if CHROMIUM is None:
        pytest.skip("no chromium on this machine (Debian: apt-get install chromium)")
    with Browser(CHROMIUM) as b:
        yield b


@pytest.mark.browser
def test_seat_sections_in_chromium(browser: Browser, tmp_path: Path) -> None:
    run = _wrong_platform_run()
    path = write_session_report(run, tmp_path / "seat.html")
    browser.open(path)
    browser.wait_for("window.asreplayReady === true")
    assert browser.errors == []
    canvases = {c["id"]: c for c in browser.eval(CANVAS_CHECK)}
    for cid in ("headroom-map", "bode-ay_to_perceived-gain", "bode-reference_to_perceived-phase"):
        c = canvases[cid]
        assert c["width"] > 300 and c["painted"] > 500 and c["colours"] > 20, c
    # the per-turn table: the two occurrences of the wrong corner highlighted, for every scheme
    n_turns = session_turns(run.session).num_rows
    assert browser.eval("document.querySelectorAll('#seat-turn-table tbody tr').length") == n_turns
    assert browser.eval("document.querySelectorAll('#seat-turn-table td.worse').length") == 2 * len(
        run.schemes
    )
    # the map: the selected scheme's conflict rings (two laps), redrawn on another choice
    assert browser.eval("document.getElementById('headroom-map').dataset.conflicts") == "2"
    browser.eval(
        "(() => { const s = document.getElementById('headroom-scheme'); s.value = 'model_mpc';"
        " s.dispatchEvent(new Event('change')); })()"
    )
    assert browser.eval("document.getElementById('headroom-map').dataset.scheme") == "model_mpc"
    # the Bode plots have a logarithmic frequency axis (uPlot distr 3)
    distr = browser.eval(
        "asreplayPlots.filter(u => u.root.parentNode.id.startsWith('bode-')).map(u => u.scales.x.distr)"
    )
    assert distr == [3, 3, 3, 3]
    shot = browser.screenshot(tmp_path / "seat.png")
    assert shot.stat().st_size > 50_000
    if dest := __import__("os").environ.get("ASREPLAY_SCREENSHOT_DIR"):
        Path(dest).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(dest) / shot.name)
    assert browser.errors == []


def test_metrics_config_default_thresholds_are_documented():
    cfg = MetricsConfig()
    readme = (Path(__file__).parents[2] / "reports" / "README.md").read_text()
    for key in (
        "conflict_threshold_pa",
        "conflict_rate_pa_s",
        "conflict_rate_window_s",
        "conflict_min_duration_s",
        "response_coherence_min",
        "response_excitation_db",
        "response_segment_s",
        "response_max_hz",
    ):
        assert f"`{key}`" in readme, key
        assert getattr(cfg, key) > 0


def test_conflict_markers_in_the_rerun_recording(tmp_path: Path) -> None:
    """The wrong corner's conflicts, read back from the .rrd with rerun.chunk.RrdReader."""
    from rerun.chunk import RrdReader

    from replay.rerun_log import write_recording

    run = _wrong_platform_run()
    run.turns = run_metrics(run)[0]
    rows = [r for r in run.turns.to_pylist() if r["scheme"] == "model_feedforward"]
    wrong = [r for r in rows if r["turn_id"] == "T02"]
    info = write_recording(run, tmp_path / "seat.rrd")
    texts: dict[str, list[str]] = {}
    times: dict[str, list[int]] = {}
    for chunk in RrdReader(info.path).stream():
        if not chunk.entity_path.startswith("/events/conflict/") or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        sid = chunk.entity_path.rsplit("/", 1)[1]
        for row in rb.column("TextLog:text").to_pylist():
            texts.setdefault(sid, []).extend(row if isinstance(row, list) else [row])
        times.setdefault(sid, []).extend(rb.column("time").cast(pa.int64()).to_pylist())
    assert set(texts) == set(run.schemes)
    order = np.argsort(times["model_feedforward"], kind="stable")
    ff = [texts["model_feedforward"][i] for i in order]
    # two conflicts (the corner on both laps): a start and an end each
    assert len(ff) == 4 and "opposite" in ff[0]
    assert ff[1].startswith("model_feedforward: conflict ends")
    starts = np.array(sorted(times["model_feedforward"]))[::2] / 1e9
    for start, turn in zip(starts, wrong, strict=True):
        assert turn["t_entry"] - 0.01 <= start <= turn["t_exit"]
    # the duration in the end marker matches the per-turn conflict_s (one interval per turn)
    durations = [float(x.split("after ")[1].split(" s")[0]) for x in ff[1::2]]
    np.testing.assert_allclose(durations, [r["conflict_s"] for r in wrong], atol=0.02)


def test_a_nan_in_one_scheme_skips_its_chains_only():
    from reports.seat_checks import session_responses

    run = make_run()
    table = run.schemes["actual"]
    y = table.column("y_perceived").to_numpy().copy()
    y[1234] = np.nan
    run.schemes["actual"] = table.set_column(
        table.schema.get_field_index("y_perceived"), "y_perceived", pa.array(y)
    )
    resp = session_responses(
        run.models, run.session.column("chassis_ay"), run.schemes, MetricsConfig()
    )
    assert resp["actual"]["ay_to_perceived"] == {
        "skipped": "actual is not finite at sample 1234 (t = 6.17 s)"
    }
    assert resp["model_mpc"]["ay_to_perceived"]["identified_bins"] > 0
    html, _ = seat_checks_sections(run, run_metrics(run)[0], MetricsConfig())
    assert "not estimated: actual is not finite at sample 1234" in html
