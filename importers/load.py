"""Importing a session log into the canonical :class:`~importers.schema.Session`.

``load_session`` = open the format's reader, pick or read the mapping, read only the mapped raw
channels, convert units, derive angles, check the timing, resample onto one clock, simulate the
platform if the log has none, validate, attach the metadata.
"""

from __future__ import annotations

import hashlib
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from importers import mapping as M
from importers import units as U
from importers.base import ChannelInfo, Reader, open_reader
from importers.resample import Track, resample
from importers.schema import OPTIONAL, RECORDED_PC, REQUIRED, Session, make_session
from replay.errors import MissingChannelError, SessionError

CUEING = tuple(c for c in REQUIRED if c.startswith("cueing_"))
CHASSIS = tuple(c for c in REQUIRED if c.startswith("chassis_"))
_LIST_LIMIT = 80


def file_sha256(path: Path | str, block: int = 1 << 20, stop: threading.Event | None = None) -> str:
    """SHA-256 of a file, hex, read in 1 MiB blocks (bounded memory for any size).

    ``stop`` (set by another thread) abandons the work early; the result is then meaningless.
    """
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            while chunk := fh.read(block):
                h.update(chunk)
                if stop is not None and stop.is_set():
                    break
    except OSError as exc:
        raise SessionError(f"cannot read {path}: {exc.strerror or exc}") from None
    return h.hexdigest()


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

    Raises
    ------
    SessionError, MissingChannelError
        Naming the file, the channel and the first bad sample.
    """
    path = Path(path)
    reader = open_reader(path, time_source=time_source, recover=recover)
    if reader.native_code and not _in_isolated_child():
        return _load_isolated(
            path, mapping, rate_hz, time_source, recover, allow_gaps, max_gap_s, reader.format
        )
    sha = _BackgroundHash(path)
    try:
        return _load(path, reader, sha, mapping, rate_hz, time_source, allow_gaps, max_gap_s)
    finally:
        sha.cancel()  # a no-op once the hash is done; stops the thread on an error


def _in_isolated_child() -> bool:
    from replay.isolation import in_child

    return in_child()


def _load_capturing(*args: Any) -> tuple[Session, list[tuple[str, type[Warning]]]]:
    """:func:`load_session` in a child process; its warnings go back with the session."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        session = load_session(
            *args[:3], time_source=args[3], recover=args[4], allow_gaps=args[5], max_gap_s=args[6]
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
) -> Session:
    """Import in a child process: a reader whose native code crashes on a damaged file (a
    signal, not an exception) becomes a :class:`SessionError` naming the file."""
    from replay.isolation import call_isolated, time_limit_s

    out = call_isolated(
        _load_capturing,
        path,
        mapping,
        rate_hz,
        time_source,
        recover,
        allow_gaps,
        max_gap_s,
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
        if reader.tabular:
            reader.set_time(res.time_column, m.time_unit)
        needed = sorted({n for names in res.found.values() for n in names})
        raw = reader.read(needed)
    for w in caught:
        warnings.warn(str(w.message), w.category, stacklevel=2)
    for text in reader.warnings:
        warnings.warn(f"{path}: {text}", UserWarning, stacklevel=2)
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
    for name, spec in m.channels.items():
        if name not in res.found:
            continue
        names = res.found[name]
        t, values, info = M.apply(spec, raw, names, where, prefer_file_unit=prefer_file)
        integer = name == "lap"
        tracks.append(
            Track(name=name, t=t, values=values, origin=str(info["from"]), integer=integer)
        )
        channel_info[name] = info
    del raw
    out = resample(tracks, rate_hz, max_gap_s=max_gap_s, allow_gaps=allow_gaps, where=where)
    del tracks
    cols = out.columns
    if simulate:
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
        "size_bytes": path.stat().st_size,
        "format": reader.format,
        "mapping": m.to_dict(),
        "time_source": time_source,
        "time_unit": tunit,
        "channels": channel_info,
        "units_found": {c: i.get("unit") for c, i in channel_info.items() if "unit" in i},
        "resampling": out.info,
        "gaps": out.gaps,
        "platform_simulated": simulate,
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
    """Write ``session`` (table and metadata) as Parquet, atomically."""
    from replay.results import atomic_file, write_table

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
                    lines.append(f"    {canon:<18} <- {', '.join(self.found[canon])}")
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


def inspect_session(path: Path | str, mapping: M.Mapping | str | Path | None = None) -> Inspection:
    """List a log's channels and how a mapping (given or auto-detected) would use them."""
    path = Path(path)
    probe = open_reader(path, recover=True)
    if probe.native_code and not _in_isolated_child():
        from replay.isolation import call_isolated, time_limit_s

        out = call_isolated(
            inspect_session,
            path,
            mapping,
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
        reader = open_reader(path, recover=True)
        listing = reader.channels()
        duration: float | None = None
        if reader.tabular:
            try:
                reader.set_time(None)
                assert reader.time_column is not None
                t = reader.read([reader.time_column])[reader.time_column].t
                duration = float(t[-1] - t[0]) if t.size else 0.0
                rate = (t.size - 1) / duration if duration else None
                listing = [ChannelInfo(**{**c.__dict__, "rate_hz": rate}) for c in listing]
            except SessionError as exc:
                reader.warnings.append(str(exc))
        spans = getattr(reader, "_span", {})
        if spans:
            duration = (
                max(s[1] for s in spans.values()) - min(s[0] for s in spans.values())
            ) * 1e-9
        try:
            res: M.Resolved | None
            res, _ = choose_mapping(reader, mapping)
        except MissingChannelError as exc:
            res = None
            reader.warnings.append(str(exc))
    assert res is None or isinstance(res, M.Resolved)
    notes = list(dict.fromkeys([*reader.warnings, *(str(w.message) for w in caught)]))
    return Inspection(
        path=str(path),
        format=reader.format,
        size_bytes=path.stat().st_size,
        channels=listing,
        duration_s=duration,
        mapping=None if res is None else res.mapping.name,
        found={} if res is None else res.found,
        missing={} if res is None else res.missing,
        platform_simulated=res is not None and not any(c in res.found for c in CUEING),
        notes=notes,
        info=reader.info,
    )
