"""The results folder contract, written atomically.

A run folder holds::

    session.parquet          the canonical session as imported (metadata included): the
                             run's one time base ``t``
    models.parquet           per world w: w_d, w_v, w_p_lat, w_p_lat_original, w_p_star,
                             w_p_star_filtered, w_f_vest; chassis_p_lat_perceived
    schemes/<id>.parquet     pc_trunk_left, pc_trunk_right, p0, p0_delivered, y_total,
                             y_perceived (+ other bladders, MPC solve times)
    turns.parquet            one row per turn and scheme (reports.metrics)
    run.json                 versions, full configuration, input hash, timings per stage,
                             ``layout`` (2)

On disk, columns that are exact functions of others (``t``, ``y_total``, ``y_perceived``, ...)
are not stored; :mod:`replay.storage` lists them and how they are rebuilt. In memory
(:class:`RunResults`) every table has all its columns, ``t`` included.

:func:`write_run` writes everything into a hidden sibling folder and renames it into place, so a
failed run never leaves a partial folder; :func:`load_run` reads one back (layout 1 or 2). The
folder's marker
(``.asreplay-run.json``) lists the files the run wrote: a later run replaces such a folder only
when it holds nothing else and not its own input (:func:`check_replaceable`), and temporaries
of killed runs are swept (:func:`sweep_stale_partials`).
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from importers.schema import Session
from replay.errors import AsreplayError, InputError, OutputError
from replay.storage import LAYOUT_VERSION, encode_run, read_stored_run
from replay.storage import write_table as write_table

RUN_JSON = "run.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: Path, directory: bool) -> None:
    """mkstemp/mkdtemp create private (0600/0700) files; give the result the usual mode."""
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


@dataclass
class RunResults:
    """Everything a run produced, in memory."""

    session: Session
    models: pa.Table
    schemes: dict[str, pa.Table]
    turns: pa.Table | None = None
    run_info: dict[str, Any] = field(default_factory=dict)


# a run folder is marked as asreplay's own: this file lists every file the run wrote, so that a
# later run replaces only those (a user's notes or a recording saved inside are never deleted)
MARKER = ".asreplay-run.json"
# files a run folder written before the marker existed may hold (relative paths, glob patterns)
_LEGACY_OWNED = (
    "session.parquet",
    "models.parquet",
    "turns.parquet",
    RUN_JSON,
    "schemes/*.parquet",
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

    Returns
    -------
    list of Path
        What was removed.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    removed: list[Path] = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _PARTIAL.match(p.name)
        if not m or m.group("name") != target.name or _pid_alive(int(m.group("pid"))):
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


def _relative_files(folder: Path) -> list[str]:
    return sorted(
        p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() or p.is_symlink()
    )


def _owned_files(folder: Path) -> set[str] | None:
    """The files asreplay wrote into ``folder`` (its marker), or None when it has none."""
    try:
        listed = json.loads((folder / MARKER).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(listed, list):
        return None
    return {str(f) for f in listed} | {MARKER}


def _inside(path: Path, folder: Path) -> bool:
    try:
        return Path(path).resolve().is_relative_to(Path(folder).resolve())
    except OSError:
        return False


def check_replaceable(target: Path, inputs: Sequence[Path | str] = (), what: str = "--out") -> None:
    """Refuse to write a run folder where it would destroy what asreplay did not write.

    ``target`` may be absent, an empty folder, or a run folder holding only files a run wrote
    (its marker lists them; a run folder from before the marker may hold only the files a run
    writes). A folder holding anything else, or holding one of ``inputs``, is refused.

    Raises
    ------
    OutputError
        Naming the files that would be lost.
    """
    target = Path(target)
    for inp in inputs:
        if inp is not None and _inside(Path(inp), target):
            raise OutputError(
                f"{what} {target} holds the input {inp}: writing the run folder there would "
                "replace its own input; choose another folder"
            )
    if not target.exists() and not target.is_symlink():
        return
    if not target.is_dir() or target.is_symlink():
        raise OutputError(f"{what} {target} exists and is not a folder")
    try:
        files = _relative_files(target)
    except OSError as exc:
        raise OutputError(f"cannot read {what} {target}: {exc.strerror or exc}") from exc
    if not files:
        return
    owned = _owned_files(target)
    if owned is None and is_run_dir(target):
        owned = {f for f in files if any(fnmatch.fnmatchcase(f, g) for g in _LEGACY_OWNED)}
    if owned is None:
        shown = ", ".join(files[:5]) + (f" and {len(files) - 5} more" if len(files) > 5 else "")
        raise OutputError(
            f"{what} {target} exists and is not an asreplay run folder (no {MARKER}; it holds "
            f"{shown}); refusing to replace it: choose a new or empty folder"
        )
    foreign = [f for f in files if f not in owned]
    if foreign:
        shown = ", ".join(foreign[:5]) + (
            f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
        )
        raise OutputError(
            f"{what} {target} is a run folder but also holds files asreplay did not write "
            f"({shown}); refusing to replace it (they would be deleted): move them out or "
            "choose another folder"
        )


def _tmp_prefix(target: Path) -> str:
    return f".{target.name}.{os.getpid()}."


@contextlib.contextmanager
def atomic_dir(
    target: Path, overwrite: bool = True, inputs: Sequence[Path | str] = ()
) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; on success it replaces ``target``.

    The folder replaced must pass :func:`check_replaceable` (checked again at the swap);
    temporaries of killed earlier runs are swept first.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        sweep_stale_partials(target)
        tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(target), suffix=".partial", dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write to {parent}: {exc.strerror or exc}") from exc
    try:
        yield tmp
        _publish_mode(tmp, directory=True)
        if target.exists():
            if not overwrite:
                raise OutputError(f"{target} exists (use --overwrite)")
            check_replaceable(target, inputs)
            old = Path(tempfile.mkdtemp(prefix=_tmp_prefix(target), suffix=".old", dir=parent))
            old.rmdir()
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
    """Yield a temporary path beside ``target``; on success it is renamed onto ``target``."""
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        sweep_stale_partials(target)
        fd, name = tempfile.mkstemp(
            prefix=_tmp_prefix(target), suffix=".partial", dir=target.parent
        )
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    tmp = Path(name)
    try:
        yield tmp
        _publish_mode(tmp, directory=False)
        os.replace(tmp, target)
    except OSError as exc:  # a full disk, a quota, a vanished folder: exit 4, not a traceback
        tmp.unlink(missing_ok=True)
        if isinstance(exc, AsreplayError):
            raise
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _strict_json(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN: "not applicable") as None, so run.json is
    JSON every parser reads (``NaN`` is Python's extension, refused by JSON.parse)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict_json(v) for v in obj]
    return obj


def write_run(results: RunResults, out_dir: Path, inputs: Sequence[Path | str] = ()) -> Path:
    """Write ``results`` as a run folder at ``out_dir``, atomically.

    An existing ``out_dir`` is replaced only when :func:`check_replaceable` allows it (it holds
    only files a run wrote, and none of ``inputs``); the new folder's marker lists its files.
    """
    check_replaceable(Path(out_dir), inputs)
    stored = encode_run(
        results.session.table,
        results.models,
        results.schemes,
        results.run_info.get("config") if isinstance(results.run_info, dict) else None,
    )
    info = {**results.run_info, "layout": LAYOUT_VERSION}
    try:
        with atomic_dir(Path(out_dir), inputs=inputs) as tmp:
            (tmp / "schemes").mkdir()
            files = [(tmp / f"{key}.parquet", table) for key, table in stored.tables.items()]
            if results.turns is not None:
                files.append((tmp / "turns.parquet", results.turns))
            # Parquet encoding releases the GIL: the files are written two at a time
            pool = ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1))
            try:
                futures = [pool.submit(write_table, table, path) for path, table in files]
                wait(futures, return_when=FIRST_EXCEPTION)
                for fut in futures:
                    if fut.done():
                        fut.result()  # the first error (or Ctrl-C in a writer) surfaces here
                for fut in futures:
                    fut.result()
            finally:  # on Ctrl-C or an error, files not yet started are not written at all
                pool.shutdown(wait=True, cancel_futures=True)
            (tmp / RUN_JSON).write_text(
                json.dumps(
                    _strict_json(info),
                    indent=2,
                    sort_keys=True,
                    default=str,
                    allow_nan=False,
                )
                + "\n"
            )
            (tmp / MARKER).write_text(
                json.dumps({"asreplay_run": 1, "files": _relative_files(tmp)}, indent=1) + "\n"
            )
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write {out_dir}: {exc.strerror or exc}") from exc
    return Path(out_dir)


def is_run_dir(path: Path) -> bool:
    path = Path(path)
    return path.is_dir() and (path / RUN_JSON).is_file() and (path / "models.parquet").is_file()


def run_layout(info: dict[str, Any], run_dir: Path) -> int:
    """The layout of a run folder from its run.json; InputError when this version cannot read it."""
    layout = info.get("layout", 1)
    if not isinstance(layout, int) or isinstance(layout, bool) or layout < 1:
        raise InputError(
            f"{run_dir / RUN_JSON}: 'layout' must be a positive integer, got {layout!r}"
        )
    if layout > LAYOUT_VERSION:
        versions = info.get("versions")
        writer = (
            versions.get("asreplay", "a newer version")
            if isinstance(versions, dict)
            else "a newer version"
        )
        raise InputError(
            f"{run_dir} was written by asreplay {writer} in run-folder layout {layout}; this "
            f"asreplay reads layouts 1 to {LAYOUT_VERSION}: upgrade, or re-run the session"
        )
    return layout


def load_run(run_dir: Path, columns: Mapping[str, Sequence[str]] | None = None) -> RunResults:
    """Read a run folder back (layout 1, or layout 2 with its derived columns rebuilt).

    Parameters
    ----------
    run_dir : Path
    columns : mapping, optional
        ``{"models": [...], "schemes": [...]}``: the only columns of the models and scheme
        tables a reader uses (``t`` is always kept); the others are neither read nor rebuilt.
        The session is always read whole. Default: everything.
    """
    run_dir = Path(run_dir)
    if not is_run_dir(run_dir):
        raise InputError(
            f"{run_dir} is not an asreplay run folder (no {RUN_JSON} / models.parquet)"
        )
    info = read_run_json(run_dir)
    run_layout(info, run_dir)
    versions = info.get("versions")
    writer = f"asreplay {versions.get('asreplay', '(unknown version)') if isinstance(versions, dict) else '(unknown version)'}"
    scheme_ids = [p.stem for p in sorted((run_dir / "schemes").glob("*.parquet"))]
    keys = ["session", "models", *(f"schemes/{sid}" for sid in scheme_ids)]
    wanted: dict[str, list[str] | None] | None = None
    if columns is not None:
        models_cols = columns.get("models")
        scheme_cols = columns.get("schemes")
        wanted = {"session": None}
        wanted["models"] = None if models_cols is None else ["t", *models_cols]
        for sid in scheme_ids:
            wanted[f"schemes/{sid}"] = None if scheme_cols is None else ["t", *scheme_cols]
    tables = read_stored_run(run_dir, keys, writer, wanted)
    session = Session.from_table(tables["session"], str(run_dir))
    schemes = {sid: tables[f"schemes/{sid}"] for sid in scheme_ids}
    turns_path = run_dir / "turns.parquet"
    turns = _read_part(turns_path) if turns_path.exists() else None
    return RunResults(
        session=session, models=tables["models"], schemes=schemes, turns=turns, run_info=info
    )


def _read_part(path: Path) -> pa.Table:
    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise InputError(
            f"{path}: damaged run folder file ({exc}); run the session again into a new folder"
        ) from None


def read_run_json(run_dir: Path) -> dict[str, Any]:
    """``run.json`` of a run folder as a dict; an unreadable or damaged one is an InputError."""
    path = Path(run_dir) / RUN_JSON
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(
            f"{path}: not readable as JSON ({exc}); the run folder is damaged"
        ) from None
    if not isinstance(info, dict):
        raise InputError(f"{path}: not a JSON object; the run folder is damaged")
    return info
