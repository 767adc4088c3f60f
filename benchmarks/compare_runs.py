"""Compare the Parquet outputs of two run folders: byte-identical, MPC solve times aside.

A refactoring must not change a single result. This script checks it on real run folders (a
demo run and a one-hour session, say) made before and after a change::

    asreplay synth --track lap --seed 1 --duration 3600 -o /tmp/hour.mcap
    asreplay run /tmp/hour.mcap -o /tmp/before        # on the old code
    asreplay run /tmp/hour.mcap -o /tmp/after         # on the new code
    python benchmarks/compare_runs.py /tmp/before /tmp/after

Every ``*.parquet`` of the first folder must exist in the second. Files whose bytes are equal
pass at once; otherwise (the MPC's measured solve times differ run to run, and they sit in
the Parquet statistics and the ``mpc_solve_stats`` schema metadata) both tables are read and
compared column by column, bit for bit (NaN payloads included), with the columns of
:data:`TIMED_COLUMNS` and the ``mpc_solve_stats`` metadata left out; the schemas (names, types, other
metadata) must match too. Exit status 0: identical; 1: a difference (each one printed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

TIMED_COLUMNS = frozenset({"solve_time_s", "solve_p99_s", "missed_deadlines"})
"""Columns holding wall-clock measurements, different on every run: the MPC's per-step solve
times (``schemes/model_mpc.parquet``) and their per-turn p99 and missed 5 ms deadlines
(``turns.parquet``)."""

TIMED_METADATA = frozenset({b"mpc_solve_stats"})
"""Schema metadata keys holding wall-clock measurements."""


def _column_bits(column: pa.ChunkedArray) -> np.ndarray:
    """A column as an array whose equality means bit-identical values (floats as integers)."""
    values = column.to_numpy(zero_copy_only=False)
    if values.dtype.kind == "f":
        return np.ascontiguousarray(values).view(f"u{values.dtype.itemsize}")
    return values


def compare_tables(a: pa.Table, b: pa.Table, where: str) -> list[str]:
    """Differences between two tables, timed columns and metadata left out.

    Parameters
    ----------
    a, b : pa.Table
        The tables to compare.
    where : str
        Name used in the messages (the file's relative path).

    Returns
    -------
    list of str
        One message per difference; empty when the tables are identical.
    """
    problems: list[str] = []
    keep_a = [n for n in a.column_names if n not in TIMED_COLUMNS]
    keep_b = [n for n in b.column_names if n not in TIMED_COLUMNS]
    if keep_a != keep_b:
        return [f"{where}: columns differ: {keep_a} vs {keep_b}"]
    if a.num_rows != b.num_rows:
        return [f"{where}: {a.num_rows} rows vs {b.num_rows}"]
    meta_a = {k: v for k, v in (a.schema.metadata or {}).items() if k not in TIMED_METADATA}
    meta_b = {k: v for k, v in (b.schema.metadata or {}).items() if k not in TIMED_METADATA}
    if meta_a != meta_b:
        keys = sorted(set(meta_a) ^ set(meta_b) | {k for k in meta_a if meta_a[k] != meta_b.get(k)})
        problems.append(f"{where}: schema metadata differs at keys {keys}")
    for name in keep_a:
        ca, cb = a.column(name), b.column(name)
        if ca.type != cb.type:
            problems.append(f"{where}: column {name!r} type {ca.type} vs {cb.type}")
            continue
        if ca.null_count != cb.null_count or not ca.is_null().equals(cb.is_null()):
            problems.append(f"{where}: column {name!r} has nulls in different places")
            continue
        bits_a, bits_b = _column_bits(ca), _column_bits(cb)
        if bits_a.dtype == object:
            same = ca.equals(cb)
            first = -1
        else:
            diff = np.flatnonzero(bits_a != bits_b)
            same = diff.size == 0
            first = int(diff[0]) if diff.size else -1
        if not same:
            problems.append(f"{where}: column {name!r} differs (first at row {first})")
    return problems


def compare_run_folders(before: Path, after: Path) -> list[str]:
    """Differences between the Parquet files of two run folders (see the module docstring).

    Parameters
    ----------
    before, after : Path
        Run folders (or any folders of Parquet files).

    Returns
    -------
    list of str
        One message per difference; empty when every Parquet file is identical.
    """
    files = sorted(p.relative_to(before) for p in before.rglob("*.parquet"))
    if not files:
        return [f"{before}: no Parquet files"]
    problems: list[str] = []
    others = {p.relative_to(after) for p in after.rglob("*.parquet")}
    for extra in sorted(others - set(files)):
        problems.append(f"{extra}: only in {after}")
    for rel in files:
        pa_, pb = before / rel, after / rel
        if not pb.is_file():
            problems.append(f"{rel}: missing in {after}")
            continue
        if pa_.read_bytes() == pb.read_bytes():
            continue
        problems.extend(compare_tables(pq.read_table(pa_), pq.read_table(pb), str(rel)))
    return problems


def main(argv: list[str] | None = None) -> int:
    """Command line: ``compare_runs.py BEFORE AFTER``; exit 0 identical, 1 different."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path, help="run folder made by the old code")
    parser.add_argument("after", type=Path, help="run folder made by the new code")
    args = parser.parse_args(argv)
    for folder in (args.before, args.after):
        if not folder.is_dir():
            print(f"{folder}: not a folder", file=sys.stderr)
            return 2
    problems = compare_run_folders(args.before, args.after)
    for line in problems:
        print(line)
    n = len(list(args.before.rglob("*.parquet")))
    print(f"{n} Parquet files compared: " + ("identical" if not problems else "DIFFERENT"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
