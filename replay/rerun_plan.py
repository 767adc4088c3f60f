"""What a Rerun recording of a run holds, without Rerun: entity paths, units, clocks, buckets.

:func:`make_plan` turns a :class:`replay.results.RunResults` into a :class:`Plan`: every scalar
series with its entity path, display unit and scale, the clocks (session time, lap distance in
mm), the min/max decimation bucket of a long session, and the ``/about`` text. The emitter in
:mod:`replay.rerun_log` sends a plan to Rerun; nothing here imports ``rerun``, so the plan is
tested and reasoned about without the SDK. Entity paths and units are listed in
:mod:`replay.rerun_log`'s docstring.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from importers.plausibility import plausibility_warnings
from importers.schema import WORLDS
from replay.decimate import bucket_extremes
from replay.errors import ConfigError, InputError
from replay.palette import (
    REFERENCE_COLOR,
    RGB,
    WORLD_COLORS,
    scheme_color,
    shade,
)
from replay.results import RunResults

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
#: The trunk: an ellipsoid between bladders 2 and 5, displaced laterally by d.
TRUNK_CENTER = (0.04, 0.0, 0.33)  # sits on the seat pan, widest at the trunk bladders
TRUNK_HALF_SIZES = (0.10, 0.17, 0.25)

# Colour scales: viridis for inner pressure, green-yellow-red for perceived-pressure error.
VIRIDIS = ((68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37))
ERROR_SCALE = ((26, 150, 65), (166, 217, 106), (255, 255, 191), (253, 174, 97), (215, 25, 28))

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
        Scheme shown on the 3D seat.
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


# --------------------------------------------------------------------------------------------
# decimation


def minmax_indices(values: np.ndarray, bucket: int) -> np.ndarray:
    """Indices of the minimum and maximum of each ``bucket``-sample stretch, in time order.

    NaN samples are ignored; a stretch of NaN only contributes nothing. With ``bucket == 1``
    this is every finite sample.

    Parameters
    ----------
    values : ndarray
        One series, float, in its own unit [any].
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
class Series:
    path: str
    name: str
    color: RGB
    table: str  # "session", "models" or "scheme:<id>": which time column it uses
    values: Callable[[], np.ndarray]  # lazily: a one-hour run does not fit in memory twice
    width: float = 1.5


@dataclass
class Clock:
    t_ns: np.ndarray
    distance_mm: np.ndarray | None


@dataclass
class Plan:
    results: RunResults
    seat_scheme: str
    bucket: int
    duration_s: float
    rate_hz: float
    clocks: dict[str, Clock]
    series: list[Series]
    has_track: bool
    has_reference: bool
    max_full_rate_s: float = MAX_FULL_RATE_S
    notices: list[str] = field(default_factory=list)
    remarks: list[str] = field(default_factory=list)  # for /about only


def table_column(table: pa.Table, name: str) -> np.ndarray:
    """A column as float64 (booleans as 0/1, nulls as NaN), in the table's unit.

    Parameters
    ----------
    table : pa.Table
        A models or scheme table.
    name : str
        The column.
    """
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
    t = table_column(table, "t")
    bad = np.flatnonzero(~np.isfinite(t) | np.r_[False, ~(np.diff(t) > 0)])
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{name}: time 't' is not finite and increasing at row {i} (t = {t[i]!r})")


def make_plan(results: RunResults, seat_scheme: str | None, max_full_rate_s: float) -> Plan:
    """What the recording of ``results`` holds: its series, clocks and decimation bucket.

    Parameters
    ----------
    results : RunResults
        The run.
    seat_scheme : str or None
        The scheme the 3D seat shows (None: ``actual`` when the run has it, else the first
        scheme).
    max_full_rate_s : float
        Sessions up to this long are logged at full rate [s]; longer ones are decimated.

    Raises
    ------
    InputError
        ``results`` is not a run, has no scheme, or a table breaks the results contract.
    ConfigError
        ``max_full_rate_s`` is not positive, or ``seat_scheme`` is not in the run.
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
    clocks["models"] = _make_clock(table_column(results.models, "t"), t_s, distance)
    for sid, tbl in results.schemes.items():
        clocks[f"scheme:{sid}"] = _make_clock(table_column(tbl, "t"), t_s, distance)

    series = _world_series(results) + _scheme_series(results)
    has_reference = "chassis_p_lat_perceived" in results.models.column_names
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
    return Plan(
        results=results,
        seat_scheme=seat_scheme,
        bucket=bucket,
        duration_s=duration,
        rate_hz=rate,
        clocks=clocks,
        series=series,
        has_track=has_track,
        has_reference=has_reference,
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
        x = table_column(table, name)
        if op == "div":
            return x / scale if scale != 1.0 else x
        if op == "mul":
            return x * scale
        return np.degrees(x)

    return get


def _world_series(results: RunResults) -> list[Series]:
    session_tbl = results.session.table
    models = results.models
    out: list[Series] = []
    for w in WORLDS:
        color = WORLD_COLORS[w]
        out += [
            Series(
                f"/world/{w}/accel/x",
                f"{w} a_x [m/s²]",
                color,
                "session",
                _getter(session_tbl, f"{w}_ax"),
            ),
            Series(
                f"/world/{w}/accel/y",
                f"{w} a_y [m/s²]",
                color,
                "session",
                _getter(session_tbl, f"{w}_ay"),
            ),
            Series(
                f"/world/{w}/roll",
                f"{w} roll [deg]",
                color,
                "session",
                _getter(session_tbl, f"{w}_roll", op="deg"),
            ),
        ]
        spec = [
            ("d", f"{w} trunk d [mm]", 1e3, "mul", color),
            ("p_lat", f"{w} p_lat model [kPa]", PA_PER_KPA, "div", color),
            ("p_star", f"{w} p* haptic (4.4) [kPa]", PA_PER_KPA, "div", shade(color, 0.7)),
            ("p_star_filtered", f"{w} p̂* haptic (4.5) [kPa]", PA_PER_KPA, "div", shade(color, 1.4)),
            (
                "p_lat_perceived",
                "reference: chassis p_lat perceived [kPa]"
                if w == "chassis"
                else "cueing p_lat perceived (platform only) [kPa]",
                PA_PER_KPA,
                "div",
                REFERENCE_COLOR if w == "chassis" else shade(color, 0.6),
            ),
        ]
        for suffix, name, scale, op, col in spec:
            column = f"{w}_{suffix}"
            if column in models.column_names:
                out.append(
                    Series(
                        f"/world/{w}/{suffix}",
                        name,
                        col,
                        "models",
                        _getter(models, column, scale, op),
                        width=2.5 if column == "chassis_p_lat_perceived" else 1.5,
                    )
                )
    return out


def _scheme_series(results: RunResults) -> list[Series]:
    out: list[Series] = []
    for sid, tbl in results.schemes.items():
        color = scheme_color(sid)
        key = f"scheme:{sid}"
        names = tbl.column_names
        for col, label, factor in (
            ("p0", "p0", 0.55),
            ("p0_delivered", "p0 delivered", 0.8),
            ("y_total", "total y", 1.35),
            ("y_perceived", "perceived y", 1.0),
        ):
            if col in names:
                out.append(
                    Series(
                        f"/schemes/{sid}/{col}",
                        f"{sid} {label} [kPa]",
                        shade(color, factor),
                        key,
                        _getter(tbl, col, PA_PER_KPA),
                        width=2.0 if col == "y_perceived" else 1.5,
                    )
                )
        for n, (col, label, _c, _h) in BLADDERS.items():
            if col in names:
                left = n in (1, 2, 3, 7)
                out.append(
                    Series(
                        f"/schemes/{sid}/pc/{n}",
                        f"{sid} pc {label} [bar]",
                        shade(color, 1.3 if left else 0.7),
                        key,
                        _getter(tbl, col, PA_PER_BAR),
                    )
                )
        if "solve_time_s" in names:
            out.append(
                Series(
                    f"/schemes/{sid}/solve_time",
                    f"{sid} QP solve time [ms]",
                    color,
                    key,
                    _getter(tbl, "solve_time_s", 1e3, "mul"),
                )
            )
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


def turn_events(turns: pa.Table | None) -> list[tuple[float, str, float, str]]:
    """(time [s], text, direction marker, kind) of each turn's entry, apex and exit, in order.

    ``turns.parquet`` has one row per turn and scheme (reports.metrics): a turn appears once.

    Parameters
    ----------
    turns : pa.Table or None
        The run's turns table (None: no events).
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
# the about document


def _plausibility_lines(meta: dict[str, Any]) -> list[str]:
    """The plausibility gate's warnings (relaxed or borderline checks) for the About page."""
    texts = plausibility_warnings(meta)
    if not texts:
        return []
    return ["- **Plausibility warnings** (the numbers may not be physical):"] + [
        f"    - {t}" for t in texts
    ]


def about_text(plan: Plan, track_top: float | None, n_turns: int) -> str:
    """The ``/about`` document: units, scales, decimation, the session and its notes (Markdown).

    Parameters
    ----------
    plan : Plan
        The recording's plan.
    track_top : float or None
        Top of the track map's error colour scale [Pa] (None: no track map).
    n_turns : int
        Turns logged to ``/turns/log``.
    """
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
        f"{SEAT_RATE_HZ:.0f} Hz. Solid body: the simulator trunk displaced by the cueing d; "
        "wireframe: the real-car trunk displaced by the chassis d (the target).",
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
