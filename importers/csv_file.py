"""Delimited text (CSV/TSV) logs: any delimiter, decimal comma, header quirks.

* the delimiter is sniffed among ``, ; \\t |`` (the one that splits the header and the first
  data rows into the same number of fields);
* decimal commas are recognised when the delimiter is not a comma and numbers look like
  ``1,25``;
* ``#`` comment lines before the header are skipped, except a last one that is the header
  itself (EuRoC/TUM-VI ``#timestamp [ns],...``); a units row under the header
  (``[s]; [g]; deg``) is read as the channel units, and so are units in brackets in the
  header (``a_RS_S_x [m s^-2]``);
* integer epoch stamps are read exactly (relative to the first), and integers of 1e17 and
  more without a unit are nanoseconds;
* a preamble of metadata lines above the header (MoTeC CSV exports of racing games and
  simulators) is skipped, with a units row under the header and a blank line before the data;
* duplicated column names are kept, the second as ``name#2`` (with a warning).
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from importers.base import ChannelInfo, RawChannel, Reader, _Columns, tabular_channels, tabular_read
from replay.errors import SessionError

_NUM = re.compile(r"^\s*[-+]?(\d+([.,]\d*)?|[.,]\d+)([eE][-+]?\d+)?\s*$")


def _is_number(text: str) -> bool:
    return bool(_NUM.match(text)) or text.strip().lower() in ("nan", "inf", "-inf")


_BRACKET = re.compile(r"^(?P<name>.*?)\s*\[(?P<unit>[^\[\]]*)\]\s*$")


def _split_fields(line: str) -> list[str]:
    for delim in (",", ";", "\t", "|"):
        if delim in line:
            return line.split(delim)
    return [line]


def _commented_header(comments: list[str], body: list[str]) -> str | None:
    """The header of a file whose header line is a ``#`` comment (EuRoC, TUM-VI): the last
    comment line before the data when the data starts with numbers and has as many fields."""
    if not comments or not body:
        return None
    last = comments[-1].lstrip()
    if not last.startswith("#"):
        return None
    first = _split_fields(body[0])
    if not all(_is_number(x) for x in first):
        return None
    text = last[1:].strip()
    return text if len(_split_fields(text)) == len(first) else None


def _numeric_row(row: list[str]) -> bool:
    """A data row: its non-empty fields all numbers (exports leave fields empty, end in ';')."""
    filled = [x for x in row if x.strip()]
    return bool(filled) and all(_is_number(x) for x in filled)


def _mostly_numeric_row(row: list[str]) -> bool:
    """A data row even with one text column (a clock time ``00:00:01.250``, a gear letter):
    most of its non-empty fields are numbers. A preamble line (``"Sample Rate","100","Hz"``)
    is not."""
    filled = [x for x in row if x.strip()]
    return bool(filled) and 2 * sum(_is_number(x) for x in filled) > len(filled)


def _after_preamble(body: list[str]) -> tuple[int, str] | None:
    """Where the table starts below a preamble of metadata lines (MoTeC CSV exports of racing
    games and simulators: ``"Format","MoTeC CSV File",...``, ``"Venue",...``): the first line
    from which eight rows share one width, the first a header of names followed by numbers
    (or by one units row, then numbers); blank lines do not count. Returns ``(line,
    delimiter)`` or ``None``."""
    for start in range(1, max(1, len(body) - 2)):
        window = body[start : start + 8]
        for delim in (";", "\t", ",", "|"):
            try:
                rows = [r for r in csv.reader(io.StringIO("\n".join(window)), delimiter=delim) if r]
            except csv.Error:  # a field over the csv module's limit: said by the caller
                continue
            widths = {len(r) for r in rows}
            if len(widths) != 1 or widths.pop() < 2 or len(rows) < 3:
                continue
            names_row = not any(_is_number(x) for x in rows[0])
            numeric = [_numeric_row(r) for r in rows]
            # names, then the data (or one units row, then the data)
            if names_row and (numeric[1] or numeric[2]):
                while not body[start].strip():  # the header itself, not a blank line above it
                    start += 1
                return start, delim
    return None


def _bracketed_units(header: list[str]) -> tuple[list[str], list[str] | None]:
    """``a_RS_S_x [m s^-2]`` -> name ``a_RS_S_x``, unit ``m s^-2`` (EuRoC/TUM-VI/Kalibr);
    a header without brackets is returned as is (no units)."""
    hits = [_BRACKET.match(h) for h in header]
    if not any(hits):
        return header, None
    names = [m.group("name").strip() if m else h for h, m in zip(header, hits, strict=True)]
    units = [m.group("unit").strip() if m else "" for m in hits]
    return names, units


class CsvReader(Reader):
    """Reader for ``.csv``, ``.tsv`` and ``.txt`` logs."""

    format = "csv"
    suffixes = (".csv", ".tsv", ".txt", ".dat")
    tabular = True

    def __init__(self, path: Path, *, time_source: str = "log_time", recover: bool = False):
        super().__init__(path, time_source=time_source, recover=recover)
        self._cols: _Columns | None = None

    def _sniff_layout(self) -> tuple[str, str, int, list[str], list[str] | None]:
        with open(self.path, encoding="utf-8-sig", errors="replace") as fh:
            lines = []
            for line in fh:
                lines.append(line.rstrip("\r\n"))
                if len(lines) >= 64:
                    break
        skip = 0
        while skip < len(lines) and (
            not lines[skip].strip() or lines[skip].lstrip().startswith("#")
        ):
            skip += 1
        body = lines[skip:]
        header_line = _commented_header(lines[:skip], body)
        if header_line is not None:  # EuRoC / TUM-VI: "#timestamp [ns],w_RS_S_x [rad s^-1],..."
            body = [header_line, *body]
            skip -= 1
        if len(body) < 2:
            raise SessionError(f"{self.path}: no data rows under the header (is the file empty?)")
        best = None
        for delim in (";", "\t", ",", "|"):
            try:
                rows = list(csv.reader(io.StringIO("\n".join(body[:8])), delimiter=delim))
            except csv.Error:
                continue
            widths = {len(r) for r in rows if r}
            if len(widths) == 1 and widths.pop() > 1:
                best = delim
                break
        if best is not None and len(body) > 8:
            try:
                window = list(csv.reader(io.StringIO("\n".join(body[:8])), delimiter=best))
            except csv.Error:  # a field over the csv module's limit: refused below
                window = [["0"]]
            if not any(_mostly_numeric_row(r) for r in window[1:]):
                best = None  # eight rows of text: a preamble above the table, not the table
        if best is None:
            found = _after_preamble(body)
            if found is not None:  # MoTeC-style exports: key/value lines above the header
                start, best = found
                self.info["preamble_lines"] = start
                body, skip = body[start:], skip + start
        if best is None:
            raise SessionError(
                f"{self.path}: cannot tell the delimiter (tried ; tab , |): rows have different "
                "numbers of fields"
            )
        try:
            rows = list(csv.reader(io.StringIO("\n".join(body[:8])), delimiter=best))
        except csv.Error as exc:  # a field over the csv module's limit, a NUL byte...
            raise SessionError(f"{self.path}: cannot read the header rows: {exc}") from None
        header = [h.strip() for h in rows[0]]
        units = None
        data_start = 1
        header, units = _bracketed_units(header)
        if (
            len(rows) > 2
            and not all(_is_number(x) for x in rows[1])
            and all(_is_number(x) for x in rows[2])
        ):
            units = [u.strip().strip("[]()").strip() for u in rows[1]]
            data_start = 2
            header = [h.strip() for h in rows[0]]  # a units row wins over bracketed names
        sample = [x for r in rows[data_start:] for x in r]
        decimal = "."
        if best != "," and any(re.match(r"^\s*[-+]?\d*,\d+", x) for x in sample):
            decimal = ","
        return best, decimal, skip + data_start, header, units

    def _columns(self) -> _Columns:
        if self._cols is not None:
            return self._cols
        delim, decimal, skiprows, header, units = self._sniff_layout()
        names: list[str] = []
        seen: dict[str, int] = {}
        for h in header:
            h = h or "unnamed"
            if h in seen:
                seen[h] += 1
                self.warnings.append(
                    f"column {h!r} appears more than once; copy {seen[h]} is {h}#{seen[h]}"
                )
                names.append(f"{h}#{seen[h]}")
            else:
                seen[h] = 1
                names.append(h)
        try:
            df = pd.read_csv(
                self.path,
                sep=delim,
                decimal=decimal,
                header=None,
                names=names,
                skiprows=skiprows,
                comment=None,
                encoding="utf-8-sig",
                engine="c",
                skip_blank_lines=True,
            )
        except (ValueError, pd.errors.ParserError, UnicodeDecodeError, MemoryError) as exc:
            raise SessionError(
                f"{self.path}: cannot parse as {delim!r}-delimited text: {exc}"
            ) from None
        cols = _Columns()
        for i, name in enumerate(names):
            col = df[name]
            if col.dtype == object or str(col.dtype).startswith("str"):
                conv = pd.to_numeric(col, errors="coerce")
                bad = np.flatnonzero(conv.isna().to_numpy() & col.notna().to_numpy())
                if bad.size and bad.size < len(col):
                    r = int(bad[0])
                    raise SessionError(
                        f"{self.path}: column {name!r}, data row {r + 1} (line {skiprows + r + 1}): "
                        f"{col.iloc[r]!r} is not a number"
                    )
                if not bad.size:
                    col = conv
            arr = col.to_numpy()
            cols.units[name] = (units[i] or None) if units and i < len(units) else None
            if arr.dtype == object:
                cols.arrays[name] = arr
            elif np.issubdtype(arr.dtype, np.integer):
                cols.arrays[name] = self._integer_column(name, arr, cols)
            else:
                cols.arrays[name] = np.asarray(arr, dtype=np.float64)
        self.info.update(delimiter=delim, decimal=decimal, units_row=units is not None)
        self._cols = cols
        return cols

    def _integer_column(self, name: str, arr: np.ndarray, cols: _Columns) -> np.ndarray:
        """An integer column as float64, exactly: epoch stamps (beyond 2^53) are taken relative
        to their first value, and integers of 1e17 and more with no unit are nanoseconds since
        the epoch (EuRoC, TUM-VI, Kalibr, ROS exports), said in a warning."""
        if arr.size == 0 or int(np.max(np.abs(arr))) < 2**53:
            return np.asarray(arr, dtype=np.float64)
        first = int(arr[0])
        self.info.setdefault("integer_offsets", {})[name] = first
        if cols.units.get(name) is None and abs(first) >= 10**17:
            cols.units[name] = "ns"
            self.warnings.append(
                f"column {name!r}: integers of {first:.3e} read as nanoseconds since the epoch "
                "(say unit = ... in the mapping's [time] table otherwise)"
            )
        return np.asarray(arr - first, dtype=np.float64)

    def channels(self) -> list[ChannelInfo]:
        return tabular_channels(self._columns())

    def read(self, names: Sequence[str]) -> dict[str, RawChannel]:
        return tabular_read(self, self._columns(), names)
