"""The reader interface shared by every file format.

A :class:`Reader` knows one file format and nothing about the canonical session: it lists the
raw channels a file holds (:meth:`Reader.channels`) and reads the ones asked for
(:meth:`Reader.read`) as ``name -> RawChannel(t, values)``. Mapping, unit conversion, time
checks and resampling happen once, in :mod:`importers.load`, for every format alike.

Raw channel names are ``<source>.<field>``: for MCAP the topic and the field path inside the
message (``/vehicle/state.linear_acceleration.x``, ``/seat/command.inner_pressure_bar[0]``); for
tables the column name (``chassis_accelerations.lateral``); for MATLAB structs the variable and
field path; for MDF the channel name (``name#<group>`` where a name repeats across groups).
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from replay.errors import SessionError

TIME_NAMES = ("t", "time", "time.time", "time_s", "timestamp", "times", "seconds", "zeit")


@dataclass(frozen=True)
class ChannelInfo:
    """One raw channel of a file, as listed by :meth:`Reader.channels`.

    ``rate_hz`` and ``count`` are nominal (from summaries or the sample count over the
    duration); ``unit`` is the unit string stored in the file, if the format stores one.
    """

    name: str
    source: str
    field: str = ""
    unit: str | None = None
    count: int | None = None
    rate_hz: float | None = None
    numeric: bool = True


@dataclass
class RawChannel:
    """Samples of one raw channel: ``t`` [s, the file's clock] and ``values`` (file units)."""

    t: np.ndarray
    values: np.ndarray
    unit: str | None = None


def normalize_name(name: str) -> str:
    """A lenient key for matching channel names: lower case, ``[._/ -]`` runs to ``_``,
    ``in_``/``out_`` prefix dropped (VI-grade exports prefix inputs with ``in_``).

    Parameters
    ----------
    name : str
        A channel or column name as the file spells it.

    Returns
    -------
    str
        The key two spellings of one name share (``"In.Chassis-Ay"`` -> ``"chassis_ay"``).
    """
    key = re.sub(r"[^0-9a-z\[\]]+", "_", name.strip().lower()).strip("_")
    for prefix in ("in_", "out_"):
        if key.startswith(prefix):
            key = key[len(prefix) :]
    return key


class Reader(ABC):
    """A session log of one file format.

    Parameters
    ----------
    path
        The file.
    time_source
        ``"log_time"`` or ``"header"`` (message header stamps); only MCAP has both.
    recover
        Read what is readable of a damaged file (MCAP), reporting how much in :attr:`info`.
    """

    format: ClassVar[str] = ""
    suffixes: ClassVar[tuple[str, ...]] = ()
    #: tabular formats share one time column; set by :meth:`set_time`
    tabular: ClassVar[bool] = False
    #: the reader runs a native library that may crash on a damaged file (a signal, not an
    #: exception): :func:`importers.load.load_session` then imports in a child process
    native_code: ClassVar[bool] = False

    def __init__(self, path: Path, *, time_source: str = "log_time", recover: bool = False):
        self.path = Path(path)
        self.time_source = time_source
        self.recover = recover
        #: format details for the session metadata (recovery, encodings, ...)
        self.info: dict[str, Any] = {"format": self.format}
        #: problems found that did not stop the import (also sent as warnings)
        self.warnings: list[str] = []
        self.time_column: str | None = None
        self.time_unit: str | None = None
        #: tabular files without a time vector: samples at this fixed rate [Hz]
        self.fixed_rate_hz: float | None = None

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:
        """Whether the file's first bytes ``head`` are this format's signature."""
        return False

    @abstractmethod
    def channels(self) -> list[ChannelInfo]:
        """Every raw channel of the file (numeric or not)."""

    @abstractmethod
    def read(self, names: Sequence[str]) -> dict[str, RawChannel]:
        """Read the named raw channels; unknown names raise :class:`SessionError`."""

    def declared_rates(self) -> dict[str, float]:
        """Sample rates [Hz] the file itself declares, by raw channel name (none by default)."""
        return {}

    # -- tabular formats --------------------------------------------------------------------
    def set_time(self, column: str | None, unit: str | None = None) -> None:
        """Choose the time column of a tabular file (``None``: detect one by name)."""
        if not self.tabular:
            return
        names = [c.name for c in self.channels()]
        if column is None:
            by_key = {normalize_name(n): n for n in names}
            for cand in TIME_NAMES:
                # keys are normalized names: "time.time" is "time_time" there
                if normalize_name(cand) in by_key:
                    column = by_key[normalize_name(cand)]
                    break
            if column is None:
                raise SessionError(
                    f"{self.path}: no time column found (looked for {', '.join(TIME_NAMES)}; "
                    f"name it in the mapping's [time] table); columns: {', '.join(names)}"
                )
        elif column not in names:
            raise SessionError(
                f"{self.path}: time column {column!r} is not in the file; columns: {', '.join(names)}"
            )
        self.time_column = column
        self.time_unit = unit

    def _unknown(self, name: str) -> SessionError:
        have = ", ".join(c.name for c in self.channels())
        return SessionError(f"{self.path}: no channel {name!r}; the file has: {have}")


@dataclass
class _Columns:
    """Helper for tabular readers: column name -> 1-D array, with units."""

    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str | None] = field(default_factory=dict)


def tabular_read(reader: Reader, cols: _Columns, names: Sequence[str]) -> dict[str, RawChannel]:
    """:meth:`Reader.read` for tabular readers: every channel on the time column.

    Parameters
    ----------
    reader : Reader
        A tabular reader (CSV, Parquet, MAT): its ``time_column`` or ``fixed_rate_hz``.
    cols : _Columns
        The file's columns and their units.
    names : sequence of str
        The channels asked for.

    Returns
    -------
    dict
        Name -> :class:`RawChannel` (float64 values on the common time [s]).

    Raises
    ------
    SessionError
        An unknown, non-numeric or wrong-length channel, or a time column that is no number
        (naming the file and the channel).
    """
    if reader.fixed_rate_hz:
        n = max((len(a) for a in cols.arrays.values()), default=0)
        t = np.arange(n, dtype=np.float64) / reader.fixed_rate_hz
    else:
        if reader.time_column is None:
            reader.set_time(None)
        assert reader.time_column is not None
        t = _numeric_time(reader, cols.arrays[reader.time_column])
    out = {}
    for name in names:
        if name not in cols.arrays:
            raise reader._unknown(name)
        values = cols.arrays[name]
        if not np.issubdtype(values.dtype, np.number) and values.dtype != np.bool_:
            raise SessionError(
                f"{reader.path}: channel {name!r} is not numeric (dtype {values.dtype})"
            )
        if values.size != t.size:
            raise SessionError(
                f"{reader.path}: channel {name!r} has {values.size} samples, the time "
                f"{t.size}: with [time] rate_hz every channel needs the same length"
            )
        out[name] = RawChannel(t=t, values=values.astype(np.float64), unit=cols.units.get(name))
    return out


def _numeric_time(reader: Reader, t: np.ndarray) -> np.ndarray:
    """The time column as float64, or an error naming it and its first value that is no number."""
    if np.issubdtype(t.dtype, np.number) or t.dtype == np.bool_:
        return np.asarray(t, dtype=np.float64)
    first = next((v for v in t.tolist() if not isinstance(v, int | float)), None)
    raise SessionError(
        f"{reader.path}: time column {reader.time_column!r} is not numeric (dtype {t.dtype}, "
        f"e.g. {first!r}): give the time as a number (seconds, or a unit in the mapping's "
        "[time] table); clock times such as '00:00:00.000' are not read"
    )


def tabular_channels(cols: _Columns) -> list[ChannelInfo]:
    """(undocumented)

    Parameters
    ----------
    cols : _Columns
        The file's columns and their units.

    Returns
    -------
    list of ChannelInfo
        One per column: name, unit, sample count and whether it is numeric.
    """
    out = []
    for name, arr in cols.arrays.items():
        numeric = np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_
        out.append(
            ChannelInfo(
                name=name, source=name, unit=cols.units.get(name), count=len(arr), numeric=numeric
            )
        )
    return out
