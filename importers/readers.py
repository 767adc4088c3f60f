"""Choosing the reader of a session file: every format's :class:`importers.base.Reader`.

:data:`READERS` lists the reader classes in the order they are tried; :func:`open_reader`
picks one by content (magic bytes) first, then by suffix. Kept apart from ``importers.base``
so that the readers import the interface and this module imports the readers (one way).
"""

from __future__ import annotations

from pathlib import Path

from importers.base import Reader
from importers.csv_file import CsvReader
from importers.mat_file import MatReader
from importers.mcap_file import McapReader
from importers.mdf_file import MdfReader
from importers.parquet_file import ParquetReader
from importers.ros import RosbagReader, bag_path
from replay.errors import SessionError

__all__ = ["READERS", "open_reader"]

READERS: tuple[type[Reader], ...] = (
    McapReader,
    ParquetReader,
    MdfReader,
    MatReader,
    RosbagReader,
    CsvReader,
)
"""Every reader class, in the order their signatures (then suffixes) are tried."""


def open_reader(
    path: Path | str,
    *,
    time_source: str = "log_time",
    recover: bool = False,
    dbc: Path | str | None = None,
) -> Reader:
    """The reader for ``path``, chosen by content (magic bytes) first, then by suffix.

    Parameters
    ----------
    path : Path or str
        The session file, or a ROS 2 bag folder (or its ``.db3``).
    time_source : str
        MCAP timestamps to use: ``log_time`` or ``header`` (``header.stamp``).
    recover : bool
        Read what is readable of a damaged file.
    dbc : Path or str, optional
        A CAN database decoding an MDF file's raw CAN frames.

    Returns
    -------
    Reader
        An instance of the first class of :data:`READERS` that recognises the file.

    Raises
    ------
    SessionError
        No such file, a folder that is no ROS 2 bag, an empty file, an unrecognised format (the
        supported ones listed), or ``dbc`` given for a file that is not MDF.
    """
    reader = _open_reader(Path(path), time_source, recover)
    if dbc is not None:
        if not isinstance(reader, MdfReader):
            raise SessionError(
                f"{path}: --dbc decodes CAN frames of MDF files; this is {reader.format}"
            )
        reader.dbc = Path(dbc)
    return reader


def _open_reader(path: Path, time_source: str, recover: bool) -> Reader:
    if time_source not in ("log_time", "header"):
        raise SessionError(f"time_source must be 'log_time' or 'header', not {time_source!r}")
    if not path.exists():
        raise SessionError(f"{path}: no such file")
    if (path.is_dir() or path.suffix == ".db3") and bag_path(path) is not None:
        return RosbagReader(path, time_source=time_source, recover=recover)  # a ROS 2 bag
    if path.is_dir():
        raise SessionError(
            f"{path}: is a folder, not a session file (nor a ROS 2 bag: no metadata.yaml)"
        )
    size = path.stat().st_size
    if size == 0:
        raise SessionError(f"{path}: the file is empty (0 bytes)")
    with open(path, "rb") as fh:
        head = fh.read(1024)
    classes = READERS
    for cls in classes:
        if cls.sniff(path, head):
            return cls(path, time_source=time_source, recover=recover)
    for cls in classes:  # no signature (text, or damaged): trust the suffix
        if path.suffix.lower() in cls.suffixes:
            return cls(path, time_source=time_source, recover=recover)
    formats = ", ".join(f"{c.format} ({' '.join(c.suffixes)})" for c in classes)
    raise SessionError(f"{path}: unrecognised file format; supported: {formats}")
