"""A run folder replaces only what asreplay wrote: never a user's file, never its own input.

Regression tests of issue #15, defect 1 (data loss): ``asreplay run res/lap.mcap --out res`` swapped
the whole folder (the recording and a user's notes.txt were deleted), ``run out/session.parquet
--out out`` replaced its own input, and a SIGKILLed run's ``.partial`` folder stayed forever.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from importers.schema import make_session
from replay import pipeline
from replay.cli import app
from replay.errors import OutputError
from replay.results import MARKER, check_replaceable, sweep_stale_partials, write_table


def _session(duration_s: float = 3.0):
    n = int(duration_s * 1000) + 1
    t = np.arange(n) / 1000.0
    ay = 4.0 * np.sin(2 * np.pi * 0.3 * t)
    z = np.zeros(n)
    cols = {"t": t, "chassis_ax": z, "chassis_ay": ay, "chassis_az": z, "chassis_roll": z}
    cols |= {"chassis_pitch": z, "cueing_ax": z, "cueing_ay": 0.3 * ay, "cueing_az": z}
    cols |= {"cueing_roll": z, "cueing_pitch": z}
    return make_session(cols, {"source": "test_run_folder_ownership"})


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("in") / "lap.parquet"
    write_table(_session().table, path)
    return path


def _tree(folder):
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


def test_the_marker_lists_every_file_the_run_wrote(tmp_path, session_file):
    out = tmp_path / "res"
    pipeline.run_session(session_file, out, schemes=["actual"])
    listed = json.loads((out / MARKER).read_text())["files"]
    on_disk = sorted(f for f in _tree(out) if f != MARKER)
    assert listed == on_disk
    assert "schemes/actual.parquet" in listed and "run.json" in listed


def test_a_user_file_in_the_run_folder_refuses_the_run_and_survives(tmp_path, session_file):
    out = tmp_path / "res"
    pipeline.run_session(session_file, out, schemes=["actual"])
    (out / "notes.txt").write_text("lap 3 felt wrong")
    (out / "lap.rrd").write_bytes(b"recording")
    before = _tree(out)
    with pytest.raises(OutputError, match=r"lap\.rrd, notes\.txt") as err:
        pipeline.run_session(session_file, out, schemes=["actual", "model_feedforward"])
    assert "did not write" in str(err.value)
    assert _tree(out) == before
    # and through the CLI: exit 4, the files named
    res = CliRunner().invoke(app, ["run", str(session_file), "--out", str(out), "-q"])
    assert res.exit_code == 4, res.output
    assert "notes.txt" in res.output
    assert _tree(out) == before
    # once they are moved out, the folder is replaced
    (out / "notes.txt").unlink()
    (out / "lap.rrd").unlink()
    pipeline.run_session(session_file, out, schemes=["actual", "model_feedforward"])
    assert (out / "schemes" / "model_feedforward.parquet").is_file()


def test_a_run_folder_holding_the_input_is_refused(tmp_path, session_file):
    """`run res/lap.mcap --out res` (the issue's case): the input lives inside the run folder."""
    out = tmp_path / "res"
    pipeline.run_session(session_file, out, schemes=["actual"])
    inside = out / "session.parquet"  # a file asreplay wrote, now given as the input
    before = _tree(out)
    with pytest.raises(OutputError, match="holds the input"):
        pipeline.run_session(inside, out, schemes=["actual"])
    assert _tree(out) == before
    res = CliRunner().invoke(app, ["run", str(inside), "--out", str(out), "-q"])
    assert res.exit_code == 4, res.output
    assert _tree(out) == before
    # a fresh folder holding a log: the log is the input, the folder is not replaced either
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    log = fresh / "lap.parquet"
    log.write_bytes(session_file.read_bytes())
    with pytest.raises(OutputError, match="holds the input"):
        pipeline.run_session(log, fresh, schemes=["actual"])
    assert log.read_bytes() == session_file.read_bytes()


def test_a_run_folder_of_an_older_version_is_replaced_by_its_known_files(tmp_path, session_file):
    out = tmp_path / "res"
    pipeline.run_session(session_file, out, schemes=["actual"])
    (out / MARKER).unlink()  # as written before the marker existed
    pipeline.run_session(session_file, out, schemes=["actual"])
    assert (out / MARKER).is_file()
    (out / MARKER).unlink()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="notes.txt"):
        check_replaceable(out)


def test_a_killed_runs_partial_folder_is_swept_by_the_next_run(tmp_path, session_file):
    """SIGKILL in the middle of the write leaves `.res.<pid>.<random>.partial`; the next run
    (another process) removes it, and never the temporary of a run still alive."""
    out = tmp_path / "res"
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        from pathlib import Path
        from replay.results import atomic_dir
        with atomic_dir(Path({str(out)!r})) as tmp:
            (tmp / "models.parquet").write_bytes(b"half")
            print(tmp, flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL
    stale = [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    assert len(stale) == 1 and str(stale[0]) == proc.stdout.strip()
    alive = tmp_path / f".res.{os.getpid()}.abcd.partial"  # this process: still running
    alive.mkdir()
    pipeline.run_session(session_file, out, schemes=["actual"])
    assert not stale[0].exists()
    assert alive.is_dir()
    assert sweep_stale_partials(out) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == [alive.name, "res"]


def test_a_reader_crashing_natively_is_exit_3_naming_the_file_and_leaves_nothing(
    tmp_path, monkeypatch
):
    """`run` on an MDF4 that segfaulted asammdf exited 139 with no message and left a
    temporary file. The crash is made by the reader's test hook (see importers.mdf_file)."""
    from tests.importers import writers as W

    src = W.write_mdf(tmp_path / "crash.mf4", W.canonical_columns(2.0))
    before = src.read_bytes()
    monkeypatch.setenv("ASREPLAY_TEST_NATIVE_CRASH", "crash.mf4")
    out = tmp_path / "res"
    res = CliRunner().invoke(app, ["run", str(src), "--out", str(out), "-q"])
    assert res.exit_code == 3, res.output
    assert "crash.mf4" in res.output and "SIGSEGV" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crash.mf4"]
    assert src.read_bytes() == before
    monkeypatch.delenv("ASREPLAY_TEST_NATIVE_CRASH")
    pipeline.run_session(src, out, schemes=["actual"])  # the same file without the crash
    assert (out / "run.json").is_file()


def test_inspect_of_a_file_crashing_its_reader_is_exit_3(tmp_path, monkeypatch):
    from tests.importers import writers as W

    src = W.write_mdf(tmp_path / "crash.mf4", W.canonical_columns(1.0))
    monkeypatch.setenv("ASREPLAY_TEST_NATIVE_CRASH", "crash.mf4")
    res = CliRunner().invoke(app, ["inspect", str(src)])
    assert res.exit_code == 3, res.output
    assert "crash.mf4" in res.output and "SIGSEGV" in res.output
