"""Importing a session log into the canonical :class:`~importers.schema.Session`.

``load_session`` = open the format's reader, pick or read the mapping, read only the mapped raw
channels, convert units, derive angles, check the timing, resample onto one clock, simulate the
platform if the log has none, validate, attach the metadata.
"""

from __future__ import annotations

import hashlib
import threading
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from importers import mapping as M
from importers import units as U
from importers.base import ChannelInfo, Reader
from importers.plausibility import check_session, plausibility_warnings, validate_names
from importers.readers import open_reader
from importers.resample import Track, resample
from importers.ros import imu_mapping_doc
from importers.schema import OPTIONAL, RECORDED_PC, REQUIRED, Session, make_session
from replay.atomic import atomic_file, write_table
from replay.errors import MissingChannelError, SessionError
from replay.isolation import call_isolated, in_child, time_limit_s

CUEING = tuple(c for c in REQUIRED if c.startswith("cueing_"))
CHASSIS = tuple(c for c in REQUIRED if c.startswith("chassis_"))
_LIST_LIMIT = 80


def file_sha256(path: Path | str, block: int = 1 << 20, stop: threading.Event | None = None) -> str:
    """SHA-256 of a file, hex, read in 1 MiB blocks (bounded memory for any size).

    ``stop`` (set by another thread) abandons the work early; the result is then meaningless.

    Parameters
    ----------
    path : Path or str
        A file, or a ROS 2 bag folder (its files' relative names and contents, in name order).
    block : int
        Read size [bytes].
    stop : threading.Event, optional
        Set by another thread to abandon the work early; the result is then meaningless.

    Returns
    -------
    str
        The hex digest.

    Raises
    ------
    SessionError
        The file cannot be read.
    """
    h = hashlib.sha256()
    path = Path(path)
    # a ROS 2 bag is a folder: its files' names and contents, in name order
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    try:
        for f in files:
            if path.is_dir():
                h.update(str(f.relative_to(path)).encode() + b"\0")
            with open(f, "rb") as fh:
                while chunk := fh.read(block):
                    h.update(chunk)
                    if stop is not None and stop.is_set():
                        break
    except OSError as exc:
        raise SessionError(f"cannot read {path}: {exc.strerror or exc}") from None
    return h.hexdigest()


def _size(path: Path) -> int:
    """Bytes of a file, or of every file in a folder (a ROS 2 bag)."""
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def is_session_source(path: Path | str) -> bool:
    """A session log: a file, or a ROS 2 bag folder (``metadata.yaml`` inside).

    Parameters
    ----------
    path : Path or str
        A path given as a session.

    Returns
    -------
    bool
        True for a file or a ROS 2 bag folder.
    """
    path = Path(path)
    return path.is_file() or (path.is_dir() and (path / "metadata.yaml").is_file())


class _BackgroundHash:
    """The input's SHA-256 computed beside the import (hashlib releases the GIL)."""

    def __init__(self, path: Path) -> None:
        self._stop = threading.Event()
        self._result: list[str | BaseException] = []
        self._thread = threading.Thread(target=self._run, args=(path,), daemon=True)
        self._thread.start()

    def _run(self, path: Path) -> None:
        try:
            self._result.append(file_sha256(path, stop=self._stop))
        except BaseException as exc:  # re-raised in the caller's thread by result()
            self._result.append(exc)

    def result(self) -> str:
        self._thread.join()
        value = self._result[0]
        if isinstance(value, BaseException):
            raise value
        return value

    def cancel(self) -> None:
        self._stop.set()


def _names(channels: list[ChannelInfo]) -> str:
    names = [c.name for c in channels if c.numeric]
    more = len(names) - _LIST_LIMIT
    shown = ", ".join(names[:_LIST_LIMIT])
    return shown + (f", ... ({more} more)" if more > 0 else "")


def choose_mapping(
    reader: Reader, mapping: M.Mapping | str | Path | None
) -> tuple[M.Resolved, list[M.Resolved]]:
    """The mapping to use (given, or the best-matching preset) resolved on the file.

    Returns the chosen resolution and every preset tried (for error messages and inspect).

    Parameters
    ----------
    reader : Reader
        The opened file.
    mapping : Mapping, str, Path or None
        A mapping, a preset name or a TOML file; None tries every preset.

    Returns
    -------
    chosen : Resolved
        The mapping matched on the file's channels.
    tried : list of Resolved
        Every preset tried (for error messages and ``inspect``); ``[chosen]`` for a given
        mapping.
    """
    listing = reader.channels()
    if mapping is not None:
        res = M.resolve(M.get_mapping(mapping), listing, reader.tabular)
        return res, [res]
    tried = []
    for name in M.preset_names():
        m = M.preset(name)
        if m.formats and reader.format not in m.formats:
            continue
        tried.append(M.resolve(m, listing, reader.tabular))
    usable = [r for r in tried if all(c in r.found for c in CHASSIS)]
    if usable:
        return max(usable, key=lambda r: r.score()), tried
    by_type = _imu_by_type(reader)
    if by_type is not None:
        return by_type, [*tried, by_type]
    best = max(tried, key=lambda r: r.score()) if tried else None
    if best is None:
        raise SessionError(f"{reader.path}: no mapping preset applies to {reader.format} files")
    raise MissingChannelError(
        f"{reader.path}: no built-in mapping matches this file (tried "
        f"{', '.join(r.mapping.name for r in tried)}); closest: {best.mapping.name}, which "
        f"misses {', '.join(f'{c} ({best.missing[c][0]})' for c in CHASSIS if c in best.missing)}. "
        f"The file has: {_names(listing)}. Write a mapping TOML and give it with "
        "--mapping FILE.toml (README, 'Importers and mappings')."
    )


def _imu_by_type(reader: Reader) -> M.Resolved | None:
    """A mapping for ``sensor_msgs/Imu`` topics found by message type (MCAP, ROS bags)."""
    if reader.tabular:
        return None
    doc = imu_mapping_doc(reader)
    if doc is None:
        return None
    m = M.parse_mapping(doc, "detected:sensor_msgs/Imu")
    return M.resolve(m, reader.channels(), reader.tabular)


def _check_complete(reader: Reader, res: M.Resolved) -> bool:
    """Raise for missing channels; return True when the platform must be simulated."""
    listing = reader.channels()
    must = [
        c
        for c, spec in res.mapping.channels.items()
        if c in res.missing and not spec.optional and c not in CUEING
    ]
    must += [c for c in CHASSIS if c not in res.found and c not in must]
    cue_found = [c for c in CUEING if c in res.found]
    if cue_found and len(cue_found) < len(CUEING):
        must += [c for c in CUEING if c not in res.found]
    if must:
        detail = ", ".join(
            f"{c} (looked for {' or '.join(res.missing[c]) if c in res.missing else 'no mapping entry'})"
            for c in must
        )
        raise MissingChannelError(
            f"{reader.path}: required channel(s) missing with mapping {res.mapping.name!r}: "
            f"{detail}. The file has: {_names(listing)}"
        )
    return not cue_found


def load_session(
    path: Path | str,
    mapping: M.Mapping | str | Path | None = None,
    rate_hz: float = 1000.0,
    *,
    time_source: str = "log_time",
    recover: bool = False,
    allow_gaps: bool = False,
    max_gap_s: float = 0.05,
    accept: Sequence[str] = (),
    dbc: Path | str | None = None,
) -> Session:
    """Import a session log (MCAP, Parquet/Arrow, CSV, MAT, MDF4) as a canonical session.

    Parameters
    ----------
    path
        The log file; its format is detected from its content, then its suffix.
    mapping
        ``None`` (auto-detect a built-in preset), a preset name (``asreplay``, ``ros2-imu``,
        ``vi-grade``, ``canonical``) or the path of a mapping TOML file.
    rate_hz
        Rate of the output clock [Hz].
    time_source
        MCAP only: ``"log_time"`` (record time) or ``"header"`` (the message's header stamp).
    recover
        Keep what is readable of a damaged file (warns; the metadata says how much).
    allow_gaps
        Bridge gaps longer than ``max_gap_s`` [s] by interpolation instead of refusing them
        (they are listed in the metadata either way).
    max_gap_s
        An interval between two samples of a channel longer than this [s] and than 1.5 times
        its nominal interval is a gap.
    accept
        Plausibility checks relaxed by name (:data:`importers.plausibility.CHECKS`), besides
        those the mapping relaxes; a relaxed failure is a warning in the metadata.
    dbc
        A CAN database (.dbc) decoding an MDF file's raw CAN frames into signals.

    Raises
    ------
    SessionError, MissingChannelError
        Naming the file, the channel and the first bad sample.
    ImplausibleSessionError
        The session fails a plausibility check (:func:`importers.plausibility.check_session`).
    """
    path = Path(path)
    reader = open_reader(path, time_source=time_source, recover=recover, dbc=dbc or None)
    if reader.native_code and not _in_isolated_child():
        return _load_isolated(
            path,
            mapping,
            rate_hz,
            time_source,
            recover,
            allow_gaps,
            max_gap_s,
            reader.format,
            tuple(accept),
            dbc,
        )
    sha = _BackgroundHash(path)
    try:
        accepted = validate_names(accept)
        session = _load(path, reader, sha, mapping, rate_hz, time_source, allow_gaps, max_gap_s)
        return _gate(session, accepted, str(path))
    finally:
        sha.cancel()  # a no-op once the hash is done; stops the thread on an error


def _in_isolated_child() -> bool:
    return in_child()


def _load_capturing(*args: Any) -> tuple[Session, list[tuple[str, type[Warning]]]]:
    """:func:`load_session` in a child process; its warnings go back with the session."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        session = load_session(
            *args[:3],
            time_source=args[3],
            recover=args[4],
            allow_gaps=args[5],
            max_gap_s=args[6],
            accept=args[7],
            dbc=args[8],
        )
    return session, [(str(w.message), w.category) for w in caught]


# an isolated import's wall-time limit: generous (a loaded machine), but finite
IMPORT_BASE_S, IMPORT_PER_MB_S = 120.0, 10.0


def _load_isolated(
    path: Path,
    mapping: M.Mapping | str | Path | None,
    rate_hz: float,
    time_source: str,
    recover: bool,
    allow_gaps: bool,
    max_gap_s: float,
    fmt: str,
    accept: tuple[str, ...] = (),
    dbc: Path | str | None = None,
) -> Session:
    """Import in a child process: a reader whose native code crashes on a damaged file (a
    signal, not an exception) becomes a :class:`SessionError` naming the file."""
    out = call_isolated(
        _load_capturing,
        path,
        mapping,
        rate_hz,
        time_source,
        recover,
        allow_gaps,
        max_gap_s,
        accept,
        dbc,
        timeout_s=time_limit_s(path.stat().st_size, IMPORT_BASE_S, IMPORT_PER_MB_S),
    )
    if out.ok:
        session, caught = out.value
        for text, category in caught:
            warnings.warn(text, category, stacklevel=3)
        return session
    if out.exception is not None:
        raise out.exception
    if out.timed_out:
        raise SessionError(
            f"{path}: the {fmt} reader {out.error}: the file is most likely damaged (a reader "
            "going round in circles); nothing was written"
        )
    if out.signal_name is not None or out.exit_code is not None:
        raise SessionError(
            f"{path}: the {fmt} reader crashed reading this file ({out.error}): the file is "
            "most likely damaged; nothing was written"
        )
    raise SessionError(f"{path}: import failed: {out.error}")


def _gate(session: Session, accept: Sequence[str], where: str) -> Session:
    """The plausibility gate on a freshly imported session (the mapping's relaxations too)."""
    mapped = tuple((session.metadata.get("mapping") or {}).get("accept") or ())
    checked = check_session(session, (*accept, *mapped), where)
    for text in plausibility_warnings(checked.metadata):
        warnings.warn(f"{where}: {text}", UserWarning, stacklevel=3)
    return checked


def _raw_facts(rc: Any, declared: float | None) -> dict[str, Any]:
    """Sample count and rates of one raw channel, for the plausibility gate."""
    out: dict[str, Any] = {"samples": int(rc.t.size)}
    if rc.t.size > 1:
        step = float(np.median(np.diff(rc.t[:100_001])))
        if step > 0:
            out["measured_rate_hz"] = round(1.0 / step, 6)
    if declared:
        out["declared_rate_hz"] = float(declared)
    return out


#: a clock is bursty when this share of its steps are shorter than a fifth of its mean step
BURST_SHARE = 0.3


def _bursty(t: np.ndarray) -> bool:
    """Whether time stamps come in bursts (a recorder that batches writes) [s]."""
    if t.size < 10:
        return False
    mean = (t[-1] - t[0]) / (t.size - 1)
    return bool(mean > 0 and np.mean(np.diff(t) < 0.2 * mean) > BURST_SHARE)


def _unburst(
    path: Path, raw: dict[str, Any], needed: list[str], reader: Reader
) -> tuple[dict[str, Any], str]:
    """MCAP log times in bursts while the header stamps are regular: use the stamps (and say
    so); refuse, naming ``--time-source header``, when the stamps do not help."""
    by_clock: dict[int, bool] = {}  # one clock per topic, shared by its fields
    for rc in raw.values():
        if id(rc.t) not in by_clock:
            by_clock[id(rc.t)] = _bursty(rc.t)
    bursty = sorted(n for n, rc in raw.items() if by_clock[id(rc.t)])
    if not bursty:
        return raw, "log_time"
    topics = sorted({n.split(".", 1)[0] for n in bursty})
    hint = (
        f"{path}: the log times of {', '.join(topics)} come in bursts (a recorder that "
        "batches writes): over 30 % of the steps are under a fifth of the mean step"
    )
    try:
        header = open_reader(path, time_source="header", recover=reader.recover)
        again = header.read(needed)
    except SessionError as exc:
        raise SessionError(
            f"{hint}, and the header stamps cannot replace them ({exc}); "
            "the recorder's timing is unusable as it is"
        ) from None
    if any(_bursty(rc.t) for rc in again.values()):
        raise SessionError(f"{hint}, and so do the header stamps: the timing is unusable")
    note = f"{hint}; the messages' header stamps are regular and are used instead (time_source = header)"
    warnings.warn(note, UserWarning, stacklevel=3)  # recorded by _load's catch_warnings
    reader.info["time_source_auto"] = "header"
    return again, "header"


def _drop_bad_stamps(raw: dict[str, Any], where: str, reader: Reader) -> dict[str, Any]:
    """``[time] repair = "drop"``: keep only samples stamped later than every one before them
    (a repeated stamp keeps its first sample; after a backward step, samples are dropped until
    time passes the last good stamp). Counted in a warning and the reader's info."""
    kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # one clock per source, shared
    dropped: dict[str, int] = {}
    for name, rc in raw.items():
        key = id(rc.t)
        if key not in kept:
            prev_max = np.maximum.accumulate(np.concatenate(([-np.inf], rc.t[:-1])))
            keep = rc.t > prev_max
            kept[key] = (keep, rc.t[keep])
        keep, t = kept[key]
        n_bad = int(keep.size - np.count_nonzero(keep))
        if n_bad:
            dropped[name] = n_bad
            rc.t, rc.values = t, rc.values[keep]
    if dropped:
        worst = max(dropped.values())
        note = (
            f'{where}: [time] repair = "drop": {worst} sample(s) with a repeated or backward '
            f"time stamp dropped ({', '.join(sorted(dropped)[:5])}"
            f"{', ...' if len(dropped) > 5 else ''})"
        )
        warnings.warn(note, UserWarning, stacklevel=3)
        reader.warnings.append(note)
        reader.info["time_repaired"] = dropped
    return raw


def _join_segments(raw: dict[str, Any], where: str, reader: Reader) -> dict[str, Any]:
    """``[time] repair = "segments"``: every backward step starts a new segment (the clock
    restarted); each segment is shifted to follow the previous one at the median step, and
    repeated stamps are dropped. The segment starts are recorded and said in a warning."""
    done: dict[int, tuple[np.ndarray, np.ndarray, list[float]]] = {}
    for rc in raw.values():
        key = id(rc.t)
        if key not in done:
            t = rc.t
            dt = np.diff(t)
            step = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 0.0
            back = np.flatnonzero(dt < 0)
            shift = np.zeros_like(t)
            for i in back:  # after sample i the clock restarted: continue one step later
                shift[i + 1 :] += t[i] + step - t[i + 1]
            joined = t + shift
            keep = np.concatenate(([True], np.diff(joined) > 0))
            done[key] = (keep, joined[keep], [float(joined[i + 1]) for i in back])
        keep, t_new, starts = done[key]
        rc.t, rc.values = t_new, rc.values[keep]
    starts = sorted({s for _, _, st in done.values() for s in st})
    dropped = sum(int(k.size - np.count_nonzero(k)) for k, _, _ in done.values())
    if starts or dropped:
        note = (
            f'{where}: [time] repair = "segments": {len(starts)} backward step(s) taken as '
            f"clock restarts (segments joined at t = {', '.join(f'{x:.3f}' for x in starts[:5])}"
            f"{', ...' if len(starts) > 5 else ''} s in file time); {dropped} repeated stamp(s) "
            "dropped"
        )
        warnings.warn(note, UserWarning, stacklevel=3)
        reader.warnings.append(note)
        reader.info["time_segments"] = starts
    return raw


def _refuse_zero_quaternion(name: str, facts: dict[str, Any], where: str) -> None:
    """A quaternion of norm 0 carries no attitude at all (nothing to normalise): refuse it here,
    naming it, before its NaN angles reach the resampler."""
    lo = (facts.get("quaternion_norm_range") or [1.0])[0]
    if lo == 0.0:
        raise SessionError(
            f"{where}: {name}: the quaternion {facts.get('quaternion')} has norm 0 (norms from "
            f"{lo:g} to {facts['quaternion_norm_range'][1]:g}): the sensor sends no orientation "
            "(sensor_msgs/Imu says so with orientation_covariance[0] = -1), so roll, pitch and "
            "gravity cannot come from it. Map them from another source: an angle channel, "
            'derive = "integrate" from a rate, or constant = 0.0 with offset = -9.80665 on '
            "the vertical acceleration of a level sensor"
        )


def _constant(spec: M.ChannelSpec, where: str) -> tuple[float, dict[str, Any]]:
    """A stated constant in SI, and its channel metadata."""
    assert spec.constant is not None
    unit = M.CANONICAL_UNITS.get(spec.name, "1")
    value = float(spec.constant)
    return value, {"from": "constant", "constant": value, "unit": unit, "measured": False}


def _not_measured(m: M.Mapping, channel_info: dict[str, Any]) -> dict[str, str]:
    """Channels the mapping fills in without measuring them, each with a sentence saying so."""
    out = {}
    for name in m.channels:
        info = channel_info.get(name) or {}
        if info.get("from") != "constant" and info.get("derive") != "integrate":
            continue
        info["measured"] = False
        if info.get("from") == "constant":
            out[name] = (
                f"{name} is not measured: the mapping states a constant "
                f"{info['constant']:g} {M.CANONICAL_UNITS.get(name, '')}"
            )
        else:
            out[name] = (
                f"{name} is not measured: integrated from its rate {info['from']} "
                "(starts at the mapping's offset; gyro bias makes it drift)"
            )
    return out


def _file_time_unit(reader: Reader, column: str | None) -> str | None:
    """The unit the file stores for its time column, when it is a known time unit."""
    if not reader.tabular or column is None:
        return None
    unit = next((c.unit for c in reader.channels() if c.name == column), None)
    if not unit:
        return None
    try:
        return unit if U.dimension(unit) == "time" else None
    except SessionError:
        return None


# Simulator logs are sampled at tens of Hz at the very least; a clock this slow is a time
# column in the wrong unit (milliseconds read as seconds), not a log worth resampling.
MAX_TIME_STEP_S = 0.25


def _check_time_step(raw: dict[str, Any], where: str, column: str | None, unit: str) -> None:
    """Refuse a time axis whose median step is longer than :data:`MAX_TIME_STEP_S`.

    The fastest channel decides (an MCAP has one clock per topic); the first 100 000 steps
    are enough for the median and keep the check cheap on hour-long logs.
    """
    steps: dict[int, float] = {}
    for rc in raw.values():
        if id(rc.t) not in steps and rc.t.size > 1:
            steps[id(rc.t)] = float(np.median(np.diff(rc.t[:100_001])))
    if not steps:
        return
    step = min(steps.values())
    if step > MAX_TIME_STEP_S:
        raise SessionError(
            f"{where}: time column {column!r}: the samples are {step:g} s apart (median), "
            f"{1.0 / step:.3g} Hz with the time read in {unit!r}: too slow for a simulator log. "
            "If the time is in milliseconds, say so: a units row with [ms] under the CSV "
            'header, or unit = "ms" in the [time] table of a mapping (--mapping FILE.toml)'
        )


def _load(
    path: Path,
    reader: Reader,
    sha: _BackgroundHash,
    mapping: M.Mapping | str | Path | None,
    rate_hz: float,
    time_source: str,
    allow_gaps: bool,
    max_gap_s: float,
) -> Session:
    where = str(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res, _ = choose_mapping(reader, mapping)
        simulate = _check_complete(reader, res)
        m = res.mapping
        if reader.tabular and m.time_rate_hz:
            reader.fixed_rate_hz = m.time_rate_hz
        elif reader.tabular:
            reader.set_time(res.time_column, m.time_unit)
        needed = sorted({n for names in res.found.values() for n in names})
        raw = reader.read(needed)
        if reader.format == "mcap" and time_source == "log_time":
            raw, time_source = _unburst(path, raw, needed, reader)
    for w in caught:
        warnings.warn(str(w.message), w.category, stacklevel=2)
    for text in reader.warnings:
        warnings.warn(f"{path}: {text}", UserWarning, stacklevel=2)
    if m.time_repair == "drop":
        raw = _drop_bad_stamps(raw, where, reader)
    elif m.time_repair == "segments":
        raw = _join_segments(raw, where, reader)
    tunit = m.time_unit or reader.time_unit or "s"
    # the time column follows the channels' rule (mapping.apply): a time unit stored in the
    # file (a CSV units row) wins over a built-in preset's default and fills in for a mapping
    # that names none; a stored unit that is not a time unit is left out as before
    file_tunit = _file_time_unit(reader, res.time_column)
    if file_tunit and (m.path.startswith("preset:") or not m.time_unit):
        tunit = file_tunit
    tfac = U.factor(tunit, "time", where=f"{where}: time column: ")
    if tfac != 1.0:
        scaled: dict[int, np.ndarray] = {}
        for rc in raw.values():
            rc.t = scaled.setdefault(id(rc.t), rc.t * tfac)
    _check_time_step(raw, where, res.time_column if reader.tabular else time_source, tunit)
    tracks: list[Track] = []
    channel_info: dict[str, Any] = {}
    prefer_file = m.path.startswith("preset:")
    declared = reader.declared_rates()
    raw_facts: dict[str, Any] = {}
    constants: dict[str, float] = {}
    for name, spec in m.channels.items():
        if name not in res.found:
            continue
        if spec.constant is not None and not res.found[name]:
            constants[name], channel_info[name] = _constant(spec, where)
            continue
        names = res.found[name]
        t, values, info = M.apply(spec, raw, names, where, prefer_file_unit=prefer_file)
        facts = _raw_facts(raw[names[0]], declared.get(names[0]))
        for key in (
            "file_unit",
            "quaternion",
            "quaternion_norm_range",
            "quaternion_norm_deviation",
        ):
            if key in info:
                facts[key] = info.pop(key)
        _refuse_zero_quaternion(name, facts, where)
        raw_facts[name] = facts
        integer = name == "lap"
        tracks.append(
            Track(name=name, t=t, values=values, origin=str(info["from"]), integer=integer)
        )
        channel_info[name] = info
    del raw
    out = resample(tracks, rate_hz, max_gap_s=max_gap_s, allow_gaps=allow_gaps, where=where)
    del tracks
    cols = out.columns
    for name, value in constants.items():
        cols[name] = np.full(out.t.size, value)
    not_measured = _not_measured(m, channel_info)
    for text in not_measured.values():
        note = f"{path}: {text}"
        warnings.warn(note, UserWarning, stacklevel=2)
        reader.warnings.append(note)
    if simulate:
        # lazy: importing importers.synth loads the whole synthesizer (MCAP writer, numba
        # kernels); only a log without platform channels needs its washout
        from importers.synth.washout import simulate_platform

        note = (
            f"{path}: no platform (cueing_*) channels: the platform is simulated by the "
            "built-in washout motion cueing (metadata platform_simulated = true)"
        )
        warnings.warn(note, UserWarning, stacklevel=2)
        reader.warnings.append(note)

        platform = simulate_platform(
            out.t,
            cols["chassis_ax"],
            cols["chassis_ay"],
            cols["chassis_az"],
            cols["chassis_roll"],
            cols["chassis_pitch"],
        )
        for c in CUEING:
            cols[c] = np.asarray(platform[c], dtype=np.float64)
            channel_info[c] = {"from": "importers.synth.washout.simulate_platform"}
    ordered: dict[str, np.ndarray] = {"t": out.t}
    for c in (*REQUIRED, *OPTIONAL, *RECORDED_PC):
        if c in cols:
            ordered[c] = cols.pop(c)
    for c in sorted(cols):
        ordered[c] = cols.pop(c)
    if "lap" in ordered:
        ordered["lap"] = np.rint(ordered["lap"]).astype(np.int64)
    warn_texts = list(dict.fromkeys([*reader.warnings, *(str(w.message) for w in caught)]))
    meta: dict[str, Any] = {
        "source": str(path.resolve()),
        "source_name": path.name,
        "sha256": sha.result(),
        "size_bytes": _size(path),
        "format": reader.format,
        "mapping": m.to_dict(),
        "time_source": time_source,
        "time_unit": tunit,
        "channels": channel_info,
        # per channel, what the file holds (samples, rates, stored unit, quaternion norms)
        "raw": raw_facts,
        "units_found": {c: i.get("unit") for c, i in channel_info.items() if "unit" in i},
        "resampling": out.info,
        "gaps": out.gaps,
        "platform_simulated": simulate,
        "not_measured": sorted(not_measured),
        "reader": reader.info,
        "warnings": warn_texts,
    }
    if "recovered" in reader.info:
        meta["recovered"] = reader.info["recovered"]
    return _make(ordered, meta, where)


def _make(columns: dict[str, np.ndarray], meta: dict[str, Any], where: str) -> Session:
    try:
        return make_session(columns, meta)
    except SessionError as exc:
        raise type(exc)(f"{where}: {exc}") from exc


def write_session_parquet(session: Session, path: Path | str) -> Path:
    """Write ``session`` (table and metadata) as Parquet, atomically.

    Parameters
    ----------
    session : Session
        A canonical session.
    path : Path or str
        The Parquet file to write.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with atomic_file(path) as tmp:
        write_table(session.table, tmp)
    return path


@dataclass
class Inspection:
    """What :func:`inspect_session` found: channels, rates, duration, what maps where."""

    path: str
    format: str
    size_bytes: int
    channels: list[ChannelInfo]
    duration_s: float | None
    mapping: str | None
    found: dict[str, list[str]] = field(default_factory=dict)
    missing: dict[str, list[str]] = field(default_factory=dict)
    platform_simulated: bool = False
    notes: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    def render(self) -> str:
        lines = [
            f"{self.path}",
            f"  format: {self.format}, {self.size_bytes / 1e6:.1f} MB"
            + (f", duration {self.duration_s:.3f} s" if self.duration_s is not None else ""),
            f"  channels ({sum(c.numeric for c in self.channels)} numeric):",
        ]
        width = max([len(c.name) for c in self.channels] + [10])
        for c in self.channels:
            if not c.numeric:
                continue
            rate = f"{c.rate_hz:9.2f} Hz" if c.rate_hz else " " * 12
            count = f"{c.count:>10}" if c.count is not None else " " * 10
            lines.append(f"    {c.name:<{width}} {rate} {count}  {c.unit or ''}")
        if self.mapping is None:
            lines.append("  mapping: none of the built-in presets matches")
        else:
            lines.append(f"  mapping: {self.mapping}")
            for canon in (*REQUIRED, *OPTIONAL, *RECORDED_PC):
                if canon in self.found:
                    src = ", ".join(self.found[canon]) or "a stated constant (not measured)"
                    lines.append(f"    {canon:<18} <- {src}")
            for canon, extra in self.found.items():
                if canon.startswith("extra_"):
                    lines.append(f"    {canon:<18} <- {', '.join(extra)}")
            miss_req = [c for c in REQUIRED if c not in self.found]
            if miss_req:
                lines.append(f"  missing required: {', '.join(miss_req)}")
            miss_opt = [c for c in self.missing if c not in REQUIRED]
            if miss_opt:
                lines.append(f"  missing optional: {', '.join(miss_opt)}")
            if self.platform_simulated:
                lines.append("  no platform channels: the platform would be simulated (washout)")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _tabular_timing(reader: Reader, res: M.Resolved | None) -> tuple[float, float | None]:
    """Duration [s] and rate [Hz] of a tabular file's time column: the mapping's column and
    unit when it names them, else the detected column in the unit the file stores (else s).
    A backward step is reported (in :attr:`Reader.warnings`), not shown as a negative span."""
    if res is not None and res.mapping.time_rate_hz:  # no time vector: a fixed rate
        fixed = float(res.mapping.time_rate_hz)
        reader.fixed_rate_hz = fixed
        n = max((c.count or 0 for c in reader.channels()), default=0)
        return max(n - 1, 0) / fixed, fixed
    column = res.time_column if res is not None else None
    reader.set_time(column)
    assert reader.time_column is not None
    t = reader.read([reader.time_column])[reader.time_column].t
    # the import's rule: a unit stored in the file wins over a preset's default
    unit = res.mapping.time_unit if res is not None else None
    file_unit = _file_time_unit(reader, reader.time_column)
    if file_unit and (unit is None or res is None or res.mapping.path.startswith("preset:")):
        unit = file_unit
    t = t * U.factor(unit or "s", "time", where=f"{reader.path}: time column: ")
    if t.size < 2:
        return 0.0, None
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    dup = np.flatnonzero(dt == 0)
    if back.size:
        i = int(back[0]) + 1
        reader.warnings.append(
            f"time column {reader.time_column!r} steps backward {back.size} time(s), first at "
            f"row {i} ({t[i - 1]:.6f} -> {t[i]:.6f} s, {dt[i - 1]:.6f} s); the import refuses "
            "it unless the mapping's [time] table says how to resolve it"
        )
    if dup.size:
        reader.warnings.append(
            f"time column {reader.time_column!r} repeats a stamp {dup.size} time(s), first at "
            f"row {int(dup[0]) + 1}"
        )
    duration = float(np.max(t) - np.min(t))
    step = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 0.0
    return duration, (1.0 / step if step > 0 else None)


def inspect_session(
    path: Path | str,
    mapping: M.Mapping | str | Path | None = None,
    dbc: Path | str | None = None,
) -> Inspection:
    """List a log's channels and how a mapping (given or auto-detected) would use them;
    ``dbc`` decodes an MDF file's raw CAN frames first.

    Parameters
    ----------
    path : Path or str
        A session log in any format an importer reads.
    mapping : Mapping, str, Path or None
        A mapping, a preset name or a TOML file; None auto-detects a preset.
    dbc : Path or str, optional
        A CAN database (.dbc) decoding an MDF file's raw CAN frames first.

    Returns
    -------
    Inspection
        The channels, the mapping's matches and what is missing (``.render()`` prints it).
    """
    path = Path(path)
    probe = open_reader(path, recover=True)
    if probe.native_code and not _in_isolated_child():
        out = call_isolated(
            inspect_session,
            path,
            mapping,
            dbc,
            timeout_s=time_limit_s(path.stat().st_size, IMPORT_BASE_S, IMPORT_PER_MB_S),
        )
        if out.ok:
            return out.value
        if out.exception is not None:
            raise out.exception
        raise SessionError(
            f"{path}: the {probe.format} reader failed reading this file ({out.error}): it is "
            "most likely damaged"
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reader = open_reader(path, recover=True, dbc=dbc)
        listing = reader.channels()
        group_rates = getattr(reader, "group_rates", None)
        if group_rates is not None:  # MDF: each channel group's own clock
            rates = group_rates()
            listing = [ChannelInfo(**{**c.__dict__, "rate_hz": rates.get(c.name)}) for c in listing]
        duration: float | None = None
        try:
            res: M.Resolved | None
            res, _ = choose_mapping(reader, mapping)
        except MissingChannelError as exc:
            res = None
            reader.warnings.append(str(exc))
        if reader.tabular:
            try:
                duration, rate = _tabular_timing(reader, res)
                listing = [ChannelInfo(**{**c.__dict__, "rate_hz": rate}) for c in listing]
            except SessionError as exc:
                reader.warnings.append(str(exc))
        spans = getattr(reader, "_span", {})
        if spans:
            duration = (
                max(s[1] for s in spans.values()) - min(s[0] for s in spans.values())
            ) * 1e-9
    assert res is None or isinstance(res, M.Resolved)
    notes = list(dict.fromkeys([*reader.warnings, *(str(w.message) for w in caught)]))
    return Inspection(
        path=str(path),
        format=reader.format,
        size_bytes=_size(path),
        channels=listing,
        duration_s=duration,
        mapping=None if res is None else res.mapping.name,
        found={} if res is None else res.found,
        missing={} if res is None else res.missing,
        platform_simulated=res is not None and not any(c in res.found for c in CUEING),
        notes=notes,
        info=reader.info,
    )
