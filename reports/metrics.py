"""Per-turn metrics of every scheme against the chassis reference (``turns.parquet``)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pyarrow as pa
from scipy import signal

from replay.errors import InputError, MissingChannelError
from replay.results import RunResults
from reports.conflict import Conflict
from reports.headroom import bladder_headroom
from reports.metrics_config import BASELINE, COLUMNS, MetricsConfig
from reports.seat_checks import SIDES, scheme_conflict
from reports.turns import TURN_COLUMNS, TURN_SCHEMA

_TURN_KEYS = tuple(TURN_COLUMNS)  # turns.parquet carries every column of detect_turns


def rms(x: np.ndarray) -> float:
    """Root mean square of ``x``, in its unit: the one RMS of every error figure.

    Parameters
    ----------
    x : array
        An error signal, e.g. ``y_perceived - chassis_p_lat_perceived`` [Pa].

    Returns
    -------
    float
        ``sqrt(mean(x**2))``; NaN for an empty array.

    Examples
    --------
    >>> rms(np.array([3.0, -3.0, 3.0, -3.0]))
    3.0
    """
    x = np.asarray(x, dtype=np.float64)
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def _interp_onto(t_ref: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    if t.shape == t_ref.shape and np.array_equal(t, t_ref):
        return values
    return np.interp(t_ref, t, values)


def _column(table: pa.Table, name: str, where: str, t_ref: np.ndarray) -> np.ndarray:
    if name not in table.column_names:
        raise MissingChannelError(
            f"{where}: column {name!r} is missing; it has: {', '.join(table.column_names)}"
        )
    values = np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)
    return _interp_onto(t_ref, table.column("t").to_numpy(), values)


def lagged_correlation(
    reference: np.ndarray, signal_full: np.ndarray, i0: int, i1: int, max_lag: int
) -> tuple[float, float]:
    """Lag [samples] and value of the peak normalised cross-correlation.

    ``reference[i0:i1]`` is compared with ``signal_full[i0 + k : i1 + k]`` for every integer lag
    ``k`` in ``[-max_lag, max_lag]`` that stays inside the signal (positive ``k``: the signal is
    late). The peak is refined by a parabola through its neighbours. Returns ``(nan, nan)``
    when either window is constant.

    Parameters
    ----------
    reference : array
        The reference signal over the whole session [any unit].
    signal_full : array
        The compared signal over the whole session [any unit], the length of ``reference``.
    i0, i1 : int
        The window ``[i0, i1)`` of the turn [samples].
    max_lag : int
        Largest lag searched either way [samples].

    Returns
    -------
    lag : float
        Lag of the peak [samples], sub-sample by the parabola; positive: the signal is late.
    value : float
        The normalised correlation at the best integer lag [1], in [-1, 1]; both NaN when
        either window is constant.
    """
    n_total = signal_full.size
    lo = max(-max_lag, -i0)
    hi = min(max_lag, n_total - i1)
    ref = reference[i0:i1]
    n = ref.size
    ref_c = ref - ref.mean()
    ref_norm = math.sqrt(float(ref_c @ ref_c))
    if n < 2 or ref_norm == 0.0 or hi < lo:
        return math.nan, math.nan
    ext = signal_full[i0 + lo : i1 + hi]
    csum = np.concatenate(([0.0], np.cumsum(ext)))
    csum2 = np.concatenate(([0.0], np.cumsum(ext * ext)))
    win_sum = csum[n:] - csum[:-n]
    win_sum2 = csum2[n:] - csum2[:-n]
    var = np.maximum(win_sum2 - win_sum * win_sum / n, 0.0)
    usable = var > 1e-12 * max(float(win_sum2.max()), 1e-300)
    # SciPy picks direct or FFT correlation by size; direct, numpy's correlate releases the GIL,
    # so the metrics' two threads run in parallel (an FFT pre-selection of the candidate lags,
    # tried, was bit-identical but 1.5x slower on the idle machine: its Python overhead holds
    # the GIL)
    cov = signal.correlate(ext, ref_c, mode="valid", method="auto")  # one value per lag
    return _parabola_peak(_normalised(cov, ref_norm, var, usable), lo)


def _normalised(
    cov: np.ndarray, ref_norm: float, var: np.ndarray, usable: np.ndarray
) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(usable, cov / (ref_norm * np.sqrt(var)), np.nan)


def _parabola_peak(rho: np.ndarray, lo: int) -> tuple[float, float]:
    if not np.any(np.isfinite(rho)):
        return math.nan, math.nan
    j = int(np.nanargmax(rho))
    peak = float(rho[j])
    offset = 0.0
    if 0 < j < rho.size - 1 and np.isfinite(rho[j - 1]) and np.isfinite(rho[j + 1]):
        denom = rho[j - 1] - 2.0 * rho[j] + rho[j + 1]
        if denom < 0:
            offset = float(0.5 * (rho[j - 1] - rho[j + 1]) / denom)
    return lo + j + offset, peak


def _window_metrics(
    *,
    t: np.ndarray,
    i0: int,
    i1: int,
    chassis: np.ndarray,
    chassis_perceived: np.ndarray,
    y_total: np.ndarray,
    y_perceived: np.ndarray,
    pc_left: np.ndarray | None,
    pc_right: np.ndarray | None,
    clipped: np.ndarray | None,
    valid: np.ndarray | None,
    solve: np.ndarray | None,
    conflict: tuple[np.ndarray, np.ndarray] | None,
    pc_cut: dict[str, np.ndarray | None] | None,
    loaded_left: bool,
    dt: float,
    ceiling: float,
    config: MetricsConfig,
) -> dict[str, Any]:
    sl = slice(i0, i1)
    n = i1 - i0
    e_p = y_perceived[sl] - chassis_perceived[sl]
    e_t = y_total[sl] - chassis[sl]
    ch, yt = chassis[sl], y_total[sl]
    out: dict[str, Any] = {
        "n_samples": n,
        "rms_err_perceived": rms(e_p),
        "peak_err_perceived": float(np.max(np.abs(e_p))),
        "rms_err_total": rms(e_t),
        "peak_err_total": float(np.max(np.abs(e_t))),
    }
    if n >= 2 and np.std(ch) > 0 and np.std(yt) > 0:
        out["corr_total"] = float(np.corrcoef(ch, yt)[0, 1])
    else:
        out["corr_total"] = math.nan
    lag, rho = lagged_correlation(chassis, y_total, i0, i1, int(round(config.max_lag_s / dt)))
    out["lag_s"] = lag * dt
    out["corr_at_lag"] = rho
    thr = config.cue_threshold_pa
    cue_y = np.abs(yt) >= thr
    cue_c = np.abs(ch) >= thr
    wrong = cue_y & (~cue_c | (np.sign(yt) != np.sign(ch)))
    out["false_cue_s"] = float(np.count_nonzero(wrong)) * dt
    out["missing_cue_s"] = float(np.count_nonzero(cue_c & ~cue_y)) * dt
    if pc_left is not None and pc_right is not None:
        side = pc_left if loaded_left else pc_right
        base = side[i0]
        risen = np.flatnonzero(side[sl] >= base + config.onset_rise_pa)
        out["onset_delay_s"] = float(t[i0 + risen[0]] - t[i0]) if risen.size else math.nan
        pc_max = np.maximum(pc_left[sl], pc_right[sl])
        out["pc_peak_pa"] = float(pc_max.max())
        at_ceiling = pc_max >= ceiling - config.ceiling_tolerance_pa
        out["ceiling_s"] = float(np.count_nonzero(at_ceiling)) * dt
        out["valve_tv_pa"] = float(
            np.abs(np.diff(pc_left[sl])).sum() + np.abs(np.diff(pc_right[sl])).sum()
        )
    else:
        for key in ("onset_delay_s", "pc_peak_pa", "ceiling_s", "valve_tv_pa"):
            out[key] = math.nan
    if conflict is not None:
        where, strength = conflict  # the conflicting samples only (sparse)
        a, b = np.searchsorted(where, [i0, i1])
        out["conflict_s"] = float(b - a) * dt
        out["conflict_peak_pa"] = float(strength[a:b].max()) if b > a else 0.0
    else:  # the passive seat adds nothing to conflict with
        out["conflict_s"] = 0.0
        out["conflict_peak_pa"] = 0.0
    for which, pc_side in (("left", pc_left), ("right", pc_right)):
        if pc_side is None:  # the passive seat has no bladder
            for key in _headroom_keys(which):
                out[key] = math.nan
            continue
        cut = (pc_cut or {}).get(which)
        h = bladder_headroom(
            pc_side[sl],
            None if cut is None else cut[sl],
            dt,
            ceiling,
            tolerance_pa=config.ceiling_tolerance_pa,
        )
        out[f"at_ceiling_{which}_s"] = h.at_ceiling_s
        out[f"headroom_{which}_pa"] = h.ceiling_margin_pa
        out[f"floor_margin_{which}_pa"] = h.floor_margin_pa
        out[f"cut_peak_{which}_pa"] = h.cut_peak_pa
        out[f"cut_{which}_pa_s"] = h.cut_pa_s
    out["clipped_s"] = (
        float(np.count_nonzero(clipped[sl])) * dt if clipped is not None else math.nan
    )
    out["invalid_s"] = float(np.count_nonzero(~valid[sl])) * dt if valid is not None else math.nan
    if solve is not None:
        times = solve[sl][np.isfinite(solve[sl])]
        out["solve_p99_s"] = float(np.percentile(times, 99)) if times.size else math.nan
        out["missed_deadlines"] = int(np.count_nonzero(times > config.deadline_s))
    else:
        out["solve_p99_s"] = math.nan
        out["missed_deadlines"] = None
    return out


def _headroom_keys(side: str) -> tuple[str, ...]:
    return (
        f"at_ceiling_{side}_s",
        f"headroom_{side}_pa",
        f"floor_margin_{side}_pa",
        f"cut_peak_{side}_pa",
        f"cut_{side}_pa_s",
    )


def turn_metrics(
    results: RunResults,
    turns: pa.Table,
    config: MetricsConfig | None = None,
    *,
    conflicts: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> pa.Table:
    """Per-turn metrics of every scheme and of the passive seat (``turns.parquet``).

    Parameters
    ----------
    results : the run (models table: ``t, chassis_p_lat, chassis_p_lat_perceived,
        cueing_p_lat, cueing_p_lat_perceived``; scheme tables: ``t, y_total, y_perceived,
        pc_trunk_left, pc_trunk_right`` and, where present, ``pc_clipped, bladder_valid,
        solve_time_s``). Pressures in [Pa], times in [s].
    turns : the output of :func:`reports.turns.detect_turns`
    config : thresholds, see :class:`MetricsConfig`
    conflicts : mapping, optional
        Scheme id -> its session conflict as :func:`conflict_samples` gives it, when the
        caller has computed it already (the run does, for its session totals); the schemes
        missing from it have theirs computed here.

    Returns
    -------
    One row per turn and scheme (turns in time order, the passive seat ``platform_only``
    first, then the schemes in the order of ``results.schemes``): every column of
    :data:`reports.turns.TURN_COLUMNS` (the turn) followed by the
    metrics of :data:`COLUMNS`, all computed on the full-rate signals over the samples with
    ``t_entry <= t <= t_exit``. Durations count samples times the sample period.
    """
    config = config if config is not None else MetricsConfig()
    models = results.models
    t = np.asarray(models.column("t").to_numpy(), dtype=np.float64)
    if t.size < 2:
        raise InputError(f"turn_metrics: the models table has {t.size} sample(s)")
    dt = float((t[-1] - t[0]) / (t.size - 1))
    chassis = _column(models, "chassis_p_lat", "models", t)
    chassis_perc = _column(models, "chassis_p_lat_perceived", "models", t)
    ceiling = results.config.bladder.ceiling_pa

    sources: list[tuple[str, dict[str, Any]]] = [
        (
            BASELINE,
            {
                "y_total": _column(models, "cueing_p_lat", "models", t),
                "y_perceived": _column(models, "cueing_p_lat_perceived", "models", t),
            },
        )
    ]
    for scheme_id, table in results.schemes.items():
        where = f"schemes/{scheme_id}"
        cols = table.column_names
        sources.append(
            (
                scheme_id,
                {
                    "y_total": _column(table, "y_total", where, t),
                    "y_perceived": _column(table, "y_perceived", where, t),
                    "pc_left": _column(table, "pc_trunk_left", where, t),
                    "pc_right": _column(table, "pc_trunk_right", where, t),
                    "clipped": _bool_column(table, "pc_clipped", t)
                    if "pc_clipped" in cols
                    else None,
                    "valid": _bool_column(table, "bladder_valid", t)
                    if "bladder_valid" in cols
                    else None,
                    "solve": _solve_column(table, t) if "solve_time_s" in cols else None,
                    "conflict": conflicts[scheme_id]
                    if conflicts is not None and scheme_id in conflicts
                    else conflict_samples(scheme_conflict(models, table, config)),
                    "pc_cut": {
                        side: _cut_column(table, cut_col, t) if cut_col in cols else None
                        for side, _, cut_col in SIDES
                    },
                },
            )
        )

    names = list(_TURN_KEYS) + list(COLUMNS)
    rows: dict[str, list[Any]] = {name: [] for name in names}
    windows = []
    for turn in turns.to_pylist():
        i0 = int(np.searchsorted(t, turn["t_entry"] - 1e-9 * dt, side="left"))
        i1 = int(np.searchsorted(t, turn["t_exit"] + 1e-9 * dt, side="right"))
        if i1 - i0 < 1:
            continue
        apex = min(int(np.searchsorted(t, turn["t_apex"])), t.size - 1)
        loaded_left = (
            bool(chassis[apex] > 0) if chassis[apex] != 0 else turn["direction"] == "right"
        )
        windows.append((turn, i0, i1, loaded_left))

    def source_metrics(src: dict[str, Any]) -> list[dict[str, Any]]:
        return [
            _window_metrics(
                t=t,
                i0=i0,
                i1=i1,
                chassis=chassis,
                chassis_perceived=chassis_perc,
                y_total=src["y_total"],
                y_perceived=src["y_perceived"],
                pc_left=src.get("pc_left"),
                pc_right=src.get("pc_right"),
                clipped=src.get("clipped"),
                valid=src.get("valid"),
                solve=src.get("solve"),
                conflict=src.get("conflict"),
                pc_cut=src.get("pc_cut"),
                loaded_left=loaded_left,
                dt=dt,
                ceiling=ceiling,
                config=config,
            )
            for _turn, i0, i1, loaded_left in windows
        ]

    # the sources are independent and the correlations release the GIL: both cores, and the
    # same numbers as one after the other
    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        per_source = list(pool.map(source_metrics, [src for _sid, src in sources]))
    for k, (turn, *_window) in enumerate(windows):
        for (scheme_id, _src), metrics in zip(sources, per_source, strict=True):
            for key in _TURN_KEYS:
                rows[key].append(turn.get(key))
            rows["scheme"].append(scheme_id)
            for key, value in metrics[k].items():
                rows[key].append(value)
    return pa.table(rows, schema=metrics_schema())


def metrics_schema() -> pa.Schema:
    """Arrow schema of ``turns.parquet`` (units in the ``asreplay.units`` metadata key)."""
    fields = [TURN_SCHEMA.field(name) for name in _TURN_KEYS]
    fields += [pa.field("scheme", pa.string()), pa.field("n_samples", pa.int64())]
    for name in COLUMNS:
        if name in ("scheme", "n_samples"):
            continue
        fields.append(pa.field(name, pa.int64() if name == "missed_deadlines" else pa.float64()))
    units = {
        **{k: u for k, (u, _) in TURN_COLUMNS.items()},
        **{k: u for k, (u, _) in COLUMNS.items()},
    }
    return pa.schema(fields, metadata={b"asreplay.units": json.dumps(units).encode()})


def _cut_column(table: pa.Table, name: str, t_ref: np.ndarray) -> np.ndarray:
    # kept in its stored float32 (each window converts its own slice): float64 copies of both
    # sides of every scheme would cost an hour-long run 400 MB
    values = table.column(name).to_numpy(zero_copy_only=False)
    t = table.column("t").to_numpy()
    if t.shape == t_ref.shape and np.array_equal(t, t_ref):
        return values
    return np.interp(t_ref, t, values)


def conflict_samples(conflict: Conflict) -> tuple[np.ndarray, np.ndarray]:
    """The conflicting samples of a session conflict: their indices and strengths [Pa].

    The conflict is judged on the whole session (the models' clock), so that one crossing a
    turn boundary counts as one; kept sparse because every scheme's full-length mask at once
    would cost an hour-long run 200 MB.

    Parameters
    ----------
    conflict : Conflict
        :func:`reports.seat_checks.scheme_conflict` of a scheme.

    Returns
    -------
    where : int array
        Indices of the samples in conflict, ascending.
    strength : float array
        ``conflict.strength`` at those samples [Pa].
    """
    where = np.flatnonzero(conflict.mask)
    return where, conflict.strength[where]


def _bool_column(table: pa.Table, name: str, t_ref: np.ndarray) -> np.ndarray:
    values = np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=bool)
    t = table.column("t").to_numpy()
    if t.shape == t_ref.shape and np.array_equal(t, t_ref):
        return values
    idx = np.clip(np.searchsorted(t, t_ref), 0, t.size - 1)
    return values[idx]


def _solve_column(table: pa.Table, t_ref: np.ndarray) -> np.ndarray:
    # sparse (NaN except at solves): never interpolate, keep each solve once
    values = np.asarray(
        table.column("solve_time_s").to_numpy(zero_copy_only=False), dtype=np.float64
    )
    t = table.column("t").to_numpy()
    if t.shape == t_ref.shape and np.array_equal(t, t_ref):
        return values
    out = np.full(t_ref.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(values))
    idx = np.clip(np.searchsorted(t_ref, t[finite]), 0, t_ref.size - 1)
    out[idx] = values[finite]
    return out


def columns_markdown() -> str:
    """The columns of ``turns.parquet`` as a Markdown table (kept in reports/README.md)."""
    lines = ["| column | unit | meaning |", "|---|---|---|"]
    for name, (unit, doc) in {**TURN_COLUMNS, **COLUMNS}.items():
        lines.append(f"| `{name}` | {unit or '–'} | {doc.replace('|', chr(92) + '|')} |")
    return "\n".join(lines) + "\n"
