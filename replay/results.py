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
failed run never leaves a partial folder; :func:`load_run` reads one back (layout 1 or 2).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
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
from replay.errors import InputError, OutputError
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


@contextlib.contextmanager
def atomic_dir(target: Path, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; on success it replaces ``target``."""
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
    """Yield a temporary path beside ``target``; on success it is renamed onto ``target``."""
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


def write_run(results: RunResults, out_dir: Path) -> Path:
    """Write ``results`` as a run folder at ``out_dir``, atomically."""
    stored = encode_run(
        results.session.table,
        results.models,
        results.schemes,
        results.run_info.get("config") if isinstance(results.run_info, dict) else None,
    )
    info = {**results.run_info, "layout": LAYOUT_VERSION}
    try:
        with atomic_dir(Path(out_dir)) as tmp:
            (tmp / "schemes").mkdir()
            files = [(tmp / f"{key}.parquet", table) for key, table in stored.tables.items()]
            if results.turns is not None:
                files.append((tmp / "turns.parquet", results.turns))
            # Parquet encoding releases the GIL: the files are written side by side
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
        writer = info.get("versions", {}).get("asreplay", "a newer version")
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
    try:
        info = json.loads((run_dir / RUN_JSON).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{run_dir / RUN_JSON}: cannot read it: {exc}") from exc
    if not isinstance(info, dict):
        raise InputError(f"{run_dir / RUN_JSON}: not a JSON object")
    run_layout(info, run_dir)
    writer = f"asreplay {info.get('versions', {}).get('asreplay', '(unknown version)')}"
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
    turns = pq.read_table(turns_path) if turns_path.exists() else None
    return RunResults(
        session=session, models=tables["models"], schemes=schemes, turns=turns, run_info=info
    )
