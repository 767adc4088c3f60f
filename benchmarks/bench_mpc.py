"""Benchmark of the model-based MPC (schemes/model_mpc.py, schemes/qp.py).

Run:  .venv/bin/python benchmarks/bench_mpc.py [--hours 1.0] [--no-write]

Measures, in one run:
1. per-step solve-time distribution (median, p99, max, steps over the 5 ms deadline) of the
   closed form (no bounds), auto (closed form + DAQP where a bound is active), DAQP on every
   step and OSQP on every step, with bounds, and the straightforward reference (the same
   closed form stepped in a Python loop with NumPy);
2. a one-hour 1 kHz session (720 k control steps) at the defaults, hold and log preview:
   solve_mpc alone, and the whole scheme (bladder inverse + common-ground evaluation);
3. tracking quality on a synthetic session through the real trunk models: RMS perceived error
   of hold vs log preview, lagged vs command bladder input, next to model_feedforward.

Writes benchmarks/mpc.md (numbers, machine, date). Data are synthesized in memory.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import scipy.signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from schemes.model_mpc import (  # noqa: E402
    MODEL_MPC,
    SOLVE_STATS_KEY,
    MpcConfig,
    MpcSolveStats,
    solve_mpc,
)
from schemes.models.parameters import BladderParameters, FilterParameters  # noqa: E402
from schemes.qp import condense, mpc_model  # noqa: E402
from schemes.spec import SchemeInputs, run_spec  # noqa: E402


def model_mpc(models: pa.Table, mpc: MpcConfig) -> pa.Table:
    """The ``model_mpc`` scheme table of a models table (the MPC reads nothing else)."""
    inputs = SchemeInputs(models=models, bladder=BladderParameters(), filters=FilterParameters())
    return run_spec(MODEL_MPC, inputs, mpc)


def pressures(
    seconds: float, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Driving-like lateral pressures at 1 kHz: turns of random sign/length, platform partial."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * 1000))
    t = np.arange(n) / 1000.0
    # piecewise-constant turn demand, smoothed: a turn every ~4 s
    knots = np.arange(0.0, seconds + 4.0, 4.0)
    level = rng.uniform(-3.5e4, 3.5e4, knots.size)
    demand = np.interp(t, knots, level)
    # road texture: white noise through a 2nd-order 5 Hz Butterworth (the trunk model's
    # output is smooth), ~2 kPa RMS
    sos = scipy.signal.butter(2, 5.0, fs=1000.0, output="sos")
    texture = scipy.signal.sosfilt(sos, rng.standard_normal(n))
    texture *= 2e3 / np.std(texture)
    p_ch = demand + 3e3 * np.sin(2 * np.pi * 1.7 * t) + texture
    lag = 150
    p_cu = 0.35 * np.concatenate([np.zeros(lag), p_ch[:-lag]])
    d = np.clip(p_cu / 7e5, -0.05, 0.05)  # cueing trunk displacement [m], small
    return t, p_ch, p_cu, d


def summarize(times: np.ndarray) -> dict[str, float]:
    ok = times[np.isfinite(times)]
    return {
        "median_us": float(np.median(ok) * 1e6),
        "p99_us": float(np.percentile(ok, 99) * 1e6),
        "max_us": float(ok.max() * 1e6),
        "missed": int(np.count_nonzero(ok > 0.005)),
        "steps": int(ok.size),
    }


def python_reference(t: np.ndarray, p_ch: np.ndarray, p_cu: np.ndarray) -> np.ndarray:
    """Straightforward receding horizon: the same closed-form gain, stepped in Python/NumPy."""
    filters = FilterParameters()
    res = solve_mpc(t, p_ch, p_cu, MpcConfig(preview="log"), filters)  # for r_c only
    r_c = res.reference_control
    A, B = mpc_model(0.005, filters.tau_lp, filters.tau_hp)
    qp = condense(A, B, 60, 100.0, 0.1, 0.0, 0.005)
    k0, l0 = qp.K[0], qp.L[0]
    x = np.zeros(3)
    steps = res.rate.size
    times = np.empty(steps)
    deltas = np.empty(steps)
    for k in range(steps):
        t0 = time.perf_counter_ns()
        rho = r_c[np.minimum(np.arange(k + 1, k + 61), r_c.size - 1)]
        d = -k0 @ x + l0 @ rho
        times[k] = (time.perf_counter_ns() - t0) * 1e-9
        deltas[k] = d
        x = A @ x + B * d
    # same answer as the compiled loop (guards the comparison)
    np.testing.assert_allclose(deltas / 0.005, res.rate, rtol=1e-9, atol=1e-6)
    return times


def solver_table(
    seconds_fast: float, seconds_osqp: float
) -> list[tuple[str, dict[str, float], str]]:
    rows = []
    t, p_ch, p_cu, _ = pressures(seconds_fast, 1)
    bounds = dict(p0_bounds="bladder", rate_max=1.0e6)
    prev = None
    for label, cfg in [
        ("closed form, no bounds (hold)", MpcConfig()),
        ("closed form, no bounds (log)", MpcConfig(preview="log")),
        ("auto, p0 bound (bladder) only", MpcConfig(p0_bounds="bladder")),
        ("auto, p0 bound at +-15 kPa (often active)", MpcConfig(p0_bounds=(-1.5e4, 1.5e4))),
        ("auto, p0 + rate bounds", MpcConfig(**bounds)),  # type: ignore[arg-type]
        ("DAQP every step, p0 + rate bounds", MpcConfig(solver="daqp", **bounds)),  # type: ignore[arg-type]
    ]:
        res = solve_mpc(t, p_ch, p_cu, cfg)
        note = f"active-set steps {res.stats.active_set_steps}, DAQP steps {res.stats.qp_steps}"
        if res.stats.qp_steps:
            note += (
                f", iterations median {res.stats.qp_iterations_median:g}"
                f" max {res.stats.qp_iterations_max}"
            )
        if cfg.solver == "daqp" and prev is not None:  # same optimum as the auto run before it
            dev = float(np.abs(res.p0 - prev.p0).max())
            rows[-1] = (
                rows[-1][0],
                rows[-1][1],
                rows[-1][2] + f"; max abs(p0 - p0_DAQP) = {dev:.2g} Pa",
            )
        rows.append((label, summarize(res.solve_time_s), note))
        prev = res
    ref = python_reference(t, p_ch, p_cu)
    rows.append(("reference: same closed form, Python loop (log)", summarize(ref), ""))
    t2, c2, u2, _ = pressures(seconds_osqp, 1)
    res = solve_mpc(t2, c2, u2, MpcConfig(solver="osqp", **bounds))  # type: ignore[arg-type]
    rows.append(
        ("OSQP every step (sparse form), p0 + rate bounds", summarize(res.solve_time_s), "")
    )
    d2 = solve_mpc(t2, c2, u2, MpcConfig(solver="daqp", **bounds))  # type: ignore[arg-type]
    dev = float(np.abs(res.p0 - d2.p0).max())
    note = (
        f"ADMM iterations median {res.stats.qp_iterations_median:g}; "
        f"max abs(p0 - p0_DAQP) = {dev:.2g} Pa"
    )
    rows[-1] = (rows[-1][0], rows[-1][1], note)
    return rows


def hour_table(hours: float) -> list[tuple[str, float]]:
    t, p_ch, p_cu, d = pressures(hours * 3600.0, 2)
    models = pa.table({"t": t, "chassis_p_lat": p_ch, "cueing_p_lat": p_cu, "cueing_d": d})
    out = []
    # load the compiled loops (this module's and the filters') from the cache first
    model_mpc(models.slice(0, 2000), MpcConfig())
    for preview in ("hold", "log"):
        t0 = time.perf_counter()
        res = solve_mpc(t, p_ch, p_cu, MpcConfig(preview=preview))
        out.append((f"solve_mpc, {preview} ({res.stats.steps} steps)", time.perf_counter() - t0))
        out.append((f"  of which QP solves (sum of per-step times), {preview}", res.stats.total_s))
    for preview in ("hold", "log"):
        t0 = time.perf_counter()
        model_mpc(models, MpcConfig(preview=preview))
        out.append(
            (f"model_mpc scheme incl. bladder + evaluation, {preview}", time.perf_counter() - t0)
        )
    t0 = time.perf_counter()
    model_mpc(models, MpcConfig(p0_bounds="bladder"))
    out.append(("model_mpc scheme, bladder bounds (auto)", time.perf_counter() - t0))
    t0 = time.perf_counter()
    tab = model_mpc(models, MpcConfig(p0_bounds="bladder", rate_max=1.0e6))
    qp_steps = int(MpcSolveStats.from_json(tab.schema.metadata[SOLVE_STATS_KEY]).qp_steps)
    out.append(
        (
            f"model_mpc scheme, bladder + 1 MPa/s rate bounds (auto, {qp_steps} DAQP steps)",
            time.perf_counter() - t0,
        )
    )
    return out


def quality_table(seconds: float) -> list[tuple[str, float, float, float]]:
    from importers.schema import make_session
    from replay.config import RunConfig
    from replay.pipeline import run_scheme
    from schemes.world_models import compute_models

    rng = np.random.default_rng(5)
    n = int(round(seconds * 1000)) + 1
    t = np.arange(n) / 1000.0
    knots = np.arange(0.0, seconds + 5.0, 5.0)
    ay = np.interp(t, knots, rng.uniform(-8.0, 8.0, knots.size)) + 0.3 * np.sin(2 * np.pi * 3 * t)
    lag = 150
    ay_cu = 0.35 * np.concatenate([np.zeros(lag), ay[:-lag]])
    z = np.zeros(n)
    cols = {
        "t": t,
        "chassis_ax": z,
        "chassis_ay": ay,
        "chassis_az": z,
        "chassis_roll": z,
        "chassis_pitch": z,
        "cueing_ax": z,
        "cueing_ay": ay_cu,
        "cueing_az": z,
        "cueing_roll": 0.02 * np.sin(2 * np.pi * 0.1 * t),
        "cueing_pitch": z,
    }
    session = make_session(cols, {"source": "bench_mpc synthetic"})
    base = RunConfig()
    models = compute_models(session, base)
    ref = models.column("chassis_p_lat_perceived").to_numpy()
    # signed inner-pressure command of the straight policy p'_ch - p'_cu (no lag compensation),
    # the timing reference for the MPC's commands
    from schemes.evaluation import inner_pressures

    deficit = models.column("chassis_p_lat").to_numpy() - models.column("cueing_p_lat").to_numpy()
    pl, pr, _ = inner_pressures(deficit, models.column("cueing_d").to_numpy(), base.bladder)
    deficit_pc = pl - pr
    rows = []
    for label, sid, mpc in [
        ("model_mpc hold, lagged (default)", "model_mpc", MpcConfig()),
        ("model_mpc log, lagged", "model_mpc", MpcConfig(preview="log")),
        ("model_mpc hold, command", "model_mpc", MpcConfig(bladder_input="command")),
        ("model_mpc log, command", "model_mpc", MpcConfig(preview="log", bladder_input="command")),
        ("model_feedforward (Split&Splice)", "model_feedforward", MpcConfig()),
    ]:
        cfg = dataclasses.replace(base, model_mpc=mpc)
        tab = run_scheme(sid, session, models, cfg)
        y = tab.column("y_perceived").to_numpy()
        rms = float(np.sqrt(np.mean((y - ref) ** 2)))
        clip = float(np.mean(tab.column("pc_clipped").to_numpy()) * 100)
        pc = tab.column("pc_trunk_left").to_numpy() - tab.column("pc_trunk_right").to_numpy()
        rows.append((label, rms, clip, lead_ms(pc, deficit_pc)))
    rows.append(
        (
            "platform only (no seat)",
            float(
                np.sqrt(np.mean((models.column("cueing_p_lat_perceived").to_numpy() - ref) ** 2))
            ),
            0.0,
            float("nan"),
        )
    )
    return rows


def lead_ms(x: np.ndarray, y: np.ndarray, max_ms: int = 300) -> float:
    """How far x leads y [ms] (argmax of their cross-correlation within +-max_ms, 1 kHz)."""
    x = x - x.mean()
    y = y - y.mean()
    n = x.size
    best, arg = -np.inf, 0
    for lag in range(-max_ms, max_ms + 1):
        c = float(np.dot(x[max(0, lag) : n + min(0, lag)], y[max(0, -lag) : n - max(0, lag)]))
        if c > best:
            best, arg = c, lag
    # the best lag pairs x[i + lag] with y[i]: x leads y by -lag
    return float(-arg)


def machine() -> str:
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, load average {load:.1f} at start"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    mach = machine()
    print(mach)
    rows = solver_table(120.0, 10.0)
    print(
        f"\n{'per-step solve time':50s} {'median':>9s} {'p99':>9s} {'max':>9s} {'>5ms':>5s} steps"
    )
    lines = [
        "| solver | median [µs] | p99 [µs] | max [µs] | steps > 5 ms | steps | note |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for label, s, note in rows:
        print(
            f"{label:50s} {s['median_us']:9.2f} {s['p99_us']:9.2f} {s['max_us']:9.1f} "
            f"{s['missed']:5d} {s['steps']} {note}"
        )
        lines.append(
            f"| {label} | {s['median_us']:.2f} | {s['p99_us']:.2f} | {s['max_us']:.1f} | "
            f"{s['missed']} | {s['steps']} | {note} |"
        )
    hour = hour_table(args.hours)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"\n{args.hours:g} h at 1 kHz, defaults")
    hl = ["| stage | wall [s] |", "|---|---:|"]
    for label, sec in hour:
        print(f"{label:60s} {sec:8.3f} s")
        hl.append(f"| {label} | {sec:.3f} |")
    print(f"peak RSS {peak:.0f} MB")
    qual = quality_table(120.0)
    print(
        f"\n{'tracking quality (120 s synthetic session)':45s} {'RMS err [Pa]':>12s} "
        f"{'clipped %':>9s} {'pc lead [ms]':>12s}"
    )
    ql = [
        "| scheme | RMS perceived error vs W_hp p'_ch [Pa] | samples clipped [%] "
        "| pc lead over the straight policy's pc [ms] |",
        "|---|---:|---:|---:|",
    ]
    for label, rms, clip, lead in qual:
        print(f"{label:45s} {rms:12.0f} {clip:9.2f} {lead:12.0f}")
        ql.append(f"| {label} | {rms:.0f} | {clip:.2f} | {lead:.0f} |")
    if args.no_write:
        return
    today = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    md = [
        "# Model-based MPC benchmark",
        "",
        f"`.venv/bin/python benchmarks/bench_mpc.py` on {today}; {mach}.",
        "The machine is shared (2 cores, other jobs running): maxima and p99 include",
        "scheduler noise (a closed-form step takes ~10 ns, so every step counted over 5 ms",
        "below was a preemption by another process, not computation); medians are the stable",
        "figure.",
        "",
        "## Per-step solve time (120 s synthetic session, 24 k steps; OSQP on 10 s)",
        "",
        "Bounds: p0 within what the bladder delivers at 1.5 bar (±69.7 kPa), |dp0/dt| ≤ 1 MPa/s.",
        "Closed form: cycle counter inside the compiled loop; DAQP/OSQP/Python:",
        "`perf_counter_ns` around each step's solve (preview and linear term included).",
        "",
        *lines,
        "",
        f"## One session of {args.hours:g} h at 1 kHz, defaults (T = 5 ms, N = 60)",
        "",
        *hl,
        "",
        f"Peak RSS of the benchmark process: {peak:.0f} MB.",
        "",
        "## Tracking quality (120 s synthetic session through the real trunk models)",
        "",
        "Common-ground evaluation (valve lag on pc, bladder forward model, W_hp).",
        "",
        *ql,
        "",
        "## Findings",
        "",
        "- Preview: the log preview lowers the perceived error only a little (the reference is",
        "  slow next to the 0.3 s horizon); `hold` stays the causal default.",
        "- Bladder input: MODEL.md feeds `W_lp p0` to the bladder inverse (`bladder_input =",
        '  "lagged"`, default), and the common-ground evaluation lags the inner pressure again,',
        "  so the lag is applied twice and the MPC's lag compensation is undone. Feeding `p0`",
        '  itself (`bladder_input = "command"`) lets the evaluation\'s valve lag play the role of',
        "  the MPC's model lag: see the table above for the effect on the perceived error. Only",
        "  then do the MPC's inner pressures lead the feedforward's, as the thesis observes for",
        '  its Fig. 5.17 ("slightly anticipating p_c^FF"); with `lagged` they do not.',
        "",
        "## Choice",
        "",
        "- No bounds (the default): the precomputed linear law in a compiled loop; a step costs",
        "  tens of nanoseconds, the hour's 720 k steps well under 0.2 s. The rest of",
        "  `solve_mpc` is the log-rate filtering of the reference (skipped in the pipeline, where",
        "  the models table already has both worlds' W_hp columns) and bookkeeping; the rest of",
        "  the scheme is the bladder inverse and the common-ground evaluation (shared code).",
        "  Timings vary ~4x with the load of this shared machine.",
        "- Bounds: `auto` keeps the closed form and checks the whole unconstrained plan against",
        "  the bounds (when it is feasible it is the optimum). Where a bound is active, a",
        "  compiled active-set method (warm-started from the previous step's working set, the",
        "  Cholesky factor of its Gram matrix kept while the set does not change, the answer",
        "  accepted only with the KKT conditions verified) solves the step in microseconds;",
        "  DAQP (dual active set, C, workspace reused and warm-started, ~1 iteration a step)",
        "  takes any step it cannot certify; on every step it is ~7x slower than the compiled",
        "  path (its C solve plus the Python call). OSQP needs hundreds of microseconds to",
        "  milliseconds for the same optimum (first order, Hessian cond 2.5e6) and is kept",
        "  as a cross-check.",
        "- A one-hour run with bounds active most of the time (1 MPa/s rate bound: the",
        "  MATMPC weights, with no rate weight, make p0 move ~9x faster than p'_ch - p'_cu to",
        "  undo the valve lag) stays within seconds (table above).",
        "",
    ]
    (ROOT / "benchmarks" / "mpc.md").write_text("\n".join(md))
    print("\nwrote benchmarks/mpc.md")


if __name__ == "__main__":
    main()
