"""The view models of the session and comparison reports: every number and string they show.

No markup here: :func:`session_view` and :func:`compare_view` gather, from a run's results,
the tables (:class:`TableView` of :class:`Cell`), the sentences and the plot data the pages
show; :mod:`reports.html` renders them into HTML from ``reports/templates``. A test can read a
report's figures from its view model without parsing HTML.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from replay.decimate import bucket_extremes
from replay.errors import InputError
from replay.palette import REFERENCE_COLOR, WORLD_COLORS, hex_color
from replay.params import non_defaults
from replay.results import RunResults
from reports.analysis import best_per_turn, nanmean, rank_schemes, session_errors, turn_list
from reports.analysis import value_map as _value_map
from reports.html_blocks import MAX_POINTS, color_of, format_value, js_list
from reports.metrics import BASELINE, COLUMNS, MetricsConfig, turn_metrics
from reports.seat_checks_html import seat_checks_sections
from reports.turns import TURN_COLUMNS, TurnConfig, session_turns

__all__ = [
    "ALIGNED_POINTS",
    "RUN_COLORS",
    "Cell",
    "CompareView",
    "Header",
    "RunDescription",
    "SessionView",
    "TableView",
    "align_turns",
    "compare_view",
    "distance_driven",
    "minmax_downsample",
    "run_metrics",
    "select_lap",
    "session_caveats",
    "session_view",
]

ALIGNED_POINTS = 300
"""Points of one turn's trace in the comparison's aligned-turn plot."""

RUN_COLORS = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9")
"""Colours of the runs of a comparison, in order (run A, B, ...)."""

_TIE_PA = 1.0  # differences below 1 Pa are shown uncoloured (equal up to rounding)


# ---------------------------------------------------------------------------------------------
# the view model's parts


@dataclass(frozen=True)
class Cell:
    """One table cell: plain text and how it is shown.

    Attributes
    ----------
    text : str
        What the cell reads (plain text; the renderer escapes it).
    swatch : str or None
        A colour (``#rrggbb``) drawn as a square before the text (a scheme's colour).
    code : bool
        The text is a name (a parameter, a column), shown as code.
    cls : str or None
        The cell's class (``best``, ``better``, ``worse``, ``wrap``; ``""`` a neutral one);
        None: the column's alignment.
    small : str or None
        A smaller remark after the text.
    data : tuple of (str, str)
        ``data-*`` attributes of the cell (name without ``data-``, value).
    """

    text: str = ""
    swatch: str | None = None
    code: bool = False
    cls: str | None = None
    small: str | None = None
    data: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Header:
    """One header cell: plain text, an optional colour square before it, a second line."""

    text: str
    swatch: str | None = None
    sub: str | None = None


@dataclass
class TableView:
    """A table: its headers, its rows of cells, and how many leading columns are labels.

    Attributes
    ----------
    headers : list of Header
    rows : list of list of Cell or str
        The cells; a plain ``str`` is a cell of plain text (the long tables use them).
    left : int
        How many leading columns are labels (left-aligned).
    cls : str
        The table's extra class (``kv``: a key/value list without header).
    spans : list of (float, float) or None
        Per row, the time span [s] a click on it zooms the plots to (None: rows not clickable).
    """

    headers: list[Header]
    rows: list[list[Cell | str]]
    left: int = 1
    cls: str = ""
    spans: list[tuple[float, float]] | None = None

    def column(self, name: str) -> list[str]:
        """The texts of the column headed ``name``.

        Parameters
        ----------
        name : str
            A header's text.
        """
        k = [h.text for h in self.headers].index(name)
        return [c if isinstance(c, str) else c.text for c in (row[k] for row in self.rows)]


def _cells(*values: Any) -> list[Cell | str]:
    return [v if isinstance(v, Cell) else str(v) for v in values]


@dataclass
class RunDescription:
    """What was run: the source, the session, the versions, and every non-default parameter.

    Attributes
    ----------
    items : list of (str, str)
        Label and value, in the order shown.
    note : str or None
        Why the configuration could not be read (its defaults are shown), or None.
    parameters : TableView or None
        The non-default parameters (no rows: every parameter at its default); None when the
        configuration is unknown.
    """

    items: list[tuple[str, str]]
    note: str | None
    parameters: TableView | None


@dataclass
class SessionView:
    """Everything the session report shows (:func:`session_view`).

    Attributes
    ----------
    title, source : str
        The page title and the session's source.
    caveats : list of str
        What to read before the numbers.
    best : (str, str) or None
        The best scheme and why, or None when no scheme was run.
    turn_count, corner_count : int
        Turn occurrences and distinct corners.
    rank_metric : str
        The metric the ranking and the per-turn table use.
    ranking, turns, laps, details, columns, thresholds : TableView
        The tables (``laps`` None without a lap column: ``laps_note`` says so).
    run : RunDescription
    has_map, has_distance : bool
        A track map is drawn; the traces can be shown against distance driven.
    plot_ids : list of str
        The trace plots, in order.
    seat_checks_html : str
        The conflict/headroom and chain-response sections (:mod:`reports.seat_checks_html`).
    data : dict
        The page script's data: plots, turns, map, ranges, seat checks (numbers only).
    """

    title: str
    source: str
    caveats: list[str]
    best: tuple[str, str] | None
    turn_count: int
    corner_count: int
    rank_metric: str
    ranking: TableView
    run: RunDescription
    has_map: bool
    laps: TableView | None
    laps_note: str | None
    turns: TableView
    has_distance: bool
    plot_ids: list[str]
    seat_checks_html: str
    details: TableView
    detail_rows: int
    columns: TableView
    thresholds: TableView
    data: dict[str, Any] = field(default_factory=dict)


@dataclass
class CompareView:
    """Everything the comparison report shows (:func:`compare_view`).

    Attributes
    ----------
    title : str
    labels, letters : list of str
        The runs' names and their letters (A, B, ...).
    run_colors : list of str
        One colour per run.
    same_session : bool
        One session under several configurations (else several sessions).
    full_turns, partial_turns : int
        Aligned turns found in every run, and in only some.
    metric : str
        The metric compared (``metrics.rank_metric`` of the first run).
    caveats : list of str
        Each run's caveats, prefixed by its label.
    overall, turns : TableView
        Per scheme over the turns every run has; per aligned turn.
    turn_options : list of (str, str)
        The aligned turns' keys and labels (the turn selector).
    schemes : list of str
        The schemes every run has (the scheme selector); ``default_scheme`` selected.
    config_known : bool
        Every run's configuration could be read.
    differences : TableView or None
        The parameters that differ between the runs (None: none differ).
    runs : list of RunDescription
    plot_ids : list of list of str
        Per run, its side-by-side plots.
    columns : TableView
        What each metric means.
    data : dict
        The page script's data (numbers only).
    """

    title: str
    labels: list[str]
    letters: list[str]
    run_colors: list[str]
    same_session: bool
    full_turns: int
    partial_turns: int
    metric: str
    caveats: list[str]
    overall: TableView
    turns: TableView
    turn_options: list[tuple[str, str]]
    schemes: list[str]
    default_scheme: str
    config_known: bool
    differences: TableView | None
    runs: list[RunDescription]
    plot_ids: list[list[str]]
    columns: TableView
    data: dict[str, Any] = field(default_factory=dict)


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
    t : array
        Time [s], increasing.
    ys : sequence of array
        Traces, each the length of ``t`` (NaN allowed: an all-NaN bucket stays NaN) [any].
    max_points : int
        Largest output length (>= 4).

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
    """The run's per-turn metrics table and the configuration they were computed with.

    ``run.turns`` (the run folder's ``turns.parquet``, written by ``asreplay run`` with the
    run's own configuration) when it holds the metrics; computed from the traces otherwise.

    Parameters
    ----------
    run : RunResults
        The run.
    """
    _, turn_cfg, metrics_cfg, _ = _configs(run)
    if run.turns is not None and "scheme" in run.turns.column_names:
        return run.turns, metrics_cfg
    return turn_metrics(run, session_turns(run.session, turn_cfg), metrics_cfg), metrics_cfg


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

    Parameters
    ----------
    run : RunResults
        The run (its session's metadata).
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


def _import_items(meta: dict[str, Any]) -> list[tuple[str, str]]:
    """How the session was imported, in words: format, platform, clock, resampling, gaps."""
    items: list[tuple[str, str]] = []
    if "format" in meta:
        items.append(("session format", str(meta["format"])))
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
        items.append(("MCAP time source", str(meta["time_source"])))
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


def _duration(t: np.ndarray) -> float:
    """As :attr:`importers.schema.Session.duration_s`, of a clock already read [s]."""
    return float(t[-1] - t[0]) if len(t) else 0.0


def _run_description(
    run: RunResults, session_t: np.ndarray, label: str | None = None
) -> RunDescription:
    info = run.run_info
    cfg, _, _, note = _configs(run)
    meta = run.session.metadata or {}
    inp = run.provenance.input
    sess = info.get("session", {}) if isinstance(info.get("session"), dict) else {}
    items: list[tuple[str, str]] = []
    if label:
        items.append(("label", label))
    items.append(
        (
            "source",
            str(
                (inp.path if inp else None)
                or meta.get("source")
                or sess.get("source")
                or "(in memory)"
            ),
        )
    )
    sha = (inp.sha256 if inp else None) or meta.get("sha256") or sess.get("sha256")
    if sha:
        items.append(("source SHA-256", str(sha)))
    mapping = (inp.mapping if inp else None) or meta.get("mapping") or meta.get("preset")
    if mapping:
        items.append(
            (
                "mapping / preset",
                mapping if isinstance(mapping, str) else json.dumps(mapping, default=str)[:300],
            )
        )
    if cfg is not None:
        items.append(("actual control preset", cfg.actual.preset))
    t = session_t
    # as Session.rate_hz and Session.duration_s, on the clock read once
    rate_hz = float((len(t) - 1) / (t[-1] - t[0])) if len(t) > 1 else math.nan
    duration_s = _duration(t)
    items.append(("samples / rate / duration", f"{t.size} / {rate_hz:.1f} Hz / {duration_s:.2f} s"))
    items.append(("schemes", ", ".join(run.schemes) or "(none)"))
    if info.get("config_hash"):
        items.append(("configuration hash", str(info["config_hash"])))
    if info.get("created_utc"):
        items.append(("run created (UTC)", str(info["created_utc"])))
    versions = info.get("versions")
    if isinstance(versions, dict):
        items.append(("versions", ", ".join(f"{k} {v}" for k, v in versions.items())))
    items.extend(_import_items(meta))
    parameters = None
    if cfg is not None:
        rows = []
        for key, value in sorted(non_defaults(cfg).items()):
            unit, doc, default = _field_meta(cfg, key)
            rows.append(_cells(Cell(key, code=True), value, default, unit, Cell(doc, cls="wrap")))
        headers = [Header(h) for h in ("parameter", "value", "default", "unit", "meaning")]
        parameters = TableView(headers, rows, left=1)
    return RunDescription(items, note, parameters)


def _thresholds(turn_cfg: TurnConfig, metrics_cfg: MetricsConfig) -> TableView:
    rows = []
    for prefix, obj in (("turns", turn_cfg), ("metrics", metrics_cfg)):
        for f in dataclasses.fields(obj):
            rows.append(
                _cells(
                    Cell(f"{prefix}.{f.name}", code=True),
                    getattr(obj, f.name),
                    f.metadata.get("unit", ""),
                    Cell(str(f.metadata.get("doc", "")), cls="wrap"),
                )
            )
    return TableView([Header(h) for h in ("parameter", "value", "unit", "meaning")], rows)


def _columns_legend() -> TableView:
    rows = [
        _cells(Cell(k, code=True), u, Cell(d, cls="wrap"))
        for k, (u, d) in {**TURN_COLUMNS, **COLUMNS}.items()
    ]
    return TableView([Header(h) for h in ("column", "unit", "meaning")], rows)


# ---------------------------------------------------------------------------------------------
# session report


class _Arrays:
    """The full-rate arrays of one run the report reads, each converted once.

    Every report part reads the same hour-long columns (the traces, the errors, each aligned
    turn of a comparison); converting an Arrow column to float64 copies it, so each is
    converted once here and shared. All on the models' clock.
    """

    def __init__(self, run: RunResults) -> None:
        self.run = run
        self.t = np.asarray(run.models.column("t").to_numpy(), dtype=np.float64)
        self._cache: dict[tuple[str, str], np.ndarray] = {}
        self._driven: tuple[np.ndarray | None] | None = None
        session_t = run.session.t
        self._same_clock = session_t.size == self.t.size and bool(np.array_equal(session_t, self.t))
        self.session_t = self.t if self._same_clock else session_t

    def _memo(self, key: tuple[str, str], make: Any) -> np.ndarray:
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def session(self, name: str) -> np.ndarray:
        """A session channel on the session's clock (float64)."""
        return self._memo(
            ("session", name),
            lambda: np.asarray(self.run.session.column(name), dtype=np.float64),
        )

    def session_raw(self, name: str) -> np.ndarray:
        """A session channel as stored (``lap`` stays integer)."""
        return self._memo(("session-raw", name), lambda: self.run.session.column(name))

    def session_on_t(self, name: str) -> np.ndarray:
        """A session channel on the models' clock (interpolated when the clocks differ)."""
        if self._same_clock:
            return self.session(name)
        return self._memo(
            ("session@t", name), lambda: np.interp(self.t, self.session_t, self.session(name))
        )

    def models(self, name: str) -> np.ndarray:
        """A models column (float64)."""
        return self._memo(
            ("models", name),
            lambda: np.asarray(
                self.run.models.column(name).to_numpy(zero_copy_only=False), dtype=np.float64
            ),
        )

    def scheme(self, sid: str, name: str) -> np.ndarray:
        """A scheme's column on the models' clock (float64)."""

        def make() -> np.ndarray:
            table = self.run.schemes[sid]
            values = np.asarray(table.column(name).to_numpy(zero_copy_only=False), np.float64)
            t = table.column("t").to_numpy()
            return values if t.size == self.t.size else np.interp(self.t, t, values)

        return self._memo((f"schemes/{sid}", name), make)

    def driven(self) -> np.ndarray | None:
        """:func:`distance_driven` on the models' clock, computed once."""
        if self._driven is None:
            self._driven = (_distance_driven(self, self.t),)
        return self._driven[0]


def distance_driven(run: RunResults, t: np.ndarray) -> np.ndarray | None:
    """Distance driven since the session start [m] at the times ``t``, or None without one.

    From ``chassis_distance`` (the lap distance) with each lap reset bridged, so that it only
    grows: the traces' x axis when the report is switched to distance. Without a lap distance,
    from ``chassis_speed`` (trapezoidal integral).

    Parameters
    ----------
    run : RunResults
        The run (its session's lap distance or speed).
    t : array
        Times [s] to give the distance at.
    """
    return _distance_driven(_Arrays(run), t)


def _distance_driven(arrays: _Arrays, t: np.ndarray) -> np.ndarray | None:
    s = arrays.run.session
    session_t = arrays.session_t
    if s.has("chassis_distance"):
        d = arrays.session("chassis_distance")
        if not np.all(np.isfinite(d)):
            return None
        step = np.diff(d)
        resets = np.flatnonzero(step < 0)  # a new lap: the distance restarts, the car goes on
        # the step across the line is the lap length unknown: take the step before it
        step[resets] = np.where(resets > 0, step[np.maximum(resets - 1, 0)], 0.0)
        driven = np.concatenate(([0.0], np.cumsum(step)))
    elif s.has("chassis_speed"):
        v = arrays.session("chassis_speed")
        if not np.all(np.isfinite(v)):
            return None
        driven = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(session_t))))
    else:
        return None
    return np.interp(t, session_t, driven)


def _time_plots(arrays: _Arrays, prefix: str = "", title_suffix: str = "") -> list[dict[str, Any]]:
    run = arrays.run
    t = arrays.t
    driven = arrays.driven()
    ref = hex_color(REFERENCE_COLOR)
    cue = hex_color(WORLD_COLORS["cueing"])
    specs: list[tuple[str, str, str, float, list[tuple[str, str, np.ndarray, float, Any]]]] = []
    acc = [
        ("chassis a_y", ref, arrays.session_on_t("chassis_ay"), 1.6, None),
        ("cueing a_y (platform)", cue, arrays.session_on_t("cueing_ay"), 1.4, None),
    ]
    specs.append(("acc", "Lateral acceleration", "m/s²", 1.0, acc))
    total = [
        ("chassis p_lat (reference)", ref, arrays.models("chassis_p_lat"), 2.2, None),
        (f"{BASELINE} (passive seat)", cue, arrays.models("cueing_p_lat"), 1.4, [4, 3]),
    ]
    perceived = [
        ("chassis perceived (reference)", ref, arrays.models("chassis_p_lat_perceived"), 2.2, None),
        (f"{BASELINE} (passive seat)", cue, arrays.models("cueing_p_lat_perceived"), 1.4, [4, 3]),
    ]
    pc_series: list[tuple[str, str, np.ndarray, float, Any]] = []
    for sid in run.schemes:
        color = color_of(sid)
        total.append((sid, color, arrays.scheme(sid, "y_total"), 1.4, None))
        perceived.append((sid, color, arrays.scheme(sid, "y_perceived"), 1.4, None))
        pc_series.append((f"{sid} left (2)", color, arrays.scheme(sid, "pc_trunk_left"), 1.4, None))
        pc_series.append(
            (f"{sid} right (5)", color, arrays.scheme(sid, "pc_trunk_right"), 1.4, [5, 3])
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
        # the envelope of the unscaled trace, then scaled: the same points as scaling all of
        # it first (a positive factor keeps every minimum and maximum) without hour-long copies
        t_ds, ys = minmax_downsample(t, [s[2] for s in series])
        ys = [y * scale for y in ys] if scale != 1.0 else ys
        out.append(
            {
                "id": f"{prefix}plot-{key}",
                "title": title + title_suffix,
                "ylabel": unit,
                "group": "time",
                "shade": True,
                "x": js_list(t_ds, 4),
                # the same samples against distance driven [m] (the time/distance switch)
                "xd": None if driven is None else js_list(np.interp(t_ds, t, driven), 2),
                "series": [
                    {
                        "label": s[0],
                        "color": s[1],
                        "width": s[3],
                        "dash": s[4],
                        "y": js_list(y, 4 if unit != "bar" else 5),
                    }
                    for s, y in zip(series, ys, strict=True)
                ],
            }
        )
    return out


def _map_data(arrays: _Arrays, turns: list[dict[str, Any]]) -> dict[str, Any] | None:
    s = arrays.run.session
    if not (s.has("chassis_x") and s.has("chassis_y")):
        return None
    t, x, y = arrays.session_t, arrays.session_raw("chassis_x"), arrays.session_raw("chassis_y")
    step = max(1, x.size // MAX_POINTS)
    m: dict[str, Any] = {"x": js_list(x[::step], 2), "y": js_list(y[::step], 2), "turns": []}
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
                "x": js_list(x[i0 : i1 + 1 : st], 2),
                "y": js_list(y[i0 : i1 + 1 : st], 2),
                "ax": round(float(x[ia]), 2),
                "ay": round(float(y[ia]), 2),
            }
        )
    return m


def _laps_table(arrays: _Arrays, turns: list[dict[str, Any]]) -> TableView | None:
    s = arrays.run.session
    if not s.has("lap"):
        return None
    t, lap = arrays.session_t, arrays.session_raw("lap")
    # the samples grouped by lap in one stable sort (a lap may come back after another)
    order = np.argsort(lap, kind="stable")
    values, starts = np.unique(lap[order], return_index=True)
    ends = np.append(starts[1:], order.size) - 1
    first, last = order[starts], order[ends]
    dist = None
    if s.has("chassis_distance"):
        d = arrays.session_raw("chassis_distance")[order]
        dist = np.maximum.reduceat(d, starts) - np.minimum.reduceat(d, starts)
    turns_per_lap: dict[int, int] = {}
    for tr in turns:
        turns_per_lap[tr["lap"]] = turns_per_lap.get(tr["lap"], 0) + 1
    rows = []
    for k, value in enumerate(values):
        t0, t1 = t[first[k]], t[last[k]]
        rows.append(
            _cells(
                int(value),
                format_value(float(t0)),
                format_value(float(t1 - t0)),
                "" if dist is None else f"{dist[k]:.0f}",
                turns_per_lap.get(int(value), 0),
            )
        )
    headers = ["lap", "start [s]", "duration [s]", "distance [m]", "turns"]
    return TableView([Header(h) for h in headers], rows)


def _turn_table(metrics: pa.Table, metric: str, schemes: list[str]) -> TableView:
    turns = turn_list(metrics)
    values = _value_map(metrics, metric)
    best = best_per_turn(metrics, metric)
    headers = [Header(h) for h in ("turn", "lap", "dir", "entry [s]", "duration [s]", "apex [m]")]
    headers += [Header(s, swatch=color_of(s)) for s in schemes] + [Header("best")]
    rows, spans = [], []
    for tr in turns:
        occ = tr["occurrence"]
        cells = _cells(
            tr["turn_id"],
            format_value(tr["lap"]),
            tr["direction"],
            format_value(tr["t_entry"]),
            format_value(tr["t_exit"] - tr["t_entry"]),
            format_value(tr["s_apex"], digits=0),
        )
        for s in schemes:
            text = format_value(values.get((occ, s), math.nan), 1e-3)
            cells.append(Cell(text, cls="best") if best.get(occ) == s else text)
        cells.append(str(best.get(occ, "–")))
        rows.append(cells)
        spans.append((float(tr["t_entry"]), float(tr["t_exit"])))
    return TableView(headers, rows, left=3, spans=spans)


def _detail_table(metrics: pa.Table) -> TableView:
    skip = ("t_apex", "t_exit", "s_entry", "s_apex", "s_exit", "occurrence", "complex", "partial")
    cols = [c for c in metrics.column_names if c not in skip]
    units = {
        **{k: u for k, (u, _) in TURN_COLUMNS.items()},
        **{k: u for k, (u, _) in COLUMNS.items()},
    }
    headers = [
        Header(c + (f" [{units[c]}]" if units.get(c) and units[c] != "1" else "")) for c in cols
    ]
    digits = [4 if c.endswith("_s") and c != "duration_s" else 2 for c in cols]
    rows: list[list[Cell | str]] = [
        [
            v if isinstance(v, str) else format_value(v, digits=d)
            for v, d in zip(row, digits, strict=True)
        ]
        for row in zip(*(metrics.column(c).to_pylist() for c in cols), strict=True)
    ]
    return TableView(headers, rows, left=4)


def _ranking_table(ranking: list[dict[str, Any]]) -> TableView:
    rows = []
    for r in ranking:
        rows.append(
            _cells(
                "–" if r["rank"] is None else str(r["rank"]),
                Cell(r["scheme"], swatch=color_of(r["scheme"])),
                format_value(r["score"], 1e-3),
                format_value(r["session_rms_perceived"], 1e-3),
                f"{r['wins']}/{r['turns']}" if r["rank"] is not None else "–",
                Cell(str(r["reasons"]), cls="wrap"),
            )
        )
    headers = ["rank", "scheme", "score [kPa]", "session RMS perceived [kPa]", "turns won", "why"]
    return TableView([Header(h) for h in headers], rows, left=2)


def session_view(run: RunResults, title: str | None = None) -> SessionView:
    """The session report's view model: every table, sentence and plot of the page.

    Parameters
    ----------
    run : RunResults
        A run (in memory or :func:`replay.results.load_run`); when ``run.turns`` holds no
        metrics they are computed with the run's configuration.
    title : str, optional
        Page title (default from the session's source).
    """
    metrics, metrics_cfg = run_metrics(run)
    _, turn_cfg, _, _ = _configs(run)
    turns = turn_list(metrics) if metrics.num_rows else []
    schemes = [BASELINE, *run.schemes]
    ranking = rank_schemes(run, metrics, metrics_cfg)
    arrays = _Arrays(run)
    plots = _time_plots(arrays)
    t = arrays.t
    meta = run.session.metadata or {}
    inp = run.provenance.input
    source = str((inp.path if inp else None) or meta.get("source") or "session")
    title = title or f"asreplay session report — {Path(source).name}"
    best = ranking[0] if ranking and ranking[0]["rank"] == 1 else None
    map_data = _map_data(arrays, turns)
    seat_html, seat_data = seat_checks_sections(run, metrics, metrics_cfg)
    driven = arrays.driven()
    # the distance driven at every turn's entry, apex and exit in one interpolation (a
    # scalar np.interp per turn scans the hour-long arrays each time)
    times = np.array([[tr["t_entry"], tr["t_apex"], tr["t_exit"]] for tr in turns], dtype=float)
    s_at: list[list[float | None]] = (
        [[round(float(v), 2) for v in row] for row in np.interp(times, t, driven)]
        if driven is not None and turns
        else [[None, None, None] for _ in turns]
    )
    data = {
        "plots": plots,
        "turns": [
            {
                "id": tr["turn_id"],
                "t0": tr["t_entry"],
                "t1": tr["t_exit"],
                "ta": tr["t_apex"],
                "s0": s_entry,
                "s1": s_exit,
                "sa": s_apex,
                "dir": tr["direction"],
            }
            for tr, (s_entry, s_apex, s_exit) in zip(turns, s_at, strict=True)
        ],
        "map": map_data,
        "t_range": [float(t[0]), float(t[-1])],
        "s_range": None if driven is None else [float(driven[0]), float(driven[-1])],
        "seat_checks": seat_data,
    }
    laps = _laps_table(arrays, turns)
    return SessionView(
        title=title,
        source=source,
        caveats=session_caveats(run),
        best=(str(best["scheme"]), str(best["reasons"])) if best else None,
        turn_count=len(turns),
        corner_count=len({tr["turn_id"] for tr in turns}),
        rank_metric=metrics_cfg.rank_metric,
        ranking=_ranking_table(ranking),
        run=_run_description(run, arrays.session_t),
        has_map=map_data is not None,
        laps=laps,
        laps_note=None
        if laps is not None
        else f"No lap column; {len(turns)} turn(s) over {_duration(arrays.session_t):.1f} s.",
        turns=_turn_table(metrics, metrics_cfg.rank_metric, schemes),
        has_distance=bool(plots) and plots[0].get("xd") is not None,
        plot_ids=[p["id"] for p in plots],
        seat_checks_html=seat_html,
        details=_detail_table(metrics),
        detail_rows=metrics.num_rows,
        columns=_columns_legend(),
        thresholds=_thresholds(turn_cfg, metrics_cfg),
        data=data,
    )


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

    Parameters
    ----------
    run : RunResults
        The whole run.
    lap : int
        The lap number (the session's ``lap`` column).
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

    Parameters
    ----------
    aggs : sequence of dict
        Per run, turn id -> its aggregate (direction, ``s_ref`` median apex distance [m]).
    tolerance_m : float
        Largest apex distance between matched turns [m].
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
    arrays: _Arrays, tr: dict[str, Any], margin_s: float = 5.0
) -> tuple[np.ndarray, np.ndarray] | None:
    """(sample indices, lap distance [m]) of one turn occurrence and ``margin_s`` around it.

    The stretch is cut where the lap distance restarts (a new lap), keeping the apex's side,
    so that the distance only grows over it. None without a usable lap distance.
    """
    if not arrays.run.session.has("chassis_distance"):
        return None
    t = arrays.t
    d = arrays.session_on_t("chassis_distance")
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
    arrays: _Arrays, tr: dict[str, Any], grid: np.ndarray, by: str = "time"
) -> dict[str, Any]:
    """One run's reference and scheme traces of a turn on ``grid`` [kPa].

    ``by="time"``: ``grid`` is the time from the turn's entry [s]; ``by="distance"``: the lap
    distance [m], so that the same corner lines up in runs driven at different speeds.
    """
    t = arrays.t
    if by == "distance":
        window = _lap_distance_window(arrays, tr)

        def on_grid(y: np.ndarray) -> np.ndarray:
            if window is None:
                return np.full(grid.size, np.nan)
            idx, d = window
            return np.interp(grid, d, y[idx], left=np.nan, right=np.nan)
    else:

        def on_grid(y: np.ndarray) -> np.ndarray:
            return np.interp(tr["t_entry"] + grid, t, y, left=np.nan, right=np.nan)

    ref_p = on_grid(arrays.models("chassis_p_lat_perceived"))
    ref_t = on_grid(arrays.models("chassis_p_lat"))
    out: dict[str, Any] = {
        "ref": {"perceived": js_list(ref_p * 1e-3, 3), "total": js_list(ref_t * 1e-3, 3)},
        "schemes": {},
    }
    sources = {BASELINE: (arrays.models("cueing_p_lat_perceived"), arrays.models("cueing_p_lat"))}
    for sid in arrays.run.schemes:
        sources[sid] = (arrays.scheme(sid, "y_perceived"), arrays.scheme(sid, "y_total"))
    for sid, (yp, yt) in sources.items():
        out["schemes"][sid] = {
            "perceived": js_list(on_grid(yp) * 1e-3, 3),
            "total": js_list(on_grid(yt) * 1e-3, 3),
        }
    return out


def _letters(n: int) -> list[str]:
    return [chr(65 + i) if i < 26 else f"R{i + 1}" for i in range(n)]


def _tie_class(d: float) -> str:
    return "better" if d < -_TIE_PA else "worse" if d > _TIE_PA else ""


def compare_view(
    runs: Sequence[RunResults], labels: Sequence[str] | None = None, title: str | None = None
) -> CompareView:
    """The comparison report's view model: the runs' turns aligned, every table and plot.

    Parameters
    ----------
    runs : sequence of RunResults
        Two runs or more (two sessions, or one session under two configurations).
    labels : sequence of str, optional
        One short name per run (default ``run A``, ``run B``, ...).
    title : str, optional
        Page title.
    """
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
    letters = _letters(len(runs))
    arrays = [_Arrays(r) for r in runs]

    def mean_of(agg: dict[str, Any] | None, sid: str, col: str = metric) -> float:
        if agg is None or sid not in agg["values"]:
            return math.nan
        return nanmean([row[col] for row in agg["values"][sid]])

    # overall: per scheme, the mean over aligned turns present in every run
    full_rows = [row for row in aligned if all(k is not None for k in row)]
    overall_rows: list[list[Cell | str]] = []
    overall_first: list[tuple[str, float]] = []
    wholes = [session_errors(r) for r in runs]
    for sid in common:
        vals = [
            nanmean([mean_of(aggs[j][row[j]], sid) for row in full_rows])  # type: ignore[index]
            for j in range(len(runs))
        ]
        overall_first.append((sid, vals[0]))
        cells: list[Cell | str] = [Cell(sid, swatch=color_of(sid))]
        cells += [format_value(v, 1e-3) for v in vals]
        for j in range(1, len(runs)):
            d = vals[j] - vals[0]
            pct = 100 * d / vals[0] if math.isfinite(vals[0]) and vals[0] else math.nan
            text = f"{format_value(d, 1e-3)} ({format_value(pct, digits=0)} %)"
            cells.append(Cell(text, cls=_tie_class(d)))
        cells += [format_value(w.get(sid, math.nan), 1e-3) for w in wholes]
        overall_rows.append(cells)
    overall_headers = (
        ["scheme"]
        + [f"{x} [kPa]" for x in letters]
        + [f"Δ {x} − {letters[0]} [kPa]" for x in letters[1:]]
        + [f"session RMS perceived {x} [kPa]" for x in letters]
    )
    # the default scheme of the aligned plot: the first run's best (the passive seat excluded)
    ranked = sorted(
        (r for r in overall_first if r[0] != BASELINE and math.isfinite(r[1])),
        key=lambda r: r[1],
    )
    default_scheme = ranked[0][0] if ranked else common[0]

    # per aligned turn
    turn_headers = [Header("turn")] + [Header(f"id {x}") for x in letters]
    turn_headers += [Header("dir"), Header("apex [m]"), Header("laps")]
    turn_headers += [Header(sid, swatch=color_of(sid)) for sid in common]
    turn_rows: list[list[Cell | str]] = []
    turn_options: list[tuple[str, str]] = []
    grid_data: dict[str, Any] = {}
    for n, row in enumerate(aligned):
        present = [aggs[j][k] if k is not None else None for j, k in enumerate(row)]
        first = next(p for p in present if p is not None)
        key = f"A{n + 1:02d}"
        cells = _cells(key, *[k if k else "–" for k in row])
        cells += _cells(
            first["direction"],
            format_value(first["s_ref"], digits=0),
            " / ".join(str(p["count"]) if p else "0" for p in present),
        )
        for sid in common:
            vals = [mean_of(p, sid) for p in present]
            text = " → ".join(format_value(v, 1e-3) for v in vals)
            d = vals[-1] - vals[0]
            if math.isfinite(d):
                cells.append(Cell(text, cls=_tie_class(d), small=f"({d * 1e-3:+.2f})"))
            else:
                cells.append(Cell(text))
        turn_rows.append(cells)
        # aligned traces of each run's first occurrence, on a grid from entry
        durations = [p["first"]["t_exit"] - p["first"]["t_entry"] for p in present if p is not None]
        pad = 0.5
        grid = np.linspace(-pad, max(durations) + pad, ALIGNED_POINTS)
        per_run = [
            _segment(arrays[j], p["first"], grid) if p is not None else None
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
                _segment(arrays[j], p["first"], grid_s, by="distance") if p is not None else None
                for j, p in enumerate(present)
            ]
        label = f"{key}: " + " / ".join(k or "–" for k in row) + f" ({first['direction']})"
        turn_options.append((key, label))
        empty = [None] * ALIGNED_POINTS
        entry: dict[str, Any] = {
            "label": label,
            "x": js_list(grid, 3),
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
            entry["xd"] = js_list(grid_s, 2)
        grid_data[key] = entry

    # configuration differences between the runs
    cfgs = [_configs(r)[0] for r in runs]
    config_known = all(c is not None for c in cfgs)
    diff_rows: list[list[Cell | str]] = []
    if config_known:
        flat = [non_defaults(c) for c in cfgs]
        for k in sorted(set().union(*flat)):
            vals = [f.get(k, _field_meta(cfgs[0], k)[2]) for f in flat]
            if len({json.dumps(v, default=str) for v in vals}) > 1:
                diff_rows.append([Cell(k, code=True), *_cells(*vals)])
    same_session = (
        len(
            {
                (r.provenance.input.sha256 if r.provenance.input else None)
                or (r.session.metadata or {}).get("sha256")
                or id(r)
                for r in runs
            }
        )
        == 1
    )

    plots: list[dict[str, Any]] = []
    plot_ids: list[list[str]] = []
    for j, lab in enumerate(labels):
        p = [
            q
            for q in _time_plots(arrays[j], prefix=f"r{j}-", title_suffix=f" — {lab}")
            if q["id"].endswith("plot-perceived")
        ]
        for q in p:
            q["group"] = f"time{j}"
            q["shade"] = False
        plots += p
        plot_ids.append([q["id"] for q in p])
    run_colors = [RUN_COLORS[i % len(RUN_COLORS)] for i in range(len(labels))]
    data = {
        "plots": plots,
        "turns": [],
        "map": None,
        "t_range": [0.0, 1.0],
        "compare": {"runs": letters, "run_colors": run_colors, "data": grid_data}
        if grid_data
        else None,
    }
    return CompareView(
        title=title or "asreplay comparison — " + " vs ".join(labels),
        labels=labels,
        letters=letters,
        run_colors=run_colors,
        same_session=same_session,
        full_turns=len(full_rows),
        partial_turns=len(aligned) - len(full_rows),
        metric=metric,
        caveats=[
            f"{lab}: {c[0].lower()}{c[1:]}"
            for r, lab in zip(runs, labels, strict=True)
            for c in session_caveats(r)
        ],
        overall=TableView([Header(h) for h in overall_headers], overall_rows),
        turns=TableView(turn_headers, turn_rows, left=len(labels) + 2),
        turn_options=turn_options,
        schemes=common,
        default_scheme=default_scheme,
        config_known=config_known,
        differences=TableView([Header(h) for h in ("parameter", *labels)], diff_rows)
        if diff_rows
        else None,
        runs=[
            _run_description(a.run, a.session_t, lab) for a, lab in zip(arrays, labels, strict=True)
        ],
        plot_ids=plot_ids,
        columns=_columns_legend(),
        data=data,
    )
