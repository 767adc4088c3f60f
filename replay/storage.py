"""How a run folder stores its tables: the on-disk layout, lossless and without repetition.

Layout 2 (this version) stores every value of layout 1 bit for bit, but not twice:

- **one time base**: ``t`` is stored in ``session.parquet`` only; ``models.parquet`` and every
  ``schemes/<id>.parquet`` get it back from there;
- **no column that is an exact function of others already stored** (:data:`RECIPES`):

  ============================  ==========================================================
  column                        rebuilt as
  ============================  ==========================================================
  models ``t``, schemes ``t``   session ``t`` (``time_base``)
  ``w_p_star``                  ``haptic_pressure(session w_ay, w_roll, [trunk])`` (4.4)
  ``w_p_star_filtered``         ``haptic_pressure_filtered(t, w_ay, w_roll, [trunk],
                                [haptic])`` (4.5)
  ``w_f_vest``                  ``vestibular_filter(t, specific_force_y(w_ay, w_roll, g))``
                                (3.13)
  ``w_p_lat_perceived``         ``tactile_highpass(t, models w_p_lat, tau_hp)`` (3.17)
  ``w_p_lat_original``          ``simulate_trunk(t, w_ay, w_ax, w_roll, [trunk],
                                "original").p_lat`` (2.16, 2.17; ``trunk_simulation``: no
                                report reads it, so no reader pays the simulation)
  schemes ``y_total``           ``models cueing_p_lat + p0_delivered`` (common ground, 4)
  schemes ``y_perceived``       ``tactile_highpass(t, y_total, tau_hp)`` (3.17)
  schemes ``p0_delivered``      ``delivered_pressure(t, pc_trunk_left, pc_trunk_right,
                                models cueing_d, [bladder], [filters])`` (``delivered``:
                                the evaluation's own valve lag + bladder forward model)
  a feedforward ``p0``          ``POLICIES[policy](models chassis_X, cueing_X,
                                chassis_f_vest)`` (``policy``; X one of the models'
                                pressures; checked on 4096 samples before in full)
  a scheme's column equal to    a reference to that column (``copy``: ``actual_enhanced``
  an earlier scheme's           shares the VI legs, back and seat pan with ``actual``)
  a smooth float column         ``undelta`` of the stored column ``~name``: its first or
                                second differences of the float64 bit patterns as int64
                                (wrapping), summed back by ``cumsum``; used where a slice
                                of 65536 samples stores at least 3 % smaller that way
  ============================  ==========================================================

  The writer computes each recipe from the values it is about to store and drops the column
  only when the result is **bit-identical** to the column (else the column is stored as in
  layout 1); the parameters a recipe needs travel with it, and a CRC-32 of the dropped values
  is kept so that a reader whose code rebuilds anything else refuses the folder (naming the
  column and the asreplay version that wrote it) instead of showing other numbers;
- **Parquet settings for float64 signals** (:func:`replay.atomic.write_table`, which every
  Parquet writer uses): ``BYTE_STREAM_SPLIT`` encoding with zstd (level 1) for
  floating-point columns (the exponent and high mantissa bytes compress, the noisy low ones do
  not drag them down), dictionary encoding only for text columns (numbers rarely repeat),
  row groups of 2^20 rows (one page index per ~17 min at 1 kHz; readers read whole columns).

What was dropped is recorded in each file's schema metadata under ``asreplay.derived`` (JSON,
one entry per column: name, position, recipe, inputs, parameters, CRC-32), and ``run.json``
says ``"layout": 2``. Layout 1 folders (no ``layout`` key) are read as they are; a folder of a
later layout is refused with the version that wrote it.
"""

from __future__ import annotations

import json
import os
import re
import threading
import zlib
from collections.abc import Callable, Collection, Mapping
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from replay.atomic import ROW_GROUP_ROWS, write_table
from replay.errors import InputError
from replay.params import from_mapping
from schemes.models._validate import check_time, uniform_step
from schemes.models.adapters import HapticModel, PolicyModel, TrunkModel
from schemes.models.delivery import delivered_pressure
from schemes.models.filters import specific_force_y, tactile_highpass, vestibular_filter
from schemes.models.parameters import (
    BladderParameters,
    FilterParameters,
    HapticParameters,
    TrunkParameters,
)
from schemes.models.policies import POLICIES

__all__ = [
    "DERIVED_KEY",
    "LAYOUT_VERSION",
    "RECIPES",
    "ROW_GROUP_ROWS",
    "StoredRun",
    "encode_run",
    "read_stored_run",
    "write_table",
]

LAYOUT_VERSION = 2
"""Run-folder layout this version writes (``run.json["layout"]``; absent means 1)."""

DERIVED_KEY = b"asreplay.derived"
"""Schema-metadata key of a Parquet file listing the columns rebuilt on reading."""

WORLDS = ("chassis", "cueing")

_TABLE_KEY = re.compile(r"session|models|schemes/[A-Za-z0-9_]+")
"""The tables a recipe may read: the run folder's own files, nothing outside it."""


# --- recipes -------------------------------------------------------------------------------

Resolve = Callable[[str], np.ndarray]
"""Gives a column by reference: ``"session:chassis_ay"``, ``"models:cueing_p_lat"``,
``"schemes/actual:pc_leg_left"``, or ``"self:y_total"`` (the table being rebuilt)."""


def _trunk(params: Mapping[str, Any]) -> Any:
    return from_mapping(TrunkParameters, params, "trunk")


def _haptic(params: Mapping[str, Any]) -> Any:
    return from_mapping(HapticParameters, params, "haptic")


def _time_base(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    return resolve(inputs[0])


def _copy(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    return resolve(inputs[0])


def _sum(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    a, b = (resolve(ref) for ref in inputs)
    return np.asarray(a + b, dtype=np.float64)


def _tactile(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    t, p = (resolve(ref) for ref in inputs)
    step = getattr(resolve, "step", None)
    return np.asarray(
        tactile_highpass(
            t,
            p,
            float(params["tau_hp"]),
            method=str(params["method"]),
            step=step(inputs[0]) if step is not None else None,
        ),
        dtype=np.float64,
    )


class _Steps:
    """Sample times of the time bases one encode or read uses, each checked once.

    Keyed by reference (``session:t``); the arrays stay referenced by the caller's cache for
    the whole call, so a reference always names the same array.
    """

    def __init__(
        self, resolve: Callable[[str], np.ndarray], shared: dict[str, float], lock: threading.Lock
    ) -> None:
        self._resolve = resolve
        self._steps = shared  # one per encode or read, shared by its tables
        self._lock = lock

    def __call__(self, ref: str) -> np.ndarray:
        return self._resolve(ref)

    def step(self, ref: str) -> float:
        if ref.startswith("self:"):  # another table's "self" is another array: not cached
            return uniform_step(check_time(self._resolve(ref), ref), ref)
        with self._lock:
            if ref not in self._steps:
                self._steps[ref] = uniform_step(check_time(self._resolve(ref), ref), ref)
            return self._steps[ref]


def _haptic_pressure(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    ay, roll = (resolve(ref) for ref in inputs)
    return np.asarray(HapticModel(_trunk(params["trunk"])).pressure(ay, roll), dtype=np.float64)


def _haptic_filtered(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    t, ay, roll = (resolve(ref) for ref in inputs)
    return np.asarray(
        HapticModel(_trunk(params["trunk"]), _haptic(params["haptic"])).pressure_filtered(
            t, ay, roll
        ),
        dtype=np.float64,
    )


def _trunk_pressure(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    d, v = (resolve(ref) for ref in inputs)
    return np.asarray(
        TrunkModel(_trunk(params["trunk"])).contact_pressure(d, v, str(params["variant"])),
        dtype=np.float64,
    )


def _trunk_simulation(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    t, ay, ax, roll = (resolve(ref) for ref in inputs)
    result = TrunkModel(_trunk(params["trunk"])).simulate(
        t, ay, ax, roll, variant=str(params["variant"])
    )
    return np.asarray(getattr(result, str(params["output"])), dtype=np.float64)


def _delivered(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    t, pc_left, pc_right, cueing_d = (resolve(ref) for ref in inputs)
    step = getattr(resolve, "step", None)
    return delivered_pressure(
        t,
        pc_left,
        pc_right,
        cueing_d,
        from_mapping(BladderParameters, params["bladder"], "bladder"),
        from_mapping(FilterParameters, params["filters"], "filters"),
        step=step(inputs[0]) if step is not None else None,
    )


def _undelta(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    order = int(params["order"])
    if order not in (1, 2):
        raise ValueError(f"difference order {order} (1 or 2)")
    bits = np.ascontiguousarray(resolve(inputs[0])).view(np.int64)
    for _ in range(order):
        bits = np.cumsum(bits)  # int64 wraps around as the differences did: exact
    return bits.view(np.float64)


def _policy(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    p_ch, p_cu, f_vest = (resolve(ref) for ref in inputs)
    return np.asarray(PolicyModel(str(params["policy"])).apply(p_ch, p_cu, f_vest), np.float64)


def _vestibular(resolve: Resolve, inputs: list[str], params: Mapping[str, Any]) -> np.ndarray:
    t, ay, roll = (resolve(ref) for ref in inputs)
    f_y = specific_force_y(ay, roll, float(params["g"]))
    return np.asarray(vestibular_filter(t, f_y, method=str(params["method"])), dtype=np.float64)


RECIPES: dict[str, Callable[[Resolve, list[str], Mapping[str, Any]], np.ndarray]] = {
    "time_base": _time_base,
    "copy": _copy,
    "sum": _sum,
    "tactile_highpass": _tactile,
    "haptic_pressure": _haptic_pressure,
    "haptic_pressure_filtered": _haptic_filtered,
    "vestibular_filter": _vestibular,
    "trunk_pressure": _trunk_pressure,
    "delivered": _delivered,
    "trunk_simulation": _trunk_simulation,
    "policy": _policy,
    "undelta": _undelta,
}
"""Recipe name -> ``f(resolve, inputs, params)`` giving the column's float64 values."""


@dataclass(frozen=True)
class _Candidate:
    column: str
    recipe: str
    inputs: list[str]
    params: dict[str, Any]
    elementwise: bool = False  # sample i depends on the inputs' sample i only


_POLICY_PRESSURES = ("p_lat", "p_lat_original", "p_star", "p_star_filtered")
"""The models' pressures a feedforward scheme's ``p0`` may be a policy of (both worlds)."""


def _model_candidates(config: Mapping[str, Any] | None) -> list[_Candidate]:
    out = [_Candidate("t", "time_base", ["session:t"], {})]
    if not config:
        return out
    filters = config.get("filters") or {}
    trunk = config.get("trunk") or {}
    haptic = config.get("haptic") or {}
    hp = {"tau_hp": filters.get("tau_hp"), "method": filters.get("discretization")}
    for w in WORLDS:
        ay, roll = f"session:{w}_ay", f"session:{w}_roll"
        if trunk:
            out.append(
                _Candidate(
                    f"{w}_p_lat",
                    "trunk_pressure",
                    [f"self:{w}_d", f"self:{w}_v"],
                    {"trunk": trunk, "variant": "extended"},
                )
            )
            out.append(_Candidate(f"{w}_p_star", "haptic_pressure", [ay, roll], {"trunk": trunk}))
            # the original model is read by no report: simulated again only when asked for
            out.append(
                _Candidate(
                    f"{w}_p_lat_original",
                    "trunk_simulation",
                    ["session:t", ay, f"session:{w}_ax", roll],
                    {"trunk": trunk, "variant": "original", "output": "p_lat"},
                )
            )
            if haptic:
                out.append(
                    _Candidate(
                        f"{w}_p_star_filtered",
                        "haptic_pressure_filtered",
                        ["session:t", ay, roll],
                        {"trunk": trunk, "haptic": haptic},
                    )
                )
            if "g" in trunk and hp["method"]:
                out.append(
                    _Candidate(
                        f"{w}_f_vest",
                        "vestibular_filter",
                        ["session:t", ay, roll],
                        {"g": trunk["g"], "method": hp["method"]},
                    )
                )
        if hp["tau_hp"] is not None and hp["method"]:
            out.append(
                _Candidate(
                    f"{w}_p_lat_perceived",
                    "tactile_highpass",
                    ["session:t", f"self:{w}_p_lat"],
                    hp,
                )
            )
    return out


def _scheme_candidates(config: Mapping[str, Any] | None) -> list[_Candidate]:
    out = [
        _Candidate("t", "time_base", ["session:t"], {}),
        _Candidate("y_total", "sum", ["models:cueing_p_lat", "self:p0_delivered"], {}),
    ]
    filters = (config or {}).get("filters") or {}
    bladder = (config or {}).get("bladder") or {}
    if filters.get("tau_hp") is not None and filters.get("discretization"):
        hp = {"tau_hp": filters["tau_hp"], "method": filters["discretization"]}
        out.append(_Candidate("y_perceived", "tactile_highpass", ["session:t", "self:y_total"], hp))
    if bladder and filters.get("tau_lp") is not None and filters.get("discretization"):
        out.append(
            _Candidate(
                "p0_delivered",
                "delivered",
                ["session:t", "self:pc_trunk_left", "self:pc_trunk_right", "models:cueing_d"],
                {"bladder": dict(bladder), "filters": dict(filters)},
            )
        )
    for pressure in _POLICY_PRESSURES:
        for policy in POLICIES:
            out.append(
                _Candidate(
                    "p0",
                    "policy",
                    [
                        f"models:chassis_{pressure}",
                        f"models:cueing_{pressure}",
                        "models:chassis_f_vest",
                    ],
                    {"policy": policy},
                    elementwise=True,
                )
            )
    return out


HIDDEN = "~"
"""Prefix of a stored column that is not a column of the table (an ``undelta`` input)."""

_DELTA_GAIN = 0.97
"""A column is stored as differences when that is at least 3 % smaller."""


def _differences(values: np.ndarray, order: int) -> np.ndarray:
    """``order``-th differences of the float64 bit patterns as int64 (wrapping), as float64."""
    bits = np.ascontiguousarray(values).view(np.int64)
    for _ in range(order):
        bits = np.diff(bits, prepend=np.int64(0))
    return bits.view(np.float64)


def _stored_bytes(values: np.ndarray) -> int:
    sink = pa.BufferOutputStream()
    write_table(pa.table({"x": values}), sink)
    return int(sink.tell())


class _Fixed:
    """A resolver giving one array whatever the reference (a recipe checked on its input)."""

    def __init__(self, values: np.ndarray) -> None:
        self._values = values

    def __call__(self, ref: str) -> np.ndarray:
        return self._values


def _delta_order(values: np.ndarray) -> int:
    """The difference order (0, 1, 2) that stores ``values`` smallest, judged on a slice.

    Smooth signals (a trunk displacement, a speed, a filtered command) change little from one
    sample to the next: the differences of their bit patterns have more zero high bytes.
    """
    n = values.size
    if n < 4 * _DELTA_SLICE:
        return 0
    mid = n // 2
    part = np.ascontiguousarray(values[mid - _DELTA_SLICE // 2 : mid + _DELTA_SLICE // 2])
    sizes = [_stored_bytes(_differences(part, k)) for k in (0, 1, 2)]
    best = int(np.argmin(sizes))
    return best if sizes[best] < _DELTA_GAIN * sizes[0] else 0


_DELTA_SLICE = 1 << 16
"""Samples the difference order is chosen on."""

_SAMPLE = 4096
"""Samples an elementwise recipe is checked on before it is computed in full."""


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-for-bit equality of two float64 arrays (NaN payloads and signed zeros included)."""
    if a.shape != b.shape:
        return False
    ua, ub = a.view(np.uint64), np.ascontiguousarray(b).view(np.uint64)
    # a sparse look first: most candidate pairs differ almost everywhere
    step = max(1, ua.size // 256)
    return bool(np.array_equal(ua[::step], ub[::step]) and np.array_equal(ua, ub))


def _float64(table: pa.Table, name: str) -> np.ndarray | None:
    if name not in table.column_names:
        return None
    col = table.column(name)
    if col.type != pa.float64() or col.null_count:
        return None
    return np.ascontiguousarray(col.to_numpy())


def _crc(values: np.ndarray) -> int:
    return zlib.crc32(np.ascontiguousarray(values).view(np.uint8).data)


@dataclass
class StoredRun:
    """The tables of a run as stored: every key is a file stem (``models``, ``schemes/<id>``)."""

    tables: dict[str, pa.Table]


def encode_run(
    session: pa.Table,
    models: pa.Table,
    schemes: Mapping[str, pa.Table],
    config: Mapping[str, Any] | None,
    sink: Callable[[str, pa.Table], None] | None = None,
) -> StoredRun:
    """The tables to store: derivable columns dropped after a bit-exact check (module doc).

    Parameters
    ----------
    session, models : pa.Table
        The session (stored whole: it holds the time base) and the models table.
    schemes : mapping
        Scheme id -> scheme table, in run order (a later scheme may refer to an earlier one).
    config : mapping, optional
        ``run.json["config"]``: the parameters the recipes need; without it only the time base,
        sums and copies are dropped.
    sink : callable, optional
        ``sink(key, table)`` is called with each table as soon as it is encoded (on one of two
        threads), e.g. to write it, and the table is not kept: an hour-long run then never
        holds every encoded table at once.

    Returns
    -------
    StoredRun
        ``session``, ``models`` and ``schemes/<id>`` tables, each with ``asreplay.derived``
        (none when ``sink`` took them).
    """
    full: dict[str, pa.Table] = {"session": session, "models": models}
    full.update({f"schemes/{sid}": tab for sid, tab in schemes.items()})

    steps: dict[str, float] = {}
    steps_lock = threading.Lock()

    def resolver(own: str) -> Resolve:
        def resolve(ref: str) -> np.ndarray:
            where, _, name = ref.partition(":")
            table = full[own if where == "self" else where]
            values = _float64(table, name)
            if values is None:
                raise KeyError(ref)
            return values

        return _Steps(resolve, steps, steps_lock)

    order = [key for key in full if key != "session"]

    def encode_one(position: int) -> pa.Table:
        key = order[position]
        table = full[key]
        candidates = _model_candidates(config) if key == "models" else _scheme_candidates(config)
        derived: list[dict[str, Any]] = []
        names = table.column_names
        for cand in candidates:
            actual = _float64(table, cand.column)
            if actual is None or any(d["column"] == cand.column for d in derived):
                continue
            resolve = resolver(key)
            try:
                if cand.elementwise and actual.size > _SAMPLE:
                    # a few thousand samples first: most of the candidates differ there
                    picks = np.linspace(0, actual.size - 1, _SAMPLE).astype(np.intp)
                    sample = RECIPES[cand.recipe](
                        lambda ref, base=resolve, at=picks: base(ref)[at],  # type: ignore[misc]
                        cand.inputs,
                        cand.params,
                    )
                    if not _same_bits(actual[picks], np.asarray(sample, dtype=np.float64)):
                        continue
                rebuilt = RECIPES[cand.recipe](resolve, cand.inputs, cand.params)
            except (KeyError, ValueError, TypeError, InputError):
                continue  # an input is missing or unusable: the column stays stored
            if _same_bits(actual, np.asarray(rebuilt, dtype=np.float64)):
                derived.append(
                    {
                        "column": cand.column,
                        "recipe": cand.recipe,
                        "inputs": cand.inputs,
                        "params": cand.params,
                        "crc32": _crc(actual),
                    }
                )
        if key.startswith("schemes/"):
            # a column equal to an earlier scheme's (never a later one's: no loops)
            earlier = [k for k in order[:position] if k.startswith("schemes/")]
            taken = {d["column"] for d in derived}
            for name in names:
                actual = _float64(table, name)
                if name in taken or actual is None:
                    continue
                for other in earlier:
                    theirs = _float64(full[other], name)
                    if theirs is not None and _same_bits(actual, theirs):
                        derived.append(
                            {
                                "column": name,
                                "recipe": "copy",
                                "inputs": [f"{other}:{name}"],
                                "params": {},
                                "crc32": _crc(actual),
                            }
                        )
                        break
        # the remaining float columns: stored as differences where those are smaller
        hidden: dict[str, np.ndarray] = {}
        taken = {d["column"] for d in derived}
        for name in names:
            actual = _float64(table, name)
            if name in taken or actual is None:
                continue
            order_k = _delta_order(actual)
            if not order_k:
                continue
            stored = _differences(actual, order_k)
            ref = f"self:{HIDDEN}{name}"
            params = {"order": order_k}
            if not _same_bits(actual, _undelta(_Fixed(stored), [ref], params)):
                continue  # cannot happen (wrapping arithmetic is exact); stored as it is then
            hidden[f"{HIDDEN}{name}"] = stored
            derived.append(
                {
                    "column": name,
                    "recipe": "undelta",
                    "inputs": [ref],
                    "params": params,
                    "crc32": _crc(actual),
                }
            )
        for d in derived:
            d["index"] = names.index(d["column"])
        derived.sort(key=lambda d: d["index"])
        return _with_derived(table, derived, hidden)

    if sink is None:
        # the recipes are NumPy and numba (nogil) work on separate tables: both cores
        with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
            encoded = list(pool.map(encode_one, range(len(order))))
        out: dict[str, pa.Table] = {"session": session, **dict(zip(order, encoded, strict=True))}
        return StoredRun(tables=out)

    def encode_and_sink(position: int) -> None:
        if position < 0:
            sink("session", session)
        else:
            sink(order[position], encode_one(position))

    pool = ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1))
    try:
        futures = [pool.submit(encode_and_sink, p) for p in range(-1, len(order))]
        wait(futures, return_when=FIRST_EXCEPTION)
        for fut in futures:
            if fut.done():
                fut.result()  # the first error (or Ctrl-C in a worker) surfaces here
        for fut in futures:
            fut.result()
    finally:  # on Ctrl-C or an error, tables not yet started are not encoded at all
        pool.shutdown(wait=True, cancel_futures=True)
    return StoredRun(tables={})


def _with_derived(
    table: pa.Table, derived: list[dict[str, Any]], hidden: Mapping[str, np.ndarray] | None = None
) -> pa.Table:
    dropped = table.drop_columns([d["column"] for d in derived]) if derived else table
    for name, values in (hidden or {}).items():  # after the table's own columns
        dropped = dropped.append_column(name, pa.array(values))
    meta = dict(table.schema.metadata or {})
    meta[DERIVED_KEY] = json.dumps(derived, sort_keys=True, separators=(",", ":")).encode()
    return dropped.replace_schema_metadata(meta)


def derived_entries(table: pa.Table) -> list[dict[str, Any]]:
    """The ``asreplay.derived`` entries of a stored table (empty for layout 1)."""
    return derived_entries_of(table.schema)


def derived_entries_of(schema: pa.Schema) -> list[dict[str, Any]]:
    """The ``asreplay.derived`` entries of a stored file's schema (empty for layout 1)."""
    raw = (schema.metadata or {}).get(DERIVED_KEY)
    try:
        entries = json.loads(raw) if raw else []
    except ValueError as exc:
        raise InputError(f"the {DERIVED_KEY.decode()} metadata is not JSON: {exc}") from exc
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise InputError(f"the {DERIVED_KEY.decode()} metadata is not a list of objects")
    return entries


def read_stored_run(
    run_dir: Path,
    keys: list[str],
    writer: str = "an unknown version",
    columns: Mapping[str, Collection[str] | None] | None = None,
) -> dict[str, pa.Table]:
    """Read ``keys`` (file stems) of a run folder and rebuild their derived columns.

    Parameters
    ----------
    run_dir : Path
        The run folder.
    keys : list of str
        ``session``, ``models``, ``schemes/<id>``: the tables wanted (others are read only as
        far as a recipe needs them).
    writer : str
        The asreplay version that wrote the folder (for error messages).
    columns : mapping, optional
        Key -> the columns a reader uses (None or absent: all). Only those, and what their
        recipes need, are read from disk and rebuilt.

    Returns
    -------
    dict
        Key -> the table as :func:`encode_run` received it (columns in their order, the
        file's own schema metadata without ``asreplay.derived``), restricted to ``columns``.

    Raises
    ------
    InputError
        A file is missing or unreadable, a recipe is unknown, or a rebuilt column's CRC-32
        differs from the one written (the message names the file, column and writer).
    """
    stored: dict[str, pa.Table] = {}
    rebuilt: dict[str, pa.Table] = {}
    arrays: dict[tuple[str, str], np.ndarray] = {}
    # tables are rebuilt on two threads; a table's lock is held while it is built, and a
    # table only waits for the tables its recipes read (session <- models <- earlier schemes)
    guard = threading.Lock()
    locks: dict[str, threading.Lock] = {}
    chain = threading.local()  # the tables this thread is building: a loop is an error
    steps: dict[str, float] = {}
    steps_lock = threading.Lock()

    def path_of(key: str) -> Path:
        return run_dir / f"{key}.parquet"

    def schema_of(key: str) -> pa.Schema:
        path = path_of(key)
        try:
            return pq.read_schema(path)
        except (OSError, pa.ArrowException, ValueError) as exc:
            raise InputError(
                f"{path}: damaged run folder file ({exc}); run the session again into a new folder"
            ) from None

    # which columns of which table are needed: the wanted ones and, transitively, the inputs
    # of the recipes that rebuild them (in their own or another table)
    schemas: dict[str, pa.Schema] = {}
    need: dict[str, set[str]] = {}
    todo: list[tuple[str, set[str] | None]] = [
        (key, None if columns is None or columns.get(key) is None else set(columns[key] or ()))
        for key in keys
    ]
    while todo:
        key, names = todo.pop()
        if key not in schemas:
            schemas[key] = schema_of(key)
        schema = schemas[key]
        try:
            entries = {str(e.get("column")): e for e in derived_entries_of(schema)}
        except InputError as exc:
            raise InputError(f"{path_of(key)}: {exc}; the run folder is damaged") from None
        every = set(schema.names) | set(entries)
        wanted = every if names is None else names & every
        new_names = wanted - need.setdefault(key, set())
        need[key] |= new_names
        for name in new_names:
            inputs = entries.get(name, {}).get("inputs", [])
            if not isinstance(inputs, list):
                raise InputError(f"{path_of(key)}: derived column {name!r}: inputs not a list")
            for ref in inputs:
                where, _, other = str(ref).partition(":")
                if where != "self" and not _TABLE_KEY.fullmatch(where):
                    # a reference outside the run folder's own tables: a damaged or forged file
                    raise InputError(
                        f"{path_of(key)}: derived column {name!r} refers to {ref!r}, not a "
                        "table of this run folder"
                    )
                todo.append((key if where == "self" else where, {other}))

    def raw(key: str) -> pa.Table:
        if key not in stored:
            path = path_of(key)
            wanted = [n for n in schemas[key].names if n in need[key]]
            try:
                stored[key] = pq.read_table(path, columns=wanted)
            except (OSError, pa.ArrowException, ValueError) as exc:
                raise InputError(
                    f"{path}: damaged run folder file ({exc}); run the session again into a "
                    "new folder"
                ) from None
        return stored[key]

    def table(key: str) -> pa.Table:
        if key in rebuilt:
            return rebuilt[key]
        building: list[str] = chain.__dict__.setdefault("keys", [])
        if key in building:
            raise InputError(f"{path_of(key)}: its derived columns refer to each other in a loop")
        with guard:
            lock = locks.setdefault(key, threading.Lock())
        building.append(key)
        try:
            with lock:
                if key not in rebuilt:
                    rebuilt[key] = build_table(key)
        finally:
            building.remove(key)
        return rebuilt[key]

    def build_table(key: str) -> pa.Table:
        tab = raw(key)
        entries = [e for e in derived_entries_of(schemas[key]) if e.get("column") in need[key]]
        by_name = {str(e.get("column")): e for e in entries}
        have: dict[str, np.ndarray] = {}

        def resolve(ref: str) -> np.ndarray:
            where, _, name = ref.partition(":")
            source = key if where == "self" else where
            if where == "self" and name in by_name:
                return have[name] if name in have else build(by_name[name])
            if (source, name) in arrays:  # e.g. session t: one concatenation for all tables
                return arrays[(source, name)]
            values = _float64(tab if where == "self" else table(where), name)
            if values is not None:
                arrays[(source, name)] = values
            if values is None:
                raise InputError(
                    f"{path_of(key)}: a derived column needs {ref}, which the run folder lacks"
                )
            return values

        def build(entry: dict[str, Any]) -> np.ndarray:
            recipe = RECIPES.get(entry.get("recipe", ""))
            name = str(entry.get("column", "?"))
            if recipe is None:
                raise InputError(
                    f"{path_of(key)}: column {name!r} is stored as recipe "
                    f"{entry.get('recipe')!r}, unknown to this asreplay (written by {writer}); "
                    "read it with that version or re-run the session"
                )
            if name in pending:
                raise InputError(f"{path_of(key)}: derived column {name!r} refers to itself")
            pending.add(name)
            try:
                context = _Steps(resolve, steps, steps_lock)
                values = np.asarray(recipe(context, entry["inputs"], entry["params"]), np.float64)
            except InputError:
                raise
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(
                    f"{path_of(key)}: cannot rebuild column {name!r} ({entry.get('recipe')}, "
                    f"written by {writer}): {exc}"
                ) from exc
            if _crc(values) != int(entry["crc32"]):
                raise InputError(
                    f"{path_of(key)}: column {name!r} ({entry['recipe']} of "
                    f"{', '.join(entry['inputs'])}) rebuilt by this asreplay differs from the "
                    f"values {writer} wrote (CRC-32 mismatch); read the folder with that "
                    "version or re-run the session"
                )
            have[name] = values
            return values

        pending: set[str] = set()
        for entry in entries:
            if str(entry.get("column")) not in have:
                build(entry)
        # every column back at its place (a table may have had nothing but derived columns);
        # the stored ones keep their order around the derived ones' recorded positions
        everything = derived_entries_of(schemas[key])
        derived_at = {int(e["index"]): str(e["column"]) for e in everything}
        stored_names = iter(schemas[key].names)
        order = [
            derived_at[i] if i in derived_at else next(stored_names)
            for i in range(len(schemas[key].names) + len(everything))
        ]
        fields, arrays_out = [], []
        for name in order:
            if name not in need[key] or name.startswith(HIDDEN):
                continue
            if name in have:
                fields.append(pa.field(name, pa.float64()))
                arrays_out.append(pa.chunked_array([have[name]]))
            else:
                fields.append(tab.schema.field(name))
                arrays_out.append(tab.column(name))
        meta = {k: v for k, v in (tab.schema.metadata or {}).items() if k != DERIVED_KEY}
        return pa.Table.from_arrays(arrays_out, schema=pa.schema(fields, metadata=meta or None))

    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        done = list(pool.map(table, keys))
    out = {}
    for key, tab in zip(keys, done, strict=True):
        keep = None if columns is None else columns.get(key)
        if keep is not None:  # recipe inputs the reader did not ask for are left out
            tab = tab.select([n for n in tab.column_names if n in set(keep)])
        out[key] = tab
    return out
