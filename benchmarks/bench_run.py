"""Benchmark of ``asreplay run`` on a one-hour, 1 kHz session with every scheme (MPC included).

Floor (issue #4): under 60 s wall time and under 4 GB peak memory on the 2-core machine, with
the MPC at its default settings (5 ms steps: 720 k control steps in an hour).

The session is built in memory (a deterministic sequence of turns of random strength and
side, a platform that gives a delayed, scaled part of it plus tilt and noise) and written as a
canonical Parquet file in a temporary folder, so the run goes through the real pipeline:
import, models, every scheme with its evaluation, turns, metrics and the atomic write. With
``--source synth`` the demo synthesizer's MCAP (``importers.synth``) is used instead.

Usage::

    .venv/bin/python benchmarks/bench_run.py            # one hour, writes benchmarks/run.md
    .venv/bin/python benchmarks/bench_run.py --minutes 5 --no-write
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from importers.schema import make_session  # noqa: E402
from replay.results import write_table  # noqa: E402

G = 9.81


def synthetic_session(duration_s: float, rate_hz: float = 1000.0, seed: int = 0):
    """Turns every ~6 s, random side and strength (0.3-1.2 g), 7 Hz road noise, platform lag."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    period = 6.0
    k = np.floor(t / period).astype(np.int64)
    nturn = int(k[-1]) + 1
    amp = rng.uniform(0.3, 1.2, nturn) * rng.choice([-1.0, 1.0], nturn) * G
    phase = (t - k * period) / period
    shape = np.sin(np.pi * np.clip((phase - 0.1) / 0.7, 0.0, 1.0)) ** 2
    ay = amp[k] * shape + 0.3 * np.sin(2 * np.pi * 7.0 * t)
    ax = -2.0 * np.abs(amp[k]) / G * np.sin(np.pi * np.clip(phase / 0.2, 0, 1))
    lag = int(0.12 * rate_hz)
    ay_cu = np.concatenate([np.zeros(lag), 0.35 * ay[:-lag]]) + 0.3 * rng.standard_normal(n)
    z = np.zeros(n)
    cols = {
        "t": t,
        "chassis_ax": ax,
        "chassis_ay": ay,
        "chassis_az": 0.4 * np.sin(2 * np.pi * 2.0 * t),
        "chassis_roll": -0.003 * ay,
        "chassis_pitch": z,
        "cueing_ax": 0.3 * ax,
        "cueing_ay": ay_cu,
        "cueing_az": z,
        "cueing_roll": 0.04 * np.sin(2 * np.pi * 0.15 * t),
        "cueing_pitch": z,
        "chassis_speed": 30.0 + 5.0 * np.sin(2 * np.pi * t / 60.0),
    }
    return make_session(cols, {"source": f"benchmarks/bench_run.py synthetic {duration_s:.0f} s"})


def _cli(args: list[str]) -> float:
    """Run ``asreplay ARGS`` as a child process; its wall time [s]."""
    exe = Path(sys.executable).with_name("asreplay")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "replay.cli"]
    t0 = time.perf_counter()
    subprocess.run([*cmd, *args], check=True, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="session length [min]")
    ap.add_argument("--source", choices=("memory", "synth"), default="memory")
    ap.add_argument("--no-write", action="store_true", help="do not update benchmarks/run.md")
    args = ap.parse_args()

    from schemes.registry import SCHEME_IDS

    duration = args.minutes * 60.0
    with tempfile.TemporaryDirectory(prefix="asreplay-bench-run-") as tmp:
        tmpd = Path(tmp)
        t0 = time.perf_counter()
        if args.source == "synth":
            from importers.synth import write_demo_session

            src = write_demo_session(tmpd / "bench.mcap", track="lap", seed=0, duration_s=duration)
        else:
            src = tmpd / "bench.parquet"
            write_table(synthetic_session(duration).table, src)
        print(f"input written in {time.perf_counter() - t0:.1f} s")
        size_mb = Path(src).stat().st_size / 1e6
        # warm-up on 10 s: numba's on-disk caches are compiled, as on a user's second run
        warm = tmpd / "warm.parquet"
        write_table(synthetic_session(10.0).table, warm)
        _cli(["run", str(warm), "--out", str(tmpd / "warm-run"), "--quiet"])
        rss_warm = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024 / 1e9

        load_before = os.getloadavg()[0]
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall = _cli(["run", str(src), "--out", str(tmpd / "run"), "--quiet"])
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        # the largest child's peak: the one-hour run (the warm-up peaks far lower)
        rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024 / 1e9
        info = json.loads((tmpd / "run" / "run.json").read_text())
        out_mb = sum(p.stat().st_size for p in (tmpd / "run").rglob("*") if p.is_file()) / 1e6

    timings = info["timings_s"]
    n = info["session"]["samples"]
    mpc = info["summary"].get("model_mpc", {}).get("solve_time", {})
    rss_stage = info.get("peak_rss_mb", {})

    def order(key: str) -> tuple[int, str]:
        head = ["import", "models"]
        tail = ["schemes", "scheme.model_mpc", "turns", "metrics"]
        if key in head:
            return head.index(key), key
        if key in tail:
            return 100 + tail.index(key), key
        return 50, key

    rows = [
        (k, v, rss_stage.get(k, float("nan")) / 1e3)
        for k, v in sorted(timings.items(), key=lambda kv: order(kv[0]))
        if k != "total"
    ]
    rest = wall - timings.get("total", 0.0) - timings.get("import", 0.0)
    rows.append(("rest: interpreter start, imports, write", rest, float("nan")))
    print(
        f"session: {duration:.0f} s at 1 kHz = {n} samples ({args.source}, {size_mb:.0f} MB input)"
    )
    print(f"{'stage':<40} {'time [s]':>10} {'peak RSS after [GB]':>20}")
    for k, v, r in rows:
        print(f"{k:<40} {v:>10.2f} {r:>20.2f}")
    print(f"{'asreplay run (process wall)':<40} {wall:>10.2f}")
    print(f"CPU time of the run (user + sys): {cpu:.1f} s")
    print(f"peak RSS {rss:.2f} GB (warm-up run: {rss_warm:.2f} GB); output {out_mb:.0f} MB")
    if mpc:
        print(
            f"MPC: {mpc.get('count', 0)} control steps, solve median {mpc['median_s'] * 1e6:.2f} us, "
            f"p99 {mpc['p99_s'] * 1e6:.2f} us, max {mpc['max_s'] * 1e6:.1f} us"
        )
    ok = wall < 60.0 and rss < 4.0
    print(f"load average before the run: {load_before:.1f}")
    print("floor (< 60 s, < 4 GB):", "MET" if ok else "NOT MET")

    if not args.no_write:
        lines = [
            "# `asreplay run` benchmark (benchmarks/bench_run.py)",
            "",
            f"Measured {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')} on "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
            f"load average before the run {load_before:.1f} (the machine is shared with other "
            "work: figures are an upper bound).",
            "",
            f"Command: `asreplay run SESSION --out DIR --quiet` in a child process. Session: "
            f"{duration:.0f} s at 1 kHz ({n} samples; "
            + (
                "in-memory generator written as canonical Parquet"
                if args.source == "memory"
                else "importers.synth MCAP"
            )
            + f", {size_mb:.0f} MB), every scheme: {', '.join(SCHEME_IDS)}; MPC at its defaults "
            f"({mpc.get('count', 0)} control steps). Numba caches warm (a 10 s run first).",
            "",
            "Floor: < 60 s wall, < 4 GB peak RSS. "
            f"**Result: {wall:.1f} s, {rss:.2f} GB peak RSS: {'met' if ok else 'NOT met'}.**",
            "",
            "| stage (run.json) | time [s] | process peak RSS after it [GB] |",
            "|---|---:|---:|",
            *(f"| {k} | {v:.2f} | {r:.2f} |" for k, v, r in rows),
            f"| **asreplay run, process wall** | **{wall:.2f}** | **{rss:.2f}** |",
            "",
            f"CPU time of the run (user + sys, all threads): {cpu:.1f} s: the load-independent "
            "figure; on an idle machine the wall time is at most this (threads overlap parts).",
            "",
            f"Output folder: {out_mb:.0f} MB (zstd Parquet).",
        ]
        if mpc:
            lines += [
                "",
                f"MPC per-step solve time: median {mpc['median_s'] * 1e6:.2f} us, p99 "
                f"{mpc['p99_s'] * 1e6:.2f} us, max {mpc['max_s'] * 1e6:.1f} us (5 ms budget).",
            ]
        lines += [
            "",
            "`scheme.<id>` includes the common-ground evaluation of that scheme (valve lag, bladder",
            "forward model, tactile high-pass); the schemes other than the MPC run on two threads,",
            "so their own times overlap and `schemes` is that stage's wall time; the MPC runs",
            "alone (its solve times are measured). `import` includes the SHA-256 of the input",
            "(computed beside it); `write` is the atomic write of every Parquet file and run.json",
            "(not in run.json itself: it is measured while run.json is written). The process wall",
            "time also counts the interpreter start and module imports.",
        ]
        (ROOT / "benchmarks" / "run.md").write_text("\n".join(lines) + "\n")
        print("wrote benchmarks/run.md")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
