"""The Rerun recording of a run: the emitter and the blueprint (issue #5, #10).

This is the only module of asreplay that imports ``rerun``. :mod:`replay.rerun_plan` decides
what the recording holds (entity tree, units, clocks, buckets; Rerun-free); this module sends it
to a file (:func:`write_recording`, what ``--save-rrd`` and the tests use), to a native viewer
(:func:`spawn_viewer`, ``--open-rerun``) or to a web viewer served on localhost
(:func:`serve_web`, ``--serve``), whose processes :mod:`replay.rerun_viewer` starts.

Blueprint
    :func:`blueprint_views` lays out the tabs of :data:`TAB_NAMES`. Each plot is an entity
    subtree of the plan: ``origin`` plus ``$origin/**`` (the perceived reference added on top
    where a plot compares with it), so a view never lists its series a second time; every
    plot's y range is set from the data under the same subtrees
    (:func:`replay.rerun_plan.axis_range`), one range shared where schemes are compared.
3D seat and track
    The eight bladders of the thesis's figure 2.1 coloured by inner pressure (viridis,
    0–1.5 bar) and the trunk displaced by d (solid: cueing, wireframe: chassis), at 50 Hz, one
    seat per scheme; the track drawn from chassis x/y, coloured per scheme by its worst
    |perceived y − reference| over each stretch, with turn labels, a colour legend and a car
    marker moving over time.

Analytics: this module never enables Rerun's usage analytics; the viewer processes get ``CI=1``
(:func:`replay.rerun_viewer.child_env`). The SDK itself sends nothing when writing a file.
"""

from __future__ import annotations

import math
import os
import subprocess
import uuid
import webbrowser
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from importers.plausibility import plausibility_warnings
from importers.schema import WORLDS
from replay.atomic import atomic_file
from replay.decimate import bucket_extremes
from replay.errors import ConfigError, InputError, OutputError
from replay.palette import FALLBACK_COLOR, WORLD_COLORS
from replay.rerun_plan import (
    BASELINE,
    BLADDERS,
    DISTANCE,
    ERROR_SCALE,
    ERRORS,
    MAX_FULL_RATE_S,
    PA_PER_KPA,
    PC_COLOR_MAX_PA,
    PERCEIVED,
    PERCEIVED_WORLDS,
    REFERENCE,
    SEAT,
    TIME,
    TRACK,
    TRACK_MAX_POINTS,
    TRUNK_CENTER,
    TRUNK_HALF_SIZES,
    VIRIDIS,
    Clock,
    RecordingInfo,
    RecordingPlan,
    Series,
    about_text,
    axis_range,
    colormap,
    conflict_events,
    direction_sign,
    make_plan,
    minmax_indices,
    pieces,
    plausibility_lines,
    scheme_contact,
    scheme_pc,
    scheme_solve_time,
    seat_stride,
    track_bounds,
    turn_events,
    turn_name,
    world_pressures,
    world_quantity,
)
from replay.rerun_viewer import (
    SAVE_HINT,
    WebViewer,
    check_viewer_can_open,
    free_port,
    has_display,
    log_tail,
    start_process,
    viewer_args,
    web_server_args,
)
from replay.results import RunResults

__all__ = [
    "DISTANCE",
    "MAX_FULL_RATE_S",
    "TAB_NAMES",
    "TIME",
    "RecordingInfo",
    "WebViewer",
    "blueprint_views",
    "build_blueprint",
    "check_viewer_can_open",
    "minmax_indices",
    "serve_web",
    "spawn_viewer",
    "write_recording",
]

APP_ID = "asreplay"

Notice = Callable[[str], None]


def _col(table: Any, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)


def _column(descriptor: Any, batch: Any) -> list[rr.ComponentColumn]:
    """One component, one instance per row, as ``send_columns`` takes it.

    The same Arrow column and descriptor as ``rr.<Archetype>.columns(<field>=...)`` builds
    (checked in tests/replay/test_rerun_log.py), without its per-call validation, which cost
    ~1 ms per 50 000 scalars and ~60 ms per 180 000 seat colours (benchmarks/rerun.md).
    """
    return [rr.ComponentColumn(descriptor, batch)]


def _metadata(plan: RecordingPlan) -> dict[str, Any]:
    return dict(plan.results.session.metadata or {})


# --------------------------------------------------------------------------------------------
# emitting


@dataclass
class _Prepared:
    y: np.ndarray  # displayed unit
    times: np.ndarray  # timedelta64[ns]
    distance: np.ndarray | None  # lap distance [mm]
    pieces: list[slice]


class _Emitter:
    def __init__(self, rec: rr.RecordingStream, plan: RecordingPlan) -> None:
        self.rec = rec
        self.plan = plan
        self.rows = 0
        self.entities: set[str] = set()
        self._frames: dict[tuple[int, int], list[rr.TimeColumn]] = {}

    def indexes(self, clock: Clock, idx: np.ndarray | None) -> list[rr.TimeColumn]:
        t = clock.t_ns if idx is None else clock.t_ns[idx]
        cols = [rr.TimeColumn(TIME, duration=t.astype("timedelta64[ns]"))]
        if clock.distance_mm is not None:
            d = clock.distance_mm if idx is None else clock.distance_mm[idx]
            cols.append(rr.TimeColumn(DISTANCE, sequence=d))
        return cols

    def frames(self, clock: Clock, stride: int) -> tuple[np.ndarray, list[rr.TimeColumn]]:
        """Every ``stride``-th sample of ``clock`` and its time columns, built once per clock."""
        idx = np.arange(0, clock.t_ns.size, stride)
        key = (id(clock), stride)
        if key not in self._frames:
            self._frames[key] = self.indexes(clock, idx)
        return idx, self._frames[key]

    def send(self, path: str, indexes: list[rr.TimeColumn], columns: Any, rows: int) -> None:
        self.rec.send_columns(path, indexes=indexes, columns=columns, strict=True)
        self.rows += rows
        self.entities.add(path)

    def static(self, path: str, archetype: Any) -> None:
        self.rec.log(path, archetype, static=True, strict=True)
        self.entities.add(path)

    # -- series
    def prepare(self, s: Series) -> _Prepared | None:
        """The samples of ``s`` to log, in its displayed unit (None: no finite sample).

        Rerun-free NumPy and the compiled decimation kernel (which releases the GIL): this runs
        on a worker thread while the main thread sends the previous series.
        """
        raw = s.source()
        clock = self.plan.clocks[s.table]
        if raw.shape != clock.t_ns.shape:
            raise InputError(
                f"{s.table}: column for {s.path} has {raw.size} values but {clock.t_ns.size} "
                "time stamps"
            )
        if self.plan.bucket == 1 and np.all(np.isfinite(raw)):
            idx = None
            kept = raw
        else:
            # the stored SI values are decimated: the unit conversion is increasing, so the
            # same samples are the extremes, and only those are converted
            idx = minmax_indices(raw, self.plan.bucket)
            if idx.size == 0:
                return None  # e.g. p0 of a scheme that has none: no empty entity
            kept = raw[idx]
        y = kept if s.convert is None else s.convert(kept)
        t = clock.t_ns if idx is None else clock.t_ns[idx]
        d = clock.distance_mm
        if d is not None and idx is not None:
            d = d[idx]
        return _Prepared(y, t.view("timedelta64[ns]"), d, pieces(y.size, d))

    def series(self, s: Series, prepared: _Prepared | None = None) -> bool:
        """Send one series (prepared by :meth:`prepare` unless given); False if it is empty."""
        p = self.prepare(s) if prepared is None else prepared
        if p is None:
            return False
        self.static(s.path, rr.SeriesLines(names=s.name, colors=[s.color], widths=s.width))
        self.plan.extents[s.path] = (float(np.min(p.y)), float(np.max(p.y)))  # axis ranges
        for sl in p.pieces:
            indexes = [rr.TimeColumn(TIME, duration=p.times[sl])]
            if p.distance is not None:
                indexes.append(rr.TimeColumn(DISTANCE, sequence=p.distance[sl]))
            scalars = _column(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(p.y[sl]))
            self.send(s.path, indexes, scalars, sl.stop - sl.start)
        return True

    # -- 3D seat
    def seat(self) -> None:
        """One seat per scheme under ``/seat/<id>`` (the scheme selector is the 3D tab's tabs)."""
        plan = self.plan
        stride = seat_stride(plan.rate_hz)
        self.static("/seat", rr.ViewCoordinates.FLU)
        for sid in plan.results.schemes:
            self.seat_of(sid, stride)
        models = plan.results.models
        mclock = plan.clocks["models"]
        midx, mframes = self.frames(mclock, stride)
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
            d = _col(models, col)[midx]
            translation = np.zeros((midx.size, 3))
            translation[:, 1] = np.where(np.isfinite(d), d, 0.0)  # d > 0: trunk moves left
            batch = rr.components.Translation3DBatch(translation)
            self.send(
                path, mframes, _column(rr.Transform3D.descriptor_translation(), batch), midx.size
            )

    def seat_of(self, sid: str, stride: int) -> None:
        plan = self.plan
        tbl = plan.results.schemes[sid]
        clock = plan.clocks[f"scheme:{sid}"]
        idx, frames = self.frames(clock, stride)
        labels: list[str] = []
        where: list[tuple[float, float, float]] = []
        for num, (col, _label, center, half) in BLADDERS.items():
            path = f"/seat/{sid}/bladders/{num}"
            driven = col in tbl.column_names
            # the number sits just outside the box, white on its own point: readable whatever
            # the box's colour (labels on the boxes were dark on dark)
            out = 1.0 if center[1] >= 0 else -1.0
            where.append((center[0], center[1] + out * (half[1] + 0.03), center[2] + half[2]))
            labels.append(str(num) if driven else f"{num} (not driven)")
            if driven:
                self.static(
                    path,
                    rr.Boxes3D(
                        centers=[center], half_sizes=[half], fill_mode=rr.components.FillMode.Solid
                    ),
                )
                pc = _col(tbl, col)[idx]
                colors = rr.components.ColorBatch(colormap(pc / PC_COLOR_MAX_PA, VIRIDIS))
                self.send(path, frames, _column(rr.Boxes3D.descriptor_colors(), colors), idx.size)
            else:
                self.static(
                    path,
                    rr.Boxes3D(
                        centers=[center],
                        half_sizes=[half],
                        labels=[f"{num} (not driven by {sid})"],
                        colors=[(*FALLBACK_COLOR, 90)],
                        fill_mode=rr.components.FillMode.MajorWireframe,
                        show_labels=False,
                    ),
                )
        self.static(
            f"/seat/{sid}/labels",
            rr.Points3D(
                where, labels=labels, colors=[(255, 255, 255)], radii=0.004, show_labels=True
            ),
        )

    # -- track map
    def track(self) -> float | None:
        """Log the map; return the top of its error scale [kPa] (None without errors)."""
        plan = self.plan
        session = plan.results.session
        x = session.column("chassis_x").astype(np.float64)
        y = session.column("chassis_y").astype(np.float64)
        n = x.size

        def pos(idx: np.ndarray) -> np.ndarray:  # 2D views draw y down: north up is −y
            return np.column_stack([x[idx], -y[idx]])

        stride = max(1, -(-n // TRACK_MAX_POINTS))
        starts = np.arange(0, n, stride)
        finite = np.isfinite(x) & np.isfinite(y)
        if not finite.any():
            plan.remarks.append("chassis_x/chassis_y have no finite sample: no track map.")
            return None
        xf, yf = (x, -y) if finite.all() else (x[finite], -y[finite])
        lo = np.array([xf.min(), yf.min()])
        hi = np.array([xf.max(), yf.max()])
        extent = float(np.max(hi - lo))
        del xf, yf
        radius = max(extent / 600.0, 0.3)
        margin = 0.05 * max(extent, 1.0)
        errors: dict[str, np.ndarray] = {}
        if plan.has_reference:
            ref = _col(plan.results.models, "chassis_p_lat_perceived")
            for sid, tbl in plan.results.schemes.items():
                if "y_perceived" not in tbl.column_names or tbl.num_rows != n:
                    continue
                # the worst |error| of a stretch is at its most negative or most positive error
                err = _col(tbl, "y_perceived") - ref
                first, second, some = bucket_extremes(err, stride)
                worst = np.maximum(np.abs(err[first]), np.abs(err[second])) / PA_PER_KPA
                worst[~some] = np.nan
                errors[sid] = worst
                del err
        top: float | None = None
        if errors:
            allv = np.concatenate(list(errors.values()))
            allv = allv[np.isfinite(allv)]
            top = max(float(np.percentile(allv, 99)) if allv.size else 0.0, 0.05)
            for sid, worst in errors.items():
                self.static(
                    f"/track/error/{sid}",
                    rr.Points2D(
                        positions=pos(starts),
                        radii=radius,
                        colors=colormap(worst / top, ERROR_SCALE),
                    ),
                )
        else:
            self.static(
                "/track/error/none",
                rr.Points2D(positions=pos(starts), radii=radius, colors=[FALLBACK_COLOR]),
            )
        legend_bottom = hi[1] + margin
        if top is not None:  # the colour legend, under the track in map units
            knots = np.linspace(0.0, 1.0, 5)
            width = max(float(hi[0] - lo[0]), 1.0) / 10.0
            height = 0.25 * width
            centers = [(lo[0] + (k + 0.5) * width, hi[1] + margin + height / 2) for k in range(5)]
            words = [f"{v * top:.2g}" for v in knots]
            words[-1] = f"≥ {top:.2g} kPa |error|"
            self.static(  # filled discs: Boxes2D draws outlines only
                "/track/legend",
                rr.Points2D(
                    positions=centers, radii=height / 2, colors=colormap(knots, ERROR_SCALE)
                ),
            )
            self.static(  # the numbers under the discs, white (a label takes its point's colour)
                "/track/legend_labels",
                rr.Points2D(
                    positions=[(x, y + 1.3 * height) for x, y in centers],
                    radii=0.01 * height,
                    colors=[(255, 255, 255)],
                    labels=words,
                    show_labels=True,
                ),
            )
            legend_bottom = hi[1] + margin + 2.5 * height + margin
        self.track_labels(x, y, radius)
        plan.track_bounds = (
            float(lo[0] - margin),
            float(hi[0] + margin),
            float(lo[1] - margin),
            float(legend_bottom + margin),
        )
        clock = plan.clocks["session"]
        cidx = np.arange(0, n, seat_stride(plan.rate_hz))
        cidx = cidx[finite[cidx]]
        self.static(
            "/track/car", rr.Points2D.from_fields(radii=radius * 4, colors=[(255, 255, 255)])
        )
        self.send(
            "/track/car",
            self.indexes(clock, cidx),
            _column(rr.Points2D.descriptor_positions(), rr.components.Position2DBatch(pos(cidx))),
            cidx.size,
        )
        return top

    def track_labels(self, x: np.ndarray, y: np.ndarray, radius: float) -> None:
        """``T<id> L/R`` at each corner's apex (its first occurrence), white."""
        turns = self.plan.results.turns
        need = ("turn_id", "direction", "t_apex")
        if turns is None or not turns.num_rows or any(c not in turns.column_names for c in need):
            return
        t_s = self.plan.results.session.t
        seen: set[str] = set()
        where, words = [], []
        for row in turns.select(list(need)).to_pylist():
            tid = str(row["turn_id"])
            ta = row["t_apex"]
            if tid in seen or not isinstance(ta, (int, float)) or not math.isfinite(ta):
                continue
            i = int(np.clip(np.searchsorted(t_s, ta), 0, t_s.size - 1))
            at = np.array([x[i], -y[i]])  # view coordinates: north up
            if not np.all(np.isfinite(at)):
                continue
            seen.add(tid)
            side = {1.0: " L", -1.0: " R"}.get(direction_sign(row["direction"]), "")
            where.append(at)
            words.append(f"{turn_name(tid)}{side}")
        if where:
            self.static(
                "/track/turns",
                rr.Points2D(
                    positions=np.array(where),
                    labels=words,
                    radii=radius * 2.5,
                    colors=[(255, 255, 255)],
                    show_labels=True,
                ),
            )

    # -- scores
    def scores(self) -> None:
        """``/scores``: the score table (markdown) and ``/scores/<id>`` the numbers themselves."""
        plan = self.plan
        if not plan.scores:
            return
        rows = [
            "| scheme | RMS | worst | RMS |",
            "|---|---:|---:|---:|",
        ]
        order = sorted(
            plan.scores.items(), key=lambda kv: (kv[0] != BASELINE, kv[1].session_rms_pa)
        )
        for sid, sc in order:
            worst = turn_name(sc.worst_turn) if sc.worst_turn is not None else "–"
            rows.append(
                f"| {sid} | {sc.session_rms_pa / PA_PER_KPA:.2f} | {worst} | "
                + (
                    f"{sc.worst_turn_rms_pa / PA_PER_KPA:.2f}"
                    if math.isfinite(sc.worst_turn_rms_pa)
                    else "–"
                )
                + " |"
            )
            self.static(
                f"/scores/{sid}",
                rr.AnyValues(
                    session_rms_kpa=sc.session_rms_pa / PA_PER_KPA,
                    worst_turn=sc.worst_turn or "",
                    worst_turn_rms_kpa=sc.worst_turn_rms_pa / PA_PER_KPA,
                ),
            )
        text = (
            "## Scores [kPa]\n\nRMS of perceived y − reference over the session, and the worst "
            "turn with its RMS; best first after the passive seat (platform_only, the baseline "
            "to beat).\n\n" + "\n".join(rows) + "\n"
        )
        self.static("/scores", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))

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
        return sum(1 for e in events if e[3] == "entry")

    # -- platform–seat conflicts (reports/conflict.py)
    def conflicts(self, by_scheme: Mapping[str, list[tuple[float, str]]] | None = None) -> int:
        clock = self.plan.clocks["session"]
        t_s = self.plan.results.session.t
        count = 0
        if by_scheme is None:
            by_scheme = conflict_events(self.plan.results)
        for sid, events in by_scheme.items():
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
                f"/events/conflict/{sid}",
                indexes,
                rr.TextLog.columns(
                    text=[e[1] for e in events],
                    level=["WARN" if k % 2 == 0 else "INFO" for k in range(len(events))],
                ),
                len(events),
            )
            count += len(events) // 2
        return count


# --------------------------------------------------------------------------------------------
# blueprint

#: Tab names, in order (the screenshot script and the tests address tabs by these).
TAB_NAMES = (
    "Overview",
    "Comparison",
    "Schemes",
    "Bladders",
    "3D seat",
    "Track",
    "Around the cursor",
    "By lap distance",
    "Models",
    "About",
)
#: Half-width of the "Around the cursor" window: on ``time`` [s] and on ``distance`` [m].
AROUND_CURSOR_S = 6.0
AROUND_CURSOR_M = 150.0


def _ts(
    plan: RecordingPlan,
    name: str,
    origin: str,
    *,
    also: Sequence[str] = (),
    reference: bool = False,
    legend: bool = True,
    y_range: tuple[float, float] | None | str = "data",
    around_cursor: bool = False,
    by_distance: bool = False,
) -> rrb.TimeSeriesView:
    """A time-series view of the subtree ``origin`` with the y range set from its data.

    Contents: ``$origin/**``, the subtrees ``also`` and, with ``reference``, the perceived
    reference last (white, on top). Every plot follows the same time window (linked x axes);
    ``around_cursor`` shows ±``AROUND_CURSOR_S`` on ``time`` and ±``AROUND_CURSOR_M`` on
    ``distance`` around the cursor instead, so that a turn can be scrubbed by time or by lap
    distance; ``by_distance`` also fixes the x axis to ±``AROUND_CURSOR_M`` of lap distance (on
    the ``distance`` timeline the viewer otherwise opens on a few millimetres).
    """
    roots = [origin, *also, *([REFERENCE] if reference and plan.has_reference else [])]
    contents = ["+ $origin/**", *(f"+ {r}/**" for r in roots[1:])]
    rng = axis_range(plan, roots) if y_range == "data" else y_range
    extra: dict[str, Any] = {}
    if around_cursor:
        extra["time_ranges"] = [
            rrb.VisibleTimeRange(
                TIME,
                start=rrb.TimeRangeBoundary.cursor_relative(seconds=-AROUND_CURSOR_S),
                end=rrb.TimeRangeBoundary.cursor_relative(seconds=AROUND_CURSOR_S),
            ),
            rrb.VisibleTimeRange(
                DISTANCE,
                start=rrb.TimeRangeBoundary.cursor_relative(seq=-round(AROUND_CURSOR_M * 1e3)),
                end=rrb.TimeRangeBoundary.cursor_relative(seq=round(AROUND_CURSOR_M * 1e3)),
            ),
        ]
    if by_distance:  # x range in the timeline's own unit: mm of lap distance
        half = round(AROUND_CURSOR_M * 1e3)
        extra["axis_x"] = rrb.TimeAxis(
            view_range=rr.TimeRange(
                start=rrb.TimeRangeBoundary.cursor_relative(seq=-half),
                end=rrb.TimeRangeBoundary.cursor_relative(seq=half),
            )
        )
    elif not around_cursor:
        extra["axis_x"] = rrb.TimeAxis(link="LinkToGlobal")
    return rrb.TimeSeriesView(
        name=name,
        origin=origin,
        contents=contents,
        axis_y=rrb.ScalarAxis(range=rng, zoom_lock=False) if rng is not None else None,
        # top left: sessions start on a straight, so the legend covers the least data there
        plot_legend=rrb.PlotLegend(visible=legend, corner="LeftTop"),
        **extra,
    )


def blueprint_views(plan: RecordingPlan) -> dict[str, Any]:
    """Every tab of the blueprint by name (:data:`TAB_NAMES`), as Rerun containers.

    Each plot is a subtree of the plan's entity tree (:mod:`replay.rerun_plan`), so what a plot
    shows and the range of its y axis come from the same place. Kept apart from
    :func:`build_blueprint` so that a tab's layout can be read and tested on its own, and the
    screenshot script can open the viewer on any tab.

    Parameters
    ----------
    plan : RecordingPlan
        The recording (:func:`replay.rerun_plan.make_plan`); its axis extents are filled from
        the data where the emitter has not done so.
    """
    schemes = list(plan.results.schemes)
    a_y, d = world_quantity("accel_y"), world_quantity("d")
    contact = {sid: [scheme_contact(sid), f"{PERCEIVED}/{sid}"] for sid in schemes}
    shared_pressure = axis_range(plan, [r for v in contact.values() for r in v] + [REFERENCE])
    shared_perceived = axis_range(plan, [PERCEIVED, REFERENCE])
    shared_error = axis_range(plan, [ERRORS], symmetric=True)
    shared_pc = axis_range(plan, [scheme_pc(sid) for sid in schemes], floor=0.0)
    seat_sid = plan.seat_scheme
    tabs: dict[str, Any] = {}

    def perceived(name: str, **kw: Any) -> rrb.TimeSeriesView:
        return _ts(plan, name, PERCEIVED, reference=True, y_range=shared_perceived, **kw)

    # three plots: on a 1080p screen each is ~290 px high, enough for the viewer to label its
    # y axis every decade step (with six it labelled only 0)
    tabs["Overview"] = rrb.Vertical(
        _ts(plan, "Lateral acceleration a_y [m/s²]: chassis vs cueing", a_y),
        _ts(plan, "Trunk displacement d [mm] (+ = left): chassis vs cueing", d),
        _ts(
            plan,
            "Perceived lateral pressure [kPa]: reference (chassis) vs platform only",
            PERCEIVED_WORLDS,  # platform_only sorts before reference: the reference on top
        ),
        name="Overview",
    )
    compare_views: list[Any] = [
        perceived("Perceived lateral pressure [kPa]: every scheme vs the reference (white)")
    ]
    if plan.has(ERRORS):
        compare_views.append(
            _ts(
                plan,
                "Error y_perceived − reference [kPa]; legend: session RMS (worst turn, its RMS)",
                ERRORS,
                y_range=shared_error,
            )
        )
    tabs["Comparison"] = rrb.Horizontal(
        rrb.Vertical(*compare_views),
        rrb.TextDocumentView(name="Scores", origin="/scores"),
        column_shares=[3, 1],
        name="Comparison",
    )
    tabs["Schemes"] = rrb.Grid(
        *(
            _ts(
                plan,
                f"{sid} [kPa]",
                contact[sid][0],
                also=contact[sid][1:],
                reference=True,
                y_range=shared_pressure,
            )
            for sid in schemes
        ),
        grid_columns=min(4, len(schemes)),
        name="Schemes",
    )
    tabs["Bladders"] = rrb.Grid(
        *(
            _ts(plan, f"{sid} [bar]", scheme_pc(sid), y_range=shared_pc)  # titles fit the cell
            for sid in schemes
        ),
        grid_columns=min(4, len(schemes)),
        name="Bladders",
    )
    seats = []
    for sid in schemes:
        seats.append(
            rrb.Horizontal(
                rrb.Spatial3DView(
                    name=f"{sid}: colour = pc, 0–1.5 bar",
                    origin=SEAT,
                    contents=[f"+ $origin/{sid}/**", "+ $origin/trunk/**"],
                    # from the front left, above the knees: the driver's face, both trunk bladders
                    eye_controls=rrb.EyeControls3D(
                        position=(0.95, 0.75, 0.85),
                        look_target=(0.05, 0.0, 0.3),
                        eye_up=(0.0, 0.0, 1.0),
                    ),
                ),
                rrb.Vertical(
                    _ts(plan, f"{sid}: inner pressure pc [bar]", scheme_pc(sid), y_range=shared_pc),
                    _ts(plan, "Trunk d [mm]: chassis (target) vs cueing", d),
                ),
                column_shares=[3, 2],
                name=sid,
            )
        )
    tabs["3D seat"] = rrb.Tabs(*seats, active_tab=schemes.index(seat_sid), name="3D seat")
    if plan.has_track:
        bounds = plan.track_bounds or track_bounds(plan)
        tracks = []
        for sid in schemes if plan.has_reference else [seat_sid]:
            layer = sid if plan.has_reference else "none"
            tracks.append(
                rrb.Horizontal(
                    rrb.Spatial2DView(
                        name=f"{sid}: worst |perceived error| per stretch",
                        origin=TRACK,
                        # the whole map but the other schemes' error layers
                        contents=["+ $origin/**", "- $origin/error/**", f"+ $origin/error/{layer}"],
                        visual_bounds=rrb.VisualBounds2D(x_range=bounds[:2], y_range=bounds[2:])
                        if bounds
                        else None,
                    ),
                    rrb.Vertical(
                        _ts(
                            plan,
                            f"{sid}: perceived vs reference [kPa]",
                            f"{PERCEIVED}/{sid}",
                            reference=True,
                            y_range=shared_perceived,
                        ),
                        _ts(plan, f"{sid}: error [kPa]", f"{ERRORS}/{sid}", y_range=shared_error),
                    ),
                    column_shares=[3, 2],
                    name=sid,
                )
            )
        start = schemes.index(seat_sid) if plan.has_reference else 0
        tabs["Track"] = rrb.Tabs(*tracks, active_tab=start, name="Track")
    for tab_name, on_distance in (("Around the cursor", False), ("By lap distance", True)):
        if on_distance and plan.clocks["session"].distance_mm is None:
            continue  # no lap distance in this session
        where = (
            f"±{AROUND_CURSOR_M:g} m of lap distance around the cursor (the distance timeline)"
            if on_distance
            else f"±{AROUND_CURSOR_S:g} s around the cursor"
        )
        window: dict[str, Any] = {"around_cursor": True, "by_distance": on_distance}
        tabs[tab_name] = rrb.Vertical(
            perceived(f"Perceived [kPa], {where}", **window),
            _ts(  # the colours of the plot above; the scores are on the Comparison tab
                plan, "Perceived error [kPa]", ERRORS, legend=False, y_range=shared_error, **window
            ),
            _ts(plan, "Lateral acceleration a_y [m/s²]", a_y, **window),
            row_shares=[2, 2, 1],
            name=tab_name,
        )
    solve = [sid for sid in schemes if plan.has(scheme_solve_time(sid))]
    tabs["Models"] = rrb.Grid(
        _ts(
            plan,
            "Longitudinal acceleration a_x [m/s²]: chassis vs cueing",
            world_quantity("accel_x"),
        ),
        _ts(plan, "Roll [deg]: chassis vs cueing", world_quantity("roll")),
        *(
            _ts(plan, f"{w}: trunk model p_lat and haptic p* [kPa]", world_pressures(w))
            for w in WORLDS
        ),
        *(_ts(plan, f"{sid}: QP solve time [ms]", scheme_solve_time(sid)) for sid in solve),
        grid_columns=2,
        name="Models",
    )
    tabs["About"] = rrb.Horizontal(
        rrb.TextDocumentView(name="About this recording", origin="/about"),
        rrb.Vertical(
            rrb.TextLogView(name="Turns: entry, apex, exit", origin="/turns/log"),
            rrb.TextLogView(name="Platform–seat conflicts", origin="/events/conflict"),
        ),
        column_shares=[3, 2],
        name="About",
    )
    return tabs


def build_blueprint(
    plan_or_results: Any, seat_scheme: str | None = None, *, active_tab: str = "Overview"
) -> rrb.Blueprint:
    """The blueprint sent with the recording: the tabs of :func:`blueprint_views`.

    Tabs: *Overview* (a_y, trunk d, perceived reference and platform only), *Comparison*
    (every scheme's perceived pressure with the reference on top in white, the error of each
    on one symmetric scale with its score in the legend, and the score table), *Schemes* (one
    plot per scheme on one shared y scale: p0, delivered, total, perceived vs reference),
    *Bladders* (inner pressures per scheme on one shared bar scale, left thick, right thin,
    colour = bladder group), *3D seat* (one tab per scheme, opening on ``seat_scheme``),
    *Track* (one map per scheme coloured by its error, fitted to the track, turn labels and a
    colour legend), *Around the cursor* and *By lap distance* (the comparison in a window around
    the time cursor, or around the lap-distance cursor on the ``distance`` timeline), *Models* (longitudinal acceleration, roll, model and haptic pressures,
    MPC solve times) and *About* (units, vocabulary, the turns log).

    Parameters
    ----------
    plan_or_results : RecordingPlan or RunResults
    seat_scheme : str, optional
        The scheme the 3D seat and track tabs open on.
    active_tab : str
        The tab the viewer opens on (one of :data:`TAB_NAMES`).
    """
    plan = (
        plan_or_results
        if isinstance(plan_or_results, RecordingPlan)
        else make_plan(plan_or_results, seat_scheme, MAX_FULL_RATE_S)
    )
    tabs = blueprint_views(plan)
    if active_tab not in tabs:
        raise ConfigError(f"no tab {active_tab!r} in this recording; it has: {', '.join(tabs)}")
    return rrb.Blueprint(
        rrb.Tabs(*tabs.values(), active_tab=list(tabs).index(active_tab)),
        # the plots get the height; opened on the distance tab, the distance timeline is active
        rrb.TimePanel(
            timeline=DISTANCE if active_tab == "By lap distance" else TIME, state="collapsed"
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )


def _plausibility_lines(meta: dict[str, Any]) -> list[str]:
    """The plausibility gate's warnings (relaxed or borderline checks) for the About page."""
    return plausibility_lines(plausibility_warnings(meta))


# --------------------------------------------------------------------------------------------
# sending


def _emit(rec: rr.RecordingStream, plan: RecordingPlan) -> tuple[int, int]:
    em = _Emitter(rec, plan)
    # two workers beside the sending thread: the conflict intervals (compiled, GIL released)
    # and the next series' decimation, one series ahead (two in memory at most)
    with ThreadPoolExecutor(max_workers=2, thread_name_prefix="asreplay-rerun") as pool:
        conflicts = pool.submit(conflict_events, plan.results)
        ahead: Future[_Prepared | None] | None = None
        for k, s in enumerate(plan.series):
            current = ahead if ahead is not None else pool.submit(em.prepare, s)
            nxt = plan.series[k + 1] if k + 1 < len(plan.series) else None
            ahead = pool.submit(em.prepare, nxt) if nxt is not None else None
            prepared = current.result()
            if prepared is None:
                plan.remarks.append(f"{s.path}: no finite sample (not logged)")
            else:
                em.series(s, prepared)
            del prepared, current
        em.seat()
        track_top = em.track() if plan.has_track else None
        by_scheme = conflicts.result()
    n_turns = em.turns()
    em.scores()
    em.conflicts(by_scheme)
    em.static(
        "/about",
        rr.TextDocument(
            about_text(plan, track_top, n_turns, plausibility_warnings(_metadata(plan))),
            media_type=rr.MediaType.MARKDOWN,
        ),
    )
    rec.send_blueprint(build_blueprint(plan), make_active=True, make_default=True)
    return len(em.entities), em.rows


def _new_stream(plan: RecordingPlan) -> rr.RecordingStream:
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
        Scheme the 3D seat and track tabs open on (default ``actual``, which drives all eight
        bladders); every scheme has its seat and map.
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


# --------------------------------------------------------------------------------------------
# viewers


def _stream(plan: RecordingPlan, grpc_port: int) -> tuple[int, int]:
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
    results : RunResults
        A run (``replay.results.load_run`` or the pipeline).
    seat_scheme : str, optional
        Scheme the 3D seat and track tabs open on (default ``actual``).
    max_full_rate_s : float
        Sessions up to this long [s] are logged at full rate; longer ones are min/max-decimated.
    on_notice : callable, optional
        Called with each notice (decimation, unusable distance, the URL) for the terminal.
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
    args = viewer_args(grpc_port, memory_limit, headless)
    proc, log = start_process(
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

    Parameters
    ----------
    results : RunResults
        A run (``replay.results.load_run`` or the pipeline).
    port : int, optional
        Port of the web viewer (None: 9090 or a free one; 0: a free one).
    grpc_port : int, optional
        Port of the gRPC proxy the recording is streamed to (None: 9876 or a free one; 0: a
        free one).
    seat_scheme : str, optional
        Scheme the 3D seat and track tabs open on (default ``actual``).
    max_full_rate_s : float
        Sessions up to this long [s] are logged at full rate; longer ones are min/max-decimated.
    on_notice : callable, optional
        Called with each notice (decimation, unusable distance, the URL) for the terminal.
    open_browser : bool
        Open the URL in a browser when there is a display.
    block : bool
        Serve until Ctrl-C before returning.
    server_memory_limit : str
        The server's memory limit (Rerun syntax: ``2GiB``, ``50%``).
    env : mapping, optional
        Extra environment for the server process.
    startup_timeout_s : float
        How long to wait for the server to listen [s].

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
    args = web_server_args(grpc_port, port, server_memory_limit)
    proc, _log = start_process(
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
