"""`asreplay export`: a run folder as plain Parquet, every column as load_run returns it.

The check reads the exported files with plain ``pyarrow.parquet`` (what pandas, polars and
DuckDB use), not with asreplay's reader, and compares them bit for bit with ``load_run``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from replay import pipeline
from replay.results import load_run, write_run
from replay.storage import DERIVED_KEY
from tests.replay.turn_session import left_turn_session


def _session():
    return left_turn_session(6.0, 1, turn_end_s=5.0, peak_g=0.7, source="test_export")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export") / "run"
    write_run(pipeline.run_results(_session(), threads=1), out)
    return out


def _same_bits(a: pa.Table, b: pa.Table) -> list[str]:
    bad = []
    for name in a.column_names:
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        same = (
            x.view(np.uint64).tolist() == y.view(np.uint64).tolist()
            if x.dtype == np.float64 and y.dtype == np.float64
            else np.array_equal(x, y)
        )
        if not same:
            bad.append(name)
    return bad


def test_export_holds_every_column_of_load_run_bit_for_bit(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "plain"
    proc = subprocess.run(
        [sys.executable, "-m", "replay.cli", "export", str(run_dir), "-o", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    run = load_run(run_dir)
    expected = {"session.parquet": run.session.table, "models.parquet": run.models}
    expected |= {f"schemes/{sid}.parquet": tb for sid, tb in run.schemes.items()}
    assert run.turns is not None
    expected["turns.parquet"] = run.turns
    written = sorted(str(p.relative_to(out)) for p in out.rglob("*.parquet"))
    assert written == sorted(expected)
    for name, table in expected.items():
        plain = pq.read_table(out / name)
        assert plain.column_names == table.column_names, name
        assert not any(c.startswith("~") for c in plain.column_names), name
        assert DERIVED_KEY not in (plain.schema.metadata or {}), name
        assert _same_bits(table, plain) == [], name
    # the run folder's scheme files lack columns the export has (they are rebuilt on reading)
    stored = pq.read_schema(run_dir / "schemes" / "actual.parquet").names
    assert "p0_delivered" not in stored and "p0_delivered" in run.schemes["actual"].column_names


def test_export_refuses_an_existing_folder_and_a_non_run(run_dir: Path, tmp_path: Path) -> None:
    existing = tmp_path / "there"
    existing.mkdir()
    (existing / "mine.txt").write_text("keep")
    for src, dst, code, words in (
        (run_dir, existing, 4, "exists already"),
        (tmp_path, tmp_path / "new", 3, "not a run folder"),
        (run_dir, run_dir / "inside", 4, "inside the run folder"),
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "replay.cli", "export", str(src), "-o", str(dst)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == code, (src, dst, proc.stderr)
        assert words in proc.stderr
    assert (existing / "mine.txt").read_text() == "keep"
    assert not (run_dir / "inside").exists()
