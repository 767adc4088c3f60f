"""Parameter sweeps over a fleet of sessions, on a dask.distributed cluster.

``asreplay sweep SESSIONS... --grid GRID.toml --out DIR`` runs every point of a grid (or of a
Latin-hypercube sample) on every session, one dask task per point and session, and writes::

    DIR/sweep.parquet     one row per point × session × scheme: point, session, session_sha256,
                          scheme, one column per swept parameter ("table.key"), the metrics
                          (see METRIC_COLUMNS), task_time_s, error
    DIR/pareto.parquet    per scheme, the non-dominated points on perceived error, time at
                          the pressure ceiling and air use, aggregated over the sessions
    DIR/report.html       parameter-vs-metric plots, the Pareto front, the best point per scheme
    DIR/sweep.json        the arguments, the sessions, counts and timings
    DIR/points/           one Parquet file per finished task (the resume store)

Sessions are imported once, in the calling process, and handed to the workers with
``Client.scatter(broadcast=True)``: the workers need no shared file system (a Slurm or
Kubernetes cluster often has none writable from every node), each worker receives each
session once, and the copies on the other workers survive a lost worker. Tasks return their
few rows to the caller, which writes them to ``DIR/points/<key>.parquet`` atomically as each
lands. ``<key>`` is a hash of the point's whole configuration, the session's SHA-256 and the
scheme list: started again with the same arguments, a sweep finds the finished tasks there and
computes only the missing ones. A failing task is retried once (``retries=1``), then recorded
with its error in ``DIR/points/<key>.failed.json``, and the others go on; a later run tries it
again.

Results do not depend on what runs them: a task runs :func:`replay.pipeline.run_results` on the
imported session exactly as ``asreplay run --config`` does (single-threaded on a worker, which
gives the same numbers), so every metric equals that run's, except the MPC's measured solve
times.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from importers.schema import Session
from replay.atomic import sweep_stale_partials_in
from replay.cluster import FINAL_STATES, open_client
from replay.config import RunConfig, config_hash, config_to_dict
from replay.errors import ClusterError, ConfigError, InputError, OutputError
from replay.param_space import Axis, apply_point, grid_points, load_grid, sample_points
from replay.pipeline import import_session, run_results
from replay.progress import Progress, ensure
from replay.results import atomic_file, strict_json, write_table
from reports.sweep_html import write_sweep_report
from schemes.registry import resolve_scheme_ids

__all__ = [
    "METRIC_COLUMNS",
    "PARETO_OBJECTIVES",
    "SessionRef",
    "SweepOutcome",
    "Task",
    "TaskRunStats",
    "evaluate_point",
    "import_sessions",
    "pareto_front",
    "point_metrics",
    "run_sweep",
    "run_tasks",
    "task_key",
]

BASE_POINT = -1
"""``point`` of the base configuration (``--config``, or the defaults): what points compare to."""

METRIC_COLUMNS: dict[str, tuple[str, str]] = {
    "rms_error_pa": ("Pa", "RMS of y_perceived - chassis_p_lat_perceived over the session"),
    "peak_pc_pa": ("Pa", "highest trunk inner pressure"),
    "time_saturated_s": ("s", "time the scheme asked for more than the ceiling"),
    "bladder_invalid_s": ("s", "time with the bladder model outside its valid range"),
    "valve_tv_pa": ("Pa", "air use: valve activity, total variation sum |Δpc| of bladders 2 and 5"),
    "turn_count": ("1", "turns in the session"),
    "worst_turn": ("", "turn_id of the turn with the largest perceived RMS error"),
    "worst_turn_rms_err_perceived_pa": ("Pa", "perceived RMS error of that turn"),
    "mean_turn_rms_err_perceived_pa": ("Pa", "mean over turns of the perceived RMS error"),
    "mean_turn_valve_tv_pa": ("Pa", "mean over turns of the valve activity"),
    "mpc_solve_count": ("1", "model_mpc: QP solves (0 for other schemes)"),
    "mpc_solve_median_s": ("s", "model_mpc: median solve time (a timing)"),
    "mpc_solve_p99_s": ("s", "model_mpc: 99th percentile solve time (a timing)"),
    "mpc_solve_max_s": ("s", "model_mpc: longest solve (a timing)"),
    "mpc_missed_deadlines": ("1", "model_mpc: solves longer than the control period (a timing)"),
}
"""Metric columns of sweep.parquet / trials.parquet: name -> (unit, meaning). The first four
have the names of run.json's per-scheme summary."""

TIMING_COLUMNS = (
    "task_time_s",
    "mpc_solve_median_s",
    "mpc_solve_p99_s",
    "mpc_solve_max_s",
    "mpc_missed_deadlines",
)
"""Columns that are measured times (or counts of them): the only ones that differ run to run."""

PARETO_OBJECTIVES = ("rms_error_pa", "time_saturated_s", "valve_tv_pa")
"""Minimised together for pareto.parquet: perceived error, time at the ceiling, air use."""

_TURN_KEEP = ("turn_id", "occurrence", "scheme", "rms_err_perceived", "clipped_s", "valve_tv_pa")


# ---------------------------------------------------------------------------------------------
# one task: a configuration on a session


def point_metrics(results: Any) -> tuple[pa.Table, pa.Table]:
    """The sweep rows of one run: per scheme, its summary, per-turn aggregates and air use.

    Parameters
    ----------
    results : RunResults
        A run of :func:`replay.pipeline.run_results`.

    Returns
    -------
    (metrics, turns)
        ``metrics``: one row per scheme, ``scheme`` + :data:`METRIC_COLUMNS`; ``turns``: the
        per-turn rows of turns.parquet for the schemes and the passive seat, reduced to
        turn_id, occurrence, scheme, rms_err_perceived, clipped_s, valve_tv_pa.
    """
    summary = results.run_info["summary"]
    turns = results.turns
    rows: dict[str, list[Any]] = {"scheme": [], **{k: [] for k in METRIC_COLUMNS}}
    for sid, table in results.schemes.items():
        s = summary[sid]
        pc_l = table.column("pc_trunk_left").to_numpy()
        pc_r = table.column("pc_trunk_right").to_numpy()
        tv = float(np.sum(np.abs(np.diff(pc_l))) + np.sum(np.abs(np.diff(pc_r))))
        solve = s["solve_time"]
        if turns is not None and turns.num_rows:
            mine = turns.filter(pa.compute.equal(turns.column("scheme"), sid))
        else:
            mine = None
        if mine is not None and mine.num_rows:
            err = np.asarray(mine.column("rms_err_perceived").to_numpy(), dtype=np.float64)
            worst = int(np.nanargmax(err)) if np.isfinite(err).any() else 0
            worst_turn: str | None = str(mine.column("turn_id")[worst].as_py())
            worst_err = float(err[worst])
            mean_err = float(np.nanmean(err))
            mean_tv = float(
                np.nanmean(np.asarray(mine.column("valve_tv_pa").to_numpy(), dtype=np.float64))
            )
            n_turns = int(mine.num_rows)
        else:
            worst_turn, worst_err, mean_err, mean_tv, n_turns = (
                None,
                math.nan,
                math.nan,
                math.nan,
                0,
            )
        values = {
            "rms_error_pa": float(s["rms_error_pa"]),
            "peak_pc_pa": float(s["peak_pc_pa"]),
            "time_saturated_s": float(s["time_saturated_s"]),
            "bladder_invalid_s": float(s["bladder_invalid_s"]),
            "valve_tv_pa": tv,
            "turn_count": n_turns,
            "worst_turn": worst_turn,
            "worst_turn_rms_err_perceived_pa": worst_err,
            "mean_turn_rms_err_perceived_pa": mean_err,
            "mean_turn_valve_tv_pa": mean_tv,
            "mpc_solve_count": int(solve["count"]),
            "mpc_solve_median_s": float(solve["median_s"]),
            "mpc_solve_p99_s": float(solve["p99_s"]),
            "mpc_solve_max_s": float(solve["max_s"]),
            "mpc_missed_deadlines": int(solve.get("missed_deadlines", 0)),
        }
        rows["scheme"].append(sid)
        for k in METRIC_COLUMNS:
            rows[k].append(values[k])
    metrics = pa.table(rows, schema=_metrics_schema())
    if turns is not None:
        turn_table = turns.select(list(_TURN_KEEP))
    else:
        turn_table = pa.table({k: pa.array([], pa.string()) for k in _TURN_KEEP})
    return metrics, turn_table


def _metrics_schema() -> pa.Schema:
    fields = [pa.field("scheme", pa.string())]
    for name in METRIC_COLUMNS:
        if name == "worst_turn":
            fields.append(pa.field(name, pa.string()))
        elif name in ("turn_count", "mpc_solve_count", "mpc_missed_deadlines"):
            fields.append(pa.field(name, pa.int64()))
        else:
            fields.append(pa.field(name, pa.float64()))
    return pa.schema(fields)


def evaluate_point(
    session: Session, config: RunConfig, schemes: Sequence[str]
) -> tuple[pa.Table, pa.Table, float]:
    """Run one configuration on one session (what a dask task does): metrics, turns, time [s].

    Single-threaded: a worker is one core; the numbers equal a multi-threaded run's.

    Parameters
    ----------
    session : Session
        The imported session (scattered to the worker once).
    config : RunConfig
        The point's configuration.
    schemes : sequence of str
        The scheme ids to run.

    Returns
    -------
    metrics, turns : pa.Table
        As :func:`point_metrics`.
    seconds : float
        Wall time of the run on the worker [s].
    """

    t0 = time.perf_counter()
    results = run_results(session, config, list(schemes), threads=1)
    metrics, turns = point_metrics(results)
    return metrics, turns, time.perf_counter() - t0


def warm_worker() -> list[str]:
    """A worker's first task, run while the caller imports the sessions: receiving it imports
    this module and with it everything :func:`evaluate_point` runs (the pipeline, every
    scheme), seconds the first real task would otherwise wait.

    Returns
    -------
    list of str
        The scheme ids the worker knows (a cheap use of what was imported).
    """
    return resolve_scheme_ids(None)


# ---------------------------------------------------------------------------------------------
# sessions and tasks


@dataclass(frozen=True)
class SessionRef:
    """A session log of the sweep: as given, and the SHA-256 of its bytes."""

    path: str
    sha256: str


def import_sessions(
    paths: Sequence[Path], config: RunConfig, mapping: str | None, progress: Progress | None
) -> tuple[list[SessionRef], dict[str, Session]]:
    """Import every session once (the base configuration's ``[session]`` table).

    Parameters
    ----------
    paths : sequence of Path
        Session logs (any format an importer reads).
    config : RunConfig
        Its ``[session]`` table sets the import (rate, time source, gaps...).
    mapping : str or None
        Channel mapping (preset or TOML file); None: ``[session].mapping``.
    progress : Progress or None
        Receives one step per file.

    Returns
    -------
    (refs, sessions)
        One :class:`SessionRef` per path (in order) and ``{sha256: Session}``; the same file
        given twice is imported once.

    Raises
    ------
    ConfigError
        No session given.
    InputError
        A session cannot be imported (the importer names the file, channel and sample).
    """

    if not paths:
        raise ConfigError("give at least one session log")
    refs: list[SessionRef] = []
    sessions: dict[str, Session] = {}
    prog = ensure(progress)
    with prog.stage(f"import {len(paths)} session(s)", total=len(paths)) as bar:
        for p in paths:
            p = Path(p)
            if not p.is_file():
                raise InputError(f"{p}: no such session log")
            session = import_session(p, config, mapping)
            sha = str(session.metadata["sha256"])
            refs.append(SessionRef(str(p), sha))
            sessions.setdefault(sha, session)
            bar.advance(1)
    return refs, sessions


def task_key(config: RunConfig, session_sha256: str, schemes: Sequence[str]) -> str:
    """Content address of a task: equal configuration, session bytes and schemes, equal key.

    Parameters
    ----------
    config : RunConfig
        The point's configuration (hashed with :func:`replay.config.config_hash`).
    session_sha256 : str
        SHA-256 of the session file.
    schemes : sequence of str
        The scheme ids run.

    Returns
    -------
    str
        A hex digest; the name of the task's point file.
    """
    blob = json.dumps(
        {"config": config_hash(config), "session": session_sha256, "schemes": list(schemes)},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


@dataclass(frozen=True)
class Task:
    """One point on one session."""

    point: int
    values: Mapping[str, Any]
    session: SessionRef
    config: RunConfig
    key: str
    split: str = "tune"


def make_tasks(
    points: Sequence[Mapping[str, Any]],
    configs: Sequence[RunConfig],
    refs: Sequence[SessionRef],
    schemes: Sequence[str],
    *,
    first_point: int = 0,
    split: str = "tune",
) -> list[Task]:
    """Point × session tasks, point-major (``point`` numbered from ``first_point``)."""
    tasks = []
    for i, (values, cfg) in enumerate(zip(points, configs, strict=True)):
        for ref in refs:
            tasks.append(
                Task(
                    first_point + i,
                    dict(values),
                    ref,
                    cfg,
                    task_key(cfg, ref.sha256, schemes),
                    split,
                )
            )
    return tasks


@dataclass
class TaskRunStats:
    """What :func:`run_tasks` did: tasks computed now, found finished, failed (key -> error)."""

    computed: int = 0
    reused: int = 0
    failed: dict[str, str] = field(default_factory=dict)
    task_times_s: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    scatter_s: float = 0.0
    client_s: float = 0.0
    """Time [s] this process spent on finished tasks: fetching each result, writing it,
    advancing the progress bar (the client-side part of the per-task overhead)."""


def _points_dir(out_dir: Path) -> Path:
    return Path(out_dir) / "points"


def _done_path(out_dir: Path, key: str) -> Path:
    return _points_dir(out_dir) / f"{key}.parquet"


def _turns_path(out_dir: Path, key: str) -> Path:
    return _points_dir(out_dir) / f"{key}.turns.parquet"


def _failed_path(out_dir: Path, key: str) -> Path:
    return _points_dir(out_dir) / f"{key}.failed.json"


def _land(out_dir: Path, key: str, metrics: pa.Table, turns: pa.Table, seconds: float) -> None:
    """Write one finished task: its turns first, then its metrics (whose presence marks done).

    ``points/`` was swept of stale temporaries once when the run started: a sweep per file
    would list a folder of thousands of files twice per task."""
    with atomic_file(_turns_path(out_dir, key), sweep_stale=False) as tmp:
        write_table(turns, tmp)
    meta = {b"asreplay.task_time_s": repr(float(seconds)).encode()}
    with atomic_file(_done_path(out_dir, key), sweep_stale=False) as tmp:
        write_table(metrics.replace_schema_metadata(meta), tmp)
    _failed_path(out_dir, key).unlink(missing_ok=True)


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


#: how often a task cancelled because its scattered session was lost with a worker is run again
LOST_DATA_RESUBMITS = 2


def run_tasks(
    client: Any,
    tasks: Sequence[Task],
    sessions: Mapping[str, Session],
    schemes: Sequence[str],
    out_dir: Path,
    progress: Progress | None = None,
    *,
    label: str = "sweep",
    on_landed: Callable[[Task], None] | None = None,
    scattered: dict[str, Any] | None = None,
) -> TaskRunStats:
    """Run the tasks not finished yet in ``out_dir/points`` on ``client``; land each as it ends.

    Each session is scattered to every worker once; a task is retried once on error (a lost
    worker's tasks are rescheduled by dask itself), then recorded as failed. Ctrl-C cancels
    what is still running; what landed stays. ``scattered`` (``{sha256: future}``) keeps the
    scattered sessions across calls (tuning: one call per generation); without it they are
    released at the end.

    Parameters
    ----------
    client : distributed.Client
        A client of the cluster (:func:`replay.cluster.open_client`).
    tasks : sequence of Task
        The (point, session) pairs.
    sessions : mapping
        ``{sha256: Session}`` from :func:`import_sessions`.
    schemes : sequence of str
        The scheme ids every task runs.
    out_dir : Path
        The sweep folder; results land in ``out_dir/points``.
    progress : Progress, optional
        One step per landed task.
    label : str
        Name of the progress stage (``sweep``, ``generation 3``).
    on_landed : callable, optional
        Called with each task once its result is written.
    scattered : dict, optional
        ``{sha256: future}`` of sessions already on the workers, kept across calls.

    Returns
    -------
    TaskRunStats
        Tasks computed now and found finished, failures (key -> error), each task's time
        and the wall time [s].

    Raises
    ------
    OutputError
        ``out_dir/points`` cannot be written.
    ClusterError
        The cluster has no worker left.
    """
    from distributed import as_completed

    stats = TaskRunStats()
    t_start = time.perf_counter()
    try:
        _points_dir(out_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write {_points_dir(out_dir)}: {exc.strerror or exc}") from exc
    sweep_stale_partials_in(_points_dir(out_dir))
    todo: dict[str, Task] = {}
    for task in tasks:
        if _done_path(out_dir, task.key).is_file():
            continue
        todo.setdefault(task.key, task)  # the same task twice (a repeated point) runs once
    stats.reused = len({t.key for t in tasks}) - len(todo)
    if not todo:
        stats.wall_s = time.perf_counter() - t_start
        return stats
    keep = scattered is not None
    scattered = scattered if scattered is not None else {}
    t_scatter = time.perf_counter()
    for sha in sorted({t.session.sha256 for t in todo.values()}):
        if sha not in scattered:
            scattered[sha] = client.scatter(sessions[sha], broadcast=True, hash=False)
    stats.scatter_s = time.perf_counter() - t_scatter

    generation = dict.fromkeys(scattered, 0)  # bumped each time a session is scattered again

    def submit(task: Task, attempt: int) -> Any:
        suffix = f"-again{attempt}" if attempt else ""
        fut = client.submit(
            evaluate_point,
            scattered[task.session.sha256],
            task.config,
            list(schemes),
            key=f"asreplay-{label}-{task.key}{suffix}",
            retries=1,
            pure=False,
        )
        used[fut] = generation[task.session.sha256]
        return fut

    used: dict[Any, int] = {}
    futures = {submit(task, 0): task for task in todo.values()}
    resubmitted: dict[str, int] = {}
    prog = ensure(progress)
    try:
        with prog.stage(f"{label}: {len(todo)} task(s)", total=len(todo)) as bar:
            pending = as_completed(list(futures))
            for fut in pending:
                if fut.status not in FINAL_STATES:
                    # it finished, then the worker holding its result was lost before this
                    # process fetched it: dask computes it again; wait for that
                    pending.add(fut)
                    continue
                task = futures.pop(fut)
                attempt = resubmitted.get(task.key, 0)
                if (
                    fut.status == "cancelled"
                    and attempt < LOST_DATA_RESUBMITS
                    and client.scheduler_info().get("workers")
                ):
                    # a lost worker held the only copy of the scattered session (a worker
                    # that joined after the broadcast has none): scatter it again, once per
                    # loss, and run the task again
                    sha = task.session.sha256
                    if used.pop(fut) == generation[sha]:
                        scattered[sha] = client.scatter(sessions[sha], broadcast=True, hash=False)
                        generation[sha] += 1
                    resubmitted[task.key] = attempt + 1
                    again = submit(task, attempt + 1)
                    futures[again] = task
                    pending.add(again)
                    fut.release()
                    continue
                used.pop(fut, None)
                t_client = time.perf_counter()
                if fut.status == "finished":
                    metrics, turns, seconds = fut.result()
                    _land(out_dir, task.key, metrics, turns, seconds)
                    stats.computed += 1
                    stats.task_times_s.append(float(seconds))
                    if on_landed is not None:
                        on_landed(task)
                else:
                    error = fut.exception()
                    text = _error_text(error) if error is not None else f"task {fut.status}"
                    stats.failed[task.key] = text
                    with atomic_file(_failed_path(out_dir, task.key)) as tmp:
                        tmp.write_text(
                            json.dumps({"error": text, "session": task.session.path}) + "\n"
                        )
                    prog.notice(
                        f"{label}: point {task.point} on {task.session.path} failed: {text}"
                    )
                fut.release()
                bar.advance(1)
                stats.client_s += time.perf_counter() - t_client
    except BaseException as exc:
        for fut in futures:
            fut.cancel()
        if isinstance(exc, KeyboardInterrupt):
            prog.notice(
                f"{label}: interrupted; {stats.computed} finished task(s) are kept in "
                f"{_points_dir(out_dir)}: the same command again computes only the missing ones"
            )
        raise
    finally:
        if not keep:
            for sfut in scattered.values():
                sfut.release()
    if not client.scheduler_info().get("workers") and stats.failed:
        raise ClusterError("the dask cluster has no worker left")
    stats.wall_s = time.perf_counter() - t_start
    return stats


# ---------------------------------------------------------------------------------------------
# assembling the tables


def _param_type(values: Sequence[Any]) -> pa.DataType:
    kinds = {type(v) for v in values}
    if kinds <= {bool}:
        return pa.bool_()
    if kinds <= {int}:
        return pa.int64()
    if kinds <= {int, float}:
        return pa.float64()
    return pa.string()


def assemble(
    tasks: Sequence[Task],
    out_dir: Path,
    params: Sequence[str],
    schemes: Sequence[str],
    *,
    with_split: bool = False,
) -> pa.Table:
    """One row per task × scheme in task order, from the landed files (failed tasks: one row
    per scheme with null metrics and their ``error``)."""
    columns: dict[str, list[Any]] = {"point": [], "session": [], "session_sha256": []}
    if with_split:
        columns["split"] = []
    columns["scheme"] = []
    for p in params:
        columns[p] = []
    schema = _metrics_schema()
    for name in METRIC_COLUMNS:
        columns[name] = []
    columns["task_time_s"] = []
    columns["error"] = []
    for task in tasks:
        path = _done_path(out_dir, task.key)
        if path.is_file():
            table = pq.read_table(path)
            meta = table.schema.metadata or {}
            seconds = float(meta.get(b"asreplay.task_time_s", b"nan"))
            rows = table.to_pylist()
            error = None
        else:
            failed = _failed_path(out_dir, task.key)
            try:
                error = json.loads(failed.read_text())["error"]
            except (OSError, ValueError, KeyError):
                error = "not computed"
            rows = [{"scheme": s} for s in schemes]
            seconds = math.nan
        for row in rows:
            columns["point"].append(task.point)
            columns["session"].append(task.session.path)
            columns["session_sha256"].append(task.session.sha256)
            if with_split:
                columns["split"].append(task.split)
            columns["scheme"].append(row["scheme"])
            for p in params:
                columns[p].append(task.values.get(p, _value_at(task.config, p)))
            for name in METRIC_COLUMNS:
                columns[name].append(row.get(name))
            columns["task_time_s"].append(seconds)
            columns["error"].append(error)
    fields = [
        pa.field("point", pa.int64()),
        pa.field("session", pa.string()),
        pa.field("session_sha256", pa.string()),
    ]
    if with_split:
        fields.append(pa.field("split", pa.string()))
    fields.append(pa.field("scheme", pa.string()))
    fields += [pa.field(p, _param_type([v for v in columns[p] if v is not None])) for p in params]
    fields += [schema.field(name) for name in METRIC_COLUMNS]
    fields += [pa.field("task_time_s", pa.float64()), pa.field("error", pa.string())]
    units = {k: u for k, (u, _) in METRIC_COLUMNS.items()} | {"task_time_s": "s"}
    return pa.table(
        columns, schema=pa.schema(fields, metadata={b"asreplay.units": json.dumps(units).encode()})
    )


def _value_at(config: RunConfig, name: str) -> Any:
    obj: Any = config
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def aggregate(table: pa.Table, params: Sequence[str]) -> list[dict[str, Any]]:
    """Per (point, scheme) over the sessions: mean RMS errors, total times and air use.

    Rows with an error are left out; ``sessions`` counts the sessions aggregated.
    """
    groups: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for row in table.to_pylist():
        if row["error"] is not None:
            continue
        groups.setdefault((row["point"], row["scheme"]), []).append(row)
    out = []
    for (point, scheme), rows in groups.items():
        agg: dict[str, Any] = {"point": point, "scheme": scheme}
        for p in params:
            agg[p] = rows[0][p]
        agg["sessions"] = len(rows)
        for key in ("rms_error_pa", "mean_turn_rms_err_perceived_pa"):
            agg[key] = float(np.mean([r[key] for r in rows]))
        agg["worst_turn_rms_err_perceived_pa"] = float(
            np.max([r["worst_turn_rms_err_perceived_pa"] for r in rows])
        )
        agg["peak_pc_pa"] = float(np.max([r["peak_pc_pa"] for r in rows]))
        for key in ("time_saturated_s", "bladder_invalid_s", "valve_tv_pa"):
            agg[key] = float(np.sum([r[key] for r in rows]))
        out.append(agg)
    return out


def pareto_front(
    rows: Sequence[Mapping[str, Any]], objectives: Sequence[str] = PARETO_OBJECTIVES
) -> list[int]:
    """Indices of the rows no other row dominates (all ``objectives`` minimised).

    A row dominates another when it is no worse on every objective and better on one; rows with
    a non-finite objective are never on the front.

    Parameters
    ----------
    rows : sequence of mapping
        Aggregated rows (one per point and scheme), each holding every objective.
    objectives : sequence of str
        Column names, each minimised [their own units].

    Returns
    -------
    list of int
        Indices into ``rows``, ascending.
    """
    values = np.array([[float(r[k]) for k in objectives] for r in rows], dtype=np.float64)
    if values.size == 0:
        return []
    finite = np.all(np.isfinite(values), axis=1)
    front = []
    for i in range(len(rows)):
        if not finite[i]:
            continue
        others = values[finite]
        dominated = np.any(np.all(others <= values[i], axis=1) & np.any(others < values[i], axis=1))
        if not dominated:
            front.append(i)
    return front


def pareto_table(agg: Sequence[Mapping[str, Any]], params: Sequence[str]) -> pa.Table:
    """pareto.parquet: per scheme, its non-dominated aggregated points, by perceived error.

    The front is taken within each scheme: its parameters are the ones being chosen, and a
    scheme that beats another everywhere would otherwise hide the other's trade-off.
    """
    candidates = [r for r in agg if r["point"] != BASE_POINT]
    rows: list[Mapping[str, Any]] = []
    for scheme in dict.fromkeys(r["scheme"] for r in candidates):
        mine = [r for r in candidates if r["scheme"] == scheme]
        rows += [mine[i] for i in pareto_front(mine)]
    rows.sort(key=lambda r: (r["scheme"], r["rms_error_pa"], r["point"]))
    keys = ["point", "scheme", *params, "sessions", *PARETO_OBJECTIVES, "peak_pc_pa"]
    cols = {k: [r[k] for r in rows] for k in keys}
    fields = [pa.field("point", pa.int64()), pa.field("scheme", pa.string())]
    fields += [pa.field(p, _param_type([r[p] for r in agg])) for p in params]
    fields += [pa.field("sessions", pa.int64())]
    fields += [pa.field(k, pa.float64()) for k in (*PARETO_OBJECTIVES, "peak_pc_pa")]
    return pa.table(cols, schema=pa.schema(fields))


def _write_parquet(table: pa.Table, path: Path) -> None:
    try:
        with atomic_file(path) as tmp:
            write_table(table, tmp)
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc


def _write_json(data: Any, path: Path) -> None:

    with atomic_file(path) as tmp:
        tmp.write_text(
            json.dumps(strict_json(data), indent=2, sort_keys=True, default=str, allow_nan=False)
            + "\n"
        )


def check_out_dir(out_dir: Path, marker: str) -> None:
    """``out_dir`` is new, empty, or an earlier (maybe interrupted) run of the same command.

    Raises
    ------
    OutputError
        It is a file, or a folder holding something else.
    """
    out_dir = Path(out_dir)
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise OutputError(f"--out {out_dir} exists and is not a folder")
    if (out_dir / marker).is_file() or _points_dir(out_dir).is_dir():
        return
    if any(out_dir.iterdir()):
        raise OutputError(
            f"--out {out_dir} exists and holds no earlier asreplay {marker.split('.')[0]} "
            "(no points/ folder); choose a new or empty folder"
        )


def turn_tables(out_dir: Path, keys: Sequence[str]) -> dict[str, pa.Table]:
    """The landed per-turn tables of ``keys`` (missing ones left out)."""
    out = {}
    for key in keys:
        path = _turns_path(out_dir, key)
        if path.is_file():
            out[key] = pq.read_table(path)
    return out


# ---------------------------------------------------------------------------------------------
# the sweep command


@dataclass
class SweepOutcome:
    """What a sweep wrote and did."""

    out_dir: Path
    points: int
    sessions: int
    schemes: list[str]
    stats: TaskRunStats
    pareto_rows: int
    report: Path | None

    @property
    def exit_code(self) -> int:
        return 1 if self.stats.failed else 0

    def render(self) -> str:
        s = self.stats
        lines = [
            f"sweep: {self.points} point(s) × {self.sessions} session(s) × "
            f"{len(self.schemes)} scheme(s): {s.computed} task(s) computed, {s.reused} reused "
            f"from an earlier run, {len(s.failed)} failed",
            f"wrote {self.out_dir / 'sweep.parquet'}, {self.out_dir / 'pareto.parquet'} "
            f"({self.pareto_rows} non-dominated)" + (f", {self.report}" if self.report else ""),
        ]
        return "\n".join(lines)


def build_points(
    axes: Sequence[Axis], samples: int | None, seed: int, source: str
) -> list[dict[str, Any]]:
    """The grid's product, or ``samples`` Latin-hypercube points (seeded)."""
    if samples is not None:
        return sample_points(axes, samples, seed)
    return grid_points(axes, source)


def run_sweep(
    sessions: Sequence[Path],
    grid: Path,
    out_dir: Path,
    *,
    config: RunConfig | None = None,
    schemes: Sequence[str] | None = None,
    mapping: str | None = None,
    samples: int | None = None,
    seed: int = 0,
    cluster: str = "local",
    workers: int | None = None,
    report: bool = True,
    progress: Progress | None = None,
    on_landed: Callable[[Task], None] | None = None,
) -> SweepOutcome:
    """``asreplay sweep``: every point of ``grid`` on every session, on a dask cluster.

    Parameters
    ----------
    sessions : paths
        Session logs (any format an importer reads).
    grid : path
        ``GRID.toml`` (see :mod:`replay.param_space`).
    out_dir : path
        The sweep folder (module docstring); an earlier run of the same sweep there is resumed.
    config : RunConfig, optional
        Base configuration every point changes (default: the defaults).
    schemes : ids, optional
        Default: all.
    mapping : str, optional
        Channel mapping (preset or TOML file) for every session.
    samples : int, optional
        Draw this many Latin-hypercube points instead of the grid's product.
    seed : int
        Seed of the Latin hypercube.
    cluster : str
        ``"local"`` or a scheduler address (:func:`replay.cluster.open_client`).
    workers : int, optional
        Local worker processes (default: the usable cores).
    report : bool
        Write ``report.html``.
    progress : Progress, optional
        Receives the import and the task stages.
    on_landed : callable, optional
        Called with each task as its result is written (tests use it to interrupt).

    Raises
    ------
    ConfigError
        An unknown ``[table].key`` or out-of-range value in the grid (before anything runs).
    InputError, OutputError, ClusterError
    """

    base = config if config is not None else RunConfig()
    ids = resolve_scheme_ids(list(schemes) if schemes is not None else None)
    axes = load_grid(grid, base)
    points = build_points(axes, samples, seed, str(grid))
    configs = [apply_point(base, p, str(grid)) for p in points]
    params = [a.name for a in axes]
    out_dir = Path(out_dir)
    check_out_dir(out_dir, "sweep.json")
    t0 = time.perf_counter()
    phases: dict[str, float] = {}
    with open_client(cluster, workers) as client:
        phases["cluster_start"] = time.perf_counter() - t0
        # the workers import the task code while this process imports the sessions: their
        # first task would otherwise start with seconds of imports
        warming = [
            client.submit(warm_worker, key=f"asreplay-warm-{addr}", workers=[addr], pure=False)
            for addr in client.scheduler_info().get("workers", {})
        ]
        t_import = time.perf_counter()
        refs, loaded = import_sessions(sessions, base, mapping, progress)
        phases["import"] = time.perf_counter() - t_import
        tasks = make_tasks([{}], [base], refs, ids, first_point=BASE_POINT)
        tasks += make_tasks(points, configs, refs, ids)
        stats = run_tasks(client, tasks, loaded, ids, out_dir, progress, on_landed=on_landed)
        for fut in warming:
            fut.release()
        t_close = time.perf_counter()
    phases["cluster_close"] = time.perf_counter() - t_close
    t_assemble = time.perf_counter()
    table = assemble(tasks, out_dir, params, ids)
    _write_parquet(table, out_dir / "sweep.parquet")
    agg = aggregate(table, params)
    pareto = pareto_table(agg, params)
    _write_parquet(pareto, out_dir / "pareto.parquet")
    phases["assemble"] = time.perf_counter() - t_assemble
    t_report = time.perf_counter()
    report_path = None
    if report:
        base_keys = [t.key for t in tasks if t.point == BASE_POINT]
        best = best_points(agg)
        best_keys = [t.key for t in tasks if any(t.point == b["point"] for b in best.values())]
        report_path = write_sweep_report(
            out_dir / "report.html",
            table=table,
            aggregated=agg,
            pareto=pareto,
            params=params,
            tasks=tasks,
            turns=turn_tables(out_dir, base_keys + best_keys),
            title=f"asreplay sweep: {len(points)} points × {len(refs)} sessions",
        )
    phases["report"] = time.perf_counter() - t_report
    _write_json(
        {
            "command": "sweep",
            "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "grid": str(grid),
            "axes": [dataclasses.asdict(a) for a in axes],
            "samples": samples,
            "seed": seed,
            "points": len(points),
            "sessions": [dataclasses.asdict(r) for r in refs],
            "schemes": ids,
            "base_config": config_to_dict(base),
            "base_config_hash": config_hash(base),
            "cluster": cluster,
            "tasks": {
                "total": len({t.key for t in tasks}),
                "computed": stats.computed,
                "reused": stats.reused,
                "failed": stats.failed,
            },
            "timings_s": {
                **{k: round(v, 6) for k, v in phases.items()},
                "scatter": round(stats.scatter_s, 6),
                "tasks_wall": round(stats.wall_s, 6),
                "client_per_task": round(stats.client_s / stats.computed, 6)
                if stats.computed
                else None,
                "total": round(time.perf_counter() - t0, 6),
                "task_mean": round(float(np.mean(stats.task_times_s)), 6)
                if stats.task_times_s
                else None,
            },
        },
        out_dir / "sweep.json",
    )
    return SweepOutcome(out_dir, len(points), len(refs), ids, stats, pareto.num_rows, report_path)


def best_points(
    agg: Sequence[Mapping[str, Any]], metric: str = "rms_error_pa"
) -> dict[str, dict[str, Any]]:
    """Per scheme, the aggregated row of the point with the lowest ``metric`` (base excluded)."""
    best: dict[str, dict[str, Any]] = {}
    for row in agg:
        if row["point"] == BASE_POINT or not math.isfinite(row[metric]):
            continue
        cur = best.get(row["scheme"])
        if cur is None or (row[metric], row["point"]) < (cur[metric], cur["point"]):
            best[row["scheme"]] = dict(row)
    return best
