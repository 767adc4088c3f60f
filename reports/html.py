"""Self-contained HTML reports: one session, and several runs compared turn by turn.

Every report is a single file that opens offline: the plotting library (uPlot, MIT, vendored in
``reports/assets``), the styles and the script are inlined, the data embedded as JSON. Traces
are downsampled for display by a min/max envelope (:func:`minmax_downsample`, at most
``MAX_POINTS`` points per trace) so an hour-long session stays a few megabytes; every number
in a table is computed from the full-rate data (:mod:`reports.metrics`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from replay.atomic import write_text
from replay.decimate import bucket_extremes
from replay.errors import InputError
from replay.params import non_defaults
from replay.results import RunResults
from reports.analysis import (
    best_per_turn,
    rank_schemes,
    session_errors,
)
from reports.analysis import nanmean as _nanmean
from reports.analysis import turn_list as _turn_list
from reports.analysis import value_map as _value_map
from reports.html_blocks import (
    MAX_POINTS,
    _color_of,
    _esc,
    _fmt,
    _js_list,
    _swatch,
    _table,
)
from reports.metrics import BASELINE, COLUMNS, MetricsConfig, turn_metrics
from reports.seat_checks_html import seat_checks_sections
from reports.turns import TURN_COLUMNS, TurnConfig, session_turns

REPORT_COLUMNS: dict[str, tuple[str, ...]] = {
    "models": (
        "chassis_p_lat",
        "chassis_p_lat_perceived",
        "cueing_p_lat",
        "cueing_p_lat_perceived",
    ),
    "schemes": (
        "y_total",
        "y_perceived",
        "pc_trunk_left",
        "pc_trunk_right",
        # what reports.metrics reads when a run folder has no turns.parquet
        "pc_clipped",
        "bladder_valid",
        "solve_time_s",
    ),
}
"""The columns of the models and scheme tables the session and compare reports read (with
``t``): ``replay.results.load_run(dir, REPORT_COLUMNS)`` reads and rebuilds nothing else."""

try:
    from replay.palette import REFERENCE_COLOR, WORLD_COLORS, hex_color, scheme_color
except ImportError:  # pragma: no cover - the palette ships with asreplay

    def hex_color(rgb: tuple[int, int, int]) -> str:
        return "#{:02x}{:02x}{:02x}".format(*rgb)

    def scheme_color(scheme_id: str) -> tuple[int, int, int]:
        return (128, 128, 128)

    REFERENCE_COLOR = (230, 75, 53)
    WORLD_COLORS = {"chassis": (230, 75, 53), "cueing": (120, 150, 255)}

ALIGNED_POINTS = 300
"""Points of one turn's trace in the comparison's aligned-turn plot."""

_HERE = Path(__file__).parent
_ASSETS = _HERE / "assets"
_TEMPLATES = _HERE / "templates"
_TIE_PA = 1.0  # differences below 1 Pa are shown uncoloured (equal up to rounding)
_RUN_COLORS = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9")


# ---------------------------------------------------------------------------------------------
# data preparation


def minmax_downsample(
    t: np.ndarray, ys: Sequence[np.ndarray], max_points: int = MAX_POINTS
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Shape-preserving downsampling of traces sharing one time axis.

    The samples are split into ``max_points // 2`` equal buckets; each bucket gives two points,
    at the bucket's first and last time, holding the bucket's minimum and maximum in the order
    they occur. Every extreme of every trace is kept (peaks survive), so the envelope drawn is
    the full-rate one; only their time moves, by less than one bucket.

    Parameters
    ----------
    t : time [s], increasing
    ys : traces, each the length of ``t`` (NaN allowed: an all-NaN bucket stays NaN)
    max_points : largest output length (>= 4)

    Returns
    -------
    ``(t_out, ys_out)``; the inputs unchanged when they already fit.
    """
    t = np.asarray(t, dtype=np.float64)
    n = t.size
    if n <= max_points:
        return t, [np.asarray(y, dtype=np.float64) for y in ys]
    buckets = max(2, max_points // 2)
    size = math.ceil(n / buckets)
    buckets = math.ceil(n / size)
    pad = buckets * size - n

    def padded(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        return (
            np.concatenate((a, np.full(pad, a[-1]))).reshape(buckets, size)
            if pad
            else a.reshape(buckets, size)
        )

    tb = padded(t)
    t_out = np.empty(2 * buckets)
    t_out[0::2] = tb[:, 0]
    t_out[1::2] = tb[:, -1]
    if pad:
        # the padded last bucket ends at the true last sample
        t_out[-1] = t[-1]
    out = []
    for y in ys:
        y = np.asarray(y, dtype=np.float64)
        first, second, finite = bucket_extremes(y, size)
        y_out = np.empty(2 * buckets)
        y_out[0::2] = np.where(finite, y[first], np.nan)
        y_out[1::2] = np.where(finite, y[second], np.nan)
        out.append(y_out)
    return t_out, out


def _configs(run: RunResults) -> tuple[Any, TurnConfig, MetricsConfig, str | None]:
    """(RunConfig or None, TurnConfig, MetricsConfig, a note when the config could not be read).

    ``load_run`` parsed run.json's configuration once (``run.config``); None here means it was
    missing or unreadable and the defaults are shown.
    """
    cfg = run.config
    return (None if run.config_note else cfg), cfg.turns, cfg.metrics, run.config_note


def run_metrics(run: RunResults) -> tuple[pa.Table, MetricsConfig]:
    """The run's per-turn metrics table (``run.turns`` when it holds one, else computed)."""
    _, turn_cfg, metrics_cfg, _ = _configs(run)
    if run.turns is not None and "scheme" in run.turns.column_names:
        return run.turns, metrics_cfg
    return turn_metrics(run, session_turns(run.session, turn_cfg), metrics_cfg), metrics_cfg


# ---------------------------------------------------------------------------------------------
# HTML building blocks


def _kv(items: Sequence[tuple[str, Any]]) -> str:
    rows = [(_esc(k), v if isinstance(v, str) and v.startswith("<") else _esc(v)) for k, v in items]
    return _table(["", ""], rows, cls="kv", left=2).replace(
        '<thead><tr><th class="l"></th><th class="l"></th></tr></thead>', ""
    )


def _field_meta(cfg: Any, dotted: str) -> tuple[str, str, Any]:
    """(unit, doc, default) of ``table.key`` of a RunConfig."""
    obj, default = cfg, type(cfg)()
    parts = dotted.split(".")
    for name in parts[:-1]:
        obj, default = getattr(obj, name), getattr(default, name)
    for f in dataclasses.fields(obj):
        if f.name == parts[-1]:
            return f.metadata.get("unit", ""), f.metadata.get("doc", ""), getattr(default, f.name)
    return "", "", None


def session_caveats(run: RunResults) -> list[str]:
    """What the reader must know before the numbers: the session is not all the simulator
    recorded (platform simulated by the washout, a damaged file recovered, gaps bridged).

    From the session metadata the importer wrote: ``platform_simulated`` in words, then every
    import warning (the importer's own platform note is not repeated).
    """
    meta = run.session.metadata or {}
    out = []
    if meta.get("platform_simulated"):
        out.append(
            "The log has no platform channels: the platform motion was simulated by asreplay's "
            "built-in classical washout. The platform-only baseline and every cueing-world value "
            "are that model's, not what the simulator did."
        )
    for w in meta.get("warnings") or []:
        if not (meta.get("platform_simulated") and "platform is simulated" in str(w)):
            out.append(str(w))
    gaps = [g for g in meta.get("gaps") or [] if isinstance(g, dict)]
    if gaps:
        worst = max(gaps, key=lambda g: float(g.get("duration_s", 0.0)))
        spans = {(g.get("start_s"), g.get("end_s")) for g in gaps}
        out.append(
            f"{len(spans)} gap(s) in the log were bridged by interpolation "
            f"({len(gaps)} channel gap(s) in all); the longest: {worst.get('channel')} "
            f"{float(worst.get('duration_s', 0.0)):.3f} s from t = "
            f"{float(worst.get('start_s', 0.0)):.3f} s. Values there are straight lines."
        )
    return out


def _caveats_html(items: Sequence[str]) -> str:
    if not items:
        return ""
    lis = "".join(f"<li>{_esc(x)}</li>" for x in items)
    return f'<div class="caveats"><b>Read this first</b><ul>{lis}</ul></div>'


def _import_items(meta: dict[str, Any]) -> list[tuple[str, Any]]:
    """How the session was imported, in words: format, platform, clock, resampling, gaps."""
    items: list[tuple[str, Any]] = []
    if "format" in meta:
        items.append(("session format", meta["format"]))
    if "platform_simulated" in meta:
        simulated = bool(meta["platform_simulated"])
        items.append(
            (
                "motion platform",
                "simulated by the built-in washout (the log has no platform channels)"
                if simulated
                else "recorded in the log",
            )
        )
    if meta.get("format") == "mcap" and "time_source" in meta:
        items.append(("MCAP time source", meta["time_source"]))
    res = meta.get("resampling")
    if isinstance(res, dict) and res.get("rate_hz"):
        by_rate: dict[float, int] = {}  # source rate (NaN: unknown) -> channels
        for ch in (res.get("channels") or {}).values():
            src = ch.get("source_rate_hz") if isinstance(ch, dict) else None
            rate = float(src) if isinstance(src, (int, float)) else math.nan
            by_rate[rate] = by_rate.get(rate, 0) + 1
        sources = ", ".join(
            f"{n} channel(s) at " + (f"{r:g} Hz" if r == r else "an unknown rate")
            for r, n in sorted(by_rate.items(), key=lambda kv: (kv[0] != kv[0], -kv[0]))
        )
        text = f"onto {float(res['rate_hz']):g} Hz" + (f" from {sources}" if sources else "")
        items.append(("resampling", text))
        if res.get("method"):
            items.append(("resampling method", str(res["method"])))
    if "gaps" in meta:
        gaps = meta["gaps"]
        items.append(("gaps", "none" if not gaps else json.dumps(gaps, default=str)[:300]))
    return items


def _what_was_run(run: RunResults, label: str | None = None) -> str:
    info = run.run_info
    cfg, turn_cfg, metrics_cfg, note = _configs(run)
    meta = run.session.metadata or {}
    inp = info.get("input", {}) if isinstance(info.get("input"), dict) else {}
    sess = info.get("session", {}) if isinstance(info.get("session"), dict) else {}
    items: list[tuple[str, Any]] = []
    if label:
        items.append(("label", label))
    items.append(
        ("source", inp.get("path") or meta.get("source") or sess.get("source") or "(in memory)")
    )
    sha = inp.get("sha256") or meta.get("sha256") or sess.get("sha256")
    if sha:
        items.append(("source SHA-256", sha))
    mapping = inp.get("mapping") or meta.get("mapping") or meta.get("preset")
    if mapping:
        items.append(
            (
                "mapping / preset",
                mapping if isinstance(mapping, str) else json.dumps(mapping, default=str)[:300],
            )
        )
    if cfg is not None:
        items.append(("actual control preset", getattr(cfg.actual, "preset", "default")))
    t = run.session.t
    items.append(
        (
            "samples / rate / duration",
            f"{t.size} / {run.session.rate_hz:.1f} Hz / {run.session.duration_s:.2f} s",
        )
    )
    items.append(("schemes", ", ".join(run.schemes) or "(none)"))
    if info.get("config_hash"):
        items.append(("configuration hash", info["config_hash"]))
    if info.get("created_utc"):
        items.append(("run created (UTC)", info["created_utc"]))
    versions = info.get("versions")
    if isinstance(versions, dict):
        items.append(("versions", ", ".join(f"{k} {v}" for k, v in versions.items())))
    items.extend(_import_items(meta))
    out = [_kv(items)]
    if note:
        out.append(f'<p class="note">{_esc(note)}</p>')
    if cfg is not None:
        changed = non_defaults(cfg)
        if changed:
            rows = []
            for key, value in sorted(changed.items()):
                unit, doc, default = _field_meta(cfg, key)
                rows.append(
                    (
                        f"<code>{_esc(key)}</code>",
                        _esc(value),
                        _esc(default),
                        _esc(unit),
                        f'<td class="wrap">{_esc(doc)}</td>',
                    )
                )
            out.append("<h3>Non-default parameters</h3>")
            out.append(_table(["parameter", "value", "default", "unit", "meaning"], rows, left=1))
        else:
            out.append('<p class="note">Every parameter at its default.</p>')
    return "".join(out)


def _thresholds(turn_cfg: TurnConfig, metrics_cfg: MetricsConfig) -> str:
    rows = []
    for prefix, obj in (("turns", turn_cfg), ("metrics", metrics_cfg)):
        for f in dataclasses.fields(obj):
            rows.append(
                (
                    f"<code>{prefix}.{f.name}</code>",
                    _esc(getattr(obj, f.name)),
                    _esc(f.metadata.get("unit", "")),
                    f'<td class="wrap">{_esc(f.metadata.get("doc", ""))}</td>',
                )
            )
    return _table(["parameter", "value", "unit", "meaning"], rows)


def _columns_legend() -> str:
    rows = [
        (f"<code>{_esc(k)}</code>", _esc(u), f'<td class="wrap">{_esc(d)}</td>')
        for k, (u, d) in {**TURN_COLUMNS, **COLUMNS}.items()
    ]
    return _table(["column", "unit", "meaning"], rows)


def _page(title: str, subtitle: str, body: str, data: dict[str, Any]) -> str:
    css = (_ASSETS / "uPlot.min.css").read_text() + "\n" + (_TEMPLATES / "report.css").read_text()
    uplot = (_ASSETS / "uPlot.iife.min.js").read_text()
    licence_file = _ASSETS / "uPlot.LICENSE"
    licence = (
        licence_file.read_text().replace("--", "- -")
        if licence_file.is_file()
        else "The MIT License (MIT). Copyright (c) 2022 Leon Sorokin"
    )
    script = (_TEMPLATES / "report.js").read_text()
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{_esc(title)}</title><style>{css}</style></head><body>"
        f'<header><h1>{_esc(title)}</h1><div class="sub">{_esc(subtitle)} · generated {stamp} by asreplay</div></header>'
        f"<main>{body}</main>"
        "<footer>Plots: uPlot 1.6.32 © Leon Sorokin, MIT licence, inlined. Traces downsampled for "
        f"display (min/max envelope, ≤ {MAX_POINTS} points per trace); every number in a table "
        "comes from the full-rate data. Drag on a plot to zoom, double-click to reset; click a "
        "turn row to zoom to it.</footer>"
        f'<script id="asreplay-data" type="application/json">{payload}</script>'
        f"<!-- uPlot 1.6.32, inlined below:\n{licence}\n-->"
        f"<script>{uplot}</script><script>{script}</script></body></html>\n"
    )


# ---------------------------------------------------------------------------------------------
# session report


def _col(run: RunResults, table: pa.Table, name: str) -> np.ndarray:
    values = np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)
    t_ref = run.models.column("t").to_numpy()
    t = table.column("t").to_numpy()
    if t.size == t_ref.size:
        return values
    return np.interp(t_ref, t, values)


def distance_driven(run: RunResults, t: np.ndarray) -> np.ndarray | None:
    """Distance driven since the session start [m] at the times ``t``, or None without one.

    From ``chassis_distance`` (the lap distance) with each lap reset bridged, so that it only
    grows: the traces' x axis when the report is switched to distance. Without a lap distance,
    from ``chassis_speed`` (trapezoidal integral).
    """
    s = run.session
    if s.has("chassis_distance"):
        d = np.asarray(s.column("chassis_distance"), dtype=np.float64)
        if not np.all(np.isfinite(d)):
            return None
        step = np.diff(d)
        resets = np.flatnonzero(step < 0)  # a new lap: the distance restarts, the car goes on
        # the step across the line is the lap length unknown: take the step before it
        step[resets] = np.where(resets > 0, step[np.maximum(resets - 1, 0)], 0.0)
        driven = np.concatenate(([0.0], np.cumsum(step)))
    elif s.has("chassis_speed"):
        v = np.asarray(s.column("chassis_speed"), dtype=np.float64)
        if not np.all(np.isfinite(v)):
            return None
        driven = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(s.t))))
    else:
        return None
    return np.interp(t, s.t, driven)


def _time_plots(run: RunResults, prefix: str = "", title_suffix: str = "") -> list[dict[str, Any]]:
    models = run.models
    t = models.column("t").to_numpy()
    driven = distance_driven(run, t)
    ref = hex_color(REFERENCE_COLOR)
    cue = hex_color(WORLD_COLORS["cueing"])
    specs: list[tuple[str, str, str, float, list[tuple[str, str, np.ndarray, float, Any]]]] = []
    sess_t = run.session.t
    acc = [
        ("chassis a_y", ref, np.interp(t, sess_t, run.session.column("chassis_ay")), 1.6, None),
        (
            "cueing a_y (platform)",
            cue,
            np.interp(t, sess_t, run.session.column("cueing_ay")),
            1.4,
            None,
        ),
    ]
    specs.append(("acc", "Lateral acceleration", "m/s²", 1.0, acc))
    total = [
        ("chassis p_lat (reference)", ref, models.column("chassis_p_lat").to_numpy(), 2.2, None),
        (f"{BASELINE} (passive seat)", cue, models.column("cueing_p_lat").to_numpy(), 1.4, [4, 3]),
    ]
    perceived = [
        (
            "chassis perceived (reference)",
            ref,
            models.column("chassis_p_lat_perceived").to_numpy(),
            2.2,
            None,
        ),
        (
            f"{BASELINE} (passive seat)",
            cue,
            models.column("cueing_p_lat_perceived").to_numpy(),
            1.4,
            [4, 3],
        ),
    ]
    pc_series: list[tuple[str, str, np.ndarray, float, Any]] = []
    for sid, table in run.schemes.items():
        color = _color_of(sid)
        total.append((sid, color, _col(run, table, "y_total"), 1.4, None))
        perceived.append((sid, color, _col(run, table, "y_perceived"), 1.4, None))
        pc_series.append((f"{sid} left (2)", color, _col(run, table, "pc_trunk_left"), 1.4, None))
        pc_series.append(
            (f"{sid} right (5)", color, _col(run, table, "pc_trunk_right"), 1.4, [5, 3])
        )
    specs.append(
        (
            "total",
            "Physical lateral pressure y_total vs chassis p_lat (signed: + left bladder)",
            "kPa",
            1e-3,
            total,
        )
    )
    specs.append(
        (
            "perceived",
            "Perceived lateral pressure y_perceived vs chassis (tactile high-pass)",
            "kPa",
            1e-3,
            perceived,
        )
    )
    if pc_series:
        specs.append(
            (
                "pc",
                "Trunk bladder inner pressure pc (solid left 2, dashed right 5)",
                "bar",
                1e-5,
                pc_series,
            )
        )
    out = []
    for key, title, unit, scale, series in specs:
        t_ds, ys = minmax_downsample(t, [s[2] * scale for s in series])
        out.append(
            {
                "id": f"{prefix}plot-{key}",
                "title": title + title_suffix,
                "ylabel": unit,
                "group": "time",
                "shade": True,
                "x": _js_list(t_ds, 4),
                # the same samples against distance driven [m] (the time/distance switch)
                "xd": None if driven is None else _js_list(np.interp(t_ds, t, driven), 2),
                "series": [
                    {
                        "label": s[0],
                        "color": s[1],
                        "width": s[3],
                        "dash": s[4],
                        "y": _js_list(y, 4 if unit != "bar" else 5),
                    }
                    for s, y in zip(series, ys, strict=True)
                ],
            }
        )
    return out


def _map_data(run: RunResults, turns: list[dict[str, Any]]) -> dict[str, Any] | None:
    s = run.session
    if not (s.has("chassis_x") and s.has("chassis_y")):
        return None
    t, x, y = s.t, s.column("chassis_x"), s.column("chassis_y")
    step = max(1, x.size // MAX_POINTS)
    m: dict[str, Any] = {"x": _js_list(x[::step], 2), "y": _js_list(y[::step], 2), "turns": []}
    seen: set[str] = set()
    for tr in turns:
        if tr["turn_id"] in seen:  # draw each corner once (its first lap)
            continue
        seen.add(tr["turn_id"])
        i0, i1 = np.searchsorted(t, [tr["t_entry"], tr["t_exit"]])
        ia = min(int(np.searchsorted(t, tr["t_apex"])), t.size - 1)
        st = max(1, (i1 - i0) // 200)
        m["turns"].append(
            {
                "id": tr["turn_id"],
                "dir": tr["direction"],
                "x": _js_list(x[i0 : i1 + 1 : st], 2),
                "y": _js_list(y[i0 : i1 + 1 : st], 2),
                "ax": round(float(x[ia]), 2),
                "ay": round(float(y[ia]), 2),
            }
        )
    return m


def _laps_table(run: RunResults, turns: list[dict[str, Any]]) -> str:
    s = run.session
    if not s.has("lap"):
        return f'<p class="note">No lap column; {len(turns)} turn(s) over {s.duration_s:.1f} s.</p>'
    t, lap = s.t, s.column("lap")
    rows = []
    for value in np.unique(lap):
        idx = np.flatnonzero(lap == value)
        t0, t1 = t[idx[0]], t[idx[-1]]
        n_turns = sum(1 for tr in turns if tr["lap"] == int(value))
        dist = ""
        if s.has("chassis_distance"):
            d = s.column("chassis_distance")[idx]
            dist = f"{d.max() - d.min():.0f}"
        rows.append((_esc(int(value)), _fmt(float(t0)), _fmt(float(t1 - t0)), dist, str(n_turns)))
    return _table(["lap", "start [s]", "duration [s]", "distance [m]", "turns"], rows)


def _turn_table(
    metrics: pa.Table, metric: str, schemes: list[str], row_id: str = "turn-table"
) -> str:
    turns = _turn_list(metrics)
    values = _value_map(metrics, metric)
    best = best_per_turn(metrics, metric)
    unit_label = metric.replace("_", " ")
    headers = (
        ["turn", "lap", "dir", "entry [s]", "duration [s]", "apex [m]"]
        + [f"{_swatch(_color_of(s))}{_esc(s)}" for s in schemes]
        + ["best"]
    )
    rows, attrs = [], []
    for tr in turns:
        occ = tr["occurrence"]
        cells = [
            _esc(tr["turn_id"]),
            _fmt(tr["lap"]),
            _esc(tr["direction"]),
            _fmt(tr["t_entry"]),
            _fmt(tr["t_exit"] - tr["t_entry"]),
            _fmt(tr["s_apex"], digits=0),
        ]
        for s in schemes:
            v = values.get((occ, s), math.nan)
            text = _fmt(v, 1e-3)
            cells.append(f'<td class="best">{text}</td>' if best.get(occ) == s else text)
        cells.append(_esc(best.get(occ, "–")))
        rows.append(cells)
        attrs.append(
            f' class="clickable" data-t0="{tr["t_entry"]:.4f}" data-t1="{tr["t_exit"]:.4f}"'
        )
    table = _table(headers, rows, left=3, row_attrs=attrs)
    return (
        f'<p class="note">{_esc(unit_label)} per turn [kPa], lower is better; the best scheme of each '
        "turn (the passive seat excluded) is highlighted. Click a row to zoom the plots to the turn.</p>"
        f'<div class="scroll" id="{row_id}">{table}</div>'
    )


def _trace_controls(has_distance: bool) -> str:
    """Reset zoom, the time/distance switch of the x axis, and clearing the cursors."""
    switch = (
        '<span class="xmode">x axis: <label><input type="radio" name="xmode" value="t" checked> '
        'time [s]</label><label><input type="radio" name="xmode" value="d"> distance driven '
        "[m]</label></span>"
        if has_distance
        else '<span class="note">x axis: time (the session has no lap distance or speed)</span>'
    )
    return (
        '<div class="controls"><button id="reset-zoom">reset zoom</button> '
        f'{switch} <button id="clear-cursors">clear cursors</button> '
        '<span class="note">turns shaded: blue left, orange right</span></div>'
    )


def _cursor_help() -> str:
    return (
        '<p class="note">Two cursors: click a plot to place cursor A, shift-click to place '
        "cursor B; the table gives both readings and B − A in time, distance and every trace. "
        "Drag to zoom.</p>"
    )


def _detail_table(metrics: pa.Table) -> str:
    skip = ("t_apex", "t_exit", "s_entry", "s_apex", "s_exit", "occurrence", "complex", "partial")
    cols = [c for c in metrics.column_names if c not in skip]
    units = {
        **{k: u for k, (u, _) in TURN_COLUMNS.items()},
        **{k: u for k, (u, _) in COLUMNS.items()},
    }
    headers = [
        f"{_esc(c)}" + (f" [{_esc(units[c])}]" if units.get(c) and units[c] != "1" else "")
        for c in cols
    ]
    rows = []
    for row in metrics.select(cols).to_pylist():
        rows.append(
            [
                _fmt(row[c], digits=4 if c.endswith("_s") and c != "duration_s" else 2)
                if not isinstance(row[c], str)
                else _esc(row[c])
                for c in cols
            ]
        )
    return f'<div class="scroll">{_table(headers, rows, left=4)}</div>'


def _ranking_table(ranking: list[dict[str, Any]]) -> str:
    rows = []
    for r in ranking:
        rows.append(
            (
                "–" if r["rank"] is None else str(r["rank"]),
                f"{_swatch(_color_of(r['scheme']))}{_esc(r['scheme'])}",
                _fmt(r["score"], 1e-3),
                _fmt(r["session_rms_perceived"], 1e-3),
                f"{r['wins']}/{r['turns']}" if r["rank"] is not None else "–",
                f'<td class="wrap">{_esc(r["reasons"])}</td>',
            )
        )
    return _table(
        ["rank", "scheme", "score [kPa]", "session RMS perceived [kPa]", "turns won", "why"],
        rows,
        left=2,
    )


def session_report_html(run: RunResults, title: str | None = None) -> str:
    """The session report as one HTML string (see :func:`write_session_report`)."""
    metrics, metrics_cfg = run_metrics(run)
    _, turn_cfg, _, _ = _configs(run)
    turns = _turn_list(metrics) if metrics.num_rows else []
    schemes = [BASELINE, *run.schemes]
    ranking = rank_schemes(run, metrics, metrics_cfg)
    plots = _time_plots(run)
    t = run.models.column("t").to_numpy()
    meta = run.session.metadata or {}
    source = (run.run_info.get("input") or {}).get("path") or meta.get("source") or "session"
    title = title or f"asreplay session report — {Path(str(source)).name}"
    best = ranking[0] if ranking and ranking[0]["rank"] == 1 else None
    headline = (
        f"Best scheme: <b>{_esc(best['scheme'])}</b> — {_esc(best['reasons'])}."
        if best
        else "No scheme was run."
    )
    body = [
        f"<section><h2>Summary</h2>{_caveats_html(session_caveats(run))}"
        f'<p>{headline}</p><p class="note">{len(turns)} turn occurrence(s), '
        f"{len({tr['turn_id'] for tr in turns})} distinct corner(s); ranking by "
        f"<code>{_esc(metrics_cfg.rank_metric)}</code>.</p></section>",
        f'<section id="ranking"><h2>Ranking of schemes</h2>{_ranking_table(ranking)}</section>',
        f'<section id="what"><h2>What was run</h2>{_what_was_run(run)}</section>',
        '<section id="track"><h2>Lap and track overview</h2>',
    ]
    map_data = _map_data(run, turns)
    if map_data is not None:
        body.append(
            '<canvas class="map" id="track-map"></canvas><p class="note">chassis x/y; turns '
            "coloured blue (left) and orange (right), labelled at the apex.</p>"
        )
    else:
        body.append('<p class="note">The session has no chassis x/y position: no map.</p>')
    body.append(_laps_table(run, turns) + "</section>")
    body.append(
        f'<section id="turns"><h2>Per-turn comparison</h2>{_turn_table(metrics, metrics_cfg.rank_metric, schemes)}</section>'
    )
    has_distance = bool(plots) and plots[0].get("xd") is not None
    body.append(
        '<section id="plots"><h2>Traces</h2>' + _trace_controls(has_distance) + _cursor_help()
    )
    # the plots and, beside them, the cursor readings (sticky: they stay in view on scrolling)
    body.append('<div class="traces"><div class="trace-plots">')
    for p in plots:
        body.append(f'<div class="plot" id="{p["id"]}"></div>')
    body.append('</div><div id="cursor-readout"></div></div>')
    body.append("</section>")
    # conflicts, headroom, chain response (after the traces, which stay near the top)
    seat_html, seat_data = seat_checks_sections(run, metrics, metrics_cfg)
    body.append(seat_html)
    body.append(
        '<section id="details"><h2>All metrics</h2><details><summary>every metric, every turn and scheme '
        f"({metrics.num_rows} rows)</summary>{_detail_table(metrics)}</details>"
        f"<details><summary>what each column means</summary>{_columns_legend()}</details>"
        f"<details><summary>turn and metric thresholds used</summary>{_thresholds(turn_cfg, metrics_cfg)}</details></section>"
    )
    driven = distance_driven(run, t)

    def at(time_s: float) -> float | None:
        return None if driven is None else round(float(np.interp(time_s, t, driven)), 2)

    data = {
        "plots": plots,
        "turns": [
            {
                "id": tr["turn_id"],
                "t0": tr["t_entry"],
                "t1": tr["t_exit"],
                "ta": tr["t_apex"],
                "s0": at(tr["t_entry"]),
                "s1": at(tr["t_exit"]),
                "sa": at(tr["t_apex"]),
                "dir": tr["direction"],
            }
            for tr in turns
        ],
        "map": map_data,
        "t_range": [float(t[0]), float(t[-1])],
        "s_range": None if driven is None else [float(driven[0]), float(driven[-1])],
        "seat_checks": seat_data,
    }
    return _page(title, str(source), "".join(body), data)


def write_session_report(run: RunResults, path: str | Path, title: str | None = None) -> Path:
    """Write the HTML report of one run, atomically.

    Parameters
    ----------
    run : a run (in memory or :func:`replay.results.load_run`); when ``run.turns`` holds no
        metrics they are computed with the run's configuration.
    path : the ``.html`` file to write
    title : page title (default from the session's source)

    Returns
    -------
    ``path``. The page holds: what was run (source, mapping, presets, every non-default
    parameter), the ranking of schemes with the reasons, a track map and lap table, the
    per-turn table with the best scheme highlighted, interactive plots of a_y, physical and
    perceived pressure and bladder pc with the turns shaded, and every metric.
    """
    return write_text(path, session_report_html(run, title))


# ---------------------------------------------------------------------------------------------
# comparison


def _aggregate(metrics: pa.Table) -> dict[str, dict[str, Any]]:
    """turn_id -> {direction, s_ref (median apex), count, first occurrence row, per-scheme means}."""
    out: dict[str, dict[str, Any]] = {}
    rows = metrics.to_pylist()
    for row in rows:
        entry = out.setdefault(
            row["turn_id"],
            {"direction": row["direction"], "s": [], "occ": [], "first": row, "values": {}},
        )
        if row["occurrence"] not in entry["occ"]:
            entry["occ"].append(row["occurrence"])
            entry["s"].append(row["s_apex"])
        entry["values"].setdefault(row["scheme"], []).append(row)
    for entry in out.values():
        s = np.asarray(entry["s"], dtype=np.float64)
        entry["s_ref"] = float(np.median(s)) if np.all(np.isfinite(s)) and s.size else math.nan
        entry["count"] = len(entry["occ"])
    return out


def select_lap(run: RunResults, lap: int) -> RunResults:
    """The part of ``run`` driven on lap ``lap``: for comparing two laps of one session.

    The session, models and scheme tables keep the rows of that lap (their absolute times);
    the turns, the occurrences on that lap. Raises :class:`InputError` when the session has no
    ``lap`` column or not that lap.
    """
    session = run.session
    if not session.has("lap"):
        raise InputError("the session has no 'lap' column: it cannot be split into laps")
    laps = np.asarray(session.column("lap"))
    keep = laps == lap
    if not keep.any():
        have = ", ".join(str(int(v)) for v in np.unique(laps))
        raise InputError(f"lap {lap} is not in the session; its laps: {have}")
    mask = pa.array(keep)

    def rows(table: pa.Table, name: str) -> pa.Table:
        if table.num_rows != keep.size:
            raise InputError(
                f"{name} has {table.num_rows} rows, the session {keep.size}: not one clock, "
                "cannot cut a lap out of it"
            )
        return table.filter(mask)

    turns = run.turns
    if turns is not None and "lap" in turns.column_names:
        turns = turns.filter(pc.equal(turns.column("lap"), lap))
    return dataclasses.replace(
        run,
        session=dataclasses.replace(session, table=rows(session.table, "session")),
        models=rows(run.models, "models"),
        schemes={sid: rows(tbl, f"scheme {sid!r}") for sid, tbl in run.schemes.items()},
        turns=turns,
    )


def align_turns(
    aggs: Sequence[dict[str, dict[str, Any]]], tolerance_m: float
) -> list[list[str | None]]:
    """Rows of turn ids, one column per run, the same corner on one row.

    With lap distance in both runs, a turn of a later run is matched to the first run's turn of
    the same direction whose median apex distance is nearest (within ``tolerance_m``), one to
    one, nearest pairs first; otherwise turns are matched by id (their order in the lap).
    Turns only some runs have get their own row.
    """
    base = aggs[0]
    order = sorted(
        base, key=lambda k: (base[k]["s_ref"] if math.isfinite(base[k]["s_ref"]) else math.inf, k)
    )
    rows: list[list[str | None]] = [[k] + [None] * (len(aggs) - 1) for k in order]
    for j, other in enumerate(aggs[1:], start=1):
        use_s = all(math.isfinite(e["s_ref"]) for e in base.values()) and all(
            math.isfinite(e["s_ref"]) for e in other.values()
        )
        taken: set[str] = set()
        if use_s:
            pairs = sorted(
                (abs(base[a]["s_ref"] - other[b]["s_ref"]), a, b)
                for a in base
                for b in other
                if base[a]["direction"] == other[b]["direction"]
                and abs(base[a]["s_ref"] - other[b]["s_ref"]) <= tolerance_m
            )
            used_a: set[str] = set()
            for _, a, b in pairs:
                if a in used_a or b in taken:
                    continue
                used_a.add(a)
                taken.add(b)
                rows[order.index(a)][j] = b
        else:
            for k in other:
                if k in base and base[k]["direction"] == other[k]["direction"]:
                    rows[order.index(k)][j] = k
                    taken.add(k)
        for k in sorted(set(other) - taken):
            extra: list[str | None] = [None] * len(aggs)
            extra[j] = k
            rows.append(extra)
    return rows


def _lap_distance_window(
    run: RunResults, tr: dict[str, Any], margin_s: float = 5.0
) -> tuple[np.ndarray, np.ndarray] | None:
    """(sample indices, lap distance [m]) of one turn occurrence and ``margin_s`` around it.

    The stretch is cut where the lap distance restarts (a new lap), keeping the apex's side,
    so that the distance only grows over it. None without a usable lap distance.
    """
    s = run.session
    if not s.has("chassis_distance"):
        return None
    t = run.models.column("t").to_numpy()
    d = np.interp(t, s.t, np.asarray(s.column("chassis_distance"), dtype=np.float64))
    i0, i1 = np.searchsorted(t, [tr["t_entry"] - margin_s, tr["t_exit"] + margin_s])
    ia = int(np.clip(np.searchsorted(t, tr["t_apex"]), i0, max(i1 - 1, i0)))
    idx = np.arange(i0, i1)
    if idx.size < 2 or not np.all(np.isfinite(d[idx])):
        return None
    back = np.flatnonzero(np.diff(d[idx]) <= 0)  # lap resets (and standstill)
    lo = idx[0] + (int(back[back < ia - idx[0]].max()) + 1 if np.any(back < ia - idx[0]) else 0)
    after = back[back >= ia - idx[0]]
    hi = idx[0] + int(after.min()) + 1 if after.size else idx[-1] + 1
    keep = np.arange(lo, hi)
    return (keep, d[keep]) if keep.size >= 2 else None


def _segment(
    run: RunResults, tr: dict[str, Any], grid: np.ndarray, by: str = "time"
) -> dict[str, Any]:
    """One run's reference and scheme traces of a turn on ``grid`` [kPa].

    ``by="time"``: ``grid`` is the time from the turn's entry [s]; ``by="distance"``: the lap
    distance [m], so that the same corner lines up in runs driven at different speeds.
    """
    t = run.models.column("t").to_numpy()
    if by == "distance":
        window = _lap_distance_window(run, tr)

        def on_grid(y: np.ndarray) -> np.ndarray:
            if window is None:
                return np.full(grid.size, np.nan)
            idx, d = window
            return np.interp(grid, d, y[idx], left=np.nan, right=np.nan)
    else:

        def on_grid(y: np.ndarray) -> np.ndarray:
            return np.interp(tr["t_entry"] + grid, t, y, left=np.nan, right=np.nan)

    ref_p = on_grid(run.models.column("chassis_p_lat_perceived").to_numpy())
    ref_t = on_grid(run.models.column("chassis_p_lat").to_numpy())
    out: dict[str, Any] = {
        "ref": {"perceived": _js_list(ref_p * 1e-3, 3), "total": _js_list(ref_t * 1e-3, 3)},
        "schemes": {},
    }
    sources = {
        BASELINE: (
            run.models.column("cueing_p_lat_perceived").to_numpy(),
            run.models.column("cueing_p_lat").to_numpy(),
        )
    }
    for sid, table in run.schemes.items():
        sources[sid] = (_col(run, table, "y_perceived"), _col(run, table, "y_total"))
    for sid, (yp, yt) in sources.items():
        out["schemes"][sid] = {
            "perceived": _js_list(on_grid(yp) * 1e-3, 3),
            "total": _js_list(on_grid(yt) * 1e-3, 3),
        }
    return out


def compare_report_html(
    runs: Sequence[RunResults], labels: Sequence[str] | None = None, title: str | None = None
) -> str:
    """The comparison report as one HTML string (see :func:`write_compare_report`)."""
    if len(runs) < 2:
        raise InputError(f"compare needs at least two runs, got {len(runs)}")
    labels = (
        list(labels) if labels is not None else [f"run {chr(65 + i)}" for i in range(len(runs))]
    )
    if len(labels) != len(runs):
        raise InputError(f"compare: {len(labels)} label(s) for {len(runs)} runs")
    computed = [run_metrics(r) for r in runs]
    metrics_list = [m for m, _ in computed]
    metrics_cfg = computed[0][1]
    metric = metrics_cfg.rank_metric
    turn_cfg = _configs(runs[0])[1]
    aggs = [_aggregate(m) for m in metrics_list]
    aligned = align_turns(aggs, turn_cfg.match_tolerance_m)
    schemes: list[str] = [BASELINE]
    for r in runs:
        for s in r.schemes:
            if s not in schemes:
                schemes.append(s)
    common = [s for s in schemes if all(s == BASELINE or s in r.schemes for r in runs)]

    def mean_of(agg: dict[str, Any] | None, sid: str, col: str = metric) -> float:
        if agg is None or sid not in agg["values"]:
            return math.nan
        return _nanmean([row[col] for row in agg["values"][sid]])

    # overall: per scheme, the mean over aligned turns present in every run
    full_rows = [row for row in aligned if all(k is not None for k in row)]
    overall_rows = []
    overall_rows_values: list[tuple[str, float]] = []
    for sid in common:
        vals = []
        for j in range(len(runs)):
            vals.append(_nanmean([mean_of(aggs[j][row[j]], sid) for row in full_rows]))  # type: ignore[index]
        overall_rows_values.append((sid, vals[0]))
        cells = [f"{_swatch(_color_of(sid))}{_esc(sid)}"] + [_fmt(v, 1e-3) for v in vals]
        for j in range(1, len(runs)):
            d = vals[j] - vals[0]
            pct = 100 * d / vals[0] if math.isfinite(vals[0]) and vals[0] else math.nan
            cls = "better" if d < -_TIE_PA else "worse" if d > _TIE_PA else ""
            cells.append(f'<td class="{cls}">{_fmt(d, 1e-3)} ({_fmt(pct, digits=0)} %)</td>')
        whole = [session_errors(r).get(sid, math.nan) for r in runs]
        cells += [_fmt(w, 1e-3) for w in whole]
        overall_rows.append(cells)
    letters = [chr(65 + i) if i < 26 else f"R{i + 1}" for i in range(len(runs))]
    overall_headers = (
        ["scheme"]
        + [f"{x} [kPa]" for x in letters]
        + [f"Δ {x} − {letters[0]} [kPa]" for x in letters[1:]]
        + [f"session RMS perceived {x} [kPa]" for x in letters]
    )
    # the default scheme of the aligned plot: the first run's best (the passive seat excluded)
    ranked = sorted(
        (r for r in overall_rows_values if r[0] != BASELINE and math.isfinite(r[1])),
        key=lambda r: r[1],
    )
    default_scheme = ranked[0][0] if ranked else common[0]

    # per aligned turn
    turn_headers = ["turn"] + [f"id {x}" for x in letters] + ["dir", "apex [m]", "laps"]
    turn_headers += [f"{_swatch(_color_of(sid))}{_esc(sid)}" for sid in common]
    turn_rows = []
    compare_turns = []
    grid_data: dict[str, Any] = {}
    for n, row in enumerate(aligned):
        present = [aggs[j][k] if k is not None else None for j, k in enumerate(row)]
        first = next(p for p in present if p is not None)
        key = f"A{n + 1:02d}"
        cells = [key] + [_esc(k) if k else "–" for k in row]
        cells += [
            _esc(first["direction"]),
            _fmt(first["s_ref"], digits=0),
            " / ".join(str(p["count"]) if p else "0" for p in present),
        ]
        for sid in common:
            vals = [mean_of(p, sid) for p in present]
            text = " → ".join(_fmt(v, 1e-3) for v in vals)
            d = vals[-1] - vals[0]
            if math.isfinite(d):
                cls = "better" if d < -_TIE_PA else "worse" if d > _TIE_PA else ""
                cells.append(f'<td class="{cls}">{text} <small>({d * 1e-3:+.2f})</small></td>')
            else:
                cells.append(text)
        turn_rows.append(cells)
        # aligned traces of each run's first occurrence, on a grid from entry
        durations = [p["first"]["t_exit"] - p["first"]["t_entry"] for p in present if p is not None]
        pad = 0.5
        grid = np.linspace(-pad, max(durations) + pad, ALIGNED_POINTS)
        per_run = [
            _segment(runs[j], p["first"], grid) if p is not None else None
            for j, p in enumerate(present)
        ]
        # the same corner by lap distance: from the earliest entry to the latest exit of all
        # runs, so that runs at different speeds line up where the car is on the track
        s_in = [p["first"].get("s_entry") for p in present if p is not None]
        s_out = [p["first"].get("s_exit") for p in present if p is not None]
        by_distance = all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in (*s_in, *s_out)
        ) and all(r.session.has("chassis_distance") for r in runs)
        per_run_d: list[dict[str, Any] | None] = []
        grid_s = np.empty(0)
        if by_distance:
            margin_m = 20.0
            grid_s = np.linspace(min(s_in) - margin_m, max(s_out) + margin_m, ALIGNED_POINTS)
            per_run_d = [
                _segment(runs[j], p["first"], grid_s, by="distance") if p is not None else None
                for j, p in enumerate(present)
            ]
        label = f"{key}: " + " / ".join(k or "–" for k in row) + f" ({first['direction']})"
        compare_turns.append({"key": key, "label": label})
        empty = [None] * ALIGNED_POINTS
        entry: dict[str, Any] = {
            "label": label,
            "x": _js_list(grid, 3),
            "ref": {"perceived": [], "total": []},
            "schemes": {},
        }
        for suffix, segs in (("", per_run), ("_d", per_run_d)):
            if not segs:
                continue
            entry["ref" + suffix] = {
                kind: [seg["ref"][kind] if seg else empty for seg in segs]
                for kind in ("perceived", "total")
            }
            entry["schemes" + suffix] = {
                sid: {
                    kind: [
                        seg["schemes"][sid][kind] if seg and sid in seg["schemes"] else empty
                        for seg in segs
                    ]
                    for kind in ("perceived", "total")
                }
                for sid in schemes
            }
        if by_distance:
            entry["xd"] = _js_list(grid_s, 2)
        grid_data[key] = entry

    # configuration differences between the runs
    cfgs = [_configs(r)[0] for r in runs]
    diff_rows = []
    if all(c is not None for c in cfgs):
        flat = [non_defaults(c) for c in cfgs]
        keys = sorted(set().union(*flat))
        for k in keys:
            vals = [f.get(k, _field_meta(cfgs[0], k)[2]) for f in flat]
            if len({json.dumps(v, default=str) for v in vals}) > 1:
                diff_rows.append([f"<code>{_esc(k)}</code>"] + [_esc(v) for v in vals])
    sessions_same = (
        len(
            {
                (r.run_info.get("input") or {}).get("sha256")
                or (r.session.metadata or {}).get("sha256")
                or id(r)
                for r in runs
            }
        )
        == 1
    )

    title = title or "asreplay comparison — " + " vs ".join(labels)
    body = [
        '<section><h2>Summary</h2><p class="note">',
        "one session under " + str(len(runs)) + " configurations"
        if sessions_same
        else f"{len(runs)} sessions",
        f"; {len(full_rows)} turn(s) found in every run, {len(aligned) - len(full_rows)} in only some. "
        f"Values are the mean of <code>{_esc(metric)}</code> over the laps of each corner [kPa], "
        f"lower is better; Δ is each run minus A (green: better). Per turn: "
        f"{' → '.join(letters)} (Δ {letters[-1]} − A, kPa).</p>"
        + "<p>"
        + "; ".join(
            f'<span class="swatch" style="background:{_RUN_COLORS[j % len(_RUN_COLORS)]}"></span>'
            f"<b>{letters[j]}</b> = {_esc(lab)}"
            for j, lab in enumerate(labels)
        )
        + "</p>"
        + _caveats_html(
            [
                f"{lab}: {c[0].lower()}{c[1:]}"
                for r, lab in zip(runs, labels, strict=True)
                for c in session_caveats(r)
            ]
        )
        + "</section>",
        f'<section id="overall"><h2>Overall</h2>{_table(overall_headers, overall_rows)}</section>',
        f'<section id="turns"><h2>Per turn, aligned</h2><div class="scroll" id="turn-table">{_table(turn_headers, turn_rows, left=len(labels) + 2)}</div></section>',
        '<section id="aligned"><h2>The same turn in each run</h2><div class="controls"><label>turn <select id="cmp-turn">',
        "".join(
            f'<option value="{_esc(c["key"])}">{_esc(c["label"])}</option>' for c in compare_turns
        ),
        '</select></label><label>scheme <select id="cmp-scheme">',
        "".join(
            f'<option value="{_esc(s)}"{" selected" if s == default_scheme else ""}>{_esc(s)}</option>'
            for s in common
        ),
        '</select></label><label>align by <select id="cmp-align">'
        '<option value="time">time from turn entry</option>'
        '<option value="distance">lap distance</option></select></label>'
        '<span class="note">first lap of the corner in each run; solid: '
        f"{_esc(labels[0])}, dashed: the others; by lap distance the same corner lines up "
        "even when the runs were driven at different speeds</span></div>"
        '<div class="plot" id="cmp-perceived"></div><div class="plot" id="cmp-total"></div></section>',
        '<section id="what"><h2>What was run</h2>',
    ]
    if diff_rows:
        body.append(
            "<h3>Parameters that differ</h3>" + _table(["parameter", *map(_esc, labels)], diff_rows)
        )
    elif all(c is not None for c in cfgs):
        body.append('<p class="note">The runs have the same configuration.</p>')
    body.append(
        '<div class="grid2">'
        + "".join(
            f"<div>{_what_was_run(r, lab)}</div>" for r, lab in zip(runs, labels, strict=True)
        )
        + "</div></section>"
    )
    plots: list[dict[str, Any]] = []
    body.append('<section id="plots"><h2>Side by side</h2><div class="grid2">')
    for j, (r, lab) in enumerate(zip(runs, labels, strict=True)):
        p = _time_plots(r, prefix=f"r{j}-", title_suffix=f" — {lab}")
        p = [q for q in p if q["id"].endswith("plot-perceived")]
        for q in p:
            q["group"] = f"time{j}"
            q["shade"] = False
        plots += p
        body.append(
            "<div>" + "".join(f'<div class="plot" id="{q["id"]}"></div>' for q in p) + "</div>"
        )
    body.append("</div></section>")
    body.append(
        f"<section><details><summary>what each metric means</summary>{_columns_legend()}</details></section>"
    )
    data = {
        "plots": plots,
        "turns": [],
        "map": None,
        "t_range": [0.0, 1.0],
        "compare": {
            "runs": letters,
            "run_colors": list(_RUN_COLORS[: len(labels)])
            if len(labels) <= len(_RUN_COLORS)
            else [_RUN_COLORS[i % len(_RUN_COLORS)] for i in range(len(labels))],
            "data": grid_data,
        }
        if grid_data
        else None,
    }
    return _page(title, " vs ".join(labels), "".join(body), data)


def write_compare_report(
    runs: Sequence[RunResults],
    labels: Sequence[str] | None,
    path: str | Path,
    title: str | None = None,
) -> Path:
    """Write the comparison of two or more runs, turn by turn, atomically.

    Parameters
    ----------
    runs : the runs (two sessions, or one session under two configurations)
    labels : one short name per run (default ``run A``, ``run B``, …)
    path : the ``.html`` file to write

    Returns
    -------
    ``path``. The page holds the overall difference per scheme, the per-turn table with the
    same corners aligned (by lap distance when both runs have it, else by turn id), each run's
    values and the difference to the first run, an aligned plot of any one turn and scheme in
    every run, the parameters that differ, and each run's perceived-pressure trace side by side.
    """
    return write_text(path, compare_report_html(runs, labels, title))
