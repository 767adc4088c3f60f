"""Segment a session into turns from the chassis lateral acceleration.

A turn is a stretch where the low-passed chassis lateral acceleration ``|a_y|`` stays above the
exit threshold and somewhere reaches the enter threshold (a hysteresis comparator run forward,
with the entry moved back to where ``|a_y|`` rose above the exit level, so entry and exit are
measured at the same level). Segments shorter than the minimum duration are dropped;
same-direction segments separated by a short dip merge into one turn (a double-apex corner).
Opposite-direction segments back to back form a chicane: they stay **two turns** (each with its
own direction) linked by the same ``complex`` id, and so do same-direction corners linked by a
short straight (Jacques → Gilles at Calabogie), which are *not* merged when the car straightens
between them.

Sign convention (ISO 8855, y left): a left turn has a positive chassis ``a_y``.

When the session has lap distance, each turn's apex is located on the lap; apexes of the same
direction within ``match_tolerance_m`` of each other on different laps are the same corner and
get the same ``turn_id`` (numbered by position on the lap), so a corner keeps its id across laps
and across sessions of the same track. Without distance, turns are numbered in order within each
lap (or over the whole session without a lap column).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
from scipy import signal

from importers.schema import Session
from replay.errors import ConfigError, ModelInputError
from replay.params import Validated, param


@dataclass(frozen=True)
class TurnConfig(Validated):
    """Thresholds of the turn detector (every default documented here and in the report)."""

    lowpass_hz: float = param(
        1.0,
        "Hz",
        "cut-off of the Butterworth low-pass applied to chassis a_y before detection "
        "(applied forward and backward: zero phase, effective order doubled)",
        gt=0,
        le=50,
    )
    lowpass_order: int = param(2, "1", "order of the Butterworth low-pass (per pass)", ge=1, le=8)
    enter_ay: float = param(2.0, "m/s^2", "|a_y| a turn must reach (about 0.2 g)", gt=0)
    exit_ay: float = param(
        1.0,
        "m/s^2",
        "|a_y| below which a turn ends; entry and exit are measured at this level "
        "(hysteresis: must not exceed enter_ay)",
        gt=0,
    )
    min_duration_s: float = param(
        1.0, "s", "turns shorter than this (entry to exit) are dropped", ge=0
    )
    merge_gap_s: float = param(
        0.5,
        "s",
        "same-direction segments whose dip below exit_ay lasts less than this merge into one "
        "turn (double apex); longer dips leave two linked turns",
        ge=0,
    )
    link_gap_s: float = param(
        2.0,
        "s",
        "turns separated by less than this (exit to next entry) share a complex id; opposite "
        "directions make it a chicane",
        ge=0,
    )
    match_tolerance_m: float = param(
        60.0,
        "m",
        "apexes of the same direction closer than this in lap distance are the same corner "
        "(same turn id across laps)",
        gt=0,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.exit_ay > self.enter_ay:
            raise ConfigError(
                f"turns.exit_ay = {self.exit_ay} must not exceed turns.enter_ay = {self.enter_ay} "
                "[m/s^2] (hysteresis: a turn ends at a lower level than it starts)"
            )


# name -> (unit, meaning) of every column detect_turns returns; rendered into the reports
TURN_COLUMNS: dict[str, tuple[str, str]] = {
    "turn_id": ("", "corner id, stable across laps when the session has lap distance (T01, T02…)"),
    "occurrence": ("1", "order of this turn in the session, from 0"),
    "lap": ("1", "lap at the apex (null without a lap column)"),
    "direction": ("", "left (a_y > 0, ISO 8855 y left) or right"),
    "t_entry": ("s", "low-passed |a_y| rises above exit_ay"),
    "t_apex": ("s", "peak low-passed |a_y|"),
    "t_exit": ("s", "low-passed |a_y| falls below exit_ay"),
    "duration_s": ("s", "t_exit - t_entry"),
    "s_entry": ("m", "lap distance at entry (NaN without distance)"),
    "s_apex": ("m", "lap distance at the apex (NaN without distance)"),
    "s_exit": ("m", "lap distance at exit (NaN without distance)"),
    "peak_ay": ("m/s^2", "low-passed chassis a_y at the apex (signed)"),
    "complex": ("", "turn_id of the first turn of a linked sequence (chicane, linked corners)"),
    "chicane": ("", "the turn's complex holds both directions"),
    "partial": ("", "the turn is cut by the start or the end of the session"),
}

TURN_SCHEMA = pa.schema(
    [
        ("turn_id", pa.string()),
        ("occurrence", pa.int64()),
        ("lap", pa.int64()),
        ("direction", pa.string()),
        ("t_entry", pa.float64()),
        ("t_apex", pa.float64()),
        ("t_exit", pa.float64()),
        ("duration_s", pa.float64()),
        ("s_entry", pa.float64()),
        ("s_apex", pa.float64()),
        ("s_exit", pa.float64()),
        ("peak_ay", pa.float64()),
        ("complex", pa.string()),
        ("chicane", pa.bool_()),
        ("partial", pa.bool_()),
    ],
    metadata={b"asreplay.units": json.dumps({k: u for k, (u, _) in TURN_COLUMNS.items()}).encode()},
)


def _check_array(name: str, values: Any, n: int | None) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise ModelInputError(
            f"detect_turns: {name} must be one-dimensional, got shape {arr.shape}"
        )
    if n is not None and arr.size != n:
        raise ModelInputError(f"detect_turns: {name} has {arr.size} samples, t has {n}")
    return arr


def lowpass_ay(t: np.ndarray, ay: np.ndarray, config: TurnConfig = TurnConfig()) -> np.ndarray:
    """Zero-phase Butterworth low-pass of the lateral acceleration.

    Parameters
    ----------
    t : time [s], uniform (the canonical clock)
    ay : lateral acceleration [m/s^2]
    config : cut-off ``lowpass_hz`` [Hz] and ``lowpass_order``

    Returns
    -------
    The filtered a_y [m/s^2]. ``scipy.signal.sosfiltfilt`` runs the filter forward and
    backward, so the result has no delay (offline analysis) and an effective order twice
    ``lowpass_order``, -6 dB at the cut-off. A cut-off at or above 0.45 times the sample rate
    leaves the signal unfiltered.
    """
    n = ay.size
    if n < 2:
        return ay.copy()
    fs = (n - 1) / (t[-1] - t[0])
    if config.lowpass_hz >= 0.45 * fs:
        return ay.copy()
    sos = signal.butter(config.lowpass_order, config.lowpass_hz, fs=fs, output="sos")
    # the default pad length (3x the filter's order) must fit in the signal
    padlen = min(3 * (2 * sos.shape[0] + 1), n - 1)
    return np.asarray(signal.sosfiltfilt(sos, ay, padlen=padlen))


def _segments(a_lp: np.ndarray, config: TurnConfig) -> list[list[int]]:
    """[start, stop) runs of |a| >= exit_ay that reach enter_ay, same-direction dips merged."""
    mag = np.abs(a_lp)
    above = mag >= config.exit_ay
    edges = np.flatnonzero(np.diff(above.astype(np.int8)))
    starts = list(edges[~above[edges]] + 1)
    stops = list(edges[above[edges]] + 1)
    if above[0]:
        starts.insert(0, 0)
    if above[-1]:
        stops.append(a_lp.size)
    segs = [[s, e] for s, e in zip(starts, stops, strict=True) if mag[s:e].max() >= config.enter_ay]
    return segs


def detect_turns(
    t: Any,
    ay: Any,
    distance: Any | None = None,
    lap: Any | None = None,
    config: TurnConfig = TurnConfig(),
) -> pa.Table:
    """Segment a session into turns from the chassis lateral acceleration.

    Parameters
    ----------
    t : time [s], strictly increasing and uniform (the canonical clock)
    ay : chassis lateral acceleration [m/s^2], ISO 8855 (y left: positive in a left turn)
    distance : lap distance [m], optional; gives ``s_*`` and ids stable across laps
    lap : lap number per sample, optional
    config : thresholds, see :class:`TurnConfig`

    Returns
    -------
    One row per turn in time order, columns documented in :data:`TURN_COLUMNS`.

    Notes
    -----
    1. ``a_y`` is low-passed without delay (:func:`lowpass_ay`).
    2. Hysteresis: a turn is a run of ``|a_y| >= exit_ay`` that reaches ``enter_ay``
       (what a comparator that switches on at ``enter_ay`` and off at ``exit_ay`` finds, with
       the entry moved back to the ``exit_ay`` crossing so both ends are at the same level).
    3. Same-direction runs separated by less than ``merge_gap_s`` without ``a_y`` changing
       sign merge into one turn (a double apex); the apex is the higher peak.
    4. Turns shorter than ``min_duration_s`` are dropped.
    5. Turns less than ``link_gap_s`` apart share a ``complex`` id; a complex with both
       directions is a chicane. Chicane halves stay separate turns so that every turn has
       one loaded side for the per-turn metrics.
    6. Ids: with ``distance``, apexes of one direction within ``match_tolerance_m`` of each
       other (single linkage over all laps) are one corner; corners are numbered by their
       median apex distance. Without it, turns are numbered in order within each lap.
    """
    t_arr = _check_array("t", t, None)
    n = t_arr.size
    a = _check_array("ay", ay, n)
    for name, arr in (("t", t_arr), ("ay", a)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ModelInputError(
                f"detect_turns: {name} has a non-finite value at sample {bad[0]} "
                f"({bad.size} in all)"
            )
    if n >= 2:
        dt = np.diff(t_arr)
        bad = np.flatnonzero(~(dt > 0))
        if bad.size:
            raise ModelInputError(
                f"detect_turns: t is not strictly increasing at sample {bad[0] + 1}"
            )
    s = _check_array("distance", distance, n) if distance is not None else None
    if s is not None:
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            raise ModelInputError(
                f"detect_turns: distance has a non-finite value at sample {bad[0]} "
                f"({bad.size} in all)"
            )
    lap_arr = None
    if lap is not None:
        lap_arr = np.asarray(lap)
        if lap_arr.shape != (n,):
            raise ModelInputError(f"detect_turns: lap has shape {lap_arr.shape}, t has ({n},)")
    if n < 2:
        return TURN_SCHEMA.empty_table()

    a_lp = lowpass_ay(t_arr, a, config)
    segs = _segments(a_lp, config)

    merged: list[list[int]] = []
    for seg in segs:
        if merged:
            prev = merged[-1]
            same_side = np.sign(a_lp[prev[0]]) == np.sign(a_lp[seg[0]])
            gap = t_arr[seg[0]] - t_arr[prev[1] - 1]
            no_crossing = bool(
                np.all(np.sign(a_lp[prev[1] - 1 : seg[0] + 1]) == np.sign(a_lp[seg[0]]))
            )
            if same_side and gap < config.merge_gap_s and no_crossing:
                prev[1] = seg[1]
                continue
        merged.append(list(seg))
    kept = [seg for seg in merged if t_arr[seg[1] - 1] - t_arr[seg[0]] >= config.min_duration_s]

    rows: dict[str, list[Any]] = {name: [] for name in TURN_SCHEMA.names}
    for k, (i0, i1) in enumerate(kept):
        last = i1 - 1
        apex = i0 + int(np.argmax(np.abs(a_lp[i0:i1])))
        rows["occurrence"].append(k)
        rows["lap"].append(int(lap_arr[apex]) if lap_arr is not None else None)
        rows["direction"].append("left" if a_lp[apex] > 0 else "right")
        rows["t_entry"].append(float(t_arr[i0]))
        rows["t_apex"].append(float(t_arr[apex]))
        rows["t_exit"].append(float(t_arr[last]))
        rows["duration_s"].append(float(t_arr[last] - t_arr[i0]))
        for key, idx in (("s_entry", i0), ("s_apex", apex), ("s_exit", last)):
            rows[key].append(float(s[idx]) if s is not None else math.nan)
        rows["peak_ay"].append(float(a_lp[apex]))
        rows["partial"].append(bool(i0 == 0 or i1 == n))

    rows["turn_id"] = _turn_ids(rows, s is not None, config.match_tolerance_m)
    complexes: list[str] = []
    chicane: list[bool] = []
    group_start = 0
    for k in range(len(kept) + 1):
        linked = (
            0 < k < len(kept) and rows["t_entry"][k] - rows["t_exit"][k - 1] < config.link_gap_s
        )
        if k > 0 and not linked:
            dirs = set(rows["direction"][group_start:k])
            complexes += [rows["turn_id"][group_start]] * (k - group_start)
            chicane += [len(dirs) > 1] * (k - group_start)
            group_start = k
    rows["complex"] = complexes
    rows["chicane"] = chicane
    return pa.table(rows, schema=TURN_SCHEMA)


def _turn_ids(rows: dict[str, list[Any]], has_distance: bool, tolerance_m: float) -> list[str]:
    count = len(rows["occurrence"])
    if not has_distance:
        ids = []
        seen: dict[Any, int] = {}
        for lap in rows["lap"]:
            seen[lap] = seen.get(lap, 0) + 1
            ids.append(f"T{seen[lap]:02d}")
        return ids
    s_apex = np.asarray(rows["s_apex"], dtype=np.float64)
    direction = np.asarray(rows["direction"], dtype=object)
    clusters: list[np.ndarray] = []
    for side in ("left", "right"):
        idx = np.flatnonzero(direction == side)
        idx = idx[np.argsort(s_apex[idx], kind="stable")]
        if idx.size == 0:
            continue
        # single linkage along the lap: a jump larger than the tolerance starts a new corner
        breaks = np.flatnonzero(np.diff(s_apex[idx]) > tolerance_m) + 1
        clusters += np.split(idx, breaks)
    clusters.sort(key=lambda members: float(np.median(s_apex[members])))
    ids = [""] * count
    for number, members in enumerate(clusters, start=1):
        for m in members:
            ids[int(m)] = f"T{number:02d}"
    return ids


def session_turns(session: Session, config: TurnConfig = TurnConfig()) -> pa.Table:
    """:func:`detect_turns` on a canonical session (chassis a_y, lap distance and lap if present).

    Parameters
    ----------
    session : Session
        A canonical session (``chassis_ay``; ``distance`` and ``lap`` when it has them).
    config : TurnConfig
        Thresholds, see :class:`TurnConfig`.

    Returns
    -------
    pa.Table
        As :func:`detect_turns`.
    """
    return detect_turns(
        session.t,
        session.column("chassis_ay"),
        distance=session.column("chassis_distance") if session.has("chassis_distance") else None,
        lap=session.column("lap") if session.has("lap") else None,
        config=config,
    )


def corner_table(turns: pa.Table) -> list[dict[str, Any]]:
    """The corners of a turn (or metrics) table: ``turn_id, direction, s_ref`` (median apex [m]).

    Parameters
    ----------
    turns : pa.Table
        A turns or turns.parquet table (``turn_id``, ``direction``, ``s_apex``).

    Returns
    -------
    list of dict
        One ``{"turn_id", "direction", "s_ref"}`` per corner, ``s_ref`` [m] NaN without lap
        distance.
    """
    groups: dict[str, dict[str, Any]] = {}
    for tid, direction, s_apex in zip(
        turns.column("turn_id").to_pylist(),
        turns.column("direction").to_pylist(),
        turns.column("s_apex").to_pylist(),
        strict=True,
    ):
        g = groups.setdefault(tid, {"turn_id": tid, "direction": direction, "s": []})
        g["s"].append(math.nan if s_apex is None else float(s_apex))
    out = []
    for g in groups.values():
        s = np.asarray(g.pop("s"))
        g["s_ref"] = float(np.median(s)) if s.size and np.all(np.isfinite(s)) else math.nan
        out.append(g)
    return sorted(out, key=lambda c: (c["s_ref"], c["turn_id"]))


def match_corners(
    turns: pa.Table, reference: list[dict[str, Any]], tolerance_m: float
) -> tuple[pa.Table, list[dict[str, Any]]]:
    """Rename a session's turn ids after a reference set of corners of the same track.

    Each corner of ``turns`` (see :func:`corner_table`) takes the id of the reference corner of
    the same direction whose ``s_ref`` [m] is nearest, within ``tolerance_m``, one to one,
    nearest pairs first; a corner the reference lacks gets the next free ``T<n>`` id. This keeps
    a corner's id across sessions even when a session misses a corner (which would shift ids
    numbered by position). Without lap distance (``s_ref`` NaN) nothing is renamed.

    Parameters
    ----------
    turns : pa.Table
        The session's turns (or per-turn metrics) table.
    reference : list of dict
        The track's known corners (``turn_id``, ``direction``, ``s_ref`` [m]).
    tolerance_m : float
        Largest apex distance between a corner and its reference [m].

    Returns
    -------
    ``(turns with turn_id and complex renamed, the corners to add to the reference)``.
    """
    mine = corner_table(turns)
    reference = [c for c in reference if math.isfinite(c["s_ref"])]
    if not mine or not all(math.isfinite(c["s_ref"]) for c in mine):
        return turns, []
    if not reference:
        return turns, mine
    pairs = sorted(
        (abs(a["s_ref"] - b["s_ref"]), a["turn_id"], b["turn_id"])
        for a in mine
        for b in reference
        if a["direction"] == b["direction"]
        and math.isfinite(b["s_ref"])
        and abs(a["s_ref"] - b["s_ref"]) <= tolerance_m
    )
    rename: dict[str, str] = {}
    used: set[str] = set()
    for _, a_id, b_id in pairs:
        if a_id in rename or b_id in used:
            continue
        rename[a_id] = b_id
        used.add(b_id)
    taken = {c["turn_id"] for c in reference}
    numbers = [int(t[1:]) for t in taken if t[:1] == "T" and t[1:].isdigit()]
    next_number = max(numbers, default=0) + 1
    added = []
    for c in mine:
        if c["turn_id"] not in rename:
            new_id = f"T{next_number:02d}"
            next_number += 1
            rename[c["turn_id"]] = new_id
            added.append({**c, "turn_id": new_id})
    out = turns
    for col in ("turn_id", "complex"):
        if col in turns.column_names:
            values = [rename.get(v, v) for v in turns.column(col).to_pylist()]
            i = turns.column_names.index(col)
            out = out.set_column(i, turns.schema.field(col), pa.array(values, pa.string()))
    return out, added
