"""benchmarks/compare_runs.py: the byte-identity check of two run folders finds what differs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pyarrow as pa

from replay.atomic import write_table

_SPEC = importlib.util.spec_from_file_location(
    "compare_runs", Path(__file__).resolve().parents[1] / "benchmarks" / "compare_runs.py"
)
assert _SPEC is not None and _SPEC.loader is not None
compare_runs = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(compare_runs)


def _folder(root: Path, name: str, y: np.ndarray, solve: np.ndarray, meta: bytes) -> Path:
    folder = root / name
    (folder / "schemes").mkdir(parents=True)
    table = pa.table({"t": np.arange(y.size, dtype=float), "y": y, "solve_time_s": solve})
    write_table(
        table.replace_schema_metadata({b"mpc_solve_stats": meta}), folder / "schemes" / "a.parquet"
    )
    write_table(pa.table({"t": np.arange(3.0)}), folder / "models.parquet")
    return folder


def test_identical_apart_from_solve_times(tmp_path):
    y = np.array([1.0, np.nan, 3.0])
    a = _folder(tmp_path, "a", y, np.array([1e-5, np.nan, 2e-5]), b'{"p99": 1}')
    b = _folder(tmp_path, "b", y.copy(), np.array([3e-5, np.nan, 9e-5]), b'{"p99": 7}')
    assert (a / "schemes" / "a.parquet").read_bytes() != (b / "schemes" / "a.parquet").read_bytes()
    assert compare_runs.compare_run_folders(a, b) == []
    assert compare_runs.main([str(a), str(b)]) == 0


def test_one_ulp_and_a_missing_file_are_found(tmp_path):
    y = np.array([1.0, 2.0, 3.0])
    a = _folder(tmp_path, "a", y, np.zeros(3), b"{}")
    b = _folder(tmp_path, "b", np.array([1.0, np.nextafter(2.0, 3.0), 3.0]), np.zeros(3), b"{}")
    (a / "turns.parquet").write_bytes((a / "models.parquet").read_bytes())
    problems = compare_runs.compare_run_folders(a, b)
    assert "schemes/a.parquet: column 'y' differs (first at row 1)" in problems
    assert "turns.parquet: missing in " + str(b) in problems
    assert compare_runs.main([str(a), str(b)]) == 1
