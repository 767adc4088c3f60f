"""Parquet and Arrow IPC (Feather) tables: one column per channel, one time column.

Units are read from the field metadata key ``unit`` (or ``units``) where a writer left one.
Struct columns are flattened to dotted names (``chassis_accelerations.lateral``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from importers.base import ChannelInfo, RawChannel, Reader, _Columns, tabular_channels, tabular_read
from replay.errors import SessionError

PARQUET_MAGIC = b"PAR1"
ARROW_MAGIC = b"ARROW1"


class ParquetReader(Reader):
    """Reader for ``.parquet`` and Arrow IPC (``.arrow``, ``.feather``) files."""

    format = "parquet"
    suffixes = (".parquet", ".pq", ".arrow", ".feather", ".ipc")
    tabular = True

    def __init__(self, path: Path, *, time_source: str = "log_time", recover: bool = False):
        super().__init__(path, time_source=time_source, recover=recover)
        self._cols: _Columns | None = None

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:
        return head.startswith(PARQUET_MAGIC) or head.startswith(ARROW_MAGIC)

    def _table(self) -> pa.Table:
        try:
            with open(self.path, "rb") as fh:
                head = fh.read(6)
            if head.startswith(ARROW_MAGIC):
                import pyarrow.feather as feather

                self.info["container"] = "arrow-ipc"
                return feather.read_table(self.path)
            # ParquetFile, not read_table: the dataset layer refuses two columns of one name,
            # which _add keeps as name and name#2
            with pq.ParquetFile(self.path) as pf:
                return pf.read()
        except (pa.ArrowException, OSError, ValueError) as exc:  # truncated, damaged, foreign
            raise SessionError(f"{self.path}: not a readable Parquet/Arrow file: {exc}") from None

    def _columns(self) -> _Columns:
        if self._cols is not None:
            return self._cols
        table = self._table()
        prev = (table.schema.metadata or {}).get(b"asreplay")
        if prev:  # a session written by asreplay: keep where it came from
            import json

            try:
                self.info["previous_import"] = json.loads(prev)
            except ValueError:
                self.warnings.append("its asreplay metadata is not JSON; ignored")
        cols = _Columns()
        seen: dict[str, int] = {}
        for fld, col in zip(table.schema, table.columns, strict=True):
            self._add(cols, fld, col, fld.name, seen)
        self._cols = cols
        return cols

    def _add(
        self, cols: _Columns, fld: pa.Field, col: pa.ChunkedArray, name: str, seen: dict[str, int]
    ) -> None:
        if pa.types.is_struct(fld.type):
            flat = col.combine_chunks()
            for i in range(fld.type.num_fields):
                sub = fld.type.field(i)
                self._add(cols, sub, pa.chunked_array([flat.field(i)]), f"{name}.{sub.name}", seen)
            return
        if name in seen:  # duplicated column names: keep both, the second as name#2
            seen[name] += 1
            self.warnings.append(
                f"column {name!r} appears more than once; copy {seen[name]} is {name}#{seen[name]}"
            )
            name = f"{name}#{seen[name]}"
        else:
            seen[name] = 1
        meta = fld.metadata or {}
        unit = (meta.get(b"unit") or meta.get(b"units") or b"").decode() or None
        if (
            pa.types.is_integer(fld.type)
            or pa.types.is_floating(fld.type)
            or pa.types.is_boolean(fld.type)
        ):
            arr = col.to_numpy()
            if col.null_count:
                arr = col.cast(pa.float64()).fill_null(np.nan).to_numpy()
        elif pa.types.is_timestamp(fld.type) or pa.types.is_duration(fld.type):
            # timestamps become seconds since the first sample
            ints = col.cast(pa.int64()).to_numpy().astype(np.float64)
            scale = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[fld.type.unit]
            arr = (ints - (ints[0] if ints.size else 0.0)) * scale
            unit = "s"
        else:
            arr = np.asarray(col.to_pylist(), dtype=object)
        cols.arrays[name] = arr
        cols.units[name] = unit

    def channels(self) -> list[ChannelInfo]:
        return tabular_channels(self._columns())

    def read(self, names: Sequence[str]) -> dict[str, RawChannel]:
        return tabular_read(self, self._columns(), names)
