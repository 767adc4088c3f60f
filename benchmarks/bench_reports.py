"""Benchmark of the reports: turn detection, metrics, HTML size and opening time for one hour.

Run: ``.venv/bin/python benchmarks/bench_reports.py`` (about a minute; writes only to a temp
dir, then ``benchmarks/reports.md``). The one-hour session is the closed-form opening of the
report tests, lapped 120 times (480 turns), at 1 kHz for the detector and 200 Hz with three
schemes for the metrics and the page (the page size depends on the points per trace, not on
the rate).
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "reports"))

from reports_fixtures import OPENING, make_run, profile  # noqa: E402

from reports.html import minmax_downsample, write_session_report  # noqa: E402
from reports.metrics import turn_metrics  # noqa: E402
from reports.turns import detect_turns, session_turns  # noqa: E402


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def naive_minmax(t: np.ndarray, y: np.ndarray, max_points: int) -> np.ndarray:
    """The straightforward reference: a Python loop over buckets."""
    buckets = max_points // 2
    size = -(-t.size // buckets)
    out = []
    for k in range(0, t.size, size):
        chunk = y[k : k + size]
        i, j = int(np.argmin(chunk)), int(np.argmax(chunk))
        out += [chunk[i], chunk[j]] if i <= j else [chunk[j], chunk[i]]
    return np.asarray(out)


def main() -> None:
    rows: list[tuple[str, str]] = []
    # 1. detector on one hour at 1 kHz
    t = np.arange(0.0, 3600.0, 1e-3)
    ay = profile(t % 30.0, OPENING) + 0.3 * np.random.default_rng(0).standard_normal(t.size)
    dist = (t % 30.0) * 40.0
    lap = (t // 30.0).astype(np.int64)
    n_turns = detect_turns(t, ay, dist, lap).num_rows
    dt = best_of(lambda: detect_turns(t, ay, dist, lap))
    rows.append(("detect_turns, 1 h at 1 kHz (3.6 M samples)", f"{dt:.2f} s, {n_turns} turns"))

    # 2. downsampling against the straightforward loop
    t_ds, (y_ds,) = minmax_downsample(t, [ay], 4000)
    ref = naive_minmax(t, ay, 4000)
    assert np.array_equal(y_ds, ref), "vectorised min/max differs from the loop"
    fast = best_of(lambda: minmax_downsample(t, [ay], 4000))
    slow = best_of(lambda: naive_minmax(t, ay, 4000), repeat=1)
    rows.append(
        (
            "min/max downsample 3.6 M -> 4000 points",
            f"{1e3 * fast:.1f} ms (loop: {1e3 * slow:.0f} ms), identical",
        )
    )

    # 3. metrics and page for one hour at 200 Hz, three schemes
    run = make_run(duration=30.0, laps=120, rate=200.0, noise=0.3)
    turns = session_turns(run.session)
    dm = best_of(lambda: turn_metrics(run, turns), repeat=2)
    metrics = turn_metrics(run, turns)
    rows.append(
        ("turn_metrics, 1 h, 480 turns x 4 schemes", f"{dm:.2f} s, {metrics.num_rows} rows")
    )
    run.turns = metrics
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.html"
        dr = best_of(lambda: write_session_report(run, path), repeat=2)
        size = path.stat().st_size
        rows.append(("write_session_report, 1 h", f"{dr:.2f} s, {size / 1e6:.2f} MB"))
        try:
            from browser import Browser, find_chromium

            exe = find_chromium()
            if exe:
                with Browser(exe, timeout=120) as b:
                    t0 = time.perf_counter()
                    b.open(path)
                    b.wait_for("window.asreplayReady === true")
                    rows.append(
                        (
                            "chromium: load + render the 1 h page",
                            f"{time.perf_counter() - t0:.2f} s",
                        )
                    )
                    assert b.errors == [], b.errors
        except ImportError:
            pass

    width = max(len(r[0]) for r in rows)
    table = "\n".join(f"{a:<{width}}  {b}" for a, b in rows)
    print(table)
    md = [
        "# Reports benchmark",
        "",
        f"`benchmarks/bench_reports.py`, {_dt.datetime.now(_dt.UTC):%Y-%m-%d %H:%M} UTC, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores (shared), "
        f"Python {platform.python_version()}.",
        "",
        "| what | measured |",
        "|---|---|",
        *[f"| {a} | {b} |" for a, b in rows],
        "",
        "Times are the best of 2-3 runs on a machine shared with other jobs.",
        "",
    ]
    (ROOT / "benchmarks" / "reports.md").write_text("\n".join(md))


if __name__ == "__main__":
    main()
