"""Sweeps on dask: local equals a real scheduler and workers equals `asreplay run --config`;
resume after SIGINT and after a killed worker; failures recorded; the report in chromium."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from importers.synth import write_demo_session
from replay.config import RunConfig
from replay.errors import ConfigError, OutputError
from replay.param_space import apply_point
from replay.results import write_table
from replay.sweep import (
    BASE_POINT,
    METRIC_COLUMNS,
    TIMING_COLUMNS,
    pareto_front,
    run_sweep,
)
from tests.replay.dask_cluster import DaskProcesses

BIN = Path(sys.executable).parent
SCHEMES = ["actual", "model_feedforward"]


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root = tmp_path_factory.mktemp("sweep-sessions")
    return [
        write_demo_session(root / f"s{seed}.mcap", "opening", seed=seed, duration_s=4.0)
        for seed in (1, 2)
    ]


def _grid(tmp_path: Path, extra: str = "") -> Path:
    path = tmp_path / "grid.toml"
    path.write_text("[actual]\ntrunk_gain = [0.9, 1.6]\n" + extra)
    return path


def _without_timings(table: pa.Table) -> pa.Table:
    return table.drop_columns([c for c in TIMING_COLUMNS if c in table.column_names])


def _parquet_bytes(table: pa.Table, path: Path) -> bytes:
    write_table(table.replace_schema_metadata(None), path)
    return path.read_bytes()


@pytest.fixture(scope="module")
def local_sweep(sessions: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("local-sweep")
    grid = _grid(root)
    out = root / "sweep"
    outcome = run_sweep(sessions, grid, out, schemes=SCHEMES, cluster="local", workers=2)
    assert outcome.exit_code == 0, outcome.stats.failed
    return out


def test_sweep_rows_equal_asreplay_run_with_the_point_config(
    local_sweep: Path, sessions: list[Path], tmp_path: Path
) -> None:
    table = pq.read_table(local_sweep / "sweep.parquet")
    # 2 points + the base, × 2 sessions × 2 schemes
    assert table.num_rows == 3 * 2 * 2
    assert table.column_names[:5] == [
        "point",
        "session",
        "session_sha256",
        "scheme",
        "actual.trunk_gain",
    ]
    assert set(METRIC_COLUMNS) <= set(table.column_names)
    assert table.column("error").null_count == table.num_rows
    rows = table.to_pylist()
    assert sorted({r["point"] for r in rows}) == [BASE_POINT, 0, 1]
    # point 1 (trunk_gain 1.6) on the second session, run alone through asreplay run --config
    cfg = apply_point(RunConfig(), {"actual.trunk_gain": 1.6})
    conf = tmp_path / "point.toml"
    from replay.config import default_config_toml

    conf.write_text(default_config_toml(cfg))
    run_dir = tmp_path / "run"
    proc = subprocess.run(
        [
            str(BIN / "asreplay"),
            "run",
            str(sessions[1]),
            "--out",
            str(run_dir),
            "--config",
            str(conf),
            "--schemes",
            ",".join(SCHEMES),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    info = json.loads((run_dir / "run.json").read_text())
    turns = pq.read_table(run_dir / "turns.parquet").to_pylist()
    for sid in SCHEMES:
        (row,) = [
            r
            for r in rows
            if r["point"] == 1 and r["scheme"] == sid and r["session"] == str(sessions[1])
        ]
        assert row["actual.trunk_gain"] == 1.6
        assert row["session_sha256"] == info["input"]["sha256"]
        summary = info["summary"][sid]
        for key in ("rms_error_pa", "peak_pc_pa", "time_saturated_s", "bladder_invalid_s"):
            assert row[key] == summary[key], (sid, key)
        # air use from the run folder's scheme table, computed here
        sch = pq.read_table(run_dir / "schemes" / f"{sid}.parquet")
        tv = sum(
            float(np.sum(np.abs(np.diff(sch.column(c).to_numpy()))))
            for c in ("pc_trunk_left", "pc_trunk_right")
        )
        assert row["valve_tv_pa"] == pytest.approx(tv, rel=1e-12)
        mine = [t for t in turns if t["scheme"] == sid]
        errs = [t["rms_err_perceived"] for t in mine]
        assert row["turn_count"] == len(mine) > 0
        assert row["worst_turn_rms_err_perceived_pa"] == max(errs)
        assert row["worst_turn"] == mine[int(np.argmax(errs))]["turn_id"]
        assert row["mean_turn_rms_err_perceived_pa"] == pytest.approx(np.mean(errs), rel=1e-12)
    # the trunk gain changes actual and not model_feedforward
    by = {(r["point"], r["scheme"], r["session"]): r["rms_error_pa"] for r in rows}
    s0 = str(sessions[0])
    assert by[(0, "actual", s0)] != by[(1, "actual", s0)]
    assert by[(0, "model_feedforward", s0)] == by[(1, "model_feedforward", s0)]
    assert (local_sweep / "report.html").is_file()
    manifest = json.loads((local_sweep / "sweep.json").read_text())
    assert manifest["tasks"]["total"] == 6 and manifest["tasks"]["failed"] == {}


def test_pareto_front_is_the_non_dominated_set(local_sweep: Path) -> None:
    rng = np.random.default_rng(0)
    pts = rng.random((60, 3))
    rows = [
        dict(zip(("rms_error_pa", "time_saturated_s", "valve_tv_pa"), p, strict=True)) for p in pts
    ]
    front = set(pareto_front(rows))
    # brute force, independently: i is dominated when some j is <= everywhere and < somewhere
    expected = {
        i
        for i in range(len(pts))
        if not any(np.all(pts[j] <= pts[i]) and np.any(pts[j] < pts[i]) for j in range(len(pts)))
    }
    assert front == expected and 0 < len(front) < len(pts)
    pareto = pq.read_table(local_sweep / "pareto.parquet").to_pylist()
    assert pareto and all(r["point"] != BASE_POINT for r in pareto)
    assert all(r["sessions"] == 2 for r in pareto)
    # per scheme, from sweep.parquet by hand: RMS averaged, time and air use summed over sessions
    sweep = pq.read_table(local_sweep / "sweep.parquet").to_pylist()
    for sid in SCHEMES:
        agg = {}
        for p in {r["point"] for r in sweep if r["point"] != BASE_POINT}:
            mine = [r for r in sweep if r["point"] == p and r["scheme"] == sid]
            agg[p] = np.array(
                [
                    np.mean([r["rms_error_pa"] for r in mine]),
                    sum(r["time_saturated_s"] for r in mine),
                    sum(r["valve_tv_pa"] for r in mine),
                ]
            )
        expected_points = {
            p
            for p, v in agg.items()
            if not any(np.all(w <= v) and np.any(w < v) for w in agg.values())
        }
        got = [r for r in pareto if r["scheme"] == sid]
        assert {r["point"] for r in got} == expected_points
        for r in got:
            np.testing.assert_allclose(
                [r["rms_error_pa"], r["time_saturated_s"], r["valve_tv_pa"]],
                agg[r["point"]],
                rtol=1e-12,
            )


def test_bad_grid_key_is_refused_before_anything_runs(sessions: list[Path], tmp_path: Path) -> None:
    grid = tmp_path / "g.toml"
    grid.write_text("[actual]\ntrunk_gian = [1.0]\n")
    out = tmp_path / "out"
    proc = subprocess.run(
        [str(BIN / "asreplay"), "sweep", str(sessions[0]), "--grid", str(grid), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert (
        "[actual].trunk_gian" in proc.stderr and "did you mean [actual].trunk_gain" in proc.stderr
    )
    assert not out.exists()


def test_out_dir_holding_something_else_is_refused(sessions: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "thesis.pdf").write_text("x")
    with pytest.raises(OutputError, match="holds no earlier asreplay sweep"):
        run_sweep(sessions[:1], _grid(tmp_path), out, schemes=["actual"], workers=1)


def test_sweep_help_has_an_example() -> None:
    for cmd in ("sweep", "tune"):
        proc = subprocess.run(
            [str(BIN / "asreplay"), cmd, "--help"], capture_output=True, text=True, timeout=60
        )
        assert (
            proc.returncode == 0 and f"asreplay {cmd} " in proc.stdout and "Example" in proc.stdout
        )


# ---------------------------------------------------------------------------------------------
# a real scheduler and workers, as separate processes


@pytest.fixture()
def dask_procs(tmp_path: Path) -> Iterator[DaskProcesses]:
    procs = DaskProcesses(tmp_path, n_workers=2)
    try:
        yield procs
    finally:
        procs.stop()


@pytest.mark.timeout(900)
def test_sweep_through_a_real_scheduler_equals_the_local_one(
    local_sweep: Path, sessions: list[Path], dask_procs: DaskProcesses, tmp_path: Path
) -> None:
    out = tmp_path / "remote"
    outcome = run_sweep(sessions, _grid(tmp_path), out, schemes=SCHEMES, cluster=dask_procs.address)
    assert outcome.exit_code == 0 and outcome.stats.computed == 6
    local = _without_timings(pq.read_table(local_sweep / "sweep.parquet"))
    remote = _without_timings(pq.read_table(out / "sweep.parquet"))
    assert remote.equals(local)
    assert _parquet_bytes(remote, tmp_path / "a.parquet") == _parquet_bytes(
        local, tmp_path / "b.parquet"
    )
    assert pq.read_table(out / "pareto.parquet").equals(
        pq.read_table(local_sweep / "pareto.parquet")
    )


@pytest.mark.timeout(900)
def test_a_killed_worker_loses_nothing_and_computes_nothing_twice(
    local_sweep: Path, sessions: list[Path], dask_procs: DaskProcesses, tmp_path: Path
) -> None:
    """Whatever the timing (the killed worker may be mid-task, hold finished results not
    fetched yet, or be idle), every task lands exactly once, with the local sweep's values."""
    out = tmp_path / "killed"
    landed: list[str] = []
    killed: list[int] = []

    def on_landed(task: object) -> None:
        landed.append(task.key)  # type: ignore[attr-defined]
        if len(landed) == 1:
            killed.append(dask_procs.kill_a_busy_worker())

    outcome = run_sweep(
        sessions,
        _grid(tmp_path),
        out,
        schemes=SCHEMES,
        cluster=dask_procs.address,
        on_landed=on_landed,
    )
    assert killed and dask_procs.workers[killed[0]].poll() is not None  # it really died
    assert outcome.exit_code == 0, outcome.stats.failed
    assert len(landed) == len(set(landed)) == 6
    local = _without_timings(pq.read_table(local_sweep / "sweep.parquet"))
    assert _without_timings(pq.read_table(out / "sweep.parquet")).equals(local)


#: tasks of the SIGINT test: many more than the 3 it waits for, so that however slowly this
#: process (polling) or the sweep's (handling the signal) is scheduled on a loaded machine, the
#: signal lands while tasks are still queued; the workers slow down with the same load
SIGINT_STEPS = 32


@pytest.mark.timeout(1200)
def test_sigint_then_rerun_finishes_only_the_missing_points(
    sessions: list[Path], tmp_path: Path
) -> None:
    grid = tmp_path / "grid.toml"
    grid.write_text(f"[actual]\ntrunk_gain = {{ min = 0.5, max = 2.0, steps = {SIGINT_STEPS} }}\n")
    total = SIGINT_STEPS + 1  # and the base configuration
    out = tmp_path / "sweep"
    cmd = [
        str(BIN / "asreplay"),
        "sweep",
        str(sessions[0]),
        "--grid",
        str(grid),
        "--out",
        str(out),
        "--schemes",
        "actual",
        "--workers",
        "1",
    ]

    def landed_now() -> set[str]:
        if not (out / "points").is_dir():
            return set()
        return {
            p.name
            for p in (out / "points").glob("*.parquet")
            if not p.name.endswith(".turns.parquet")
        }

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # a fresh clone compiles the numba kernels in the worker first: minutes, not seconds
        deadline = time.monotonic() + 900
        while time.monotonic() < deadline and proc.poll() is None and len(landed_now()) < 3:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        assert len(landed_now()) >= 3, "no 3 tasks landed within the deadline"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert not (out / "sweep.parquet").exists()
    landed = landed_now()
    assert 3 <= len(landed) < total
    assert not list((out / "points").glob(".*partial"))  # no half-written result
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / "points").glob("*.parquet")}
    again = subprocess.run(cmd + ["--quiet"], capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    assert f"{total - len(landed)} task(s) computed, {len(landed)} reused" in again.stdout
    # the landed results were not rewritten
    for name, ns in mtimes.items():
        assert (out / "points" / name).stat().st_mtime_ns == ns
    table = pq.read_table(out / "sweep.parquet")
    assert table.num_rows == total and table.column("error").null_count == total
    assert sorted(table.column("point").to_pylist()) == [BASE_POINT, *range(SIGINT_STEPS)]


def test_a_failing_task_is_retried_then_recorded_and_the_rest_go_on(
    sessions: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a LocalCluster with processes would not see a monkeypatch: a threads-only client does
    from distributed import Client, LocalCluster

    import replay.cluster as cluster_mod
    import replay.sweep as sweep_mod

    # the task is serialized even in-process: count calls in a file, not in a list
    log = tmp_path / "calls.txt"
    real = sweep_mod.evaluate_point

    def flaky(session, config, schemes):  # type: ignore[no-untyped-def]
        with open(log, "a") as fh:
            fh.write(f"{config.actual.trunk_gain}\n")
        if config.actual.trunk_gain == 0.9:
            raise ValueError("made-up failure for trunk_gain 0.9")
        return real(session, config, schemes)

    monkeypatch.setattr(sweep_mod, "evaluate_point", flaky)

    import contextlib

    @contextlib.contextmanager
    def threads(cluster: str = "local", workers: int | None = None, **_: object):  # type: ignore[no-untyped-def]
        with (
            LocalCluster(
                n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
            ) as lc,
            Client(lc) as c,
        ):
            yield c

    monkeypatch.setattr(cluster_mod, "open_client", threads)
    out = tmp_path / "flaky"
    outcome = run_sweep(sessions[:1], _grid(tmp_path), out, schemes=["actual"])
    assert outcome.exit_code == 1 and len(outcome.stats.failed) == 1
    calls = [float(x) for x in log.read_text().split()]
    assert calls.count(0.9) == 2  # tried, retried once
    assert calls.count(1.6) == 1
    rows = pq.read_table(out / "sweep.parquet").to_pylist()
    bad = [r for r in rows if r["actual.trunk_gain"] == 0.9]
    assert bad and all("made-up failure" in r["error"] and r["rms_error_pa"] is None for r in bad)
    assert all(
        r["error"] is None and r["rms_error_pa"] > 0 for r in rows if r["actual.trunk_gain"] != 0.9
    )


def test_cluster_addresses_are_checked() -> None:
    from replay.cluster import open_client
    from replay.errors import ClusterError

    with (
        pytest.raises(ConfigError, match="neither 'local' nor a scheduler address"),
        open_client("my-cluster"),
    ):
        pass
    with pytest.raises(ConfigError, match="--workers must be at least 1"), open_client("local", 0):
        pass
    t0 = time.monotonic()
    with (
        pytest.raises(ClusterError, match=r"tcp://127.0.0.1:9: no dask scheduler answered"),
        open_client("tcp://127.0.0.1:9", timeout_s=2.0),
    ):
        pass
    assert time.monotonic() - t0 < 30
