"""The results folder contract, written atomically.

A run folder holds::

    session.parquet          the canonical session as imported (metadata included)
    models.parquet           t, per world w: w_d, w_v, w_p_lat, w_p_lat_original, w_p_star,
                             w_p_star_filtered, w_f_vest; chassis_p_lat_perceived
    schemes/<id>.parquet     t, pc_trunk_left, pc_trunk_right, p0, p0_delivered, y_total,
                             y_perceived (+ other bladders, MPC solve times)
    turns.parquet            one row per turn and scheme (reports.metrics)
    run.json                 versions, full configuration, input hash, timings per stage

:func:`write_run` writes everything into a hidden sibling folder and renames it into place, so a
failed run never leaves a partial folder; :func:`load_run` reads one back.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from importers.schema import Session
from replay.atomic import atomic_dir, atomic_file, write_table
from replay.config import RunConfig, config_from_mapping
from replay.errors import ConfigError, InputError, OutputError

__all__ = [
    "RUN_JSON",
    "RunResults",
    "atomic_dir",
    "atomic_file",
    "is_run_dir",
    "load_run",
    "write_run",
    "write_table",
]

RUN_JSON = "run.json"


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
        run.json: versions, provenance (input, session), timings, summary, notes.
    config : RunConfig
        The configuration the run used, typed (``load_run`` parses run.json's once).
    config_note : str or None
        Set when run.json's configuration was missing or unreadable (an older or foreign
        folder): ``config`` is then the defaults, and the reports say so.
    """

    session: Session
    models: pa.Table
    schemes: dict[str, pa.Table]
    turns: pa.Table | None = None
    run_info: dict[str, Any] = field(default_factory=dict)
    config: RunConfig = field(default_factory=RunConfig)
    config_note: str | None = None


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
    """Write ``results`` as a run folder at ``out_dir``, atomically.

    Parameters
    ----------
    results : RunResults
        The run (``run_info`` becomes run.json, strict JSON).
    out_dir : Path
        The run folder; an existing one is replaced only when the write succeeds.

    Raises
    ------
    OutputError
        The folder cannot be written.
    """
    try:
        with atomic_dir(Path(out_dir)) as tmp:
            write_table(results.session.table, tmp / "session.parquet")
            write_table(results.models, tmp / "models.parquet")
            (tmp / "schemes").mkdir()
            for scheme_id, table in results.schemes.items():
                write_table(table, tmp / "schemes" / f"{scheme_id}.parquet")
            if results.turns is not None:
                write_table(results.turns, tmp / "turns.parquet")
            (tmp / RUN_JSON).write_text(
                json.dumps(
                    _strict_json(results.run_info),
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
    """Whether ``path`` is a run folder (it has run.json and models.parquet).

    Parameters
    ----------
    path : Path
        Any path.
    """
    path = Path(path)
    return path.is_dir() and (path / RUN_JSON).is_file() and (path / "models.parquet").is_file()


def load_run(run_dir: Path) -> RunResults:
    """Read a run folder back, its configuration typed (:attr:`RunResults.config`).

    Parameters
    ----------
    run_dir : Path
        A folder :func:`write_run` wrote (older run folders included).

    Raises
    ------
    InputError
        ``run_dir`` is not a run folder.
    """
    run_dir = Path(run_dir)
    if not is_run_dir(run_dir):
        raise InputError(
            f"{run_dir} is not an asreplay run folder (no {RUN_JSON} / models.parquet)"
        )
    session = Session.from_table(pq.read_table(run_dir / "session.parquet"), str(run_dir))
    models = pq.read_table(run_dir / "models.parquet")
    schemes = {p.stem: pq.read_table(p) for p in sorted((run_dir / "schemes").glob("*.parquet"))}
    turns_path = run_dir / "turns.parquet"
    turns = pq.read_table(turns_path) if turns_path.exists() else None
    info = json.loads((run_dir / RUN_JSON).read_text())
    config, note = _read_config(info)
    return RunResults(
        session=session,
        models=models,
        schemes=schemes,
        turns=turns,
        run_info=info,
        config=config,
        config_note=note,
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
