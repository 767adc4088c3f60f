"""The ``asreplay`` command line: thin typer commands, one library call each.

Errors raised on purpose (:class:`replay.errors.AsreplayError`) are printed on one line and
mapped to exit codes: 2 usage or configuration, 3 bad input, 4 output not writable, 1 a
failure or regression (nightly), 130 interrupted.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TextIO, TypeVar

import typer

from replay.errors import AsreplayError, ConfigError

app = typer.Typer(
    name="asreplay",
    help=(
        "Replay Active Seat control schemes offline over driving-simulator sessions.\n\n"
        "The default command replays one session: [bold]asreplay SESSION --open-rerun[/bold] "
        "(or --save-rrd FILE.rrd). Run [bold]asreplay demo[/bold] to try everything on the "
        "built-in Calabogie-like demo session."
    ),
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
    pretty_exceptions_enable=False,
)

F = TypeVar("F", bound=Callable[..., Any])


def _version(value: bool) -> None:
    if not value:
        return
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.pipeline import versions

    v = versions()
    typer.echo(f"asreplay {v.pop('asreplay')}")
    for name, ver in v.items():
        typer.echo(f"{name} {ver}")
    raise typer.Exit(0)


_DEBUG = {"on": bool(os.environ.get("ASREPLAY_DEBUG"))}


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", help="Print the versions and exit.", is_eager=True, callback=_version
        ),
    ] = False,
    debug: Annotated[
        bool,
        typer.Option(
            "--debug",
            help="Show the Python traceback of an unexpected error (a bug).",
            is_eager=True,
        ),
    ] = False,
) -> None:
    """Replay Active Seat control schemes offline over driving-simulator sessions."""
    if debug:
        _DEBUG["on"] = True


ConfigOpt = Annotated[
    Path | None,
    typer.Option(
        "--config",
        "-c",
        help="TOML configuration (see `asreplay config --defaults`).",
        exists=True,
        dir_okay=False,
        readable=True,
    ),
]
SchemesOpt = Annotated[
    str | None,
    typer.Option("--schemes", "-s", help="Comma-separated scheme ids to run (default: all)."),
]
MappingOpt = Annotated[
    str | None,
    typer.Option(
        "--mapping",
        "-m",
        help="Channel mapping: a preset name or a TOML file (default: detected from the file).",
    ),
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars or tables.")]
RecoverOpt = Annotated[
    bool,
    typer.Option(
        "--recover", help="Read what is readable of a damaged log (\\[session] recover = true)."
    ),
]
AllowGapsOpt = Annotated[
    bool,
    typer.Option(
        "--allow-gaps",
        help="Bridge gaps in the log by interpolation (\\[session] allow_gaps = true).",
    ),
]

AcceptOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--accept",
        help=(
            "Relax a plausibility check by name (repeat; its failure becomes a warning): "
            "gravity, acceleration_range, angle_range, angular_rate_range, unit_mismatch, "
            "quaternion_norm, too_short, declared_rate (\\[session] accept = [...])."
        ),
    ),
]

TimeSourceOpt = Annotated[
    str | None,
    typer.Option(
        "--time-source",
        help=(
            "MCAP/ROS time stamps: log_time (record time) or header (header.stamp) "
            "(\\[session] time_source; bursty log times fall back to header by themselves)."
        ),
    ),
]

DbcOpt = Annotated[
    Path | None,
    typer.Option(
        "--dbc",
        help="CAN database decoding an MDF file's raw CAN frames (\\[session] dbc).",
        exists=True,
        dir_okay=False,
    ),
]


def _err(message: str) -> None:
    typer.echo(f"asreplay: error: {message}", err=True)


def _warn(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    # an importer's warning (platform simulated, file recovered, gaps bridged) is news for the
    # user, not a Python diagnostic: one line, no source path, shown even with --quiet
    typer.echo(f"asreplay: warning: {message}", err=True)


def handle_errors(fn: F) -> F:
    """Map asreplay errors to one-line messages and exit codes; Ctrl-C to 130."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _warn
                return fn(*args, **kwargs)
        except AsreplayError as exc:
            _err(str(exc))
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            _err("interrupted; no partial output was left behind")
            raise typer.Exit(130) from None
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except Exception as exc:
            if _DEBUG["on"]:
                raise
            # not an error asreplay raises on purpose: a bug, or a library failing in a way
            # not yet mapped. One line for the user; the traceback with --debug
            first = (str(exc).strip().splitlines() or [""])[0]
            _err(
                f"unexpected {type(exc).__name__}: {first} (a bug in asreplay; run again with "
                "--debug for the traceback and report it)"
            )
            raise typer.Exit(1) from None

    return wrapper  # type: ignore[return-value]


def _schemes(value: str | None) -> list[str] | None:
    if value is None:
        return None
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from schemes.registry import SCHEME_IDS, resolve_scheme_ids

    ids = [s.strip() for s in value.split(",") if s.strip()]
    if not ids:
        # "--schemes ,," (an empty shell variable) must not quietly mean "all seven"
        raise ConfigError(
            f"--schemes {value!r} names no scheme; give ids separated by commas "
            f"({', '.join(SCHEME_IDS)}) or leave --schemes out for all"
        )
    return resolve_scheme_ids(ids)


def _config(
    path: Path | None,
    *,
    recover: bool = False,
    allow_gaps: bool = False,
    accept: list[str] | None = None,
    time_source: str | None = None,
) -> Any:
    """The configuration of ``--config`` (None: defaults), with ``--recover``/``--allow-gaps``/
    ``--accept`` set in its ``[session]`` table (so they count in the configuration hash and
    run.json)."""
    import dataclasses

    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.config import RunConfig, load_config

    cfg = load_config(path) if path else None
    if not (recover or allow_gaps or accept or time_source):
        return cfg
    base = cfg if cfg is not None else RunConfig()
    session = dataclasses.replace(
        base.session,
        time_source=time_source or base.session.time_source,
        recover=base.session.recover or recover,
        allow_gaps=base.session.allow_gaps or allow_gaps,
        accept=tuple(dict.fromkeys([*base.session.accept, *(accept or [])])),
    )
    return dataclasses.replace(base, session=session)


def _ui(quiet: bool) -> Any:
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.ui import TerminalUI

    return TerminalUI(quiet=quiet)


@app.command("replay")
@handle_errors
def replay_cmd(
    session: Annotated[
        Path,
        typer.Argument(
            help="Session log (MCAP, CSV, Parquet, .mat, MDF4) or a run folder of `asreplay run`."
        ),
    ],
    open_rerun: Annotated[
        bool, typer.Option("--open-rerun", help="Spawn the Rerun viewer.")
    ] = False,
    save_rrd: Annotated[
        Path | None,
        typer.Option("--save-rrd", help="Write the recording to this .rrd file (works headless)."),
    ] = None,
    serve: Annotated[
        bool, typer.Option("--serve", help="Serve the web viewer on localhost.")
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Run folder to write or reuse (default: SESSION's name + '.asreplay/' beside it).",
        ),
    ] = None,
    seat_scheme: Annotated[
        str | None,
        typer.Option(
            "--seat-scheme",
            help="Scheme the 3D seat and track tabs open on (default: actual; every scheme has one).",
        ),
    ] = None,
    config: ConfigOpt = None,
    schemes: SchemesOpt = None,
    mapping: MappingOpt = None,
    recover: RecoverOpt = False,
    allow_gaps: AllowGapsOpt = False,
    accept: AcceptOpt = None,
    time_source: TimeSourceOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Run every scheme on SESSION and show it in Rerun (the default command).

    Results of an earlier run with the same input and configuration are reused.

    Examples:

        asreplay session.mcap --open-rerun

        asreplay session.mcap --save-rrd session.rrd --schemes actual,model_mpc
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.commands import replay_session

    if not (open_rerun or save_rrd or serve):
        _err("say where the recording goes: --open-rerun, --save-rrd FILE.rrd or --serve")
        raise typer.Exit(2)
    ids = _schemes(schemes)
    if seat_scheme is not None:
        # checked before a run that may take minutes (a run folder's schemes are checked later)
        # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
        from schemes.registry import resolve_scheme_ids

        resolve_scheme_ids([seat_scheme])
        if ids is not None and seat_scheme not in ids:
            raise ConfigError(f"--seat-scheme {seat_scheme} is not among --schemes {','.join(ids)}")
    replay_session(
        session,
        out_dir=out,
        config=_config(
            config,
            recover=recover,
            allow_gaps=allow_gaps,
            accept=accept,
            time_source=time_source,
        ),
        schemes=ids,
        mapping=mapping,
        open_rerun=open_rerun,
        save_rrd=save_rrd,
        serve=serve,
        seat_scheme=seat_scheme,
        ui=_ui(quiet),
    )


@app.command("demo")
@handle_errors
def demo_cmd(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for everything the demo writes.")
    ] = Path("demo-output"),
    track: Annotated[
        str, typer.Option(help="Demo track: opening (30 s) or lap (5.05 km).")
    ] = "opening",
    seed: Annotated[int, typer.Option(help="Random seed of the synthesized session.")] = 0,
    config: ConfigOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Synthesize the demo session (once), run everything on it, write results, .rrd and report.

    Example:

        asreplay demo --out demo-output
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.commands import demo

    demo(Path(out), track=track, seed=seed, config=_config(config), ui=_ui(quiet))


@app.command("run")
@handle_errors
def run_cmd(
    session: Annotated[Path, typer.Argument(help="Session log to import and run.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run folder to write (atomically).")],
    config: ConfigOpt = None,
    schemes: SchemesOpt = None,
    mapping: MappingOpt = None,
    recover: RecoverOpt = False,
    allow_gaps: AllowGapsOpt = False,
    accept: AcceptOpt = None,
    time_source: TimeSourceOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Run the models and every control scheme over SESSION; write Parquet results to OUT.

    Example:

        asreplay run session.mcap --out results/ --schemes actual,model_feedforward
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.pipeline import run_session

    ui = _ui(quiet)
    results = run_session(
        session,
        out,
        config=_config(
            config,
            recover=recover,
            allow_gaps=allow_gaps,
            accept=accept,
            time_source=time_source,
        ),
        schemes=_schemes(schemes),
        mapping=mapping,
        progress=ui,
    )
    ui.summary(results, out)


@app.command("synth")
@handle_errors
def synth_cmd(
    output: Annotated[Path, typer.Option("--output", "-o", help="MCAP file to write.")] = Path(
        "demo.mcap"
    ),
    track: Annotated[
        str, typer.Option(help="opening (Calabogie-like first 30 s) or lap.")
    ] = "opening",
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same file).")] = 0,
    duration: Annotated[
        float | None, typer.Option(help="Duration \\[s]; laps repeat (default: the track once).")
    ] = None,
) -> None:
    """Write a synthetic, deterministic simulator session as MCAP.

    Example:

        asreplay synth --track lap --seed 1 -o lap.mcap
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from importers.synth import write_demo_session

    path = write_demo_session(output, track=track, seed=seed, duration_s=duration)
    typer.echo(f"wrote {path}")


@app.command("import")
@handle_errors
def import_cmd(
    session: Annotated[
        Path, typer.Argument(help="Session log to import (a file, or a ROS 2 bag folder).")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Canonical Parquet file to write.")],
    mapping: MappingOpt = None,
    rate: Annotated[float, typer.Option(help="Output sample rate [Hz].")] = 1000.0,
    time_source: Annotated[str, typer.Option(help="MCAP time: log_time or header.")] = "log_time",
    recover: Annotated[
        bool, typer.Option(help="Recover what is readable from a damaged file.")
    ] = False,
    allow_gaps: Annotated[
        bool, typer.Option(help="Bridge gaps by interpolation (they are recorded in the metadata).")
    ] = False,
    accept: AcceptOpt = None,
    dbc: DbcOpt = None,
) -> None:
    """Import a log into the canonical session table (Parquet, SI units, one clock).

    Example:

        asreplay import run42.mf4 --mapping vi-grade --out run42.parquet
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.commands import import_to_parquet

    if time_source not in ("log_time", "header"):
        raise ConfigError(f"--time-source must be log_time or header, not {time_source!r}")
    if not rate > 0:
        raise ConfigError(f"--rate must be a positive sample rate [Hz], not {rate!r}")
    path = import_to_parquet(
        session,
        out,
        mapping=mapping,
        rate_hz=rate,
        time_source=time_source,
        recover=recover,
        allow_gaps=allow_gaps,
        accept=accept or (),
        dbc=dbc,
    )
    typer.echo(f"wrote {path}")


@app.command("inspect")
@handle_errors
def inspect_cmd(
    session: Annotated[Path, typer.Argument(help="Session log to look into.")],
    mapping: MappingOpt = None,
    dbc: DbcOpt = None,
) -> None:
    """Show a log's channels, rates, duration, what maps where and what is missing.

    Examples:

        asreplay inspect session.mcap

        asreplay inspect canedge.mf4 --dbc vehicle.dbc
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from importers import inspect_session

    typer.echo(inspect_session(session, mapping=mapping, dbc=dbc).render())


@app.command("config")
@handle_errors
def config_cmd(
    defaults: Annotated[
        bool, typer.Option("--defaults", help="Print the whole default configuration as TOML.")
    ] = False,
    check: Annotated[
        Path | None,
        typer.Option(
            "--check", help="Validate this TOML file and print the configuration it gives."
        ),
    ] = None,
) -> None:
    """Print the default configuration, or check a configuration file.

    Example:

        asreplay config --defaults > my.toml
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.config import default_config_toml, load_config

    if check is not None:
        typer.echo(default_config_toml(load_config(check)), nl=False)
    elif defaults:
        typer.echo(default_config_toml(), nl=False)
    else:
        _err("say --defaults or --check FILE")
        raise typer.Exit(2)


@app.command("report")
@handle_errors
def report_cmd(
    source: Annotated[
        Path, typer.Argument(help="A run folder of `asreplay run`, or a session log (run first).")
    ],
    output: Annotated[Path, typer.Option("--output", "-o", help="HTML file to write.")] = Path(
        "report.html"
    ),
    config: ConfigOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Write the self-contained HTML report of one session.

    Example:

        asreplay report results/ -o report.html
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.commands import session_report

    path = session_report(source, output, config=_config(config), ui=_ui(quiet))
    typer.echo(f"wrote {path}")


@app.command("export")
@handle_errors
def export_cmd(
    source: Annotated[Path, typer.Argument(help="A run folder of `asreplay run`.")],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="New folder for the plain Parquet files.")
    ],
    quiet: QuietOpt = False,
) -> None:
    """Write a run folder as plain Parquet files, every column materialised, for other tools.

    A run folder stores each value once (derived columns are rebuilt when asreplay reads it);
    the export holds session.parquet, models.parquet, schemes/<id>.parquet and turns.parquet
    with every column, readable as they are by pandas, polars, DuckDB or MATLAB.

    Example:

        asreplay export results/ -o results-plain/
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.commands import export_run

    paths = export_run(source, output, ui=_ui(quiet))
    typer.echo(f"wrote {len(paths)} files to {output}")


@app.command("compare")
@handle_errors
def compare_cmd(
    sources: Annotated[
        list[Path],
        typer.Argument(help="Two or more run folders or session logs (one with --laps)."),
    ],
    output: Annotated[Path, typer.Option("--output", "-o", help="HTML file to write.")] = Path(
        "compare.html"
    ),
    config: Annotated[
        list[Path] | None,
        typer.Option(
            "--config",
            "-c",
            help="Configuration per source (repeat), e.g. one session under two configurations.",
        ),
    ] = None,
    accept: AcceptOpt = None,
    time_source: TimeSourceOpt = None,
    laps: Annotated[
        str | None,
        typer.Option("--laps", help="Compare these laps of one source instead, e.g. 1,2."),
    ] = None,
    quiet: QuietOpt = False,
) -> None:
    """Compare sessions (or one session under several configurations, or laps) turn by turn.

    The same turn is drawn aligned by time from its entry or by lap distance.

    Examples:

        asreplay compare monday/ tuesday/ -o compare.html

        asreplay compare s.mcap s.mcap -c base.toml -c tuned.toml -o compare.html

        asreplay compare results/ --laps 1,2 -o laps.html
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from replay.commands import compare_report

    lap_ids: list[int] = []
    if laps is not None:
        try:
            lap_ids = [int(x) for x in laps.split(",") if x.strip()]
        except ValueError:
            raise ConfigError(
                f"--laps {laps!r}: give lap numbers separated by commas, e.g. 1,2"
            ) from None
    path = compare_report(
        sources,
        output,
        configs=config or [],
        accept=accept or (),
        laps=lap_ids,
        ui=_ui(quiet),
    )
    typer.echo(f"wrote {path}")


ClusterOpt = Annotated[
    str,
    typer.Option(
        "--cluster",
        help="Where tasks run: 'local' (a dask LocalCluster sized to this machine) or a dask "
        "scheduler address, tcp://host:8786 (Slurm/PBS via dask-jobqueue, Kubernetes).",
    ),
]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers", "-w", help="Worker processes of --cluster local (default: the cores)."
    ),
]


@app.command("nightly")
@handle_errors
def nightly_cmd(
    sessions_dir: Annotated[
        Path, typer.Argument(help="Folder of session logs.", exists=True, file_okay=False)
    ],
    out: Annotated[
        Path,
        typer.Option("--output", "-o", help="Report folder (index.html and one page per session)."),
    ],
    history: Annotated[
        Path | None, typer.Option(help="History store (DuckDB file; default OUT/history.duckdb).")
    ] = None,
    config: ConfigOpt = None,
    cluster: ClusterOpt = "local",
    workers: WorkersOpt = None,
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", help="The former name of --workers.", hidden=True),
    ] = None,
    accept: AcceptOpt = None,
    time_source: TimeSourceOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Process every new session of a folder; flag regressions against past nights.

    One dask task per new session, each in its own child process on its worker (a crash or a
    session over its time limit fails only that session). On a cluster the sessions folder and
    -o must be on a file system the workers share.

    Exit code 0: all clean; 1: a regression or a failed session (for schedulers).

    Example:

        asreplay nightly /data/sessions -o /data/nightly
        asreplay nightly /shared/sessions -o /shared/nightly --cluster tcp://head:8786
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow
    from reports.nightly import run_nightly

    outcome = run_nightly(
        sessions_dir,
        out,
        history=history,
        config=_config(config, accept=accept, time_source=time_source),
        progress=_ui(quiet),
        cluster=cluster,
        workers=workers if workers is not None else jobs,
    )
    typer.echo(outcome.render())
    raise typer.Exit(outcome.exit_code)


SessionsArg = Annotated[list[Path], typer.Argument(help="Session logs (any supported format).")]


@app.command("sweep")
@handle_errors
def sweep_cmd(
    sessions: SessionsArg,
    grid: Annotated[
        Path,
        typer.Option(
            "--grid",
            "-g",
            help="TOML with the configuration's tables and keys: a list of values to try, or "
            "{ min, max, steps, log = false }; the grid is their product.",
            exists=True,
            dir_okay=False,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option("--out", "-o", help="Sweep folder (an interrupted sweep there resumes)."),
    ],
    samples: Annotated[
        int | None,
        typer.Option("--samples", "-n", help="Draw N Latin-hypercube points instead of the grid."),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of --samples.")] = 0,
    config: ConfigOpt = None,
    schemes: SchemesOpt = None,
    mapping: MappingOpt = None,
    cluster: ClusterOpt = "local",
    workers: WorkersOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Run every point of a parameter grid on every session, in parallel on dask.

    Writes OUT/sweep.parquet (point x session x scheme), OUT/pareto.parquet and
    OUT/report.html. Exit code 1 when a task failed (the others are kept).

    Examples:

        asreplay sweep s1.mcap s2.mcap --grid grid.toml --out sweep/ --schemes actual

        asreplay sweep /data/*.mcap --grid grid.toml --samples 64 --out sweep/ --cluster tcp://head:8786
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow/dask
    from replay.sweep import run_sweep

    outcome = run_sweep(
        sessions,
        grid,
        out,
        config=_config(config),
        schemes=_schemes(schemes),
        mapping=mapping,
        samples=samples,
        seed=seed,
        cluster=cluster,
        workers=workers,
        progress=_ui(quiet),
    )
    typer.echo(outcome.render())
    raise typer.Exit(outcome.exit_code)


@app.command("tune")
@handle_errors
def tune_cmd(
    sessions: SessionsArg,
    scheme: Annotated[str, typer.Option("--scheme", help="Scheme id whose parameters are tuned.")],
    params: Annotated[
        str,
        typer.Option(
            "--params",
            "-p",
            help="TABLE.KEY[=LOW:HIGH],... to tune (bounds default to the declared range).",
        ),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Tuning folder (resumable).")],
    objective: Annotated[
        str, typer.Option(help="Metric to minimise (mean over the tuning sessions).")
    ] = "rms_error_pa",
    constraint: Annotated[
        list[str] | None,
        typer.Option(
            "--constraint", help="METRIC <= VALUE on the worst tuning session (repeatable)."
        ),
    ] = None,
    holdout: Annotated[
        list[Path] | None,
        typer.Option("--holdout", help="A held-out session, not tuned on (repeatable)."),
    ] = None,
    budget: Annotated[int, typer.Option(help="At most this many points.")] = 60,
    seed: Annotated[int, typer.Option(help="Seed of the optimiser.")] = 0,
    config: ConfigOpt = None,
    mapping: MappingOpt = None,
    cluster: ClusterOpt = "local",
    workers: WorkersOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Tune a scheme's parameters (differential evolution) over sessions, on dask.

    Writes OUT/best.toml (for `asreplay run --config`), OUT/trials.parquet, OUT/report.html,
    and prints the objective on the tuning and on the held-out sessions.

    Example:

        asreplay tune s1.mcap s2.mcap --scheme actual --params actual.trunk_gain=0.5:2.5
        --constraint "time_saturated_s <= 0.5" --holdout s3.mcap --out tune/
    """
    # lazy: the CLI answers --help and usage errors without loading numba/pyarrow/dask
    from replay.tune import run_tune

    outcome = run_tune(
        sessions,
        scheme,
        params,
        out,
        objective=objective,
        constraints=constraint or [],
        holdout=holdout or [],
        budget=budget,
        seed=seed,
        config=_config(config),
        mapping=mapping,
        cluster=cluster,
        workers=workers,
        progress=_ui(quiet),
    )
    typer.echo(outcome.render())
    raise typer.Exit(outcome.exit_code)


_COMMANDS = {
    "replay",
    "demo",
    "run",
    "synth",
    "import",
    "inspect",
    "config",
    "report",
    "export",
    "compare",
    "nightly",
    "sweep",
    "tune",
}


def _route(argv: list[str]) -> list[str]:
    """``asreplay SESSION ...`` is ``asreplay replay SESSION ...`` (after ``--debug``)."""
    lead = 0
    while lead < len(argv) and argv[lead] == "--debug":
        lead += 1
    rest = argv[lead:]
    if rest and rest[0] not in _COMMANDS and not rest[0].startswith("-"):
        return [*argv[:lead], "replay", *rest]
    return argv


def main() -> None:
    os.environ.setdefault("RERUN_ANALYTICS", "false")
    # SIGTERM from a scheduler behaves like Ctrl-C: atomic writers clean up, exit 130.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    app(args=_route(sys.argv[1:]), prog_name="asreplay")


if __name__ == "__main__":
    main()
