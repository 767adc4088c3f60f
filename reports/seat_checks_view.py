"""View model of the conflict, headroom and chain-response sections of the session report.

:func:`seat_checks_view` prepares every number and label the two sections show — no markup —
and :mod:`reports.seat_checks_html` renders it from ``templates/seat_checks_body.html``; the
page script draws the plots and the headroom map from :attr:`SeatChecksView.data`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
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

__all__ = ["LatencyRow", "SeatCell", "SeatChecksView", "SeatTurnRow", "seat_checks_view"]

REFERENCE = "reference"

# the per-turn columns the table needs (turns.parquet of a run made before the analyses lacks them)
TURN_COLUMNS = (
    "occurrence", "turn_id", "t_entry", "t_exit", "scheme", "conflict_s", "conflict_peak_pa",
    "headroom_left_pa", "headroom_right_pa", "cut_left_pa_s", "cut_right_pa_s",
)  # fmt: skip


@dataclass(frozen=True)
class SeatCell:
    """One scheme in one turn.

    Attributes
    ----------
    conflict_s : float or None
        Time in platform–seat conflict [s].
    headroom_pa : float
        The smaller margin of the two trunk bladders to the ceiling [Pa] (NaN: none recorded).
    cut_pa_s : float
        Demand the valve limits took off, both trunk bladders [Pa·s] (NaN: none recorded).
    worse : bool
        Highlighted: a conflict, or no headroom left.
    """

    conflict_s: float | None
    headroom_pa: float
    cut_pa_s: float
    worse: bool


@dataclass(frozen=True)
class SeatTurnRow:
    """One turn occurrence of the per-turn table.

    Attributes
    ----------
    turn_id : str
        The corner's name.
    t_entry, t_exit : float
        The turn's entry and exit times [s] (a click zooms the plots to them).
    cells : dict
        Scheme id -> :class:`SeatCell` (a scheme without a row in this turn is missing).
    """

    turn_id: str
    t_entry: float
    t_exit: float
    cells: dict[str, SeatCell]


@dataclass(frozen=True)
class LatencyRow:
    """One source and chain of the latency table.

    Attributes
    ----------
    source : str
        ``reference``, the passive seat or a scheme id.
    color : str
        Its colour (hex).
    chain : str
        The chain's words (``ay to perceived``...).
    band : str
        The identified band, or why nothing was.
    latency_phase_s, latency_xcorr_s : float or None
        Latency from the phase slope and from the cross-correlation peak [s].
    xcorr_peak : float or None
        The correlation coefficient at that lag [1].
    """

    source: str
    color: str
    chain: str
    band: str
    latency_phase_s: float | None
    latency_xcorr_s: float | None
    xcorr_peak: float | None


@dataclass(frozen=True)
class SeatChecksView:
    """What the two sections show.

    Attributes
    ----------
    schemes : list of str
        The schemes, in the run's order.
    ceiling_pa : float
        The bladders' pressure ceiling [Pa].
    thresholds : MetricsConfig
        The ``[metrics]`` conflict thresholds quoted in the note.
    turns : list of SeatTurnRow or None
        The per-turn table (None: turns.parquet predates the conflict columns).
    has_map : bool
        The session has a track (x/y): the headroom map is shown.
    latency : list of LatencyRow
        The latency table.
    settings : dict
        The chain-response estimator's settings (segment length [s], excitation [dB],
        coherence) quoted in the note.
    data : dict
        ``{"plots": [...], "map": {...} | None}`` for the page script (``D.seat_checks``).
    """

    schemes: list[str]
    ceiling_pa: float
    thresholds: MetricsConfig
    turns: list[SeatTurnRow] | None
    has_map: bool
    latency: list[LatencyRow]
    settings: dict[str, Any]
    data: dict[str, Any]


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _responses(run: RunResults, config: MetricsConfig) -> dict[str, Any]:
    found = run.run_info.get("response") if isinstance(run.run_info, dict) else None
    if isinstance(found, dict) and found:
        return found
    # a run folder written before these analyses: compute them now
    return session_responses(run.models, run.session.column("chassis_ay"), run.schemes, config)


def _turn_rows(metrics: pa.Table) -> list[SeatTurnRow] | None:
    """Per turn and scheme: conflict time, the smaller trunk headroom and the demand cut."""
    if any(c not in metrics.column_names for c in TURN_COLUMNS):
        return None
    by_turn: dict[int, tuple[dict[str, Any], dict[str, SeatCell]]] = {}
    for r in metrics.select(list(TURN_COLUMNS)).to_pylist():
        headroom = min(
            (v for v in (r["headroom_left_pa"], r["headroom_right_pa"]) if _finite(v)),
            default=math.nan,
        )
        cuts = [v for v in (r["cut_left_pa_s"], r["cut_right_pa_s"]) if _finite(v)]
        cut = float(sum(cuts)) if cuts else math.nan  # NaN: the table records no demand
        cell = SeatCell(r["conflict_s"], headroom, cut, (r["conflict_s"] or 0) > 0 or headroom == 0)
        by_turn.setdefault(r["occurrence"], (r, {}))[1][r["scheme"]] = cell
    return [
        SeatTurnRow(str(tr["turn_id"]), tr["t_entry"], tr["t_exit"], cells)
        for tr, cells in (by_turn[occ] for occ in sorted(by_turn))
    ]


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


def _source_color(source: str) -> str:
    return hex_color(REFERENCE_COLOR) if source == REFERENCE else H.color_of(source)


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
                series.append(
                    {
                        "label": s,
                        "color": _source_color(s),
                        "width": 2.2 if s == REFERENCE else 1.4,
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


def _band(chain: dict[str, Any]) -> str:
    if "skipped" in chain:
        return f"not estimated: {chain['skipped']}"
    lo, hi = chain.get("band_hz", [None, None])
    if lo is None:
        return "nothing identified: too little excitation"
    return f"{lo:.2g}–{hi:.2g} Hz ({chain.get('identified_bins', 0)} bins)"


def _latency_rows(resp: dict[str, Any], sources: list[str]) -> list[LatencyRow]:
    return [
        LatencyRow(
            source=s,
            color=_source_color(s),
            chain=chain_name.replace("_", " "),
            band=_band(chain),
            latency_phase_s=chain.get("latency_phase_s"),
            latency_xcorr_s=chain.get("latency_xcorr_s"),
            xcorr_peak=chain.get("xcorr_peak"),
        )
        for s in sources
        for chain_name, chain in resp.get(s, {}).items()
    ]


def seat_checks_view(run: RunResults, metrics: pa.Table, config: MetricsConfig) -> SeatChecksView:
    """Prepare the conflict/headroom and chain-response sections of a run.

    Parameters
    ----------
    run : RunResults
        The run (models, scheme tables, run.json ``response``; a run folder written before
        the response analysis has it computed now).
    metrics : pa.Table
        Its turns.parquet (the per-turn conflict and headroom columns).
    config : MetricsConfig
        The ``[metrics]`` thresholds (the conflict definition and the response estimator).

    Returns
    -------
    SeatChecksView
        The sections' numbers and labels, and the page script's data.
    """
    schemes = list(run.schemes)
    ceiling = float(run.config.bladder.ceiling_pa)
    m = _map(run, config, ceiling)
    resp = _responses(run, config)
    sources = [REFERENCE, BASELINE, *schemes]
    return SeatChecksView(
        schemes=schemes,
        ceiling_pa=ceiling,
        thresholds=config,
        turns=_turn_rows(metrics),
        has_map=m is not None,
        latency=_latency_rows(resp, sources),
        settings=resp.get("settings", {}),
        data={"plots": _bode_plots(resp, sources), "map": m},
    )
