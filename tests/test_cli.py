"""The command line as a user meets it: help, routing, exit codes, the README's commands."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from replay.cli import _COMMANDS, _route, app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def invoke(*args: str) -> tuple[int, str]:
    result = runner.invoke(app, _route(list(args)))
    return result.exit_code, result.output


@pytest.fixture(scope="module")
def demo_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("synth") / "demo.mcap"
    code, out = invoke("synth", "-o", str(path))
    assert code == 0, out
    return path


@pytest.mark.parametrize("command", sorted(_COMMANDS))
def test_every_command_has_help_with_an_example(command: str) -> None:
    code, out = invoke(command, "--help")
    assert code == 0
    assert "Example" in out, f"`asreplay {command} --help` shows no example"


def test_a_path_first_is_the_replay_command() -> None:
    assert _route(["s.mcap", "--open-rerun"]) == ["replay", "s.mcap", "--open-rerun"]
    assert _route(["run", "s.mcap"]) == ["run", "s.mcap"]
    assert _route(["--help"]) == ["--help"]


def test_missing_session_is_a_bad_input_exit_3(tmp_path: Path) -> None:
    code, out = invoke(str(tmp_path / "nope.mcap"), "--save-rrd", str(tmp_path / "x.rrd"))
    assert code == 3
    assert "nope.mcap" in out
    assert not (tmp_path / "x.rrd").exists()


def test_replay_without_a_destination_is_a_usage_error(demo_mcap: Path) -> None:
    code, out = invoke(str(demo_mcap))
    assert code == 2
    assert "--save-rrd" in out


def test_unknown_config_key_names_it_exit_2(tmp_path: Path, demo_mcap: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[trunk]\nk0 = 100.0\nk00 = 3.0\n")
    code, out = invoke("run", str(demo_mcap), "--out", str(tmp_path / "r"), "-c", str(cfg))
    assert code == 2
    assert "k00" in out and "[trunk]" in out
    assert not (tmp_path / "r").exists()


def test_config_defaults_round_trip(tmp_path: Path) -> None:
    code, out = invoke("config", "--defaults")
    assert code == 0 and "[trunk]" in out and "[model_mpc]" in out
    path = tmp_path / "defaults.toml"
    path.write_text(out)
    code2, out2 = invoke("config", "--check", str(path))
    assert code2 == 0
    assert out2 == out


def test_unwritable_output_is_exit_4(tmp_path: Path, demo_mcap: Path) -> None:
    if os.geteuid() == 0:
        # root writes through permission bits: use a path below a regular file instead
        blocker = tmp_path / "file"
        blocker.write_text("x")
        target = blocker / "out"
    else:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        target = ro / "out"
    code, out = invoke("run", str(demo_mcap), "--out", str(target), "-q", "-s", "actual")
    assert code == 4, out
    assert "cannot write" in out


def test_ctrl_c_while_writing_is_exit_130_and_leaves_nothing(
    tmp_path: Path, demo_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """README: exit 130 when interrupted, and a failed run leaves nothing behind. The
    interrupt comes after session.parquet is already in the run's temporary folder."""
    import replay.results as results

    real = results.write_table
    calls: list[Path] = []

    def interrupted(table, path):
        calls.append(Path(path))
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(table, path)

    monkeypatch.setattr(results, "write_table", interrupted)
    out = tmp_path / "run"
    code, text = invoke("run", str(demo_mcap), "--out", str(out), "-q", "-s", "actual")
    assert code == 130, text
    assert "interrupted" in text
    # session.parquet written, then Ctrl-C; files are written two at a time, so others may
    # have started beside the interrupted one: nothing of them may be left either
    assert calls[0].name == "session.parquet" and len(calls) >= 2
    assert list(tmp_path.iterdir()) == []  # neither the run folder nor its temporary


def test_run_then_report_then_replay_reuses_results(tmp_path: Path, demo_mcap: Path) -> None:
    run_dir = tmp_path / "run"
    code, out = invoke(
        "run", str(demo_mcap), "--out", str(run_dir), "-s", "actual,model_feedforward"
    )
    assert code == 0, out
    assert "model_feedforward" in out and "RMS perceived error" in out
    assert sorted(p.name for p in (run_dir / "schemes").iterdir()) == [
        "actual.parquet",
        "model_feedforward.parquet",
    ]
    code, out = invoke("report", str(run_dir), "-o", str(tmp_path / "r.html"))
    assert code == 0, out
    assert (tmp_path / "r.html").stat().st_size > 10_000
    code, out = invoke(
        str(demo_mcap),
        "--out",
        str(run_dir),
        "-s",
        "actual,model_feedforward",
        "--save-rrd",
        str(tmp_path / "s.rrd"),
    )
    assert code == 0, out
    assert "reusing" in out
    assert (tmp_path / "s.rrd").stat().st_size > 1000


def test_import_and_inspect(tmp_path: Path, demo_mcap: Path) -> None:
    code, out = invoke("inspect", str(demo_mcap))
    assert code == 0
    assert "/vehicle/state" in out and "chassis_ay" in out
    out_path = tmp_path / "s.parquet"
    code, out = invoke("import", str(demo_mcap), "--out", str(out_path), "--rate", "500")
    assert code == 0, out
    table = pq.read_table(out_path)
    t = table.column("t").to_numpy()
    # 500 Hz as asked: the step is 2 ms to rounding
    assert abs((t[1] - t[0]) - 0.002) < 1e-9


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"^\s{4}(make \w+)", text, flags=re.M)


def test_readme_gives_the_two_commands_and_ci_runs_the_test_one() -> None:
    commands = _readme_commands()
    assert commands[:2] == ["make demo", "make test"]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test" in ci


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_readme_demo_command_really_runs(tmp_path: Path) -> None:
    """`make demo` as the README says (the venv already exists when tests run)."""
    out = tmp_path / "demo"
    env = {**os.environ, "RERUN_ANALYTICS": "false"}
    proc = subprocess.run(
        ["make", "-s", "-C", str(ROOT), "demo", f"OUT={out}", f"PYTHON={sys.executable}"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for name in ("demo.mcap", "demo.rrd", "report.html", "results/run.json"):
        assert (out / name).is_file(), f"make demo did not write {name}"
    assert "RMS perceived error" in proc.stdout


def test_readme_mapping_example_imports_a_csv(tmp_path: Path) -> None:
    """The README's mapping, used as a user would: on a CSV with those columns."""
    import numpy as np

    from importers import load_session

    text = (ROOT / "README.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, flags=re.S)
    assert block is not None
    mapping = tmp_path / "my-rig.toml"
    mapping.write_text(block.group(1))
    t = np.arange(0, 2.0, 0.01)
    cols = {
        "Time": t,
        "Car.ax": 0.1 + 0 * t,
        "Car.ay": 0.5 * np.sin(t),
        "Car.az": 0 * t,
        "Car.roll": 2.0 + 0 * t,
        "Car.pitch": 0 * t,
        "Platform.ax": 0 * t,
        "Platform.ay": 0.2 + 0 * t,
        "Platform.az": 0 * t,
        "Platform.roll": 0.01 + 0 * t,
        "Platform.pitch": 0 * t,
        "Car.v": 36.0 + 0 * t,
    }
    csv = tmp_path / "rig.csv"
    csv.write_text(
        ",".join(cols)
        + "\n"
        + "\n".join(",".join(f"{v[i]:.9g}" for v in cols.values()) for i in range(len(t)))
    )
    session = load_session(csv, mapping=mapping, rate_hz=100.0)
    # unit conversions the README promises: g -> m/s^2 (standard gravity), deg -> rad, sign,
    # km/h -> m/s; to float formatting precision (9 significant digits)
    assert np.allclose(session.column("chassis_ax"), 0.1 * 9.80665, rtol=1e-8)
    assert np.allclose(session.column("chassis_roll"), -np.deg2rad(2.0), rtol=1e-8)
    assert np.allclose(session.column("cueing_ay"), 0.2, rtol=1e-8)
    assert np.allclose(session.column("chassis_speed"), 10.0, rtol=1e-8)


def test_open_rerun_without_display_fails_before_running(
    tmp_path: Path, demo_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No window can open: exit 4 at once, and no run folder is written for nothing."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "run"
    code, text = invoke(str(demo_mcap), "--open-rerun", "--out", str(out))
    assert code == 4
    assert "--save-rrd" in text
    assert not out.exists()


def test_sigterm_during_a_run_is_exit_130_and_leaves_nothing(tmp_path: Path) -> None:
    """A scheduler's SIGTERM behaves like Ctrl-C: exit 130, no run folder, no temporary."""
    import signal
    import time

    import numpy as np

    from importers import write_session_parquet
    from importers.schema import REQUIRED, make_session

    # one hour at 1 kHz: the run takes tens of seconds, so the signal lands mid-run, after
    # the interpreter has started and installed its handler (a few seconds even under load)
    t = np.arange(0, 3600.0, 0.001)
    cols = {"t": t, **{c: np.zeros_like(t) for c in REQUIRED}}
    cols["chassis_ay"] = 5.0 * np.sin(2 * np.pi * t / 20.0)
    src = tmp_path / "in" / "s.parquet"
    write_session_parquet(make_session(cols), src)
    out = tmp_path / "out" / "run"
    exe = Path(sys.executable).with_name("asreplay")
    proc = subprocess.Popen(
        [str(exe), "run", str(src), "--out", str(out), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(6.0)
    assert proc.poll() is None, "the run finished before the signal: make the session longer"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert not out.exists()
    leftovers = list(out.parent.iterdir()) if out.parent.exists() else []
    assert leftovers == [], leftovers
