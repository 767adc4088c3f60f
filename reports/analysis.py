"""Analysis of a run shared by every presentation: the HTML reports, the nightly, the CLI summary.

Numbers, not markup: the RMS error (:func:`rms_error`, on :func:`reports.metrics.rms` like
the per-turn figures), the
whole-session error of each scheme (:func:`session_errors`), the per-scheme summary of run.json
and of the terminal table (:func:`scheme_summary`, :func:`summary_rows`), the best scheme of
each turn (:func:`best_per_turn`) and the session's ranking (:func:`rank_schemes`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from replay.results import RunResults
from reports.metrics import BASELINE, MetricsConfig, rms

__all__ = [
    "baseline_rms",
    "best_per_turn",
    "format_duration",
    "format_kpa",
    "nanmean",
    "rank_schemes",
    "rms_error",
    "scheme_summary",
    "schemes_in",
    "session_errors",
    "summary_rows",
    "turn_list",
    "value_map",
]


def rms_error(y: np.ndarray, reference: np.ndarray) -> float:
    """Root mean square of ``y - reference``, in the unit of both (Pa for pressures).

    Parameters
    ----------
    y : array
        The signal, e.g. a scheme's perceived pressure ``y_perceived`` [Pa].
    reference : array
        The reference of the same length, e.g. ``chassis_p_lat_perceived`` [Pa].

    Returns
    -------
    float
        ``sqrt(mean((y - reference)**2))``; NaN for empty arrays.

    Examples
    --------
    >>> rms_error(np.array([3.0, -3.0]), np.zeros(2))
    3.0
    """
    return rms(np.asarray(y, dtype=np.float64) - np.asarray(reference, dtype=np.float64))


def turn_list(metrics: pa.Table) -> list[dict[str, Any]]:
    """One dict per turn occurrence (the metric table has one row per turn and scheme).

    Parameters
    ----------
    metrics : pa.Table
        The per-turn metrics (``turns.parquet``: one row per turn and scheme).
    """
    seen: dict[int, dict[str, Any]] = {}
    for row in metrics.select(
        ["occurrence", "turn_id", "lap", "direction", "t_entry", "t_apex", "t_exit", "s_apex"]
    ).to_pylist():
        seen.setdefault(row["occurrence"], row)
    return [seen[k] for k in sorted(seen)]


def schemes_in(metrics: pa.Table) -> list[str]:
    """The schemes of a metrics table, in their first-row order.

    Parameters
    ----------
    metrics : pa.Table
        The per-turn metrics (``turns.parquet``: one row per turn and scheme).
    """
    out: list[str] = []
    for s in metrics.column("scheme").to_pylist():
        if s not in out:
            out.append(s)
    return out


def value_map(metrics: pa.Table, metric: str) -> dict[tuple[int, str], float]:
    """``(occurrence, scheme) -> value`` of one metric (NaN where missing).

    Parameters
    ----------
    metrics : pa.Table
        The per-turn metrics (``turns.parquet``: one row per turn and scheme).
    metric : str
        A column of ``metrics`` (``reports.metrics.COLUMNS``).
    """
    occ = metrics.column("occurrence").to_pylist()
    sch = metrics.column("scheme").to_pylist()
    val = metrics.column(metric).to_pylist()
    return {
        (o, s): (math.nan if v is None else float(v)) for o, s, v in zip(occ, sch, val, strict=True)
    }


def nanmean(values: Sequence[float]) -> float:
    """Mean of the finite values (None, NaN and inf skipped); NaN when none is.

    Parameters
    ----------
    values : sequence of float
        Values in any one unit [any].
    """
    arr = np.asarray([v for v in values if v is not None], dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else math.nan


def best_per_turn(metrics: pa.Table, metric: str) -> dict[int, str]:
    """Occurrence -> the scheme (the passive seat excluded) with the lowest ``metric``.

    Parameters
    ----------
    metrics : pa.Table
        The per-turn metrics (``turns.parquet``: one row per turn and scheme).
    metric : str
        The metric to minimise (lower is better).
    """
    values = value_map(metrics, metric)
    best: dict[int, tuple[float, str]] = {}
    for (occ, scheme), v in values.items():
        if scheme == BASELINE or not math.isfinite(v):
            continue
        if occ not in best or v < best[occ][0]:
            best[occ] = (v, scheme)
    return {occ: s for occ, (_, s) in best.items()}


def session_errors(run: RunResults) -> dict[str, float]:
    """Whole-session RMS perceived error [Pa] per scheme (and the passive seat), full rate.

    Parameters
    ----------
    run : RunResults
        The run (its models and scheme tables).
    """
    ref = run.models.column("chassis_p_lat_perceived").to_numpy()
    out = {BASELINE: rms_error(run.models.column("cueing_p_lat_perceived").to_numpy(), ref)}
    for sid, table in run.schemes.items():
        y = table.column("y_perceived").to_numpy()
        if y.size != ref.size:
            y = np.interp(run.models.column("t").to_numpy(), table.column("t").to_numpy(), y)
        out[sid] = rms_error(y, ref)
    return out


def rank_schemes(run: RunResults, metrics: pa.Table, config: MetricsConfig) -> list[dict[str, Any]]:
    """Schemes ranked for the session, best first, each with the figures and the reasons.

    Order: mean over the turns of ``config.rank_metric`` (lower is better); without turns, the
    whole-session RMS perceived error. The passive seat is listed (as the baseline to beat)
    but not ranked.

    Parameters
    ----------
    run : RunResults
        The run.
    metrics : pa.Table
        Its per-turn metrics (may be empty: no turns).
    config : MetricsConfig
        ``rank_metric`` picks the order.

    Returns
    -------
    list of dict
        One row per scheme, the passive seat last: ``scheme, score, wins, turns, rank,
        reasons`` and the figures behind them (Pa, s).
    """
    metric = config.rank_metric
    schemes = schemes_in(metrics) if metrics.num_rows else [BASELINE, *run.schemes]
    turns = turn_list(metrics) if metrics.num_rows else []
    best = best_per_turn(metrics, metric) if metrics.num_rows else {}
    whole = session_errors(run)
    rows: list[dict[str, Any]] = []
    for sid in schemes:
        sub = metrics.filter(pc.equal(metrics.column("scheme"), sid)) if metrics.num_rows else None

        def mean(col: str, sub: pa.Table | None = sub) -> float:
            return (
                nanmean(sub.column(col).to_pylist())
                if sub is not None and sub.num_rows
                else math.nan
            )

        def total(col: str, sub: pa.Table | None = sub) -> float:
            if sub is None or not sub.num_rows:
                return math.nan
            vals = [v for v in sub.column(col).to_pylist() if v is not None]
            return float(np.nansum(vals)) if vals else math.nan

        def peak(col: str, sub: pa.Table | None = sub) -> float:
            if sub is None or not sub.num_rows:
                return math.nan
            arr = np.asarray([v for v in sub.column(col).to_pylist() if v is not None], dtype=float)
            arr = arr[np.isfinite(arr)]
            return float(arr.max()) if arr.size else math.nan

        rows.append(
            {
                "scheme": sid,
                "score": mean(metric) if turns else whole.get(sid, math.nan),
                "wins": sum(1 for s in best.values() if s == sid),
                "turns": len(turns),
                "session_rms_perceived": whole.get(sid, math.nan),
                "rms_err_perceived": mean("rms_err_perceived"),
                "rms_err_total": mean("rms_err_total"),
                "corr_total": mean("corr_total"),
                "lag_s": mean("lag_s"),
                "onset_delay_s": mean("onset_delay_s"),
                "false_cue_s": total("false_cue_s"),
                "missing_cue_s": total("missing_cue_s"),
                "ceiling_s": total("ceiling_s"),
                "pc_peak_pa": peak("pc_peak_pa"),
                "solve_p99_s": mean("solve_p99_s"),
                "missed_deadlines": total("missed_deadlines"),
            }
        )
    base = next((r for r in rows if r["scheme"] == BASELINE), None)
    ranked = sorted(
        (r for r in rows if r["scheme"] != BASELINE),
        key=lambda r: (not math.isfinite(r["score"]), r["score"]),
    )
    for i, r in enumerate(ranked):
        r["rank"] = i + 1
        r["reasons"] = _reasons(r, ranked, base, metric)
    if base is not None:
        base["rank"] = None
        base["reasons"] = "passive seat: the platform alone, the baseline every scheme must beat"
        ranked.append(base)
    return ranked


def format_kpa(v: float) -> str:
    """A pressure as ``"1.23 kPa"`` (a dash when not finite).

    Parameters
    ----------
    v : float
        Pressure [Pa].
    """
    return "–" if not math.isfinite(v) else f"{v / 1e3:.2f} kPa"


def format_duration(seconds: float) -> str:
    """3 significant digits in ns, µs or ms: a closed-form MPC step takes tens of ns.

    Parameters
    ----------
    seconds : float
        Duration [s].
    """
    for scale, unit in ((1e-6, "ns"), (1e-3, "µs")):
        if abs(seconds) < scale:
            return f"{seconds / scale * 1e3:.3g} {unit}"
    return f"{seconds * 1e3:.3g} ms"


def _reasons(
    r: dict[str, Any], ranked: list[dict[str, Any]], base: dict[str, Any] | None, metric: str
) -> str:
    label = metric.replace("_", " ")
    parts = []
    if r["turns"]:
        parts.append(f"best on {r['wins']} of {r['turns']} turns")
        parts.append(f"mean {label} {format_kpa(r['score'])}")
    else:
        parts.append(f"session RMS perceived error {format_kpa(r['score'])} (no turns detected)")
    if (
        base is not None
        and math.isfinite(base["score"])
        and base["score"] > 0
        and math.isfinite(r["score"])
    ):
        gain = 100 * (1 - r["score"] / base["score"])
        parts.append(
            f"{gain:.0f} % less error than the passive seat"
            if gain >= 0
            else f"{-gain:.0f} % more error than the passive seat"
        )
    i = ranked.index(r)
    if i == 0 and len(ranked) > 1 and math.isfinite(ranked[1]["score"]):
        parts.append(
            f"{format_kpa(ranked[1]['score'] - r['score'])} better than {ranked[1]['scheme']}"
        )
    elif i > 0 and math.isfinite(ranked[0]["score"]) and math.isfinite(r["score"]):
        parts.append(f"{format_kpa(r['score'] - ranked[0]['score'])} behind {ranked[0]['scheme']}")
    if math.isfinite(r["false_cue_s"]) and r["false_cue_s"] > 0:
        parts.append(f"false cues {r['false_cue_s']:.2f} s")
    if math.isfinite(r["missing_cue_s"]) and r["missing_cue_s"] > 0:
        parts.append(f"missing cues {r['missing_cue_s']:.2f} s")
    if math.isfinite(r["ceiling_s"]) and r["ceiling_s"] > 0:
        parts.append(f"{r['ceiling_s']:.2f} s at the pressure ceiling")
    if math.isfinite(r["onset_delay_s"]):
        parts.append(f"onset {1e3 * r['onset_delay_s']:.0f} ms after entry")
    if math.isfinite(r["solve_p99_s"]):
        parts.append(
            f"solve p99 {format_duration(r['solve_p99_s'])}, {int(r['missed_deadlines'])} missed deadlines"
        )
    return "; ".join(parts)


def _finite_stats(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"count": 0, "median_s": math.nan, "p99_s": math.nan, "max_s": math.nan}
    return {
        "count": int(x.size),
        "median_s": float(np.median(x)),
        "p99_s": float(np.percentile(x, 99)),
        "max_s": float(np.max(x)),
    }


def scheme_summary(models: pa.Table, table: pa.Table) -> dict[str, Any]:
    """Summary figures of one scheme table against the chassis reference.

    Parameters
    ----------
    models : pa.Table
        The world models (``t``, ``chassis_p_lat_perceived``).
    table : pa.Table
        The scheme table.

    Returns
    -------
    dict
        ``rms_error_pa``: RMS of ``y_perceived - chassis_p_lat_perceived`` [Pa];
        ``peak_pc_pa``: highest trunk inner pressure [Pa]; ``time_saturated_s``: time the scheme
        asked for more than the ceiling [s]; ``bladder_invalid_s``: time with dR beyond the
        model's validity [s]; ``solve_time``: median/p99/max of the MPC's per-step solve times
        [s] (count 0 for other schemes).
    """
    t = models.column("t").to_numpy()
    dt = float((t[-1] - t[0]) / (len(t) - 1)) if len(t) > 1 else 0.0
    ref = models.column("chassis_p_lat_perceived").to_numpy()
    pc = np.maximum(
        table.column("pc_trunk_left").to_numpy(), table.column("pc_trunk_right").to_numpy()
    )
    solve = (
        table.column("solve_time_s").to_numpy()
        if "solve_time_s" in table.column_names
        else np.empty(0)
    )
    return {
        "rms_error_pa": rms_error(table.column("y_perceived").to_numpy(), ref),
        "peak_pc_pa": float(np.max(pc)),
        "time_saturated_s": float(np.count_nonzero(table.column("pc_clipped").to_numpy()) * dt),
        "bladder_invalid_s": float(
            np.count_nonzero(~table.column("bladder_valid").to_numpy(zero_copy_only=False)) * dt
        ),
        "solve_time": _finite_stats(np.asarray(solve, dtype=np.float64)),
    }


def baseline_rms(models: pa.Table) -> float:
    """RMS perceived error of the passive seat [Pa]: the platform alone vs the chassis.

    Parameters
    ----------
    models : pa.Table
        The world models (``cueing_p_lat_perceived``, ``chassis_p_lat_perceived``).
    """
    return rms_error(
        models.column("cueing_p_lat_perceived").to_numpy(),
        models.column("chassis_p_lat_perceived").to_numpy(),
    )


def summary_rows(results: RunResults) -> list[dict[str, Any]]:
    """One row per scheme (the passive seat first) for the CLI's summary table.

    Keys: ``scheme``, ``RMS perceived error [kPa]`` (vs the chassis reference W_hp p'_ch),
    ``peak pc [bar]``, ``time saturated [s]``, ``MPC solve p99 [µs]`` (NaN when not an MPC).

    Parameters
    ----------
    results : RunResults
        The run.
    """
    rows = [
        {
            "scheme": "platform_only (no seat)",
            "RMS perceived error [kPa]": baseline_rms(results.models) / 1e3,
            "peak pc [bar]": math.nan,
            "time saturated [s]": math.nan,
            "MPC solve p99 [µs]": math.nan,
        }
    ]
    for sid, table in results.schemes.items():
        s = scheme_summary(results.models, table)
        rows.append(
            {
                "scheme": sid,
                "RMS perceived error [kPa]": s["rms_error_pa"] / 1e3,
                "peak pc [bar]": s["peak_pc_pa"] / 1e5,
                "time saturated [s]": s["time_saturated_s"],
                "MPC solve p99 [µs]": s["solve_time"]["p99_s"] * 1e6,
            }
        )
    return rows
