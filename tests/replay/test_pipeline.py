"""replay.pipeline: in-memory runs, run folders (atomic, deterministic, reused), the demo."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from importers.schema import make_session
from replay import pipeline
from replay.config import RunConfig, config_hash, config_to_dict
from replay.errors import ConfigError, InputError, OutputError
from replay.results import load_run, write_table
from schemes.registry import SCHEME_IDS
from tests.replay.turn_session import left_turn_session


def _session(duration_s: float = 5.0, seed: int = 1):
    """A left turn on the chassis; the platform gives a delayed third of it plus noise."""
    return left_turn_session(duration_s, seed, turn_end_s=4.0, peak_g=0.8, source="test_pipeline")


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("in") / "session.parquet"
    write_table(_session().table, path)
    return path


def _same(a, b) -> bool:
    """Column by column equality with NaN equal to NaN (Table.equals treats NaN as unequal)."""
    if a.column_names != b.column_names:
        return False
    return all(
        np.array_equal(x.to_numpy(), y.to_numpy(), equal_nan=True)
        if pa.types.is_floating(x.type)
        else x.equals(y)
        for x, y in zip(a.columns, b.columns, strict=True)
    )


def _solve_free(table):
    """A scheme table without the measured (non-deterministic) MPC solve times."""
    if "solve_time_s" in table.column_names:
        table = table.drop_columns(["solve_time_s"])
    return table.replace_schema_metadata(None)


def test_run_results_in_memory_summary():
    session = _session()
    cfg = dataclasses.replace(
        RunConfig(), bladder=dataclasses.replace(RunConfig().bladder, ceiling_pa=5.0e4)
    )
    res = pipeline.run_results(session, cfg)
    assert list(res.schemes) == list(SCHEME_IDS)
    info = res.run_info
    assert info["config"] == config_to_dict(cfg) and info["config_hash"] == config_hash(cfg)
    assert info["config"]["trunk"]["k2"] == 3.0e6  # defaults are recorded too
    assert info["versions"]["numpy"] == np.__version__
    assert {"models", "scheme.actual", "scheme.model_mpc", "turns", "metrics", "total"} <= set(
        info["timings_s"]
    )
    ref = res.models.column("chassis_p_lat_perceived").to_numpy()
    dt = 1e-3
    for sid, table in res.schemes.items():
        s = info["summary"][sid]
        y = table.column("y_perceived").to_numpy()
        assert s["rms_error_pa"] == pytest.approx(np.sqrt(np.mean((y - ref) ** 2)), rel=1e-12)
        clipped = table.column("pc_clipped").to_numpy()
        assert s["time_saturated_s"] == pytest.approx(clipped.sum() * dt, rel=1e-9)
        assert s["peak_pc_pa"] <= 5.0e4  # every scheme, the MPC included, under the ceiling
        for col in ("pc_trunk_left", "pc_trunk_right"):
            assert table.column(col).to_numpy().min() >= 0.0, (sid, col)
    # the low ceiling binds for the VI baseline (1.5 bar saturation asks for more)
    assert info["summary"]["actual"]["time_saturated_s"] > 0
    mpc = info["summary"]["model_mpc"]["solve_time"]
    assert mpc["count"] > 0 and 0 < mpc["median_s"] <= mpc["p99_s"] <= mpc["max_s"]
    solve = res.schemes["model_mpc"].column("solve_time_s").to_numpy()
    # one QP per 5 ms control step over the 5 s (5001 samples) session
    assert mpc["count"] == np.isfinite(solve).sum() == (len(solve) - 1) // 5
    assert mpc["missed_deadlines"] == int((solve[np.isfinite(solve)] > 0.005).sum())
    # the turn metrics ran: one row per turn and scheme (+ the passive seat)
    assert info["turn_count"] >= 1
    assert res.turns is not None
    assert res.turns.num_rows == info["turn_count"] * (len(SCHEME_IDS) + 1)
    rows = pipeline.summary_rows(res)
    assert rows[0]["scheme"].startswith("platform_only")
    assert [r["scheme"] for r in rows[1:]] == list(SCHEME_IDS)
    assert rows[1]["peak pc [bar]"] == pytest.approx(info["summary"]["actual"]["peak_pc_pa"] / 1e5)
    assert np.isnan(rows[1]["MPC solve p99 [µs]"]) and rows[6]["MPC solve p99 [µs]"] > 0


def test_run_session_writes_everything(tmp_path, session_file):
    out = tmp_path / "run"
    res = pipeline.run_session(session_file, out, schemes=["actual", "model_feedforward"])
    assert sorted(p.name for p in (out / "schemes").iterdir()) == [
        "actual.parquet",
        "model_feedforward.parquet",
    ]
    for name in ("session.parquet", "models.parquet", "turns.parquet", "run.json"):
        assert (out / name).is_file(), name
    info = json.loads((out / "run.json").read_text())
    assert info["input"]["sha256"] == hashlib.sha256(session_file.read_bytes()).hexdigest()
    assert info["schemes"] == ["actual", "model_feedforward"]
    assert info["config"] == config_to_dict(RunConfig())
    assert {"import", "models", "scheme.actual", "turns", "metrics"} <= set(info["timings_s"])
    assert info["peak_rss_mb"]["import"] > 0
    assert set(info["versions"]) >= {"asreplay", "numpy", "scipy", "pyarrow", "numba", "rerun"}
    back = load_run(out)
    for sid in ("actual", "model_feedforward"):
        assert _same(back.schemes[sid], res.schemes[sid]), sid
    assert _same(back.models, res.models)


def test_two_runs_give_identical_parquet(tmp_path, session_file):
    a, b = tmp_path / "a", tmp_path / "b"
    pipeline.run_session(session_file, a)
    pipeline.run_session(session_file, b)
    files = sorted(p.relative_to(a) for p in a.rglob("*.parquet"))
    assert len(files) == 3 + len(SCHEME_IDS)
    for rel in files:
        if rel.name in ("model_mpc.parquet", "turns.parquet"):
            continue  # they hold measured solve times; compared below without them
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
    ta, tb = (pq.read_table(d / "schemes" / "model_mpc.parquet") for d in (a, b))
    assert _same(_solve_free(ta), _solve_free(tb))
    tu_a, tu_b = (pq.read_table(d / "turns.parquet") for d in (a, b))
    keep = [c for c in tu_a.column_names if c not in ("solve_p99_s", "missed_deadlines")]
    for c in keep:
        x, y = (
            tu_a.column(c).to_numpy(zero_copy_only=False),
            tu_b.column(c).to_numpy(zero_copy_only=False),
        )
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), c
        else:
            assert (x == y).all(), c


def test_failing_scheme_leaves_no_partial_folder(tmp_path, session_file, monkeypatch):
    def broken(inputs, params):
        raise RuntimeError("scheme exploded")

    specs = RunConfig.SCHEME_SPECS
    monkeypatch.setitem(specs, "actual_enhanced", replace(specs["actual_enhanced"], run=broken))
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="exploded"):
        pipeline.run_session(session_file, out)
    assert list(tmp_path.iterdir()) == []
    # an existing run folder survives a failed re-run untouched
    monkeypatch.undo()
    pipeline.run_session(session_file, out, schemes=["actual"])
    before = (out / "run.json").read_bytes()
    monkeypatch.setitem(specs, "actual", replace(specs["actual"], run=broken))
    with pytest.raises(RuntimeError):
        pipeline.run_session(session_file, out, schemes=["actual"])
    assert (out / "run.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_refuses_to_replace_a_folder_that_is_not_a_run(tmp_path, session_file):
    precious = tmp_path / "docs"
    precious.mkdir()
    (precious / "thesis.txt").write_text("keep me")
    with pytest.raises(OutputError, match="not an asreplay run folder"):
        pipeline.run_session(session_file, precious, schemes=["actual"])
    assert (precious / "thesis.txt").read_text() == "keep me"
    (tmp_path / "empty").mkdir()
    pipeline.run_session(session_file, tmp_path / "empty", schemes=["actual"])
    assert (tmp_path / "empty" / "run.json").is_file()


def test_ensure_results_reuses_matching_runs(tmp_path, session_file, monkeypatch):
    out = tmp_path / "run"
    first = pipeline.ensure_results(session_file, out, RunConfig(), ["actual"])
    stamp = (out / "run.json").read_bytes()

    def no_models(*args, **kwargs):
        raise AssertionError("recomputed although the run folder matches")

    monkeypatch.setattr(pipeline, "compute_models", no_models)
    again = pipeline.ensure_results(session_file, out, RunConfig(), ["actual"])
    assert (out / "run.json").read_bytes() == stamp
    np.testing.assert_array_equal(
        again.schemes["actual"].column("pc_trunk_left").to_numpy(),
        first.schemes["actual"].column("pc_trunk_left").to_numpy(),
    )
    monkeypatch.undo()
    # another configuration or scheme list: run again
    cfg = dataclasses.replace(
        RunConfig(), filters=dataclasses.replace(RunConfig().filters, tau_lp=0.05)
    )
    third = pipeline.ensure_results(session_file, out, cfg, ["actual"])
    assert third.run_info["config_hash"] == config_hash(cfg)
    assert json.loads((out / "run.json").read_text())["config_hash"] == config_hash(cfg)
    fourth = pipeline.ensure_results(session_file, out, cfg, ["actual", "model_feedforward"])
    assert list(fourth.schemes) == ["actual", "model_feedforward"]


def test_ensure_results_reruns_when_the_input_file_changes(tmp_path, monkeypatch):
    """README: reuse needs the same input SHA-256; the same path with new content runs again."""
    src = tmp_path / "session.parquet"
    write_table(_session(seed=1).table, src)
    out = tmp_path / "run"
    first = pipeline.ensure_results(src, out, RunConfig(), ["actual"])
    write_table(_session(seed=2).table, src)  # same name, same config, other samples
    calls = []
    real = pipeline.compute_models
    monkeypatch.setattr(
        pipeline, "compute_models", lambda *a, **k: calls.append(1) or real(*a, **k)
    )
    again = pipeline.ensure_results(src, out, RunConfig(), ["actual"])
    assert calls == [1]  # recomputed, not reused
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    assert json.loads((out / "run.json").read_text())["input"]["sha256"] == sha
    assert again.run_info["input"]["sha256"] == sha != first.run_info["input"]["sha256"]
    # the noise of the cueing world differs: the results are the new file's
    assert not np.array_equal(again.session.column("cueing_ay"), first.session.column("cueing_ay"))


def test_bad_input_and_config_propagate(tmp_path, session_file):
    with pytest.raises(InputError, match="no such session file"):
        pipeline.run_session(tmp_path / "nope.parquet", tmp_path / "out")
    with pytest.raises(ConfigError, match="unknown scheme 'model_ffw'"):
        pipeline.run_session(session_file, tmp_path / "out", schemes=["model_ffw"])
    bad = tmp_path / "bad.parquet"
    table = _session().table
    ay = table.column("chassis_ay").to_numpy().copy()
    ay[1234] = np.nan
    write_table(table.set_column(table.column_names.index("chassis_ay"), "chassis_ay", [ay]), bad)
    with pytest.raises(InputError, match="chassis_ay"):
        pipeline.run_session(bad, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    path = tmp_path_factory.mktemp("demo")
    return path, pipeline.run_demo(path)


def test_run_demo_synthesizes_once_and_reuses(demo):
    tmp_path, res = demo
    assert (tmp_path / "demo.mcap").is_file()
    assert (tmp_path / "results" / "run.json").is_file()
    assert list(res.schemes) == list(SCHEME_IDS)
    assert res.session.duration_s > 10
    mcap_bytes = (tmp_path / "demo.mcap").stat().st_mtime_ns
    stamp = (tmp_path / "results" / "run.json").read_bytes()
    pipeline.run_demo(tmp_path)
    assert (tmp_path / "demo.mcap").stat().st_mtime_ns == mcap_bytes
    assert (tmp_path / "results" / "run.json").read_bytes() == stamp
    assert Path(tmp_path / "results" / "schemes" / "model_mpc.parquet").is_file()


def test_actual_reproduces_the_recorded_vi_commands_of_the_demo(demo):
    """The demo's /seat/command holds the VI baseline computed by the synthesizer's own copy
    (importers/synth/seat.py, at 1 kHz on the unresampled accelerations, recorded at 100 Hz in
    bar). MODEL.md: the offline model reproduces recorded valve commands within 0.006 bar; the
    recording and resampling here (500 Hz accelerations, 100 Hz commands, linear interpolation
    back to 1 kHz) cost about as much, so 99 % of samples must be within 0.006 bar and all
    within 0.02 bar (the largest gaps are at the fast edges of the commands)."""
    _, res = demo
    actual = res.schemes["actual"]
    for n, col in (
        (2, "pc_trunk_left"),
        (5, "pc_trunk_right"),
        (1, "pc_leg_left"),
        (6, "pc_leg_right"),
        (3, "pc_back_left"),
        (4, "pc_back_right"),
    ):
        err = np.abs(res.session.column(f"recorded_pc_{n}") - actual.column(col).to_numpy()) / 1e5
        assert np.percentile(err, 99) < 0.006, (n, np.percentile(err, 99))
        if n in (1, 2, 5, 6):
            assert err.max() < 0.02, (n, err.max())
    # the commands are not trivially zero: the trunk pair reaches the 1.5 bar saturation
    assert res.session.column("recorded_pc_2").max() == pytest.approx(1.5e5)


class _Recorder:
    """A Progress that records stages, their totals and how far each advanced."""

    def __init__(self) -> None:
        self.stages: list[list] = []
        self.notices: list[str] = []

    def stage(self, name, total=None):
        import contextlib

        rec = [name, total, 0.0]
        self.stages.append(rec)

        class Handle:
            def advance(self, amount=1.0):
                rec[2] += amount

        return contextlib.nullcontext(Handle())

    def notice(self, message):
        self.notices.append(message)


def test_progress_stages_and_thread_independence(tmp_path, session_file):
    rec = _Recorder()
    res = pipeline.run_session(session_file, tmp_path / "run", progress=rec)
    names = [s[0] for s in rec.stages]
    assert names[:2] == ["import", "models (trunk, haptic, filters)"]
    assert names[2] == f"schemes ({len(SCHEME_IDS) - 1})" and names[3] == "model_mpc"
    # each conflict is computed once, before the metrics that count it per turn
    assert names[-5:] == ["conflict, headroom", "turns", "metrics", "chain response", "write"]
    assert all(done == (total or 1) for _, total, done in rec.stages)  # every bar completed
    # one thread or two: the same numbers (schemes are pure functions)
    single = pipeline.run_results(res.session, threads=1)
    for sid in SCHEME_IDS:
        assert _same(_solve_free(single.schemes[sid]), _solve_free(res.schemes[sid])), sid
    assert _same(single.models, res.models)


def test_vi_filters_at_another_session_rate_are_explained() -> None:
    """At 500 Hz the 200 Hz-designed VI filters act at 2.5x the design cut-offs: say so."""
    import numpy as np

    from importers.schema import REQUIRED
    from replay.pipeline import run_results

    t = np.arange(0, 2.0, 0.002)
    cols = {"t": t, **{c: np.zeros_like(t) for c in REQUIRED}}
    res = run_results(make_session(cols), schemes=["actual"])
    notes = res.run_info["notes"]
    assert any("act as 1.75/10/12.5 Hz" in n for n in notes), notes
    t1k = np.arange(0, 2.0, 0.001)
    res1k = run_results(
        make_session({"t": t1k, **{c: np.zeros_like(t1k) for c in REQUIRED}}), schemes=["actual"]
    )
    assert not any("VI baseline" in n for n in res1k.run_info["notes"])
