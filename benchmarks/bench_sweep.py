"""Benchmark of ``asreplay sweep`` on dask: scaling against one process, overhead per task.

Floors (issue #11), on this 2-core machine: a sweep of 32 points over two 10-minute sessions
takes at most 0.6× the time of running the same points one after another in one process; the
overhead per task is below 5 % of the task's own time.

Three runs of the same 33 points (32 grid points and the base configuration) × 2 sessions,
side by side in one invocation: (S) one process, :func:`replay.sweep.evaluate_point` in a loop;
(D1) ``run_sweep`` on a LocalCluster of 1 worker; (D2) of 2 workers. This process runs with one
BLAS/OpenMP thread, as dask's worker processes do. Every wall time covers
the whole command: importing the sessions, (the cluster's start,) every task, writing the
results (D: and the report). Overhead per task = (the tasks' wall time on D1 − the sessions'
scatter − the sum of the task times the worker measured) / tasks: what dispatching, returning
and landing a task adds to it; the fixed costs (cluster start and close, scatter, a worker's
first-task warm-up, assembly, report) are reported apart. The 64-core projection uses the
measured per-task time, the per-task overhead (counted as serial, the conservative case) and
the fixed costs.

The schemes are ``actual`` and ``model_feedforward`` (``--schemes`` to change): the baseline
and the feedforward scheme, whose tasks cost about what an average scheme's do; all seven
(the MPC's 600 k QP steps per session) would make the one-process reference alone take longer
than the 20 minutes the whole benchmark is given on a quiet machine.

Usage::

    .venv/bin/python benchmarks/bench_sweep.py                 # writes benchmarks/sweep.md
    .venv/bin/python benchmarks/bench_sweep.py --minutes 1 --no-write
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

# one BLAS/OpenMP thread in this process, as dask's worker processes have (its nanny sets these):
# S and D then compare the same single-threaded task code
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

SCHEMES = ["actual", "model_feedforward"]
GRID = (
    "[actual]\ntrunk_gain = { min = 0.4, max = 2.0, steps = 8 }\n"
    "trunk_exponent = [0.7, 0.8, 0.9, 1.0]\n"
)


def serial(paths: list[Path], grid: Path, schemes: list[str]) -> tuple[float, list[float]]:
    """The same tasks one after another in this process: wall [s] and each task's time [s]."""
    from replay.config import RunConfig
    from replay.param_space import apply_point, grid_points, load_grid
    from replay.sweep import evaluate_point, import_sessions

    t0 = time.perf_counter()
    base = RunConfig()
    points = grid_points(load_grid(grid, base))
    configs = [base] + [apply_point(base, p) for p in points]
    refs, sessions = import_sessions(paths, base, None, None)
    times = []
    for cfg in configs:
        for ref in refs:
            _, _, seconds = evaluate_point(sessions[ref.sha256], cfg, schemes)
            times.append(seconds)
    return time.perf_counter() - t0, times


def on_dask(
    paths: list[Path], grid: Path, out: Path, workers: int, schemes: list[str]
) -> tuple[float, dict]:
    from replay.sweep import run_sweep

    t0 = time.perf_counter()
    outcome = run_sweep(paths, grid, out, schemes=schemes, cluster="local", workers=workers)
    wall = time.perf_counter() - t0
    assert outcome.exit_code == 0, outcome.stats.failed
    info = json.loads((out / "sweep.json").read_text())
    import pyarrow.parquet as pq

    table = pq.read_table(out / "sweep.parquet")
    # one task time per task (the rows of a task repeat it once per scheme)
    per_task = {}
    for r in table.select(["point", "session_sha256", "task_time_s"]).to_pylist():
        per_task[(r["point"], r["session_sha256"])] = r["task_time_s"]
    info["task_times"] = list(per_task.values())
    return wall, info


def _cpu_s() -> float:
    """CPU time [s] of this process and its reaped children (LocalCluster's worker processes)."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        ru = resource.getrusage(who)
        total += ru.ru_utime + ru.ru_stime
    return total


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="length of each session [min]")
    ap.add_argument("--no-write", action="store_true", help="do not update benchmarks/sweep.md")
    ap.add_argument(
        "--schemes",
        default=",".join(SCHEMES),
        help=f"scheme ids, comma-separated (default {','.join(SCHEMES)})",
    )
    args = ap.parse_args()
    schemes = [x.strip() for x in args.schemes.split(",") if x.strip()]

    from bench_run import synthetic_session

    from replay.results import write_table

    with tempfile.TemporaryDirectory(prefix="asreplay-bench-sweep-") as tmp:
        tmpd = Path(tmp)
        paths = []
        for seed in (1, 2):
            p = tmpd / f"s{seed}.parquet"
            write_table(synthetic_session(args.minutes * 60.0, seed=seed).table, p)
            paths.append(p)
        grid = tmpd / "grid.toml"
        grid.write_text(GRID)
        # warm numba's on-disk caches (as on a user's second run)
        warm = tmpd / "warm.parquet"
        write_table(synthetic_session(10.0).table, warm)
        serial([warm], _one_point(tmpd), schemes)

        load0 = os.getloadavg()
        c0 = _cpu_s()
        s_wall, s_times = serial(paths, grid, schemes)
        c1 = _cpu_s()
        load1 = os.getloadavg()
        d1_wall, d1 = on_dask(paths, grid, tmpd / "d1", 1, schemes)
        c2 = _cpu_s()
        load2 = os.getloadavg()
        d2_wall, d2 = on_dask(paths, grid, tmpd / "d2", 2, schemes)
        c3 = _cpu_s()
        load3 = os.getloadavg()
    s_cpu, d1_cpu, d2_cpu = c1 - c0, c2 - c1, c3 - c2
    # on a busy machine wall times measure the other work; CPU time does not: the dask runs'
    # extra CPU over S is their whole overhead (cluster start, transfers, landing, report), and
    # an idle 2-core machine would run D2 in about its CPU time / 2 (a lower bound)
    cpu_over_task = (d1_cpu - s_cpu) / len(s_times)
    idle_ratio2 = (d2_cpu / 2.0) / s_cpu

    n = len(s_times)
    t_task = float(np.median(s_times))
    d1_tasks = d1["task_times"]
    ph1 = d1["timings_s"]
    d1_tasks_wall = float(ph1["tasks_wall"])
    scatter1 = float(ph1["scatter"])
    overhead = (d1_tasks_wall - scatter1 - float(np.sum(d1_tasks))) / n
    client_task = float(ph1["client_per_task"])
    warmup = float(np.max(d1_tasks) - np.median(d1_tasks))
    # cluster start and close, session import, scatter, assembling, report
    startup1 = d1_wall - d1_tasks_wall + scatter1
    fixed = {
        k: float(ph1[k])
        for k in ("cluster_start", "import", "scatter", "cluster_close", "assemble", "report")
    }
    t_worker = float(np.median(d1_tasks))
    ratio2 = d2_wall / s_wall
    eff1 = s_wall / (1 * d1_wall)
    eff2 = s_wall / (2 * d2_wall)
    over_pct = 100.0 * overhead / t_worker

    def projected(n_tasks: int, cores: int) -> tuple[float, float]:
        """Wall time [s] and efficiency on ``cores`` workers (start-up + waves + serial overhead)."""
        wall = (
            startup1 + warmup + math.ceil(n_tasks / cores) * t_task + n_tasks * max(overhead, 0.0)
        )
        return wall, n_tasks * t_task / (cores * wall)

    p64 = projected(n, 64)
    p64_big = projected(100 * n, 64)
    ok_ratio, ok_over = ratio2 <= 0.6, over_pct < 5.0
    lines_out = [
        f"sessions: 2 × {args.minutes:g} min at 1 kHz; {n // 2} points × 2 sessions = {n} tasks; "
        f"schemes {', '.join(schemes)}",
        f"S  one process:        {s_wall:7.1f} s  (task median {t_task:.2f} s)  load {load0[0]:.1f}->{load1[0]:.1f}",
        f"D1 dask, 1 worker:     {d1_wall:7.1f} s  efficiency {eff1:.2f}  load {load2[0]:.1f}",
        f"D2 dask, 2 workers:    {d2_wall:7.1f} s  efficiency {eff2:.2f}  D2/S = {ratio2:.2f}  load {load3[0]:.1f}",
        f"overhead per task (D1): {overhead * 1e3:.1f} ms = {over_pct:.2f} % of the median task "
        f"({t_worker:.2f} s on a worker, {t_task:.2f} s in one process); of it in this process "
        f"{client_task * 1e3:.1f} ms (fetch, land, progress); worker warm-up {warmup:.1f} s",
        "fixed (D1): " + ", ".join(f"{k} {v:.2f} s" for k, v in fixed.items()),
        f"projected on 64 cores: {n} tasks {p64[0]:.1f} s (efficiency {p64[1]:.2f}); "
        f"{100 * n} tasks {p64_big[0]:.0f} s (efficiency {p64_big[1]:.2f})",
        f"floors: D2/S <= 0.6: {'MET' if ok_ratio else 'NOT MET'}; overhead < 5 %: "
        f"{'MET' if ok_over else 'NOT MET'}",
        f"CPU time: S {s_cpu:.1f} s, D1 {d1_cpu:.1f} s, D2 {d2_cpu:.1f} s; D1's extra CPU per task "
        f"{cpu_over_task * 1e3:.0f} ms = {100 * cpu_over_task / (s_cpu / len(s_times)):.1f} % of a "
        f"task's CPU; idle-machine estimate D2/S = (CPU D2 / 2) / CPU S = {idle_ratio2:.2f}",
    ]
    print("\n".join(lines_out))
    if not args.no_write:
        stamp = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
        md = [
            "# `asreplay sweep` benchmark (benchmarks/bench_sweep.py)",
            "",
            f"Measured {stamp} on {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; load average (1 min) before the runs: S "
            f"{load0[0]:.1f}, D1 {load1[0]:.1f}, D2 {load2[0]:.1f}, after {load3[0]:.1f}. The "
            "machine is shared with other work while measured: every figure is an upper bound, "
            "and the ratios (measured side by side in one invocation) are the figures to read.",
            "",
            f"Workload: two {args.minutes:g}-minute sessions at 1 kHz (benchmarks/bench_run.py's "
            f"generator, canonical Parquet), the grid `{GRID.strip().replace(chr(10), ' ')}` "
            f"(32 points) plus the base configuration = {n // 2} points × 2 sessions = {n} tasks, "
            f"schemes {', '.join(schemes)} (the reason for this set: the module docstring). "
            "Numba caches warm.",
            "",
            "| run | wall [s] | efficiency S/(N·wall) | vs S |",
            "|---|---:|---:|---:|",
            f"| S: one process, tasks in a loop | {s_wall:.1f} | 1 | 1 |",
            f"| D1: `run_sweep`, LocalCluster, 1 worker | {d1_wall:.1f} | {eff1:.2f} | {d1_wall / s_wall:.2f} |",
            f"| D2: `run_sweep`, LocalCluster, 2 workers | {d2_wall:.1f} | {eff2:.2f} | **{ratio2:.2f}** |",
            "",
            f"Floor D2 ≤ 0.6 × S: **{'met' if ok_ratio else 'NOT met'}** ({ratio2:.2f}).",
            "",
            f"Per task: median {t_task:.2f} s in one process, {t_worker:.2f} s on a "
            f"worker; overhead per task (D1's tasks wall {d1_tasks_wall:.1f} s − scatter "
            f"{scatter1:.1f} s − Σ task times {np.sum(d1_tasks):.1f} s, over {n} tasks) "
            f"**{overhead * 1e3:.1f} ms = {over_pct:.2f} %** of the task (floor < 5 %: "
            f"{'met' if ok_over else 'NOT met'}); of it {client_task * 1e3:.1f} ms in the "
            "`asreplay` process (fetching the result, writing its two Parquet files, the "
            f"progress bar). Fixed costs: a worker's first task is {warmup:.1f} s longer "
            "(numba cache loads; the imports are done while the sessions are imported); "
            + ", ".join(f"{k.replace('_', ' ')} {v:.1f} s" for k, v in fixed.items())
            + f" ({startup1:.1f} s in all).",
            "",
            "Projection for a 64-core cluster (64 single-threaded workers), from these "
            "figures: wall = start-up + warm-up + ⌈tasks/64⌉ × task + tasks × overhead "
            "(the overhead counted as serial in the client, the pessimistic case):",
            "",
            "| tasks | projected wall [s] | efficiency |",
            "|---:|---:|---:|",
            f"| {n} (this sweep: one wave) | {p64[0]:.1f} | {p64[1]:.2f} |",
            f"| {100 * n} (a 100× larger sweep) | {p64_big[0]:.0f} | {p64_big[1]:.2f} |",
            "",
            "A sweep of one wave is dominated by the fixed start-up; a fleet-sized one by the "
            "tasks themselves.",
            "",
            "## CPU time (what the load of other work does not change)",
            "",
            "Process CPU (user + sys) of this process and its reaped children (the LocalCluster's "
            "worker processes), per run:",
            "",
            "| run | CPU [s] | CPU / S |",
            "|---|---:|---:|",
            f"| S | {s_cpu:.1f} | 1 |",
            f"| D1 | {d1_cpu:.1f} | {d1_cpu / s_cpu:.2f} |",
            f"| D2 | {d2_cpu:.1f} | {d2_cpu / s_cpu:.2f} |",
            "",
            f"D1's extra CPU over S per task (cluster start, session transfer, results, report "
            f"included): {cpu_over_task * 1e3:.0f} ms = "
            f"{100 * cpu_over_task / (s_cpu / len(s_times)):.1f} % of a task's CPU. On an idle "
            f"2-core machine D2 would take about its CPU / 2: **estimated D2/S = "
            f"{idle_ratio2:.2f}** (a lower bound: it assumes the two workers always busy).",
            "",
        ]
        (ROOT / "benchmarks" / "sweep.md").write_text("\n".join(md))
        print("wrote benchmarks/sweep.md")
    return 0


def _one_point(tmpd: Path) -> Path:
    g = tmpd / "g1.toml"
    g.write_text("[actual]\ntrunk_gain = [1.0]\n")
    return g


if __name__ == "__main__":
    raise SystemExit(main())
