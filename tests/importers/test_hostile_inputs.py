"""Hostile and odd inputs: one-line errors with the right exit code, or the right answer.

Regression tests of issue #15, defects 5 and 6 (the cases outside MCAP framing): each one was
a traceback or a wrong or misleading answer. Files are written by their format's own library.
"""

from __future__ import annotations

import errno
import json
import zlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from importers import load_session
from replay.cli import app
from replay.errors import ConfigError, SessionError
from tests.importers import writers as W

runner = CliRunner()


def _one_line_error(res, code: int) -> str:
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("asreplay: error:")]
    assert len(lines) == 1, res.output
    return lines[0]


def test_a_flipped_byte_in_a_compressed_mat_file_is_an_input_error(tmp_path: Path) -> None:
    """99 of 128 flips gave a zlib.error traceback."""
    from scipy.io import savemat

    path = tmp_path / "s.mat"
    savemat(path, W.canonical_columns(1.0), do_compression=True)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x40  # inside a compressed element
    bad = tmp_path / "bad.mat"
    bad.write_bytes(bytes(data))
    with pytest.raises(zlib.error):  # what scipy itself raises on it
        from scipy.io import loadmat

        loadmat(bad)
    with pytest.raises(SessionError, match=r"bad\.mat: unreadable MAT file: error"):
        load_session(bad)
    out = tmp_path / "o.parquet"
    _one_line_error(runner.invoke(app, ["import", str(bad), "--out", str(out)]), 3)
    assert not out.exists()


def test_a_clock_time_column_in_csv_is_an_input_error(tmp_path: Path) -> None:
    cols = W.canonical_columns(1.0)
    path = W.write_csv(tmp_path / "clock.csv", cols)
    lines = path.read_text().splitlines()
    rows = [lines[0]] + [
        f"00:00:{i / 200:06.3f}," + ln.split(",", 1)[1] for i, ln in enumerate(lines[1:])
    ]
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(SessionError, match=r"time column 't' is not numeric.*'00:00:00\.000'"):
        load_session(path)


def test_a_string_time_column_in_parquet_is_an_input_error(tmp_path: Path) -> None:
    cols = W.canonical_columns(1.0)
    table = pa.table({**cols, "t": pa.array([f"{x:.3f}s" for x in cols["t"]])})
    path = tmp_path / "strt.parquet"
    pq.write_table(table, path)
    with pytest.raises(SessionError, match=r"time column 't' is not numeric"):
        load_session(path)


def test_a_200_kb_csv_cell_is_an_input_error(tmp_path: Path) -> None:
    path = W.write_csv(tmp_path / "big.csv", W.canonical_columns(1.0))
    lines = path.read_text().splitlines()
    lines[1] = lines[1] + "x" * 200_000
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(SessionError, match=r"big\.csv"):
        load_session(path)


def test_two_parquet_columns_of_one_name_are_read_as_name_and_name_2(tmp_path: Path) -> None:
    cols = W.canonical_columns(1.0)
    names = [*cols, "chassis_ay"]
    arrays = [pa.array(v) for v in cols.values()] + [pa.array(-cols["chassis_ay"])]
    path = tmp_path / "dup.parquet"
    pq.write_table(pa.Table.from_arrays(arrays, names=names), path)
    from importers.parquet_file import ParquetReader

    reader = ParquetReader(path)
    got = {c.name for c in reader.channels()}
    assert {"chassis_ay", "chassis_ay#2"} <= got
    raw = reader.read(["chassis_ay#2"])["chassis_ay#2"]
    np.testing.assert_array_equal(raw.values, -cols["chassis_ay"])
    with pytest.warns(UserWarning, match="chassis_ay#2"):
        load_session(path)


def test_json_true_is_not_read_as_one(tmp_path: Path) -> None:
    """A boolean where the lateral acceleration belongs was read as 1.0 m/s^2."""

    def flag(topic, i, msg):
        if topic == "/vehicle/state" and i == 100:
            msg["linear_acceleration"]["y"] = True
        return msg

    path = W.write_demo_mcap(tmp_path / "bool.mcap", duration_s=1.0, mutate=flag)
    with pytest.raises(SessionError, match=r"chassis_ay .*value nan at sample 100"):
        load_session(path)


def test_a_full_disk_on_import_is_exit_4_and_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    src = W.write_parquet(tmp_path / "in.parquet", W.canonical_columns(1.0))
    import importers.load as load_module

    def full(table, path):
        with open(path, "wb") as fh:
            fh.write(b"PAR1")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(load_module, "write_table", full)
    out = tmp_path / "out" / "s.parquet"
    line = _one_line_error(runner.invoke(app, ["import", str(src), "--out", str(out)]), 4)
    assert "No space left on device" in line
    assert not out.exists() and list(out.parent.iterdir()) == []


def test_an_absurd_rate_is_a_configuration_error_before_any_allocation(tmp_path: Path) -> None:
    """`import --rate 1e9` asked numpy for 224 GiB."""
    src = W.write_parquet(tmp_path / "in.parquet", W.canonical_columns(1.0))
    with pytest.raises(ConfigError, match=r"rate_hz = 1e\+09 Hz .*--rate"):
        load_session(src, rate_hz=1e9)
    out = tmp_path / "o.parquet"
    line = _one_line_error(
        runner.invoke(app, ["import", str(src), "--out", str(out), "--rate", "1e9"]), 2
    )
    assert "memory budget" in line and not out.exists()


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    from replay.pipeline import run_session

    src = W.write_parquet(tmp_path_factory.mktemp("rf") / "in.parquet", W.canonical_columns(3.0))
    out = src.parent / "run"
    run_session(src, out, schemes=["actual"])
    return out


@pytest.mark.parametrize("damage", ["truncated_parquet", "run_json_not_json"])
def test_a_damaged_run_folder_is_a_one_line_input_error(
    tmp_path: Path, run_folder: Path, damage: str
) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(run_folder, run)
    if damage == "truncated_parquet":
        part = run / "models.parquet"
        part.write_bytes(part.read_bytes()[:1000])
    else:
        (run / "run.json").write_text('{"versions": ')
    line = _one_line_error(
        runner.invoke(app, ["report", str(run), "-o", str(tmp_path / "r.html")]), 3
    )
    assert ("models.parquet" in line) if damage == "truncated_parquet" else ("run.json" in line)
    assert not (tmp_path / "r.html").exists()


def test_a_time_constant_that_overflows_is_a_configuration_error(tmp_path: Path) -> None:
    """tau_lp = 1e-300 ended as a NaN in pc (exit 3) instead of naming the key."""
    from replay.config import load_config

    cfg = tmp_path / "c.toml"
    cfg.write_text("[filters]\ntau_lp = 1e-300\n")
    with pytest.raises(ConfigError, match=r"\[filters\]\.tau_lp"):
        load_config(cfg)


def test_schemes_naming_no_scheme_is_a_usage_error(tmp_path: Path) -> None:
    src = W.write_parquet(tmp_path / "in.parquet", W.canonical_columns(1.0))
    out = tmp_path / "run"
    line = _one_line_error(
        runner.invoke(app, ["run", str(src), "--out", str(out), "--schemes", ",,", "-q"]), 2
    )
    assert "names no scheme" in line and not out.exists()


def test_an_unexpected_exception_is_one_line_without_debug(tmp_path: Path, monkeypatch) -> None:
    import replay.commands as commands

    def boom(*a, **k):
        raise RuntimeError("kaboom\nsecond line")

    from replay import cli

    monkeypatch.setattr(commands, "import_to_parquet", boom)
    monkeypatch.setitem(cli._DEBUG, "on", False)
    args = ["import", "x.mcap", "--out", str(tmp_path / "o.parquet")]
    line = _one_line_error(runner.invoke(app, args), 1)
    assert "unexpected RuntimeError: kaboom (a bug" in line and "--debug" in line
    res = runner.invoke(app, ["--debug", *args])
    assert isinstance(res.exception, RuntimeError)


def test_a_run_json_that_is_valid_json_but_not_an_object(tmp_path: Path, run_folder) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(run_folder, run)
    (run / "run.json").write_text(json.dumps([1, 2]))
    _one_line_error(runner.invoke(app, ["report", str(run), "-o", str(tmp_path / "r.html")]), 3)
