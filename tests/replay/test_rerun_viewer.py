"""Viewers (no display needed) and the recording of a real pipeline run (issue #5)."""

from __future__ import annotations

import socket
import sys
import time
import urllib.request

import numpy as np
import pytest
from test_rerun_log import RTOL_UNITS, fabricate_run, flat, read_rrd

from replay import rerun_log, rerun_viewer
from replay.errors import OutputError
from replay.results import load_run, write_run


@pytest.fixture
def quiet_home(tmp_path):
    """Keep the viewer processes away from the user's config (analytics.json) and display."""
    return {
        "XDG_CONFIG_HOME": str(tmp_path / "config"),
        "XDG_DATA_HOME": str(tmp_path / "data"),
        "XDG_CACHE_HOME": str(tmp_path / "cache"),  # e.g. Mesa's shader cache
    }


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="display check is Linux's")
def test_spawn_without_a_display_suggests_save_rrd(monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    run = fabricate_run(duration_s=0.2)
    with pytest.raises(OutputError, match="no display") as exc:
        rerun_log.spawn_viewer(run)
    assert "--save-rrd" in str(exc.value)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs an X-less Linux")
def test_spawn_with_a_dead_display_reports_the_viewer_error(monkeypatch, quiet_home) -> None:
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    run = fabricate_run(duration_s=0.2)
    env = {**quiet_home, "DISPLAY": ":987"}  # no X server there: the real viewer fails to start
    with pytest.raises(OutputError) as exc:
        rerun_log.spawn_viewer(run, env=env, startup_timeout_s=20)
    text = str(exc.value)
    assert "Rerun viewer" in text and "--save-rrd" in text
    assert "\x1b[" not in text  # the viewer's colour codes are stripped


def test_child_environment_turns_analytics_off(monkeypatch) -> None:
    monkeypatch.setenv("FORCE_RERUN_ANALYTICS", "1")
    env = rerun_viewer.child_env({"X": "y"})
    assert env["CI"] == "1" and "FORCE_RERUN_ANALYTICS" not in env and env["X"] == "y"


def test_serve_web_on_localhost(quiet_home) -> None:
    run = fabricate_run(duration_s=0.5)
    said: list[str] = []
    viewer = rerun_log.serve_web(
        run,
        port=0,
        grpc_port=0,
        open_browser=False,
        block=False,
        env=quiet_home,
        on_notice=said.append,
    )
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        assert said and viewer.url in said[-1]
        with urllib.request.urlopen(viewer.url, timeout=10) as resp:  # the viewer's page
            assert resp.status == 200
            assert b"<html" in resp.read(4096).lower()
        web_port = int(viewer.url.split(":")[2].split("/")[0])
        # bound to loopback only: the machine's other address refuses the connection
        other = socket.gethostbyname(socket.gethostname())
        if not other.startswith("127."):
            with pytest.raises(OSError):
                socket.create_connection((other, web_port), timeout=1).close()
        assert viewer.info.rows > 0 and viewer.info.path is None
    finally:
        viewer.stop()
    assert viewer.process.poll() is not None


def test_recording_of_a_real_pipeline_run(tmp_path) -> None:
    from replay import pipeline  # imported, not importorskip: a broken pipeline fails here

    session = fabricate_run(duration_s=3.0).session
    results = pipeline.run_results(session)  # every scheme, real models, turns and metrics
    run_dir = write_run(results, tmp_path / "run")
    path = tmp_path / "real.rrd"
    info = rerun_log.write_recording(load_run(run_dir), path)
    rrd = read_rrd(path)
    t = session.t
    for sid in results.schemes:
        table = results.schemes[sid]  # the values before the run folder stored them
        y = table.column("y_perceived").to_numpy()
        got = rrd[f"/compare/perceived/{sid}"]
        finite = np.isfinite(y)
        np.testing.assert_allclose(flat(got["Scalars:scalars"]), y[finite] / 1e3, rtol=RTOL_UNITS)
        np.testing.assert_array_equal(got["time"], np.round(t[finite] * 1e9).astype(np.int64))
        for n, (col, *_rest) in rerun_log.BLADDERS.items():
            assert (f"/schemes/{sid}/pc/{n}" in rrd) == (col in table.column_names)
    models = results.models
    ref = rrd["/world/perceived/reference"]
    np.testing.assert_allclose(
        flat(ref["Scalars:scalars"]),
        models.column("chassis_p_lat_perceived").to_numpy() / 1e3,
        rtol=RTOL_UNITS,
    )
    if results.turns is not None and results.turns.num_rows:
        turn_rows = results.turns.to_pylist()
        entries = {(r["turn_id"], r["t_entry"]) for r in turn_rows}
        assert len(rrd["/turns/log"]["TextLog:text"]) == 3 * len(entries)
    assert not info.decimated and info.seat_scheme == "actual"


def _written(run, tmp_path):
    path = tmp_path / "same.rrd"
    rerun_log.write_recording(run, path)
    return path


def test_spawned_viewer_receives_the_recording(quiet_home, tmp_path) -> None:
    """The streaming path, end to end, in a headless viewer (skipped without a graphics driver)."""
    import rerun as rr

    run = fabricate_run(duration_s=1.0)
    port = rerun_viewer.free_port()
    try:
        info = rerun_log.spawn_viewer(run, port=port, headless=True, env=quiet_home)
    except OutputError as exc:  # no Vulkan/GL adapter on this machine
        pytest.skip(f"headless Rerun viewer unavailable: {str(exc)[:200]}")
    viewer = rr.Viewer.connect(f"rerun+http://127.0.0.1:{port}/proxy")
    (proc,) = [p for p, _log in rerun_viewer.CHILDREN if p.pid == info.pid]
    try:
        try:
            state = viewer.get_state()
        except ConnectionError:
            if proc.poll():  # it died after the data went in: no usable renderer here
                pytest.skip("headless Rerun viewer died (no graphics driver)")
            raise
        for _ in range(50):  # it may still be ingesting
            if state.recordings:
                break
            time.sleep(0.1)
            state = viewer.get_state()
        (rec,) = state.recordings
        names = {tl.name: tl for tl in rec.timelines}
        assert set(names) >= {"time", "distance"}
        # the time timeline spans the session: 0 .. 1 s in ns
        assert names["time"].start == 0 and names["time"].end == 1_000_000_000
        schema = viewer.get_recording_schema(rec.store_id, paths_only=True)
        paths = {e.entity_path for e in schema.entities}
        written = read_rrd(_written(run, tmp_path))  # the same run written to a file
        expected = {p for p in written if p != "/__properties"}
        assert len(expected) > 50 and paths >= expected
        assert info.rows > 0 and info.path is None
    finally:
        proc.terminate()  # the viewer this test started, by its own handle
        proc.wait(10)
