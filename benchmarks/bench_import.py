"""Benchmark: importing a JSON MCAP session end to end (issue #12: 30 min, >= 2 M msg/s).

Writes (in a temporary folder) an MCAP in the demo layout of docs/ARCHITECTURE.md:
``/vehicle/state`` 500 Hz, ``/platform/state`` 1 kHz, ``/seat/command`` 100 Hz (2.88 M messages
for 30 minutes; payloads as ``json.dumps`` writes them, full float64 precision; zstd chunks of
1 MiB as the ``mcap`` Writer makes them), and the demo session (``asreplay demo``'s MCAP). Then,
each in a fresh subprocess:

* the columnar decoder (``importers.mcap_file``): messages/s over the whole file;
* the straightforward reference: ``mcap.reader.make_reader(...).iter_messages()`` +
  ``json.loads`` on the first 300 k messages (extrapolated messages/s);
* ``importers.load_session`` end to end (decode, units, resampling to 1 kHz, validation, the
  plausibility gate, the summary cross-checks): wall and CPU time, peak RSS above the
  interpreter's baseline, and a SHA-256 of the canonical table (every column's bytes) and of
  its metadata;
* with ``--old DIR`` (a checkout of the previous code, e.g. ``git worktree add /tmp/old main``)
  the same ``load_session`` from that tree, alternating with this one (``--repeat`` times each,
  the best wall time kept), and the demo session through both: the tables and the metadata
  must be identical bit for bit (exit 1 if not).

Run: ``.venv/bin/python benchmarks/bench_import.py [--minutes 30] [--old DIR]``; writes
benchmarks/import.md. ``--session FILE`` reuses an MCAP written earlier by this script.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FLOOR_MSG_S = 1e6  # columnar decode (issue #3)
FLOOR_END_TO_END_MSG_S = 2e6  # load_session from file to canonical table (issue #12)
FLOOR_MEM_X = 3.0
NOTES = "## Notes"


def write_session(path: Path, minutes: float) -> tuple[int, float]:
    """The demo-layout MCAP; returns (messages, seconds to write)."""
    import numpy as np
    from mcap.writer import CompressionType, Writer

    t0 = time.perf_counter()
    dur = minutes * 60.0
    rates = {"/vehicle/state": 500, "/platform/state": 1000, "/seat/command": 100}
    rng = np.random.default_rng(1)
    n_msgs = 0
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start(profile="", library="asreplay-bench")
        ids = {}
        for topic, schema in zip(
            rates,
            ("asreplay.VehicleState", "asreplay.PlatformState", "asreplay.SeatCommand"),
            strict=True,
        ):
            sid = w.register_schema(name=schema, encoding="jsonschema", data=b'{"type":"object"}')
            ids[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        base = 1_700_000_000_000_000_000
        block = 10.0  # seconds of data generated at a time
        n_blocks = int(np.ceil(dur / block))
        for b in range(n_blocks):
            events = []
            for topic, rate in rates.items():
                k0 = int(b * block * rate)
                k1 = int(min((b + 1) * block, dur) * rate)
                k = np.arange(k0, k1)
                tns = base + k * (1_000_000_000 // rate)
                t = k / rate
                if topic == "/vehicle/state":
                    cols = np.stack(
                        [
                            2 * np.sin(0.6 * t),
                            6 * np.sin(1.1 * t),
                            0.3 * rng.standard_normal(t.size),
                            0.03 * np.sin(1.1 * t),
                            0.01 * np.sin(0.6 * t),
                            np.sin(0.01 * t),
                            0.2 * np.cos(0.3 * t),
                            30 + 3 * np.sin(0.05 * t),
                            30 * t,
                            np.sin(t),
                            30 * t,
                        ],
                        axis=1,
                    ).tolist()
                    for i in range(t.size):
                        c = cols[i]
                        ts = int(tns[i])
                        msg = {
                            "header": {
                                "stamp": {"sec": ts // 10**9, "nanosec": ts % 10**9},
                                "frame_id": "base_link",
                            },
                            "linear_acceleration": {"x": c[0], "y": c[1], "z": c[2]},
                            "orientation": {"roll": c[3], "pitch": c[4], "yaw": c[5]},
                            "yaw_rate": c[6],
                            "speed": c[7],
                            "position": {"x": c[8], "y": c[9]},
                            "distance": c[10],
                            "lap": 1,
                        }
                        events.append((ts, 0, json.dumps(msg).encode()))
                elif topic == "/platform/state":
                    cols = np.stack(
                        [
                            0.5 * np.sin(0.7 * t),
                            1.5 * np.sin(1.1 * t),
                            0.1 * np.sin(2 * t),
                            0.02 * np.sin(0.9 * t),
                            0.015 * np.sin(0.4 * t),
                        ],
                        axis=1,
                    ).tolist()
                    for i in range(t.size):
                        c = cols[i]
                        ts = int(tns[i])
                        msg = {
                            "header": {
                                "stamp": {"sec": ts // 10**9, "nanosec": ts % 10**9},
                                "frame_id": "platform",
                            },
                            "linear_acceleration": {"x": c[0], "y": c[1], "z": c[2]},
                            "orientation": {"roll": c[3], "pitch": c[4]},
                        }
                        events.append((ts, 1, json.dumps(msg).encode()))
                else:
                    p = (0.3 + 0.1 * np.sin(0.5 * t[:, None] + np.arange(8))).tolist()
                    for i in range(t.size):
                        ts = int(tns[i])
                        msg = {
                            "header": {
                                "stamp": {"sec": ts // 10**9, "nanosec": ts % 10**9},
                                "frame_id": "seat",
                            },
                            "inner_pressure_bar": p[i],
                        }
                        events.append((ts, 2, json.dumps(msg).encode()))
            events.sort(key=lambda e: (e[0], e[1]))
            chan = [ids[t] for t in rates]
            for ts, ci, data in events:
                w.add_message(chan[ci], log_time=ts, data=data, publish_time=ts)
            n_msgs += len(events)
        w.finish()
    return n_msgs, time.perf_counter() - t0


DECODE = r"""
import sys, time, json
sys.path.insert(0, {root!r})
from importers.mcap_file import McapReader
from pathlib import Path
r = McapReader(Path({path!r}))
names = [c.name for c in r.channels() if c.numeric and 'header' not in c.name]
t0, c0 = time.perf_counter(), time.process_time()
raw = r.read(names)
dt, cpu = time.perf_counter() - t0, time.process_time() - c0
print(json.dumps({{"seconds": dt, "cpu": cpu, "messages": r.info["messages_decoded"], "fields": len(names)}}))
"""

REFERENCE = r"""
import sys, time, json
from mcap.reader import make_reader
n = 0; t0, c0 = time.perf_counter(), time.process_time()
with open({path!r}, "rb") as fh:
    for _s, _c, m in make_reader(fh).iter_messages():
        d = json.loads(m.data); n += 1
        if n >= {limit}: break
dt, cpu = time.perf_counter() - t0, time.process_time() - c0
print(json.dumps({{"seconds": dt, "cpu": cpu, "messages": n}}))
"""

LOAD = r"""
import sys, time, json, gc, hashlib
sys.path.insert(0, {root!r})
def rss(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
import importers, importers.mcap_file, importers._jsonscan, scipy.signal, pyarrow
from tests.importers.writers import write_demo_mcap
# warm the numba cache and imports on a tiny file so the baseline includes them
import tempfile, pathlib, warnings
warnings.simplefilter("ignore")
with tempfile.TemporaryDirectory() as d:
    importers.load_session(write_demo_mcap(pathlib.Path(d) / "w.mcap", 1.0))
gc.collect()
base = rss("VmRSS")
# reset the high-water mark so VmHWM measures this load only
open("/proc/self/clear_refs", "w").write("5")
t0, c0 = time.perf_counter(), time.process_time()
s = importers.load_session({path!r})
dt, cpu = time.perf_counter() - t0, time.process_time() - c0
peak = rss("VmHWM")
# the canonical table bit for bit: every column's name, type and values
h = hashlib.sha256()
for name in s.table.column_names:
    col = s.table.column(name)
    h.update(name.encode() + str(col.type).encode())
    h.update(col.to_numpy(zero_copy_only=False).tobytes())
meta = hashlib.sha256(json.dumps(s.metadata, sort_keys=True, default=str).encode()).hexdigest()
print(json.dumps({{"seconds": dt, "cpu": cpu, "rows": s.table.num_rows, "columns": s.table.num_columns,
                  "table_bytes": s.table.nbytes, "base_rss": base, "peak_rss": peak,
                  "table_sha256": h.hexdigest(), "metadata_sha256": meta}}))
"""

DEMO = r"""
import sys
sys.path.insert(0, {root!r})
from importers.synth import write_demo_session
write_demo_session({path!r})
"""


def run(code: str) -> dict:
    out = run_plain(code)
    return json.loads(out.strip().splitlines()[-1])


def run_plain(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    if out.returncode:
        raise SystemExit(out.stderr)
    return out.stdout


def _load_side_by_side(
    root: Path, old: Path | None, path: Path, repeat: int
) -> tuple[dict, dict | None, list[tuple[float, float]]]:
    """``load_session`` from this tree and (``old``) the previous one, alternating; the best
    wall time of each, and the load average after every run."""
    new_runs, old_runs, loads = [], [], []
    for _ in range(repeat):
        for tree, runs in ((root, new_runs), (old, old_runs)):
            if tree is None:
                continue
            runs.append(run(LOAD.format(root=str(tree), path=str(path))))
            la = os.getloadavg()
            loads.append((la[0], la[1]))
    best_new = min(new_runs, key=lambda r: r["seconds"])
    best_old = min(old_runs, key=lambda r: r["seconds"]) if old_runs else None
    for runs in (new_runs, old_runs):
        if len({(r["table_sha256"], r["metadata_sha256"]) for r in runs}) > 1:
            raise SystemExit(f"{path}: load_session gave different tables run to run")
    return best_new, best_old, loads


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="session length [min]")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "import.md")
    ap.add_argument("--old", type=Path, default=None, help="checkout of the previous code")
    ap.add_argument("--repeat", type=int, default=3, help="load_session runs per tree")
    ap.add_argument("--session", type=Path, default=None, help="reuse this MCAP")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="asreplay-bench-") as tmp:
        path = args.session or Path(tmp) / "session.mcap"
        if args.session is None:
            n, wsec = write_session(path, args.minutes)
            print(f"wrote {n:,} messages, {path.stat().st_size / 1e6:.0f} MB in {wsec:.0f} s")
        size = path.stat().st_size
        demo = Path(tmp) / "demo.mcap"
        run_plain(DEMO.format(root=str(ROOT), path=str(demo)))
        dec = run(DECODE.format(root=str(ROOT), path=str(path)))
        n = dec["messages"]
        ref = run(REFERENCE.format(path=str(path), limit=300_000))
        load, old, loads = _load_side_by_side(ROOT, args.old, path, args.repeat)
        demo_new = run(LOAD.format(root=str(ROOT), path=str(demo)))
        demo_old = run(LOAD.format(root=str(args.old), path=str(demo))) if args.old else None
    dec_rate = dec["messages"] / dec["seconds"]
    dec_cpu_rate = dec["messages"] / dec["cpu"]
    ref_rate = ref["messages"] / ref["seconds"]
    ref_cpu_rate = ref["messages"] / ref["cpu"]
    load_avg = os.getloadavg()
    mem_x = (load["peak_rss"] - load["base_rss"]) / load["table_bytes"]
    e2e = n / load["seconds"]
    minutes = load["rows"] / 1000.0 / 60.0
    rows = [
        ("messages in the file", f"{n:,} ({minutes:.0f} min)", ""),
        ("file size", f"{size / 1e6:.0f} MB (zstd chunks)", ""),
        (
            "load_session end to end, wall clock",
            f"{e2e / 1e6:.2f} M msg/s ({load['seconds']:.2f} s)",
            f"floor {FLOOR_END_TO_END_MSG_S / 1e6:.0f} M msg/s: "
            f"{'PASS' if e2e >= FLOOR_END_TO_END_MSG_S else 'FAIL'} at this load",
        ),
        (
            "load_session end to end per CPU-second (all threads)",
            f"{n / load['cpu'] / 1e6:.2f} M msg/s",
            f"{load['cpu']:.2f} CPU-s for {load['seconds']:.2f} s wall",
        ),
    ]
    if old is not None:
        rows += [
            (
                "previous code (--old), same file, alternating runs",
                f"{n / old['seconds'] / 1e6:.2f} M msg/s ({old['seconds']:.2f} s)",
                f"{old['cpu']:.2f} CPU-s; this code {old['seconds'] / load['seconds']:.2f}x "
                f"faster (wall), {old['cpu'] / load['cpu']:.2f}x less CPU",
            ),
            (
                "canonical table and metadata, this code vs previous",
                "identical"
                if (load["table_sha256"], load["metadata_sha256"])
                == (old["table_sha256"], old["metadata_sha256"])
                else "DIFFERENT",
                f"SHA-256 of every column's bytes {load['table_sha256'][:16]}...",
            ),
            (
                "demo session (asreplay demo), this code vs previous",
                "identical"
                if demo_old is not None
                and (demo_new["table_sha256"], demo_new["metadata_sha256"])
                == (demo_old["table_sha256"], demo_old["metadata_sha256"])
                else "DIFFERENT",
                f"{demo_new['rows']:,} rows, table SHA-256 {demo_new['table_sha256'][:16]}...",
            ),
        ]
    rows += [
        (
            "columnar decode (importers.mcap_file), wall clock",
            f"{dec_rate / 1e6:.2f} M msg/s",
            f"floor {FLOOR_MSG_S / 1e6:.0f} M msg/s: {'PASS' if dec_rate >= FLOOR_MSG_S else 'FAIL'}",
        ),
        (
            "columnar decode per CPU-second (all threads)",
            f"{dec_cpu_rate / 1e6:.2f} M msg/s",
            f"{dec['cpu']:.2f} CPU-s for {dec['seconds']:.2f} s wall",
        ),
        (
            "reference: mcap iter_messages + json.loads",
            f"{ref_rate / 1e6:.3f} M msg/s",
            f"per CPU-s {ref_cpu_rate / 1e6:.3f} M; columnar {dec_rate / ref_rate:.1f}x faster (wall)",
        ),
        (
            "canonical table",
            f"{load['rows']:,} rows x {load['columns']} cols = {load['table_bytes'] / 1e6:.0f} MB",
            "",
        ),
        (
            "peak RSS above baseline during load_session",
            f"{(load['peak_rss'] - load['base_rss']) / 1e6:.0f} MB",
            f"{mem_x:.2f}x the table; floor < {FLOOR_MEM_X:.0f}x: {'PASS' if mem_x < FLOOR_MEM_X else 'FAIL'}",
        ),
    ]
    w = max(len(r[0]) for r in rows)
    for r in rows:
        print(f"{r[0]:<{w}}  {r[1]:<32} {r[2]}")
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load_range = f"{min(a for a, _ in loads):.1f}-{max(a for a, _ in loads):.1f}" if loads else "?"
    md = [
        "# Import benchmark",
        "",
        f"`benchmarks/bench_import.py --minutes {args.minutes:g}"
        + (" --old <previous code>" if args.old else "")
        + f" --repeat {args.repeat}`, "
        f"{dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}, {cpu}, {os.cpu_count()} cores "
        "(shared with other jobs while measured: 1-minute load average "
        f"{load_range} after the load_session runs, {load_avg[0]:.1f} / {load_avg[1]:.1f} / "
        f"{load_avg[2]:.1f} at the end), Python {platform.python_version()}.",
        "",
        "Session: demo layout (vehicle 500 Hz, platform 1 kHz, seat 100 Hz; JSON as `json.dumps` "
        "writes it), resampled to 1 kHz. End to end is `importers.load_session` from the file "
        "to the canonical Arrow table: decompression, CRC, decoding, units, resampling, the "
        "plausibility gate (#9) and the cross-checks against the summary section (#15); the "
        "best wall time of the runs.",
        "",
        "| measure | value | note |",
        "|---|---|---|",
        *[f"| {a} | {b} | {c} |" for a, b, c in rows],
        "",
        "Two worker threads decompress, check and decode chunks (zstandard, libdeflate's CRC-32 "
        "and the numba kernels release the GIL) while the main thread reads the file and keeps "
        "the records in order; the resampler runs its compiled kernels on two threads. On a "
        "machine whose cores are busy with other jobs the threads run about as fast as one, "
        "which is why the CPU time is given beside the wall time: at the load above, the wall "
        "time says little about an idle machine.",
        "",
        "Peak memory is the process's RSS high-water mark (`/proc/self/status` VmHWM, reset "
        "before the call) minus its RSS after imports and a warm-up import; it includes the "
        "decoded raw channels, the resampled columns and the Arrow table.",
        "",
    ]
    # hand-written notes (a profile, how the figures came about) below NOTES are kept
    notes = ""
    if args.out.is_file() and NOTES in args.out.read_text():
        notes = args.out.read_text()[args.out.read_text().index(NOTES) :]
    args.out.write_text("\n".join(md) + ("\n" + notes if notes else ""))
    print(f"wrote {args.out}")
    same = old is None or (
        (load["table_sha256"], load["metadata_sha256"])
        == (old["table_sha256"], old["metadata_sha256"])
        and demo_old is not None
        and (demo_new["table_sha256"], demo_new["metadata_sha256"])
        == (demo_old["table_sha256"], demo_old["metadata_sha256"])
    )
    if not same:
        raise SystemExit("the canonical tables differ from the previous code's")


if __name__ == "__main__":
    main()
