"""Session importers: log files of several formats -> the canonical session table.

Public API: :func:`load_session`, :func:`inspect_session` (-> :class:`Inspection`),
:func:`file_sha256`, :func:`write_session_parquet`; the canonical schema lives in
:mod:`importers.schema`, the reader interface in :mod:`importers.base`, mapping files in
:mod:`importers.mapping`, resampling in :mod:`importers.resample`.
"""

from importers.load import (
    Inspection,
    file_sha256,
    inspect_session,
    load_session,
    write_session_parquet,
)

__all__ = ["Inspection", "file_sha256", "inspect_session", "load_session", "write_session_parquet"]
