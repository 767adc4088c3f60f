"""HTML building blocks of the reports: escaping, number formats, tables, scheme colours.

Shared by :mod:`reports.html` and :mod:`reports.seat_checks_html` (which ``reports.html``
imports), so that neither needs the other.
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from replay.palette import WORLD_COLORS, hex_color, scheme_color
from reports.metrics_config import BASELINE

__all__ = ["MAX_POINTS"]

MAX_POINTS = 4000
"""Largest number of points of one displayed trace."""


def _js_list(a: np.ndarray, digits: int) -> list[float | None]:
    """Rounded values for JSON; NaN and inf become null (a gap in the plot)."""
    a = np.round(np.asarray(a, dtype=np.float64), digits)
    out: list[float | None] = a.tolist()
    bad = np.flatnonzero(~np.isfinite(a))
    for i in bad:
        out[int(i)] = None
    return out


def _esc(v: Any) -> str:
    return html.escape(str(v), quote=True)


def _fmt(v: Any, scale: float = 1.0, digits: int = 2) -> str:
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
    return _esc(v)


def _swatch(color: str) -> str:
    return f'<span class="swatch" style="background:{color}"></span>'


def _color_of(sid: str) -> str:
    if sid == BASELINE:
        return hex_color(WORLD_COLORS["cueing"])
    return hex_color(scheme_color(sid))


_UNDERSCORE_IN_TEXT = re.compile(r"_(?![^<]*>)")


def _breakable(header: str) -> str:
    """A header that wraps between words and after underscores, never inside a word.

    ``model_feedforward_straight`` may break as ``model_ / feedforward_ / straight``; the
    underscores inside tags and attributes are left alone.
    """
    return _UNDERSCORE_IN_TEXT.sub("_<wbr>", header)


def _table(
    headers: Sequence[str],
    rows: Sequence[Sequence[str]],
    cls: str = "",
    left: int = 1,
    row_attrs: Sequence[str] | None = None,
) -> str:
    out = [f'<table class="rt {cls}">' if cls else '<table class="rt">', "<thead><tr>"]
    out += [
        f'<th class="l">{_breakable(h)}</th>' if i < left else f"<th>{_breakable(h)}</th>"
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
