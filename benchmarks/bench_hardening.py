"""Benchmark: what the hardening of issue #15 costs.

Side by side in one process, alternating, so that the machine's load affects both alike:

* MCAP import (``McapReader.read`` of the demo topics' mapped fields) with the checks against
  the summary (per-chunk tally of channel ids and log times, the final comparison) and with
  them switched off;
* an MDF4 import (``load_session``) in a child process (the isolation that turns a native crash
  into an error) and in this process.

Run: ``.venv/bin/python benchmarks/bench_hardening.py [--minutes 10] [--repeat 3]``; writes
benchmarks/hardening.md.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def _mcap_fields() -> list[str]:
    fields = ["linear_acceleration.x", "linear_acceleration.y", "linear_acceleration.z"]
    fields += ["orientation.roll", "orientation.pitch"]
    return [f"{topic}.{f}" for topic in ("/vehicle/state", "/platform/state") for f in fields]


def time_mcap(path: Path, checks: bool) -> float:
    from importers.mcap_file import McapReader

    reader = McapReader(path)
    if not checks:
        reader._tally_chunk = lambda *a: None  # type: ignore[method-assign]
        reader._check_read = lambda: None  # type: ignore[method-assign]
    reader.channels()
    t0 = time.perf_counter()
    reader.read(_mcap_fields())
    return time.perf_counter() - t0


def write_mdf(path: Path, seconds: float, rate_hz: float = 200.0) -> None:
    import numpy as np
    from asammdf import MDF, Signal

    t = np.arange(int(seconds * rate_hz) + 1) / rate_hz
    names = ["chassis_ax", "chassis_ay", "chassis_az", "chassis_roll", "chassis_pitch"]
    names += [n.replace("chassis", "cueing") for n in names]
    mdf = MDF(version="4.10")
    mdf.append([Signal(np.sin(t + k), t, name=n) for k, n in enumerate(names)])
    mdf.save(path, overwrite=True)
    mdf.close()


def time_mdf(path: Path, isolated: bool) -> float:
    import importers.load as load

    original = load._in_isolated_child
    if not isolated:
        load._in_isolated_child = lambda: True  # as if already in a child: read in-process
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            load.load_session(path)
            return time.perf_counter() - t0
    finally:
        load._in_isolated_child = original


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0, help="MCAP session length [min]")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from bench_import import write_session

    load_before = Path("/proc/loadavg").read_text().split()[:3]
    with tempfile.TemporaryDirectory() as tmp:
        mcap = Path(tmp) / "s.mcap"
        n_msgs, _ = write_session(mcap, args.minutes)
        mdf = Path(tmp) / "s.mf4"
        write_mdf(mdf, 600.0)
        time_mcap(mcap, True)  # compile and warm the caches
        time_mdf(mdf, True)
        time_mdf(mdf, False)
        on, off, iso, inproc = [], [], [], []
        for _ in range(args.repeat):
            on.append(time_mcap(mcap, True))
            off.append(time_mcap(mcap, False))
            iso.append(time_mdf(mdf, True))
            inproc.append(time_mdf(mdf, False))
    load_after = Path("/proc/loadavg").read_text().split()[:3]
    med = statistics.median
    lines = [
        "# Hardening (issue #15): what the checks and the isolation cost",
        "",
        f"{dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}, {platform.node()}, "
        f"{os.cpu_count()} cores, load average before {' '.join(load_before)}, after "
        f"{' '.join(load_after)} (shared machine: the ratios are what counts; each pair "
        "measured alternately in one process).",
        "",
        "| what | with | without | ratio |",
        "|---|---|---|---|",
        f"| MCAP read, {args.minutes:g} min, {n_msgs:,} messages: checks against the summary | "
        f"{med(on):.3f} s | {med(off):.3f} s | {med(on) / med(off):.3f} |",
        f"| MDF4 import, 10 min at 200 Hz, 10 channels: in a child process | {med(iso):.3f} s | "
        f"{med(inproc):.3f} s (in-process) | {med(iso) / med(inproc):.2f} |",
        "",
        f"Medians of {args.repeat} runs each; all runs: MCAP with {[round(x, 3) for x in on]}, "
        f"without {[round(x, 3) for x in off]}; MDF isolated {[round(x, 3) for x in iso]}, "
        f"in-process {[round(x, 3) for x in inproc]}.",
        "",
    ]
    (ROOT / "benchmarks" / "hardening.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
