"""The canonical session: one Arrow table, SI units, ISO 8855 seat axes, one uniform clock.

Every importer produces a :class:`Session`; everything downstream reads only this. Columns:

``t``
    float64 seconds from session start, strictly increasing, uniform after import.
Required (float64, SI): ``chassis_ax, chassis_ay, chassis_az`` [m/s^2] (vehicle body
acceleration, gravity excluded), ``chassis_roll, chassis_pitch`` [rad], and the same five with
``cueing_`` for the motion platform. x forward, y left, z up; roll positive = left side up.
Optional: ``chassis_speed`` [m/s], ``chassis_yaw_rate`` [rad/s], ``chassis_x, chassis_y``
[m], ``chassis_distance`` [m] (lap distance), ``lap`` (int), ``recorded_pc_<n>`` [Pa] for
bladder ``n`` in 1..8, and ``extra_<name>`` for anything else a mapping names.

Session metadata (source file, its SHA-256, mapping, units found, resampling, gaps, whether the
platform was simulated) is a JSON object stored under the schema metadata key ``asreplay``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from replay.errors import MissingChannelError, SessionError

WORLDS = ("chassis", "cueing")
MOTION_CHANNELS = ("ax", "ay", "az", "roll", "pitch")
REQUIRED = tuple(f"{w}_{c}" for w in WORLDS for c in MOTION_CHANNELS)
OPTIONAL = (
    "chassis_speed",
    "chassis_yaw_rate",
    "chassis_x",
    "chassis_y",
    "chassis_distance",
    "lap",
)
BLADDERS = tuple(range(1, 9))
RECORDED_PC = tuple(f"recorded_pc_{n}" for n in BLADDERS)
UNITS: dict[str, str] = {
    "t": "s",
    **{f"{w}_{c}": "m/s^2" for w in WORLDS for c in ("ax", "ay", "az")},
    **{f"{w}_{c}": "rad" for w in WORLDS for c in ("roll", "pitch")},
    "chassis_speed": "m/s",
    "chassis_yaw_rate": "rad/s",
    "chassis_x": "m",
    "chassis_y": "m",
    "chassis_distance": "m",
    "lap": "1",
    **{c: "Pa" for c in RECORDED_PC},
}
METADATA_KEY = b"asreplay"
DEFAULT_RATE_HZ = 1000.0


@dataclass(frozen=True)
class Session:
    """A canonical session: the Arrow table and its decoded metadata.

    Build with :meth:`from_table` (which validates) or :func:`make_session`.
    """

    table: pa.Table
    metadata: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_table(cls, table: pa.Table, source: str = "<table>") -> Session:
        raw = (table.schema.metadata or {}).get(METADATA_KEY)
        try:
            meta = json.loads(raw) if raw else {}
        except ValueError as exc:
            raise SessionError(
                f"{source}: its {METADATA_KEY!r} metadata is not JSON ({exc})"
            ) from None
        session = cls(table=table, metadata=meta)
        validate(session, source)
        return session

    def column(self, name: str) -> np.ndarray:
        """A column as a float64 (or int for ``lap``) NumPy array."""
        if name not in self.table.column_names:
            raise MissingChannelError(
                f"channel {name!r} is not in the session; it has: {', '.join(self.table.column_names)}"
            )
        return self.table.column(name).to_numpy(zero_copy_only=False)

    def has(self, name: str) -> bool:
        return name in self.table.column_names

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    @property
    def rate_hz(self) -> float:
        t = self.t
        return float((len(t) - 1) / (t[-1] - t[0])) if len(t) > 1 else math.nan

    @property
    def duration_s(self) -> float:
        t = self.t
        return float(t[-1] - t[0]) if len(t) else 0.0

    def with_metadata(self, **updates: Any) -> Session:
        meta = {**self.metadata, **updates}
        return Session(table=attach_metadata(self.table, meta), metadata=meta)


def attach_metadata(table: pa.Table, meta: dict[str, Any]) -> pa.Table:
    """Return ``table`` with ``meta`` stored as JSON under the ``asreplay`` schema key.

    Parameters
    ----------
    table : pa.Table
        Any table.
    meta : dict
        JSON-serializable metadata (other values are stored as their ``str``).

    Returns
    -------
    pa.Table
        The same columns, the metadata under ``asreplay`` (other schema keys kept).
    """
    existing = dict(table.schema.metadata or {})
    existing[METADATA_KEY] = json.dumps(meta, sort_keys=True, default=str).encode()
    return table.replace_schema_metadata(existing)


def make_session(columns: dict[str, np.ndarray], metadata: dict[str, Any] | None = None) -> Session:
    """Build and validate a session from NumPy columns (``t`` first).

    Parameters
    ----------
    columns : dict
        Canonical name -> values: ``t`` [s] and the channels in the SI units of :data:`UNITS`
        (stored as float64; ``lap`` keeps its integer type).
    metadata : dict, optional
        Session metadata (source, sha256, warnings...).

    Returns
    -------
    Session
        Validated by :func:`validate`.
    """
    arrays = {}
    for name, values in columns.items():
        arr = np.asarray(values)
        arrays[name] = pa.array(arr if name == "lap" else arr.astype(np.float64, copy=False))
    table = attach_metadata(pa.table(arrays), metadata or {})
    return Session.from_table(table)


def validate(session: Session, source: str = "<session>") -> None:
    """Check the canonical contract; raise :class:`SessionError` naming the first problem.

    Parameters
    ----------
    session : Session
        The session to check.
    source : str
        The file it came from, for messages.

    Raises
    ------
    MissingChannelError
        No ``t`` or a required channel missing.
    SessionError
        Fewer than two samples, a time that is not strictly increasing, or a non-finite
        value (naming the channel and the first bad sample).
    """
    names = session.table.column_names
    if "t" not in names:
        raise MissingChannelError(f"{source}: no time column 't'; columns: {', '.join(names)}")
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise MissingChannelError(
            f"{source}: required channel(s) missing: {', '.join(missing)}; "
            f"the session has: {', '.join(names)}"
        )
    n = session.table.num_rows
    if n < 2:
        raise SessionError(f"{source}: the session has {n} sample(s); at least 2 are needed")
    t = session.column("t")
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0))
    if bad.size:
        i = int(bad[0]) + 1
        raise SessionError(
            f"{source}: time is not strictly increasing at sample {i} "
            f"(t[{i - 1}] = {t[i - 1]!r}, t[{i}] = {t[i]!r})"
        )
    for name in (*REQUIRED, "t"):
        col = session.column(name)
        nonfinite = np.flatnonzero(~np.isfinite(col))
        if nonfinite.size:
            i = int(nonfinite[0])
            raise SessionError(
                f"{source}: channel {name!r} has a non-finite value ({col[i]!r}) at sample {i} "
                f"(t = {t[i]:.6f} s); {nonfinite.size} such sample(s) in all"
            )
