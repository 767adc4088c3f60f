"""Compare two run folders value by value: the same float64 bits whatever their layouts.

Made to check the run-folder layout 2 (``replay.storage``) against folders the previous layout
wrote for the same input: every table the run holds (session, models, each scheme, turns) must
have the same columns in the same order with bit-identical values. The MPC's measured solve
times (``solve_time_s``, and the turn metrics computed from them) differ run to run and are
compared by where they are finite only. Schema metadata must match too (the MPC's
measured solve statistics and the session file's path aside).

Usage::

    .venv/bin/python benchmarks/check_layout.py OLD_RUN_DIR NEW_RUN_DIR

Exit code 0 when every value matches, 1 otherwise (each difference is printed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from replay.results import is_run_dir  # noqa: E402
from replay.storage import read_stored_run  # noqa: E402

MEASURED = {"solve_time_s"}
MEASURED_METRICS = {"solve_p99_s", "missed_deadlines"}
MEASURED_METADATA = {b"mpc_solve_stats"}


def _bits(col: pa.ChunkedArray) -> np.ndarray:
    values = col.to_numpy(zero_copy_only=False)
    if values.dtype == np.float64:
        return np.ascontiguousarray(values).view(np.uint64)
    return values


def compare_tables(label: str, old: pa.Table, new: pa.Table, measured: set[str]) -> list[str]:
    """Differences between two tables (empty when every column matches bit for bit)."""
    problems: list[str] = []
    if old.column_names != new.column_names:
        return [f"{label}: columns differ: {old.column_names} vs {new.column_names}"]
    if old.num_rows != new.num_rows:
        return [f"{label}: {old.num_rows} vs {new.num_rows} rows"]
    for name in old.column_names:
        a, b = old.column(name), new.column(name)
        if a.type != b.type:
            problems.append(f"{label}.{name}: type {a.type} vs {b.type}")
            continue
        if name in measured:
            fa = np.isfinite(a.to_numpy(zero_copy_only=False).astype(np.float64))
            fb = np.isfinite(b.to_numpy(zero_copy_only=False).astype(np.float64))
            if not np.array_equal(fa, fb):
                problems.append(f"{label}.{name}: finite at other samples")
            continue
        va, vb = _bits(a), _bits(b)
        same = a.equals(b) if va.dtype == object else bool(np.array_equal(va, vb))
        if not same:
            where = np.flatnonzero(va != vb) if va.dtype != object else np.array([-1])
            problems.append(
                f"{label}.{name}: {where.size} value(s) differ, first at row {int(where[0])}"
            )
    return problems


def _comparable(key: bytes, value: bytes) -> object:
    """A schema-metadata value as compared: measured values and the input's path left out."""
    if key in MEASURED_METADATA:
        return "(measured)"
    if key == b"asreplay":  # the session's metadata: the same input may sit at another path
        meta = json.loads(value)
        meta.pop("source", None)
        return meta
    return value


def compare_run_dirs(old_dir: Path, new_dir: Path) -> tuple[list[str], int]:
    """Every difference between two run folders, table by table (one table in memory at a time).

    Returns
    -------
    problems : list of str
        Empty when every value matches.
    columns : int
        Columns compared.
    """
    problems: list[str] = []
    ids = [sorted(p.stem for p in (d / "schemes").glob("*.parquet")) for d in (old_dir, new_dir)]
    if ids[0] != ids[1]:
        problems.append(f"schemes differ: {ids[0]} vs {ids[1]}")
    keys = ["session", "models", *(f"schemes/{sid}" for sid in ids[0] if sid in ids[1])]
    columns = 0
    for key in keys:
        old = read_stored_run(old_dir, [key])[key]
        new = read_stored_run(new_dir, [key])[key]
        columns += old.num_columns
        measured = MEASURED if key.startswith("schemes/") else set()
        problems += compare_tables(key, old, new, measured)
        meta = [
            {k: _comparable(k, v) for k, v in m.items()}
            for m in (old.schema.metadata or {}, new.schema.metadata or {})
        ]
        if meta[0] != meta[1]:
            problems.append(f"{key}: schema metadata differs")
        del old, new
    turns = [d / "turns.parquet" for d in (old_dir, new_dir)]
    if all(p.exists() for p in turns):
        problems += compare_tables(
            "turns", pq.read_table(turns[0]), pq.read_table(turns[1]), MEASURED_METRICS
        )
    elif any(p.exists() for p in turns):
        problems.append("turns.parquet in only one of the folders")
    return problems, columns


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path, help="run folder of the previous layout (or any)")
    ap.add_argument("new", type=Path, help="run folder to check against it")
    args = ap.parse_args()
    for d in (args.old, args.new):
        if not is_run_dir(d):
            print(f"{d}: not a run folder")
            return 2
    problems, columns = compare_run_dirs(args.old, args.new)
    for line in problems:
        print(line)
    print(
        f"{args.old} vs {args.new}: {columns} columns compared: "
        + ("identical" if not problems else "DIFFERENT")
    )
    return 0 if not problems else 1


if __name__ == "__main__":
    raise SystemExit(main())
