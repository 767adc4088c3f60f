"""Atomic file and folder output, and deterministic Parquet: the foundation of every writer.

Nothing here knows what it writes. :func:`atomic_file` yields a hidden temporary sibling
(named with the writer's process id) that is renamed onto the target only when the ``with``
block succeeds, so a failed or interrupted write never leaves a partial output, and
:func:`sweep_stale_partials` removes those of killed writers; :func:`write_table` writes
Parquet with settings fixed so that equal tables give equal bytes. The run folder's own atomic
swap, which knows which files a run owns, is ``replay.results.atomic_dir``.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from replay.errors import AsreplayError, OutputError

__all__ = [
    "ROW_GROUP_ROWS",
    "atomic_file",
    "publish_mode",
    "strict_json",
    "sweep_stale_partials",
    "tmp_prefix",
    "write_table",
    "write_text",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def publish_mode(path: Path, directory: bool) -> None:
    """mkstemp/mkdtemp create private (0600/0700) files; give the result the usual mode.

    Parameters
    ----------
    path : Path
        The file or folder.
    directory : bool
        Whether it is a folder (0777 before the umask, else 0666).
    """
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


ROW_GROUP_ROWS = 1 << 20
"""Rows per Parquet row group: readers read whole columns, so few, large groups."""


def write_table(table: pa.Table, path: Path) -> None:
    """Parquet with the run-folder settings, fixed for byte-identical output run to run.

    Floating-point columns are ``BYTE_STREAM_SPLIT`` + zstd (level 1); dictionary encoding
    only for text (string) columns, where values repeat; statistics and the Arrow schema are
    stored; row groups of :data:`ROW_GROUP_ROWS` rows. These are the settings of run-folder
    layout 2 (:mod:`replay.storage`), used for every Parquet file asreplay writes.

    Parameters
    ----------
    table : pa.Table
        The table, its schema metadata included.
    path : Path
        The file to write (not atomic by itself: write into :func:`atomic_file`'s path).
    """
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    texts = [f.name for f in table.schema if pa.types.is_string(f.type)]
    pq.write_table(
        table,
        path,
        compression="zstd",
        # level 1: 0.5 % larger than the default 3 on these signals, 15 % faster to write
        compression_level=1,
        use_dictionary=texts if texts else False,
        column_encoding=dict.fromkeys(floats, "BYTE_STREAM_SPLIT") if floats else None,
        write_statistics=True,
        store_schema=True,
        row_group_size=ROW_GROUP_ROWS,
    )


_PARTIAL = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[^.]+\.(?:partial|old)$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists but belongs to someone else
        return True
    return pid != 0


def sweep_stale_partials(target: Path) -> list[Path]:
    """Remove the temporary siblings of ``target`` left by killed runs (SIGKILL, power loss).

    A temporary name carries its writer's process id (``.<name>.<pid>.<random>.partial``);
    only those whose process is gone are removed, so a concurrent run is never disturbed.

    Parameters
    ----------
    target : Path
        The file or folder whose temporaries are swept.

    Returns
    -------
    list of Path
        What was removed.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    return _sweep(parent, target.name)


def sweep_stale_partials_in(folder: Path) -> list[Path]:
    """Remove the temporaries of every file and folder in ``folder`` left by killed runs.

    The once-per-run form for a folder that receives many files (a sweep's ``points/``):
    :func:`atomic_file` with ``sweep_stale=False`` then skips its own listing of the folder,
    which would otherwise make writing N files cost N listings of up to N entries.

    Parameters
    ----------
    folder : Path
        The folder to sweep.

    Returns
    -------
    list of Path
        What was removed.
    """
    return _sweep(Path(folder), None)


def _sweep(parent: Path, name: str | None) -> list[Path]:
    removed: list[Path] = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _PARTIAL.match(p.name)
        if not m or (name is not None and m.group("name") != name):
            continue
        if _pid_alive(int(m.group("pid"))):
            continue
        try:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
        except OSError:
            continue  # not ours to fight over; the next run tries again
        removed.append(p)
    return removed


def tmp_prefix(target: Path) -> str:
    """Prefix of ``target``'s temporaries: hidden, with this process's id (for sweeping).

    Parameters
    ----------
    target : Path
        The file or folder being written.
    """
    return f".{target.name}.{os.getpid()}."


@contextlib.contextmanager
def atomic_file(target: Path, *, sweep_stale: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success it is renamed onto ``target``.

    Temporaries of killed earlier writers are swept first (:func:`sweep_stale_partials`).

    Parameters
    ----------
    target : Path
        The file to create or replace.
    sweep_stale : bool
        Sweep ``target``'s stale temporaries first; False when the caller swept the whole
        folder once already (:func:`sweep_stale_partials_in`).

    Raises
    ------
    OutputError
        The folder cannot be created or written, or the disk fills up.
    """
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        if sweep_stale:
            sweep_stale_partials(target)
        fd, name = tempfile.mkstemp(prefix=tmp_prefix(target), suffix=".partial", dir=target.parent)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    tmp = Path(name)
    try:
        yield tmp
        publish_mode(tmp, directory=False)
        os.replace(tmp, target)
    except OSError as exc:  # a full disk, a quota, a vanished folder: exit 4, not a traceback
        tmp.unlink(missing_ok=True)
        if isinstance(exc, AsreplayError):
            raise
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> Path:
    """Write a UTF-8 text file (a report, a summary) atomically, readable by everyone.

    Parameters
    ----------
    path : str or Path
        The file to write.
    text : str
        Its content.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputError
        The file cannot be written (the message names it).
    """
    path = Path(path)
    try:
        with atomic_file(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
            tmp.chmod(0o644)  # a report is meant to be shared (mkstemp makes it 0600)
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    return path


def strict_json(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN: "not applicable") replaced by ``None``.

    ``NaN`` in JSON is Python's extension, refused by ``JSON.parse`` and most other parsers:
    run.json and a sweep's point files go through this before ``json.dumps(allow_nan=False)``.

    Parameters
    ----------
    obj : object
        A JSON-like value: dicts, lists and tuples are walked (tuples become lists), floats
        checked, anything else returned as it is.

    Returns
    -------
    object
        The same structure with ``None`` for every NaN or infinity.

    Examples
    --------
    >>> strict_json({"rms": float("nan"), "n": [1.0, float("inf")], "id": "actual"})
    {'rms': None, 'n': [1.0, None], 'id': 'actual'}
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    return obj
