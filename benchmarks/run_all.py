"""Run every benchmark in turn (``make bench``); each writes its figures to benchmarks/<area>.md.

Run on a quiet machine: the figures are wall-clock times on the cores this machine has.
Usage: ``.venv/bin/python benchmarks/run_all.py [area ...]`` (areas: models, import, synth,
mpc, run, rerun, reports, hardening, plausibility, sweep, seat_checks; default all).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
AREAS = (
    "models",
    "import",
    "synth",
    "mpc",
    "run",
    "rerun",
    "reports",
    "hardening",
    "plausibility",
    "sweep",
    "seat_checks",
)


def main(argv: list[str]) -> int:
    areas = argv or list(AREAS)
    unknown = [a for a in areas if a not in AREAS]
    if unknown:
        print(f"unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(AREAS)}")
        return 2
    failed = []
    for area in areas:
        script = HERE / f"bench_{area}.py"
        print(f"== {script.name}", flush=True)
        t0 = time.perf_counter()
        code = subprocess.call([sys.executable, str(script)])
        print(f"== {script.name}: exit {code} after {time.perf_counter() - t0:.0f} s", flush=True)
        if code:
            failed.append(area)
    if failed:
        print(f"failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
