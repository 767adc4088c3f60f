"""Benchmark of the reports: turn detection, metrics, HTML size and opening time for one hour.

Run: ``.venv/bin/python benchmarks/bench_reports.py [--run-dir DIR] [--baseline REF]``
(writes only to a temp dir, then ``benchmarks/reports.md``). The one-hour session of the
first part is the closed-form opening of the report tests, lapped 120 times (480 turns), at
1 kHz for the detector and 200 Hz with three schemes for the metrics and the page (the page
size depends on the points per trace, not on the rate).

The second part is ``asreplay report`` and ``asreplay compare`` of a one-hour run folder with
every scheme (issue #12: ``report`` <= 3 s), each in a child process, this version side by
side with ``--baseline`` (a git ref, extracted with ``git archive``; default the main before
the report work), alternating, the best of two after a warm-up run of each (the warm-up also
writes the bytecode caches, as a user's first run does). ``--run-dir`` reuses a one-hour run
folder; without it one is made (``asreplay synth --track lap --seed 1 --duration 3600`` then
``asreplay run``: about 10 minutes). The two versions' pages are compared byte for byte
(the generation time aside).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import re
import subprocess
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


BASELINE = "0d06ab0"  # main before the report view model and its speed work


def _extract(ref: str, dest: Path) -> Path:
    """The tree of git ``ref`` in ``dest`` (no worktree registered in the repository)."""
    dest.mkdir(parents=True)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", ref], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def _child(root: Path, *args: str) -> tuple[float, float, float, int]:
    """``asreplay ARGS`` of the source tree ``root``: (wall, user, sys [s], peak RSS [bytes])."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as a user's Python: compiled once, then cached
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "replay.cli", *args], cwd=root, env=env, stdout=subprocess.DEVNULL
    )
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status):
        raise SystemExit(f"asreplay {' '.join(args)} ({root}): exit {status}")
    return wall, ru.ru_utime, ru.ru_stime, ru.ru_maxrss * 1024


def _page_text(path: Path) -> str:
    return re.sub(r"generated \d{4}-\d\d-\d\d \d\d:\d\d UTC", "generated -", path.read_text())


def _make_hour_run(tmp: Path) -> Path:
    mcap, run_dir = tmp / "hour.mcap", tmp / "hour.asreplay"
    for args in (
        ["synth", "--track", "lap", "--seed", "1", "--duration", "3600", "-o", str(mcap)],
        ["run", str(mcap), "--out", str(run_dir), "--quiet"],
    ):
        _child(ROOT, *args)
    return run_dir


def hour_run_reports(run_dir: Path | None, baseline: str) -> tuple[list[tuple[str, ...]], str]:
    """``report`` and ``compare`` of a one-hour run folder: this version against ``baseline``."""
    rows: list[tuple[str, ...]] = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        run_dir = run_dir or _make_hour_run(tmp)
        old = _extract(baseline, tmp / "baseline")
        load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
        cases = {
            "`asreplay report` (1 h, every scheme)": ("report", str(run_dir), "-o"),
            "`asreplay compare` (the 1 h run with itself)": (
                "compare", str(run_dir), str(run_dir), "-o",
            ),
            "CLI start (`asreplay report --help`)": ("report", "--help"),
        }  # fmt: skip
        for what, args in cases.items():
            best: dict[str, tuple[float, float, float, int]] = {}
            pages: dict[str, Path] = {}
            for rep in range(3):  # the first of each is the warm-up
                for label, root in (("baseline", old), ("this", ROOT)):
                    out = tmp / f"{label}.html"
                    full = (*args, str(out)) if args[-1] == "-o" else args
                    fig = _child(root, *full)
                    if rep and (label not in best or fig[0] < best[label][0]):
                        best[label] = fig
                    pages[label] = out
            same = ""
            if args[-1] == "-o":
                equal = _page_text(pages["baseline"]) == _page_text(pages["this"])
                same = "identical" if equal else "**differ**"
            b, n = best["baseline"], best["this"]
            rows.append(
                (
                    what,
                    f"{b[0]:.2f} s ({b[1]:.2f} + {b[2]:.2f} CPU), {b[3] / 1e9:.2f} GB",
                    f"{n[0]:.2f} s ({n[1]:.2f} + {n[2]:.2f} CPU), {n[3] / 1e9:.2f} GB",
                    f"{b[0] / n[0]:.1f}x",
                    same,
                )
            )
    return rows, load


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", type=Path, help="a one-hour run folder to reuse")
    parser.add_argument("--baseline", default=BASELINE, help="git ref to compare with")
    parser.add_argument(
        "--hour-only", action="store_true", help="only the one-hour run folder part"
    )
    opts = parser.parse_args()
    hour_rows, hour_load = hour_run_reports(opts.run_dir, opts.baseline)
    if opts.hour_only:
        for r in hour_rows:
            print(" | ".join(r))
        _write_md([], hour_rows, hour_load, opts.baseline, keep_first=True)
        return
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
    print("\n".join(f"{a:<{width}}  {b}" for a, b in rows))
    for r in hour_rows:
        print(" | ".join(r))
    _write_md(rows, hour_rows, hour_load, opts.baseline)


def _write_md(
    rows: list[tuple[str, str]],
    hour_rows: list[tuple[str, ...]],
    hour_load: str,
    baseline: str,
    keep_first: bool = False,
) -> None:
    path = ROOT / "benchmarks" / "reports.md"
    stamp = (
        f"{_dt.datetime.now(_dt.UTC):%Y-%m-%d %H:%M} UTC, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores (shared), "
        f"Python {platform.python_version()}"
    )
    if keep_first and path.exists() and "## One-hour run folder" in path.read_text():
        first = path.read_text().split("## One-hour run folder")[0].rstrip().splitlines()
    elif keep_first and path.exists():
        first = path.read_text().rstrip().splitlines()
    else:
        first = [
            "# Reports benchmark",
            "",
            f"`benchmarks/bench_reports.py`, {stamp}.",
            "",
            "| what | measured |",
            "|---|---|",
            *[f"| {a} | {b} |" for a, b in rows],
            "",
            "Times are the best of 2-3 runs on a machine shared with other jobs.",
        ]
    md = [
        *first,
        "",
        "## One-hour run folder: `report` and `compare` (issue #12)",
        "",
        f"{stamp}; load average before: {hour_load}. Each command in a child process, "
        f"baseline `{baseline}` and this version alternating, best of two after a warm-up. "
        "Figures: wall (user + system CPU), peak RSS. Floor: `report` <= 3 s.",
        "",
        "| what | baseline | this version | speed-up | pages |",
        "|---|---:|---:|---:|---|",
        *[f"| {' | '.join(r)} |" for r in hour_rows],
        "",
    ]
    path.write_text("\n".join(md))


if __name__ == "__main__":
    main()
