"""Self-contained HTML reports: one session, and several runs compared turn by turn.

Every report is a single file that opens offline: the plotting library (uPlot, MIT, vendored in
``reports/assets``), the styles and the script are inlined, the data embedded as JSON. Traces
are downsampled for display by a min/max envelope (:func:`minmax_downsample`, at most
``MAX_POINTS`` points per trace) so an hour-long session stays a few megabytes; every number
in a table is computed from the full-rate data (:mod:`reports.metrics`).

Two steps: :mod:`reports.report_view` prepares the view model (the numbers and strings shown,
no markup); this module renders it from the templates in ``reports/templates``
(``page.html``, ``session_body.html``, ``compare_body.html``) and small render functions for
the repeated parts (tables, lists).
"""

from __future__ import annotations

import string
from collections.abc import Sequence
from functools import cache
from pathlib import Path

from importers.schema import REQUIRED
from replay.atomic import write_text
from replay.results import RunResults
from reports.analysis import rank_schemes
from reports.html_blocks import MAX_POINTS, escape, page, swatch, table
from reports.report_view import (
    ALIGNED_POINTS,
    Cell,
    CompareView,
    Header,
    RunDescription,
    SessionView,
    TableView,
    align_turns,
    compare_view,
    distance_driven,
    minmax_downsample,
    run_metrics,
    select_lap,
    session_caveats,
    session_view,
)

__all__ = [
    "ALIGNED_POINTS",
    "MAX_POINTS",
    "METRIC_INPUT_COLUMNS",
    "REPORT_COLUMNS",
    "align_turns",
    "compare_report_html",
    "distance_driven",
    "minmax_downsample",
    "rank_schemes",
    "render_compare",
    "render_session",
    "render_table",
    "report_columns",
    "run_metrics",
    "select_lap",
    "session_caveats",
    "session_report_html",
    "write_compare_report",
    "write_session_report",
]

REPORT_COLUMNS: dict[str, tuple[str, ...]] = {
    # the channels a session must have (importers.schema.REQUIRED) and the ones the report
    # draws; the recorded pressures and the yaw rate are not read
    "session": (
        *REQUIRED,
        "chassis_speed",
        "chassis_x",
        "chassis_y",
        "chassis_distance",
        "lap",
    ),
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
    ),
}
"""The columns of the session, models and scheme tables the session and compare reports read
(with ``t``) when the run folder holds its per-turn metrics: ``replay.results.load_run(dir,
REPORT_COLUMNS)`` reads and rebuilds nothing else."""

METRIC_INPUT_COLUMNS: dict[str, tuple[str, ...]] = {
    "schemes": ("pc_clipped", "bladder_valid", "solve_time_s"),
}
"""What :func:`reports.metrics.turn_metrics` reads besides :data:`REPORT_COLUMNS`: needed only
for a run folder without per-turn metrics (they are then computed)."""


def report_columns(stored_metrics: bool) -> dict[str, tuple[str, ...]]:
    """The columns the reports read of a run folder (see :func:`replay.results.load_run`).

    Parameters
    ----------
    stored_metrics : bool
        The folder's ``turns.parquet`` holds the per-turn metrics (written by ``asreplay run``
        with the run's own configuration, which is the one the report shows): they are read,
        not recomputed, and the columns they were computed from are not needed.

    Examples
    --------
    >>> "pc_clipped" in report_columns(False)["schemes"], "pc_clipped" in report_columns(True)["schemes"]
    (True, False)
    """
    if stored_metrics:
        return dict(REPORT_COLUMNS)
    return {k: (*v, *METRIC_INPUT_COLUMNS.get(k, ())) for k, v in REPORT_COLUMNS.items()}


_TEMPLATES = Path(__file__).parent / "templates"


@cache
def _body_template(name: str) -> string.Template:
    """A section template of ``reports/templates``; its lines are joined without line breaks
    (they only split the markup between tags, for reading)."""
    return string.Template("".join((_TEMPLATES / name).read_text().splitlines()))


# ---------------------------------------------------------------------------------------------
# render functions of the repeated parts


def _cell(c: Cell | str) -> str:
    if isinstance(c, str):
        return escape(c)
    inner = (swatch(c.swatch) if c.swatch else "") + (
        f"<code>{escape(c.text)}</code>" if c.code else escape(c.text)
    )
    if c.small is not None:
        inner += f" <small>{escape(c.small)}</small>"
    if c.cls is None and not c.data:
        return inner  # the table gives it the column's alignment
    cls = "" if c.cls is None else f' class="{c.cls}"'
    data = "".join(f' data-{k}="{escape(v)}"' for k, v in c.data)
    return f"<td{cls}{data}>{inner}</td>"


def _header(h: Header) -> str:
    text = (swatch(h.swatch) if h.swatch else "") + escape(h.text)
    return text + (f"<br>{escape(h.sub)}" if h.sub else "")


def render_table(view: TableView) -> str:
    """A :class:`reports.report_view.TableView` as an HTML table.

    Parameters
    ----------
    view : TableView
        Headers, rows of cells, label columns; ``spans`` make the rows clickable (zoom the
        plots to the row's time span).
    """
    attrs = (
        [f' class="clickable" data-t0="{t0:.4f}" data-t1="{t1:.4f}"' for t0, t1 in view.spans]
        if view.spans is not None
        else None
    )
    return table(
        [_header(h) for h in view.headers],
        [[_cell(c) for c in row] for row in view.rows],
        cls=view.cls,
        left=view.left,
        row_attrs=attrs,
    )


def _kv(items: Sequence[tuple[str, str]]) -> str:
    rows = [(escape(k), escape(v)) for k, v in items]
    return table(["", ""], rows, cls="kv", left=2).replace(
        '<thead><tr><th class="l"></th><th class="l"></th></tr></thead>', ""
    )


def _caveats(items: Sequence[str]) -> str:
    if not items:
        return ""
    lis = "".join(f"<li>{escape(x)}</li>" for x in items)
    return f'<div class="caveats"><b>Read this first</b><ul>{lis}</ul></div>'


def _run_description(d: RunDescription) -> str:
    out = [_kv(d.items)]
    if d.note:
        out.append(f'<p class="note">{escape(d.note)}</p>')
    if d.parameters is not None:
        if d.parameters.rows:
            out.append("<h3>Non-default parameters</h3>" + render_table(d.parameters))
        else:
            out.append('<p class="note">Every parameter at its default.</p>')
    return "".join(out)


def _plot_divs(ids: Sequence[str]) -> str:
    return "".join(f'<div class="plot" id="{escape(i)}"></div>' for i in ids)


def _x_switch(has_distance: bool) -> str:
    """The time/distance switch of the traces' x axis (or why there is none)."""
    if has_distance:
        return (
            '<span class="xmode">x axis: <label><input type="radio" name="xmode" value="t" '
            'checked> time [s]</label><label><input type="radio" name="xmode" value="d"> '
            "distance driven [m]</label></span>"
        )
    return '<span class="note">x axis: time (the session has no lap distance or speed)</span>'


# ---------------------------------------------------------------------------------------------
# session report


def render_session(view: SessionView) -> str:
    """The session report's page from its view model (:func:`reports.report_view.session_view`).

    Parameters
    ----------
    view : SessionView
        What the page shows.
    """
    headline = (
        f"Best scheme: <b>{escape(view.best[0])}</b> — {escape(view.best[1])}."
        if view.best
        else "No scheme was run."
    )
    track_map = (
        '<canvas class="map" id="track-map"></canvas><p class="note">chassis x/y; turns '
        "coloured blue (left) and orange (right), labelled at the apex.</p>"
        if view.has_map
        else '<p class="note">The session has no chassis x/y position: no map.</p>'
    )
    laps = (
        render_table(view.laps)
        if view.laps is not None
        else f'<p class="note">{escape(view.laps_note)}</p>'
    )
    body = _body_template("session_body.html").substitute(
        caveats=_caveats(view.caveats),
        headline=headline,
        turn_count=view.turn_count,
        corner_count=view.corner_count,
        rank_metric=escape(view.rank_metric),
        ranking=render_table(view.ranking),
        what=_run_description(view.run),
        map=track_map,
        laps=laps,
        metric_words=escape(view.rank_metric.replace("_", " ")),
        turns=render_table(view.turns),
        x_switch=_x_switch(view.has_distance),
        plots=_plot_divs(view.plot_ids),
        seat_checks=view.seat_checks_html,
        detail_rows=view.detail_rows,
        details=render_table(view.details),
        columns=render_table(view.columns),
        thresholds=render_table(view.thresholds),
    )
    return page(view.title, view.source, body, view.data)


def session_report_html(run: RunResults, title: str | None = None) -> str:
    """The session report as one HTML string (see :func:`write_session_report`).

    Parameters
    ----------
    run : RunResults
        The run.
    title : str, optional
        Page title (default from the session's source).
    """
    return render_session(session_view(run, title))


def write_session_report(run: RunResults, path: str | Path, title: str | None = None) -> Path:
    """Write the HTML report of one run, atomically.

    Parameters
    ----------
    run : RunResults
        A run (in memory or :func:`replay.results.load_run`); when ``run.turns`` holds no
        metrics they are computed with the run's configuration.
    path : str or Path
        The ``.html`` file to write.
    title : str, optional
        Page title (default from the session's source).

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


def render_compare(view: CompareView) -> str:
    """The comparison report's page from its view model (:func:`reports.report_view.compare_view`).

    Parameters
    ----------
    view : CompareView
        What the page shows.
    """
    n = len(view.labels)
    legend = "; ".join(
        f'<span class="swatch" style="background:{color}"></span><b>{letter}</b> = {escape(label)}'
        for color, letter, label in zip(view.run_colors, view.letters, view.labels, strict=True)
    )
    if view.differences is not None:
        differences = "<h3>Parameters that differ</h3>" + render_table(view.differences)
    elif view.config_known:
        differences = '<p class="note">The runs have the same configuration.</p>'
    else:
        differences = ""
    body = _body_template("compare_body.html").substitute(
        sessions=f"one session under {n} configurations" if view.same_session else f"{n} sessions",
        full_turns=view.full_turns,
        partial_turns=view.partial_turns,
        metric=escape(view.metric),
        letters=" → ".join(view.letters),
        last_letter=view.letters[-1],
        legend=legend,
        caveats=_caveats(view.caveats),
        overall=render_table(view.overall),
        turns=render_table(view.turns),
        turn_options="".join(
            f'<option value="{escape(key)}">{escape(label)}</option>'
            for key, label in view.turn_options
        ),
        scheme_options="".join(
            f'<option value="{escape(s)}"{" selected" if s == view.default_scheme else ""}>'
            f"{escape(s)}</option>"
            for s in view.schemes
        ),
        first_label=escape(view.labels[0]),
        differences=differences,
        runs="".join(f"<div>{_run_description(d)}</div>" for d in view.runs),
        plots="".join(f"<div>{_plot_divs(ids)}</div>" for ids in view.plot_ids),
        columns=render_table(view.columns),
    )
    return page(view.title, " vs ".join(view.labels), body, view.data)


def compare_report_html(
    runs: Sequence[RunResults], labels: Sequence[str] | None = None, title: str | None = None
) -> str:
    """The comparison report as one HTML string (see :func:`write_compare_report`).

    Parameters
    ----------
    runs : sequence of RunResults
        Two runs or more.
    labels : sequence of str, optional
        One short name per run.
    title : str, optional
        Page title.
    """
    return render_compare(compare_view(runs, labels, title))


def write_compare_report(
    runs: Sequence[RunResults],
    labels: Sequence[str] | None,
    path: str | Path,
    title: str | None = None,
) -> Path:
    """Write the comparison of two or more runs, turn by turn, atomically.

    Parameters
    ----------
    runs : sequence of RunResults
        The runs (two sessions, or one session under two configurations).
    labels : sequence of str or None
        One short name per run (default ``run A``, ``run B``, …).
    path : str or Path
        The ``.html`` file to write.
    title : str, optional
        Page title.

    Returns
    -------
    ``path``. The page holds the overall difference per scheme, the per-turn table with the
    same corners aligned (by lap distance when both runs have it, else by turn id), each run's
    values and the difference to the first run, an aligned plot of any one turn and scheme in
    every run, the parameters that differ, and each run's perceived-pressure trace side by side.
    """
    return write_text(path, compare_report_html(runs, labels, title))
