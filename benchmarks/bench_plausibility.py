"""Benchmark: the plausibility gate (``importers.plausibility.check_session``) on an hour.

One hour at 1 kHz (3.6 M samples, the ten required channels plus yaw rate, analytic signals
of a car and a platform), in this process:

* ``gate``: every check of the table (session means, 0.2 s moving means of every axis, angle
  and rate extremes, the per-channel file facts);
* the reference, side by side: one pass of ``numpy.mean`` and ``numpy.abs(x).max()`` over the
  same eleven columns, the least any range check must read.

Run: ``.venv/bin/python benchmarks/bench_plausibility.py [--minutes 60]``; writes
benchmarks/plausibility.md with the date and the load.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from importers.plausibility import check_session  # noqa: E402
from importers.schema import make_session  # noqa: E402


def _session(minutes: float):  # noqa: ANN202
    t = np.arange(int(minutes * 60_000) + 1) / 1000.0
    cols = {"t": t}
    for w, k in (("chassis", 1.0), ("cueing", 0.2)):
        cols[f"{w}_ax"] = k * 3.0 * np.sin(2 * np.pi * 0.05 * t)
        cols[f"{w}_ay"] = k * 8.0 * np.sin(2 * np.pi * 0.1 * t)
        cols[f"{w}_az"] = k * 0.5 * np.sin(2 * np.pi * 1.3 * t)
        cols[f"{w}_roll"] = k * 0.05 * np.sin(2 * np.pi * 0.1 * t)
        cols[f"{w}_pitch"] = k * 0.02 * np.sin(2 * np.pi * 0.05 * t)
    cols["chassis_yaw_rate"] = 0.3 * np.sin(2 * np.pi * 0.1 * t)
    return make_session(cols, {"channels": {}, "raw": {}})


def _best(fn, repeat: int = 3) -> float:  # noqa: ANN001
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=60.0)
    args = ap.parse_args()
    s = _session(args.minutes)
    names = [c for c in s.table.column_names if c != "t"]
    arrays = [s.column(c) for c in names]

    def reference() -> None:
        for x in arrays:
            np.mean(x)
            np.abs(x).max()

    gate = _best(lambda: check_session(s))
    ref = _best(reference)
    loadavg = Path("/proc/loadavg")
    load = loadavg.read_text().split()[:3] if loadavg.exists() else []
    n = s.table.num_rows
    text = f"""# Plausibility gate

Measured {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC, load average {" ".join(load)} on
{os.cpu_count()} cores (shared: treat times as upper bounds; the ratio is measured side by side).
`.venv/bin/python benchmarks/bench_plausibility.py --minutes {args.minutes:g}`.

| what | samples | best of 3 |
|---|---|---|
| `check_session`, every check | {n:,} x {len(names)} channels | {gate:.3f} s |
| reference: `numpy.mean` + `abs().max()` per channel | same | {ref:.3f} s |
| ratio | | {gate / ref:.1f}x |

The gate costs {gate:.2f} s on {args.minutes:g} min of 1 kHz session, a small share of
importing it and running the schemes on it (`benchmarks/import.md`, `benchmarks/run.md`).
"""
    (ROOT / "benchmarks" / "plausibility.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
