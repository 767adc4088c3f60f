"""HTML building blocks of the reports: escaping, number formats, tables, scheme colours, page.

Shared by every page of :mod:`reports` (session, comparison, seat checks, sweep, nightly) and
by :mod:`replay.tune`, so that none needs another's private helpers. The page skeleton is the
template ``reports/templates/page.html`` (:func:`page`).
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
import re
import string
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from replay.palette import WORLD_COLORS, hex_color, scheme_color
from reports.metrics_config import BASELINE

__all__ = [
    "MAX_POINTS",
    "breakable",
    "color_of",
    "escape",
    "fmt",
    "format_value",
    "js_list",
    "page",
    "swatch",
    "table",
]

MAX_POINTS = 4000
"""Largest number of points of one displayed trace."""


def js_list(a: np.ndarray, digits: int) -> list[float | None]:
    """Rounded values for JSON; NaN and inf become null (a gap in the plot).

    Parameters
    ----------
    a : array
        Values in any one unit [any].
    digits : int
        Decimals kept [1].

    Examples
    --------
    >>> js_list(np.array([1.234, np.nan]), 1)
    [1.2, None]
    """
    a = np.round(np.asarray(a, dtype=np.float64), digits)
    out: list[float | None] = a.tolist()
    bad = np.flatnonzero(~np.isfinite(a))
    for i in bad:
        out[int(i)] = None
    return out


def escape(v: Any) -> str:
    """``str(v)`` escaped for HTML text and attribute values (quotes included).

    Parameters
    ----------
    v : any
        The value shown.

    Examples
    --------
    >>> escape('a<"b">')
    'a&lt;&quot;b&quot;&gt;'
    """
    return html.escape(str(v), quote=True)


def format_value(v: Any, scale: float = 1.0, digits: int = 2) -> str:
    """A value as shown in a table, as plain text: ``–`` for None and non-finite numbers,
    yes/no for booleans, integers as they are, floats scaled and rounded.

    Parameters
    ----------
    v : any
        The value, in its stored unit [any].
    scale : float
        Factor to the unit shown (``1e-3``: Pa to kPa) [1].
    digits : int
        Decimals of a float [1].

    Examples
    --------
    >>> format_value(1234.5, 1e-3), format_value(float("nan")), format_value(3), format_value(True)
    ('1.23', '–', '3', 'yes')
    """
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return "–"
        return f"{v * scale:.{digits}f}"
    return str(v)


def fmt(v: Any, scale: float = 1.0, digits: int = 2) -> str:
    """:func:`format_value` escaped for HTML.

    Parameters
    ----------
    v : any
        The value, in its stored unit [any].
    scale : float
        Factor to the unit shown (``1e-3``: Pa to kPa) [1].
    digits : int
        Decimals of a float [1].

    Examples
    --------
    >>> fmt("a<b")
    'a&lt;b'
    """
    return escape(format_value(v, scale, digits))


def swatch(color: str) -> str:
    """The little colour square before a scheme's name.

    Parameters
    ----------
    color : str
        A CSS colour (``#rrggbb``).
    """
    return f'<span class="swatch" style="background:{color}"></span>'


def color_of(sid: str) -> str:
    """The colour of a scheme (the passive seat: the cueing world's), as ``#rrggbb``.

    Parameters
    ----------
    sid : str
        A scheme id, or ``platform_only``.
    """
    if sid == BASELINE:
        return hex_color(WORLD_COLORS["cueing"])
    return hex_color(scheme_color(sid))


_UNDERSCORE_IN_TEXT = re.compile(r"_(?![^<]*>)")


def breakable(header: str) -> str:
    """A header that wraps between words and after underscores, never inside a word.

    ``model_feedforward_straight`` may break as ``model_ / feedforward_ / straight``; the
    underscores inside tags and attributes are left alone.

    Parameters
    ----------
    header : str
        The header's HTML.

    Examples
    --------
    >>> breakable('a_b <span class="x_y">c_d</span>')
    'a_<wbr>b <span class="x_y">c_<wbr>d</span>'
    """
    return _UNDERSCORE_IN_TEXT.sub("_<wbr>", header)


def table(
    headers: Sequence[str],
    rows: Sequence[Sequence[str]],
    cls: str = "",
    left: int = 1,
    row_attrs: Sequence[str] | None = None,
) -> str:
    """An HTML table of the report style.

    Parameters
    ----------
    headers : sequence of str
        The header cells' HTML (wrapped after underscores, :func:`breakable`).
    rows : sequence of sequence of str
        The cells' HTML; a cell that starts with ``<td`` is taken as the whole cell.
    cls : str
        Extra class of the table.
    left : int
        How many leading columns are left-aligned (the rest: numbers, right-aligned).
    row_attrs : sequence of str, optional
        Attributes of each ``<tr>`` (with a leading space).
    """
    out = [f'<table class="rt {cls}">' if cls else '<table class="rt">', "<thead><tr>"]
    out += [
        f'<th class="l">{breakable(h)}</th>' if i < left else f"<th>{breakable(h)}</th>"
        for i, h in enumerate(headers)
    ]
    out.append("</tr></thead><tbody>")
    for k, row in enumerate(rows):
        attrs = row_attrs[k] if row_attrs else ""
        out.append(f"<tr{attrs}>")
        for i, cell in enumerate(row):
            if cell.startswith("<td"):
                out.append(cell)
            else:
                out.append(f'<td class="l">{cell}</td>' if i < left else f"<td>{cell}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


_HERE = Path(__file__).parent
_ASSETS = _HERE / "assets"
_TEMPLATES = _HERE / "templates"


@cache
def _page_parts() -> tuple[string.Template, str, str, str, str]:
    """(page template, css, uPlot, its licence, the page script), read once per process."""
    css = (_ASSETS / "uPlot.min.css").read_text() + "\n" + (_TEMPLATES / "report.css").read_text()
    uplot = (_ASSETS / "uPlot.iife.min.js").read_text()
    licence_file = _ASSETS / "uPlot.LICENSE"
    licence = (
        licence_file.read_text().replace("--", "- -")
        if licence_file.is_file()
        else "The MIT License (MIT). Copyright (c) 2022 Leon Sorokin"
    )
    script = (_TEMPLATES / "report.js").read_text()
    template = string.Template((_TEMPLATES / "page.html").read_text())
    return template, css, uplot, licence, script


def page(title: str, subtitle: str, body: str, data: dict[str, Any]) -> str:
    """A whole self-contained page: styles, uPlot and the page script inlined, data as JSON.

    Parameters
    ----------
    title : str
        The page title (plain text).
    subtitle : str
        The line under the title (plain text).
    body : str
        The sections' HTML.
    data : dict
        What the page script draws (``window`` reads it from ``#asreplay-data``); finite
        numbers only (NaN: None).
    """
    template, css, uplot, licence, script = _page_parts()
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return template.substitute(
        title=escape(title),
        subtitle=escape(subtitle),
        stamp=stamp,
        css=css,
        body=body,
        max_points=MAX_POINTS,
        payload=payload,
        licence=licence,
        uplot=uplot,
        script=script,
    )
