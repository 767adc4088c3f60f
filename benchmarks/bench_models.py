"""Benchmark of the physics core (schemes/models/) against the straightforward scipy reference.

Run:  .venv/bin/python benchmarks/bench_models.py [--no-write]

Measures, side by side in one run, samples per second of
1. the trunk model (both variants) on one hour of 1 kHz band-limited driving (3.6 M samples),
   end to end through ``simulate_trunk``, twice (the two runs must be bit-identical), against
   ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-9 — the accuracy reference of the tests — and
   a looser rtol 1e-6) on a 2 s slice, scaled per sample; the accuracy of that slice is shown;
2. the bladder inverse (compiled monotone Newton) on 3.6 M samples against ``numpy.roots`` per sample;
3. the filters (vestibular, tactile high-pass, valve lag, 4.5 Butterworth) on 3.6 M samples
   against ``scipy.signal.lsim`` on 360 k samples, scaled per sample.

Writes benchmarks/models.md (numbers, machine, date). Data are synthesized in memory.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import scipy
import scipy.signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "models"))

from models_reference import trunk_radau  # noqa: E402

from schemes.models.adapters import BladderModel, HapticModel, TrunkModel  # noqa: E402
from schemes.models.filters import (  # noqa: E402
    VESTIBULAR_DEN,
    VESTIBULAR_NUM,
    tactile_highpass,
    valve_lag,
    vestibular_filter,
)
from schemes.models.parameters import BladderParameters, TrunkParameters  # noqa: E402

RATE = 1000.0


def drive(seconds: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Band-limited random driving at 1 kHz: lateral up to ~1 g, braking, roll of the body."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * RATE))
    t = np.arange(n) / RATE
    sos = scipy.signal.butter(4, 1.5, fs=RATE, output="sos")
    w = scipy.signal.sosfilt(sos, rng.standard_normal((3, n)), axis=1)
    w /= np.abs(w).max(axis=1, keepdims=True)
    ay = 8.0 * w[0] + 0.5 * np.sin(2 * np.pi * 2.3 * t)
    ax = 6.0 * w[1]
    roll = 0.03 * w[0] + 0.005 * w[2]
    return t, ay, ax, roll


def timed(fn, *args, **kw):
    """(result, wall seconds); the CPU seconds of the call are kept in ``timed.cpu``."""
    c0 = time.process_time()
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    timed.cpu = time.process_time() - c0  # type: ignore[attr-defined]
    return out, time.perf_counter() - t0


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, NumPy "
        f"{np.__version__}, SciPy {scipy.__version__}, numba {numba.__version__}, load average "
        f"{load:.1f} at start"
    )


def bench_trunk(rows: list[tuple[str, ...]], notes: list[str], cpu_best: dict[str, float]) -> None:
    params = TrunkParameters()
    # compile (or load the numba cache) outside the timings
    tw, ayw, axw, rw = drive(1.0)
    for variant in ("extended", "original"):
        TrunkModel(params).simulate(tw, ayw, axw, rw, variant)
    t, ay, ax, roll = drive(3600.0)
    ts, ays, axs, rs = t[:2000], ay[:2000], ax[:2000], roll[:2000]
    for variant in ("extended", "original"):
        r1, e1 = timed(TrunkModel(params).simulate, t, ay, ax, roll, variant)
        c1 = timed.cpu  # type: ignore[attr-defined]
        r2, e2 = timed(TrunkModel(params).simulate, t, ay, ax, roll, variant)
        c2 = timed.cpu  # type: ignore[attr-defined]
        same = all(a.tobytes() == b.tobytes() for a, b in zip(r1, r2, strict=True))
        cpu_best[variant] = min(c1, c2)
        rows.append(
            (
                f"trunk {variant}: simulate_trunk, 1 h at 1 kHz",
                f"{t.size / min(c1, c2):,.0f}",
                f"{e1:.3f} s / {e2:.3f} s (CPU {c1:.3f} s / {c2:.3f} s)",
                "bit-identical" if same else "DIFFERENT (not deterministic)",
            )
        )
        if not same:
            notes.append(f"trunk {variant}: two runs differ!")
        digest = hashlib.sha256(b"".join(a.tobytes() for a in r1)).hexdigest()
        other = subprocess.run(
            [sys.executable, __file__, "--digest", variant],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        rows.append(
            (
                "  determinism: sha256 of (d, v, z, p_lat), this and a fresh process",
                "",
                "",
                f"{digest[:16]}… {'same' if other == digest else 'DIFFERENT: ' + other[:16]}",
            )
        )
        if other != digest:
            notes.append(f"trunk {variant}: a fresh process gives a different result!")
        ours = TrunkModel(params).simulate(ts, ays, axs, rs, variant)
        for rtol in (1e-9, 1e-6):
            (d, v, z, p), e = timed(trunk_radau, ts, ays, axs, rs, params, variant, rtol=rtol)
            err = np.abs(ours.p_lat - p).max() / np.abs(p).max()
            rows.append(
                (
                    f"  reference: solve_ivp Radau rtol {rtol:g}, 2 s slice",
                    f"{ts.size / e:,.0f}",
                    f"{e:.2f} s (1 h: {e * t.size / ts.size / 3600:.1f} h)",
                    f"max abs(dp_lat) vs ours = {err:.1e} of peak",
                )
            )


def bench_bladder(rows: list[tuple[str, ...]]) -> None:
    rng = np.random.default_rng(1)
    prm = BladderParameters()
    n = 3_600_000
    p0 = rng.uniform(0.0, 1.2e5, n)
    eps = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.0, 0.02, n))
    BladderModel(prm).inverse(p0[:10], eps[:10])
    inv, e = timed(BladderModel(prm).inverse, p0, eps)
    rt = np.abs(BladderModel(prm).forward(inv.delta_r, eps) / np.where(p0 > 0, p0, 1.0) - 1.0)
    rows.append(
        (
            "bladder_inverse (compiled Newton), 3.6 M samples",
            f"{n / e:,.0f}",
            f"{e:.3f} s",
            f"round trip max rel err {rt[p0 > 0].max():.1e}",
        )
    )
    m = 2000
    g2 = 4.0 * prm.G_bl**2

    def roots_loop() -> np.ndarray:
        out = np.empty(m)
        for i in range(m):
            c = np.pi**2 * p0[i] ** 2
            r = np.roots([g2, g2 * eps[i], -c, -c * prm.r0])
            out[i] = max(x.real for x in r if abs(x.imag) <= 1e-9 * abs(r).max())
        return out

    ref, e = timed(roots_loop)
    diff = np.abs(ref - inv.delta_r[:m]).max() / inv.delta_r[:m].max()
    rows.append(
        (
            "  reference: numpy.roots per sample, 2 000 samples",
            f"{m / e:,.0f}",
            f"{e:.3f} s",
            f"max abs(dR) vs ours = {diff:.1e} of max",
        )
    )


def bench_filters(rows: list[tuple[str, ...]]) -> None:
    n = 3_600_000
    t = np.arange(n) / RATE
    rng = np.random.default_rng(2)
    u = scipy.signal.sosfilt(
        scipy.signal.butter(2, 5.0, fs=RATE, output="sos"), rng.standard_normal(n)
    )
    ref_n = 360_000
    cases = [
        ("vestibular_filter (3.13)", lambda tt, uu: vestibular_filter(tt, uu),
         (VESTIBULAR_NUM, VESTIBULAR_DEN)),
        ("tactile_highpass (3.17)", lambda tt, uu: tactile_highpass(tt, uu, 20.99),
         ([20.99, 0.0], [20.99, 1.0])),
        ("valve_lag (3.19)", lambda tt, uu: valve_lag(tt, uu, 0.1), ([1.0], [0.1, 1.0])),
        ("haptic_pressure_filtered (4.5)",
         lambda tt, uu: HapticModel().pressure_filtered(tt, uu, np.zeros_like(uu)),
         tuple(scipy.signal.butter(2, 2 * np.pi * 10.0, analog=True))),
    ]  # fmt: skip
    for name, fn, (num, den) in cases:
        fn(t[:10], u[:10])
        y, e = timed(fn, t, u)
        _, yr, _ = scipy.signal.lsim((num, den), u[:ref_n], t[:ref_n])
        if name.startswith("haptic"):
            prm = TrunkParameters()
            yr = prm.m * -yr / prm.A  # the pressure of the filtered a_y,drv (roll = 0)
        _, er = timed(scipy.signal.lsim, (num, den), u[:ref_n], t[:ref_n])
        diff = np.abs(y[:ref_n] - yr).max() / np.abs(yr).max()
        rows.append((f"{name}, 1 h at 1 kHz", f"{n / e:,.0f}", f"{e:.3f} s", ""))
        rows.append(
            (
                "  reference: scipy.signal.lsim, 6 min slice",
                f"{ref_n / er:,.0f}",
                f"{er:.2f} s",
                f"max abs diff {diff:.1e} of peak",
            )
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-write", action="store_true", help="print only, do not write models.md")
    ap.add_argument("--digest", metavar="VARIANT", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.digest:  # the fresh-process half of the determinism check
        t, ay, ax, roll = drive(3600.0)
        res = TrunkModel(TrunkParameters()).simulate(t, ay, ax, roll, args.digest)
        print(hashlib.sha256(b"".join(a.tobytes() for a in res)).hexdigest())
        return 0
    info = machine()
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    rows: list[tuple[str, ...]] = []
    notes: list[str] = []
    cpu_best: dict[str, float] = {}
    bench_trunk(rows, notes, cpu_best)
    bench_bladder(rows)
    bench_filters(rows)
    header = ("what", "samples/s", "wall", "check")
    table = ["| " + " | ".join(header) + " |", "|---|---:|---:|---|"]
    table += ["| " + " | ".join(r) + " |" for r in rows]
    for r in rows:
        print(f"{r[0]:<58} {r[1]:>14} {r[2]:>26}  {r[3]}")
    for n in notes:
        print("NOTE:", n)
    floor_ok = all(c < 2.0 for c in cpu_best.values())
    md = [
        "# Physics core benchmark",
        "",
        f"`.venv/bin/python benchmarks/bench_models.py` on {stamp}; {info}.",
        "The machine is shared (other jobs may be running, see the load average): every call "
        "is single-threaded; samples/s of the trunk model is from the CPU time of the better of "
        "two runs (the process's own time on one core), the wall times are shown next to it; "
        "the other rows are wall-clock.",
        "",
        *table,
        "",
        "Floor (issue #2): the trunk model processes one hour of 1 kHz data in under 2 s on one "
        f"core — {'met' if floor_ok else 'NOT met'} for both variants in this run (CPU "
        + ", ".join(f"{k} {v:.2f} s" for k, v in cpu_best.items())
        + "), and the two runs are compared byte for byte.",
        "",
        "Method: the trunk model is a compiled (numba, no fast-math) third-order Runge-Kutta "
        "step for (d, v) with the exact exponential solution of the LuGre bristle equation in "
        "every stage, inputs linearly interpolated between samples, substeps where the sample "
        "step is long or the friction scale jumps; the filters are exact first-order-hold "
        "discretizations run as a compiled state-space loop; the bladder inverse is a "
        "monotone Newton iteration on the cubic 2.34 from an upper bound, compiled. The references are what one "
        "would write first with scipy: solve_ivp Radau on the same interpolated inputs, "
        "numpy.roots per sample, scipy.signal.lsim.",
        "",
    ]
    if not args.no_write:
        (ROOT / "benchmarks" / "models.md").write_text("\n".join(md))
        print("wrote benchmarks/models.md")
    return 0 if floor_ok and not notes else 1


if __name__ == "__main__":
    raise SystemExit(main())
