"""Session-report sections of the conflict, headroom and chain-response analyses.

Self-contained: :func:`seat_checks_sections` returns the HTML of two sections and the JSON the
page script draws from (``D.seat_checks``: the Bode-style plots, the headroom map with the
conflict markers); :func:`reports.html.session_report_html` hooks them in.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyarrow as pa

from replay.palette import REFERENCE_COLOR, hex_color
from replay.results import RunResults
from reports import html_blocks as H
from reports.conflict import conflict_intervals
from reports.headroom import headroom_margin
from reports.metrics_config import BASELINE, MetricsConfig
from reports.seat_checks import scheme_conflict, session_responses

__all__ = ["seat_checks_sections"]

_REFERENCE = "reference"


def _ceiling_pa(run: RunResults) -> float:
    return float(run.config.bladder.ceiling_pa)


def _responses(run: RunResults, config: MetricsConfig) -> dict[str, Any]:
    found = run.run_info.get("response") if isinstance(run.run_info, dict) else None
    if isinstance(found, dict) and found:
        return found
    # a run folder written before these analyses: compute them now
    return session_responses(run.models, run.session.column("chassis_ay"), run.schemes, config)


def _turn_rows(metrics: pa.Table, schemes: list[str]) -> str:
    """Per turn and scheme: conflict time, the smaller trunk headroom and the demand cut."""
    cols = ["occurrence", "turn_id", "t_entry", "t_exit", "scheme", "conflict_s"]
    cols += ["conflict_peak_pa", "headroom_left_pa", "headroom_right_pa"]
    cols += ["cut_left_pa_s", "cut_right_pa_s"]
    if any(c not in metrics.column_names for c in cols):
        return '<p class="note">This run\'s turns.parquet predates the conflict columns.</p>'
    by_turn: dict[int, dict[str, Any]] = {}
    for r in metrics.select(cols).to_pylist():
        by_turn.setdefault(r["occurrence"], {"turn": r, "cells": {}})["cells"][r["scheme"]] = r
    headers = ["turn", "entry [s]"] + [
        f"{H.swatch(H.color_of(s))}{H.escape(s)}<br>conflict [s] · headroom [kPa] · cut [kPa·s]"
        for s in schemes
    ]
    rows, attrs = [], []
    for occ in sorted(by_turn):
        tr = by_turn[occ]["turn"]
        cells = [H.escape(tr["turn_id"]), H.fmt(tr["t_entry"])]
        for s in schemes:
            r = by_turn[occ]["cells"].get(s)
            if r is None:
                cells.append("–")
                continue
            headroom = min(
                (v for v in (r["headroom_left_pa"], r["headroom_right_pa"]) if _finite(v)),
                default=math.nan,
            )
            cuts = [v for v in (r["cut_left_pa_s"], r["cut_right_pa_s"]) if _finite(v)]
            cut = float(sum(cuts)) if cuts else math.nan  # NaN: the table records no demand
            text = f"{H.fmt(r['conflict_s'])} · {H.fmt(headroom, 1e-3, 1)} · {H.fmt(cut, 1e-3, 1)}"
            cls = ' class="worse"' if (r["conflict_s"] or 0) > 0 or headroom == 0 else ""
            cells.append(f'<td{cls} data-conflict-s="{r["conflict_s"]}">{text}</td>')
        rows.append(cells)
        attrs.append(
            f' class="clickable" data-t0="{tr["t_entry"]:.4f}" data-t1="{tr["t_exit"]:.4f}"'
        )
    return f'<div class="scroll" id="seat-turn-table">{H.table(headers, rows, left=2, row_attrs=attrs)}</div>'


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _map(run: RunResults, config: MetricsConfig, ceiling: float) -> dict[str, Any] | None:
    s = run.session
    if not (s.has("chassis_x") and s.has("chassis_y")) or not run.schemes:
        return None
    t_m = run.models.column("t").to_numpy()
    x = np.interp(t_m, s.t, s.column("chassis_x"))
    y = np.interp(t_m, s.t, s.column("chassis_y"))
    step = max(1, x.size // H.MAX_POINTS)
    n = (x.size // step) * step
    out: dict[str, Any] = {
        "x": H.js_list(x[:n:step], 2),
        "y": H.js_list(y[:n:step], 2),
        "ceiling_kpa": ceiling / 1e3,
        "schemes": {},
    }
    for sid, table in run.schemes.items():
        margin = headroom_margin(
            table.column("pc_trunk_left").to_numpy(),
            table.column("pc_trunk_right").to_numpy(),
            ceiling,
        )
        # the worst (smallest) margin of each drawn stretch
        worst = margin[:n].reshape(-1, step).min(axis=1) / 1e3
        c = scheme_conflict(run.models, table, config)
        markers = []
        for a, b, peak in conflict_intervals(t_m, c.mask, c.strength):
            i = int(np.searchsorted(t_m, 0.5 * (a + b)))
            i = min(i, x.size - 1)
            markers.append(
                {"x": round(float(x[i]), 2), "y": round(float(y[i]), 2), "t0": a, "t1": b,
                 "peak_kpa": round(peak / 1e3, 3)}
            )  # fmt: skip
        out["schemes"][sid] = {"headroom_kpa": H.js_list(worst, 2), "conflicts": markers}
    return out


def _bode_plots(resp: dict[str, Any], sources: list[str]) -> list[dict[str, Any]]:
    plots = []
    chains = (
        ("ay_to_perceived", "chassis a_y → perceived pressure", 1e-3, "gain [kPa/(m/s²)]"),
        ("reference_to_perceived", "reference perceived → delivered perceived", 1.0, "gain [1]"),
    )
    for chain, label, scale, gain_unit in chains:
        present = [s for s in sources if resp.get(s, {}).get(chain, {}).get("freq_hz")]
        if not present:  # nothing estimated (a session shorter than five short segments)
            continue
        freq = resp[present[0]][chain]["freq_hz"]
        for kind, unit in (("gain", gain_unit), ("phase_deg", "phase [deg]")):
            series = []
            for s in present:
                values = resp[s][chain][kind]
                k = scale if kind == "gain" else 1.0
                color = hex_color(REFERENCE_COLOR) if s == _REFERENCE else H.color_of(s)
                series.append(
                    {
                        "label": s,
                        "color": color,
                        "width": 2.2 if s == _REFERENCE else 1.4,
                        "dash": [4, 3] if s == BASELINE else None,
                        "y": [None if v is None else round(v * k, 5) for v in values],
                    }
                )
            plots.append(
                {
                    "id": f"bode-{chain}-{'gain' if kind == 'gain' else 'phase'}",
                    "title": f"{label}: {'gain' if kind == 'gain' else 'phase'} (gaps: not identified)",
                    "ylabel": unit,
                    "xlabel": "frequency [Hz]",
                    "group": f"bode-{chain}",
                    "shade": False,
                    "logx": True,
                    "height": 240,
                    "x": freq,
                    "series": series,
                }
            )
    return plots


def _latency_table(resp: dict[str, Any], sources: list[str]) -> str:
    def band(chain: dict[str, Any]) -> str:
        if "skipped" in chain:
            return f"not estimated: {chain['skipped']}"
        lo, hi = chain.get("band_hz", [None, None])
        if lo is None:
            return "nothing identified: too little excitation"
        return f"{lo:.2g}–{hi:.2g} Hz ({chain.get('identified_bins', 0)} bins)"

    rows = []
    for s in sources:
        for chain_name, chain in resp.get(s, {}).items():
            rows.append(
                (
                    f"{H.swatch(hex_color(REFERENCE_COLOR) if s == _REFERENCE else H.color_of(s))}{H.escape(s)}",
                    H.escape(chain_name.replace("_", " ")),
                    H.escape(band(chain)),
                    H.fmt(chain.get("latency_phase_s"), 1e3, 0),
                    H.fmt(chain.get("latency_xcorr_s"), 1e3, 0),
                    H.fmt(chain.get("xcorr_peak"), 1.0, 2),
                )
            )
    return H.table(
        ["source", "chain", "identified band", "latency from the phase slope [ms]",
         "latency from the cross correlation [ms]", "ρ at that lag"],
        rows,
        left=3,
    )  # fmt: skip


def seat_checks_sections(
    run: RunResults, metrics: pa.Table, config: MetricsConfig
) -> tuple[str, dict[str, Any]]:
    """HTML of the conflict/headroom and the chain-response sections, and their page data.

    Parameters
    ----------
    run : RunResults
        The run (models, scheme tables, run.json ``response``).
    metrics : pa.Table
        Its turns.parquet (the per-turn conflict and headroom columns).
    config : MetricsConfig
        The ``[metrics]`` thresholds quoted in the notes.

    Returns
    -------
    html : str
        ``<section id="seat-checks">`` (per-turn table, headroom map with conflict markers) and
        ``<section id="response">`` (latency table, Bode-style plots).
    data : dict
        ``{"plots": [...], "map": {...} | None}`` for the page script (``D.seat_checks``).
    """
    schemes = list(run.schemes)
    ceiling = _ceiling_pa(run)
    m = _map(run, config, ceiling)
    parts = [
        '<section id="seat-checks"><h2>Platform–seat conflicts and pressure headroom</h2>'
        "<p class=\"note\">Conflict: the seat's delivered pressure and the platform's own cue "
        f"(or their perceived forms) push opposite ways, or one rises while the other washes "
        f"out, both above {config.conflict_threshold_pa:g} Pa, rates of "
        f"{config.conflict_rate_pa_s:g} Pa/s over {config.conflict_rate_window_s:g} s, at least "
        f"{config.conflict_min_duration_s:g} s. Headroom: the smallest margin of either trunk "
        f"bladder to the {ceiling / 1e5:g} bar ceiling; cut: the demand the valve limits took "
        "off. Highlighted: a conflict, or no headroom left.</p>",
        _turn_rows(metrics, schemes),
    ]
    if m is not None:
        options = "".join(f'<option value="{H.escape(s)}">{H.escape(s)}</option>' for s in schemes)
        parts.append(
            '<div class="controls"><label>scheme <select id="headroom-scheme">'
            f"{options}</select></label></div>"
            '<canvas class="map" id="headroom-map"></canvas><p class="note">Track coloured by the '
            "trunk headroom (green: the full range left, red: at the ceiling); black rings: "
            "platform–seat conflicts (ring size by their peak pressure).</p>"
        )
    parts.append("</section>")
    resp = _responses(run, config)
    sources = [_REFERENCE, BASELINE, *schemes]
    plots = _bode_plots(resp, sources)
    settings = resp.get("settings", {})
    parts.append(
        '<section id="response"><h2>Chain response identified from the log</h2>'
        '<p class="note">Welch cross-spectra ('
        f"{H.fmt(settings.get('segment_s'), 1.0, 1)} s segments) of chassis a_y → perceived "
        "pressure and of the reference perceived pressure → the delivered one; a frequency is "
        f"shown only where the input is excited (PSD within {settings.get('excitation_db', '–')} dB "
        f"of its peak) and the coherence reaches {settings.get('coherence_min', '–')}. Gaps "
        "say the session holds too little excitation there to tell. Latencies: the phase slope "
        "over the widest identified band, and the peak of the cross-correlation.</p>"
        + _latency_table(resp, sources)
        + "".join(f'<div class="plot" id="{p["id"]}"></div>' for p in plots)
        + "</section>"
    )
    return "".join(parts), {"plots": plots, "map": m}
