"""Atomic file and folder output, and deterministic Parquet: the foundation of every writer.

Nothing here knows what it writes. :func:`atomic_file` and :func:`atomic_dir` yield a hidden
temporary sibling that is renamed onto the target only when the ``with`` block succeeds, so a
failed or interrupted write never leaves a partial output; :func:`write_table` writes Parquet
with settings fixed so that equal tables give equal bytes.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from replay.errors import OutputError

__all__ = ["atomic_dir", "atomic_file", "write_table", "write_text"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: Path, directory: bool) -> None:
    """mkstemp/mkdtemp create private (0600/0700) files; give the result the usual mode."""
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def write_table(table: pa.Table, path: Path) -> None:
    """Parquet with settings fixed for byte-identical output run to run.

    Parameters
    ----------
    table : pa.Table
        The table, its schema metadata included.
    path : Path
        The file to write (not atomic by itself: write into :func:`atomic_file`'s path).
    """
    pq.write_table(
        table,
        path,
        compression="zstd",
        use_dictionary=False,
        write_statistics=True,
        store_schema=True,
    )


@contextlib.contextmanager
def atomic_dir(target: Path, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; on success it replaces ``target``.

    Parameters
    ----------
    target : Path
        The folder to create or replace.
    overwrite : bool
        Replace an existing ``target`` (else an :class:`OutputError` at the end).

    Raises
    ------
    OutputError
        The parent folder cannot be written, or ``target`` exists and ``overwrite`` is false.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write to {parent}: {exc.strerror or exc}") from exc
    try:
        yield tmp
        _publish_mode(tmp, directory=True)
        if target.exists():
            if not overwrite:
                raise OutputError(f"{target} exists (use --overwrite)")
            old = target.with_name(f".{target.name}.old")
            if old.exists():
                shutil.rmtree(old)
            target.rename(old)
            tmp.rename(target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def atomic_file(target: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success it is renamed onto ``target``.

    Parameters
    ----------
    target : Path
        The file to create or replace.

    Raises
    ------
    OutputError
        The folder cannot be created or written.
    """
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    tmp = Path(name)
    try:
        yield tmp
        _publish_mode(tmp, directory=False)
        os.replace(tmp, target)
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
