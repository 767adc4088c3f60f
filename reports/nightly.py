"""The nightly run: every new session of a folder, metrics into a history, trends, regressions.

:func:`run_nightly` runs each session of ``sessions_dir`` that the history does not hold yet
for this configuration (one dask task per session, on a LocalCluster or a cluster reached by
address; each session in its own child process of the worker), appends its per-turn
metrics to a DuckDB history (``history.duckdb``), writes a report page per session and an index
page with the trends over nights, and flags regressions: a metric of a scheme on a turn worse,
this night, than its median over the previous ``regression_window`` nights by more than
``regression_margin`` (relative) and the absolute floor of its unit.

History tables (DuckDB)::

    sessions  (session_sha, config_hash) primary key; night, name, path, created_utc,
              n_turns, report, best (the session's best scheme)
    metrics   (session_sha, config_hash, scheme, occurrence) primary key; night, name,
              turn_id, lap, direction, t_entry, s_apex and every metric of reports.metrics
    failures  (night, session_sha, config_hash) primary key; name, path, error
    corners   (track, turn_id) primary key; direction, s_ref: the corner reference of each
              track (:func:`track_key`); every session's turn ids are matched against it
              (:func:`reports.turns.match_corners`), so a corner keeps its id across sessions
              even when a session misses a corner

Inserting with ``INSERT OR IGNORE`` on those keys makes a rerun add nothing twice; a session
is not run again once the history holds it for the same configuration hash.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import multiprocessing
import os
import traceback
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa

from importers import file_sha256, load_session
from replay.atomic import write_text
from replay.cluster import FINAL_STATES, LOCAL, open_client, worker_count
from replay.config import RunConfig, config_hash
from replay.errors import AsreplayError, ClusterError, InputError, OutputError
from replay.isolation import TaskOutcome, call_isolated, time_limit_s
from replay.pipeline import run_results
from replay.progress import Progress, ensure
from replay.results import write_run
from reports import html_blocks as H
from reports.analysis import rank_schemes
from reports.html import run_metrics, write_session_report
from reports.metrics import COLUMNS, MetricsConfig, metrics_schema
from reports.turns import match_corners

SESSION_SUFFIXES = (".mcap", ".parquet", ".arrow", ".feather", ".csv", ".mat", ".mf4", ".mdf")
"""File suffixes treated as sessions (anything else in the folder is ignored)."""

HIGHER_IS_BETTER = frozenset({"corr_total", "corr_at_lag"})

_METRIC_COLS = [n for n in COLUMNS if n not in ("scheme",)]


@dataclass(frozen=True)
class Regression:
    """One metric of one scheme on one turn, worse than its trailing median."""

    scheme: str
    turn_id: str
    metric: str
    value: float
    reference: float
    nights: int

    @property
    def change(self) -> float:
        """Relative change against the reference (positive = worse)."""
        if self.reference == 0 or not math.isfinite(self.reference):
            return math.inf
        sign = -1.0 if self.metric in HIGHER_IS_BETTER else 1.0
        return sign * (self.value - self.reference) / abs(self.reference)


@dataclass
class SessionOutcome:
    """What happened to one session file this night."""

    path: Path
    name: str
    status: str  # "ran", "known" (already in the history), "failed"
    sha256: str = ""
    error: str = ""
    n_turns: int = 0
    report: Path | None = None
    best: str = ""


@dataclass
class NightlyOutcome:
    """The night's result; ``exit_code`` is 0 when clean, 1 on any regression or failure."""

    night: str
    config_hash: str
    out_dir: Path
    history: Path
    index: Path
    sessions: list[SessionOutcome] = field(default_factory=list)
    regressions: list[Regression] = field(default_factory=list)

    @property
    def failures(self) -> list[SessionOutcome]:
        return [s for s in self.sessions if s.status == "failed"]

    @property
    def exit_code(self) -> int:
        return 1 if self.failures or self.regressions else 0

    def render(self, max_regressions: int = 10) -> str:
        """A plain-text summary for the terminal (the CLI prints it)."""
        ran = sum(s.status == "ran" for s in self.sessions)
        known = sum(s.status == "known" for s in self.sessions)
        lines = [
            f"night {self.night}: {ran} session(s) run, {known} already in the history, "
            f"{len(self.failures)} failed, {len(self.regressions)} regression(s)"
        ]
        for s in self.failures:
            lines.append(f"  FAILED {s.path}: {s.error}")
        worst = sorted(self.regressions, key=lambda r: (-r.change, r.scheme, r.turn_id))
        for r in worst[:max_regressions]:
            change = f"{100 * r.change:+.0f} %" if math.isfinite(r.change) else "new"
            lines.append(
                f"  REGRESSION {r.scheme} {r.turn_id} {r.metric}: {r.value:.4g} vs trailing "
                f"median {r.reference:.4g} ({change})"
            )
        if len(worst) > max_regressions:
            lines.append(f"  … and {len(worst) - max_regressions} more (see the index page)")
        lines.append(f"index   {self.index}")
        lines.append(f"history {self.history}")
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# history store


def _sql_type(t: pa.DataType) -> str:
    if pa.types.is_integer(t):
        return "BIGINT"
    if pa.types.is_floating(t):
        return "DOUBLE"
    return "VARCHAR"


def open_history(path: Path) -> duckdb.DuckDBPyConnection:
    """Open (creating if needed) the DuckDB history at ``path``.

    Parameters
    ----------
    path : Path
        The DuckDB file (its folder is created).

    Returns
    -------
    duckdb.DuckDBPyConnection
        With the history's tables created if absent.

    Raises
    ------
    OutputError
        The file cannot be opened or is not a history (a damaged file: move it aside).
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        con = duckdb.connect(str(path))
    except (OSError, duckdb.Error) as exc:
        raise OutputError(
            f"cannot open the nightly history {path}: {_first_line(exc)} (a damaged or "
            "truncated history: move it aside and the next night starts a new one)"
        ) from None
    try:
        _create_tables(con)
    except duckdb.Error as exc:
        con.close()
        raise OutputError(
            f"the nightly history {path} is damaged: {_first_line(exc)} (move it aside and the "
            "next night starts a new one)"
        ) from None
    return con


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _create_tables(con: duckdb.DuckDBPyConnection) -> None:
    schema = metrics_schema()
    metric_cols = ", ".join(
        f'"{f.name}" {_sql_type(f.type)}'
        for f in schema
        if f.name
        not in ("turn_id", "occurrence", "lap", "direction", "t_entry", "s_apex", "scheme")
        and f.name in COLUMNS
    )
    con.execute(
        "CREATE TABLE IF NOT EXISTS sessions (session_sha VARCHAR, config_hash VARCHAR, "
        "night VARCHAR, name VARCHAR, path VARCHAR, created_utc VARCHAR, n_turns BIGINT, "
        "report VARCHAR, best VARCHAR, PRIMARY KEY (session_sha, config_hash))"
    )
    con.execute(
        "CREATE TABLE IF NOT EXISTS metrics (session_sha VARCHAR, config_hash VARCHAR, "
        "scheme VARCHAR, occurrence BIGINT, night VARCHAR, name VARCHAR, turn_id VARCHAR, "
        f"lap BIGINT, direction VARCHAR, t_entry DOUBLE, s_apex DOUBLE, {metric_cols}, "
        "PRIMARY KEY (session_sha, config_hash, scheme, occurrence))"
    )
    con.execute(
        "CREATE TABLE IF NOT EXISTS corners (track VARCHAR, turn_id VARCHAR, direction VARCHAR, "
        "s_ref DOUBLE, PRIMARY KEY (track, turn_id))"
    )
    con.execute(
        "CREATE TABLE IF NOT EXISTS failures (night VARCHAR, session_sha VARCHAR, "
        "config_hash VARCHAR, name VARCHAR, path VARCHAR, error VARCHAR, "
        "PRIMARY KEY (night, session_sha, config_hash))"
    )


def _known(con: duckdb.DuckDBPyConnection, config_hash: str) -> set[str]:
    rows = con.execute("SELECT session_sha FROM sessions WHERE config_hash = ?", [config_hash])
    return {r[0] for r in rows.fetchall()}


def _store(
    con: duckdb.DuckDBPyConnection,
    night: str,
    config_hash: str,
    outcome: SessionOutcome,
    metrics: pa.Table,
    created: str,
) -> None:
    n = metrics.num_rows
    extra = pa.table(
        {
            "session_sha": [outcome.sha256] * n,
            "config_hash": [config_hash] * n,
            "night": [night] * n,
            "name": [outcome.name] * n,
        }
    )
    keep = ["scheme", "occurrence", "turn_id", "lap", "direction", "t_entry", "s_apex"] + [
        c for c in _METRIC_COLS if c in metrics.column_names
    ]
    rows = pa.Table.from_arrays(
        extra.columns + [metrics.column(c) for c in keep], names=extra.column_names + keep
    )
    cols = ", ".join(f'"{c}"' for c in rows.column_names)
    con.execute("BEGIN TRANSACTION")
    try:
        con.register("new_metrics", rows)
        con.execute(f"INSERT OR IGNORE INTO metrics ({cols}) SELECT {cols} FROM new_metrics")
        con.unregister("new_metrics")
        con.execute(
            "INSERT OR IGNORE INTO sessions VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                outcome.sha256,
                config_hash,
                night,
                outcome.name,
                str(outcome.path),
                created,
                outcome.n_turns,
                str(outcome.report) if outcome.report else None,
                outcome.best or None,
            ],
        )
        con.execute("COMMIT")
    except BaseException:
        con.execute("ROLLBACK")
        raise


# ---------------------------------------------------------------------------------------------
# one session (runs in a worker process)


def _session_name(path: Path, sha: str) -> str:
    return f"{path.stem}-{sha[:8]}"


def track_key(session: Any) -> str | None:
    """Which corner reference a session's turn ids are matched against (None: no matching).

    The session metadata's ``track`` when it has one, else its lap length class (the largest
    lap distance rounded to 100 m, for sessions with lap distance); sessions of different keys
    never share corner ids.

    Parameters
    ----------
    session : Session
        A canonical session.

    Returns
    -------
    str or None
        The key, or None without track and lap distance.
    """
    meta = session.metadata or {}
    if isinstance(meta.get("track"), str) and meta["track"]:
        return str(meta["track"])
    if session.has("chassis_distance"):
        d = session.column("chassis_distance")
        return f"lap~{round(float(np.max(d)), -2):.0f}m"
    return None


def _run_one(
    path: str,
    sha: str,
    out_dir: str,
    config: Any,
    corners: dict[str, list[dict[str, Any]]] | None = None,
) -> dict[str, Any]:
    """Import, run, report one session; never raises (a failure is returned as text).

    The turn ids are matched against ``corners`` (the history's reference for the session's
    track) before the run folder and the page are written, so they agree with the history.
    """
    p = Path(path)
    name = _session_name(p, sha)
    try:
        s = config.session
        with warnings.catch_warnings():
            # in a worker they would reach nobody; the metadata keeps them and they go back
            # with the result, as notices of the caller's progress
            warnings.simplefilter("ignore", UserWarning)
            session = load_session(
                p,
                mapping=s.mapping or None,
                rate_hz=s.rate_hz,
                time_source=s.time_source,
                recover=s.recover,
                allow_gaps=s.allow_gaps,
                max_gap_s=s.max_gap_s,
                accept=s.accept,
                dbc=s.dbc or None,
            )
        results = run_results(session, config)
        track = track_key(session)
        if track is not None and results.turns is not None and results.turns.num_rows:
            results.turns, _ = match_corners(
                results.turns, (corners or {}).get(track, []), config.turns.match_tolerance_m
            )
        results.run_info["track_key"] = track
        results.run_info["input"] = {"path": str(p), "sha256": sha, "mapping": s.mapping or None}
        results.run_info["created_utc"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        results.refresh_typed()
        runs = Path(out_dir) / "runs"
        write_run(results, runs / name, inputs=[p])
        report = write_session_report(results, Path(out_dir) / "sessions" / f"{name}.html")
        metrics, mcfg = run_metrics(results)
        ranking = rank_schemes(results, metrics, mcfg)
        return {
            "ok": True,
            "track": track,
            "metrics": metrics,
            "report": str(report),
            "n_turns": int(len(set(metrics.column("occurrence").to_pylist())))
            if metrics.num_rows
            else 0,
            "best": ranking[0]["scheme"] if ranking and ranking[0].get("rank") == 1 else "",
            "warnings": [str(w) for w in session.metadata.get("warnings") or []],
        }
    except AsreplayError as exc:
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
    except Exception as exc:  # an unexpected bug must not stop the other sessions either
        tb = traceback.format_exception_only(type(exc), exc)
        return {"ok": False, "error": "unexpected " + "".join(tb).strip()}


def _session_time_limit(path: Path) -> float:
    """Wall time a session may take [s]: 30 min plus 10 s per MB (an hour at 1 kHz takes a
    minute); a damaged log that makes a reader loop is stopped, not waited for all night."""
    try:
        size = path.stat().st_size
    except OSError:
        size = 0
    return time_limit_s(size, 1800.0, 10.0)


def session_result(task: TaskOutcome) -> dict[str, Any]:
    """The result of :func:`_run_one` as its isolated process ended.

    A process killed by a signal (a native library crashing on a damaged log) is a failed
    session whose error names the signal; the other sessions are not affected.

    Parameters
    ----------
    task : TaskOutcome
        The outcome of the session's child process (:func:`replay.isolation.run_isolated`).

    Returns
    -------
    dict
        The session's result, or ``{"ok": False, "error": ...}`` naming the time limit, the
        crash (signal or exit code) or the exception.
    """
    if task.ok:
        return dict(task.value)
    if task.timed_out:
        return {
            "ok": False,
            "error": f"stopped: {task.error} (a damaged log can make a reader loop)",
        }
    if task.signal_name is not None or task.exit_code is not None:
        return {
            "ok": False,
            "error": f"crashed: {task.error} while importing or running it (a native library "
            "crashed, most likely on a damaged file; the other sessions went on)",
        }
    return {"ok": False, "error": f"worker failed: {task.error}"}


WORKER_DAEMON_FIX = (
    "start the dask workers with DASK_DISTRIBUTED__WORKER__DAEMON=False in their environment "
    "(or `dask worker --no-nanny`)"
)
"""How to let a dask worker start the child process a session runs in (README: nightly)."""


def _worker_can_isolate() -> bool:
    """Whether this process may start child processes (a nanny's worker is daemonic by default,
    and multiprocessing refuses children to a daemonic process)."""
    return not multiprocessing.current_process().daemon


def run_session_task(
    path: str,
    sha: str,
    out_dir: str,
    config: Any,
    corners: dict[str, list[dict[str, Any]]] | None,
    time_limit: float,
) -> dict[str, Any]:
    """One session of the night, as a dask task: :func:`_run_one` in a child process.

    The child (:func:`replay.isolation.call_isolated`) is what keeps a reader crashing on a
    damaged log (a signal) or looping past ``time_limit`` from taking the worker, and the
    sessions queued on it, down with it.

    Parameters
    ----------
    path : str
        The session log, as the worker sees it (a path every worker shares).
    sha : str
        Its SHA-256 (hex), computed by the caller.
    out_dir : str
        The nightly's output folder (``runs/`` and ``sessions/`` are written there).
    config : RunConfig
        The night's configuration.
    corners : dict, optional
        The history's corner reference per track key, as it is when the task is submitted.
    time_limit : float
        Wall time [s] after which the child is stopped.

    Returns
    -------
    dict
        :func:`_run_one`'s result; never raises: a failure is ``{"ok": False, "error": ...}``
        (see :func:`session_result`).
    """
    if not _worker_can_isolate():
        return {
            "ok": False,
            "error": "the dask worker is a daemonic process and cannot start the child process "
            f"a session runs in: {WORKER_DAEMON_FIX}",
        }
    if not Path(path).is_file():
        return {
            "ok": False,
            "error": f"the dask worker cannot read {path}: on a cluster, the sessions folder and "
            "the output folder must be on a file system the workers share, at the same path",
        }
    return session_result(
        call_isolated(_run_one, path, sha, out_dir, config, corners, timeout_s=time_limit)
    )


def _lost_worker_result(exc: BaseException | None, status: str) -> dict[str, Any]:
    """A session whose task did not return: its worker died (killed, out of memory) each time
    dask ran it, or the cluster lost it."""
    text = f"{type(exc).__name__}: {exc}" if exc is not None else f"task {status}"
    return {
        "ok": False,
        "error": f"crashed: the dask worker running it died ({text}); the other sessions went on",
    }


def _check_workers_can_isolate(client: Any, cluster: str) -> None:
    """Refuse, before anything runs, a cluster whose workers cannot start child processes."""
    answers = client.run(_worker_can_isolate)
    daemonic = sorted(addr for addr, ok in answers.items() if not ok)
    if daemonic:
        raise ClusterError(
            f"--cluster {cluster}: the dask worker(s) {', '.join(daemonic)} are daemonic "
            f"processes, which cannot start the child process each session runs in: "
            f"{WORKER_DAEMON_FIX}"
        )


# ---------------------------------------------------------------------------------------------
# regressions and trends


def _night_values(
    con: duckdb.DuckDBPyConnection, metrics_list: Sequence[str]
) -> dict[tuple[str, str, str], dict[str, float]]:
    """(scheme, turn_id, metric) -> {night: mean over that night's sessions and laps}."""
    out: dict[tuple[str, str, str], dict[str, float]] = {}
    for metric in metrics_list:
        rows = con.execute(
            f'SELECT scheme, turn_id, night, avg("{metric}") FROM metrics '
            f'WHERE "{metric}" IS NOT NULL AND isfinite("{metric}") '
            "GROUP BY scheme, turn_id, night"
        ).fetchall()
        for scheme, turn_id, night, value in rows:
            out.setdefault((scheme, turn_id, metric), {})[night] = float(value)
    return out


def _floor(metric: str, config: MetricsConfig) -> float:
    unit = COLUMNS[metric][0]
    if unit == "Pa":
        return config.regression_min_abs_pa
    if unit == "s":
        return config.regression_min_abs_s
    return 0.0


def find_regressions(
    con: duckdb.DuckDBPyConnection, night: str, config: MetricsConfig
) -> list[Regression]:
    """Every (scheme, turn, metric) of ``night`` worse than its trailing median.

    The reference is the median of the per-night means over the ``regression_window`` nights
    before ``night`` (nights sort as text: ISO dates). A value is a regression when it is worse
    than the reference by more than ``regression_margin`` times the reference's magnitude and by
    more than the unit's absolute floor (``regression_min_abs_pa``, ``regression_min_abs_s``).

    Parameters
    ----------
    con : duckdb.DuckDBPyConnection
        The history (:func:`open_history`).
    night : str
        The night checked (``YYYY-MM-DD``).
    config : MetricsConfig
        ``regression_window``, ``regression_margin`` [1] and the absolute floors.

    Returns
    -------
    list of Regression
        Scheme, turn, metric, value, reference and the number of nights behind it.
    """
    found = []
    values = _night_values(con, config.regression_metrics)
    for (scheme, turn_id, metric), by_night in sorted(values.items()):
        if night not in by_night:
            continue
        prev = sorted(n for n in by_night if n < night)[-config.regression_window :]
        if not prev:
            continue
        ref = float(np.median([by_night[n] for n in prev]))
        value = by_night[night]
        worse = (ref - value) if metric in HIGHER_IS_BETTER else (value - ref)
        if worse > config.regression_margin * abs(ref) and worse > _floor(metric, config):
            found.append(Regression(scheme, turn_id, metric, value, ref, len(prev)))
    return found


# ---------------------------------------------------------------------------------------------
# the index page


def _index_html(
    con: duckdb.DuckDBPyConnection, outcome: NightlyOutcome, config: MetricsConfig
) -> str:
    nights = [
        r[0] for r in con.execute("SELECT DISTINCT night FROM metrics ORDER BY night").fetchall()
    ]
    if outcome.night not in nights:
        nights.append(outcome.night)
        nights.sort()
    per_night = con.execute(
        "SELECT night, count(*), sum(n_turns) FROM sessions GROUP BY night ORDER BY night"
    ).fetchall()
    failed = dict(con.execute("SELECT night, count(*) FROM failures GROUP BY night").fetchall())
    # regressions of every night (so the trend table shows where they started)
    reg_by_night = {n: len(find_regressions(con, n, config)) for n in nights}

    body = []
    state = (
        '<span class="badge ok">clean</span>'
        if outcome.exit_code == 0
        else f'<span class="badge bad">{len(outcome.regressions)} regression(s), '
        f"{len(outcome.failures)} failure(s)</span>"
    )
    body.append(
        f"<section><h2>Night {H.escape(outcome.night)} {state}</h2>"
        f'<p class="note">configuration {H.escape(outcome.config_hash[:12])}; history '
        f"{H.escape(outcome.history.name)}; a regression is a metric worse than its median over "
        f"the previous {config.regression_window} night(s) by more than "
        f"{100 * config.regression_margin:.0f} % and {config.regression_min_abs_pa:.0f} Pa / "
        f"{config.regression_min_abs_s:.2f} s; metrics checked: "
        f"{H.escape(', '.join(config.regression_metrics))}.</p></section>"
    )
    rows = []
    attrs = []
    for s in outcome.sessions:
        link = (
            f'<a href="{H.escape(os.path.relpath(s.report, outcome.out_dir))}">report</a>'
            if s.report
            else "–"
        )
        rows.append(
            (
                H.escape(s.name),
                H.escape(s.status),
                str(s.n_turns) if s.status != "failed" else "–",
                H.escape(s.best or "–"),
                link,
                f'<td class="wrap">{H.escape(s.error)}</td>',
            )
        )
        attrs.append(' class="failed"' if s.status == "failed" else "")
    body.append(
        '<section id="sessions"><h2>Sessions of this night</h2>'
        + H.table(
            ["session", "status", "turns", "best scheme", "page", "error"],
            rows,
            left=2,
            row_attrs=attrs,
        )
        + '<p class="note">status: ran (new tonight), known (already in the history for this '
        "configuration: not run again), failed (the others went on).</p></section>"
    )
    reg_rows = []
    for r in sorted(outcome.regressions, key=lambda r: (-r.change, r.scheme, r.turn_id)):
        unit = COLUMNS[r.metric][0]
        scale, shown = (1e-3, "kPa") if unit == "Pa" else (1.0, unit)
        reg_rows.append(
            (
                f"{H.swatch(H.color_of(r.scheme))}{H.escape(r.scheme)}",
                H.escape(r.turn_id),
                H.escape(r.metric),
                f"{H.fmt(r.value, scale)} {shown}",
                f"{H.fmt(r.reference, scale)} {shown}",
                f'<td class="worse">{100 * r.change:+.0f} %</td>'
                if math.isfinite(r.change)
                else '<td class="worse">new (was 0)</td>',
                str(r.nights),
            )
        )
    counts: dict[str, int] = {}
    for r in outcome.regressions:
        counts[r.scheme] = counts.get(r.scheme, 0) + 1
    per_scheme = ", ".join(
        f"{H.escape(k)} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1])
    )
    body.append(
        '<section id="regressions"><h2>Regressions</h2>'
        + (f'<p class="note">per scheme: {per_scheme}; worst first.</p>' if counts else "")
        + (
            H.table(
                ["scheme", "turn", "metric", "tonight", "trailing median", "change", "nights"],
                reg_rows,
                left=3,
            )
            if reg_rows
            else '<p class="note">None.</p>'
        )
        + "</section>"
    )
    sess_by_night = {n: (c, t) for n, c, t in per_night}
    night_rows = [
        (
            H.escape(n),
            str(sess_by_night.get(n, (0, 0))[0]),
            str(sess_by_night.get(n, (0, 0))[1] or 0),
            str(failed.get(n, 0)),
            f'<td class="{"worse" if reg_by_night.get(n) else ""}">{reg_by_night.get(n, 0)}</td>',
        )
        for n in nights
    ]
    body.append(
        '<section id="nights"><h2>Nights</h2>'
        + H.table(["night", "sessions", "turns", "failed", "regressions"], night_rows)
    )
    # trends: per scheme, the night's mean of each checked metric over all turns
    plots = []
    for metric in config.regression_metrics:
        rows_m = con.execute(
            f'SELECT scheme, night, avg("{metric}") FROM metrics WHERE "{metric}" IS NOT NULL '
            f'AND isfinite("{metric}") GROUP BY scheme, night ORDER BY scheme, night'
        ).fetchall()
        by_scheme: dict[str, dict[str, float]] = {}
        for scheme, n, v in rows_m:
            by_scheme.setdefault(scheme, {})[n] = float(v)
        if not by_scheme:
            continue
        unit = COLUMNS[metric][0]
        scale, shown = (1e-3, "kPa") if unit == "Pa" else (1.0, unit)
        plots.append(
            {
                "id": f"trend-{metric}",
                "title": f"{metric}: mean over turns, per night",
                "ylabel": shown,
                "xlabel": "night",
                "group": "trend",
                "shade": False,
                "categories": nights,
                "height": 240,
                "x": list(range(len(nights))),
                "series": [
                    {
                        "label": scheme,
                        "color": H.color_of(scheme),
                        "width": 1.8,
                        "points": True,
                        "y": [(round(vals[n] * scale, 4) if n in vals else None) for n in nights],
                    }
                    for scheme, vals in sorted(by_scheme.items())
                ],
            }
        )
    body.append(
        '<h3>Trends</h3><div class="grid2">'
        + "".join(f'<div class="plot" id="{p["id"]}"></div>' for p in plots)
        + "</div></section>"
    )
    data = {"plots": plots, "turns": [], "map": None, "t_range": [0, max(len(nights) - 1, 1)]}
    return H.page("asreplay nightly", f"night {outcome.night}", "".join(body), data)


# ---------------------------------------------------------------------------------------------
# the night


def find_sessions(sessions_dir: Path, exclude: Sequence[Path] = ()) -> list[Path]:
    """Session files under ``sessions_dir`` (recursively, hidden files skipped), sorted.

    Nothing under ``exclude`` (the nightly's own output folder, when it is inside the sessions
    folder) nor inside an asreplay run folder (one holding ``run.json``) is a session.

    Parameters
    ----------
    sessions_dir : Path
        The folder searched.
    exclude : sequence of Path
        Folders left out (with everything under them).

    Returns
    -------
    list of Path
        The session files (:data:`SESSION_SUFFIXES`).
    """
    if not sessions_dir.is_dir():
        raise InputError(f"{sessions_dir}: not a folder of sessions")
    skip = [Path(e).resolve() for e in exclude]
    out = []
    for p in sessions_dir.rglob("*"):
        if not (p.is_file() and p.suffix.lower() in SESSION_SUFFIXES):
            continue
        rel = p.relative_to(sessions_dir)
        if any(part.startswith(".") for part in rel.parts):
            continue
        if any(p.resolve().is_relative_to(e) for e in skip):
            continue
        parents = [sessions_dir.joinpath(*rel.parts[:k]) for k in range(1, len(rel.parts))]
        if any((d / "run.json").is_file() for d in parents):
            continue
        out.append(p)
    return sorted(out)


def run_nightly(
    sessions_dir: str | Path,
    out_dir: str | Path,
    history: str | Path | None = None,
    config: Any | None = None,
    jobs: int | None = None,
    progress: Progress | None = None,
    *,
    night: str | None = None,
    cluster: str = LOCAL,
    workers: int | None = None,
) -> NightlyOutcome:
    """Run every new session of ``sessions_dir``; update the history, the pages, the verdict.

    Parameters
    ----------
    sessions_dir : folder of session logs (see :data:`SESSION_SUFFIXES`), searched recursively
    out_dir : where ``index.html``, ``sessions/<name>.html`` and ``runs/<name>/`` go
    history : the DuckDB history file (default ``out_dir/history.duckdb``)
    config : a ``replay.config.RunConfig`` (default: the defaults); its ``metrics`` table holds
        the regression thresholds
    jobs : the former name of ``workers`` (kept for scripts); ``workers`` wins when both given
    progress : receives one stage advanced per session, and a notice per failure
    night : the night's label (default: today's UTC date, ``YYYY-MM-DD``); nights sort as text
    cluster : where the sessions run (:func:`replay.cluster.open_client`): ``"local"`` starts a
        LocalCluster of ``workers`` single-threaded processes (default: the cores, at most one
        per new session), anything else is a dask scheduler's address. One task per session;
        on the worker each session runs in its own child process
        (:func:`run_session_task`), so that a reader crashing on a damaged log (a signal) or
        looping past its time limit fails that session only. On a cluster, the sessions and
        ``out_dir`` must be on a file system the workers share, at the same paths.
    workers : local worker processes (ignored with a scheduler address)

    Returns
    -------
    NightlyOutcome
        ``exit_code`` 1 when a session failed or a regression was found, else 0.

    Raises
    ------
    ClusterError
        No scheduler at ``cluster``, or its workers cannot start child processes.
    """
    sessions_dir, out_dir = Path(sessions_dir), Path(out_dir)
    config = config if config is not None else RunConfig()
    cfg_hash = config_hash(config)
    night = night or _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d")
    history_path = Path(history) if history is not None else out_dir / "history.duckdb"
    prog = ensure(progress)
    # only what the nightly itself writes is excluded: with -o the sessions folder (or its
    # parent) every session would otherwise be "inside the output folder"
    files = find_sessions(sessions_dir, exclude=[out_dir / "runs"])

    outcome = NightlyOutcome(
        night=night,
        config_hash=cfg_hash,
        out_dir=out_dir,
        history=history_path,
        index=out_dir / "index.html",
    )
    con = open_history(history_path)
    try:
        known = _known(con, cfg_hash)
        todo: list[SessionOutcome] = []
        for p in files:
            try:
                sha = file_sha256(p)
            except (OSError, AsreplayError) as exc:
                outcome.sessions.append(
                    SessionOutcome(p, p.stem, "failed", error=f"cannot read: {exc}")
                )
                continue
            s = SessionOutcome(p, _session_name(p, sha), "known" if sha in known else "ran", sha)
            if s.status == "known":
                row = con.execute(
                    "SELECT n_turns, report, best FROM sessions "
                    "WHERE session_sha = ? AND config_hash = ?",
                    [sha, cfg_hash],
                ).fetchone()
                if row:
                    s.n_turns = int(row[0] or 0)
                    s.report = Path(row[1]) if row[1] else None
                    s.best = str(row[2] or "")
            else:
                todo.append(s)
            outcome.sessions.append(s)

        corners: dict[str, list[dict[str, Any]]] = {}
        for track, tid, direction, s_ref in con.execute(
            "SELECT track, turn_id, direction, s_ref FROM corners ORDER BY track, s_ref"
        ).fetchall():
            corners.setdefault(track, []).append(
                {"turn_id": tid, "direction": direction, "s_ref": s_ref}
            )
        tolerance = config.turns.match_tolerance_m

        with prog.stage(f"nightly {night}: {len(todo)} new session(s)", total=len(todo)) as bar:

            def finish(s: SessionOutcome, result: dict[str, Any]) -> None:
                _finish(con, night, cfg_hash, s, result, prog, corners, tolerance)
                bar.advance(1)

            if todo:
                _run_on_dask(
                    todo,
                    out_dir,
                    config,
                    corners,
                    cluster,
                    workers if workers is not None else jobs,
                    finish,
                )
        outcome.regressions = find_regressions(con, night, config.metrics)
        text = _index_html(con, outcome, config.metrics)
    except duckdb.Error as exc:  # a truncated or damaged history shows only once it is read
        raise OutputError(
            f"the nightly history {history_path} is damaged: {_first_line(exc)} (move it aside "
            "and the next night starts a new one)"
        ) from None
    finally:
        con.close()
    write_text(outcome.index, text)
    summary = {
        "night": night,
        "config_hash": cfg_hash,
        "exit_code": outcome.exit_code,
        "sessions": [
            {"name": s.name, "status": s.status, "error": s.error, "path": str(s.path)}
            for s in outcome.sessions
        ],
        "regressions": [
            {
                "scheme": r.scheme,
                "turn_id": r.turn_id,
                "metric": r.metric,
                "value": r.value,
                "reference": r.reference,
            }
            for r in outcome.regressions
        ],
    }
    write_text(out_dir / "nightly.json", json.dumps(summary, indent=2) + "\n")
    return outcome


def _local_workers(workers: int | None, sessions: int) -> int:
    """LocalCluster size: ``workers``, else the cores; never more than the sessions to run."""
    if workers is not None:
        return workers  # open_client refuses a value below 1
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, sessions))


def _run_on_dask(
    todo: Sequence[SessionOutcome],
    out_dir: Path,
    config: Any,
    corners: dict[str, list[dict[str, Any]]],
    cluster: str,
    workers: int | None,
    on_result: Callable[[SessionOutcome, dict[str, Any]], None],
) -> None:
    """One dask task per session of ``todo``; ``on_result`` in this process as each ends.

    No retries: a session's own failure is its result, and a task whose worker died is retried
    by dask itself (``distributed.scheduler.allowed-failures``) before it is a failure here.
    Interrupted (Ctrl-C), the tasks still queued are cancelled; what was stored stays.
    """
    from distributed import as_completed

    n = _local_workers(workers, len(todo)) if cluster == LOCAL else workers
    with open_client(cluster, n, worker_children=True) as client:
        if cluster != LOCAL:
            _check_workers_can_isolate(client, cluster)
        queue = list(todo)[::-1]
        futures: dict[Any, SessionOutcome] = {}

        def submit_next() -> Any:
            s = queue.pop()
            fut = client.submit(
                run_session_task,
                str(s.path),
                s.sha256,
                str(out_dir),
                config,
                # as it is now: the sessions finished before this one may have added corners
                {track: list(refs) for track, refs in corners.items()},
                _session_time_limit(s.path),
                key=f"asreplay-nightly-{s.sha256[:16]}-{len(todo) - len(queue)}",
                pure=False,
            )
            futures[fut] = s
            return fut

        # as many at once as the cluster runs, the next one submitted as one ends: each session
        # is matched against the corner reference of the sessions stored before it starts
        running = as_completed(
            [submit_next() for _ in range(min(worker_count(client), len(queue)))]
        )
        try:
            for fut in running:
                if fut.status not in FINAL_STATES:
                    # its worker was lost after it finished, before the result was fetched:
                    # dask runs it again
                    running.add(fut)
                    continue
                s = futures.pop(fut)
                if fut.status == "finished":
                    result = fut.result()
                else:
                    error = fut.exception() if fut.status == "error" else None
                    result = _lost_worker_result(error, fut.status)
                fut.release()
                on_result(s, result)
                if queue:
                    running.add(submit_next())
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _finish(
    con: duckdb.DuckDBPyConnection,
    night: str,
    cfg_hash: str,
    s: SessionOutcome,
    result: dict[str, Any],
    prog: Progress,
    corners: dict[str, list[dict[str, Any]]],
    tolerance: float,
) -> None:
    if not result.get("ok"):
        s.status = "failed"
        s.error = str(result.get("error", "unknown error"))
        con.execute(
            "INSERT OR IGNORE INTO failures VALUES (?, ?, ?, ?, ?, ?)",
            [night, s.sha256, cfg_hash, s.name, str(s.path), s.error],
        )
        prog.notice(f"{s.path.name}: {s.error}")
        return
    for text in result.get("warnings") or []:
        prog.notice(f"{s.path.name}: {text}")
    s.report = Path(result["report"])
    s.n_turns = int(result["n_turns"])
    s.best = str(result.get("best", ""))
    created = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    metrics = result["metrics"]
    track = result.get("track")
    if track is not None and metrics.num_rows:
        # again, against the reference as it is now: a session finished earlier tonight may
        # have added corners (a no-op when the worker already matched them)
        metrics, added = match_corners(metrics, corners.get(track, []), tolerance)
        for c in added:
            con.execute(
                "INSERT OR IGNORE INTO corners VALUES (?, ?, ?, ?)",
                [track, c["turn_id"], c["direction"], c["s_ref"]],
            )
            corners.setdefault(track, []).append(c)
    _store(con, night, cfg_hash, s, metrics, created)
