"""The run pipeline: import -> models per world -> every scheme (evaluated) -> turns -> metrics -> write.

:func:`run_results` does the computing in memory (no file IO: tests, nightly);
:func:`run_session` imports a log, runs it and writes the run folder atomically (a failure at any
stage leaves no partial folder); :func:`ensure_results` reuses a run folder whose input hash,
configuration hash and scheme list match; :func:`run_demo` synthesizes the demo session once and
runs everything on it. :func:`summary_rows` is the per-scheme summary the CLI prints.

The library draws nothing: progress goes through a :class:`replay.progress.Progress` (the CLI
passes ``replay.ui.TerminalUI``, which draws a rich bar per stage on a terminal).
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import shlex
import sys
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from importers import file_sha256, load_session
from importers.load import is_session_source
from importers.schema import Session
from replay.config import RunConfig, config_hash, config_to_dict
from replay.errors import InputError
from replay.progress import Progress, ensure
from replay.results import (
    RUN_JSON,
    RunResults,
    check_replaceable,
    is_run_dir,
    load_run,
    write_run,
)
from reports.analysis import baseline_rms, scheme_summary, summary_rows
from reports.metrics import conflict_samples, turn_metrics
from reports.seat_checks import (
    headroom_summary,
    scheme_conflict,
    session_conflict_summary,
    session_responses,
)
from reports.turns import session_turns
from schemes.registry import resolve_scheme_ids
from schemes.spec import SchemeInputs, SharedStage, run_spec
from schemes.world_models import compute_models

__all__ = [
    "command_line",
    "compute_shared",
    "ensure_results",
    "file_sha256",
    "import_session",
    "run_demo",
    "run_results",
    "run_scheme",
    "run_session",
    "scheme_inputs",
    "scheme_summary",
    "summary_rows",
    "versions",
]

_PACKAGES = {
    "asreplay": "asreplay",
    "numpy": "numpy",
    "scipy": "scipy",
    "pyarrow": "pyarrow",
    "numba": "numba",
    "rerun": "rerun-sdk",
}


def versions() -> dict[str, str]:
    """Versions of Python, asreplay and the numerical packages a run depends on."""
    out = {"python": platform.python_version()}
    for key, dist in _PACKAGES.items():
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = "not installed"
    return out


def command_line() -> str:
    """The command line of this process, as a shell would take it back (run.json ``command``).

    Returns
    -------
    str
        The program's base name and its arguments, quoted where needed
        (``asreplay run lap.mcap --out runs/lap``).
    """
    return shlex.join([Path(sys.argv[0]).name if sys.argv else "python", *sys.argv[1:]])


def _release_memory() -> None:
    """Hand Arrow's freed blocks back to the OS (mimalloc keeps them otherwise).

    The importer's intermediate tables would otherwise stay resident for the whole run: about
    a quarter of the peak memory of a one-hour session.
    """
    pa.default_memory_pool().release_unused()


def _peak_rss_mb() -> float:
    try:
        import resource
    except ImportError:  # pragma: no cover - not on Windows
        return math.nan
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


class _Timer:
    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self.timings: dict[str, float] = {}
        self.peak_rss_mb: dict[str, float] = {}

    @contextmanager
    def stage(self, key: str, label: str) -> Iterator[None]:
        t0 = time.perf_counter()
        with self.progress.stage(label, total=1) as bar:
            yield
            bar.advance(1)
        self.timings[key] = round(time.perf_counter() - t0, 6)
        _release_memory()
        self.peak_rss_mb[key] = round(_peak_rss_mb(), 1)


def _turns_and_metrics(
    results: RunResults,
    config: RunConfig,
    timer: _Timer,
    conflicts: dict[str, tuple[np.ndarray, np.ndarray]],
) -> pa.Table:
    with timer.stage("turns", "turns"):
        turns = session_turns(results.session, config.turns)
    results.run_info["turn_count"] = int(turns.num_rows)
    with timer.stage("metrics", "metrics"):
        return turn_metrics(results, turns, config.metrics, conflicts=conflicts)


def _seat_check_totals(
    results: RunResults, config: RunConfig, timer: _Timer
) -> tuple[dict[str, dict[str, Any]], dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Session conflict and headroom figures per scheme, and each conflict's samples.

    Each scheme's conflict is computed once: its session totals go to ``summary``, its
    conflicting samples (sparse) to the per-turn metrics.
    """
    models = results.models
    t = models.column("t").to_numpy()
    dt = float((t[-1] - t[0]) / (len(t) - 1)) if len(t) > 1 else 0.0
    figures: dict[str, dict[str, Any]] = {}
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    with timer.stage("seat_checks", "conflict, headroom"):
        for sid, table in results.schemes.items():
            conflict = scheme_conflict(models, table, config.metrics)
            samples[sid] = conflict_samples(conflict)
            figures[sid] = {
                **session_conflict_summary(t, conflict),
                **headroom_summary(table, dt, config.bladder.ceiling_pa, config.metrics),
            }
            del conflict
    return figures, samples


def _seat_check_figures(
    results: RunResults,
    config: RunConfig,
    timer: _Timer,
    figures: dict[str, dict[str, Any]],
) -> None:
    """Session conflict and headroom per scheme (``summary``) and chain responses (``response``).

    Flat numbers in ``summary.<scheme>`` (``conflict_s``, ``headroom_min_pa``, ``cut_pa_s``,
    ``latency_phase_s``...) are what a sweep can rank on like any other figure.
    """
    models = results.models
    summary = results.run_info["summary"]
    summary["platform_only"].update(
        {"conflict_s": 0.0, "conflict_peak_pa": 0.0, "conflict_count": 0}
    )
    for sid in results.schemes:
        summary[sid].update(figures[sid])
    with timer.stage("response", "chain response"):
        response = session_responses(
            models, results.session.column("chassis_ay"), results.schemes, config.metrics
        )
    results.run_info["response"] = response
    for sid in ("platform_only", *results.schemes):
        chain = response.get(sid, {}).get("ay_to_perceived", {})
        summary[sid]["latency_phase_s"] = chain.get("latency_phase_s")
        summary[sid]["latency_xcorr_s"] = chain.get("latency_xcorr_s")


def scheme_inputs(
    session: Session,
    models: pa.Table,
    config: RunConfig,
    shared: dict[str, Any] | None = None,
) -> SchemeInputs:
    """The inputs every scheme of a run gets: the models, the plant, the shared stages.

    Parameters
    ----------
    session : Session
        The canonical session.
    models : pa.Table
        Its world models (:func:`schemes.world_models.compute_models`).
    config : RunConfig
        Gives the bladder and filter parameters.
    shared : dict, optional
        Shared stage results already computed, by stage name.
    """
    return SchemeInputs(
        models=models,
        bladder=config.bladder,
        filters=config.filters,
        shared=dict(shared or {}),
        session=session,
    )


def compute_shared(
    ids: Iterable[str], session: Session, config: RunConfig
) -> tuple[dict[str, Any], list[str]]:
    """Every shared stage the schemes ``ids`` declare, computed once, and its run.json notes.

    Parameters
    ----------
    ids : iterable of str
        The scheme ids of the run.
    session : Session
        The canonical session.
    config : RunConfig
        Gives each stage its own table's parameters (:meth:`RunConfig.stage_params`).

    Returns
    -------
    shared : dict
        Stage name -> result.
    notes : list of str
        What the stages say about this session (:attr:`schemes.spec.SharedStage.notes`).
    """
    shared: dict[str, Any] = {}
    notes: list[str] = []
    stages: dict[str, SharedStage] = {}
    for scheme_id in ids:
        for stage in config.scheme_spec(scheme_id).stages:
            stages.setdefault(stage.name, stage)
    for stage in stages.values():
        params = config.stage_params(stage)
        shared[stage.name] = stage.compute(session, params, config.bladder)
        if stage.notes is not None:
            notes.extend(stage.notes(float(session.rate_hz), params))
    return shared, notes


def run_scheme(
    scheme_id: str,
    session: Session,
    models: pa.Table,
    config: RunConfig | None = None,
    shared: dict[str, Any] | None = None,
) -> pa.Table:
    """One scheme's table: its declaration run on common ground with its own table's parameters.

    Parameters
    ----------
    scheme_id : str
        A scheme the configuration knows (:data:`schemes.registry.SCHEME_IDS` by default).
    session : Session
        The canonical session.
    models : pa.Table
        Its world models.
    config : RunConfig, optional
        Defaults when None.
    shared : dict, optional
        Shared stage results; the ones the scheme declares are computed when absent.

    Returns
    -------
    pa.Table
        The scheme table (:func:`schemes.spec.run_spec`).

    Raises
    ------
    ConfigError
        An unknown scheme id.
    """
    config = config if config is not None else RunConfig()
    spec = config.scheme_spec(scheme_id)
    have = dict(shared or {})
    if any(stage.name not in have for stage in spec.stages):
        computed, _ = compute_shared([scheme_id], session, config)
        have = {**computed, **have}
    inputs = scheme_inputs(session, models, config, have)
    return run_spec(spec, inputs, config.scheme_params(scheme_id))


def _run_schemes(
    ids: list[str],
    session: Session,
    models: pa.Table,
    config: RunConfig,
    timer: _Timer,
    n_threads: int,
    shared: dict[str, Any],
) -> dict[str, pa.Table]:
    """Every scheme; the untimed ones on ``n_threads`` threads (NumPy and numba release the GIL).

    A scheme that measures its own solve times (``SchemeSpec.timed``) runs alone, so that other
    threads do not inflate the solve-time distribution a replay reports against the live seat's
    budget. Each scheme's own wall time is ``timings_s["scheme.<id>"]``; with threads those
    overlap and ``timings_s["schemes"]`` is the stage's wall time.
    """
    out: dict[str, pa.Table] = {}
    parallel = [s for s in ids if not config.scheme_spec(s).timed]
    alone = [s for s in ids if config.scheme_spec(s).timed]

    def one(scheme_id: str) -> tuple[str, pa.Table, float]:
        t0 = time.perf_counter()
        table = run_scheme(scheme_id, session, models, config, shared)
        return scheme_id, table, time.perf_counter() - t0

    if parallel:
        t0 = time.perf_counter()
        label = parallel[0] if len(parallel) == 1 else f"schemes ({len(parallel)})"
        with timer.progress.stage(label, total=len(parallel)) as bar:
            if n_threads > 1 and len(parallel) > 1:
                with ThreadPoolExecutor(max_workers=n_threads) as pool:
                    futures = [pool.submit(one, s) for s in parallel]
                    for fut in as_completed(futures):
                        sid, table, dt = fut.result()
                        out[sid] = table
                        timer.timings[f"scheme.{sid}"] = round(dt, 6)
                        bar.advance(1)
            else:
                for s in parallel:
                    sid, table, dt = one(s)
                    out[sid] = table
                    timer.timings[f"scheme.{sid}"] = round(dt, 6)
                    bar.advance(1)
        timer.timings["schemes"] = round(time.perf_counter() - t0, 6)
        _release_memory()
        timer.peak_rss_mb["schemes"] = round(_peak_rss_mb(), 1)
    for sid in alone:
        with timer.stage(f"scheme.{sid}", sid):
            out[sid] = run_scheme(sid, session, models, config, shared)
    return out


def run_results(
    session: Session,
    config: RunConfig | None = None,
    schemes: Iterable[str] | None = None,
    progress: Progress | None = None,
    *,
    threads: int | None = None,
) -> RunResults:
    """Models, every scheme, turns and metrics of a session, in memory (no file IO).

    Parameters
    ----------
    session : Session
        A canonical session.
    config : RunConfig, optional
        Defaults when None.
    schemes : iterable of str, optional
        Scheme ids (default: all, see :data:`schemes.registry.SCHEME_IDS`).
    progress : Progress, optional
        Receives one stage per step (the schemes without their own timing share one stage).
    threads : int, optional
        Threads for the trunk simulations and the schemes (default: cores, at most 2). The
        MPC, which measures its own solve times, always runs alone. Results do not depend on
        it.

    Returns
    -------
    RunResults
        ``run_info`` has ``versions``, ``config`` (every parameter), ``config_hash``,
        ``schemes``, ``session`` (metadata, samples, rate, duration), ``timings_s`` per stage,
        ``summary`` per scheme (:func:`scheme_summary`), ``peak_rss_mb`` (the process's peak
        resident memory after each stage [MiB]), ``notes``.

    Raises
    ------
    ConfigError
        An unknown scheme id.
    InputError
        The session cannot feed the models (a model names the argument and first bad sample).
    """
    config = config if config is not None else RunConfig()
    ids = resolve_scheme_ids(
        list(schemes) if schemes is not None else None, known=config.SCHEME_SPECS
    )
    timer = _Timer(ensure(progress))
    notes: list[str] = []
    t_start = time.perf_counter()
    with timer.stage("models", "models (trunk, haptic, filters)"):
        models = compute_models(session, config, threads=threads)
    n_threads = threads if threads is not None else min(2, os.cpu_count() or 1)
    shared, stage_notes = compute_shared(ids, session, config)
    done = _run_schemes(ids, session, models, config, timer, n_threads, shared)
    del shared
    tables = {sid: done[sid] for sid in ids}  # the run order, whatever the finishing order
    results = RunResults(session=session, models=models, schemes=tables, turns=None, config=config)
    results.run_info = {
        "versions": versions(),
        "config": config_to_dict(config),
        "config_hash": config_hash(config),
        "schemes": ids,
        "session": {
            "samples": int(session.table.num_rows),
            "rate_hz": float(session.rate_hz),
            "duration_s": float(session.duration_s),
            "metadata": session.metadata,
        },
    }
    notes.extend(stage_notes)
    seat_figures, conflicts = _seat_check_totals(results, config, timer)
    results.turns = _turns_and_metrics(results, config, timer, conflicts)
    del conflicts
    results.run_info["summary"] = {
        "platform_only": {"rms_error_pa": baseline_rms(models)},
        **{sid: scheme_summary(models, tab) for sid, tab in tables.items()},
    }
    _seat_check_figures(results, config, timer, seat_figures)
    for sid, table in tables.items():
        spec = config.scheme_spec(sid)
        if spec.solve_budget_s is None or "solve_time_s" not in table.column_names:
            continue
        # a live seat has one control period per solve: would this replay have kept up?
        budget = spec.solve_budget_s(config.scheme_params(sid))
        solve = table.column("solve_time_s").to_numpy()
        stats = results.run_info["summary"][sid]["solve_time"]
        stats["budget_s"] = budget
        stats["missed_deadlines"] = int(np.count_nonzero(solve[np.isfinite(solve)] > budget))
    results.run_info["timings_s"] = {
        **timer.timings,
        "total": round(time.perf_counter() - t_start, 6),
    }
    results.run_info["peak_rss_mb"] = timer.peak_rss_mb
    results.run_info["notes"] = notes
    results.refresh_typed()
    for note in notes:
        ensure(progress).notice(note)
    return results


def import_session(session_path: Path, config: RunConfig, mapping: str | None) -> Session:
    """Import one session file with the ``[session]`` table of ``config``.

    The one place that turns a run configuration into :func:`importers.load.load_session`'s
    arguments, shared by ``run_session`` and the sweep's workers.

    Parameters
    ----------
    session_path : Path
        The log file (any format an importer reads).
    config : RunConfig
        Its ``session`` table gives the resampling rate, time source, gap and recovery
        policies, accepted plausibility findings and the DBC file.
    mapping : str or None
        A mapping preset or TOML file; ``None`` uses ``[session].mapping`` (or the reader's
        default).

    Returns
    -------
    Session
        The session on one uniform clock, in SI units.

    Raises
    ------
    InputError
        The file cannot be read or fails the plausibility checks (the message names the file,
        channel and sample).
    """
    s = config.session
    return load_session(
        session_path,
        mapping=mapping or s.mapping or None,
        rate_hz=s.rate_hz,
        time_source=s.time_source,
        recover=s.recover,
        allow_gaps=s.allow_gaps,
        max_gap_s=s.max_gap_s,
        accept=s.accept,
        dbc=s.dbc or None,
    )


def run_session(
    session_path: str | Path,
    out_dir: str | Path,
    config: RunConfig | None = None,
    schemes: Iterable[str] | None = None,
    mapping: str | None = None,
    progress: Progress | None = None,
) -> RunResults:
    """Import a session log, run every model and scheme on it and write the run folder.

    Parameters
    ----------
    session_path : path
        A session log in any format an importer reads.
    out_dir : path
        Run folder to write, atomically: an empty folder, or an earlier run folder holding only
        the files a run wrote, is replaced; a folder holding anything else (a user's notes, a
        recording) or holding ``session_path`` itself is refused (OutputError, naming the
        files); nothing is left behind on failure.
    config : RunConfig, optional
        Defaults when None.
    schemes : iterable of str, optional
        Scheme ids (default: all).
    mapping : str, optional
        Channel mapping (preset name or TOML file); overrides ``config.session.mapping``.
    progress : Progress, optional
        Receives the import, run and write stages.

    Returns
    -------
    RunResults
        As written; ``run_info["input"]`` has the file's path, size and SHA-256.

    Raises
    ------
    ConfigError, InputError, OutputError
        See :mod:`replay.errors`; the CLI maps them to exit codes 2, 3 and 4.
    """
    config = config if config is not None else RunConfig()
    session_path = Path(session_path)
    ids = resolve_scheme_ids(list(schemes) if schemes is not None else None)
    if not is_session_source(session_path):
        raise InputError(f"{session_path}: no such session file (or ROS 2 bag folder)")
    # before a run that may take minutes (and again at the swap)
    check_replaceable(Path(out_dir), [session_path])
    prog = ensure(progress)
    t0 = time.perf_counter()
    with prog.stage("import", total=1) as bar:
        session = import_session(session_path, config, mapping)
        bar.advance(1)
    # the importer hashes the input beside its decoding
    sha = str(session.metadata["sha256"])
    _release_memory()
    t_import = time.perf_counter() - t0
    rss_import = _peak_rss_mb()
    results = run_results(session, config, ids, progress)
    results.run_info["input"] = {
        "path": str(session_path),
        "size_bytes": session.metadata.get("size_bytes"),
        "sha256": sha,
        "mapping": mapping or config.session.mapping or None,
    }
    results.run_info["created_utc"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    results.run_info["command"] = command_line()
    timings = results.run_info["timings_s"]
    timings["import"] = round(t_import, 6)
    results.run_info["peak_rss_mb"] = {
        "import": round(rss_import, 1),
        **results.run_info["peak_rss_mb"],
    }
    t0 = time.perf_counter()
    with prog.stage("write", total=1) as bar:
        # run.json is written in this stage, so its own write time is only in memory
        write_run(results, Path(out_dir), inputs=[session_path])
        bar.advance(1)
    results.run_info["timings_s"]["write"] = round(time.perf_counter() - t0, 6)
    results.refresh_typed()
    return results


def _matches(run_dir: Path, sha: str, cfg_hash: str, ids: list[str]) -> bool:
    try:
        info = json.loads((run_dir / RUN_JSON).read_text())
    except (OSError, ValueError):
        return False
    return (
        info.get("input", {}).get("sha256") == sha
        and info.get("config_hash") == cfg_hash
        and info.get("schemes") == ids
    )


def ensure_results(
    session_path: str | Path,
    out_dir: str | Path,
    config: RunConfig | None = None,
    schemes: Iterable[str] | None = None,
    mapping: str | None = None,
    progress: Progress | None = None,
) -> RunResults:
    """The run folder of ``session_path``: reused when its run.json matches, else (re)written.

    A folder is reused when its input SHA-256, configuration hash and scheme list equal this
    call's; anything else runs :func:`run_session` into ``out_dir``.

    Parameters
    ----------
    session_path : str or Path
        The session log.
    out_dir : str or Path
        The run folder to reuse or write.
    config : RunConfig, optional
        Defaults when None.
    schemes : iterable of str, optional
        Scheme ids (default: all).
    mapping : str, optional
        Channel mapping (preset or TOML file); part of what must match for a reuse.
    progress : Progress, optional
        Told when the folder is reused; receives the run's stages otherwise.

    Returns
    -------
    RunResults
        Loaded from the folder, or as :func:`run_session` wrote it.
    """
    config = config if config is not None else RunConfig()
    out_dir = Path(out_dir)
    ids = resolve_scheme_ids(list(schemes) if schemes is not None else None)
    if is_run_dir(out_dir) and is_session_source(session_path):
        mapping_used = mapping or config.session.mapping or None
        sha = file_sha256(session_path)
        if _matches(out_dir, sha, config_hash(config), ids):
            info = json.loads((out_dir / RUN_JSON).read_text())
            if info.get("input", {}).get("mapping") == mapping_used:
                ensure(progress).notice(
                    f"reusing the results in {out_dir} (same input and configuration)"
                )
                return load_run(out_dir)
    return run_session(session_path, out_dir, config, ids, mapping, progress)


def demo_session_path(out_dir: str | Path, track: str = "opening", seed: int = 0) -> Path:
    """Where :func:`run_demo` keeps the synthesized session: ``demo.mcap`` for the defaults."""
    name = "demo.mcap" if (track, seed) == ("opening", 0) else f"demo-{track}-{seed}.mcap"
    return Path(out_dir) / name


def run_demo(
    out_dir: str | Path,
    *,
    track: str = "opening",
    seed: int = 0,
    config: RunConfig | None = None,
    progress: Progress | None = None,
) -> RunResults:
    """Synthesize the demo session if absent, then run everything into ``out_dir/results``.

    Parameters
    ----------
    out_dir : str or Path
        Folder of the demo: the synthesized session and ``results/``.
    track : str
        A track of :data:`importers.synth.TRACKS` (``opening`` 30 s, ``lap``).
    seed : int
        Seed of the synthesizer's random driver inputs.
    config : RunConfig, optional
        Defaults when None.
    progress : Progress, optional
        Receives the synthesis and run stages.

    Returns
    -------
    RunResults
        The run (reused when ``out_dir/results`` already holds it for the same input and
        configuration).
    """
    out_dir = Path(out_dir)
    path = demo_session_path(out_dir, track, seed)
    if not path.is_file():
        # lazy: the synthesizer (MCAP writer, numba kernels) is needed only for the demo
        from importers.synth import write_demo_session

        with ensure(progress).stage("synthesize demo session", total=1) as bar:
            write_demo_session(path, track=track, seed=seed)
            bar.advance(1)
    return ensure_results(path, out_dir / "results", config, None, None, progress)
