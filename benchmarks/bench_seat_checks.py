"""Benchmark of the platform–seat conflict, headroom and chain-response analyses on one hour.

One hour at 1 kHz (3.6 M samples), seven schemes: what :func:`replay.pipeline.run_results`
adds to a run (``seat_checks`` and ``response`` stages). The chain responses (16 chains: the
reference, the passive seat and two per scheme) are measured side by side with the
straightforward way in the same run: ``scipy.signal.welch``/``csd`` on the full-rate signals of
each chain and a full-length FFT cross-correlation; the two estimates are compared on the
identified bins.

Usage::

    .venv/bin/python benchmarks/bench_seat_checks.py            # writes benchmarks/seat_checks.md
    .venv/bin/python benchmarks/bench_seat_checks.py --minutes 10 --no-write
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
from scipy import signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reports.metrics_config import MetricsConfig  # noqa: E402
from reports.seat_checks import (  # noqa: E402
    headroom_summary,
    scheme_conflict,
    session_conflict_summary,
    session_responses,
)

SCHEMES = 7
FS = 1000.0


def _lowpass(x: np.ndarray, hz: float, order: int = 2) -> np.ndarray:
    return signal.sosfilt(signal.butter(order, hz, fs=FS, output="sos"), x)


def tables(minutes: float, seed: int = 0) -> tuple[pa.Table, np.ndarray, dict[str, pa.Table]]:
    """A models table and seven scheme tables with turn-like pressures, lags and noise."""
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * FS)
    t = np.arange(n) / FS
    ay = _lowpass(rng.standard_normal(n), 0.3, 2) * 40.0 + 0.2 * rng.standard_normal(n)
    ref = -4300.0 * ay
    cue = np.roll(-800.0 * ay, 120)
    hp = signal.butter(1, 1 / (2 * math.pi * 21.0), btype="high", fs=FS, output="sos")
    models = pa.table(
        {
            "t": t,
            "chassis_p_lat": ref,
            "chassis_p_lat_perceived": signal.sosfilt(hp, ref),
            "cueing_p_lat": cue,
            "cueing_p_lat_perceived": signal.sosfilt(hp, cue),
        }
    )
    schemes = {}
    for k in range(SCHEMES):
        delay = 40 + 15 * k
        p0 = np.roll(ref - cue, delay) * (0.8 + 0.05 * k) + 300.0 * rng.standard_normal(n)
        y = cue + p0
        pcl = 2e4 + 2.2 * np.maximum(p0, 0.0)
        pcr = 2e4 + 2.2 * np.maximum(-p0, 0.0)
        schemes[f"s{k}"] = pa.table(
            {
                "t": t,
                "pc_trunk_left": np.minimum(pcl, 1.5e5),
                "pc_trunk_right": np.minimum(pcr, 1.5e5),
                "y_total": y,
                "y_perceived": signal.sosfilt(hp, y),
                "pc_cut_trunk_left": np.maximum(pcl - 1.5e5, 0.0),
                "pc_cut_trunk_right": np.maximum(pcr - 1.5e5, 0.0),
            }
        )
    return models, ay, schemes


def straightforward(u: np.ndarray, y: np.ndarray, segment_s: float) -> tuple[np.ndarray, ...]:
    """Full-rate Welch spectra and a full-length FFT cross-correlation of one chain."""
    kw = {"fs": FS, "nperseg": int(segment_s * FS), "window": "hann", "detrend": "constant"}
    f, puu = signal.welch(u, **kw)
    _, pyy = signal.welch(y, **kw)
    _, puy = signal.csd(u, y, **kw)
    uc, yc = u - u.mean(), y - y.mean()
    rho = signal.correlate(yc, uc, mode="full", method="fft")
    lag = (int(np.argmax(np.abs(rho))) - (u.size - 1)) / FS
    return f, puy / puu, np.abs(puy) ** 2 / (puu * pyy), np.array([lag])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    load_before = os.getloadavg()
    models, ay, schemes = tables(args.minutes)
    cfg = MetricsConfig()
    t = models.column("t").to_numpy()
    # the first call loads (or compiles) the numba kernel: timed apart
    t0 = time.perf_counter()
    first = next(iter(schemes.values())).slice(0, 2000)
    scheme_conflict(models.slice(0, 2000), first, cfg)
    t_load = time.perf_counter() - t0

    t0 = time.perf_counter()
    for table in schemes.values():
        session_conflict_summary(t, scheme_conflict(models, table, cfg))
    t_conflict = time.perf_counter() - t0
    t0 = time.perf_counter()
    for table in schemes.values():
        headroom_summary(table, 1 / FS, 1.5e5, cfg)
    t_headroom = time.perf_counter() - t0

    t0 = time.perf_counter()
    resp = session_responses(models, ay, schemes, cfg)
    t_resp = time.perf_counter() - t0

    # the straightforward way, same chains, same run
    ref = models.column("chassis_p_lat_perceived").to_numpy()
    pairs = [(ay, ref), (ay, models.column("cueing_p_lat_perceived").to_numpy())]
    pairs.append((ref, models.column("cueing_p_lat_perceived").to_numpy()))
    for table in schemes.values():
        yp = table.column("y_perceived").to_numpy()
        pairs += [(ay, yp), (ref, yp)]
    t0 = time.perf_counter()
    plain = [straightforward(u, y, cfg.response_segment_s) for u, y in pairs]
    t_plain = time.perf_counter() - t0

    # agreement on the identified bins of the first scheme's reference -> perceived chain
    chain = resp["s0"]["reference_to_perceived"]
    f_ours = np.array(chain["freq_hz"])
    g_ours = np.array([np.nan if v is None else v for v in chain["gain"]])
    f_p, h_p, _, lag_p = plain[4]
    g_plain = np.interp(f_ours, f_p, np.abs(h_p))
    ok = np.isfinite(g_ours)
    agree = float(np.max(np.abs(g_ours[ok] / g_plain[ok] - 1))) if ok.any() else math.nan
    lag_ours = chain["latency_xcorr_s"]
    load_after = os.getloadavg()

    lines = [
        "# Platform–seat conflict, headroom and chain response",
        "",
        f"Measured {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC on {platform.node() or 'this machine'}"
        f" ({os.cpu_count()} cores), load average {load_before[0]:.1f} before, "
        f"{load_after[0]:.1f} after (the machine is shared: times are upper bounds).",
        f"Session: {args.minutes:g} min at 1 kHz ({t.size:,} samples), {SCHEMES} schemes; "
        "`benchmarks/bench_seat_checks.py`.",
        "",
        "| what | time |",
        "|---|---|",
        f"| conflict, {SCHEMES} schemes (both forms, session totals) | {t_conflict:.2f} s "
        f"(+ {t_load:.2f} s once per process: the numba kernel's cache load) |",
        f"| headroom, {SCHEMES} schemes | {t_headroom:.2f} s |",
        f"| chain responses, {len(pairs)} chains (shared decimation to 100 Hz) | {t_resp:.2f} s |",
        f"| the same chains, straightforward (full-rate welch/csd + FFT correlation) | "
        f"{t_plain:.2f} s ({t_plain / t_resp:.1f}× ours) |",
        "",
        f"Agreement (s0, reference → perceived): largest gain difference on the {int(ok.sum())} "
        f"identified bins {agree * 100:.2f} %; cross-correlation latency {lag_ours * 1e3:.1f} ms "
        f"(ours, refined at full rate) vs {lag_p[0] * 1e3:.1f} ms (full-length correlation); "
        "the chain's delay is 40 ms.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        (ROOT / "benchmarks" / "seat_checks.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
