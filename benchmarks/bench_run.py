"""Benchmark of ``asreplay run`` on a one-hour, 1 kHz session with every scheme (MPC included),
side by side with an earlier version of asreplay in the same run, and a profile of the run.

Floors (issue #12, on the 2-core machine): ``asreplay run`` of one hour with every scheme
<= 10 s wall and <= 1.5 GB peak RSS; the run folder <= 400 MB with the same float64 values;
``asreplay report`` of that folder <= 3 s.

The session is built in memory (a deterministic sequence of turns of random strength and
side, a platform that gives a delayed, scaled part of it plus tilt and noise) and written as a
canonical Parquet file in a temporary folder, so the run goes through the real pipeline:
import, models, every scheme with its evaluation, turns, metrics and the atomic write. With
``--source synth`` the demo synthesizer's MCAP (``importers.synth``) is used instead.

The baseline (``--baseline REF``, default :data:`BASELINE`) is extracted with
``git archive`` into a temporary folder and run with the same interpreter and packages
(``PYTHONPATH`` first), on the same input, one after the other; each child's own CPU time,
peak RSS and page faults come from ``os.wait4``. The two run folders are then compared value by
value (``benchmarks/check_layout.py``). The profile is a third run of the current code under
py-spy (all threads, native numba time included), summarised per stage and per function.

Usage::

    .venv/bin/python benchmarks/bench_run.py            # one hour, writes benchmarks/run.md
    .venv/bin/python benchmarks/bench_run.py --minutes 5 --no-write
    .venv/bin/python benchmarks/bench_run.py --baseline none --no-profile
"""

from __future__ import annotations

import argparse
import collections
import datetime as dt
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from importers.schema import make_session  # noqa: E402
from replay.results import write_table  # noqa: E402

G = 9.81
# main before the second round of issue #12 (layout 2 as first landed, the pipeline with #14's
# seat checks): the same outputs, so the two folders are compared value by value. b11b796
# (layout 1, before #12) predates #14's columns and cannot be compared value by value any more.
BASELINE = "0d06ab0"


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


@dataclass
class Child:
    """One child process: wall [s], user and system CPU [s], peak RSS [bytes], minor faults."""

    wall: float
    user: float
    sys: float
    rss: int
    minflt: int


def _child(cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> Child:
    """Run ``cmd``; its own resource usage (``os.wait4``), not that of earlier children."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, env=env)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}")
    return Child(wall, ru.ru_utime, ru.ru_stime, ru.ru_maxrss * 1024, ru.ru_minflt)


@dataclass
class Code:
    """A version of asreplay to run: its source folder and how to start its CLI."""

    label: str
    root: Path

    def cmd(self, *args: str) -> list[str]:
        return [sys.executable, "-m", "replay.cli", *args]

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = str(self.root) + os.pathsep + env.get("PYTHONPATH", "")
        return env

    def run(self, *args: str) -> Child:
        return _child(self.cmd(*args), self.root, self.env())


def _extract(ref: str, dest: Path, repo: Path = ROOT) -> Path:
    """The tree of git ``ref`` of ``repo`` in ``dest`` (no worktree registered in the repository)."""
    dest.mkdir(parents=True)
    archive = subprocess.run(
        ["git", "-C", str(repo), "archive", "--format=tar", ref],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def _dir_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def _files_mb(path: Path) -> dict[str, float]:
    return {
        str(p.relative_to(path)): p.stat().st_size / 1e6 for p in sorted(path.rglob("*.parquet"))
    }


# --- profile ---------------------------------------------------------------------------------

_STAGES = (
    ("import the session", ("load_session",)),
    ("models (world_models.compute_models)", ("compute_models", "simulate_trunk")),
    ("turns", ("session_turns",)),
    ("metrics (reports.metrics.turn_metrics)", ("turn_metrics", "source_metrics")),
    ("write the run folder (encode + Parquet)", ("write_run", "encode_one", "write_table")),
    ("summary (pipeline.scheme_summary)", ("scheme_summary", "summary_rows")),
    ("start-up: module imports", ("_find_and_load",)),
)
_SCHEME_FILES = {
    "actual.py",
    "actual_enhanced.py",
    "model_feedforward.py",
    "model_mpc.py",
    "haptic_feedforward.py",
}


def _frame(frame: str) -> tuple[str, str]:
    name, _, where = frame.partition(" (")
    return name.strip(), where.rstrip(")")


def _stage_of(frames: list[tuple[str, str]]) -> str:
    """The stage of one stack (root first); worker threads' stacks start at their own task."""
    for i, (name, _) in enumerate(frames):
        if name == "run_scheme":
            # the scheme is the first frame in one of the scheme modules
            inner = next(
                (
                    w.rsplit("/", 1)[-1].split(":")[0]
                    for _n, w in frames[i + 1 :]
                    if w.rsplit("/", 1)[-1].split(":")[0] in _SCHEME_FILES
                ),
                "?",
            )
            label = f"scheme module {inner.removesuffix('.py')}"
            if any(n == "finish_scheme" for n, _ in frames[i + 1 :]):
                return f"{label}: common-ground evaluation"
            return label
        short = name.rsplit(".", 1)[-1]  # py-spy names nested functions outer.<locals>.inner
        for label, names in _STAGES:
            if name in names or short in names:
                return label
    return "other (interpreter, CLI, waiting threads)"


def profile_summary(
    raw: Path, rate: int
) -> tuple[list[tuple[str, float]], list[tuple[str, float]]]:
    """Seconds per stage and per leaf function from py-spy's raw (collapsed) stacks.

    Samples of every thread add up, so the stage figures are CPU-side seconds (threads
    overlap in wall time); idle threads are not sampled.
    """
    stages: collections.Counter[str] = collections.Counter()
    leaves: collections.Counter[str] = collections.Counter()
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        frames = [_frame(f) for f in stack.split(";")]
        n = int(count) / rate
        stages[_stage_of(frames)] += n
        name, where = frames[-1]
        short = where.split("site-packages/")[-1].replace(str(ROOT) + "/", "")
        leaves[f"{name} ({short.rsplit(':', 1)[0]})"] += n
    return stages.most_common(), leaves.most_common(15)


def cprofile_summary(prof: Path) -> list[tuple[str, float]]:
    import pstats

    st = pstats.Stats(str(prof))
    rows = []
    for (file, _line, func), (_cc, _nc, _tt, ct, _callers) in st.stats.items():  # type: ignore[attr-defined]
        rows.append((f"{func} ({file.replace(str(ROOT) + '/', '')})", ct))
    rows.sort(key=lambda r: -r[1])
    return rows[:25]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="session length [min]")
    ap.add_argument("--source", choices=("memory", "synth"), default="memory")
    ap.add_argument("--baseline", default=BASELINE, help="git ref to measure beside (none: skip)")
    ap.add_argument("--repo", type=Path, default=ROOT, help="git repository of --baseline")
    ap.add_argument("--no-profile", action="store_true", help="skip the profiled third run")
    ap.add_argument("--no-write", action="store_true", help="do not update benchmarks/run.md")
    args = ap.parse_args()

    from check_layout import compare_run_dirs

    from schemes.registry import SCHEME_IDS

    duration = args.minutes * 60.0
    current = Code("this version", ROOT)
    with tempfile.TemporaryDirectory(prefix="asreplay-bench-run-") as tmp:
        tmpd = Path(tmp)
        codes = [current]
        if args.baseline.lower() != "none":
            codes.insert(
                0,
                Code(
                    f"baseline {args.baseline}", _extract(args.baseline, tmpd / "base", args.repo)
                ),
            )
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
        for i, code in enumerate(codes):
            code.run("run", str(warm), "--out", str(tmpd / f"warm-{i}"), "--quiet")

        results: dict[str, dict[str, object]] = {}
        loads = []
        for i, code in enumerate(codes):
            out = tmpd / f"run-{i}"
            loads.append(os.getloadavg()[0])
            ran = code.run("run", str(src), "--out", str(out), "--quiet")
            rep = code.run("report", str(out), "-o", str(tmpd / f"report-{i}.html"))
            results[code.label] = {
                "run": ran,
                "report": rep,
                "out": out,
                "folder_mb": _dir_mb(out),
                "files": _files_mb(out),
                "info": json.loads((out / "run.json").read_text()),
            }
            print(
                f"{code.label}: run {ran.wall:.1f} s wall, {ran.user:.1f} s user, "
                f"{ran.sys:.1f} s sys, peak {ran.rss / 1e9:.2f} GB, folder "
                f"{results[code.label]['folder_mb']:.0f} MB; report {rep.wall:.1f} s"
            )
        same: tuple[list[str], int] | None = None
        if len(codes) == 2:
            same = compare_run_dirs(tmpd / "run-0", tmpd / "run-1")
            print("values:", "identical" if not same[0] else same[0][:5])

        stages: list[tuple[str, float]] = []
        leaves: list[tuple[str, float]] = []
        prof_kind = ""
        if not args.no_profile:
            spy = Path(sys.executable).with_name("py-spy")
            rate = 100
            if spy.exists() or shutil.which("py-spy"):
                raw = tmpd / "profile.txt"
                exe = str(spy) if spy.exists() else "py-spy"
                cmd = [exe, "record", "-r", str(rate), "-f", "raw", "--nonblocking", "-o", str(raw)]
                _child(
                    [
                        *cmd,
                        "--",
                        *current.cmd("run", str(src), "--out", str(tmpd / "prof"), "--quiet"),
                    ],
                    ROOT,
                    current.env(),
                )
                stages, leaves = profile_summary(raw, rate)
                prof_kind = f"py-spy {rate} Hz, all threads"
            else:
                prof = tmpd / "run.prof"
                _child(
                    [
                        sys.executable,
                        "-m",
                        "cProfile",
                        "-o",
                        str(prof),
                        "-m",
                        "replay.cli",
                        "run",
                        str(src),
                        "--out",
                        str(tmpd / "prof"),
                        "--quiet",
                    ],
                    ROOT,
                    current.env(),
                )
                leaves = cprofile_summary(prof)
                prof_kind = "cProfile (main thread only; py-spy not installed), cumulative"

    now = results[current.label]
    ran_now: Child = now["run"]  # type: ignore[assignment]
    rep_now: Child = now["report"]  # type: ignore[assignment]
    info = now["info"]
    n = info["session"]["samples"]  # type: ignore[index]
    mpc = info["summary"].get("model_mpc", {}).get("solve_time", {})  # type: ignore[index,union-attr]
    floors = {
        "run wall <= 10 s": ran_now.wall <= 10.0,
        "peak RSS <= 1.5 GB": ran_now.rss <= 1.5e9,
        "run folder <= 400 MB": float(now["folder_mb"]) <= 400.0,  # type: ignore[arg-type]
        "report <= 3 s": rep_now.wall <= 3.0,
        "same values": same is None or not same[0],
    }
    for k, v in floors.items():
        print(f"floor {k}: {'met' if v else 'NOT met'}")

    if not args.no_write:
        labels = list(results)
        lines = [
            "# `asreplay run` benchmark (benchmarks/bench_run.py)",
            "",
            f"Measured {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')} on "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
            f"load average before the runs {', '.join(f'{x:.1f}' for x in loads)} (the machine is "
            "shared with other work: compare the columns, measured one after the other in this "
            "run, rather than the absolute figures).",
            "",
            f"Command: `asreplay run SESSION --out DIR --quiet`, then `asreplay report DIR -o "
            f"FILE`, each in a child process. Session: {duration:.0f} s at 1 kHz ({n} samples; "
            + (
                "in-memory generator written as canonical Parquet"
                if args.source == "memory"
                else "importers.synth MCAP"
            )
            + f", {size_mb:.0f} MB), every scheme: {', '.join(SCHEME_IDS)}; MPC at its defaults "
            f"({mpc.get('count', 0)} control steps). Numba caches warm (a 10 s run first).",
            "",
            "| | " + " | ".join(labels) + " | floor |",
            "|---|" + "---:|" * len(labels) + "---|",
        ]

        def row(name: str, fmt: str, get, floor: str = "") -> str:  # type: ignore[no-untyped-def]
            return (
                f"| {name} | "
                + " | ".join(fmt.format(get(results[k])) for k in labels)
                + f" | {floor} |"
            )

        lines += [
            row("`asreplay run` wall [s]", "{:.1f}", lambda r: r["run"].wall, "≤ 10"),
            row("user CPU [s]", "{:.1f}", lambda r: r["run"].user),
            row("system CPU [s]", "{:.1f}", lambda r: r["run"].sys),
            row(
                "minor page faults [GB of fresh pages]",
                "{:.1f}",
                lambda r: r["run"].minflt * 4096 / 1e9,
            ),
            row("peak RSS [GB]", "{:.2f}", lambda r: r["run"].rss / 1e9, "≤ 1.5"),
            row("run folder [MB]", "{:.0f}", lambda r: r["folder_mb"], "≤ 400"),
            row("`asreplay report` wall [s]", "{:.1f}", lambda r: r["report"].wall, "≤ 3"),
            row("`report` peak RSS [GB]", "{:.2f}", lambda r: r["report"].rss / 1e9),
        ]
        if same is not None:
            lines += [
                "",
                f"Values: the two run folders compared column by column ({same[1]} columns, "
                "`benchmarks/check_layout.py`): "
                + (
                    "**bit-identical** (the MPC's measured solve times aside)."
                    if not same[0]
                    else "**DIFFERENT**: " + "; ".join(same[0][:5])
                ),
            ]
        lines += [
            "",
            "Floors: "
            + ", ".join(f"{k}: {'met' if v else '**not met**'}" for k, v in floors.items())
            + ".",
        ]
        lines += [
            "",
            "## Stages (run.json `timings_s`)",
            "",
            "| stage | " + " | ".join(labels) + " |",
            "|---|" + "---:|" * len(labels),
        ]
        keys: list[str] = []
        for k in labels:
            for key in results[k]["info"].get("timings_s", {}):  # type: ignore[union-attr]
                if key not in keys:
                    keys.append(key)
        for key in keys:
            vals = [results[k]["info"].get("timings_s", {}).get(key) for k in labels]  # type: ignore[union-attr]
            lines.append(
                f"| {key} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in vals) + " |"
            )
        lines += [
            "",
            "## Files [MB]",
            "",
            "| file | " + " | ".join(labels) + " |",
            "|---|" + "---:|" * len(labels),
        ]
        files: list[str] = []
        for k in labels:
            for f in results[k]["files"]:  # type: ignore[union-attr]
                if f not in files:
                    files.append(f)
        for f in files:
            vals = [results[k]["files"].get(f) for k in labels]  # type: ignore[union-attr]
            lines.append(
                f"| {f} | " + " | ".join("–" if v is None else f"{v:.1f}" for v in vals) + " |"
            )
        if stages or leaves:
            lines += ["", f"## Profile of this version's run ({prof_kind})", ""]
        if stages:
            lines += [
                "Samples of all threads per stage [s] (threads overlap in wall time):",
                "",
                "| stage | s |",
                "|---|---:|",
                *(f"| {k} | {v:.2f} |" for k, v in stages),
                "",
            ]
        if leaves:
            lines += [
                "Functions where the samples were taken (self time) [s]:"
                if stages
                else "Cumulative [s]:",
                "",
                "| function | s |",
                "|---|---:|",
                *(f"| `{k}` | {v:.2f} |" for k, v in leaves),
            ]
        if mpc:
            lines += [
                "",
                f"MPC per-step solve time: median {mpc['median_s'] * 1e6:.2f} us, p99 "
                f"{mpc['p99_s'] * 1e6:.2f} us, max {mpc['max_s'] * 1e6:.1f} us (5 ms budget).",
            ]
        lines += ["", NOTES]
        (ROOT / "benchmarks" / "run.md").write_text("\n".join(lines) + "\n")
        print("wrote benchmarks/run.md")
    return 0 if all(floors.values()) else 1


NOTES = """## Reading the figures

`scheme.<id>` includes the common-ground evaluation of that scheme; the schemes other than
the MPC run on two threads, so their own times overlap and `schemes` is that stage's wall time;
the MPC runs alone (its solve times are measured). `write` is the atomic write of every Parquet
file and run.json. The process wall time also counts the interpreter start and module imports.
Minor page faults times 4 KiB is the fresh memory the process touched: the kernel zeroes every
such page, which is most of the system time. On this shared machine the load average was far
above its two cores: the CPU times (user + system) are the figures to compare. py-spy
counts a thread that is runnable but waiting for a core as busy, so under such load its
seconds add up to more than the CPU time: read them as shares.

## What changed against the baseline (issue #12) and what the profile says is left

- Run folder, layout 2 (`replay/storage.py`): one time base (`t` in session.parquet only);
  columns that are exact functions of stored ones are rebuilt on reading, each checked bit for
  bit by the writer (`y_total`, `y_perceived`, the two perceived references, `w_p_lat`,
  `w_p_star`, `w_p_star_filtered`, `w_f_vest`, `w_p_lat_original` (simulated again),
  every scheme's `p0_delivered` (the evaluation's valve lag + bladder forward model of the
  stored commands), a feedforward scheme's `p0` (its policy), `actual_enhanced`'s copies of
  `actual`'s legs, back and seat pan); BYTE_STREAM_SPLIT + zstd level 1 for floats, and smooth
  float columns stored as the first or second wrapping differences of their bit patterns where
  that is at least 3 % smaller (zstd level 6 instead of 1: under 1 % smaller on ten of the
  largest columns, for about twice the write time).
  The values are bit-identical (`benchmarks/check_layout.py`, run above on the two folders).
- The write encodes each table and writes it at once, two at a time, so the encoded copies
  are never all in memory; readers rebuild on two threads, and `report`/`compare` read only
  the columns they plot (`reports.html.REPORT_COLUMNS`). The price: `report` rebuilds each
  scheme's `p0_delivered` (two valve lags, two bladder forward models) to get `y_total`.
- Metrics: an FFT pre-selection of the per-turn correlation's candidate lags (bit-identical)
  was tried and taken out again: on the idle machine the turn metrics of the hour took 7.1 s
  with it and 4.6 s without (its Python work holds the GIL; numpy's direct correlate releases
  it, so the two threads overlap). The direct correlation is only ~1 ms per turn and source;
  the earlier profile that made it look like 40 % of the run was taken at load 20. Each scheme's platform-seat conflict is computed once, for the session totals and the
  per-turn columns. The sources' windows run on two threads.
- Models: the four trunk simulations and then the two worlds' filters on two threads.

Left: peak memory is the run held in memory (the session, the models and every scheme's
float64 columns, about 2.9 GB for the hour): below 1.5 GB needs the pipeline to write and
release each scheme as it finishes and the per-turn, conflict and response figures to be
computed per scheme before the release; the import alone peaks near 1.5 GB. The wall-time
floor needs the import, the models, the evaluation and the write to shrink as well (the
profile above). The write now also checks every rebuild recipe bit for bit before it drops a
column (the smaller folder's price: about 1 s more than the previous version's run)."""


if __name__ == "__main__":
    raise SystemExit(main())
