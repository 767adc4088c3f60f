"""What each CLI command does, as one library call: the glue between pipeline, Rerun and reports.

Each function takes paths and typed objects, reports through a :class:`replay.progress.Progress`
(``ui``) and raises :mod:`replay.errors` exceptions; ``replay.cli`` only parses arguments.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from importers import load_session, write_session_parquet
from importers.load import is_session_source
from importers.schema import Session
from replay.config import RunConfig, config_hash, load_config
from replay.errors import ConfigError, InputError, OutputError
from replay.pipeline import demo_session_path, ensure_results, run_demo
from replay.progress import ensure
from replay.results import RunResults, atomic_dir, is_run_dir, load_run
from replay.storage import DERIVED_KEY
from reports.html import report_columns, select_lap, write_compare_report, write_session_report


def _inputs_of(results: RunResults) -> list[str]:
    """The session log a run was made from (as given, and as the importer resolved it)."""
    inp = results.provenance.input
    meta = results.session.metadata or {}
    paths = [inp.path if inp is not None else None, meta.get("source")]
    return [str(p) for p in paths if p]


def refuse_overwriting_inputs(output: Path, inputs: Sequence[Any], what: str) -> None:
    """An output must never replace a session log (often the only copy of a recording).

    Parameters
    ----------
    output : Path
        The file or folder about to be written.
    inputs : sequence of paths
        The session logs the command reads (None entries ignored).
    what : str
        The option naming ``output`` in the message (``--out``, ``--save-rrd``).

    Raises
    ------
    OutputError
        ``output`` is the same file as one of ``inputs``.
    """
    out = Path(output)
    if not out.exists():
        return
    for p in inputs:
        try:
            same = p is not None and Path(p).exists() and os.path.samefile(out, p)
        except OSError:
            same = False
        if same:
            raise OutputError(
                f"{what} {out} is the input {p}: refusing to overwrite it; choose another file"
            )


def rerun_command() -> str:
    """How to start the Rerun viewer from this shell: ``rerun`` when it is on PATH, else the
    viewer installed beside this Python (``make demo`` does not activate the venv)."""
    import shutil
    import sys

    if shutil.which("rerun"):
        return "rerun"
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.exists() else "rerun"


def default_run_dir(session_path: Path, config: RunConfig | None = None) -> Path:
    """Where results of ``session_path`` go when no ``--out`` is given: the current folder.

    ``<stem>.asreplay`` for the default configuration, ``<stem>.<hash8>.asreplay`` otherwise, so
    runs under different configurations do not overwrite each other.

    Parameters
    ----------
    session_path : Path
        The session log.
    config : RunConfig, optional
        The run's configuration (None: the defaults).

    Returns
    -------
    Path
        A folder name in the current directory.
    """
    stem = Path(session_path).name.split(".")[0] or "session"
    if config is None or config_hash(config) == config_hash(RunConfig()):
        return Path.cwd() / f"{stem}.asreplay"
    return Path.cwd() / f"{stem}.{config_hash(config)[:8]}.asreplay"


def results_for(
    source: Path,
    *,
    out_dir: Path | None = None,
    config: RunConfig | None = None,
    schemes: Sequence[str] | None = None,
    mapping: str | None = None,
    ui: Any = None,
    columns: Mapping[str, Sequence[str]] | None = None,
) -> RunResults:
    """The results of ``source``: a run folder is read back; a session log is run (or reused).

    ``columns`` (see :func:`replay.results.load_run`) limits what is read of a run folder.

    Parameters
    ----------
    source : Path
        A run folder or a session log.
    out_dir : Path, optional
        The run folder for a session log (default: :func:`default_run_dir`).
    config : RunConfig, optional
        Configuration of a session log's run (a run folder keeps its own).
    schemes : sequence of str, optional
        Scheme ids of a session log's run (default: all).
    mapping : str, optional
        Channel mapping of a session log (preset or TOML file).
    ui : TerminalUI, optional
        Progress bars and notices (:class:`replay.ui.TerminalUI`); None shows nothing.
    columns : mapping, optional
        ``{"models": [...], "schemes": [...]}``: the only columns read of a run folder.

    Returns
    -------
    RunResults
        The run.
    """
    source = Path(source)
    if is_run_dir(source):
        if config is not None or schemes:
            raise ConfigError(
                f"{source} is a run folder: --config/--schemes apply to a session log, "
                "not to finished results"
            )
        return load_run(source, columns)
    if not source.exists():
        raise InputError(f"{source}: no such file or run folder")
    if source.is_dir() and not is_session_source(source):
        raise InputError(
            f"{source} is a folder but not an asreplay run folder (no run.json) "
            "nor a ROS 2 bag (no metadata.yaml)"
        )
    target = out_dir if out_dir is not None else default_run_dir(source, config)
    return ensure_results(source, target, config, schemes, mapping, ui)


def replay_session(
    session: Path,
    *,
    out_dir: Path | None = None,
    config: RunConfig | None = None,
    schemes: Sequence[str] | None = None,
    mapping: str | None = None,
    open_rerun: bool = False,
    save_rrd: Path | None = None,
    serve: bool = False,
    seat_scheme: str | None = None,
    ui: Any = None,
) -> RunResults:
    """``asreplay SESSION``: run (or reuse) every scheme, then record to Rerun.

    Parameters
    ----------
    session : Path
        The session log (any format an importer reads) or a run folder to reuse.
    out_dir : Path, optional
        Where the run folder goes (default: beside the session, see :func:`results_for`).
    config : RunConfig, optional
        The run's configuration (default: every parameter at its default).
    schemes : sequence of str, optional
        Scheme ids to run (default: every registered scheme).
    mapping : str, optional
        A mapping preset name or TOML file for the importer.
    open_rerun : bool
        Stream into a Rerun viewer started for it (refused at once when none can open).
    save_rrd : Path, optional
        Also write the recording to this ``.rrd`` file (never one of the inputs).
    serve : bool
        Serve the recording to a web viewer instead of a native one.
    seat_scheme : str, optional
        The scheme whose pressures the 3D seat shows (default: the recording's choice).
    ui : object, optional
        The terminal front end (progress bars, notices, summary); ``None``: silent.

    Returns
    -------
    RunResults
        The run that was recorded.
    """
    # lazy: the Rerun SDK is heavy and only the recording commands need it
    from replay import rerun_log

    progress = ensure(ui)
    if save_rrd is not None:
        refuse_overwriting_inputs(save_rrd, [session], "--save-rrd")
    if open_rerun:
        rerun_log.check_viewer_can_open()  # say so now, not after a long run
    results = results_for(
        session, out_dir=out_dir, config=config, schemes=schemes, mapping=mapping, ui=ui
    )
    if save_rrd is not None:
        refuse_overwriting_inputs(save_rrd, _inputs_of(results), "--save-rrd")
        with progress.stage("write Rerun recording", total=1) as bar:
            info = rerun_log.write_recording(
                results, save_rrd, seat_scheme=seat_scheme, on_notice=progress.notice
            )
            bar.advance(1)
        size_mb = info.bytes / 1e6
        _info(
            ui,
            f"wrote {save_rrd} ({size_mb:.1f} MB, {info.entities} entities; "
            f"open: {rerun_command()} {save_rrd})",
        )
    if open_rerun:
        rerun_log.spawn_viewer(results, seat_scheme=seat_scheme, on_notice=progress.notice)
        _info(ui, "the Rerun viewer is open on the recording")
    if serve:
        _info(ui, "serving the web viewer on localhost; Ctrl-C to stop")
        rerun_log.serve_web(results, seat_scheme=seat_scheme, on_notice=progress.notice)
    return results


def demo(
    out: Path,
    *,
    track: str = "opening",
    seed: int = 0,
    config: RunConfig | None = None,
    ui: Any = None,
) -> RunResults:
    """``asreplay demo``: synthesize the demo session (once), run everything, write all outputs.

    Parameters
    ----------
    out : Path
        The output folder: ``demo.mcap``, ``results/`` (the run folder), ``demo.rrd`` and
        ``report.html`` go there.
    track : str
        The demo track: ``opening`` (30 s) or ``lap`` (a whole 5.05 km lap).
    seed : int
        Seed of the synthetic driver and vehicle (the same seed gives the same session).
    config : RunConfig, optional
        The run's configuration (default: every parameter at its default).
    ui : object, optional
        The terminal front end (progress bars, notices, summary); ``None``: silent.

    Returns
    -------
    RunResults
        The demo run.
    """
    # lazy: the Rerun SDK is heavy and only the recording commands need it
    from replay import rerun_log

    progress = ensure(ui)
    results = run_demo(out, track=track, seed=seed, config=config, progress=ui)
    rrd = Path(out) / "demo.rrd"
    with progress.stage("write Rerun recording", total=1) as bar:
        rerun_log.write_recording(results, rrd, on_notice=progress.notice)
        bar.advance(1)
    report = Path(out) / "report.html"
    with progress.stage("write HTML report", total=1) as bar:
        write_session_report(results, report)
        bar.advance(1)
    if ui is not None and hasattr(ui, "summary"):
        ui.summary(results, Path(out) / "results")
    _info(
        ui,
        "\n".join(
            [
                f"session  {demo_session_path(out, track, seed)}",
                f"results  {Path(out) / 'results'}/ (Parquet, run.json)",
                f"rerun    {rrd}   (open: {rerun_command()} {rrd})",
                f"report   {report}",
            ]
        ),
    )
    return results


def _stored_metrics(source: Path) -> bool:
    """A run folder whose turns.parquet holds the per-turn metrics (the report reads them)."""
    path = Path(source) / "turns.parquet"
    if not (is_run_dir(Path(source)) and path.is_file()):
        return False
    try:
        return "scheme" in pq.read_schema(path).names
    except (OSError, pa.ArrowException, ValueError):
        return False  # damaged: load_run says so, naming the file


def export_run(source: Path, out: Path, *, ui: Any = None) -> list[Path]:
    """``asreplay export``: a run folder as plain Parquet files, every column materialised.

    A run folder stores each value once (layout 2: one time base, columns that are exact
    functions of others rebuilt on reading, some floats difference-coded), so its files are
    meant for :func:`replay.results.load_run`. The export writes what ``load_run`` returns, as
    files any Parquet reader (pandas, polars, DuckDB, MATLAB) reads as they are: ``session``,
    ``models``, ``schemes/<id>`` and ``turns``, each table with its time column ``t`` [s] and
    its columns in SI units (pressures [Pa], displacements [m]).

    Parameters
    ----------
    source : Path
        A run folder of ``asreplay run`` (never modified).
    out : Path
        The folder to write; it must not exist (it appears whole or not at all).
    ui : TerminalUI, optional
        Progress bars and notices (:class:`replay.ui.TerminalUI`); None shows nothing.

    Returns
    -------
    list of Path
        The files written, under ``out``.

    Raises
    ------
    InputError
        ``source`` is not a run folder.
    OutputError
        ``out`` exists already, or is inside ``source``.
    """
    source, out = Path(source), Path(out)
    if not is_run_dir(source):
        raise InputError(f"{source}: not a run folder (no run.json and models.parquet)")
    if out.exists():
        raise OutputError(f"{out}: exists already; export writes a new folder (pick another)")
    if out.resolve().is_relative_to(source.resolve()):
        raise OutputError(f"{out}: inside the run folder {source}; export it elsewhere")
    progress = ensure(ui)
    with progress.stage("read the run folder", total=1) as bar:
        run = load_run(source)
        bar.advance(1)
    tables: dict[str, pa.Table] = {
        "session.parquet": run.session.table,
        "models.parquet": run.models,
    }
    tables.update({f"schemes/{sid}.parquet": tb for sid, tb in run.schemes.items()})
    if run.turns is not None:
        tables["turns.parquet"] = run.turns
    stage = progress.stage("write plain Parquet", total=len(tables))
    with atomic_dir(out, overwrite=False) as tmp, stage as bar:
        for name, table in tables.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            # plain encodings and zstd: the defaults every Parquet reader knows
            meta = {k: v for k, v in (table.schema.metadata or {}).items() if k != DERIVED_KEY}
            # (the rebuild recipes describe the run folder's files, not these)
            pq.write_table(
                table.replace_schema_metadata(meta or None), tmp / name, compression="zstd"
            )
            bar.advance(1)
    return [out / name for name in tables]


def session_report(
    source: Path, output: Path, *, config: RunConfig | None = None, ui: Any = None
) -> Path:
    """``asreplay report``: the HTML report of a run folder or a session log.

    Parameters
    ----------
    source : Path
        A run folder or a session log (run or reused first).
    output : Path
        The HTML file to write (atomically).
    config : RunConfig, optional
        Configuration of a session log's run.
    ui : TerminalUI, optional
        Progress bars and notices (:class:`replay.ui.TerminalUI`); None shows nothing.

    Returns
    -------
    Path
        ``output``.
    """
    refuse_overwriting_inputs(output, [source], "--output")
    results = results_for(
        source, config=config, ui=ui, columns=report_columns(_stored_metrics(source))
    )
    refuse_overwriting_inputs(output, _inputs_of(results), "--output")
    with ensure(ui).stage("write HTML report", total=1) as bar:
        path = write_session_report(results, output)
        bar.advance(1)
    return path


def compare_report(
    sources: Sequence[Path],
    output: Path,
    *,
    configs: Sequence[Path] = (),
    accept: Sequence[str] = (),
    time_source: str | None = None,
    laps: Sequence[int] = (),
    ui: Any = None,
) -> Path:
    """``asreplay compare``: two or more runs side by side, turn by turn.

    ``configs`` is empty (every source as it is), one file (applied to every session log), or
    one per source (e.g. the same session under two configurations). ``accept`` relaxes
    plausibility checks on the session logs imported (run folders were checked when run);
    ``time_source`` sets their ``[session] time_source``. ``laps`` (two or more, with one
    source): compare those laps of the one session instead.

    Parameters
    ----------
    sources : sequence of Path
        Run folders or session logs, two or more (or one with ``laps``).
    output : Path
        The HTML file to write (atomically).
    configs : sequence of Path
        Configuration files: none, one for every session log, or one per source.
    accept : sequence of str
        Plausibility checks to relax for the session logs imported.
    time_source : str, optional
        ``[session] time_source`` of the session logs imported (``log_time``, ``header``).
    laps : sequence of int
        Lap numbers of the one source to compare with each other.
    ui : TerminalUI, optional
        Progress bars and notices (:class:`replay.ui.TerminalUI`); None shows nothing.

    Returns
    -------
    Path
        ``output``.
    """
    if laps:
        if len(sources) != 1 or len(laps) < 2:
            raise ConfigError(
                f"--laps compares laps of one source: give one source and two or more laps "
                f"(got {len(sources)} source(s), laps {', '.join(map(str, laps))})"
            )
        if len(configs) > 1:
            raise ConfigError("--laps takes at most one --config (the one source's)")
        cfg = load_config(configs[0]) if configs else None
        if (accept or time_source) and not is_run_dir(Path(sources[0])):
            cfg = with_accept(cfg, accept, time_source)
        refuse_overwriting_inputs(output, list(sources), "--output")
        columns = report_columns(_stored_metrics(Path(sources[0])))
        run = results_for(Path(sources[0]), config=cfg, ui=ui, columns=columns)
        refuse_overwriting_inputs(output, _inputs_of(run), "--output")
        lap_runs = [select_lap(run, k) for k in laps]
        with ensure(ui).stage("write comparison report", total=1) as bar:
            path = write_compare_report(lap_runs, [f"lap {k}" for k in laps], output)
            bar.advance(1)
        return path
    if len(sources) < 2:
        raise ConfigError("compare needs at least two sources (run folders or session logs)")
    if len(configs) not in (0, 1, len(sources)):
        raise ConfigError(
            f"give no --config, one for all, or one per source: {len(configs)} for "
            f"{len(sources)} sources"
        )
    paths: list[Path | None] = (
        list(configs)
        if len(configs) == len(sources)
        else [configs[0] if configs else None] * len(sources)
    )
    refuse_overwriting_inputs(output, list(sources), "--output")
    runs, labels = [], []
    for source, cfg_path in zip(sources, paths, strict=True):
        cfg = load_config(cfg_path) if cfg_path is not None else None
        if (accept or time_source) and not is_run_dir(Path(source)):
            cfg = with_accept(cfg, accept, time_source)
        columns = report_columns(_stored_metrics(Path(source)))
        runs.append(results_for(Path(source), config=cfg, ui=ui, columns=columns))
        name = Path(source).name.removesuffix(".asreplay")
        labels.append(f"{name} [{cfg_path.name}]" if cfg_path is not None else name)
    if len(set(labels)) < len(labels):
        labels = [f"{i + 1}: {label}" for i, label in enumerate(labels)]
    for run in runs:
        refuse_overwriting_inputs(output, _inputs_of(run), "--output")
    with ensure(ui).stage("write comparison report", total=1) as bar:
        path = write_compare_report(runs, labels, output)
        bar.advance(1)
    return path


def import_to_parquet(
    session: Path,
    out: Path,
    *,
    mapping: str | None = None,
    rate_hz: float = 1000.0,
    time_source: str = "log_time",
    recover: bool = False,
    allow_gaps: bool = False,
    accept: Sequence[str] = (),
    dbc: Path | None = None,
) -> Path:
    """``asreplay import``: a log to the canonical Parquet table (atomic), after the
    plausibility gate (a refused session writes nothing).

    Parameters
    ----------
    session : Path
        A session log in any format an importer reads.
    out : Path
        The Parquet file to write (atomically; never one of the inputs).
    mapping : str, optional
        Channel mapping (preset name or TOML file; default: the reader's).
    rate_hz : float
        Rate of the common clock the channels are resampled onto [Hz].
    time_source : str
        MCAP only: ``log_time`` (record time) or ``header`` (the message's header stamp).
    recover : bool
        Keep what is readable of a damaged file (warns; the metadata says how much).
    allow_gaps : bool
        Bridge gaps longer than 50 ms by interpolation instead of refusing the session.
    accept : sequence of str
        Plausibility checks relaxed by name (:data:`importers.plausibility.CHECKS`).
    dbc : Path, optional
        A CAN database (.dbc) decoding an MDF file's raw CAN frames into signals.

    Returns
    -------
    Path
        ``out``.
    """
    refuse_overwriting_inputs(out, [session], "--out")
    loaded: Session = load_session(
        session,
        mapping=mapping,
        rate_hz=rate_hz,
        time_source=time_source,
        recover=recover,
        allow_gaps=allow_gaps,
        accept=accept,
        dbc=dbc,
    )
    write_session_parquet(loaded, out)
    return Path(out)


def with_accept(
    config: RunConfig | None, accept: Sequence[str], time_source: str | None = None
) -> RunConfig:
    """``config`` (None: defaults) with plausibility checks ``accept`` relaxed in ``[session]``
    (and its ``time_source`` set when given).

    Parameters
    ----------
    config : RunConfig or None
        The configuration (None: the defaults).
    accept : sequence of str
        Plausibility checks to add to ``[session] accept``.
    time_source : str, optional
        Replaces ``[session] time_source`` when given.

    Returns
    -------
    RunConfig
        A new configuration with the checks added (duplicates dropped).
    """
    import dataclasses

    base = config if config is not None else RunConfig()
    names = tuple(dict.fromkeys([*base.session.accept, *accept]))
    session = dataclasses.replace(
        base.session, accept=names, time_source=time_source or base.session.time_source
    )
    return dataclasses.replace(base, session=session)


def _info(ui: Any, message: str) -> None:
    if ui is not None and hasattr(ui, "info"):
        ui.info(message)
