"""Time and size of the Rerun recording of a 10-minute and a one-hour session (issue #5).

Fabricates a RunResults at 1 kHz with all seven schemes (every column of docs/ARCHITECTURE.md
the recording reads, noisy float64 so that compression is not flattered), writes the .rrd with
``replay.rerun_log.write_recording`` into a temporary folder, and reports wall time, file size,
rows, bytes per row and whether it was decimated. Writes ``benchmarks/rerun.md``.

Run: ``.venv/bin/python benchmarks/bench_rerun.py [--durations 600 3600] [--rate 1000]``
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import resource
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pyarrow as pa

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from importers.schema import make_session  # noqa: E402
from replay.rerun_log import write_recording  # noqa: E402
from replay.results import RunResults  # noqa: E402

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[600.0, 3600.0])
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("rerun.md"))
    args = ap.parse_args()

    load_before = os.getloadavg()
    rows_out = []
    for duration in args.durations:
        t0 = time.perf_counter()
        run = fabricate(duration, args.rate)
        t_fab = time.perf_counter() - t0
        notices: list[str] = []
        with tempfile.TemporaryDirectory(prefix="bench-rerun-") as tmp:
            t0 = time.perf_counter()
            info = write_recording(run, Path(tmp) / "bench.rrd", on_notice=notices.append)
            elapsed = time.perf_counter() - t0
        del run
        row = {
            "duration": f"{duration / 60:.0f} min",
            "samples": int(round(duration * args.rate)) + 1,
            "write_s": elapsed,
            "size_mb": info.bytes / 1e6,
            "rows": info.rows,
            "bytes_per_row": info.bytes / max(info.rows, 1),
            "entities": info.entities,
            "decimated": f"yes (bucket {info.bucket})" if info.decimated else "no",
            "mrows_per_s": info.rows / elapsed / 1e6,
            "fabricate_s": t_fab,
        }
        rows_out.append(row)
        print(
            f"{row['duration']:>7}  write {elapsed:7.1f} s  size {row['size_mb']:8.1f} MB  "
            f"rows {info.rows:>11,}  {row['bytes_per_row']:.1f} B/row  "
            f"{row['mrows_per_s']:.2f} Mrow/s  decimated: {row['decimated']}",
            flush=True,
        )
        for note in notices:
            print(f"         notice: {note}")
    load_after = os.getloadavg()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    lines = [
        "# Rerun recording: time and size (issue #5)",
        "",
        f"Measured {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC by "
        "`.venv/bin/python benchmarks/bench_rerun.py`, on "
        f"{platform.system()} {platform.machine()}, {cpu}, shared 2-core machine; Python "
        f"{platform.python_version()}, rerun-sdk {version('rerun-sdk')}, numpy {np.__version__}. "
        f"Load average (1 min) {load_before[0]:.1f} before, {load_after[0]:.1f} after: other "
        "jobs share the cores, so wall times vary run to run (we saw up to 2x); sizes and rows "
        "do not.",
        "",
        f"Fabricated runs at {args.rate:.0f} Hz with all 7 schemes (actual and actual_enhanced "
        "drive 8 bladders, the others 2), lap distance and x/y: 70 scalar series, the 3D seat "
        "(50 Hz), the track map and the car marker. `write_recording` into a temporary folder "
        "(the .rrd is deleted afterwards). Rows = time-stamped rows of all entities.",
        "",
        "| session | samples | write [s] | .rrd [MB] | rows | bytes/row | Mrow/s | entities "
        "| decimated |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows_out:
        lines.append(
            f"| {r['duration']} | {r['samples']:,} | {r['write_s']:.1f} | {r['size_mb']:.0f} | "
            f"{r['rows']:,} | {r['bytes_per_row']:.1f} | {r['mrows_per_s']:.2f} | "
            f"{r['entities']} | {r['decimated']} |"
        )
    lines += [
        "",
        f"Peak resident memory of the benchmark process: {peak_mb:.0f} MB (fabricated run "
        "included).",
        "",
        "Reading: up to 10 minutes every sample is logged; a longer session is min/max-"
        "decimated so each series holds no more rows than a 10-minute one, hence the one-hour "
        "recording weighs about what the 10-minute one does. A row costs ~26 bytes on disk "
        "(16-byte row id, two 8-byte timeline values and the float64, LZ4-compressed by the "
        "SDK); the budget rule in `replay/rerun_log.py` (`BYTES_PER_ROW`) uses this figure. "
        "A 10-minute session at 1 kHz with all seven schemes therefore weighs ~1.1 GB at full "
        "rate; the one-hour one stays under 1 GB.",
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
