"""Benchmark: synthesizing and writing the demo session (``importers.synth``).

Each case runs in a fresh subprocess (wall time split into synthesis and MCAP writing, peak
RSS), in a temporary folder:

* ``opening``: the default 30 s session (48 k messages); target well under 2 s;
* ``lap``: one flying lap of the 5.05 km track;
* ``hour``: ``--minutes`` (default 60) of laps, 5.76 M messages for an hour; target < 90 s;
* the straightforward reference, side by side on the opening: the same messages built as
  nested dicts, formatted with ``json.dumps`` and added one by one with
  ``mcap.writer.Writer.add_message`` (what the templates and the bulk writer replace).

Run: ``.venv/bin/python benchmarks/bench_synth.py [--minutes 60]``; writes benchmarks/synth.md.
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
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASE = r"""
import json, resource, sys, time
sys.path.insert(0, {root!r})
from pathlib import Path
from importers.synth import synthesize, write_session
from importers.synth.writer import DECIMATION
track, dur, out, mode = sys.argv[1], sys.argv[2], Path(sys.argv[3]), sys.argv[4]
dur = None if dur == "none" else float(dur)
t0 = time.perf_counter()
s = synthesize(track, 0, dur)
t1 = time.perf_counter()
if mode == "template":
    write_session(s, out)
else:
    from mcap.writer import CompressionType, Writer
    from importers.synth import writer as W
    with open(out, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library="reference")
        ch = {{}}
        for topic, (name, schema) in W.SCHEMAS.items():
            sid = w.register_schema(name, "jsonschema", json.dumps(schema).encode())
            ch[topic] = w.register_channel(topic, "json", sid)
        for i in range(s.t.size):
            ns = i * 1_000_000
            st = {{"sec": W.EPOCH_SEC + ns // 10**9, "nanosec": ns % 10**9}}
            lt = W.EPOCH_SEC * 10**9 + ns + W.LATENCY_NS
            if i % 2 == 0:
                m = {{"header": {{"stamp": st, "frame_id": "base_link"}},
                     "linear_acceleration": {{"x": float(s.chassis_ax[i]), "y": float(s.chassis_ay[i]), "z": float(s.chassis_az[i])}},
                     "orientation": {{"roll": float(s.chassis_roll[i]), "pitch": float(s.chassis_pitch[i]), "yaw": float(s.chassis_yaw[i])}},
                     "yaw_rate": float(s.chassis_yaw_rate[i]), "speed": float(s.chassis_speed[i]),
                     "position": {{"x": float(s.chassis_x[i]), "y": float(s.chassis_y[i])}},
                     "distance": float(s.chassis_distance[i]), "lap": int(s.lap[i])}}
                w.add_message(ch["/vehicle/state"], lt, json.dumps(m).encode(), lt)
            m = {{"header": {{"stamp": st, "frame_id": "platform"}},
                 "linear_acceleration": {{"x": float(s.cueing_ax[i]), "y": float(s.cueing_ay[i]), "z": float(s.cueing_az[i])}},
                 "orientation": {{"roll": float(s.cueing_roll[i]), "pitch": float(s.cueing_pitch[i])}}}}
            w.add_message(ch["/platform/state"], lt, json.dumps(m).encode(), lt)
            if i % 10 == 0:
                m = {{"header": {{"stamp": st, "frame_id": "seat"}},
                     "inner_pressure_bar": [float(v) / 1e5 for v in s.recorded_pc[i]]}}
                w.add_message(ch["/seat/command"], lt, json.dumps(m).encode(), lt)
        w.finish()
t2 = time.perf_counter()
n = s.t.size
msgs = sum(len(range(0, n, d)) for d in DECIMATION.values())
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({{"synth_s": t1 - t0, "write_s": t2 - t1, "messages": msgs,
                  "cpu_s": ru.ru_utime + ru.ru_stime,
                  "duration_s": s.duration_s, "bytes": out.stat().st_size,
                  "peak_rss_mb": ru.ru_maxrss / 1024}}))
"""


def run(track: str, dur: float | None, mode: str, tmp: Path) -> dict[str, float]:
    out = tmp / f"{track}-{mode}-{dur}.mcap"
    code = CASE.format(root=str(ROOT))
    res = subprocess.run(
        [sys.executable, "-c", code, track, "none" if dur is None else str(dur), str(out), mode],
        check=True,
        capture_output=True,
        text=True,
    )
    out.unlink(missing_ok=True)
    return dict(json.loads(res.stdout.strip().splitlines()[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the long session")
    args = ap.parse_args()
    cases = [
        ("opening (30 s), templates", "opening", None, "template"),
        ("opening (30 s), json.dumps reference", "opening", None, "reference"),
        ("lap (one flying lap)", "lap", None, "template"),
        (f"{args.minutes:g} min of laps", "lap", args.minutes * 60.0, "template"),
    ]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        run("opening", 1.0, "template", Path(tmp))  # warm the numba cache
        for label, track, dur, mode in cases:
            r = run(track, dur, mode, Path(tmp))
            total = r["synth_s"] + r["write_s"]
            rows.append(
                f"| {label} | {r['duration_s']:.0f} | {r['messages']:,} | {r['synth_s']:.2f} | "
                f"{r['write_s']:.2f} | {total:.2f} | {r['cpu_s']:.1f} | "
                f"{r['messages'] / r['write_s'] / 1e3:.0f} | "
                f"{r['bytes'] / 1e6:.1f} | {r['peak_rss_mb']:.0f} |"
            )
            print(rows[-1], flush=True)
    header = (
        "| case | session [s] | messages | synthesize [s] | write [s] | total [s] | "
        "process CPU [s] | write k msg/s | file [MB] | peak RSS [MB] |\n"
        "|---|---|---|---|---|---|---|---|---|---|"
    )
    md = (
        "# Demo session synthesizer benchmark\n\n"
        f"`benchmarks/bench_synth.py`, {dt.date.today().isoformat()}, {platform.machine()} "
        f"{platform.processor() or ''}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, load average {os.getloadavg()[0]:.1f} at the end "
        "(the machine is shared: wall times above CPU times mean the process waited for a "
        "core). Each case in a fresh process (numba cache warm); times are wall clock, "
        "process CPU includes the interpreter's start-up.\n\n"
        f"{header}\n" + "\n".join(rows) + "\n\n"
        "Targets: the 30 s opening well under 2 s; an hour under 90 s (on an idle machine: "
        "compare the process CPU column). The reference row is the straightforward way: every "
        "message built as nested dicts, formatted with `json.dumps` (full float64 digits) and "
        "added one by one with `mcap.writer.Writer.add_message`. The synthesizer formats rows "
        "of floats with `%` templates (`%.9g`) and adds them by the block with "
        "`importers.synth._mcapbulk.BulkWriter`, which writes the same bytes as `Writer` "
        "(tests/synth/test_writer.py compares them).\n"
    )
    (ROOT / "benchmarks" / "synth.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
