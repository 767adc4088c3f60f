"""The platform–seat conflict, headroom and chain-response analyses applied to a run.

Glue between the run tables (models, ``schemes/<id>``) and the pure analyses of
:mod:`reports.conflict`, :mod:`reports.headroom` and :mod:`reports.response`: which columns
feed them, and the session figures that go into ``run.json`` (``summary.<scheme>`` and
``response``). The per-turn columns are in :func:`reports.metrics.turn_metrics`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyarrow as pa

from reports.conflict import Conflict, conflict_intervals, platform_seat_conflict
from reports.headroom import bladder_headroom
from reports.metrics_config import MetricsConfig
from reports.response import chain_responses

__all__ = [
    "SIDES",
    "headroom_summary",
    "scheme_conflict",
    "session_conflict_summary",
    "session_responses",
]

SIDES = (
    ("left", "pc_trunk_left", "pc_cut_trunk_left"),
    ("right", "pc_trunk_right", "pc_cut_trunk_right"),
)
"""Trunk bladders: ``(side, delivered command column, cut column)`` (2 left, 5 right)."""


def _f64(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)


def _dt(t: np.ndarray) -> float:
    return float((t[-1] - t[0]) / (t.size - 1)) if t.size > 1 else math.nan


def scheme_conflict(models: pa.Table, table: pa.Table, config: MetricsConfig) -> Conflict:
    """Platform–seat conflict of one scheme over the whole session.

    The seat is ``p0_delivered``, taken as ``y_total - cueing_p_lat`` (its definition on common
    ground, so that a table without the column works too) and, perceived,
    ``y_perceived - cueing_p_lat_perceived`` (W_hp of p0_delivered, W_hp being linear); the
    platform is ``cueing_p_lat`` and ``cueing_p_lat_perceived``.
    Thresholds: ``config.conflict_*`` (see :mod:`reports.conflict`).

    Parameters
    ----------
    models : pa.Table
        The world models (``cueing_p_lat``, ``cueing_p_lat_perceived``).
    table : pa.Table
        The scheme table (``t``, ``y_total``, ``y_perceived``).
    config : MetricsConfig
        The ``conflict_*`` thresholds.

    Returns
    -------
    Conflict
        Per-sample mask, kinds and strength [Pa].
    """
    t = _f64(models, "t")
    platform = _f64(models, "cueing_p_lat")
    platform_perc = _f64(models, "cueing_p_lat_perceived")
    return platform_seat_conflict(
        t,
        _f64(table, "y_total") - platform,
        platform,
        _f64(table, "y_perceived") - platform_perc,
        platform_perc,
        threshold_pa=config.conflict_threshold_pa,
        rate_pa_s=config.conflict_rate_pa_s,
        rate_window_s=config.conflict_rate_window_s,
        min_duration_s=config.conflict_min_duration_s,
    )


def session_conflict_summary(t: np.ndarray, conflict: Conflict) -> dict[str, Any]:
    """Session totals of a conflict: ``conflict_s``, by kind, peak [Pa] and interval count.

    Parameters
    ----------
    t : array
        Time [s], uniform.
    conflict : Conflict
        From :func:`scheme_conflict`.

    Returns
    -------
    dict
        ``conflict_s`` [s], ``conflict_opposite_s`` [s], ``conflict_diverging_s`` [s],
        ``conflict_peak_pa`` [Pa] and ``conflict_count`` (the number of intervals).
    """
    dt = _dt(t)
    return {
        "conflict_s": float(np.count_nonzero(conflict.mask)) * dt,
        "conflict_opposite_s": float(np.count_nonzero(conflict.opposite)) * dt,
        "conflict_diverging_s": float(np.count_nonzero(conflict.diverging)) * dt,
        "conflict_peak_pa": float(conflict.strength.max()) if conflict.strength.size else 0.0,
        "conflict_count": len(conflict_intervals(t, conflict.mask, conflict.strength)),
    }


def headroom_summary(
    table: pa.Table, dt: float, ceiling_pa: float, config: MetricsConfig
) -> dict[str, Any]:
    """Session headroom of the trunk bladders, per side and combined (run.json ``summary``).

    Flat keys (what a sweep ranks on): ``headroom_min_pa`` (smallest margin to the ceiling of
    either bladder), ``floor_margin_min_pa``, ``at_ceiling_s`` (either at the ceiling),
    ``cut_peak_pa``, ``cut_pa_s`` (both bladders); ``headroom`` holds each side's
    :class:`reports.headroom.Headroom` figures.

    Parameters
    ----------
    table : pa.Table
        The scheme table (``pc_trunk_left/right`` and, when present, ``pc_cut_trunk_*``).
    dt : float
        Sample period [s].
    ceiling_pa : float
        The valve ceiling [Pa] (``[bladder] ceiling_pa``).
    config : MetricsConfig
        Its ``ceiling_tolerance_pa``: a command within it of the ceiling is at the ceiling.
    """
    per_side: dict[str, dict[str, float]] = {}
    for side, pc_col, cut_col in SIDES:
        cut = _f64(table, cut_col) if cut_col in table.column_names else None
        per_side[side] = bladder_headroom(
            _f64(table, pc_col), cut, dt, ceiling_pa, tolerance_pa=config.ceiling_tolerance_pa
        ).as_dict()
    pc_max = np.maximum(_f64(table, "pc_trunk_left"), _f64(table, "pc_trunk_right"))
    return {
        "headroom_min_pa": min(s["ceiling_margin_pa"] for s in per_side.values()),
        "floor_margin_min_pa": min(s["floor_margin_pa"] for s in per_side.values()),
        "at_ceiling_s": float(np.count_nonzero(pc_max >= ceiling_pa - config.ceiling_tolerance_pa))
        * dt,
        "cut_peak_pa": max(s["cut_peak_pa"] for s in per_side.values()),
        "cut_pa_s": sum(s["cut_pa_s"] for s in per_side.values()),
        "headroom": per_side,
    }


def session_responses(
    models: pa.Table,
    chassis_ay: np.ndarray,
    schemes: dict[str, pa.Table],
    config: MetricsConfig,
    baseline: str = "platform_only",
) -> dict[str, Any]:
    """Chain responses of the reference, the passive seat and every scheme (run.json ``response``).

    Chains: ``ay_to_perceived``: chassis a_y [m/s²] → perceived pressure [Pa] (the reference
    ``chassis_p_lat_perceived``, the passive seat ``cueing_p_lat_perceived``, each scheme's
    ``y_perceived``; gain in Pa/(m/s²)); ``reference_to_perceived``: the reference perceived
    pressure → the one delivered (gain 1 and phase 0 would be a perfect seat).

    Parameters
    ----------
    models : pa.Table
        The world models (the reference and the passive seat's perceived pressures).
    chassis_ay : array
        The session's chassis lateral acceleration [m/s^2].
    schemes : dict
        Scheme id -> scheme table (``y_perceived``).
    config : MetricsConfig
        The ``response_*`` settings of the Welch estimate and ``max_lag_s``.
    baseline : str
        The name of the passive seat's entry.

    Returns
    -------
    dict
        ``settings`` and, per source (``reference``, ``platform_only``, scheme ids), its chains
        as :meth:`reports.response.ChainResponse.to_json` (``{"skipped": reason}`` for a chain
        whose signal is not finite everywhere).
    """
    t = _f64(models, "t")
    signals: dict[str, np.ndarray] = {
        "ay": np.asarray(chassis_ay, dtype=np.float64),
        "reference": _f64(models, "chassis_p_lat_perceived"),
        baseline: _f64(models, "cueing_p_lat_perceived"),
    }
    pairs: dict[str, tuple[str, str]] = {
        "reference/ay_to_perceived": ("ay", "reference"),
        f"{baseline}/ay_to_perceived": ("ay", baseline),
        f"{baseline}/reference_to_perceived": ("reference", baseline),
    }
    for sid, table in schemes.items():
        signals[sid] = _f64(table, "y_perceived")
        pairs[f"{sid}/ay_to_perceived"] = ("ay", sid)
        pairs[f"{sid}/reference_to_perceived"] = ("reference", sid)
    # a signal with a NaN (a scheme's failure elsewhere) must not sink the whole run: its
    # chains are reported as skipped, with the first bad sample
    skipped: dict[str, str] = {}
    for name, x in signals.items():
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            skipped[name] = f"{name} is not finite at sample {int(bad[0])} (t = {t[bad[0]]:.6g} s)"
    kept = {k: v for k, v in pairs.items() if not (set(v) & set(skipped))}
    found = chain_responses(
        t,
        signals,
        kept,
        segment_s=config.response_segment_s,
        coherence_min=config.response_coherence_min,
        excitation_db=config.response_excitation_db,
        max_hz=config.response_max_hz,
        max_lag_s=config.max_lag_s,
    )
    out: dict[str, Any] = {}
    for key, pair in pairs.items():
        source, chain = key.split("/")
        if key in found:
            out.setdefault(source, {})[chain] = found[key].to_json()
            out["settings"] = dict(found[key].settings)
        else:
            reason = "; ".join(skipped[n] for n in pair if n in skipped)
            out.setdefault(source, {})[chain] = {"skipped": reason}
    return out
