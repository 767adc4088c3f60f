"""load_run gives the run's provenance and timings typed, parsed once; older run.json files read."""

from __future__ import annotations

import datetime as dt
import json
import shlex
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from importers.schema import REQUIRED, make_session
from replay.pipeline import command_line, run_session
from replay.results import InputFile, Provenance, RunResults, Timings, load_run, write_run


def _run(tmp_path: Path, info: dict) -> Path:
    t = np.arange(11) / 1000.0
    session = make_session({"t": t, **{c: np.zeros_like(t) for c in REQUIRED}}, {"source": "x"})
    run = RunResults(session=session, models=pa.table({"t": t}), schemes={}, run_info=info)
    return write_run(run, tmp_path / "run")


INFO = {
    "versions": {"python": "3.11.2", "asreplay": "0.9.0", "numpy": "2.1.3"},
    "input": {
        "path": "laps/monza.mcap",
        "size_bytes": 123456,
        "sha256": "ab" * 32,
        "mapping": "asreplay",
    },
    "command": "asreplay run laps/monza.mcap -o runs/monza",
    "created_utc": "2026-12-18T17:05:09+00:00",
    "config_hash": "c0ffee",
    "timings_s": {"import": 1.25, "models": 2.5, "actual": 0.125, "total": 3.0, "write": 0.5},
    "peak_rss_mb": {"import": 300.5, "models": 420.0},
}


def test_provenance_and_timings_come_back_typed(tmp_path):
    back = load_run(_run(tmp_path, INFO))
    p = back.provenance
    assert p.versions == INFO["versions"]
    assert p.input == InputFile("laps/monza.mcap", "ab" * 32, 123456, "asreplay")
    assert p.command == INFO["command"]
    assert p.created_utc == dt.datetime(2026, 12, 18, 17, 5, 9, tzinfo=dt.UTC)
    assert p.config_hash == "c0ffee" and p.track_key is None
    tm = back.timings
    assert tm.stages_s == {"import": 1.25, "models": 2.5, "actual": 0.125, "write": 0.5}
    assert tm.total_s == 3.0
    assert tm.peak_rss_mb == {"import": 300.5, "models": 420.0}


def test_an_older_run_json_reads_with_what_it_has(tmp_path):
    # early run folders: input as a bare path, no command, no timings, a broken date
    out = _run(tmp_path, {"input": "old.mcap", "created_utc": "yesterday", "versions": "0.1"})
    back = load_run(out)
    assert back.provenance == Provenance(input=InputFile("old.mcap"))
    assert back.timings == Timings()


def test_malformed_entries_are_left_out_not_guessed():
    p = Provenance.from_run_info({"input": {"sha256": "ab"}, "command": 3, "config_hash": ""})
    assert p.input is None and p.command is None and p.config_hash is None
    t = Timings.from_run_info({"timings_s": {"models": "fast", "turns": True, "write": 2}})
    assert t.stages_s == {"write": 2.0} and t.total_s is None


def test_refresh_typed_follows_run_info():
    t = np.arange(3) / 1000.0
    session = make_session({"t": t, **{c: np.zeros_like(t) for c in REQUIRED}}, {})
    run = RunResults(session=session, models=pa.table({"t": t}), schemes={})
    assert run.provenance.input is None
    run.run_info.update(INFO)
    run.refresh_typed()
    assert run.provenance.input is not None and run.provenance.input.path == "laps/monza.mcap"
    assert run.timings.total_s == 3.0


def test_the_command_line_is_this_process_argv():
    assert shlex.split(command_line())[1:] == sys.argv[1:]
    assert shlex.split(command_line())[0] == Path(sys.argv[0]).name


def test_run_json_written_by_the_pipeline_has_the_command(tmp_path, monkeypatch):
    session_file = tmp_path / "s.parquet"
    t = np.arange(0, 6.0, 1e-3)  # beyond the 5 s "too short" plausibility limit
    sess = make_session({"t": t, **{c: np.zeros_like(t) for c in REQUIRED}}, {})
    pq.write_table(sess.table, session_file)
    monkeypatch.setattr(
        sys, "argv", ["/usr/bin/asreplay", "run", str(session_file), "-o", "out dir"]
    )
    res = run_session(session_file, tmp_path / "out", schemes=["actual"])
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    assert info["command"] == f"asreplay run {session_file} -o 'out dir'"
    assert res.provenance.command == info["command"]
    assert res.provenance.input is not None
    assert res.provenance.input.sha256 == info["input"]["sha256"]
    # the write time is measured after run.json is written: in memory only
    assert "write" in res.timings.stages_s and "write" not in info["timings_s"]
    assert res.timings.stages_s["models"] == info["timings_s"]["models"]
