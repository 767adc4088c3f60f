"""The HTML report of a sweep or a tuning run: one self-contained file (uPlot inlined).

Sections: what was swept; the best point per scheme with what it changes per turn against the
base configuration; one plot per swept parameter (each metric against the parameter, the mean
over the other parameters and the sessions: its main effect); the Pareto front (perceived
error against air use, every non-dominated point); the non-dominated points as a table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from replay.atomic import write_text
from reports import html_blocks as H

__all__ = ["sweep_report_html", "write_sweep_report"]

BASE_POINT = -1  # replay.sweep.BASE_POINT (reports do not import replay's engine)

_PLOTTED = (
    ("rms_error_pa", "perceived RMS error [kPa]", 1e-3),
    ("time_saturated_s", "time at the pressure ceiling [s]", 1.0),
    ("valve_tv_pa", "air use: valve activity [bar]", 1e-5),
)


def _finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _param_plots(
    aggregated: Sequence[Mapping[str, Any]], params: Sequence[str], schemes: Sequence[str]
) -> list[dict[str, Any]]:
    plots = []
    rows = [r for r in aggregated if r["point"] != BASE_POINT]
    for i, p in enumerate(params):
        xs = sorted({float(r[p]) for r in rows if _finite(r[p]) is not None})
        if len(xs) < 2:
            continue
        for metric, label, scale in _PLOTTED:
            series = []
            for sid in schemes:
                y = []
                for x in xs:
                    vals = [
                        float(r[metric])
                        for r in rows
                        if r["scheme"] == sid
                        and _finite(r[p]) == x
                        and _finite(r[metric]) is not None
                    ]
                    y.append(round(float(np.mean(vals)) * scale, 6) if vals else None)
                series.append({"label": sid, "color": H.color_of(sid), "y": y, "points": True})
            plots.append(
                {
                    "id": f"param-{i}-{metric}",
                    "title": f"{label} against {p}",
                    "xlabel": p,
                    "ylabel": label,
                    "x": xs,
                    "series": series,
                    "group": f"param-{i}",
                    "height": 240,
                }
            )
    return plots


def _pareto_plot(pareto: pa.Table, schemes: Sequence[str]) -> dict[str, Any] | None:
    rows = pareto.to_pylist()
    if not rows:
        return None
    xs = sorted({round(float(r["valve_tv_pa"]) * 1e-5, 6) for r in rows})
    series = []
    for sid in schemes:
        by_x = {
            round(float(r["valve_tv_pa"]) * 1e-5, 6): float(r["rms_error_pa"]) * 1e-3
            for r in rows
            if r["scheme"] == sid
        }
        if not by_x:
            continue
        y = [round(by_x[x], 6) if x in by_x else None for x in xs]
        series.append({"label": sid, "color": H.color_of(sid), "y": y, "points": True})
    return {
        "id": "pareto-plot",
        "title": "Pareto front: perceived error against air use (non-dominated points)",
        "xlabel": "air use: valve activity [bar]",
        "ylabel": "perceived RMS error [kPa]",
        "x": xs,
        "series": series,
        "group": "pareto",
        "height": 320,
    }


def _changes(params: Sequence[str], best: Mapping[str, Any], base: Mapping[str, Any]) -> str:
    out = []
    for p in params:
        b, v = base.get(p), best.get(p)
        mark = "" if v == b else " ←"
        out.append(
            f"<code>{H.escape(p)}</code> = {H.escape(_short(v))} (base {H.escape(_short(b))}){mark}"
        )
    return "<br>".join(out)


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _turn_changes(
    scheme: str,
    best_point: int,
    tasks: Sequence[Any],
    turns: Mapping[str, pa.Table],
) -> str:
    """Per turn (over the sessions): perceived RMS error at the base and at the best point."""

    def collect(point: int) -> dict[tuple[str, str, int], float]:
        out = {}
        for t in tasks:
            if t.point != point or t.key not in turns:
                continue
            for r in turns[t.key].to_pylist():
                if r["scheme"] == scheme:
                    out[(Path(t.session.path).name, r["turn_id"], r["occurrence"])] = r[
                        "rms_err_perceived"
                    ]
        return out

    base, best = collect(BASE_POINT), collect(best_point)
    keys = sorted(set(base) & set(best), key=lambda k: (k[0], k[2]))
    if not keys:
        return '<p class="note">No per-turn results (no turn was detected).</p>'
    rows = []
    for k in keys:
        b, v = base[k], best[k]
        delta = (v - b) if (_finite(v) is not None and _finite(b) is not None) else math.nan
        cls = "best" if delta < 0 else ""
        rows.append(
            [
                H.escape(k[0]),
                H.escape(k[1]),
                H.fmt(b, 1e-3),
                H.fmt(v, 1e-3),
                f'<td class="{cls}">{H.fmt(delta, 1e-3)}</td>',
            ]
        )
    return H.table(
        ["session", "turn", "base [kPa]", "best [kPa]", "change [kPa]"],
        rows,
        cls="turn-changes",
        left=2,
    )


def sweep_report_html(
    *,
    table: pa.Table,
    aggregated: Sequence[Mapping[str, Any]],
    pareto: pa.Table,
    params: Sequence[str],
    tasks: Sequence[Any],
    turns: Mapping[str, pa.Table],
    title: str,
    extra: str = "",
) -> str:
    """The report as one HTML string (see :func:`write_sweep_report`).

    Parameters
    ----------
    table : pa.Table
        sweep.parquet: one row per point, session and scheme.
    aggregated : sequence of mapping
        One row per point and scheme, aggregated over the sessions
        (:func:`replay.sweep.aggregate`); the base point is the reference.
    pareto : pa.Table
        pareto.parquet: the points on the Pareto front per scheme.
    params : sequence of str
        The swept ``table.key`` names (one plot each).
    tasks : sequence of Task
        The sweep's tasks (point, session, key), to find each point's turn rows.
    turns : mapping
        Task key -> its per-turn rows (for the turns a point changes most).
    title : str
        The page title.
    extra : str
        HTML inserted after the introduction (tuning adds its trials there).

    Returns
    -------
    str
        A self-contained HTML page.
    """
    schemes = list(dict.fromkeys(table.column("scheme").to_pylist()))
    base_rows = {r["scheme"]: r for r in aggregated if r["point"] == BASE_POINT}
    best: dict[str, Mapping[str, Any]] = {}
    for r in aggregated:
        if r["point"] == BASE_POINT or _finite(r["rms_error_pa"]) is None:
            continue
        cur = best.get(r["scheme"])
        if cur is None or (r["rms_error_pa"], r["point"]) < (cur["rms_error_pa"], cur["point"]):
            best[r["scheme"]] = r
    errors = [e for e in table.column("error").to_pylist() if e is not None]
    n_points = len({p for p in table.column("point").to_pylist() if p != BASE_POINT})
    sessions = list(dict.fromkeys(table.column("session").to_pylist()))
    body = [
        "<section><h2>What was swept</h2>",
        f"<p>{n_points} point(s) × {len(sessions)} session(s) × {len(schemes)} scheme(s); "
        f"parameters: {', '.join(f'<code>{H.escape(p)}</code>' for p in params)}. Metrics are "
        "aggregated over the sessions: RMS errors averaged, times and air use summed.</p>",
        f'<p class="note">sessions: {", ".join(H.escape(Path(s).name) for s in sessions)}</p>',
        (
            f'<p class="note" id="failed">{len(errors)} row(s) failed: {H.escape(errors[0])}</p>'
            if errors
            else ""
        ),
        extra,
        "</section>",
        '<section id="best"><h2>Best point per scheme (lowest perceived RMS error)</h2>',
    ]
    rows = []
    for sid in schemes:
        b, base = best.get(sid), base_rows.get(sid)
        if b is None:
            continue
        rows.append(
            [
                H.escape(sid),
                str(b["point"]),
                _changes(params, b, base or {}),
                H.fmt(base["rms_error_pa"] if base else None, 1e-3),
                H.fmt(b["rms_error_pa"], 1e-3),
                H.fmt(b["time_saturated_s"]),
                H.fmt(b["valve_tv_pa"], 1e-5),
            ]
        )
    body.append(
        H.table(
            [
                "scheme",
                "point",
                "parameters",
                "base RMS [kPa]",
                "best RMS [kPa]",
                "ceiling [s]",
                "air use [bar]",
            ],
            rows,
            cls="best-table",
            left=3,
        )
    )
    for sid, b in best.items():
        body.append(
            f"<h3>{H.escape(sid)}: point {b['point']} against the base, turn by turn</h3>"
            + _turn_changes(sid, int(b["point"]), tasks, turns)
        )
    body.append("</section>")
    plots = _param_plots(aggregated, params, schemes)
    body.append('<section id="params"><h2>Parameters against metrics</h2>')
    body.append(
        '<p class="note">Each point: the mean over the other parameters and the sessions.</p>'
    )
    for p in plots:
        body.append(f'<div class="plot" id="{p["id"]}"></div>')
    body.append("</section>")
    pp = _pareto_plot(pareto, schemes)
    body.append('<section id="pareto"><h2>Pareto front</h2>')
    body.append(
        '<p class="note">Per scheme, its points that no other of its points beats on perceived '
        "error, time at the pressure ceiling and air use together; the plot shows two of the "
        "three.</p>"
    )
    if pp is not None:
        plots.append(pp)
        body.append(f'<div class="plot" id="{pp["id"]}"></div>')
    prow = [
        [
            str(r["point"]),
            H.escape(r["scheme"]),
            "<br>".join(f"{H.escape(p)} = {H.escape(_short(r[p]))}" for p in params),
            H.fmt(r["rms_error_pa"], 1e-3),
            H.fmt(r["time_saturated_s"]),
            H.fmt(r["valve_tv_pa"], 1e-5),
        ]
        for r in pareto.to_pylist()
    ]
    body.append(
        H.table(
            ["point", "scheme", "parameters", "RMS [kPa]", "ceiling [s]", "air use [bar]"],
            prow,
            cls="pareto-table",
            left=3,
        )
    )
    body.append("</section>")
    return H.page(title, f"{n_points} points", "".join(body), {"plots": plots})


def write_sweep_report(path: str | Path, **kwargs: Any) -> Path:
    """Write the sweep report atomically (keyword arguments of :func:`sweep_report_html`).

    Parameters
    ----------
    path : str or Path
        The HTML file to write.
    **kwargs
        The keyword arguments of :func:`sweep_report_html`.

    Returns
    -------
    Path
        ``path``.
    """
    return write_text(path, sweep_report_html(**kwargs))
