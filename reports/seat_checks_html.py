"""Session-report sections of the conflict, headroom and chain-response analyses.

:func:`render_seat_checks` renders a :class:`reports.seat_checks_view.SeatChecksView` from
``templates/seat_checks_body.html``; :func:`seat_checks_sections` does both steps for a run.
The page script draws the Bode-style plots and the headroom map from the view's data
(``D.seat_checks``).
"""

from __future__ import annotations

import string
from functools import cache
from pathlib import Path
from typing import Any

import pyarrow as pa

from replay.results import RunResults
from reports import html_blocks as H
from reports.metrics_config import MetricsConfig
from reports.seat_checks_view import SeatChecksView, SeatTurnRow, seat_checks_view

__all__ = ["render_seat_checks", "seat_checks_sections"]

_TEMPLATE = Path(__file__).parent / "templates" / "seat_checks_body.html"


@cache
def _template() -> string.Template:
    # the template's lines only split the markup between tags, for reading
    return string.Template("".join(_TEMPLATE.read_text().splitlines()))


def _turn_table(turns: list[SeatTurnRow] | None, schemes: list[str]) -> str:
    if turns is None:
        return '<p class="note">This run\'s turns.parquet predates the conflict columns.</p>'
    headers = ["turn", "entry [s]"] + [
        f"{H.swatch(H.color_of(s))}{H.escape(s)}<br>conflict [s] · headroom [kPa] · cut [kPa·s]"
        for s in schemes
    ]
    rows, attrs = [], []
    for turn in turns:
        cells = [H.escape(turn.turn_id), H.fmt(turn.t_entry)]
        for s in schemes:
            c = turn.cells.get(s)
            if c is None:
                cells.append("–")
                continue
            text = (
                f"{H.fmt(c.conflict_s)} · {H.fmt(c.headroom_pa, 1e-3, 1)} · "
                f"{H.fmt(c.cut_pa_s, 1e-3, 1)}"
            )
            cls = ' class="worse"' if c.worse else ""
            cells.append(f'<td{cls} data-conflict-s="{c.conflict_s}">{text}</td>')
        rows.append(cells)
        attrs.append(f' class="clickable" data-t0="{turn.t_entry:.4f}" data-t1="{turn.t_exit:.4f}"')
    table = H.table(headers, rows, left=2, row_attrs=attrs)
    return f'<div class="scroll" id="seat-turn-table">{table}</div>'


def _headroom_map(view: SeatChecksView) -> str:
    if not view.has_map:
        return ""
    options = "".join(f'<option value="{H.escape(s)}">{H.escape(s)}</option>' for s in view.schemes)
    return (
        '<div class="controls"><label>scheme <select id="headroom-scheme">'
        f"{options}</select></label></div>"
        '<canvas class="map" id="headroom-map"></canvas><p class="note">Track coloured by the '
        "trunk headroom (green: the full range left, red: at the ceiling); black rings: "
        "platform–seat conflicts (ring size by their peak pressure).</p>"
    )


def _latency_table(view: SeatChecksView) -> str:
    rows = [
        (
            f"{H.swatch(r.color)}{H.escape(r.source)}",
            H.escape(r.chain),
            H.escape(r.band),
            H.fmt(r.latency_phase_s, 1e3, 0),
            H.fmt(r.latency_xcorr_s, 1e3, 0),
            H.fmt(r.xcorr_peak, 1.0, 2),
        )
        for r in view.latency
    ]
    return H.table(
        ["source", "chain", "identified band", "latency from the phase slope [ms]",
         "latency from the cross correlation [ms]", "ρ at that lag"],
        rows,
        left=3,
    )  # fmt: skip


def render_seat_checks(view: SeatChecksView) -> str:
    """HTML of the two sections of a prepared view.

    Parameters
    ----------
    view : SeatChecksView
        What the sections show (:func:`reports.seat_checks_view.seat_checks_view`).

    Returns
    -------
    str
        ``<section id="seat-checks">`` (per-turn table, headroom map with conflict markers) and
        ``<section id="response">`` (latency table, the Bode-style plots' places).
    """
    cfg, settings = view.thresholds, view.settings
    return _template().substitute(
        conflict_threshold=f"{cfg.conflict_threshold_pa:g}",
        conflict_rate=f"{cfg.conflict_rate_pa_s:g}",
        conflict_window=f"{cfg.conflict_rate_window_s:g}",
        conflict_min_duration=f"{cfg.conflict_min_duration_s:g}",
        ceiling_bar=f"{view.ceiling_pa / 1e5:g}",
        turn_table=_turn_table(view.turns, view.schemes),
        headroom_map=_headroom_map(view),
        segment_s=H.fmt(settings.get("segment_s"), 1.0, 1),
        excitation_db=settings.get("excitation_db", "–"),
        coherence_min=settings.get("coherence_min", "–"),
        latency_table=_latency_table(view),
        plot_divs="".join(f'<div class="plot" id="{p["id"]}"></div>' for p in view.data["plots"]),
    )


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
        The two sections (:func:`render_seat_checks`).
    data : dict
        ``{"plots": [...], "map": {...} | None}`` for the page script (``D.seat_checks``).
    """
    view = seat_checks_view(run, metrics, config)
    return render_seat_checks(view), view.data
