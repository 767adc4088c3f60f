"""The Rerun recording of a run: time series, the 3D seat, the track map and a blueprint (issue #5).

This is the only module of asreplay that imports ``rerun``. It turns a
:class:`replay.results.RunResults` into one recording and sends it to a file
(:func:`write_recording`, what ``--save-rrd`` and the tests use), to a native viewer it spawns
(:func:`spawn_viewer`, ``--open-rerun``) or to a web viewer served on localhost
(:func:`serve_web`, ``--serve``).

What the recording holds
------------------------
Timelines
    ``time``: session time, a duration [s]. ``distance``: lap distance in whole **millimetres**
    (a Rerun sequence timeline; integers only), when the session has ``chassis_distance``.
Entities (all scalar series logged with ``send_columns``, named with their unit)
    ``/world/<w>/accel/x``, ``/world/<w>/accel/y`` [m/s²], ``/world/<w>/roll`` [deg],
    ``/world/<w>/d`` [mm] (trunk displacement), ``/world/<w>/p_lat`` (model),
    ``/world/<w>/p_star`` (haptic 4.4), ``/world/<w>/p_star_filtered`` (haptic 4.5),
    ``/world/<w>/p_lat_perceived`` [kPa] for ``w`` in chassis, cueing; the perceived reference is
    ``/world/chassis/p_lat_perceived``. Per scheme ``/schemes/<id>/p0``, ``p0_delivered``,
    ``y_total``, ``y_perceived`` [kPa], ``/schemes/<id>/pc/<n>`` [bar] for each bladder ``n`` the
    scheme drives, ``/schemes/<id>/solve_time`` [ms] (MPC). Turns: ``/turns/log`` (text log
    of entry, apex, exit with direction and turn id) and ``/turns/direction`` (+1 left, −1
    right, 0 between turns). 3D seat ``/seat/...``, track map ``/track/...``, and ``/about``, a
    text document that states units, scales and whether the recording was decimated.
Units
    Contact (driver-side) pressures are shown in **kPa**, inner bladder pressures ``pc`` in
    **bar** (the unit of the seat's valves and of ``/seat/command``); the unit is in every series
    name. Pressures are divided by 1e3 / 1e5, d multiplied by 1e3 (mm), roll converted to
    degrees, MPC solve times multiplied by 1e3 (ms); nothing else changes the stored SI values,
    and NaN samples (e.g. p0 where a scheme has none) are left out rather than logged.
3D seat and track
    The eight bladders of the thesis's figure 2.1 coloured by inner pressure (viridis,
    0–1.5 bar) and the trunk displaced by d (solid: simulator, wireframe: real car), at 50 Hz;
    the track drawn from chassis x/y, coloured per scheme by its worst |perceived y − reference|
    over each stretch, with a car marker moving over time.
Long sessions
    Up to ``max_full_rate_s`` (10 minutes) every sample is logged. Beyond, each series is cut
    into buckets and only each bucket's minimum and maximum samples are kept (min/max
    decimation: no peak is lost), with the bucket sized so that a series holds no more rows than
    a 10-minute one and the whole recording stays under about 1 GB. The recording says so in
    ``/about`` and ``on_notice`` is told.

Analytics: this module never enables Rerun's usage analytics; the viewer processes it starts get
``CI=1`` (the switch Rerun 0.46 reads to turn its analytics off) and no
``FORCE_RERUN_ANALYTICS``. The SDK itself sends nothing when writing a file.
"""

from __future__ import annotations

import math
import os
import subprocess
import uuid
import webbrowser
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from importers.schema import WORLDS
from replay.atomic import atomic_file
from replay.errors import ConfigError, InputError, OutputError
from replay.palette import (
    FALLBACK_COLOR,
    RGB,
    WORLD_COLORS,
)
from replay.rerun_plan import (
    APP_ID,
    BLADDERS,
    CHUNK_ROWS,
    DISTANCE,
    ERROR_SCALE,
    MAX_FULL_RATE_S,
    PA_PER_KPA,
    PC_COLOR_MAX_PA,
    SEAT_RATE_HZ,
    TIME,
    TRACK_MAX_POINTS,
    TRUNK_CENTER,
    TRUNK_HALF_SIZES,
    VIRIDIS,
    Clock,
    Notice,
    Plan,
    RecordingInfo,
    Series,
    about_text,
    make_plan,
    minmax_indices,
    table_column,
    turn_events,
)
from replay.rerun_viewer import (
    SAVE_HINT,
    WebViewer,
    check_viewer_can_open,
    free_port,
    has_display,
    log_tail,
    rerun_executable,
    start_viewer,
)
from replay.results import RunResults

__all__ = [
    "DISTANCE",
    "MAX_FULL_RATE_S",
    "TIME",
    "RecordingInfo",
    "WebViewer",
    "build_blueprint",
    "minmax_indices",
    "serve_web",
    "spawn_viewer",
    "write_recording",
]

# --------------------------------------------------------------------------------------------
# emitting


def _pieces(n: int, distance: np.ndarray | None) -> list[slice]:
    """Row ranges of at most CHUNK_ROWS, also cut where the lap distance goes back (a new lap).

    Every chunk is then sorted on both timelines, which the viewer's range queries need to
    draw a series against lap distance (unsorted chunks plotted as stray segments).
    """
    cuts = set(range(0, n, CHUNK_ROWS))
    if distance is not None and n > 1:
        cuts.update((np.flatnonzero(np.diff(distance) < 0) + 1).tolist())
    edges = sorted(cuts) + [n]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _rgba(rgb: RGB, alpha: int = 255) -> int:
    return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | alpha


def _colormap(x: np.ndarray, stops: Sequence[RGB], alpha: int = 255) -> np.ndarray:
    """Packed 0xRRGGBBAA colours of ``x`` in [0, 1] (clipped; NaN gives the fallback grey)."""
    x = np.asarray(x, dtype=np.float64)
    nan = ~np.isfinite(x)
    xc = np.clip(np.where(nan, 0.0, x), 0.0, 1.0)
    knots = np.linspace(0.0, 1.0, len(stops))
    chans = [
        np.round(np.interp(xc, knots, [s[k] for s in stops])).astype(np.uint32) for k in range(3)
    ]
    packed = (chans[0] << 24) | (chans[1] << 16) | (chans[2] << 8) | np.uint32(alpha)
    packed[nan] = _rgba(FALLBACK_COLOR, alpha)
    return packed.astype(np.uint32)


class _Emitter:
    def __init__(self, rec: rr.RecordingStream, plan: Plan) -> None:
        self.rec = rec
        self.plan = plan
        self.rows = 0
        self.entities: set[str] = set()

    def indexes(self, clock: Clock, idx: np.ndarray | None) -> list[rr.TimeColumn]:
        t = clock.t_ns if idx is None else clock.t_ns[idx]
        cols = [rr.TimeColumn(TIME, duration=t.astype("timedelta64[ns]"))]
        if clock.distance_mm is not None:
            d = clock.distance_mm if idx is None else clock.distance_mm[idx]
            cols.append(rr.TimeColumn(DISTANCE, sequence=d))
        return cols

    def send(self, path: str, indexes: list[rr.TimeColumn], columns: Any, rows: int) -> None:
        self.rec.send_columns(path, indexes=indexes, columns=columns, strict=True)
        self.rows += rows
        self.entities.add(path)

    def static(self, path: str, archetype: Any) -> None:
        self.rec.log(path, archetype, static=True, strict=True)
        self.entities.add(path)

    # -- series
    def series(self, s: Series) -> bool:
        values = s.values()
        clock = self.plan.clocks[s.table]
        if values.shape != clock.t_ns.shape:
            raise InputError(
                f"{s.table}: column for {s.path} has {values.size} values but {clock.t_ns.size} "
                "time stamps"
            )
        if self.plan.bucket == 1 and np.all(np.isfinite(values)):
            idx = None
            y = values
        else:
            idx = minmax_indices(values, self.plan.bucket)
            if idx.size == 0:
                return False  # e.g. p0 of a scheme that has none: no empty entity
            y = values[idx]
        self.static(s.path, rr.SeriesLines(names=s.name, colors=[s.color], widths=s.width))
        t = clock.t_ns if idx is None else clock.t_ns[idx]
        d = clock.distance_mm
        if d is not None and idx is not None:
            d = d[idx]
        for sl in _pieces(y.size, d):
            indexes = [rr.TimeColumn(TIME, duration=t[sl].astype("timedelta64[ns]"))]
            if d is not None:
                indexes.append(rr.TimeColumn(DISTANCE, sequence=d[sl]))
            self.send(s.path, indexes, rr.Scalars.columns(scalars=y[sl]), y[sl].size)
        return True

    # -- 3D seat
    def seat(self) -> None:
        plan = self.plan
        sid = plan.seat_scheme
        tbl = plan.results.schemes[sid]
        clock = plan.clocks[f"scheme:{sid}"]
        n = clock.t_ns.size
        rate = plan.rate_hz if math.isfinite(plan.rate_hz) and plan.rate_hz > 0 else SEAT_RATE_HZ
        stride = max(1, round(rate / SEAT_RATE_HZ))
        idx = np.arange(0, n, stride)
        self.static("/seat", rr.ViewCoordinates.FLU)
        for num, (col, _label, center, half) in BLADDERS.items():
            path = f"/seat/bladders/{num}"
            if col in tbl.column_names:
                # labelled with the number of figure 2.1 only (names in /about): no overlaps
                self.static(
                    path,
                    rr.Boxes3D(
                        centers=[center],
                        half_sizes=[half],
                        labels=[str(num)],
                        fill_mode=rr.components.FillMode.Solid,
                    ),
                )
                pc = table_column(tbl, col)[idx]
                colors = _colormap(pc / PC_COLOR_MAX_PA, VIRIDIS)
                self.send(
                    path, self.indexes(clock, idx), rr.Boxes3D.columns(colors=colors), idx.size
                )
            else:
                self.static(
                    path,
                    rr.Boxes3D(
                        centers=[center],
                        half_sizes=[half],
                        labels=[f"{num} (not driven by {sid})"],
                        colors=[(*FALLBACK_COLOR, 90)],
                        fill_mode=rr.components.FillMode.MajorWireframe,
                    ),
                )
        models = plan.results.models
        mclock = plan.clocks["models"]
        midx = np.arange(0, mclock.t_ns.size, stride)
        for w, fill, alpha in (
            ("cueing", rr.components.FillMode.Solid, 110),
            ("chassis", rr.components.FillMode.MajorWireframe, 255),
        ):
            col = f"{w}_d"
            if col not in models.column_names:
                continue
            path = f"/seat/trunk/{w}"
            self.static(
                path,
                rr.Ellipsoids3D(
                    centers=[TRUNK_CENTER],
                    half_sizes=[TRUNK_HALF_SIZES],
                    colors=[(*WORLD_COLORS[w], alpha)],
                    fill_mode=fill,
                ),
            )
            d = table_column(models, col)[midx]
            translation = np.zeros((midx.size, 3))
            translation[:, 1] = np.where(np.isfinite(d), d, 0.0)  # d > 0: trunk moves left
            self.send(
                path,
                self.indexes(mclock, midx),
                rr.Transform3D.columns(translation=translation),
                midx.size,
            )

    # -- track map
    def track(self) -> float | None:
        """Log the map; return the top of its error scale [kPa] (None without errors)."""
        plan = self.plan
        session = plan.results.session
        x = session.column("chassis_x").astype(np.float64)
        y = session.column("chassis_y").astype(np.float64)
        pos = np.column_stack([x, -y])  # 2D views draw y down: negate so that north is up
        n = x.size
        stride = max(1, -(-n // TRACK_MAX_POINTS))
        starts = np.arange(0, n, stride)
        finite = np.isfinite(pos).all(axis=1)
        if not finite.any():
            plan.remarks.append("chassis_x/chassis_y have no finite sample: no track map.")
            return None
        extent = float(np.max(np.ptp(pos[finite], axis=0)))
        radius = max(extent / 600.0, 0.3)
        errors: dict[str, np.ndarray] = {}
        if plan.has_reference:
            ref = table_column(plan.results.models, "chassis_p_lat_perceived")
            for sid, tbl in plan.results.schemes.items():
                if "y_perceived" not in tbl.column_names or tbl.num_rows != n:
                    continue
                err = np.abs(table_column(tbl, "y_perceived") - ref) / PA_PER_KPA
                pad = np.full(starts.size * stride, np.nan)
                pad[:n] = err
                blocks = pad.reshape(starts.size, stride)
                with np.errstate(all="ignore"):
                    worst = np.where(
                        np.isfinite(blocks).any(axis=1),
                        np.nanmax(np.where(np.isfinite(blocks), blocks, -np.inf), axis=1),
                        np.nan,
                    )
                errors[sid] = worst
        top: float | None = None
        if errors:
            allv = np.concatenate(list(errors.values()))
            allv = allv[np.isfinite(allv)]
            top = max(float(np.percentile(allv, 99)) if allv.size else 0.0, 0.05)
            for sid, worst in errors.items():
                self.static(
                    f"/track/error/{sid}",
                    rr.Points2D(
                        positions=pos[starts],
                        radii=radius,
                        colors=_colormap(worst / top, ERROR_SCALE),
                    ),
                )
        else:
            self.static(
                "/track/error/none",
                rr.Points2D(positions=pos[starts], radii=radius, colors=[FALLBACK_COLOR]),
            )
        clock = plan.clocks["session"]
        rate = plan.rate_hz if math.isfinite(plan.rate_hz) and plan.rate_hz > 0 else SEAT_RATE_HZ
        cidx = np.arange(0, n, max(1, round(rate / SEAT_RATE_HZ)))
        cidx = cidx[np.isfinite(pos[cidx]).all(axis=1)]
        self.static(
            "/track/car", rr.Points2D.from_fields(radii=radius * 4, colors=[(255, 255, 255)])
        )
        self.send(
            "/track/car",
            self.indexes(clock, cidx),
            rr.Points2D.columns(positions=pos[cidx]),
            cidx.size,
        )
        return top

    # -- turns
    def turns(self) -> int:
        events = turn_events(self.plan.results.turns)
        if not events:
            return 0
        clock = self.plan.clocks["session"]
        t_s = self.plan.results.session.t
        times = np.array([e[0] for e in events])
        idx = np.clip(np.searchsorted(t_s, times), 0, t_s.size - 1)
        indexes = [
            rr.TimeColumn(
                TIME, duration=np.round(times * 1e9).astype("int64").astype("timedelta64[ns]")
            )
        ]
        if clock.distance_mm is not None:
            indexes.append(rr.TimeColumn(DISTANCE, sequence=clock.distance_mm[idx]))
        self.send(
            "/turns/log",
            indexes,
            rr.TextLog.columns(text=[e[1] for e in events], level=["INFO"] * len(events)),
            len(events),
        )
        self.static(
            "/turns/direction",
            rr.SeriesLines(
                names="turn: +1 left, -1 right, 0 straight",
                colors=[(255, 255, 255)],
                widths=1.0,
                interpolation_mode="StepAfter",
            ),
        )
        self.send(
            "/turns/direction",
            indexes,
            rr.Scalars.columns(scalars=np.array([e[2] for e in events], dtype=np.float64)),
            len(events),
        )
        return sum(1 for e in events if e[3] == "entry")


# --------------------------------------------------------------------------------------------
# blueprint


def _ts(name: str, contents: Sequence[str], legend: bool = True) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        name=name,
        origin="/",
        contents=list(contents),
        axis_x=rrb.TimeAxis(link="LinkToGlobal"),  # every plot follows the same time window
        plot_legend=rrb.PlotLegend(visible=legend, corner="RightTop"),
    )


def build_blueprint(plan_or_results: Any, seat_scheme: str | None = None) -> rrb.Blueprint:
    """The blueprint sent with the recording.

    Tabs: *Overview* (chassis vs cueing acceleration and roll, trunk displacement in both
    worlds, lateral pressures), *Perceived vs reference* (every scheme's perceived pressure
    against the chassis reference in one plot), *Schemes* (one column per scheme, time axes
    linked), *3D seat* (bladders coloured by inner pressure, trunk displaced by d, for
    ``seat_scheme``), *Track* (map coloured by perceived-pressure error, when the session has
    x/y) and *About*.
    """
    plan = (
        plan_or_results
        if isinstance(plan_or_results, Plan)
        else make_plan(plan_or_results, seat_scheme, MAX_FULL_RATE_S)
    )
    have = {s.path for s in plan.series}

    def only(paths: Iterable[str]) -> list[str]:
        return [p for p in paths if p in have]

    def world(suffixes: Sequence[str]) -> list[str]:
        return only(f"/world/{w}/{s}" for s in suffixes for w in WORLDS)

    ref = ["/world/chassis/p_lat_perceived"] if plan.has_reference else []
    overview = rrb.Vertical(
        _ts("Lateral acceleration: chassis vs cueing", world(["accel/y"]) + ["/turns/direction"]),
        _ts("Longitudinal acceleration: chassis vs cueing", world(["accel/x"])),
        _ts("Roll: chassis vs cueing", world(["roll"])),
        _ts("Trunk displacement d: both worlds", world(["d"])),
        _ts(
            "Lateral pressure: model and haptic, both worlds",
            world(["p_lat", "p_star", "p_star_filtered"]),
        ),
        _ts("Perceived lateral pressure: reference and platform only", world(["p_lat_perceived"])),
        name="Overview",
    )
    perceived = _ts(
        "Perceived pressure: every scheme vs the reference",
        ref + only(f"/schemes/{sid}/y_perceived" for sid in plan.results.schemes),
    )
    columns = []
    for sid in plan.results.schemes:
        columns.append(
            rrb.Vertical(
                _ts(  # narrow columns: no legend over the data; series names show on hover
                    f"{sid}: p0, delivered, total, perceived y vs reference [kPa]",
                    ref
                    + only(
                        f"/schemes/{sid}/{c}"
                        for c in ("p0", "p0_delivered", "y_total", "y_perceived")
                    ),
                    legend=False,
                ),
                _ts(
                    f"{sid}: inner pressures pc [bar]",
                    only(f"/schemes/{sid}/pc/{n}" for n in BLADDERS),
                    legend=False,
                ),
                name=sid,
            )
        )
    schemes_tab = rrb.Horizontal(*columns, name="Schemes")
    sid = plan.seat_scheme
    seat_tab = rrb.Horizontal(
        rrb.Spatial3DView(
            name=f"3D seat: {sid} (colour = inner pressure, 0–1.5 bar)",
            origin="/seat",
            # from the front left, above the knees: the driver's face, both trunk bladders
            eye_controls=rrb.EyeControls3D(
                position=(0.95, 0.75, 0.85), look_target=(0.05, 0.0, 0.3), eye_up=(0.0, 0.0, 1.0)
            ),
        ),
        rrb.Vertical(
            _ts(
                f"{sid}: inner pressures pc [bar]", only(f"/schemes/{sid}/pc/{n}" for n in BLADDERS)
            ),
            _ts("Trunk displacement d: both worlds", world(["d"])),
        ),
        column_shares=[3, 2],
        name="3D seat",
    )
    tabs: list[Any] = [overview, perceived, schemes_tab, seat_tab]
    if plan.has_track:
        # the seat scheme's error map, or the plain map when there is no reference
        track_contents = [f"/track/error/{sid}", "/track/error/none", "/track/car"]
        tabs.append(
            rrb.Horizontal(
                rrb.Spatial2DView(
                    name=f"Track: |perceived error| of {sid}",
                    origin="/track",
                    contents=track_contents,
                ),
                _ts(f"{sid}: perceived vs reference", ref + only([f"/schemes/{sid}/y_perceived"])),
                name="Track",
            )
        )
    tabs.append(
        rrb.Horizontal(
            rrb.TextDocumentView(name="About this recording", origin="/about"),
            rrb.TextLogView(name="Turns", origin="/turns/log"),
            name="About",
        )
    )
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=0),
        rrb.TimePanel(timeline=TIME, state="collapsed"),  # the plots get the height
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )


# --------------------------------------------------------------------------------------------
# sending


def _emit(rec: rr.RecordingStream, plan: Plan) -> tuple[int, int]:
    em = _Emitter(rec, plan)
    for s in plan.series:
        if not em.series(s):
            plan.remarks.append(f"{s.path}: no finite sample (not logged)")
    em.seat()
    track_top = em.track() if plan.has_track else None
    n_turns = em.turns()
    em.static(
        "/about",
        rr.TextDocument(about_text(plan, track_top, n_turns), media_type=rr.MediaType.MARKDOWN),
    )
    rec.send_blueprint(build_blueprint(plan), make_active=True, make_default=True)
    return len(em.entities), em.rows


def _new_stream(plan: Plan) -> rr.RecordingStream:
    rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4(), send_properties=True)
    meta = plan.results.session.metadata or {}
    name = meta.get("source") or meta.get("source_file")
    if name:
        rec.send_recording_name(Path(str(name)).name)
    return rec


def write_recording(
    results: RunResults,
    path: str | os.PathLike[str],
    *,
    seat_scheme: str | None = None,
    max_full_rate_s: float = MAX_FULL_RATE_S,
    on_notice: Notice | None = None,
) -> RecordingInfo:
    """Write the Rerun recording of ``results`` to ``path`` (.rrd), atomically.

    The file is written beside ``path`` under a temporary name and renamed into place when
    complete, so an interrupted run never leaves a truncated .rrd.

    Parameters
    ----------
    results : RunResults
        A run (``replay.results.load_run`` or the pipeline).
    path : path-like
        The .rrd to write (replaced if it exists).
    seat_scheme : str, optional
        Scheme shown on the 3D seat (default ``actual``, which drives all eight bladders).
    max_full_rate_s : float
        Sessions up to this long [s] are logged at full rate; longer ones are min/max-decimated.
    on_notice : callable, optional
        Called with each notice (decimation, unusable distance) for the terminal.

    Returns
    -------
    RecordingInfo

    Raises
    ------
    ConfigError
        ``seat_scheme`` is not in the run.
    InputError
        A results table is unusable (no time, mismatched lengths).
    OutputError
        The file cannot be written.
    """
    target = Path(path)
    plan = make_plan(results, seat_scheme, max_full_rate_s)
    for note in plan.notices:
        if on_notice is not None:
            on_notice(note)
    try:
        with atomic_file(target) as tmp:
            rec = _new_stream(plan)
            try:
                if not rr.is_enabled(recording=rec):
                    raise OutputError(
                        f"cannot write {target}: Rerun logging is disabled in this environment "
                        "(RERUN=off?); unset it to write the recording"
                    )
                rec.save(tmp)
                entities, rows = _emit(rec, plan)
                rec.flush()
            finally:
                rec.disconnect()  # finalizes the file sink: footer written, file closed
            size = tmp.stat().st_size
            if size == 0:
                raise OutputError(f"the Rerun SDK wrote nothing to {target}")
    except (OSError, RuntimeError, ValueError) as exc:
        if isinstance(exc, (OutputError, InputError, ConfigError)):
            raise
        raise OutputError(f"cannot write the Rerun recording {target}: {exc}") from exc
    return RecordingInfo(
        path=target,
        entities=entities,
        rows=rows,
        decimated=plan.bucket > 1,
        bucket=plan.bucket,
        duration_s=plan.duration_s,
        seat_scheme=plan.seat_scheme,
        bytes=size,
        notices=tuple(plan.notices),
    )


def _stream(plan: Plan, grpc_port: int) -> tuple[int, int]:
    rec = _new_stream(plan)
    try:
        rec.connect_grpc(f"rerun+http://127.0.0.1:{grpc_port}/proxy")
        counts = _emit(rec, plan)
        rec.flush()
    except RuntimeError as exc:
        raise OutputError(f"cannot stream to the viewer on 127.0.0.1:{grpc_port}: {exc}") from exc
    finally:
        rec.disconnect()
    return counts


def spawn_viewer(
    results: RunResults,
    *,
    seat_scheme: str | None = None,
    max_full_rate_s: float = MAX_FULL_RATE_S,
    on_notice: Notice | None = None,
    port: int | None = None,
    memory_limit: str = "75%",
    env: Mapping[str, str] | None = None,
    startup_timeout_s: float = 20.0,
    headless: bool = False,
) -> RecordingInfo:
    """Spawn the native Rerun viewer (listening on 127.0.0.1 only) and stream the recording.

    The viewer keeps running after this returns. Without a display (Linux: neither ``DISPLAY``
    nor ``WAYLAND_DISPLAY``) or if the viewer cannot start, an :class:`OutputError` says so and
    suggests ``--save-rrd``.

    Parameters
    ----------
    results, seat_scheme, max_full_rate_s, on_notice
        As :func:`write_recording`.
    port : int, optional
        Port of the viewer's gRPC server (default: a free one).
    memory_limit : str
        The viewer's memory limit (Rerun syntax: ``75%``, ``16GiB``).
    env : mapping, optional
        Extra environment for the viewer process.
    startup_timeout_s : float
        How long to wait for the viewer to listen [s].
    headless : bool
        Run the viewer without a window (``rerun --headless``: needs a GPU or a software
        Vulkan driver, no display); for automated checks and screenshots.
    """
    plan = make_plan(results, seat_scheme, max_full_rate_s)
    if not headless:
        check_viewer_can_open(env)
    for note in plan.notices:
        if on_notice is not None:
            on_notice(note)
    grpc_port = port or free_port()
    args = [
        rerun_executable(),
        "--bind",
        "127.0.0.1",
        "--port",
        str(grpc_port),
        "--memory-limit",
        memory_limit,
        "--hide-welcome-screen",
        "--expect-data-soon",
        *(["--headless"] if headless else []),
    ]
    proc, log = start_viewer(
        args, [grpc_port], "the Rerun viewer", env, startup_timeout_s, SAVE_HINT
    )
    try:
        entities, rows = _stream(plan, grpc_port)
    except OutputError as exc:
        try:  # the viewer may have died while we streamed (no X server, no GPU)
            died = proc.wait(2.0)
        except subprocess.TimeoutExpired:
            raise OutputError(f"{exc}\n{SAVE_HINT}") from exc
        raise OutputError(
            f"the Rerun viewer exited (code {died}): {log_tail(log)}\n{SAVE_HINT}"
        ) from exc
    status = proc.poll()
    if status is not None and status != 0:
        raise OutputError(f"the Rerun viewer exited (code {status}): {log_tail(log)}\n{SAVE_HINT}")
    return RecordingInfo(
        path=None,
        entities=entities,
        rows=rows,
        decimated=plan.bucket > 1,
        bucket=plan.bucket,
        duration_s=plan.duration_s,
        seat_scheme=plan.seat_scheme,
        notices=tuple(plan.notices),
        pid=proc.pid,
    )


def serve_web(
    results: RunResults,
    *,
    port: int | None = None,
    grpc_port: int | None = None,
    seat_scheme: str | None = None,
    max_full_rate_s: float = MAX_FULL_RATE_S,
    on_notice: Notice | None = None,
    open_browser: bool = True,
    block: bool = True,
    server_memory_limit: str = "2GiB",
    env: Mapping[str, str] | None = None,
    startup_timeout_s: float = 20.0,
) -> WebViewer:
    """Serve the recording in the Rerun web viewer on localhost (127.0.0.1 only).

    Starts ``rerun --serve-web`` bound to 127.0.0.1 (web viewer on ``port``, default 9090 or a
    free port when 9090 is taken; gRPC proxy on ``grpc_port``, default 9876 likewise; 0 picks a
    free port), streams the recording to it, reports the URL through ``on_notice`` and, with
    ``block``, serves until Ctrl-C.

    Returns
    -------
    WebViewer
        ``url`` to open; ``stop()`` ends the server.
    """
    plan = make_plan(results, seat_scheme, max_full_rate_s)
    for note in plan.notices:
        if on_notice is not None:
            on_notice(note)
    port = free_port(9090) if port is None else (port or free_port())
    grpc_port = free_port(9876) if grpc_port is None else (grpc_port or free_port())
    hint = "Write the recording with `--save-rrd FILE.rrd` instead, or pick other ports."
    args = [
        rerun_executable(),
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(port),
        "--server-memory-limit",
        server_memory_limit,
    ]
    proc, _log = start_viewer(
        args, [grpc_port, port], "the Rerun web server", env, startup_timeout_s, hint
    )
    try:
        entities, rows = _stream(plan, grpc_port)
    except BaseException:
        proc.terminate()
        proc.wait(5)
        raise
    grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    url = f"http://127.0.0.1:{port}/?url={quote(grpc_url, safe='')}"
    info = RecordingInfo(
        path=None,
        entities=entities,
        rows=rows,
        decimated=plan.bucket > 1,
        bucket=plan.bucket,
        duration_s=plan.duration_s,
        seat_scheme=plan.seat_scheme,
        notices=tuple(plan.notices),
    )
    viewer = WebViewer(url=url, grpc_url=grpc_url, process=proc, info=info)
    if on_notice is not None:
        on_notice(f"Rerun web viewer: {url}" + (" (Ctrl-C to stop)" if block else ""))
    if open_browser and has_display(env):  # else webbrowser may start lynx in the terminal
        webbrowser.open(url)
    if block:
        viewer.wait()
    return viewer
