"""Nightly: two nights, the second under a worse configuration; idempotent; failures isolated."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pytest
from browser import CANVAS_CHECK, Browser, find_chromium
from reports_fixtures import OPENING, make_run

from importers import load_session, write_session_parquet
from replay.config import config_from_mapping
from replay.results import load_run
from reports.metrics import COLUMNS, MetricsConfig, turn_metrics
from reports.nightly import find_regressions, open_history, run_nightly
from reports.turns import session_turns

N_SCHEMES = 7 + 1  # every registered scheme and the passive seat


@pytest.fixture(scope="module")
def nights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("nightly")
    for night, seeds in (("n1", (0, 1)), ("n2", (2, 3))):
        (root / night).mkdir()
        for seed in seeds:
            run = make_run(rate=500.0, noise=0.3, seed=seed)
            write_session_parquet(run.session, root / night / f"lap{seed}.parquet")
    # a driver who takes the Kink flat out without enough a_y to count: T01 is missing, the
    # other corners must keep their ids T02..T04 (not shift to T01..T03)
    no_kink = make_run(rate=500.0, noise=0.3, seed=4, bumps=((3.0, 3.0, 1.5), *OPENING[1:]))
    write_session_parquet(no_kink.session, root / "n2" / "nokink.parquet")
    (root / "n2" / "corrupt.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)  # truncated
    (root / "n2" / "notes.txt").write_text("not a session")  # ignored
    out = root / "out"
    first = run_nightly(root / "n1", out, night="2026-01-01", jobs=2)
    # a deliberately worse configuration: the valve lag 5x slower
    worse = config_from_mapping({"filters": {"tau_lp": 0.5}})
    second = run_nightly(root / "n2", out, night="2026-01-02", jobs=1, config=worse)
    return {"root": root, "out": out, "first": first, "second": second, "worse": worse}


def _count(path: Path, table: str, night: str | None = None) -> int:
    con = duckdb.connect(str(path), read_only=True)
    try:
        where = f" WHERE night = '{night}'" if night else ""
        row = con.execute(f"SELECT count(*) FROM {table}{where}").fetchone()
        return int(row[0]) if row else 0
    finally:
        con.close()


def test_first_night_clean_and_stored(nights: dict[str, Any]) -> None:
    first = nights["first"]
    assert first.exit_code == 0 and first.regressions == [] and first.failures == []
    assert [s.status for s in first.sessions] == ["ran", "ran"]
    n_turns = [session_turns(load_session(s.path)).num_rows for s in first.sessions]
    assert n_turns == [4, 4]
    assert [s.n_turns for s in first.sessions] == n_turns
    assert _count(first.history, "metrics", "2026-01-01") == sum(n_turns) * N_SCHEMES
    assert _count(first.history, "sessions", "2026-01-01") == 2
    for s in first.sessions:
        assert s.report is not None and s.report.is_file()


def test_worse_configuration_flagged(nights: dict[str, Any]) -> None:
    second = nights["second"]
    assert second.exit_code == 1
    by_status = {s.path.name: s for s in second.sessions}
    assert set(by_status) == {"lap2.parquet", "lap3.parquet", "nokink.parquet", "corrupt.mcap"}
    assert by_status["corrupt.mcap"].status == "failed"
    assert "corrupt.mcap" in by_status["corrupt.mcap"].error
    assert by_status["lap2.parquet"].status == by_status["lap3.parquet"].status == "ran"
    # notes.txt is not a session: ignored
    flagged = {(r.scheme, r.turn_id, r.metric): r for r in second.regressions}
    for turn in ("T01", "T02", "T03", "T04"):
        assert ("model_feedforward", turn, "rms_err_perceived") in flagged
    # the passive seat does not depend on the valve: never flagged
    assert not any(r.scheme == "platform_only" for r in second.regressions)
    # the flagged value is the night's mean over both sessions: recompute it from the written
    # run folders through turn_metrics (a separate path from the history database)
    r = flagged[("model_feedforward", "T02", "rms_err_perceived")]
    values = []
    for s in by_status.values():
        if s.status != "ran" or s.path.name == "nokink.parquet":
            continue
        run = load_run(nights["out"] / "runs" / s.name)
        m = turn_metrics(run, session_turns(run.session), nights["worse"].metrics).to_pylist()
        values += [
            row["rms_err_perceived"]
            for row in m
            if row["scheme"] == "model_feedforward" and row["turn_id"] == "T02"
        ]
    # (the no-kink session's T02 is the same corner: the mean is over all three sessions)
    nokink = load_run(nights["out"] / "runs" / by_status["nokink.parquet"].name)
    m = turn_metrics(nokink, session_turns(nokink.session), nights["worse"].metrics).to_pylist()
    values += [
        row["rms_err_perceived"]
        for row in m
        if row["scheme"] == "model_feedforward" and row["turn_id"] == "T01"  # its own numbering
    ]
    assert len(values) == 3
    assert r.value == pytest.approx(np.mean(values), rel=1e-9)
    assert r.nights == 1 and r.value > 1.1 * r.reference
    summary = json.loads((nights["out"] / "nightly.json").read_text())
    assert summary["exit_code"] == 1 and len(summary["regressions"]) == len(second.regressions)
    # with a huge margin the same night is clean: the thresholds decide
    con = open_history(second.history)
    try:
        # (against a zero reference only the absolute floor decides: raise it too)
        lenient = MetricsConfig(regression_margin=100.0, regression_min_abs_s=1.0)
        assert find_regressions(con, "2026-01-02", lenient) == []
    finally:
        con.close()


def test_missed_corner_keeps_the_other_ids(nights: dict[str, Any]) -> None:
    second = nights["second"]
    name = next(s.name for s in second.sessions if s.path.name == "nokink.parquet")
    con = duckdb.connect(str(second.history), read_only=True)
    try:
        ids = con.execute(
            "SELECT DISTINCT turn_id, min(s_apex) FROM metrics WHERE name = ? GROUP BY turn_id ORDER BY 1",
            [name],
        ).fetchall()
        corners = con.execute("SELECT turn_id, direction FROM corners ORDER BY turn_id").fetchall()
    finally:
        con.close()
    # alone, the session numbers its corners T01..T03; matched to the history: T02..T04
    assert [i for i, _ in ids] == ["T02", "T03", "T04"]
    assert [round(s) for _, s in ids] == [360, 540, 800]
    assert corners == [("T01", "left"), ("T02", "right"), ("T03", "right"), ("T04", "left")]
    # and its own page uses the matched ids too
    page = (nights["out"] / "sessions" / f"{name}.html").read_text()
    assert ">T04<" in page


def test_rerun_same_night_adds_nothing(nights: dict[str, Any]) -> None:
    out, second = nights["out"], nights["second"]
    before = {t: _count(second.history, t) for t in ("metrics", "sessions", "failures")}
    again = run_nightly(
        nights["root"] / "n2", out, night="2026-01-02", jobs=1, config=nights["worse"]
    )
    after = {t: _count(second.history, t) for t in ("metrics", "sessions", "failures")}
    assert after == before
    assert sorted(s.status for s in again.sessions) == ["failed", "known", "known", "known"]
    assert all(s.best for s in again.sessions if s.status == "known")  # kept in the history
    assert {(r.scheme, r.turn_id, r.metric) for r in again.regressions} == {
        (r.scheme, r.turn_id, r.metric) for r in second.regressions
    }
    assert again.exit_code == 1


def test_trailing_median_and_margin_by_hand(tmp_path: Path) -> None:
    con = open_history(tmp_path / "h.duckdb")
    metric_cols = [c for c in COLUMNS if c not in ("scheme",)]
    try:
        nightly = {
            "2026-01-01": 100.0,
            "2026-01-02": 200.0,
            "2026-01-03": 300.0,
            "2026-01-04": 230.0,
        }
        for i, (night, value) in enumerate(nightly.items()):
            # two sessions per night whose mean is the night's value
            for k, v in enumerate((value - 10.0, value + 10.0)):
                row: dict[str, float | None] = {c: None for c in metric_cols}
                row.update(rms_err_perceived=v, n_samples=10)
                cols = [
                    "session_sha",
                    "config_hash",
                    "scheme",
                    "occurrence",
                    "night",
                    "name",
                    "turn_id",
                    *row,
                ]
                vals = [f"s{i}{k}", "c", "x", 0, night, "n", "T01", *row.values()]
                con.execute(
                    f"INSERT INTO metrics ({', '.join(cols)}) VALUES ({', '.join('?' * len(vals))})",
                    vals,
                )
        base = MetricsConfig(regression_metrics=("rms_err_perceived",), regression_min_abs_pa=0.0)
        # median(100, 200, 300) = 200; 230 > 200 * 1.1 = 220: a regression of +15 %
        (r,) = find_regressions(con, "2026-01-04", base)
        assert (r.reference, r.value, r.nights) == (200.0, 230.0, 3)
        assert r.change == pytest.approx(0.15)
        # a 20 % margin, or a 50 Pa floor, or only the last two nights (median 250): none
        assert (
            find_regressions(
                con,
                "2026-01-04",
                MetricsConfig(
                    regression_metrics=("rms_err_perceived",),
                    regression_min_abs_pa=0.0,
                    regression_margin=0.2,
                ),
            )
            == []
        )
        assert (
            find_regressions(
                con,
                "2026-01-04",
                MetricsConfig(
                    regression_metrics=("rms_err_perceived",), regression_min_abs_pa=50.0
                ),
            )
            == []
        )
        assert (
            find_regressions(
                con,
                "2026-01-04",
                MetricsConfig(
                    regression_metrics=("rms_err_perceived",),
                    regression_min_abs_pa=0.0,
                    regression_window=2,
                ),
            )
            == []
        )
        # the first night has no previous night: nothing to compare with
        assert find_regressions(con, "2026-01-01", base) == []
    finally:
        con.close()


def test_missing_folder_is_an_input_error(tmp_path: Path) -> None:
    from replay.errors import InputError

    with pytest.raises(InputError, match="not a folder of sessions"):
        run_nightly(tmp_path / "nope", tmp_path / "out")


@pytest.mark.browser
def test_index_page_in_chromium(nights: dict[str, Any], tmp_path: Path) -> None:
    chromium = find_chromium()
    if chromium is None:
        pytest.skip(
            "no chromium on this machine (Debian: apt-get install chromium, or `make browser`)"
        )
    with Browser(chromium) as b:
        b.open(nights["second"].index)
        b.wait_for("window.asreplayReady === true")
        assert b.errors == []
        canvases = b.eval(CANVAS_CHECK)
        assert len(canvases) == 4  # one trend per checked metric
        for c in canvases:
            assert c["width"] > 300 and c["painted"] > 300, c
        assert b.eval("document.querySelectorAll('#sessions tbody tr').length") == 4
        assert b.eval("document.querySelectorAll('#sessions tbody tr.failed').length") == 1
        n_reg = b.eval("document.querySelectorAll('#regressions tbody tr').length")
        assert n_reg == len(nights["second"].regressions)
        b.screenshot(tmp_path / "index.png")


def test_render_names_failures_and_regressions(nights: dict[str, Any]) -> None:
    text = nights["second"].render(max_regressions=3)
    assert "3 session(s) run" in text and "1 failed" in text
    assert "FAILED" in text and "corrupt.mcap" in text
    assert text.count("REGRESSION") == 3
    assert f"{len(nights['second'].regressions)} regression(s)" in text
