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
Entities (all scalar series logged with ``send_columns``; short legend names, units in titles)
    ``/world/<w>/accel/x``, ``/world/<w>/accel/y`` [m/s²], ``/world/<w>/roll`` [deg],
    ``/world/<w>/d`` [mm] (trunk displacement), ``/world/<w>/p_lat`` (model),
    ``/world/<w>/p_star`` (haptic 4.4), ``/world/<w>/p_star_filtered`` (haptic 4.5),
    ``/world/<w>/p_lat_perceived`` [kPa] for ``w`` in chassis, cueing; the perceived reference is
    ``/world/chassis/p_lat_perceived`` (white, drawn on top). Per scheme ``/schemes/<id>/p0``,
    ``p0_delivered``, ``y_total``, ``y_perceived`` [kPa], ``/schemes/<id>/pc/<n>`` [bar] for each
    bladder ``n`` the scheme drives, ``/schemes/<id>/solve_time`` [ms] (MPC). The comparison:
    ``/compare/error/<id>`` = ``y_perceived − reference`` [kPa] for ``platform_only`` and each
    scheme (its legend name carries the score), ``/scores`` (the score table, markdown) and
    ``/scores/<id>`` (``session_rms_kpa``, ``worst_turn``, ``worst_turn_rms_kpa``).
    Platform–seat conflicts: ``/events/conflict/<id>`` (text log, WARN at each start with its
    kind and peak, INFO at its end; reports/conflict.py). Turns:
    ``/turns/log`` (text log of entry, apex, exit with the time, direction and turn id). 3D
    seats ``/seat/<id>/bladders/<n>``, ``/seat/<id>/labels``, ``/seat/trunk/<w>``; track map
    ``/track/error/<id>``, ``/track/legend``, ``/track/turns``, ``/track/car``; ``/about``, a
    text document that states units, words, scales and whether the recording was decimated.
Units
    Contact (driver-side) pressures are shown in **kPa**, inner bladder pressures ``pc`` in
    **bar** (the unit of the seat's valves and of ``/seat/command``); the unit is in every series
    name. Pressures are divided by 1e3 / 1e5, d multiplied by 1e3 (mm), roll converted to
    degrees, MPC solve times multiplied by 1e3 (ms); nothing else changes the stored SI values,
    and NaN samples (e.g. p0 where a scheme has none) are left out rather than logged.
3D seat and track
    The eight bladders of the thesis's figure 2.1 coloured by inner pressure (viridis,
    0–1.5 bar) and the trunk displaced by d (solid: cueing, wireframe: chassis), at 50 Hz, one
    seat per scheme; the track drawn from chassis x/y, coloured per scheme by its worst
    |perceived y − reference| over each stretch, with turn labels, a colour legend and a car
    marker moving over time.
Blueprint
    :func:`blueprint_views` lays out the tabs of :data:`TAB_NAMES`; every plot's y range is set
    from the data it shows (:func:`axis_range`), one range shared where schemes are compared.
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
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import uuid
import webbrowser
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any
from urllib.parse import quote

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from importers.plausibility import plausibility_warnings
from importers.schema import WORLDS
from replay.atomic import atomic_file
from replay.decimate import bucket_extremes
from replay.errors import ConfigError, InputError, OutputError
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

APP_ID = "asreplay"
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

# Colour scales: viridis for inner pressure, green-yellow-red for perceived-pressure error.
_VIRIDIS = ((68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37))
_ERROR_SCALE = ((26, 150, 65), (166, 217, 106), (255, 255, 191), (253, 174, 97), (215, 25, 28))

Notice = Callable[[str], None]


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
        Process id of the viewer :func:`spawn_viewer` started (it keeps running).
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


@dataclass
class WebViewer:
    """A web viewer served on localhost by a ``rerun --serve-web`` process this module started."""

    url: str
    grpc_url: str
    process: subprocess.Popen[bytes]
    info: RecordingInfo

    def wait(self) -> int:
        """Block until the server exits or Ctrl-C; stop it on Ctrl-C. Returns its exit code."""
        try:
            return self.process.wait()
        except KeyboardInterrupt:
            self.stop()
            return 130

    def stop(self, timeout_s: float = 5.0) -> None:
        """Terminate the server process (this one only, by its pid)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)


# --------------------------------------------------------------------------------------------
# decimation


def minmax_indices(values: np.ndarray, bucket: int) -> np.ndarray:
    """Indices of the minimum and maximum of each ``bucket``-sample stretch, in time order.

    NaN samples are ignored; a stretch of NaN only contributes nothing. With ``bucket == 1``
    this is every finite sample.

    Parameters
    ----------
    values : ndarray
        One series, float.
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
    both = np.stack([first, second], axis=1)[finite]
    keep = np.ones(both.shape, dtype=bool)
    keep[:, 1] = both[:, 1] != both[:, 0]  # a flat stretch gives one sample, not a duplicate
    return both[keep].astype(np.int64)


def _bucket_for(
    n_samples: int, duration_s: float, rate_hz: float, n_series: int, max_full_rate_s: float
) -> int:
    """Samples per min/max bucket: 1 up to ``max_full_rate_s``, else enough to fit the budget."""
    if duration_s <= max_full_rate_s or n_samples < 4:
        return 1
    rows_10min = max_full_rate_s * rate_hz if math.isfinite(rate_hz) else n_samples
    rows_budget = SIZE_BUDGET_BYTES / (BYTES_PER_ROW * max(n_series, 1))
    rows = max(min(rows_10min, rows_budget), 2.0)
    return max(2, math.ceil(n_samples / (rows / 2.0)))  # each bucket keeps ≤ 2 samples


# --------------------------------------------------------------------------------------------
# the plan: what goes into the recording


@dataclass
class _Series:
    path: str
    name: str
    color: RGB
    table: str  # "session", "models" or "scheme:<id>": which time column it uses
    values: Callable[[], np.ndarray]  # lazily: a one-hour run does not fit in memory twice
    width: float = 1.5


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
    """``T4`` for a numeric turn id, the id itself when it is already a name (``T04``)."""
    text = str(turn_id)
    return text if text[:1].isalpha() else f"T{text}"


#: Id of the passive seat (the platform alone) in turns.parquet and in the error plot.
BASELINE = "platform_only"


@dataclass
class _Clock:
    t_ns: np.ndarray
    distance_mm: np.ndarray | None


@dataclass
class _Plan:
    results: RunResults
    seat_scheme: str
    bucket: int
    duration_s: float
    rate_hz: float
    clocks: dict[str, _Clock]
    series: list[_Series]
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


def _col(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)


def _make_clock(t: np.ndarray, t_session: np.ndarray, distance: np.ndarray | None) -> _Clock:
    t_ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    dist = None
    if distance is not None:
        if t.shape == t_session.shape and np.array_equal(t, t_session):
            d = distance
        else:  # a table on another clock: nearest session sample (a lap reset stays a step)
            i = np.clip(np.searchsorted(t_session, t), 0, t_session.size - 1)
            d = distance[i]
        dist = np.round(d * 1e3).astype(np.int64)
    return _Clock(t_ns=t_ns, distance_mm=dist)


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


def _plan(results: RunResults, seat_scheme: str | None, max_full_rate_s: float) -> _Plan:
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
    clocks["models"] = _make_clock(_col(results.models, "t"), t_s, distance)
    for sid, tbl in results.schemes.items():
        clocks[f"scheme:{sid}"] = _make_clock(_col(tbl, "t"), t_s, distance)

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
    bucket = _bucket_for(n, duration, rate, len(series), max_full_rate_s)
    if bucket > 1:
        rows = 2 * -(-n // bucket)
        notices.append(
            f"the session lasts {_minutes(duration)} (> {_minutes(max_full_rate_s)}): the "
            f"time series are min/max-decimated in buckets of {bucket} samples "
            f"(≤ {rows} rows per series instead of {n}; every peak is kept) to keep the "
            f"recording under about {SIZE_BUDGET_BYTES / 1e9:.0f} GB; the Parquet results keep "
            "every sample"
        )
    return _Plan(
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


def _minutes(seconds: float) -> str:
    """``10 min``, ``61.5 min``, or seconds below two minutes."""
    if seconds < 120.0:
        return f"{seconds:g} s"
    m = seconds / 60.0
    return f"{m:.0f} min" if abs(m - round(m)) < 0.05 else f"{m:.1f} min"


def _getter(
    table: pa.Table, name: str, scale: float = 1.0, op: str = "div"
) -> Callable[[], np.ndarray]:
    def get() -> np.ndarray:
        x = _col(table, name)
        if op == "div":
            return x / scale if scale != 1.0 else x
        if op == "mul":
            return x * scale
        return np.degrees(x)

    return get


def _world_series(results: RunResults) -> list[_Series]:
    session_tbl = results.session.table
    models = results.models
    out: list[_Series] = []
    for w in WORLDS:
        color = WORLD_COLORS[w]
        out += [
            _Series(
                f"/world/{w}/accel/x",
                f"{w} a_x",
                color,
                "session",
                _getter(session_tbl, f"{w}_ax"),
            ),
            _Series(
                f"/world/{w}/accel/y",
                f"{w} a_y",
                color,
                "session",
                _getter(session_tbl, f"{w}_ay"),
            ),
            _Series(
                f"/world/{w}/roll",
                f"{w} roll",
                color,
                "session",
                _getter(session_tbl, f"{w}_roll", op="deg"),
            ),
        ]
        spec = [
            ("d", f"{w} d", 1e3, "mul", color),
            ("p_lat", f"{w} p_lat", PA_PER_KPA, "div", color),
            ("p_star", f"{w} p* (4.4)", PA_PER_KPA, "div", shade(color, 0.7)),
            ("p_star_filtered", f"{w} p̂* (4.5)", PA_PER_KPA, "div", shade(color, 1.4)),
            (
                "p_lat_perceived",
                "reference" if w == "chassis" else "platform only",
                PA_PER_KPA,
                "div",
                VIEWER_REFERENCE_COLOR if w == "chassis" else color,
            ),
        ]
        for suffix, name, scale, op, col in spec:
            column = f"{w}_{suffix}"
            if column in models.column_names:
                out.append(
                    _Series(
                        f"/world/{w}/{suffix}",
                        name,
                        col,
                        "models",
                        _getter(models, column, scale, op),
                        width=3.0 if column == "chassis_p_lat_perceived" else 1.5,
                    )
                )
    return out


def _scheme_series(results: RunResults) -> list[_Series]:
    out: list[_Series] = []
    for sid, tbl in results.schemes.items():
        color = scheme_color(sid)
        key = f"scheme:{sid}"
        names = tbl.column_names
        # one scheme's quantities in its hue, told apart by lightness and width; the perceived y
        # is the scheme itself (its legend name is the id, as in the comparison plot)
        for col, label, factor, width in (
            ("p0", "p0", 0.5, 1.0),
            ("p0_delivered", "p0 delivered", 0.75, 1.0),
            ("y_total", "total y", 1.45, 1.0),
            ("y_perceived", sid, 1.0, 2.0),
        ):
            if col in names:
                out.append(
                    _Series(
                        f"/schemes/{sid}/{col}",
                        label,
                        shade(color, factor),
                        key,
                        _getter(tbl, col, PA_PER_KPA),
                        width=width,
                    )
                )
        for n, (col, _label, _c, _h) in BLADDERS.items():
            if col in names:
                group, side = col.split("_")[1], col.split("_")[2]
                hue = BLADDER_GROUP_COLORS[group]
                out.append(  # left: lighter and thick; right: the plain hue and thin
                    _Series(
                        f"/schemes/{sid}/pc/{n}",
                        BLADDER_SHORT[n],
                        shade(hue, 1.35) if side == "left" else shade(hue, 0.8),
                        key,
                        _getter(tbl, col, PA_PER_BAR),
                        width=2.5 if side == "left" else 1.0,
                    )
                )
        if "solve_time_s" in names:
            out.append(
                _Series(
                    f"/schemes/{sid}/solve_time",
                    "QP solve",
                    color,
                    key,
                    _getter(tbl, "solve_time_s", 1e3, "mul"),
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
        return (a() - b()) / PA_PER_KPA

    return get


def _error_series(
    results: RunResults, scores: Mapping[str, Score], remarks: list[str]
) -> list[_Series]:
    """``/compare/error/<id>``: ``y_perceived − reference`` [kPa] of the passive seat and each scheme.

    The legend name carries the scheme's score, so the result reads off the plot.
    """
    models = results.models
    ref = _getter(models, "chassis_p_lat_perceived")
    out: list[_Series] = []
    if BASELINE in scores:
        out.append(
            _Series(
                f"/compare/error/{BASELINE}",
                f"{BASELINE}: {scores[BASELINE].label()}",
                WORLD_COLORS["cueing"],
                "models",
                _difference(_getter(models, "cueing_p_lat_perceived"), ref),
                width=1.0,
            )
        )
    for sid, tbl in results.schemes.items():
        if sid not in scores:
            remarks.append(f"scheme {sid!r}: not on the reference's clock, no error series")
            continue
        out.append(
            _Series(
                f"/compare/error/{sid}",
                f"{sid}: {scores[sid].label()}",
                scheme_color(sid),
                f"scheme:{sid}",
                _difference(_getter(tbl, "y_perceived"), ref),
                width=1.5,
            )
        )
    return out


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
    def __init__(self, rec: rr.RecordingStream, plan: _Plan) -> None:
        self.rec = rec
        self.plan = plan
        self.rows = 0
        self.entities: set[str] = set()

    def indexes(self, clock: _Clock, idx: np.ndarray | None) -> list[rr.TimeColumn]:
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
    def series(self, s: _Series) -> bool:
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
        self.plan.extents[s.path] = (float(np.min(y)), float(np.max(y)))  # for the axis ranges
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
        """One seat per scheme under ``/seat/<id>`` (the scheme selector is the 3D tab's tabs)."""
        plan = self.plan
        rate = plan.rate_hz if math.isfinite(plan.rate_hz) and plan.rate_hz > 0 else SEAT_RATE_HZ
        stride = max(1, round(rate / SEAT_RATE_HZ))
        self.static("/seat", rr.ViewCoordinates.FLU)
        for sid in plan.results.schemes:
            self.seat_of(sid, stride)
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
            d = _col(models, col)[midx]
            translation = np.zeros((midx.size, 3))
            translation[:, 1] = np.where(np.isfinite(d), d, 0.0)  # d > 0: trunk moves left
            self.send(
                path,
                self.indexes(mclock, midx),
                rr.Transform3D.columns(translation=translation),
                midx.size,
            )

    def seat_of(self, sid: str, stride: int) -> None:
        plan = self.plan
        tbl = plan.results.schemes[sid]
        clock = plan.clocks[f"scheme:{sid}"]
        idx = np.arange(0, clock.t_ns.size, stride)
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
                colors = _colormap(pc / PC_COLOR_MAX_PA, _VIRIDIS)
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
        lo, hi = pos[finite].min(axis=0), pos[finite].max(axis=0)
        margin = 0.05 * max(extent, 1.0)
        errors: dict[str, np.ndarray] = {}
        if plan.has_reference:
            ref = _col(plan.results.models, "chassis_p_lat_perceived")
            for sid, tbl in plan.results.schemes.items():
                if "y_perceived" not in tbl.column_names or tbl.num_rows != n:
                    continue
                err = np.abs(_col(tbl, "y_perceived") - ref) / PA_PER_KPA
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
                        colors=_colormap(worst / top, _ERROR_SCALE),
                    ),
                )
        else:
            self.static(
                "/track/error/none",
                rr.Points2D(positions=pos[starts], radii=radius, colors=[FALLBACK_COLOR]),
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
                    positions=centers, radii=height / 2, colors=_colormap(knots, _ERROR_SCALE)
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
        self.track_labels(pos, radius)
        plan.track_bounds = (
            float(lo[0] - margin),
            float(hi[0] + margin),
            float(lo[1] - margin),
            float(legend_bottom + margin),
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

    def track_labels(self, pos: np.ndarray, radius: float) -> None:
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
            if not np.all(np.isfinite(pos[i])):
                continue
            seen.add(tid)
            side = {1.0: " L", -1.0: " R"}.get(_direction_sign(row["direction"]), "")
            where.append(pos[i])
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
        events = _turn_events(self.plan.results.turns)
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
    def conflicts(self) -> int:
        clock = self.plan.clocks["session"]
        t_s = self.plan.results.session.t
        count = 0
        for sid, events in _conflict_events(self.plan.results).items():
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


def _conflict_events(results: RunResults) -> dict[str, list[tuple[float, str]]]:
    """Per scheme, (time [s], text) at the start and end of each platform–seat conflict.

    The intervals come from :func:`reports.seat_checks.scheme_conflict` with the run's
    ``[metrics]`` thresholds (the defaults when run.json has none).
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


def _direction_sign(value: Any) -> float:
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


def _turn_events(turns: pa.Table | None) -> list[tuple[float, str, float, str]]:
    """(time [s], text, direction marker, kind) of each turn's entry, apex and exit, in order.

    ``turns.parquet`` has one row per turn and scheme (reports.metrics): a turn appears once.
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
        sign = _direction_sign(r["direction"])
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
#: Axis ranges get this fraction of the data's span as margin on each side.
AXIS_MARGIN = 0.06
#: The viewer labels a y axis only at multiples of a power of ten, and only those about 16 px
#: apart or more: on a ~250 px plot, the power of ten with at most this many steps in the range.
LABELLED_STEPS = 14


def _labelled(lo: float, hi: float) -> tuple[float, float]:
    """Widen ``[lo, hi]`` to the next multiples of the labelled power of ten when fewer than two
    of them lie inside (a ±9.3 m/s² plot was labelled "0" only; now it spans ±10)."""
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


def _extent(plan: _Plan, paths: Iterable[str]) -> tuple[float, float] | None:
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
    plan: _Plan, paths: Iterable[str], *, symmetric: bool = False, floor: float | None = None
) -> tuple[float, float] | None:
    """The y range a view gets: the data's extent plus a margin (``symmetric``: ±max|y|).

    ``floor`` pins the lower end (inner pressures start at 0 bar). A flat series gets ±1 around
    its value: never a zero-height axis (the viewer then labels only one tick).
    """
    ext = _extent(plan, paths)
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
    lo, hi = _labelled(lo, hi)
    return (float(lo), float(hi))


def _ts(
    plan: _Plan,
    name: str,
    contents: Sequence[str],
    *,
    legend: bool = True,
    y_range: tuple[float, float] | None | str = "data",
    around_cursor: bool = False,
    by_distance: bool = False,
) -> rrb.TimeSeriesView:
    """A time-series view of ``contents`` with the y range set from the data (or ``y_range``).

    Every plot follows the same time window (linked x axes); ``around_cursor`` shows
    ±``AROUND_CURSOR_S`` on ``time`` and ±``AROUND_CURSOR_M`` on ``distance`` around the cursor
    instead, so that a turn can be scrubbed by time or by lap distance; ``by_distance`` also
    fixes the x axis to ±``AROUND_CURSOR_M`` of lap distance (on the ``distance`` timeline the
    viewer otherwise opens on a few millimetres).
    """
    rng = axis_range(plan, contents) if y_range == "data" else y_range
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
        origin="/",
        contents=list(contents),
        axis_y=rrb.ScalarAxis(range=rng, zoom_lock=False) if rng is not None else None,
        # top left: sessions start on a straight, so the legend covers the least data there
        plot_legend=rrb.PlotLegend(visible=legend, corner="LeftTop"),
        **extra,
    )


def blueprint_views(plan: _Plan) -> dict[str, Any]:
    """Every tab of the blueprint by name (:data:`TAB_NAMES`), as Rerun containers.

    Kept apart from :func:`build_blueprint` so that a tab's layout can be read and tested on its
    own, and the screenshot script can open the viewer on any tab.
    """
    have = {s.path for s in plan.series}
    schemes = list(plan.results.schemes)

    def only(paths: Iterable[str]) -> list[str]:
        return [p for p in paths if p in have]

    def world(suffixes: Sequence[str]) -> list[str]:
        return only(f"/world/{w}/{s}" for s in suffixes for w in WORLDS)

    ref_path = "/world/chassis/p_lat_perceived"
    ref = [ref_path] if plan.has_reference else []
    # the reference is listed last in every contents list: drawn last, i.e. on top
    perceived_all = only(f"/schemes/{sid}/y_perceived" for sid in schemes) + ref
    errors = only(f"/compare/error/{sid}" for sid in [BASELINE, *schemes])
    pressure_paths = {
        sid: only(f"/schemes/{sid}/{c}" for c in ("p0", "p0_delivered", "y_total", "y_perceived"))
        for sid in schemes
    }
    pc_paths = {sid: only(f"/schemes/{sid}/pc/{n}" for n in BLADDERS) for sid in schemes}
    shared_pressure = axis_range(plan, [p for v in pressure_paths.values() for p in v] + ref)
    shared_error = axis_range(plan, errors, symmetric=True)
    shared_pc = axis_range(plan, [p for v in pc_paths.values() for p in v], floor=0.0)
    seat_sid = plan.seat_scheme
    tabs: dict[str, Any] = {}

    # three plots: on a 1080p screen each is ~290 px high, enough for the viewer to label its
    # y axis every decade step (with six it labelled only 0)
    tabs["Overview"] = rrb.Vertical(
        _ts(plan, "Lateral acceleration a_y [m/s²]: chassis vs cueing", world(["accel/y"])),
        _ts(plan, "Trunk displacement d [mm] (+ = left): chassis vs cueing", world(["d"])),
        _ts(
            plan,
            "Perceived lateral pressure [kPa]: reference (chassis) vs platform only",
            world(["p_lat_perceived"])[::-1],  # cueing first: the reference on top
        ),
        name="Overview",
    )
    compare_views: list[Any] = [
        _ts(
            plan,
            "Perceived lateral pressure [kPa]: every scheme vs the reference (white)",
            perceived_all,
            y_range=axis_range(plan, perceived_all),
        )
    ]
    if errors:
        compare_views.append(
            _ts(
                plan,
                "Error y_perceived − reference [kPa]; legend: session RMS (worst turn, its RMS)",
                errors,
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
            _ts(plan, f"{sid} [kPa]", pressure_paths[sid] + ref, y_range=shared_pressure)
            for sid in schemes
        ),
        grid_columns=min(4, len(schemes)),
        name="Schemes",
    )
    tabs["Bladders"] = rrb.Grid(
        *(
            _ts(plan, f"{sid} [bar]", pc_paths[sid], y_range=shared_pc)  # titles fit the cell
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
                    origin="/seat",
                    contents=[f"/seat/{sid}/**", "/seat/trunk/**"],
                    # from the front left, above the knees: the driver's face, both trunk bladders
                    eye_controls=rrb.EyeControls3D(
                        position=(0.95, 0.75, 0.85),
                        look_target=(0.05, 0.0, 0.3),
                        eye_up=(0.0, 0.0, 1.0),
                    ),
                ),
                rrb.Vertical(
                    _ts(plan, f"{sid}: inner pressure pc [bar]", pc_paths[sid], y_range=shared_pc),
                    _ts(plan, "Trunk d [mm]: chassis (target) vs cueing", world(["d"])),
                ),
                column_shares=[3, 2],
                name=sid,
            )
        )
    tabs["3D seat"] = rrb.Tabs(*seats, active_tab=schemes.index(seat_sid), name="3D seat")
    if plan.has_track:
        bounds = plan.track_bounds or _track_bounds(plan)
        tracks = []
        for sid in schemes if plan.has_reference else [seat_sid]:
            layer = f"/track/error/{sid}" if plan.has_reference else "/track/error/none"
            tracks.append(
                rrb.Horizontal(
                    rrb.Spatial2DView(
                        name=f"{sid}: worst |perceived error| per stretch",
                        origin="/track",
                        contents=[
                            layer,
                            "/track/legend",
                            "/track/legend_labels",
                            "/track/turns",
                            "/track/car",
                        ],
                        visual_bounds=rrb.VisualBounds2D(x_range=bounds[:2], y_range=bounds[2:])
                        if bounds
                        else None,
                    ),
                    rrb.Vertical(
                        _ts(
                            plan,
                            f"{sid}: perceived vs reference [kPa]",
                            only([f"/schemes/{sid}/y_perceived"]) + ref,
                            y_range=axis_range(plan, perceived_all),
                        ),
                        _ts(
                            plan,
                            f"{sid}: error [kPa]",
                            only([f"/compare/error/{sid}"]),
                            y_range=shared_error,
                        ),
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
        tabs[tab_name] = rrb.Vertical(
            _ts(
                plan,
                f"Perceived [kPa], {where}",
                perceived_all,
                y_range=axis_range(plan, perceived_all),
                around_cursor=True,
                by_distance=on_distance,
            ),
            _ts(  # the colours of the plot above; the scores are on the Comparison tab
                plan,
                "Perceived error [kPa]",
                errors,
                legend=False,
                y_range=shared_error,
                around_cursor=True,
                by_distance=on_distance,
            ),
            _ts(
                plan,
                "Lateral acceleration a_y [m/s²]",
                world(["accel/y"]),
                around_cursor=True,
                by_distance=on_distance,
            ),
            row_shares=[2, 2, 1],
            name=tab_name,
        )
    tabs["Models"] = rrb.Grid(
        _ts(plan, "Longitudinal acceleration a_x [m/s²]: chassis vs cueing", world(["accel/x"])),
        _ts(plan, "Roll [deg]: chassis vs cueing", world(["roll"])),
        _ts(
            plan,
            "chassis: trunk model p_lat and haptic p* [kPa]",
            only(f"/world/chassis/{x}" for x in ("p_lat", "p_star", "p_star_filtered")),
        ),
        _ts(
            plan,
            "cueing: trunk model p_lat and haptic p* [kPa]",
            only(f"/world/cueing/{x}" for x in ("p_lat", "p_star", "p_star_filtered")),
        ),
        *(
            [_ts(plan, "model_mpc: QP solve time [ms]", only(["/schemes/model_mpc/solve_time"]))]
            if "/schemes/model_mpc/solve_time" in have
            else []
        ),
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


def _track_bounds(plan: _Plan) -> tuple[float, float, float, float] | None:
    """The track's extent in view coordinates (x, −y) with a margin, from the session."""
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
    plan_or_results : _Plan or RunResults
    seat_scheme : str, optional
        The scheme the 3D seat and track tabs open on.
    active_tab : str
        The tab the viewer opens on (one of :data:`TAB_NAMES`).
    """
    plan = (
        plan_or_results
        if isinstance(plan_or_results, _Plan)
        else _plan(plan_or_results, seat_scheme, MAX_FULL_RATE_S)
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


# --------------------------------------------------------------------------------------------
# the about document


def _plausibility_lines(meta: dict[str, Any]) -> list[str]:
    """The plausibility gate's warnings (relaxed or borderline checks) for the About page."""
    texts = plausibility_warnings(meta)
    if not texts:
        return []
    return ["- **Plausibility warnings** (the numbers may not be physical):"] + [
        f"    - {t}" for t in texts
    ]


def _about(plan: _Plan, track_top: float | None, n_turns: int) -> str:
    res = plan.results
    meta = res.session.metadata or {}
    source = meta.get("source") or meta.get("source_file") or res.run_info.get("input") or "?"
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
    lines += _plausibility_lines(meta)
    if plan.bucket > 1:
        lines.append(
            f"- **Decimated**: longer than {_minutes(plan.max_full_rate_s)}, so every series keeps "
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


# --------------------------------------------------------------------------------------------
# sending


def _emit(rec: rr.RecordingStream, plan: _Plan) -> tuple[int, int]:
    em = _Emitter(rec, plan)
    for s in plan.series:
        if not em.series(s):
            plan.remarks.append(f"{s.path}: no finite sample (not logged)")
    em.seat()
    track_top = em.track() if plan.has_track else None
    n_turns = em.turns()
    em.scores()
    em.conflicts()
    em.static(
        "/about",
        rr.TextDocument(_about(plan, track_top, n_turns), media_type=rr.MediaType.MARKDOWN),
    )
    rec.send_blueprint(build_blueprint(plan), make_active=True, make_default=True)
    return len(em.entities), em.rows


def _new_stream(plan: _Plan) -> rr.RecordingStream:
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
    plan = _plan(results, seat_scheme, max_full_rate_s)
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


def _rerun_executable() -> str:
    """The viewer binary shipped in the rerun-sdk wheel (``rerun_cli``), else ``rerun`` on PATH."""
    candidates: list[Path] = []
    try:
        import rerun_cli

        base = Path(rerun_cli.__file__).parent
        candidates += [
            base / "Rerun.app" / "Contents" / "MacOS" / "Rerun",
            base / "rerun",
            base / "rerun.exe",
        ]
    except ImportError:  # pragma: no cover - the wheel always ships it
        pass
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    found = shutil.which("rerun")
    if found:
        return found
    raise OutputError(
        "the Rerun viewer executable was not found (rerun-sdk installs it as `rerun`); "
        "write the recording with --save-rrd FILE.rrd instead"
    )


def _child_env(extra: Mapping[str, str] | None) -> dict[str, str]:
    env = dict(os.environ)
    env["CI"] = "1"  # Rerun 0.46 turns its viewer analytics off when CI is set
    env.pop("FORCE_RERUN_ANALYTICS", None)
    if extra:
        env.update(extra)
    return env


def check_viewer_can_open(env: Mapping[str, str] | None = None) -> None:
    """Raise the :func:`spawn_viewer` error now, before a long run, when no window can open."""
    if not _has_display(env):
        raise OutputError(
            "cannot open the Rerun viewer: there is no display (neither DISPLAY nor "
            f"WAYLAND_DISPLAY is set). {_SAVE_HINT}"
        )


def _has_display(env: Mapping[str, str] | None = None) -> bool:
    """Whether a window can open (Linux: DISPLAY or WAYLAND_DISPLAY; other systems: yes)."""
    if not sys.platform.startswith("linux"):
        return True
    merged = {**os.environ, **(env or {})}
    return bool(merged.get("DISPLAY") or merged.get("WAYLAND_DISPLAY"))


def _free_port(preferred: int = 0) -> int:
    """``preferred`` if it is free on 127.0.0.1, else a free port (0: any free port)."""
    for candidate in (preferred, 0) if preferred else (0,):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", candidate))
            except OSError:
                continue
            return int(s.getsockname()[1])
    raise OutputError("no free TCP port on 127.0.0.1 for the Rerun viewer")  # pragma: no cover


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _tail(log: IO[bytes], limit: int = 1500) -> str:
    """The viewer's own words on why it stopped: its error lines, else its last lines."""
    try:
        log.flush()
        log.seek(0)
        text = _ANSI.sub("", log.read().decode("utf-8", "replace"))
    except (OSError, ValueError):
        return ""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower()]
    return "\n".join(errors or lines[-5:])[-limit:]


#: Viewer processes this program started, with their log files (kept open for them).
_CHILDREN: list[tuple[subprocess.Popen[bytes], IO[bytes]]] = []


def _start(
    args: list[str],
    ports: Sequence[int],
    what: str,
    env: Mapping[str, str] | None,
    timeout_s: float,
    hint: str,
) -> tuple[subprocess.Popen[bytes], IO[bytes]]:
    log = tempfile.TemporaryFile(prefix="asreplay-rerun-")  # noqa: SIM115 - lives with the child
    try:
        proc = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=log,
            env=_child_env(env),
            start_new_session=True,  # Ctrl-C in the terminal does not take the viewer down
        )
    except OSError as exc:
        log.close()
        raise OutputError(f"cannot start {what} ({args[0]}): {exc}; {hint}") from exc
    deadline = time.monotonic() + timeout_s
    pending = list(ports)
    while pending:
        code = proc.poll()
        if code is not None:
            detail = _tail(log)
            log.close()
            raise OutputError(
                f"{what} exited at start (code {code}){': ' + detail if detail else ''}\n{hint}"
            )
        try:
            with socket.create_connection(("127.0.0.1", pending[0]), timeout=0.2):
                pending.pop(0)
                continue
        except OSError:
            pass
        if time.monotonic() > deadline:
            proc.kill()
            proc.wait(5)
            detail = _tail(log)
            log.close()
            raise OutputError(
                f"{what} did not listen on 127.0.0.1:{pending[0]} within {timeout_s:.0f} s"
                f"{': ' + detail if detail else ''}\n{hint}"
            )
        time.sleep(0.1)
    _CHILDREN.append((proc, log))  # referenced for the program's life: no "still running" warning
    return proc, log


def _stream(plan: _Plan, grpc_port: int) -> tuple[int, int]:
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


_SAVE_HINT = (
    "Write the recording instead with `--save-rrd FILE.rrd` and open it where there is a screen "
    "(`rerun FILE.rrd`), or use `--serve` for the web viewer."
)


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
    plan = _plan(results, seat_scheme, max_full_rate_s)
    if not headless:
        check_viewer_can_open(env)
    for note in plan.notices:
        if on_notice is not None:
            on_notice(note)
    grpc_port = port or _free_port()
    args = [
        _rerun_executable(),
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
    proc, log = _start(args, [grpc_port], "the Rerun viewer", env, startup_timeout_s, _SAVE_HINT)
    try:
        entities, rows = _stream(plan, grpc_port)
    except OutputError as exc:
        try:  # the viewer may have died while we streamed (no X server, no GPU)
            died = proc.wait(2.0)
        except subprocess.TimeoutExpired:
            raise OutputError(f"{exc}\n{_SAVE_HINT}") from exc
        raise OutputError(
            f"the Rerun viewer exited (code {died}): {_tail(log)}\n{_SAVE_HINT}"
        ) from exc
    status = proc.poll()
    if status is not None and status != 0:
        raise OutputError(f"the Rerun viewer exited (code {status}): {_tail(log)}\n{_SAVE_HINT}")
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
    plan = _plan(results, seat_scheme, max_full_rate_s)
    for note in plan.notices:
        if on_notice is not None:
            on_notice(note)
    port = _free_port(9090) if port is None else (port or _free_port())
    grpc_port = _free_port(9876) if grpc_port is None else (grpc_port or _free_port())
    hint = "Write the recording with `--save-rrd FILE.rrd` instead, or pick other ports."
    args = [
        _rerun_executable(),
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
    proc, _log = _start(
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
    if open_browser and _has_display(env):  # else webbrowser may start lynx in the terminal
        webbrowser.open(url)
    if block:
        viewer.wait()
    return viewer
