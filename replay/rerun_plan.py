"""What the Rerun recording of a run holds: entity tree, units, clocks and buckets (issue #5, #10).

Rerun-free: this module decides what goes into the recording and where; ``replay.rerun_log``
(the only module that imports ``rerun``) sends it, and lays out the blueprint from the subtrees
named here (each view is an ``origin`` and ``$origin/**``, plus the reference drawn on top).

Timelines
    ``time``: session time, a duration [s]. ``distance``: lap distance in whole **millimetres**
    (a Rerun sequence timeline; integers only), when the session has ``chassis_distance``.
Entity tree (scalar series; short legend names, units in the view titles)
    One subtree per plot, so that a view is its origin and everything below it:

    ``/world/accel_x/<w>``, ``/world/accel_y/<w>`` [m/s²], ``/world/roll/<w>`` [deg],
    ``/world/d/<w>`` [mm] (trunk displacement) for ``w`` in chassis, cueing;
    ``/world/<w>/p_lat`` (trunk model), ``/world/<w>/p_star`` (haptic 4.4),
    ``/world/<w>/p_star_filtered`` (haptic 4.5) [kPa]; ``/world/perceived/platform_only`` (the
    cueing perceived pressure, the passive seat) and ``/world/perceived/reference`` (the chassis
    perceived pressure W_hp·p'_ch, white, drawn on top) [kPa].
    Per scheme ``/schemes/<id>/contact/p0``, ``p0_delivered``, ``y_total`` [kPa],
    ``/schemes/<id>/pc/<n>`` [bar] for each bladder ``n`` the scheme drives,
    ``/schemes/<id>/solve_time`` [ms] (MPC). The comparison: ``/compare/perceived/<id>`` (the
    scheme's perceived y [kPa], legend = its id), ``/compare/error/<id>`` = ``y_perceived −
    reference`` [kPa] for ``platform_only`` and each scheme (its legend name carries the score),
    ``/scores`` (the score table, markdown) and ``/scores/<id>`` (``session_rms_kpa``,
    ``worst_turn``, ``worst_turn_rms_kpa``). Platform–seat conflicts: ``/events/conflict/<id>``
    (text log, WARN at each start with its kind and peak, INFO at its end; reports/conflict.py).
    Turns: ``/turns/log`` (entry, apex, exit with the time, direction and turn id). 3D seats
    ``/seat/<id>/bladders/<n>``, ``/seat/<id>/labels``, ``/seat/trunk/<w>``; track map
    ``/track/error/<id>``, ``/track/legend``, ``/track/legend_labels``, ``/track/turns``,
    ``/track/car``; ``/about``, a text document that states units, words, scales and whether
    the recording was decimated.
Units
    Contact (driver-side) pressures are shown in **kPa**, inner bladder pressures ``pc`` in
    **bar** (the unit of the seat's valves); the unit is in every view title. Pressures are
    divided by 1e3 / 1e5, d multiplied by 1e3 (mm), roll converted to degrees, MPC solve times
    multiplied by 1e3 (ms); nothing else changes the stored SI values, and NaN samples (e.g. p0
    where a scheme has none) are left out rather than logged.
Long sessions
    Up to ``max_full_rate_s`` (10 minutes) every sample is logged. Beyond, each series is cut
    into buckets and only each bucket's minimum and maximum samples are kept (min/max
    decimation with :func:`replay.decimate.bucket_extremes`: no peak is lost), with the bucket
    sized so that a series holds no more rows than a 10-minute one and the whole recording
    stays under about 1 GB (:func:`bucket_for`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from importers.schema import WORLDS
from replay.decimate import bucket_extremes
from replay.errors import ConfigError, InputError
from replay.palette import (
    BLADDER_GROUP_COLORS,
    FALLBACK_COLOR,
    RGB,
    VIEWER_REFERENCE_COLOR,
    WORLD_COLORS,
    scheme_color,
    shade,
)
from replay.results import RunResults
from reports.conflict import conflict_intervals
from reports.metrics import rms
from reports.seat_checks import scheme_conflict

__all__ = [
    "BASELINE",
    "BLADDERS",
    "DISTANCE",
    "MAX_FULL_RATE_S",
    "REFERENCE",
    "TIME",
    "Clock",
    "RecordingInfo",
    "RecordingPlan",
    "Score",
    "Series",
    "about_text",
    "axis_range",
    "bucket_for",
    "colormap",
    "conflict_events",
    "make_plan",
    "minmax_indices",
    "pieces",
    "turn_events",
    "turn_name",
]

TIME = "time"
DISTANCE = "distance"

#: Sessions up to this long are logged at full rate [s] (issue #5: 10 minutes).
MAX_FULL_RATE_S = 600.0
#: What a recording may weigh [bytes]; long sessions are decimated to stay below.
SIZE_BUDGET_BYTES = 1.0e9
#: Measured size of one scalar row with both timelines in a written .rrd (benchmarks/rerun.md):
#: 16-byte row id + two 8-byte time values + the float64, LZ4-compressed by the SDK.
BYTES_PER_ROW = 26.0
#: Rate of the 3D seat colours, the trunk pose and the car marker [Hz]: the viewer draws
#: frames, not samples, and 50 frames/s is smooth; the plots keep the full rate.
SEAT_RATE_HZ = 50.0
#: Rows per ``send_columns`` call of a series: 600k-row chunks took 5x longer to write than
#: 50k-row ones in our measurements (benchmarks/rerun.md), and the viewer pages them better.
CHUNK_ROWS = 50_000
#: Points of the track map per scheme (the worst error of each stretch is kept).
TRACK_MAX_POINTS = 20_000
#: Top of the seat's inner-pressure colour scale [Pa]: BladderParameters.ceiling_pa (1.5 bar).
PC_COLOR_MAX_PA = 1.5e5

PA_PER_KPA = 1.0e3
PA_PER_BAR = 1.0e5

#: Id of the passive seat (the platform alone) in turns.parquet and in the error plot.
BASELINE = "platform_only"

# -- the entity tree: one subtree per plot (the blueprint's view origins)
#: The chassis and cueing perceived pressures; the reference sorts last, so it is drawn on top.
PERCEIVED_WORLDS = "/world/perceived"
#: The perceived reference W_hp·p'_ch (chassis), overlaid on every perceived-pressure plot.
REFERENCE = f"{PERCEIVED_WORLDS}/reference"
PLATFORM_ONLY = f"{PERCEIVED_WORLDS}/{BASELINE}"
#: Every scheme's perceived y, one series per scheme.
PERCEIVED = "/compare/perceived"
#: y_perceived − reference of the passive seat and of each scheme.
ERRORS = "/compare/error"
SEAT = "/seat"
TRACK = "/track"


def world_quantity(quantity: str) -> str:
    """``/world/<quantity>``: the subtree of one quantity (accel_x, accel_y, roll, d), both worlds."""
    return f"/world/{quantity}"


def world_pressures(world: str) -> str:
    """``/world/<w>``: a world's trunk-model and haptic pressures."""
    return f"/world/{world}"


def scheme_contact(sid: str) -> str:
    """``/schemes/<id>/contact``: a scheme's p0, delivered and total contact pressures."""
    return f"/schemes/{sid}/contact"


def scheme_pc(sid: str) -> str:
    """``/schemes/<id>/pc``: a scheme's inner bladder pressures, one series per bladder."""
    return f"/schemes/{sid}/pc"


def scheme_solve_time(sid: str) -> str:
    """``/schemes/<id>/solve_time``: the MPC's QP solve times."""
    return f"/schemes/{sid}/solve_time"


#: Bladders as in the thesis's figure 2.1 (seat frame, ISO 8855: x forward, y left, z up):
#: number -> (scheme column, label, centre [m], half size [m]). 2/5 press the trunk's sides,
#: 1/6 the legs' sides, 3/4 the back, 7/8 the seat pan.
BLADDERS: dict[int, tuple[str, str, tuple[float, float, float], tuple[float, float, float]]] = {
    1: ("pc_leg_left", "1 leg left", (0.30, 0.20, 0.12), (0.13, 0.02, 0.05)),
    2: ("pc_trunk_left", "2 trunk left", (0.02, 0.21, 0.36), (0.07, 0.02, 0.12)),
    3: ("pc_back_left", "3 back left", (-0.08, 0.08, 0.40), (0.02, 0.07, 0.14)),
    4: ("pc_back_right", "4 back right", (-0.08, -0.08, 0.40), (0.02, 0.07, 0.14)),
    5: ("pc_trunk_right", "5 trunk right", (0.02, -0.21, 0.36), (0.07, 0.02, 0.12)),
    6: ("pc_leg_right", "6 leg right", (0.30, -0.20, 0.12), (0.13, 0.02, 0.05)),
    7: ("pc_seat_left", "7 seat pan left", (0.14, 0.09, 0.04), (0.14, 0.07, 0.02)),
    8: ("pc_seat_right", "8 seat pan right", (0.14, -0.09, 0.04), (0.14, 0.07, 0.02)),
}
#: Short legend labels of the bladders: the number of figure 2.1, the group, L or R.
BLADDER_SHORT = {
    n: f"{n} {col.split('_')[1]} {col.split('_')[2][0].upper()}"
    for n, (col, *_r) in BLADDERS.items()
}
#: The trunk: an ellipsoid between bladders 2 and 5, displaced laterally by d.
TRUNK_CENTER = (0.04, 0.0, 0.33)  # sits on the seat pan, widest at the trunk bladders
TRUNK_HALF_SIZES = (0.10, 0.17, 0.25)

#: Colour scales: viridis for inner pressure, green-yellow-red for perceived-pressure error.
VIRIDIS: tuple[RGB, ...] = (
    (68, 1, 84),
    (59, 82, 139),
    (33, 145, 140),
    (94, 201, 98),
    (253, 231, 37),
)
ERROR_SCALE: tuple[RGB, ...] = (
    (26, 150, 65),
    (166, 217, 106),
    (255, 255, 191),
    (253, 174, 97),
    (215, 25, 28),
)

#: Axis ranges get this fraction of the data's span as margin on each side.
AXIS_MARGIN = 0.06
#: The viewer labels a y axis only at multiples of a power of ten, and only those about 16 px
#: apart or more: on a ~250 px plot, the power of ten with at most this many steps in the range.
LABELLED_STEPS = 14


# --------------------------------------------------------------------------------------------
# public results


@dataclass(frozen=True)
class RecordingInfo:
    """What a recording holds.

    Attributes
    ----------
    path : Path or None
        The .rrd written (None when streamed to a viewer).
    entities : int
        Entity paths with data (series, seat parts, track, text).
    rows : int
        Time-stamped rows sent, all entities together.
    decimated : bool
        Whether the series were min/max-decimated (session longer than ``max_full_rate_s``).
    bucket : int
        Samples per min/max bucket (1 = full rate).
    duration_s : float
        Session duration [s].
    seat_scheme : str
        Scheme the 3D seat and track tabs open on.
    bytes : int
        Size of the written file [bytes] (0 when streamed).
    notices : tuple of str
        What the caller should tell the user (decimation, missing parts).
    pid : int or None
        Process id of the viewer ``spawn_viewer`` started (it keeps running).
    """

    path: Path | None
    entities: int
    rows: int
    decimated: bool
    bucket: int
    duration_s: float
    seat_scheme: str
    bytes: int = 0
    notices: tuple[str, ...] = ()
    pid: int | None = None


@dataclass(frozen=True)
class Score:
    """A scheme's score in the recording (the figures of the reports, from the Parquet results).

    Attributes
    ----------
    session_rms_pa : float
        RMS of ``y_perceived − reference`` over the whole session, full rate [Pa].
    worst_turn : str or None
        Id of the turn with the largest per-turn ``rms_err_perceived`` (None without turns).
    worst_turn_rms_pa : float
        That turn's ``rms_err_perceived`` from turns.parquet [Pa] (NaN without turns).
    """

    session_rms_pa: float
    worst_turn: str | None
    worst_turn_rms_pa: float

    def label(self) -> str:
        """``2.30 (worst T4 3.10)``: the error plot's legend (title: RMS, worst turn [kPa])."""
        text = f"{self.session_rms_pa / PA_PER_KPA:.2f}"
        if self.worst_turn is not None and math.isfinite(self.worst_turn_rms_pa):
            text += (
                f" (worst {turn_name(self.worst_turn)} {self.worst_turn_rms_pa / PA_PER_KPA:.2f})"
            )
        return text


def turn_name(turn_id: Any) -> str:
    """``T4`` for a numeric turn id, the id itself when it is already a name (``T04``).

    Parameters
    ----------
    turn_id : int or str
        A ``turn_id`` of turns.parquet.
    """
    text = str(turn_id)
    return text if text[:1].isalpha() else f"T{text}"


# --------------------------------------------------------------------------------------------
# decimation


def minmax_indices(values: np.ndarray, bucket: int) -> np.ndarray:
    """Indices of the minimum and maximum of each ``bucket``-sample stretch, in time order.

    NaN samples are ignored; a stretch of NaN only contributes nothing. With ``bucket == 1``
    this is every finite sample.

    Parameters
    ----------
    values : ndarray
        One series, float [any unit].
    bucket : int
        Samples per stretch (≥ 1).

    Returns
    -------
    ndarray of int64
        Sorted, unique sample indices (at most 2 per stretch).
    """
    v = np.asarray(values, dtype=np.float64)
    if bucket <= 1:
        return np.flatnonzero(np.isfinite(v)).astype(np.int64)
    first, second, finite = bucket_extremes(v, bucket)
    if not finite.all():
        first, second = first[finite], second[finite]
    both = np.empty((first.size, 2), dtype=np.int64)
    both[:, 0], both[:, 1] = first, second
    distinct = both[:, 1] != both[:, 0]  # a flat stretch gives one sample, not a duplicate
    if distinct.all():
        return both.reshape(-1)
    keep = np.ones(both.shape, dtype=bool)
    keep[:, 1] = distinct
    return both[keep]


def bucket_for(
    n_samples: int,
    duration_s: float,
    rate_hz: float,
    n_series: int,
    max_full_rate_s: float,
    fixed_rows: int = 0,
) -> int:
    """Samples per min/max bucket: 1 up to ``max_full_rate_s``, else enough to fit the budget.

    Parameters
    ----------
    n_samples : int
        Samples of the session.
    duration_s : float
        Session duration [s].
    rate_hz : float
        Session rate [Hz].
    n_series : int
        Scalar series in the recording (the size budget is shared among them).
    max_full_rate_s : float
        Longest session logged at full rate [s].
    fixed_rows : int
        Rows the recording holds whatever the bucket (the 3D seats, the trunks and the car at
        ``SEAT_RATE_HZ``): they take their share of the size budget first.
    """
    if duration_s <= max_full_rate_s or n_samples < 4:
        return 1
    rows_10min = max_full_rate_s * rate_hz if math.isfinite(rate_hz) else n_samples
    series_budget = max(SIZE_BUDGET_BYTES - BYTES_PER_ROW * fixed_rows, 0.0)
    rows_budget = series_budget / (BYTES_PER_ROW * max(n_series, 1))
    rows = max(min(rows_10min, rows_budget), 2.0)
    return max(2, math.ceil(n_samples / (rows / 2.0)))  # each bucket keeps ≤ 2 samples


def pieces(n: int, distance: np.ndarray | None) -> list[slice]:
    """Row ranges of at most CHUNK_ROWS, also cut where the lap distance goes back (a new lap).

    Every chunk is then sorted on both timelines, which the viewer's range queries need to
    draw a series against lap distance (unsorted chunks plotted as stray segments).

    Parameters
    ----------
    n : int
        Rows of the series.
    distance : ndarray or None
        Its lap distance [mm], or None without a distance timeline.
    """
    cuts = set(range(0, n, CHUNK_ROWS))
    if distance is not None and n > 1:
        cuts.update((np.flatnonzero(np.diff(distance) < 0) + 1).tolist())
    edges = sorted(cuts) + [n]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def colormap(x: np.ndarray, stops: Sequence[RGB], alpha: int = 255) -> np.ndarray:
    """Packed 0xRRGGBBAA colours of ``x`` in [0, 1] (clipped; NaN gives the fallback grey).

    Parameters
    ----------
    x : ndarray
        Positions on the scale [1].
    stops : sequence of RGB
        Colours at evenly spaced knots from 0 to 1.
    alpha : int
        Opacity, 0–255.
    """
    x = np.asarray(x, dtype=np.float64)
    nan = ~np.isfinite(x)
    xc = np.clip(np.where(nan, 0.0, x), 0.0, 1.0)
    knots = np.linspace(0.0, 1.0, len(stops))
    chans = [
        np.round(np.interp(xc, knots, [s[k] for s in stops])).astype(np.uint32) for k in range(3)
    ]
    packed = (chans[0] << 24) | (chans[1] << 16) | (chans[2] << 8) | np.uint32(alpha)
    packed[nan] = rgba(FALLBACK_COLOR, alpha)
    return packed.astype(np.uint32)


def rgba(rgb: RGB, alpha: int = 255) -> int:
    """``rgb`` and ``alpha`` (0–255) packed as 0xRRGGBBAA."""
    return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | alpha


# --------------------------------------------------------------------------------------------
# the plan: what goes into the recording


@dataclass
class Series:
    """One scalar series: where it goes, how it looks and how to read its values.

    Attributes
    ----------
    path : str
        Entity path.
    name : str
        Legend name.
    color : RGB
        Line colour.
    table : str
        ``session``, ``models`` or ``scheme:<id>``: which time column (clock) it uses.
    source : callable
        Returns the stored values in SI units, read when the series is sent (a one-hour run
        does not fit in memory twice); zero-copy where Arrow allows.
    width : float
        Line width [px].
    convert : callable or None
        The unit conversion to the displayed unit, increasing (a division or multiplication by
        a positive constant, or radians to degrees): the min/max samples of a stretch are the
        same before and after it, so the emitter converts only the samples it keeps.
    """

    path: str
    name: str
    color: RGB
    table: str
    source: Callable[[], np.ndarray]
    width: float = 1.5
    convert: Callable[[np.ndarray], np.ndarray] | None = None

    def values(self) -> np.ndarray:
        """The whole series in its displayed unit [see the entity tree]."""
        raw = self.source()
        return raw if self.convert is None else self.convert(raw)


@dataclass
class Clock:
    """A table's time stamps [ns] and lap distance [mm] (None without a distance timeline)."""

    t_ns: np.ndarray
    distance_mm: np.ndarray | None


@dataclass
class RecordingPlan:
    """Everything the recording holds, decided before anything is sent."""

    results: RunResults
    seat_scheme: str
    bucket: int
    duration_s: float
    rate_hz: float
    clocks: dict[str, Clock]
    series: list[Series]
    has_track: bool
    has_reference: bool
    scores: dict[str, Score] = field(default_factory=dict)  # BASELINE first, then the schemes
    #: finite (min, max) of each series as logged (filled by the emitter, else computed)
    extents: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: what the track view shows: (x_min, x_max, y_min, y_max) in view coordinates [m]
    track_bounds: tuple[float, float, float, float] | None = None
    max_full_rate_s: float = MAX_FULL_RATE_S
    notices: list[str] = field(default_factory=list)
    remarks: list[str] = field(default_factory=list)  # for /about only

    def under(self, *roots: str) -> list[str]:
        """Paths of the series in the subtrees ``roots`` (each root itself included).

        Parameters
        ----------
        *roots : str
            Entity paths, as a view's origin or a ``+ path/**`` query names them.
        """
        return [s.path for s in self.series if any(_within(s.path, r) for r in roots)]

    def has(self, root: str) -> bool:
        """Whether any series lives in the subtree ``root``."""
        return any(_within(s.path, root) for s in self.series)


def _within(path: str, root: str) -> bool:
    return path == root or path.startswith(root.rstrip("/") + "/")


def _col(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)


def _make_clock(t: np.ndarray, t_session: np.ndarray, distance: np.ndarray | None) -> Clock:
    t_ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    dist = None
    if distance is not None:
        if t.shape == t_session.shape and np.array_equal(t, t_session):
            d = distance
        else:  # a table on another clock: nearest session sample (a lap reset stays a step)
            i = np.clip(np.searchsorted(t_session, t), 0, t_session.size - 1)
            d = distance[i]
        dist = np.round(d * 1e3).astype(np.int64)
    return Clock(t_ns=t_ns, distance_mm=dist)


def _check_table(name: str, table: pa.Table) -> None:
    if "t" not in table.column_names:
        raise InputError(f"{name} has no time column 't'; columns: {', '.join(table.column_names)}")
    if table.num_rows < 2:
        raise InputError(f"{name} has {table.num_rows} row(s); at least 2 are needed to replay")
    t = _col(table, "t")
    bad = np.flatnonzero(~np.isfinite(t) | np.r_[False, ~(np.diff(t) > 0)])
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{name}: time 't' is not finite and increasing at row {i} (t = {t[i]!r})")


def make_plan(
    results: RunResults, seat_scheme: str | None, max_full_rate_s: float = MAX_FULL_RATE_S
) -> RecordingPlan:
    """The plan of the recording of ``results``: series, clocks, bucket, scores, notices.

    Parameters
    ----------
    results : RunResults
        A run (``replay.results.load_run`` or the pipeline).
    seat_scheme : str or None
        Scheme the 3D seat and track tabs open on (None: ``actual`` if present, else the first).
    max_full_rate_s : float
        Sessions up to this long [s] are logged at full rate; longer ones are min/max-decimated.

    Raises
    ------
    ConfigError
        ``seat_scheme`` is not in the run, or ``max_full_rate_s`` is not positive.
    InputError
        A results table is unusable (no time, too short, time not increasing).
    """
    if not isinstance(results, RunResults):
        raise InputError(f"write_recording needs a RunResults, got {type(results).__name__}")
    if not (max_full_rate_s > 0):
        raise ConfigError(f"max_full_rate_s = {max_full_rate_s!r} must be > 0 [s]")
    session = results.session
    if not results.schemes:
        raise InputError("the run has no scheme results: nothing to compare in the recording")
    if seat_scheme is None:
        seat_scheme = "actual" if "actual" in results.schemes else next(iter(results.schemes))
    elif seat_scheme not in results.schemes:
        raise ConfigError(
            f"seat scheme {seat_scheme!r} is not in this run; it has: {', '.join(results.schemes)}"
        )
    t_s = session.t
    n = t_s.size
    _check_table("models", results.models)
    for sid, tbl in results.schemes.items():
        _check_table(f"scheme {sid!r}", tbl)

    notices: list[str] = []
    remarks: list[str] = []
    distance = None
    if session.has("chassis_distance"):
        distance = session.column("chassis_distance").astype(np.float64)
        if not np.all(np.isfinite(distance)):
            i = int(np.flatnonzero(~np.isfinite(distance))[0])
            notices.append(
                f"chassis_distance is not finite at sample {i} (t = {t_s[i]:.3f} s): "
                "no lap-distance timeline in the recording"
            )
            distance = None
    clocks = {"session": _make_clock(t_s, t_s, distance)}
    clocks["models"] = _shared_clock(clocks["session"], _col(results.models, "t"), t_s, distance)
    for sid, tbl in results.schemes.items():
        clocks[f"scheme:{sid}"] = _shared_clock(clocks["session"], _col(tbl, "t"), t_s, distance)

    has_reference = "chassis_p_lat_perceived" in results.models.column_names
    series = _world_series(results) + _scheme_series(results)
    scores = _scores(results) if has_reference else {}
    if has_reference:
        series += _error_series(results, scores, remarks)
    has_track = session.has("chassis_x") and session.has("chassis_y")
    if not has_track:
        remarks.append("The session has no chassis_x/chassis_y: no track map.")
    if not has_reference:
        remarks.append("models has no chassis_p_lat_perceived: no perceived-pressure reference.")
    duration = session.duration_s
    rate = session.rate_hz
    bucket = bucket_for(
        n, duration, rate, len(series), max_full_rate_s, _frame_rows(results, rate, has_track)
    )
    if bucket > 1:
        rows = 2 * -(-n // bucket)
        notices.append(
            f"the session lasts {minutes(duration)} (> {minutes(max_full_rate_s)}): the "
            f"time series are min/max-decimated in buckets of {bucket} samples "
            f"(≤ {rows} rows per series instead of {n}; every peak is kept) to keep the "
            f"recording under about {SIZE_BUDGET_BYTES / 1e9:.0f} GB; the Parquet results keep "
            "every sample"
        )
    return RecordingPlan(
        results=results,
        seat_scheme=seat_scheme,
        bucket=bucket,
        duration_s=duration,
        rate_hz=rate,
        clocks=clocks,
        series=series,
        has_track=has_track,
        has_reference=has_reference,
        scores=scores,
        max_full_rate_s=max_full_rate_s,
        notices=notices,
        remarks=remarks,
    )


def seat_stride(rate_hz: float) -> int:
    """Samples between two frames of the 3D seats, the trunks and the car (``SEAT_RATE_HZ``).

    Parameters
    ----------
    rate_hz : float
        Session rate [Hz] (not finite or not positive: every sample).
    """
    rate = rate_hz if math.isfinite(rate_hz) and rate_hz > 0 else SEAT_RATE_HZ
    return max(1, round(rate / SEAT_RATE_HZ))


def _frame_rows(results: RunResults, rate_hz: float, has_track: bool) -> int:
    """Rows of the 3D seats (each driven bladder), the trunks and the car marker."""
    stride = seat_stride(rate_hz)
    frames = -(-results.session.t.size // stride)
    bladders = sum(
        col in tbl.column_names
        for tbl in results.schemes.values()
        for col, *_r in BLADDERS.values()
    )
    trunks = sum(f"{w}_d" in results.models.column_names for w in WORLDS)
    return frames * (bladders + trunks + (1 if has_track else 0))


def _shared_clock(
    session_clock: Clock, t: np.ndarray, t_session: np.ndarray, distance: np.ndarray | None
) -> Clock:
    """The session's clock itself when a table shares its time base (layout 2: always)."""
    if t.shape == t_session.shape and np.array_equal(t, t_session):
        return session_clock
    return _make_clock(t, t_session, distance)


def minutes(seconds: float) -> str:
    """``10 min``, ``61.5 min``, or seconds below two minutes.

    Parameters
    ----------
    seconds : float
        A duration [s].
    """
    if seconds < 120.0:
        return f"{seconds:g} s"
    m = seconds / 60.0
    return f"{m:.0f} min" if abs(m - round(m)) < 0.05 else f"{m:.1f} min"


def _getter(table: pa.Table, name: str) -> Callable[[], np.ndarray]:
    def get() -> np.ndarray:
        return _col(table, name)

    return get


def _divide(scale: float) -> Callable[[np.ndarray], np.ndarray]:
    def convert(x: np.ndarray) -> np.ndarray:
        return x / scale

    return convert


def _multiply(scale: float) -> Callable[[np.ndarray], np.ndarray]:
    def convert(x: np.ndarray) -> np.ndarray:
        return x * scale

    return convert


def _world_series(results: RunResults) -> list[Series]:
    session_tbl = results.session.table
    models = results.models
    out: list[Series] = []
    for w in WORLDS:
        color = WORLD_COLORS[w]
        out += [
            Series(
                f"{world_quantity('accel_x')}/{w}",
                f"{w} a_x",
                color,
                "session",
                _getter(session_tbl, f"{w}_ax"),
            ),
            Series(
                f"{world_quantity('accel_y')}/{w}",
                f"{w} a_y",
                color,
                "session",
                _getter(session_tbl, f"{w}_ay"),
            ),
            Series(
                f"{world_quantity('roll')}/{w}",
                f"{w} roll",
                color,
                "session",
                _getter(session_tbl, f"{w}_roll"),
                convert=np.degrees,
            ),
        ]
        if f"{w}_d" in models.column_names:
            out.append(
                Series(
                    f"{world_quantity('d')}/{w}",
                    f"{w} d",
                    color,
                    "models",
                    _getter(models, f"{w}_d"),
                    convert=_multiply(1e3),
                )
            )
        for suffix, name, col in (
            ("p_lat", f"{w} p_lat", color),
            ("p_star", f"{w} p* (4.4)", shade(color, 0.7)),
            ("p_star_filtered", f"{w} p̂* (4.5)", shade(color, 1.4)),
        ):
            column = f"{w}_{suffix}"
            if column in models.column_names:
                out.append(
                    Series(
                        f"{world_pressures(w)}/{suffix}",
                        name,
                        col,
                        "models",
                        _getter(models, column),
                        convert=_divide(PA_PER_KPA),
                    )
                )
    # platform only first: the reference, drawn after it, lies on top
    if "cueing_p_lat_perceived" in models.column_names:
        out.append(
            Series(
                PLATFORM_ONLY,
                "platform only",
                WORLD_COLORS["cueing"],
                "models",
                _getter(models, "cueing_p_lat_perceived"),
                convert=_divide(PA_PER_KPA),
            )
        )
    if "chassis_p_lat_perceived" in models.column_names:
        out.append(
            Series(
                REFERENCE,
                "reference",
                VIEWER_REFERENCE_COLOR,
                "models",
                _getter(models, "chassis_p_lat_perceived"),
                convert=_divide(PA_PER_KPA),
                width=3.0,
            )
        )
    return out


def _scheme_series(results: RunResults) -> list[Series]:
    out: list[Series] = []
    for sid, tbl in results.schemes.items():
        color = scheme_color(sid)
        key = f"scheme:{sid}"
        names = tbl.column_names
        # one scheme's quantities in its hue, told apart by lightness and width
        for col, label, factor in (
            ("p0", "p0", 0.5),
            ("p0_delivered", "p0 delivered", 0.75),
            ("y_total", "total y", 1.45),
        ):
            if col in names:
                out.append(
                    Series(
                        f"{scheme_contact(sid)}/{col}",
                        label,
                        shade(color, factor),
                        key,
                        _getter(tbl, col),
                        convert=_divide(PA_PER_KPA),
                        width=1.0,
                    )
                )
        if "y_perceived" in names:  # the perceived y is the scheme itself: its id, its colour
            out.append(
                Series(
                    f"{PERCEIVED}/{sid}",
                    sid,
                    color,
                    key,
                    _getter(tbl, "y_perceived"),
                    width=2.0,
                    convert=_divide(PA_PER_KPA),
                )
            )
        for n, (col, _label, _c, _h) in BLADDERS.items():
            if col in names:
                group, side = col.split("_")[1], col.split("_")[2]
                hue = BLADDER_GROUP_COLORS[group]
                out.append(  # left: lighter and thick; right: the plain hue and thin
                    Series(
                        f"{scheme_pc(sid)}/{n}",
                        BLADDER_SHORT[n],
                        shade(hue, 1.35) if side == "left" else shade(hue, 0.8),
                        key,
                        _getter(tbl, col),
                        convert=_divide(PA_PER_BAR),
                        width=2.5 if side == "left" else 1.0,
                    )
                )
        if "solve_time_s" in names:
            out.append(
                Series(
                    scheme_solve_time(sid),
                    "QP solve",
                    color,
                    key,
                    _getter(tbl, "solve_time_s"),
                    convert=_multiply(1e3),
                )
            )
    return out


def _session_rms(err: np.ndarray) -> float:
    return rms(err[np.isfinite(err)])  # the one RMS; NaN (no sample) for an empty error


def _scores(results: RunResults) -> dict[str, Score]:
    """Session RMS of ``y_perceived − reference`` and the worst turn of each scheme.

    The same figures as the reports: the session RMS over every sample (as ``run.json``'s
    ``rms_error_pa``), the worst turn from ``turns.parquet``'s ``rms_err_perceived``.
    """
    ref = _col(results.models, "chassis_p_lat_perceived")
    errors: dict[str, float] = {}
    if "cueing_p_lat_perceived" in results.models.column_names:
        errors[BASELINE] = _session_rms(_col(results.models, "cueing_p_lat_perceived") - ref)
    for sid, tbl in results.schemes.items():
        if "y_perceived" in tbl.column_names and tbl.num_rows == ref.size:
            errors[sid] = _session_rms(_col(tbl, "y_perceived") - ref)
    worst: dict[str, tuple[str, float]] = {}
    turns = results.turns
    need = ("scheme", "turn_id", "rms_err_perceived")
    if turns is not None and turns.num_rows and all(c in turns.column_names for c in need):
        for row in turns.select(list(need)).to_pylist():
            v = row["rms_err_perceived"]
            if v is None or not math.isfinite(v):
                continue
            best = worst.get(row["scheme"])
            if best is None or v > best[1]:
                worst[row["scheme"]] = (str(row["turn_id"]), float(v))
    return {sid: Score(rms, *(worst.get(sid) or (None, math.nan))) for sid, rms in errors.items()}


def _difference(
    a: Callable[[], np.ndarray], b: Callable[[], np.ndarray]
) -> Callable[[], np.ndarray]:
    def get() -> np.ndarray:
        return a() - b()

    return get


def _error_series(
    results: RunResults, scores: Mapping[str, Score], remarks: list[str]
) -> list[Series]:
    """``/compare/error/<id>``: ``y_perceived − reference`` [kPa] of the passive seat and each scheme.

    The legend name carries the scheme's score, so the result reads off the plot.
    """
    models = results.models
    ref = _getter(models, "chassis_p_lat_perceived")
    out: list[Series] = []
    if BASELINE in scores:
        out.append(
            Series(
                f"{ERRORS}/{BASELINE}",
                f"{BASELINE}: {scores[BASELINE].label()}",
                WORLD_COLORS["cueing"],
                "models",
                _difference(_getter(models, "cueing_p_lat_perceived"), ref),
                width=1.0,
                convert=_divide(PA_PER_KPA),
            )
        )
    for sid, tbl in results.schemes.items():
        if sid not in scores:
            remarks.append(f"scheme {sid!r}: not on the reference's clock, no error series")
            continue
        out.append(
            Series(
                f"{ERRORS}/{sid}",
                f"{sid}: {scores[sid].label()}",
                scheme_color(sid),
                f"scheme:{sid}",
                _difference(_getter(tbl, "y_perceived"), ref),
                width=1.5,
                convert=_divide(PA_PER_KPA),
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# events: turns and platform–seat conflicts


def conflict_events(results: RunResults) -> dict[str, list[tuple[float, str]]]:
    """Per scheme, (time [s], text) at the start and end of each platform–seat conflict.

    The intervals come from :func:`reports.seat_checks.scheme_conflict` with the run's
    ``[metrics]`` thresholds (the defaults when run.json has none).

    Parameters
    ----------
    results : RunResults
        The run.
    """
    config = results.config.metrics
    t = results.models.column("t").to_numpy()
    out: dict[str, list[tuple[float, str]]] = {}
    for sid, tbl in results.schemes.items():
        if not {"y_total", "y_perceived"} <= set(tbl.column_names):
            continue
        c = scheme_conflict(results.models, tbl, config)
        events: list[tuple[float, str]] = []
        for a, b, peak in conflict_intervals(t, c.mask, c.strength):
            i0, i1 = np.searchsorted(t, [a, b])
            kinds = [k for k, m in (("opposite", c.opposite), ("diverging", c.diverging))
                     if m[i0 : i1 + 1].any()]  # fmt: skip
            events.append(
                (
                    a,
                    f"{sid}: platform–seat conflict ({', '.join(kinds)}), peak {peak / 1e3:.2f} kPa",
                )
            )
            events.append((b, f"{sid}: conflict ends after {b - a:.2f} s"))
        if events:
            out[sid] = events
    return out


def direction_sign(value: Any) -> float:
    """+1 for a left turn, −1 for a right one, 0 when unknown (text or number).

    Parameters
    ----------
    value : str or float
        A ``direction`` of turns.parquet.
    """
    if isinstance(value, str):
        v = value.strip().lower()
        if v in ("left", "l", "+1", "1"):
            return 1.0
        if v in ("right", "r", "-1"):
            return -1.0
        return 0.0
    try:
        f = float(value)
    except (TypeError, ValueError):
        return 0.0
    return float(np.sign(f)) if math.isfinite(f) else 0.0


def turn_events(turns: pa.Table | None) -> list[tuple[float, str, float, str]]:
    """(time [s], text, direction marker, kind) of each turn's entry, apex and exit, in order.

    ``turns.parquet`` has one row per turn and scheme (reports.metrics): a turn appears once.

    Parameters
    ----------
    turns : pyarrow.Table or None
        turns.parquet.
    """
    need = ("turn_id", "direction", "t_entry", "t_apex", "t_exit")
    if turns is None or turns.num_rows == 0 or any(c not in turns.column_names for c in need):
        return []
    rows = turns.select(list(need)).to_pylist()
    seen: set[tuple[Any, float]] = set()
    events: list[tuple[float, str, float, str]] = []
    for r in rows:
        key = (r["turn_id"], round(float(r["t_entry"]), 6))
        if key in seen or not all(
            isinstance(r[k], (int, float)) and math.isfinite(r[k])
            for k in ("t_entry", "t_apex", "t_exit")
        ):
            continue
        seen.add(key)
        sign = direction_sign(r["direction"])
        word = {1.0: "left", -1.0: "right"}.get(sign, str(r["direction"]))
        label = f"turn {r['turn_id']} ({word})"
        events += [
            (float(r["t_entry"]), f"{label}: entry", sign, "entry"),
            (float(r["t_apex"]), f"{label}: apex", sign, "apex"),
            (float(r["t_exit"]), f"{label}: exit", 0.0, "exit"),
        ]
    events.sort(key=lambda e: e[0])
    return events


# --------------------------------------------------------------------------------------------
# axis ranges


def labelled(lo: float, hi: float) -> tuple[float, float]:
    """Widen ``[lo, hi]`` to the next multiples of the labelled power of ten when fewer than two
    of them lie inside (a ±9.3 m/s² plot was labelled "0" only; now it spans ±10).

    Parameters
    ----------
    lo, hi : float
        A y range [the series' unit].
    """
    span = hi - lo
    if not (span > 0 and math.isfinite(span)):
        return lo, hi
    step = 10.0 ** math.floor(math.log10(span / LABELLED_STEPS))  # the finest labelled one
    if span / step > LABELLED_STEPS:
        step *= 10.0
    if math.floor(hi / step) - math.ceil(lo / step) + 1 >= 2:
        return lo, hi
    lo2, hi2 = math.floor(lo / step) * step, math.ceil(hi / step) * step
    pad = 0.02 * (hi2 - lo2)  # the end ticks just inside the plot
    return lo2 - pad, hi2 + pad


def _extent(plan: RecordingPlan, paths: Iterable[str]) -> tuple[float, float] | None:
    """Finite (min, max) over the series ``paths`` as logged (None when none has data)."""
    by_path = {s.path: s for s in plan.series}
    lo, hi = math.inf, -math.inf
    for p in paths:
        if p not in plan.extents and p in by_path:  # the blueprint built without emitting
            v = by_path[p].values()
            v = v[np.isfinite(v)]
            if v.size:
                plan.extents[p] = (float(v.min()), float(v.max()))
        if p in plan.extents:
            lo, hi = min(lo, plan.extents[p][0]), max(hi, plan.extents[p][1])
    return (lo, hi) if lo <= hi else None


def axis_range(
    plan: RecordingPlan,
    roots: Iterable[str],
    *,
    symmetric: bool = False,
    floor: float | None = None,
) -> tuple[float, float] | None:
    """The y range of a view over the subtrees ``roots``: the data's extent plus a margin.

    ``symmetric`` gives ±max|y|; ``floor`` pins the lower end (inner pressures start at 0 bar).
    A flat series gets ±1 around its value: never a zero-height axis (the viewer then labels
    only one tick).

    Parameters
    ----------
    plan : RecordingPlan
        The recording.
    roots : iterable of str
        Entity subtrees whose series the view shows.
    symmetric : bool
        Centre the range on 0.
    floor : float, optional
        Lower end [the series' unit].
    """
    ext = _extent(plan, plan.under(*roots))
    if ext is None:
        return None
    lo, hi = ext
    if symmetric:
        m = max(abs(lo), abs(hi))
        lo, hi = -m, m
    span = hi - lo
    if span <= 0:
        return (lo - 1.0, hi + 1.0)
    lo, hi = lo - AXIS_MARGIN * span, hi + AXIS_MARGIN * span
    if floor is not None:
        lo = min(floor, ext[0])
    lo, hi = labelled(lo, hi)
    return (float(lo), float(hi))


def track_bounds(plan: RecordingPlan) -> tuple[float, float, float, float] | None:
    """The track's extent in view coordinates (x, −y) with a margin, from the session [m].

    Parameters
    ----------
    plan : RecordingPlan
        The recording (its session has chassis_x and chassis_y).
    """
    session = plan.results.session
    pos = np.column_stack(
        [session.column("chassis_x").astype(float), -session.column("chassis_y").astype(float)]
    )
    pos = pos[np.isfinite(pos).all(axis=1)]
    if not pos.size:
        return None
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    pad = 0.05 * max(float(np.max(hi - lo)), 1.0)
    return (float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + 4 * pad))


# --------------------------------------------------------------------------------------------
# the about document


def plausibility_lines(warnings: Sequence[str]) -> list[str]:
    """The plausibility gate's warnings as a markdown list for the About page (none: empty).

    Parameters
    ----------
    warnings : sequence of str
        ``importers.plausibility.plausibility_warnings`` of the session.
    """
    if not warnings:
        return []
    return ["- **Plausibility warnings** (the numbers may not be physical):"] + [
        f"    - {t}" for t in warnings
    ]


def about_text(
    plan: RecordingPlan, track_top: float | None, n_turns: int, plausibility: Sequence[str] = ()
) -> str:
    """The ``/about`` document (markdown): session, units, words, scales, decimation.

    Parameters
    ----------
    plan : RecordingPlan
        The recording.
    track_top : float or None
        Top of the track map's error scale [kPa] (None without a map).
    n_turns : int
        Turns annotated.
    plausibility : sequence of str
        The plausibility gate's warnings about the session, listed as such.
    """
    res = plan.results
    meta = res.session.metadata or {}
    inp = res.provenance.input
    source = meta.get("source") or meta.get("source_file") or (inp.path if inp else None) or "?"
    lines = [
        "# asreplay recording",
        "",
        f"- Session: `{source}`, {plan.duration_s:.1f} s at {plan.rate_hz:.0f} Hz.",
        f"- Schemes: {', '.join(res.schemes)}; 3D seat shows **{plan.seat_scheme}**.",
    ]
    if meta.get("platform_simulated"):
        lines.append(
            "- **Platform simulated**: the log has no platform channels, so the cueing world "
            "(platform motion, cueing trunk, platform-only baseline) is asreplay's built-in "
            "classical washout, not what the simulator did."
        )
    lines += plausibility_lines(plausibility)
    if plan.bucket > 1:
        lines.append(
            f"- **Decimated**: longer than {minutes(plan.max_full_rate_s)}, so every series keeps "
            f"only the minimum and maximum of each {plan.bucket}-sample stretch (peaks kept, "
            "fine detail not). The Parquet results hold every sample."
        )
    else:
        lines.append("- Full rate: every sample of the run is in the plots.")
    lines += [
        "",
        "## Units",
        "- Contact (driver-side) pressures p0, p0 delivered, total y, perceived y, p_lat, p*: "
        "**kPa**. Inner bladder pressures pc: **bar**. Trunk displacement d: mm (positive = "
        "to the left, towards bladder 2). Accelerations: m/s² (ISO 8855, y left). Roll: deg.",
        "- Timelines: `time` (session time) and, when the session has lap distance, "
        "`distance` in **millimetres** of lap distance (a sequence timeline; the viewer "
        "opens it zoomed on the first metres: zoom out). On `distance` several laps overlay "
        "and their lines join where the laps meet; pick a time range to see one lap.",
        "",
        "## 3D seat",
        "Bladders as in the thesis's figure 2.1: 2/5 trunk sides, 1/6 leg sides, 3/4 back, "
        "7/8 seat pan (frame: x forward, y left, z up). Colour = inner pressure pc, viridis "
        f"from 0 (dark) to {PC_COLOR_MAX_PA / PA_PER_BAR:.1f} bar (yellow), drawn at "
        f"{SEAT_RATE_HZ:.0f} Hz. Solid body: the cueing trunk (on the platform) displaced by "
        "the cueing d; wireframe: the chassis trunk (in the real car) displaced by the chassis d "
        "(the target). One tab per scheme.",
        "",
        "## Words and labels",
        "- **chassis**: the real car (the vehicle body of the log), the world to reproduce. "
        "**cueing**: the motion platform, what the driver on the simulator gets.",
        "- **reference** (white, on top): the chassis perceived lateral pressure W_hp·p'_ch. "
        "**platform only**: the passive seat, the cueing perceived pressure (the baseline).",
        "- **error** of a scheme: its perceived y minus the reference; the legend of the error "
        "plot gives the session RMS and the worst turn's RMS (turns.parquet "
        "`rms_err_perceived`), the same figures as the reports.",
        "- Per scheme: **p0** the commanded contact pressure, **p0 delivered** what the bladder "
        "delivers, **total y** = cueing p_lat + p0 delivered, and the scheme id itself is its "
        "perceived y.",
        "- Bladders: `2 trunk L` is bladder 2 (trunk, left), `5 trunk R` bladder 5; left thick "
        "and light, right thin; colour = group (trunk cyan, leg orange, back violet, seat pan "
        "green).",
        "- Schemes: "
        + "; ".join(f"`{sid}`" for sid in res.schemes)
        + " (see the README's scheme table).",
    ]
    if track_top is not None:
        lines += [
            "",
            "## Track map",
            "Colour = |perceived y − reference| of each stretch (its worst sample), green 0 → "
            f"red ≥ {track_top:.3g} kPa (the 99th percentile over all schemes). North is up.",
        ]
    lines += ["", f"Turns annotated: {n_turns}." if n_turns else "No turn annotations."]
    if plan.remarks:
        lines += ["", "## Not in this recording", *[f"- {r}" for r in plan.remarks]]
    if plan.notices:
        lines += ["", "## Notices", *[f"- {n}" for n in plan.notices]]
    return "\n".join(lines) + "\n"
