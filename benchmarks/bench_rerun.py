"""Time and size of the Rerun recording of a 10-minute and a one-hour session (issue #5, #12).

Fabricates a RunResults at 1 kHz with all seven schemes (every column of docs/ARCHITECTURE.md
the recording reads, noisy float64 so that compression is not flattered), writes the .rrd with
``replay.rerun_log.write_recording`` into a temporary folder, and reports wall time, CPU time
(all threads of the process, user + system), file size, rows, bytes per row and whether it was
decimated. Each measurement runs in its own process (peak memory per variant). With
``--before REV`` the recording code of git revision REV (its ``replay/rerun_log.py`` and
``replay/decimate.py``) is measured too, alternating with today's, in the same run: on a shared
machine only such side-by-side ratios mean much. Writes ``benchmarks/rerun.md``.

Run: ``.venv/bin/python benchmarks/bench_rerun.py [--durations 600 3600] [--rate 1000]
[--before REV] [--repeats 2]``
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path
from types import ModuleType

import numpy as np
import pyarrow as pa

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from importers.schema import make_session  # noqa: E402
from replay.results import RunResults  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

SCHEMES = (
    "actual",
    "actual_enhanced",
    "model_feedforward",
    "model_feedforward_straight",
    "model_feedforward_consistency",
    "model_mpc",
    "haptic_feedforward",
)
EXTRA_PC = (
    "pc_leg_left",
    "pc_leg_right",
    "pc_back_left",
    "pc_back_right",
    "pc_seat_left",
    "pc_seat_right",
)


def fabricate(duration_s: float, rate_hz: float, seed: int = 0) -> RunResults:
    """A run of ``duration_s`` at ``rate_hz`` with all seven schemes.

    Columns share a pool of 12 distinct noisy signals (Arrow wraps NumPy without copying), so a
    one-hour run fits in memory; every column is still its own series in the recording.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    pool = []
    for k in range(12):
        w = 2 * np.pi * (0.05 + 0.03 * k)
        base = np.sin(w * t + k) + 0.3 * np.sin(7 * w * t)
        pool.append(base + 0.01 * rng.standard_normal(n))

    def sig(k: int, scale: float, offset: float = 0.0) -> np.ndarray:
        return offset + scale * pool[k % len(pool)]

    cols: dict[str, np.ndarray] = {"t": t}
    for j, world in enumerate(("chassis", "cueing")):
        cols[f"{world}_ax"] = sig(0 + j, 2.0)
        cols[f"{world}_ay"] = sig(2 + j, 6.0)
        cols[f"{world}_az"] = sig(4 + j, 0.1)
        cols[f"{world}_roll"] = sig(6 + j, 0.02)
        cols[f"{world}_pitch"] = sig(8 + j, 0.01)
    lap = 5050.0
    cols["chassis_distance"] = np.mod(45.0 * t, lap)
    cols["chassis_x"] = 600.0 * np.cos(2 * np.pi * cols["chassis_distance"] / lap)
    cols["chassis_y"] = 400.0 * np.sin(2 * np.pi * cols["chassis_distance"] / lap)
    session = make_session(cols, {"source": f"fabricated-{duration_s:.0f}s.mcap"})
    models: dict[str, np.ndarray] = {"t": t}
    for j, world in enumerate(("chassis", "cueing")):
        for k, (name, scale) in enumerate(
            (
                ("d", 0.02),
                ("v", 0.1),
                ("p_lat", 4e3),
                ("p_lat_original", 4e3),
                ("p_star", 3.5e3),
                ("p_star_filtered", 3.4e3),
                ("f_vest", 5.0),
                ("p_lat_perceived", 3e3),
            )
        ):
            models[f"{world}_{name}"] = sig(3 * k + j, scale)
    schemes: dict[str, pa.Table] = {}
    for j, sid in enumerate(SCHEMES):
        tbl = {
            "t": t,
            "pc_trunk_left": sig(j, 4e4, 6e4),
            "pc_trunk_right": sig(j + 1, 4e4, 6e4),
            "p0": sig(j + 2, 3e3),
            "p0_delivered": sig(j + 3, 3e3),
            "y_total": sig(j + 4, 3e3),
            "y_perceived": sig(j + 5, 3e3),
        }
        if sid.startswith("actual"):
            for k, c in enumerate(EXTRA_PC):
                tbl[c] = sig(j + 6 + k, 2e4, 4e4)
        schemes[sid] = pa.table(tbl)
    return RunResults(session=session, models=pa.table(models), schemes=schemes)


def _module_of_revision(rev: str, where: Path) -> ModuleType:
    """``replay/rerun_log.py`` of git revision ``rev``, importing that revision's decimator."""

    def show(path: str) -> str:
        return subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:{path}"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout

    (where / "decimate_before.py").write_text(show("replay/decimate.py"))
    source = show("replay/rerun_log.py").replace(
        "from replay.decimate import", "from decimate_before import"
    )
    (where / "rerun_log_before.py").write_text(source)
    sys.path.insert(0, str(where))
    spec = importlib.util.spec_from_file_location("rerun_log_before", where / "rerun_log_before.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["rerun_log_before"] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def measure_one(variant: str, duration: float, rate: float) -> dict[str, object]:
    """One recording in this process: wall, CPU, size, rows, peak memory."""
    if variant == "today":
        from replay.rerun_log import write_recording
    else:
        write_recording = _module_of_revision(variant, Path(tempfile.mkdtemp())).write_recording
    run = fabricate(duration, rate)
    notices: list[str] = []
    with tempfile.TemporaryDirectory(prefix="bench-rerun-") as tmp:
        load = os.getloadavg()[0]
        cpu0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        info = write_recording(run, Path(tmp) / "bench.rrd", on_notice=notices.append)
        elapsed = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    return {
        "variant": variant,
        "duration": duration,
        "write_s": elapsed,
        "cpu_s": cpu,
        "load": load,
        "size_mb": info.bytes / 1e6,
        "rows": info.rows,
        "entities": info.entities,
        "bucket": info.bucket,
        "decimated": info.decimated,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "notices": notices,
    }


def _spawn(variant: str, duration: float, rate: float) -> dict[str, object]:
    out = subprocess.run(
        [
            sys.executable,
            __file__,
            "--one",
            variant,
            "--durations",
            str(duration),
            "--rate",
            str(rate),
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[600.0, 3600.0])
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--before", help="git revision whose recording code to measure beside today's")
    ap.add_argument("--repeats", type=int, default=1, help="measurements per variant")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # internal: one measurement, JSON out
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("rerun.md"))
    args = ap.parse_args()
    if args.one:
        print(json.dumps(measure_one(args.one, args.durations[0], args.rate)))
        return

    variants = ["today"] + ([args.before] if args.before else [])
    load_before = os.getloadavg()
    results: dict[tuple[float, str], list[dict[str, object]]] = {}
    for duration in args.durations:
        for _ in range(args.repeats):
            for variant in variants[::-1]:  # alternate, the older first
                r = _spawn(variant, duration, args.rate)
                results.setdefault((duration, variant), []).append(r)
                print(
                    f"{duration / 60:5.0f} min {variant:>12}: write {r['write_s']:6.1f} s, "
                    f"CPU {r['cpu_s']:6.1f} s, {r['size_mb']:7.1f} MB, rows {r['rows']:,}, "
                    f"peak {r['peak_mb']:.0f} MB, load {r['load']:.1f}",
                    flush=True,
                )
    load_after = os.getloadavg()
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass

    def med(rs: list[dict[str, object]], key: str) -> float:
        return statistics.median(float(r[key]) for r in rs)  # type: ignore[arg-type]

    lines = [
        "# Rerun recording: time and size (issue #5, #12)",
        "",
        f"Measured {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC by "
        f"`.venv/bin/python benchmarks/bench_rerun.py"
        f"{' --before ' + args.before if args.before else ''}"
        f"{' --repeats ' + str(args.repeats) if args.repeats != 1 else ''}`, on "
        f"{platform.system()} {platform.machine()}, {cpu}, shared 2-core machine; Python "
        f"{platform.python_version()}, rerun-sdk {version('rerun-sdk')}, numpy {np.__version__}. "
        f"Load average (1 min) {load_before[0]:.1f} before, {load_after[0]:.1f} after (other "
        "engineers' jobs share the two cores): wall times vary run to run, CPU times (user + "
        "system, all threads of the process, the SDK's included) much less; sizes and rows do "
        "not. Medians of the repeats; each measurement in its own process.",
        "",
        f"Fabricated runs at {args.rate:.0f} Hz with all 7 schemes (actual and actual_enhanced "
        "drive 8 bladders, the others 2), lap distance and x/y: 78 scalar series, one 3D seat "
        "per scheme (50 Hz), the track map and the car marker. `write_recording` into a "
        "temporary folder (the .rrd is deleted afterwards). Rows = time-stamped rows of all "
        "entities.",
        "",
        "| session | code | write [s] | CPU [s] | load | .rrd [MB] | rows | bytes/row | entities "
        "| decimated | peak RSS [MB] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for duration in args.durations:
        for variant in variants:
            rs = results[(duration, variant)]
            r = rs[0]
            size = med(rs, "size_mb")
            lines.append(
                f"| {duration / 60:.0f} min | {variant} | {med(rs, 'write_s'):.1f} | "
                f"{med(rs, 'cpu_s'):.1f} | {med(rs, 'load'):.1f} | {size:.0f} | {r['rows']:,} | "
                f"{size * 1e6 / max(int(r['rows']), 1):.1f} | {r['entities']} | "  # type: ignore[call-overload]
                f"{'yes (bucket ' + str(r['bucket']) + ')' if r['decimated'] else 'no'} | "
                f"{med(rs, 'peak_mb'):.0f} |"
            )
        if args.before:
            new, old = results[(duration, "today")], results[(duration, args.before)]
            lines.append(
                f"| {duration / 60:.0f} min | today / {args.before} | "
                f"{med(new, 'write_s') / med(old, 'write_s'):.2f} | "
                f"{med(new, 'cpu_s') / med(old, 'cpu_s'):.2f} | | | | | | | |"
            )
    lines += [
        "",
        "Peak RSS includes the fabricated run (~1 GB for an hour: 12 distinct float64 signals "
        "and the tables' time columns).",
        "",
        "Reading: up to 10 minutes every sample is logged; a longer session is min/max-"
        "decimated so each series holds no more rows than a 10-minute one and the series stay "
        "within the 1 GB budget, hence the one-hour recording weighs about what the 10-minute "
        "one does. A row costs ~26 bytes on disk (16-byte row id, two 8-byte timeline values "
        "and the float64, LZ4-compressed by the SDK); the budget rule in `replay/rerun_plan.py` "
        "(`BYTES_PER_ROW`) uses this figure.",
        "",
        "Profile (issue #12, measured once on 2026-12-18, not re-run by this script; py-spy "
        "at 100 Hz on the one-hour session, load ~10). Before: of the Python samples of "
        "`write_recording`, the min/max decimation (NumPy argmin/argmax over 240 000 x 15 "
        "blocks per series) took 26 %, sending the series 24 %, the seat colours 11 % (half of "
        "it `Boxes3D.columns` validating each call), the track map 12 % (`column_stack` and "
        "`ptp` over (n, 2) arrays, boolean-mask copies), the conflict intervals 8 %. Changed: "
        "one compiled pass per series (`replay.decimate.bucket_extremes`, GIL released; 23 ms "
        "CPU per 3.6 M samples), the stored SI values decimated and only the kept samples "
        "converted, component columns built straight from component batches (1 ms → 0.04 ms "
        "per 50 000 scalars, 62 → 11 ms per 180 000 seat colours), the track map from 1-D "
        "extents and each stretch's error extremes, the next series' decimation and the "
        "conflict intervals on two worker threads, and the 1 GB budget counting the seat and "
        "car frames (bucket 17 instead of 15: the hour had grown to 1.10 GB). After, CPU per "
        "phase of the hour (bucket 15): series 8.6 s (the SDK's own work, ~0.2 µs per row of "
        "its 37 M rows, is most; 50 000- to 500 000-row chunks cost the same), seats 2.0 s, "
        "conflicts 2.0 s (beside the sends), track 0.7 s, plan 0.25 s. What is left is the "
        "SDK encoding and writing rows; fewer rows (the budget) is the remaining lever.",
        "",
        "Chunk size (measured once on 2026-12-15, not re-run by this script): sending each "
        "series as one 600 000-row chunk took 52.9 s for the 10-minute session; 50 000-row "
        "chunks (`CHUNK_ROWS`) took 10-21 s under the same kind of load. 20 000-row chunks "
        "were slower again (more calls), so 50 000 it is.",
        "",
    ]
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
