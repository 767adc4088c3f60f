"""Benchmark: importing a one-hour, 1 kHz JSON MCAP session.

Writes (in a temporary folder) an MCAP in the demo layout of docs/ARCHITECTURE.md:
``/vehicle/state`` 500 Hz, ``/platform/state`` 1 kHz, ``/seat/command`` 100 Hz (5.76 M messages
for an hour; payloads as ``json.dumps`` writes them, full float64 precision; zstd chunks of
1 MiB as the ``mcap`` Writer makes them). Then, each in a fresh subprocess:

* the columnar decoder (``importers.mcap_file``): messages/s over the whole file;
* the straightforward reference: ``mcap.reader.make_reader(...).iter_messages()`` +
  ``json.loads`` on the first 300 k messages (extrapolated messages/s);
* ``importers.load_session`` (decode + units + resampling to 1 kHz + validation): wall time and
  peak RSS above the interpreter's baseline, against the size of the canonical table.

Run: ``.venv/bin/python benchmarks/bench_import.py [--minutes 60]``; writes benchmarks/import.md.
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

FLOOR_MSG_S = 1e6
FLOOR_MEM_X = 3.0
ISSUE_REFERENCE_MSG_S = 130e3  # the pure-Python mcap reader, as measured in issue #3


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
import sys, time, json, gc
sys.path.insert(0, {root!r})
def rss(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
import importers, importers.mcap_file, importers._jsonscan, scipy.signal, pyarrow
from tests.importers.writers import write_demo_mcap
# warm the numba cache and imports on a tiny file so the baseline includes them
import tempfile, pathlib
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
print(json.dumps({{"seconds": dt, "cpu": cpu, "rows": s.table.num_rows, "columns": s.table.num_columns,
                  "table_bytes": s.table.nbytes, "base_rss": base, "peak_rss": peak}}))
"""


def run(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    if out.returncode:
        raise SystemExit(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="session length [min]")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "import.md")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="asreplay-bench-") as tmp:
        path = Path(tmp) / "session.mcap"
        n, wsec = write_session(path, args.minutes)
        size = path.stat().st_size
        print(f"wrote {n:,} messages, {size / 1e6:.0f} MB in {wsec:.0f} s")
        dec = run(DECODE.format(root=str(ROOT), path=str(path)))
        ref = run(REFERENCE.format(path=str(path), limit=300_000))
        load = run(LOAD.format(root=str(ROOT), path=str(path)))
    dec_rate = dec["messages"] / dec["seconds"]
    dec_cpu_rate = dec["messages"] / dec["cpu"]
    ref_rate = ref["messages"] / ref["seconds"]
    ref_cpu_rate = ref["messages"] / ref["cpu"]
    load_avg = os.getloadavg()
    mem_x = (load["peak_rss"] - load["base_rss"]) / load["table_bytes"]
    # the issue measured the reference at ~130 k msg/s; the ratio says how fast this machine
    # (and its sharing) ran the same pure-Python loop here
    speed = ISSUE_REFERENCE_MSG_S / ref_rate
    rows = [
        ("messages in the file", f"{n:,}", ""),
        ("file size", f"{size / 1e6:.0f} MB (zstd chunks)", ""),
        (
            "columnar decode (importers.mcap_file), wall clock",
            f"{dec_rate / 1e6:.2f} M msg/s",
            f"floor {FLOOR_MSG_S / 1e6:.0f} M msg/s: {'PASS' if dec_rate >= FLOOR_MSG_S else 'FAIL'}",
        ),
        (
            "columnar decode per CPU-second (all threads)",
            f"{dec_cpu_rate / 1e6:.2f} M msg/s",
            f"{dec['cpu']:.1f} CPU-s for {dec['seconds']:.1f} s wall",
        ),
        (
            "reference: mcap iter_messages + json.loads",
            f"{ref_rate / 1e6:.3f} M msg/s",
            f"per CPU-s {ref_cpu_rate / 1e6:.3f} M; columnar {dec_rate / ref_rate:.1f}x faster (wall)",
        ),
        (
            "columnar decode scaled to the issue's machine",
            f"{dec_rate * speed / 1e6:.2f} M msg/s",
            f"reference here {ref_rate / 1e3:.0f} k msg/s vs {ISSUE_REFERENCE_MSG_S / 1e3:.0f} k in the "
            f"issue: x{speed:.2f} (an estimate, not a measurement)",
        ),
        (
            "load_session wall time (decode + resample + validate)",
            f"{load['seconds']:.1f} s",
            f"{n / load['seconds'] / 1e6:.2f} M msg/s end to end; {load['cpu']:.1f} CPU-s",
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
    md = [
        "# Import benchmark",
        "",
        f"`benchmarks/bench_import.py --minutes {args.minutes:g}`, "
        f"{dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}, {cpu}, {os.cpu_count()} cores "
        "(shared with other jobs while measured: load average "
        f"{load_avg[0]:.1f} / {load_avg[1]:.1f} / {load_avg[2]:.1f} at the end), Python "
        f"{platform.python_version()}.",
        "",
        "Session: demo layout (vehicle 500 Hz, platform 1 kHz, seat 100 Hz; JSON as `json.dumps` "
        "writes it), resampled to 1 kHz.",
        "",
        "| measure | value | note |",
        "|---|---|---|",
        *[f"| {a} | {b} | {c} |" for a, b, c in rows],
        "",
        "Two worker threads decompress and decode chunks (zstandard and the numba kernels "
        "release the GIL); on a machine whose cores are busy with other jobs they run about as "
        "fast as one, which is why wall-clock and per-CPU-second rates are both given. The "
        "JSON payloads here are `json.dumps` output (17 significant digits); the demo writer's "
        "`%.9g` numbers decode faster.",
        "",
        "Peak memory is the process's RSS high-water mark (`/proc/self/status` VmHWM, reset "
        "before the call) minus its RSS after imports and a warm-up import; it includes the "
        "decoded raw channels, the resampled columns and the Arrow table.",
        "",
    ]
    args.out.write_text("\n".join(md))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
