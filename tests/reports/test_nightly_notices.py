"""Nightly workers tell the user what the importer warned about, as notices.

Sessions run in worker processes (spawned): a Python warning raised there reached the
terminal as a raw ``UserWarning`` with a worker's source path, or not at all. The session's
import warnings (platform simulated, file recovered, gaps bridged) travel back with the
result and are given to the caller's progress as one notice per warning.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
from reports_fixtures import make_run

from reports.nightly import run_nightly


class Recorder:
    def __init__(self) -> None:
        self.notices: list[str] = []

    @contextlib.contextmanager
    def stage(self, name: str, total: float | None = None) -> Iterator[object]:
        class _H:
            def advance(self, amount: float = 1.0) -> None:
                pass

        yield _H()

    def notice(self, message: str) -> None:
        self.notices.append(message)


def test_vehicle_only_session_gives_a_notice_not_a_python_warning(tmp_path: Path) -> None:
    run = make_run(rate=200.0)
    keep = [c for c in run.session.table.column_names if not c.startswith("cueing_")]
    sessions = tmp_path / "sessions"
    sessions.mkdir()
    pq.write_table(run.session.table.select(keep), sessions / "veh.parquet")
    rec = Recorder()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcome = run_nightly(sessions, tmp_path / "out", jobs=1, progress=rec)
    assert [s.status for s in outcome.sessions] == ["ran"]
    assert [n for n in rec.notices if "platform is simulated" in n] == [
        next(n for n in rec.notices if n.startswith("veh.parquet: "))
    ]
    assert not [w for w in caught if "platform is simulated" in str(w.message)]


def test_an_output_folder_inside_the_sessions_folder_is_not_read_as_sessions(
    tmp_path: Path,
) -> None:
    # `asreplay nightly /data/sessions -o /data/sessions/nightly`: the second night read the
    # first night's run folders (session.parquet, models.parquet, ...) as new sessions
    sessions = tmp_path / "sessions"
    sessions.mkdir()
    pq.write_table(make_run(rate=200.0).session.table, sessions / "lap.parquet")
    out = sessions / "nightly"
    first = run_nightly(sessions, out, jobs=1, night="2026-01-01")
    assert [s.status for s in first.sessions] == ["ran"]
    assert list((out / "runs").iterdir())  # the run folder is there, under the sessions
    second = run_nightly(sessions, out, jobs=1, night="2026-01-02")
    assert [(s.path.name, s.status) for s in second.sessions] == [("lap.parquet", "known")]
    assert second.exit_code == 0
