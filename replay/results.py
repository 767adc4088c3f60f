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
import datetime as _dt
import fnmatch
import json
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from importers.schema import Session
from replay.atomic import (
    atomic_file,
    publish_mode,
    strict_json,
    sweep_stale_partials,
    tmp_prefix,
    write_table,
)
from replay.config import RunConfig, config_from_mapping
from replay.errors import ConfigError, InputError, OutputError
from replay.storage import LAYOUT_VERSION, encode_run, read_stored_run

__all__ = [
    "MARKER",
    "RUN_JSON",
    "InputFile",
    "Provenance",
    "RunResults",
    "Timings",
    "atomic_dir",
    "atomic_file",
    "check_replaceable",
    "is_run_dir",
    "load_run",
    "read_run_json",
    "run_layout",
    "strict_json",
    "sweep_stale_partials",
    "write_run",
    "write_table",
]

RUN_JSON = "run.json"


@dataclass(frozen=True)
class InputFile:
    """The session log a run was made from (run.json ``input``).

    Attributes
    ----------
    path : str
        The path as given to the command.
    sha256 : str or None
        SHA-256 of the file's bytes (hex), hashed by the importer while decoding it.
    size_bytes : int or None
        Its size [bytes].
    mapping : str or None
        The mapping preset or file used (None: the reader's default).
    """

    path: str
    sha256: str | None = None
    size_bytes: int | None = None
    mapping: str | None = None


@dataclass(frozen=True)
class Provenance:
    """Where a run came from: software versions, input file, command and date.

    Parsed once from run.json by :func:`load_run` (:meth:`from_run_info`); a key an older
    run.json lacks is ``None`` (or empty), never guessed.

    Attributes
    ----------
    versions : dict
        Package -> version of Python, asreplay and the numerical packages of the run.
    input : InputFile or None
        The session log (None for a run made in memory, e.g. the demo before writing).
    command : str or None
        The command line that made the run (run folders before it was recorded: None).
    created_utc : datetime or None
        When the run was made (UTC, to the second).
    config_hash : str or None
        The hash of the configuration (``replay.config.config_hash``), which ``--reuse``
        compares.
    track_key : str or None
        The track a nightly run matched the session to.
    """

    versions: dict[str, str] = field(default_factory=dict)
    input: InputFile | None = None
    command: str | None = None
    created_utc: _dt.datetime | None = None
    config_hash: str | None = None
    track_key: str | None = None

    @classmethod
    def from_run_info(cls, info: Mapping[str, Any]) -> Provenance:
        """Read the provenance keys of a run.json mapping (older layouts included).

        Parameters
        ----------
        info : mapping
            run.json as a dict; an early run.json stored ``input`` as a bare path string.

        Returns
        -------
        Provenance
            Missing or malformed keys as None.

        Examples
        --------
        >>> p = Provenance.from_run_info({"input": "lap.mcap", "created_utc": "2026-01-02T03:04:05+00:00"})
        >>> p.input.path, p.created_utc.year, p.command
        ('lap.mcap', 2026, None)
        """
        raw_input = info.get("input")
        inp: InputFile | None = None
        if isinstance(raw_input, str) and raw_input:
            inp = InputFile(path=raw_input)
        elif isinstance(raw_input, Mapping) and raw_input.get("path"):
            size = raw_input.get("size_bytes")
            inp = InputFile(
                path=str(raw_input["path"]),
                sha256=_str_or_none(raw_input.get("sha256")),
                size_bytes=int(size) if isinstance(size, (int, float)) else None,
                mapping=_str_or_none(raw_input.get("mapping")),
            )
        created: _dt.datetime | None = None
        raw_created = info.get("created_utc")
        if isinstance(raw_created, str):
            with contextlib.suppress(ValueError):
                created = _dt.datetime.fromisoformat(raw_created)
        versions = info.get("versions")
        return cls(
            versions=(
                {str(k): str(v) for k, v in versions.items()}
                if isinstance(versions, Mapping)
                else {}
            ),
            input=inp,
            command=_str_or_none(info.get("command")),
            created_utc=created,
            config_hash=_str_or_none(info.get("config_hash")),
            track_key=_str_or_none(info.get("track_key")),
        )


@dataclass(frozen=True)
class Timings:
    """How long each stage of a run took and how much memory it held (run.json
    ``timings_s`` and ``peak_rss_mb``).

    Attributes
    ----------
    stages_s : dict
        Stage name -> wall time [s] (``import``, ``models``, one per scheme or scheme group,
        ``turns``, ``write``...; run.json stores them sorted by name); ``total`` excluded.
    total_s : float or None
        Wall time of the run from the models to the metrics [s] (import and write excluded).
    peak_rss_mb : dict
        Stage name -> the process's peak resident memory after that stage [MiB].
    """

    stages_s: dict[str, float] = field(default_factory=dict)
    total_s: float | None = None
    peak_rss_mb: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_run_info(cls, info: Mapping[str, Any]) -> Timings:
        """Read ``timings_s`` and ``peak_rss_mb`` of a run.json mapping.

        Parameters
        ----------
        info : mapping
            run.json as a dict; entries that are not numbers are left out.

        Returns
        -------
        Timings
            Empty when the run.json has neither key.

        Examples
        --------
        >>> t = Timings.from_run_info({"timings_s": {"models": 1.5, "total": 2.0}})
        >>> t.stages_s, t.total_s, t.peak_rss_mb
        ({'models': 1.5}, 2.0, {})
        """
        raw = info.get("timings_s")
        stages = _numbers(raw)
        total = stages.pop("total", None)
        return cls(stages_s=stages, total_s=total, peak_rss_mb=_numbers(info.get("peak_rss_mb")))


def _str_or_none(value: Any) -> str | None:
    return str(value) if isinstance(value, str) and value else None


def _numbers(raw: Any) -> dict[str, float]:
    if not isinstance(raw, Mapping):
        return {}
    return {
        str(k): float(v)
        for k, v in raw.items()
        if isinstance(v, (int, float)) and not isinstance(v, bool)
    }


@dataclass
class RunResults:
    """Everything a run produced, in memory.

    Attributes
    ----------
    session : Session
        The canonical session.
    models : pa.Table
        The world models.
    schemes : dict
        Scheme id -> scheme table, in run order.
    turns : pa.Table or None
        The per-turn metrics (``turns.parquet``).
    run_info : dict
        run.json as written: the configuration, session facts, summary, response, notes and
        everything :attr:`provenance` and :attr:`timings` hold, untyped.
    config : RunConfig
        The configuration the run used, typed (``load_run`` parses run.json's once).
    config_note : str or None
        Set when run.json's configuration was missing or unreadable (an older or foreign
        folder): ``config`` is then the defaults, and the reports say so.
    provenance : Provenance
        Versions, input file and its SHA-256, command and date, typed (``load_run`` parses
        run.json's once; the pipeline sets it when it has filled ``run_info``).
    timings : Timings
        Wall time [s] and peak memory [MiB] per stage, typed, likewise.
    """

    session: Session
    models: pa.Table
    schemes: dict[str, pa.Table]
    turns: pa.Table | None = None
    run_info: dict[str, Any] = field(default_factory=dict)
    config: RunConfig = field(default_factory=RunConfig)
    config_note: str | None = None
    provenance: Provenance = field(default_factory=Provenance)
    timings: Timings = field(default_factory=Timings)

    def refresh_typed(self) -> None:
        """Parse :attr:`provenance` and :attr:`timings` again from :attr:`run_info`.

        For the writers of ``run_info`` (the pipeline, nightly) once they have filled it.
        """
        self.provenance = Provenance.from_run_info(self.run_info)
        self.timings = Timings.from_run_info(self.run_info)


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

    Parameters
    ----------
    target : Path
        The run folder to be written.
    inputs : sequence of paths
        The run's inputs, which must not lie inside ``target``.
    what : str
        The option naming ``target`` in the messages.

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


@contextlib.contextmanager
def atomic_dir(
    target: Path, overwrite: bool = True, inputs: Sequence[Path | str] = ()
) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; on success it replaces ``target``.

    The folder replaced must pass :func:`check_replaceable` (checked again at the swap);
    temporaries of killed earlier runs are swept first.

    Parameters
    ----------
    target : Path
        The run folder to create or replace.
    overwrite : bool
        Replace an existing ``target`` (else an :class:`OutputError` at the end).
    inputs : sequence of paths
        The run's inputs (see :func:`check_replaceable`).
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        sweep_stale_partials(target)
        tmp = Path(tempfile.mkdtemp(prefix=tmp_prefix(target), suffix=".partial", dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write to {parent}: {exc.strerror or exc}") from exc
    try:
        yield tmp
        publish_mode(tmp, directory=True)
        if target.exists():
            if not overwrite:
                raise OutputError(f"{target} exists (use --overwrite)")
            check_replaceable(target, inputs)
            old = Path(tempfile.mkdtemp(prefix=tmp_prefix(target), suffix=".old", dir=parent))
            old.rmdir()
            target.rename(old)
            tmp.rename(target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_run(results: RunResults, out_dir: Path, inputs: Sequence[Path | str] = ()) -> Path:
    """Write ``results`` as a run folder at ``out_dir``, atomically.

    An existing ``out_dir`` is replaced only when :func:`check_replaceable` allows it (it holds
    only files a run wrote, and none of ``inputs``); the new folder's marker lists its files.

    Parameters
    ----------
    results : RunResults
        The run (``run_info`` becomes run.json, strict JSON).
    out_dir : Path
        The run folder.
    inputs : sequence of paths
        The run's input files, which the folder must not hold.

    Raises
    ------
    OutputError
        The folder cannot be written, or replacing it would lose files asreplay did not write.
    """
    check_replaceable(Path(out_dir), inputs)
    info = {**results.run_info, "layout": LAYOUT_VERSION}
    try:
        with atomic_dir(Path(out_dir), inputs=inputs) as tmp:
            (tmp / "schemes").mkdir()

            def store(key: str, table: pa.Table) -> None:
                write_table(table, tmp / f"{key}.parquet")

            # each table written as soon as it is encoded, two at a time (Parquet encoding
            # releases the GIL), and let go: the encoded copies are never all in memory
            encode_run(
                results.session.table,
                results.models,
                results.schemes,
                results.run_info.get("config") if isinstance(results.run_info, dict) else None,
                sink=store,
            )
            if results.turns is not None:
                write_table(results.turns, tmp / "turns.parquet")
            (tmp / RUN_JSON).write_text(
                json.dumps(
                    strict_json(info),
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
    """Whether ``path`` is a run folder (it has run.json and models.parquet).

    Parameters
    ----------
    path : Path
        Any path.
    """
    path = Path(path)
    return path.is_dir() and (path / RUN_JSON).is_file() and (path / "models.parquet").is_file()


def run_layout(info: dict[str, Any], run_dir: Path) -> int:
    """The layout of a run folder from its run.json; InputError when this version cannot read it.

    Parameters
    ----------
    info : dict
        The folder's run.json (no ``layout`` key: layout 1).
    run_dir : Path
        The folder, for the messages.

    Returns
    -------
    int
        The layout, 1 to :data:`replay.storage.LAYOUT_VERSION`.

    Raises
    ------
    InputError
        ``layout`` is not a positive integer, or a later layout than this version reads
        (the message names it and the asreplay version that wrote the folder).
    """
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
    """Read a run folder back, its configuration typed (:attr:`RunResults.config`).

    Layout 1 folders are read as they are; layout 2 ones get their derived columns rebuilt
    (:mod:`replay.storage`); a later layout is refused (:func:`run_layout`).

    Parameters
    ----------
    run_dir : Path
        A folder :func:`write_run` wrote (older run folders included).
    columns : mapping, optional
        ``{"session": [...], "models": [...], "schemes": [...]}``: the only columns of the
        session, models and scheme tables a reader uses (``t`` is always kept); the others are
        neither read nor rebuilt. A table not named is read whole (the session must keep
        the channels :func:`importers.schema.validate` requires). Default: everything.

    Raises
    ------
    InputError
        ``run_dir`` is not a run folder, or one of its files is damaged.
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
        session_cols = columns.get("session")
        wanted = {"session": None if session_cols is None else ["t", *session_cols]}
        wanted["models"] = None if models_cols is None else ["t", *models_cols]
        for sid in scheme_ids:
            wanted[f"schemes/{sid}"] = None if scheme_cols is None else ["t", *scheme_cols]
    tables = read_stored_run(run_dir, keys, writer, wanted)
    session = Session.from_table(tables["session"], str(run_dir))
    schemes = {sid: tables[f"schemes/{sid}"] for sid in scheme_ids}
    turns_path = run_dir / "turns.parquet"
    turns = _read_part(turns_path) if turns_path.exists() else None
    config, note = _read_config(info)
    return RunResults(
        session=session,
        models=tables["models"],
        schemes=schemes,
        turns=turns,
        run_info=info,
        config=config,
        config_note=note,
        provenance=Provenance.from_run_info(info),
        timings=Timings.from_run_info(info),
    )


def _read_config(info: Any) -> tuple[RunConfig, str | None]:
    """run.json's configuration, typed; the defaults and a note when it cannot be read."""
    data = info.get("config") if isinstance(info, dict) else None
    if not isinstance(data, dict):
        return RunConfig(), "run.json holds no configuration; defaults shown"
    try:
        return config_from_mapping(data, "run.json"), None
    except ConfigError as exc:  # an older or foreign run.json: show it raw, keep going
        return RunConfig(), f"configuration of run.json not readable ({exc})"


def _read_part(path: Path) -> pa.Table:
    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise InputError(
            f"{path}: damaged run folder file ({exc}); run the session again into a new folder"
        ) from None


def read_run_json(run_dir: Path) -> dict[str, Any]:
    """``run.json`` of a run folder as a dict; an unreadable or damaged one is an InputError.

    Parameters
    ----------
    run_dir : Path
        The run folder.
    """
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
