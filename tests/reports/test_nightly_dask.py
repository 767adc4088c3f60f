"""Nightly on dask (issue #11): a real scheduler and workers equal the LocalCluster and the
session run alone; a reader crash or a session over its time limit fails that session only."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import duckdb
import pyarrow.parquet as pq
import pytest
from reports_fixtures import make_run

from importers import file_sha256
from replay.config import RunConfig
from replay.errors import ClusterError
from reports import nightly as N
from reports.nightly import run_nightly
from tests.replay.dask_cluster import DaskProcesses

CRASH = {"ASREPLAY_TEST_NATIVE_CRASH": "crash.mf4"}


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two good sessions and an MDF4 whose reader dies by SIGSEGV (the reader's test hook)."""
    from tests.importers import writers as W

    root = tmp_path_factory.mktemp("nightly-dask-sessions")
    lap = make_run(rate=200.0).session.table
    pq.write_table(lap, root / "a.parquet")
    pq.write_table(lap.slice(0, lap.num_rows - 50), root / "b.parquet")
    W.write_mdf(root / "crash.mf4", W.canonical_columns(2.0))
    return root


#: measured solve times (and the deadlines they miss) differ run to run; nothing else may
TIMINGS = ("solve_p99_s", "missed_deadlines")


def _metrics(history: Path) -> list[tuple]:
    """Every stored metric row but the night's label and the timings, in a fixed order."""
    con = duckdb.connect(str(history), read_only=True)
    try:
        return con.execute(
            f"SELECT * EXCLUDE (night, {', '.join(TIMINGS)}) FROM metrics "
            "ORDER BY name, scheme, occurrence"
        ).fetchall()
    finally:
        con.close()


def _same(a: object, b: object) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


@pytest.fixture(scope="module")
def local_night(sessions: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    out = tmp_path_factory.mktemp("nightly-local") / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(*next(iter(CRASH.items())))
        outcome = run_nightly(sessions, out, workers=2, night="2026-01-01")
    status = {s.path.name: s for s in outcome.sessions}
    assert status["a.parquet"].status == "ran" and status["b.parquet"].status == "ran"
    assert status["crash.mf4"].status == "failed" and "SIGSEGV" in status["crash.mf4"].error
    yield out


def test_local_cluster_equals_the_session_run_alone(local_night: Path, sessions: Path) -> None:
    """The history's rows of a session are what :func:`reports.nightly._run_one` gives in this
    process, with no dask and no child process."""
    path = sessions / "a.parquet"
    alone = N._run_one(str(path), file_sha256(path), str(local_night.parent / "alone"), RunConfig())
    assert alone["ok"], alone
    metrics = alone["metrics"]
    name = N._session_name(path, file_sha256(path))
    columns = ["scheme", "occurrence", "turn_id"] + [
        c for c in N._METRIC_COLS if c in metrics.column_names and c not in TIMINGS
    ]
    con = duckdb.connect(str(local_night / "history.duckdb"), read_only=True)
    try:
        cols = ", ".join(f'"{c}"' for c in columns)
        stored = con.execute(
            f"SELECT {cols} FROM metrics WHERE name = ? ORDER BY scheme, occurrence", [name]
        ).fetchall()
    finally:
        con.close()
    expected = sorted(
        zip(*(metrics.column(c).to_pylist() for c in columns), strict=True),
        key=lambda r: (r[0], r[1]),
    )
    assert len(stored) == len(expected) == metrics.num_rows > 0
    for got, want in zip(stored, expected, strict=True):
        assert all(_same(g, w) for g, w in zip(got, want, strict=True)), (got, want)


@pytest.mark.timeout(900)
def test_nightly_through_a_real_scheduler_equals_the_local_cluster(
    local_night: Path, sessions: Path, tmp_path: Path
) -> None:
    """Workers under a nanny in other processes: the crash fails only its session, with the
    signal named, and the stored metrics equal the LocalCluster's."""
    procs = DaskProcesses(tmp_path, n_workers=2, nanny=True, env=CRASH)
    try:
        out = tmp_path / "out"
        outcome = run_nightly(sessions, out, cluster=procs.address, night="2026-01-01")
        assert all(p.poll() is None for p in procs.workers)  # the crash took no worker down
    finally:
        procs.stop()
    status = {s.path.name: s for s in outcome.sessions}
    assert [status[n].status for n in ("a.parquet", "b.parquet", "crash.mf4")] == [
        "ran",
        "ran",
        "failed",
    ]
    assert "SIGSEGV" in status["crash.mf4"].error and outcome.exit_code == 1
    remote, local = _metrics(out / "history.duckdb"), _metrics(local_night / "history.duckdb")
    assert len(remote) == len(local) > 0
    assert all(
        all(_same(a, b) for a, b in zip(r, q, strict=True))
        for r, q in zip(remote, local, strict=True)
    )
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(
        p.name for p in (local_night / "runs").iterdir()
    )
    assert (out / "index.html").is_file()


def test_a_session_over_its_time_limit_fails_alone_and_the_worker_goes_on(
    sessions: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One worker: the session stopped at its limit is failed with the reason, and the other
    session, queued on the same worker, still runs."""
    only = tmp_path / "sessions"
    only.mkdir()
    for name in ("a.parquet", "b.parquet"):
        (only / name).write_bytes((sessions / name).read_bytes())
    real = N._session_time_limit
    monkeypatch.setattr(
        N, "_session_time_limit", lambda p: 0.001 if p.name == "a.parquet" else real(p)
    )
    outcome = run_nightly(only, tmp_path / "out", workers=1, night="2026-01-01")
    status = {s.path.name: s for s in outcome.sessions}
    assert status["a.parquet"].status == "failed"
    assert "did not finish within 0.001 s" in status["a.parquet"].error
    assert "stopped" in status["a.parquet"].error
    assert status["b.parquet"].status == "ran" and status["b.parquet"].n_turns > 0
    assert outcome.exit_code == 1


@pytest.mark.timeout(600)
def test_daemonic_workers_are_refused_before_anything_runs(sessions: Path, tmp_path: Path) -> None:
    procs = DaskProcesses(
        tmp_path, n_workers=1, nanny=True, env={"DASK_DISTRIBUTED__WORKER__DAEMON": "True"}
    )
    try:
        with pytest.raises(
            ClusterError, match=r"daemonic .*DASK_DISTRIBUTED__WORKER__DAEMON=False"
        ):
            run_nightly(sessions, tmp_path / "out", cluster=procs.address, night="2026-01-01")
    finally:
        procs.stop()
    assert not (tmp_path / "out" / "runs").exists()
