"""Nightly against hostile set-ups (issue #15, defects 3 and 4 and the damaged history).

``nightly S -o S`` (or ``-o`` the parent of ``S``) excluded every session as "inside the output
folder" and reported "0 session(s) run", exit 0; a truncated DuckDB history was a traceback.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest
from reports_fixtures import make_run

from replay.errors import OutputError
from reports.nightly import run_nightly


@pytest.fixture(scope="module")
def lap_table():
    return make_run(rate=200.0).session.table


@pytest.mark.parametrize("where", ["same", "parent"])
def test_an_output_folder_holding_the_sessions_still_runs_them(
    tmp_path: Path, lap_table, where: str
) -> None:
    sessions = tmp_path / "data" / "sessions"
    sessions.mkdir(parents=True)
    pq.write_table(lap_table, sessions / "lap.parquet")
    out = sessions if where == "same" else sessions.parent
    first = run_nightly(sessions, out, jobs=1, night="2026-01-01")
    assert [(s.path.name, s.status) for s in first.sessions] == [("lap.parquet", "ran")]
    assert first.exit_code == 0
    # the second night does not read the first night's run folder as sessions
    second = run_nightly(sessions, out, jobs=1, night="2026-01-02")
    assert [(s.path.name, s.status) for s in second.sessions] == [("lap.parquet", "known")]


def test_a_truncated_history_is_an_output_error(tmp_path: Path, lap_table) -> None:
    sessions = tmp_path / "sessions"
    sessions.mkdir()
    pq.write_table(lap_table, sessions / "lap.parquet")
    out = tmp_path / "out"
    run_nightly(sessions, out, jobs=1, night="2026-01-01")
    history = out / "history.duckdb"
    data = history.read_bytes()
    history.write_bytes(data[: len(data) // 3])
    with pytest.raises(OutputError, match=r"history .*history\.duckdb.*move it aside"):
        run_nightly(sessions, out, jobs=1, night="2026-01-02")
    history.write_bytes(b"not a database at all" * 100)
    with pytest.raises(OutputError, match="move it aside"):
        run_nightly(sessions, out, jobs=1, night="2026-01-02")


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_session_crashing_its_reader_fails_alone_with_the_signal_named(
    tmp_path: Path, lap_table, monkeypatch, jobs: int
) -> None:
    """An MDF4 that segfaulted asammdf: -j 1 died with no index, -j 2 marked every good
    session failed. The crash is made by the reader's test hook (see importers.mdf_file)."""
    from tests.importers import writers as W

    sessions = tmp_path / "sessions"
    sessions.mkdir()
    pq.write_table(lap_table, sessions / "a.parquet")
    pq.write_table(lap_table.slice(0, lap_table.num_rows - 50), sessions / "b.parquet")
    W.write_mdf(sessions / "crash.mf4", W.canonical_columns(2.0))
    monkeypatch.setenv("ASREPLAY_TEST_NATIVE_CRASH", "crash.mf4")
    out = tmp_path / "out"
    outcome = run_nightly(sessions, out, jobs=jobs, night="2026-01-01")
    status = {s.path.name: s for s in outcome.sessions}
    assert status["a.parquet"].status == "ran" and status["b.parquet"].status == "ran"
    crashed = status["crash.mf4"]
    assert crashed.status == "failed" and "SIGSEGV" in crashed.error
    assert outcome.exit_code == 1
    assert (out / "index.html").is_file()
    assert "SIGSEGV" in (out / "nightly.json").read_text()
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(
        s.name for s in outcome.sessions if s.status == "ran"
    )
    # the history has the good sessions and the failure
    import duckdb

    con = duckdb.connect(str(out / "history.duckdb"), read_only=True)
    try:
        assert con.execute("SELECT count(*) FROM sessions").fetchone()[0] == 2
        (error,) = con.execute("SELECT error FROM failures").fetchone()
    finally:
        con.close()
    assert "SIGSEGV" in error
