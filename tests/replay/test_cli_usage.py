"""What a new user trips over on the command line: warnings, the flags the errors point to, help.

Every case was found by running ``asreplay`` on a fresh clone as the README says; each test
fails on the code as it was.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from importers.synth import write_demo_session
from replay.cli import _route, app
from replay.ui import TerminalUI

runner = CliRunner()


def invoke(*args: str) -> tuple[int, str, str]:
    result = runner.invoke(app, _route(list(args)), env={"COLUMNS": "200"})
    return result.exit_code, result.stdout, result.stderr


def _vehicle_only_csv(path: Path, *, gap: bool = False) -> Path:
    """2 s at 200 Hz of the chassis channels only (no platform), canonical names, SI."""
    t = np.arange(401) / 200.0
    if gap:
        t = t[(t < 0.9) | (t > 1.3)]  # 0.4 s without samples
    cols = {
        "t": t,
        "chassis_ax": 0.5 * np.sin(t),
        "chassis_ay": 4.0 * np.sin(2.0 * t),
        "chassis_az": 0.0 * t,
        "chassis_roll": 0.01 * np.sin(2.0 * t),
        "chassis_pitch": 0.0 * t,
    }
    lines = [",".join(cols)] + [
        ",".join(repr(float(v[i])) for v in cols.values()) for i in range(t.size)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_import_warnings_are_one_line_notes_not_python_tracebacks(tmp_path: Path) -> None:
    csv = _vehicle_only_csv(tmp_path / "veh.csv")
    code, out, err = invoke("run", str(csv), "--out", str(tmp_path / "r"), "-q", "-s", "actual")
    assert code == 0, out + err
    # the user is told the platform was simulated, on one line, in asreplay's own voice
    lines = [ln for ln in err.splitlines() if "platform is simulated" in ln]
    assert len(lines) == 1, err
    assert lines[0].startswith("asreplay: warning: ")
    # ... and not as a Python warning with a source path and a line of code
    assert "UserWarning" not in err and ".py:" not in err


def test_run_recover_reads_a_truncated_mcap(tmp_path: Path) -> None:
    path = write_demo_session(tmp_path / "s.mcap", duration_s=4.0)
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.7)])
    code, out, err = invoke("run", str(cut), "--out", str(tmp_path / "a"), "-q", "-s", "actual")
    assert code == 3
    assert "--recover" in err  # the error points to the flag ...
    code, out, err = invoke(
        "run", str(cut), "--out", str(tmp_path / "b"), "-q", "-s", "actual", "--recover"
    )
    assert code == 0, out + err  # ... and the flag exists
    assert "recovering" in err
    info = json.loads((tmp_path / "b" / "run.json").read_text())
    assert info["config"]["session"]["recover"] is True
    # what was kept is shorter than the 4 s written (the last 30 % of the bytes are gone)
    assert 0.5 < info["session"]["duration_s"] < 4.0


def test_run_allow_gaps_bridges_a_gap(tmp_path: Path) -> None:
    csv = _vehicle_only_csv(tmp_path / "gap.csv", gap=True)
    code, out, err = invoke("run", str(csv), "--out", str(tmp_path / "a"), "-q", "-s", "actual")
    assert code == 3
    assert "gap" in err and "--allow-gaps" in err  # the error names the flag that exists
    code, out, err = invoke(
        "run", str(csv), "--out", str(tmp_path / "b"), "-q", "-s", "actual", "--allow-gaps"
    )
    assert code == 0, out + err
    info = json.loads((tmp_path / "b" / "run.json").read_text())
    assert info["config"]["session"]["allow_gaps"] is True
    gaps = info["session"]["metadata"]["gaps"]
    # the 0.9 .. 1.3 s hole: last sample before 0.895 s, first after 1.305 s
    assert gaps and gaps[0]["duration_s"] == pytest.approx(0.41, abs=1e-9)


def test_help_keeps_units_in_brackets() -> None:
    # rich markup read "[s]" as a strike-through tag and dropped it from the synth help
    code, out, _ = invoke("synth", "--help")
    assert code == 0
    assert "Duration [s]" in out
    code, out, _ = invoke("run", "--help")
    assert code == 0
    assert "([session] recover = true)" in out and "([session] allow_gaps = true)" in out


def test_terminal_messages_keep_brackets_of_paths() -> None:
    buf = io.StringIO()
    TerminalUI(stream=buf).info("wrote runs/lap[s].rrd")
    assert "runs/lap[s].rrd" in buf.getvalue()


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--seat-scheme", "actul"], "did you mean 'actual'"),
        (["-s", "actual", "--seat-scheme", "model_mpc"], "model_mpc"),
    ],
)
def test_a_bad_seat_scheme_is_refused_before_the_run(
    tmp_path: Path, extra: list[str], needle: str
) -> None:
    csv = _vehicle_only_csv(tmp_path / "s.csv")
    run_dir = tmp_path / "r"
    code, out, err = invoke(
        str(csv), "--out", str(run_dir), "--save-rrd", str(tmp_path / "x.rrd"), "-q", *extra
    )
    assert code == 2, out + err
    assert needle in err
    # refused up front: nothing was run or written
    assert not run_dir.exists() and not (tmp_path / "x.rrd").exists()


@pytest.mark.parametrize(
    ("extra", "needle"),
    [(["--time-source", "stamp"], "--time-source"), (["--rate", "0"], "--rate")],
)
def test_bad_import_options_are_usage_errors(tmp_path: Path, extra: list[str], needle: str) -> None:
    csv = _vehicle_only_csv(tmp_path / "s.csv")
    code, out, err = invoke("import", str(csv), "--out", str(tmp_path / "s.parquet"), *extra)
    assert code == 2, out + err  # a mistyped option, not a bad log (3)
    assert needle in err
    assert not (tmp_path / "s.parquet").exists()


def test_the_open_hint_names_a_rerun_that_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    import shutil
    import sys

    from replay.commands import rerun_command

    venv_rerun = Path(sys.executable).parent / "rerun"
    # the venv is not activated (make demo): `rerun` alone is not found, say the venv's path
    monkeypatch.setenv("PATH", "/nonexistent")
    assert shutil.which("rerun") is None
    assert rerun_command() == str(venv_rerun)
    # activated (or rerun installed on PATH): the short name
    monkeypatch.setenv("PATH", str(venv_rerun.parent))
    assert rerun_command() == "rerun"


def test_version_names_asreplay_and_what_it_runs_on() -> None:
    import importlib.metadata

    code, out, _ = invoke("--version")
    assert code == 0
    first, *rest = out.splitlines()
    assert first == f"asreplay {importlib.metadata.version('asreplay')}"
    # the numerical stack a bug report needs (as run.json records it)
    assert any(line.startswith("numpy ") for line in rest)
    assert any(line.startswith("rerun ") for line in rest)


def test_no_output_overwrites_the_session_log(tmp_path: Path) -> None:
    log = _vehicle_only_csv(tmp_path / "s.csv")
    before = log.read_bytes()
    run_dir = tmp_path / "s.asreplay"
    cases = [
        (str(log), "--out", str(run_dir), "--save-rrd", str(log), "-q", "-s", "actual"),
        ("import", str(log), "--out", str(log)),
        ("report", str(run_dir), "-o", str(log)),  # the run's own input
        ("compare", str(run_dir), str(run_dir), "-o", str(log)),
    ]
    code, out, err = invoke("run", str(log), "--out", str(run_dir), "-q", "-s", "actual")
    assert code == 0, out + err
    for args in cases:
        code, out, err = invoke(*args)
        assert code == 4, (args, out + err)
        assert "refusing to overwrite" in err and "s.csv" in err
        assert log.read_bytes() == before, args
