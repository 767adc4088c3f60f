"""Compare two run folders value by value: the same float64 bits whatever their layouts.

Made to check the run-folder layout 2 (``replay.storage``) against folders the previous layout
wrote for the same input: every table the run holds (session, models, each scheme, turns) must
have the same columns in the same order with bit-identical values. The MPC's measured solve
times (``solve_time_s``, and the turn metrics computed from them) differ run to run and are
compared by where they are finite only.

Usage::

    .venv/bin/python benchmarks/check_layout.py OLD_RUN_DIR NEW_RUN_DIR

Exit code 0 when every value matches, 1 otherwise (each difference is printed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from replay.results import load_run  # noqa: E402

MEASURED = {"solve_time_s"}
MEASURED_METRICS = {"solve_p99_s", "missed_deadlines"}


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
        if va.dtype == object:
            same = a.equals(b)
        else:
            same = bool(np.array_equal(va, vb))
        if not same:
            where = np.flatnonzero(va != vb) if va.dtype != object else np.array([-1])
            problems.append(
                f"{label}.{name}: {where.size} value(s) differ, first at row {int(where[0])}"
            )
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path, help="run folder of the previous layout (or any)")
    ap.add_argument("new", type=Path, help="run folder to check against it")
    args = ap.parse_args()
    old, new = load_run(args.old), load_run(args.new)
    problems = compare_tables("session", old.session.table, new.session.table, set())
    problems += compare_tables("models", old.models, new.models, set())
    if list(old.schemes) != list(new.schemes):
        problems.append(f"schemes differ: {list(old.schemes)} vs {list(new.schemes)}")
    for sid in old.schemes:
        if sid in new.schemes:
            problems += compare_tables(
                f"schemes/{sid}", old.schemes[sid], new.schemes[sid], MEASURED
            )
    if old.turns is not None and new.turns is not None:
        problems += compare_tables("turns", old.turns, new.turns, MEASURED_METRICS)
    elif (old.turns is None) != (new.turns is None):
        problems.append("turns.parquet in only one of the folders")
    for line in problems:
        print(line)
    cols = old.models.num_columns + sum(t.num_columns for t in old.schemes.values())
    print(
        f"{args.old} vs {args.new}: {cols} model and scheme columns, "
        f"{old.models.num_rows} rows: " + ("identical" if not problems else "DIFFERENT")
    )
    return 0 if not problems else 1


if __name__ == "__main__":
    raise SystemExit(main())
