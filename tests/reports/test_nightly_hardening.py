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
