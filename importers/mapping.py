"""Mapping files: where each canonical channel comes from, in which unit.

A mapping is a TOML file (the built-in presets are in ``importers/presets/``)::

    name = "my-sim"
    description = "what writes these files"
    formats = ["csv", "parquet"]          # formats the preset is tried on when auto-detecting

    [time]                                # tabular formats: the time column and its unit
    source = ["time.TIME", "time"]        # first one present wins
    unit = "s"
    # rate_hz = 200                       # instead of a source: a file without a time vector
    # repair = "drop"                     # drop repeated stamps and samples that step back
    # repair = "segments"                 # or: a backward step starts a new segment

    [channels.chassis_ay]
    source = "chassis_accelerations.lateral"   # column / variable / MCAP topic (or a list)
    field = ""                                 # path inside the source: "a.b[1]" (MCAP, structs)
    unit = "g"                                 # converted to SI; unknown units are an error
    scale = 1.0                                # applied after the unit, then sign, then offset
    sign = 1                                   # +1 or -1 (axis conventions)
    offset = 0.0                               # [SI]
    optional = false                           # a missing optional channel is just skipped

    [channels.chassis_roll]                    # a derivation instead of a plain field
    source = "/imu"
    field = "orientation"                      # a quaternion {x, y, z, w}
    derive = "quaternion_roll"                 # or "quaternion_pitch"

    [channels.cueing_ay]                       # an accelerometer's specific force
    source = "/platform/imu"
    field = "linear_acceleration.y"
    remove_gravity = "orientation"             # quaternion field: a = f - R^T [0, 0, g]

Canonical names are those of :mod:`importers.schema`; anything else must be named
``extra_<name>`` and is kept in the session under that name.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from importers import units as U
from importers.base import ChannelInfo, RawChannel, normalize_name
from importers.plausibility import validate_names
from importers.schema import OPTIONAL, RECORDED_PC, REQUIRED
from importers.schema import UNITS as CANONICAL_UNITS
from replay.errors import ConfigError, SessionError

PRESET_DIR = Path(__file__).parent / "presets"
DERIVATIONS = ("quaternion_roll", "quaternion_pitch", "integrate")
_CHANNEL_KEYS = {
    "source",
    "field",
    "unit",
    "scale",
    "sign",
    "offset",
    "optional",
    "derive",
    "remove_gravity",
    "constant",
    "doc",
}
_TIME_KEYS = {"source", "unit", "rate_hz", "repair"}
#: "refuse": a repeated or backward stamp is an error; "drop": keep only the samples whose
#: stamp is later than every one before it (the first of a repeated stamp survives);
#: "segments": a backward step starts a new segment (a recorder whose clock restarted), laid
#: after the previous one at the median step; repeated stamps dropped
TIME_REPAIRS = ("refuse", "drop", "segments")
_INTEGRABLE = ("chassis_roll", "chassis_pitch", "cueing_roll", "cueing_pitch")
_TOP_KEYS = {"name", "description", "formats", "time", "channels", "accept"}


@dataclass(frozen=True)
class ChannelSpec:
    """Where one canonical channel comes from (one ``[channels.<name>]`` table)."""

    name: str
    sources: tuple[str, ...]
    field: str = ""
    unit: str | None = None
    scale: float = 1.0
    sign: float = 1.0
    offset: float = 0.0
    optional: bool = False
    derive: str | None = None
    remove_gravity: str | None = None
    #: a stated value [SI, the canonical unit] for a channel the log does not measure: used
    #: alone, or when none of ``sources`` is in the file (a fallback)
    constant: float | None = None

    @property
    def dimension(self) -> str:
        si = CANONICAL_UNITS.get(self.name)
        return U.dimension_of_si(si) if si else ""

    def candidates(self) -> list[list[str]]:
        """Per source alternative, the raw channel names this spec needs."""
        out = []
        for src in self.sources:
            base = f"{src}.{self.field}" if self.field else src
            quaternion = self.derive in ("quaternion_roll", "quaternion_pitch")
            names = [f"{base}.{c}" for c in "xyzw"] if quaternion else [base]
            if self.remove_gravity:
                q = f"{src}.{self.remove_gravity}"
                names += [f"{q}.{c}" for c in "xyzw"]
            out.append(names)
        return out


@dataclass(frozen=True)
class Mapping:
    """A parsed mapping file."""

    name: str
    description: str
    formats: tuple[str, ...]
    channels: dict[str, ChannelSpec]
    time_sources: tuple[str, ...] = ()
    time_unit: str | None = None
    path: str = ""
    #: plausibility checks this mapping relaxes (importers.plausibility.CHECKS)
    accept: tuple[str, ...] = ()
    #: a fixed sample rate [Hz] for files without a time vector ([time] rate_hz)
    time_rate_hz: float | None = None
    #: what to do with repeated or backward time stamps ([time] repair)
    time_repair: str = "refuse"

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "path": self.path}
        if self.accept:
            out["accept"] = list(self.accept)
        return out


@dataclass
class Resolved:
    """A mapping matched against a file's channels."""

    mapping: Mapping
    found: dict[str, list[str]] = field(default_factory=dict)  # canonical -> raw names
    missing: dict[str, list[str]] = field(default_factory=dict)  # canonical -> wanted raw names
    time_column: str | None = None

    @property
    def missing_required(self) -> list[str]:
        return [c for c in REQUIRED if c in self.missing or c not in self.found]

    def score(self) -> tuple[int, int]:
        chassis = sum(1 for c in REQUIRED if c.startswith("chassis_") and c in self.found)
        return chassis, len(self.found)


def _suggest(key: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _mapping_unit(unit: str, dimension: str | None, where: str) -> None:
    try:
        U.factor(unit, dimension, where=where)
    except SessionError as exc:
        raise ConfigError(str(exc)) from None


def parse_mapping(doc: dict[str, Any], where: str) -> Mapping:
    """Build a :class:`Mapping` from a parsed TOML document; errors name ``where``.

    Parameters
    ----------
    doc : dict
        The parsed TOML: ``name``, ``description``, ``[time]``, ``[channels]``...
    where : str
        The file or preset name, for messages.

    Returns
    -------
    Mapping
        The checked mapping.

    Raises
    ------
    ConfigError
        An unknown key (with a suggestion), a malformed channel entry or unit.
    """
    for key in doc:
        if key not in _TOP_KEYS:
            raise ConfigError(f"{where}: unknown key {key!r}{_suggest(key, sorted(_TOP_KEYS))}")
    known = set(REQUIRED) | set(OPTIONAL) | set(RECORDED_PC)
    channels: dict[str, ChannelSpec] = {}
    for name, table in (doc.get("channels") or {}).items():
        w = f"{where}: [channels.{name}]"
        if name not in known and not name.startswith("extra_"):
            raise ConfigError(
                f"{w}: not a canonical channel{_suggest(name, sorted(known))}; "
                "name other channels extra_<name>"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"{w}: must be a table")
        for key in table:
            if key not in _CHANNEL_KEYS:
                raise ConfigError(f"{w}: unknown key {key!r}{_suggest(key, sorted(_CHANNEL_KEYS))}")
        src = table.get("source")
        if src is None and "constant" in table:
            src = []
        if isinstance(src, list) and not src and "constant" in table:
            sources: tuple[str, ...] = ()
        elif isinstance(src, str):
            sources = (src,)
        elif isinstance(src, list) and src and all(isinstance(s, str) for s in src):
            sources = tuple(src)
        else:
            raise ConfigError(f"{w}: 'source' must be a name or a list of names")
        derive = table.get("derive")
        if derive is not None and derive not in DERIVATIONS:
            raise ConfigError(f"{w}: derive = {derive!r}; known: {', '.join(DERIVATIONS)}")
        sign = table.get("sign", 1)
        if sign not in (1, -1):
            raise ConfigError(f"{w}: sign must be 1 or -1, not {sign!r}")
        unit = table.get("unit")
        constant = table.get("constant")
        if constant is not None and (
            isinstance(constant, bool)
            or not isinstance(constant, int | float)
            or not math.isfinite(constant)
        ):
            raise ConfigError(f"{w}: constant must be a finite number, not {constant!r}")
        spec = ChannelSpec(
            name=name,
            sources=sources,
            field=str(table.get("field", "")),
            unit=None if unit is None else str(unit),
            scale=float(table.get("scale", 1.0)),
            sign=float(sign),
            offset=float(table.get("offset", 0.0)),
            optional=bool(table.get("optional", False)),
            derive=derive,
            remove_gravity=table.get("remove_gravity"),
            constant=None if constant is None else float(constant),
        )
        if not math.isfinite(spec.scale) or spec.scale == 0:
            raise ConfigError(f"{w}: scale must be finite and non-zero, not {spec.scale!r}")
        if spec.derive and spec.derive != "integrate" and spec.unit is not None:
            raise ConfigError(f"{w}: a derived angle has no unit (it is computed in rad)")
        if spec.derive == "integrate" and name not in _INTEGRABLE:
            raise ConfigError(
                f"{w}: derive = 'integrate' makes an angle from its rate; only "
                f"for {', '.join(_INTEGRABLE)}"
            )
        if spec.remove_gravity and spec.field.rsplit(".", 1)[-1] not in ("x", "y", "z"):
            raise ConfigError(f"{w}: remove_gravity needs a field ending in .x, .y or .z")
        if spec.unit is not None and spec.derive == "integrate":
            _mapping_unit(spec.unit, "angular_velocity", f"{w}: ")
        elif spec.unit is not None:
            # refuse unknown units and wrong dimensions when the mapping is read: a mistake
            # in the mapping file is a configuration error (exit 2), not a bad log (exit 3)
            _mapping_unit(spec.unit, spec.dimension or None, f"{w}: ")
        channels[name] = spec
    time = doc.get("time") or {}
    for key in time:
        if key not in _TIME_KEYS:
            raise ConfigError(
                f"{where}: [time]: unknown key {key!r}{_suggest(key, sorted(_TIME_KEYS))}"
            )
    tsrc = time.get("source", ())
    tsources = (tsrc,) if isinstance(tsrc, str) else tuple(tsrc)
    tunit = time.get("unit")
    if tunit is not None:
        _mapping_unit(tunit, "time", f"{where}: [time]: ")
    trate = time.get("rate_hz")
    if trate is not None and (
        isinstance(trate, bool) or not isinstance(trate, int | float) or not trate > 0
    ):
        raise ConfigError(f"{where}: [time]: rate_hz must be a positive number [Hz], not {trate!r}")
    if trate is not None and tsources:
        raise ConfigError(f"{where}: [time]: give a source column or a fixed rate_hz, not both")
    repair = time.get("repair", "refuse")
    if repair not in TIME_REPAIRS:
        raise ConfigError(
            f"{where}: [time]: repair = {repair!r}; one of {', '.join(map(repr, TIME_REPAIRS))}"
        )
    formats = doc.get("formats", [])
    accept = doc.get("accept", [])
    if not isinstance(accept, list) or not all(isinstance(a, str) for a in accept):
        raise ConfigError(f"{where}: accept must be a list of plausibility check names")
    return Mapping(
        accept=validate_names(accept, f"{where}: accept"),
        name=str(doc.get("name", Path(where).stem)),
        description=str(doc.get("description", "")),
        formats=tuple(formats),
        channels=channels,
        time_sources=tsources,
        time_unit=tunit,
        time_rate_hz=None if trate is None else float(trate),
        time_repair=repair,
        path=where,
    )


def load_mapping(path: Path | str) -> Mapping:
    """Read a mapping TOML file.

    Parameters
    ----------
    path : Path or str
        A mapping TOML file.

    Returns
    -------
    Mapping
        As :func:`parse_mapping`.

    Raises
    ------
    ConfigError
        The file is missing or is not valid TOML, or :func:`parse_mapping` refuses it.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"mapping file {path} does not exist") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    return parse_mapping(doc, str(path))


def preset_names() -> list[str]:
    """The built-in presets, in auto-detection order."""
    order = ["asreplay", "ros2-imu", "vi-grade-dim", "vi-grade", "canonical"]
    found = sorted(p.stem for p in PRESET_DIR.glob("*.toml"))
    return [n for n in order if n in found] + [n for n in found if n not in order]


def preset(name: str) -> Mapping:
    """A built-in preset by name.

    Parameters
    ----------
    name : str
        A name of :func:`preset_names` (``asreplay``, ``ros2-imu``, ``vi-grade``, ``canonical``).

    Returns
    -------
    Mapping
        The preset.

    Raises
    ------
    ConfigError
        An unknown name (the known ones listed).
    """
    path = PRESET_DIR / f"{name}.toml"
    if not path.exists():
        raise ConfigError(
            f"no mapping preset {name!r}{_suggest(name, preset_names())}; "
            f"presets: {', '.join(preset_names())} (or give a .toml path)"
        )
    m = load_mapping(path)
    return Mapping(**{**m.__dict__, "path": f"preset:{name}"})


def get_mapping(mapping: Mapping | str | Path) -> Mapping:
    """A mapping given as a :class:`Mapping`, a preset name or a TOML path.

    Parameters
    ----------
    mapping : Mapping, str or Path
        A mapping, a preset name, or a mapping TOML file.

    Returns
    -------
    Mapping
        The mapping.
    """
    if isinstance(mapping, Mapping):
        return mapping
    text = str(mapping)
    if text.endswith(".toml") or Path(text).exists():
        return load_mapping(text)
    return preset(text)


def _lookup(name: str, exact: dict[str, str], lenient: dict[str, list[str]]) -> str | None:
    if name in exact:
        return exact[name]
    hits = lenient.get(normalize_name(name), [])
    if len(hits) > 1:
        raise SessionError(f"channel name {name!r} is ambiguous in the file: {', '.join(hits)}")
    return hits[0] if hits else None


def resolve(mapping: Mapping, channels: Sequence[ChannelInfo], tabular: bool) -> Resolved:
    """Match ``mapping`` against a file's raw channels (exact names first, then lenient).

    Parameters
    ----------
    mapping : Mapping
        The mapping.
    channels : sequence of ChannelInfo
        The file's raw channels (:meth:`importers.base.Reader.channels`).
    tabular : bool
        The file is a table (CSV, Parquet, MAT): also find its time column.

    Returns
    -------
    Resolved
        Canonical name -> raw names found, the ones missing, and the time column.
    """
    exact = {c.name: c.name for c in channels}
    lenient: dict[str, list[str]] = {}
    for c in channels:
        lenient.setdefault(normalize_name(c.name), []).append(c.name)
    res = Resolved(mapping=mapping)
    for name, spec in mapping.channels.items():
        if spec.constant is not None and not spec.sources:
            res.found[name] = []
            continue
        options = spec.candidates()
        for wanted in options:
            got = [_lookup(w, exact, lenient) for w in wanted]
            if all(g is not None for g in got):
                res.found[name] = [g for g in got if g is not None]
                break
        else:
            if spec.constant is not None:  # none of the sources: the stated fallback
                res.found[name] = []
            else:
                res.missing[name] = options[0]
    if tabular:
        for cand in mapping.time_sources:
            hit = _lookup(cand, exact, lenient)
            if hit is not None:
                res.time_column = hit
                break
    return res


def quaternion_roll_pitch(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch [rad] of unit quaternions (intrinsic z-y'-x'' / Tait-Bryan angles).

    roll = atan2(2(wx + yz), 1 - 2(x² + y²)), pitch = asin(2(wy - zx)), the ISO 8855 / ROS
    REP-103 convention (x forward, y left, z up: positive roll lifts the left side).
    Quaternions are normalised first; the pitch argument is clipped to [-1, 1].

    Parameters
    ----------
    x, y, z, w : numpy.ndarray
        Quaternion components [1] (normalised here), one sample each.

    Returns
    -------
    roll, pitch : numpy.ndarray
        [rad].
    """
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def gravity_in_body(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, w: np.ndarray, axis: str
) -> np.ndarray:
    """Component ``axis`` of R^T [0, 0, g0] [m/s^2]: what an accelerometer at rest reads.

    An accelerometer measures the specific force f = R^T (a - g_vec) with g_vec = [0, 0, -g0]
    in the world frame, so the kinematic acceleration is a_body = f - R^T [0, 0, g0].
    R^T e_z is the third row of the rotation matrix of the quaternion.

    Parameters
    ----------
    x, y, z, w : numpy.ndarray
        Quaternion components [1] (normalised here), one sample each.
    axis : {"x", "y", "z"}
        The body axis.

    Returns
    -------
    numpy.ndarray
        Gravity's specific-force component along ``axis`` [m/s^2].
    """
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    if axis == "x":
        r = 2.0 * (x * z - w * y)
    elif axis == "y":
        r = 2.0 * (y * z + w * x)
    else:
        r = 1.0 - 2.0 * (x * x + y * y)
    return U.G0 * r


def _integrate(
    spec: ChannelSpec, rate: RawChannel, name: str, where: str, info: dict[str, Any]
) -> tuple[np.ndarray, dict[str, Any]]:
    """An angle [rad] from its rate channel: the cumulative trapezoid from 0 at the first
    sample (``offset`` adds the initial angle). A fallback: gyro bias makes it drift."""
    unit = spec.unit or rate.unit or "rad/s"
    origin = "mapping" if spec.unit else ("file" if rate.unit else "assumed SI")
    f = U.factor(unit, "angular_velocity", where=f"{where}: channel {spec.name} ({name}): ")
    w = rate.values * f
    t = rate.t
    values = np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))))
    info.update(unit="rad", derive="integrate", rate_unit=unit, unit_from=origin)
    return values, info


def _quaternion_norms(
    info: dict[str, Any], x: np.ndarray, y: np.ndarray, z: np.ndarray, w: np.ndarray, what: str
) -> None:
    """Record the norm range of a quaternion field (the plausibility gate judges it)."""
    if x.size == 0:
        return
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    info["quaternion"] = what
    info["quaternion_norm_range"] = [float(np.min(norm)), float(np.max(norm))]
    info["quaternion_norm_deviation"] = float(np.max(np.abs(norm - 1.0)))


def apply(
    spec: ChannelSpec,
    raw: dict[str, RawChannel],
    names: list[str],
    where: str,
    prefer_file_unit: bool = False,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Compute a canonical channel in SI at its source times.

    The unit is the mapping's, else the one stored in the file, else the canonical SI unit;
    with ``prefer_file_unit`` (built-in presets, whose units are only defaults) a unit stored in
    the file wins over the mapping's. Returns ``(t, values, info)``; ``info`` records the unit used and where it came from.

    Parameters
    ----------
    spec : ChannelSpec
        The mapping's entry for the canonical channel (source, field, unit, scale, offset,
        derivation, gravity removal).
    raw : dict
        Raw name -> :class:`importers.base.RawChannel` read from the file.
    names : list of str
        The raw channels the entry resolved to (several for a combination).
    where : str
        The file and channel, for messages.
    prefer_file_unit : bool
        A unit stored in the file wins over the mapping's (built-in presets).
    """
    first = raw[names[0]]
    for n in names[1:]:
        if raw[n].t.shape != first.t.shape:
            raise SessionError(
                f"{where}: {spec.name} combines {names[0]!r} and {n!r}, which have different "
                f"sample counts ({first.t.size} and {raw[n].t.size})"
            )
    info: dict[str, Any] = {"from": names if len(names) > 1 else names[0]}
    if first.unit:
        info["file_unit"] = first.unit
    if spec.derive == "integrate":
        values, info = _integrate(spec, first, names[0], where, info)
    elif spec.derive:
        x, y, z, w = (raw[n].values for n in names[:4])
        _quaternion_norms(info, x, y, z, w, names[0].rsplit(".", 1)[0])
        roll, pitch = quaternion_roll_pitch(x, y, z, w)
        values = roll if spec.derive == "quaternion_roll" else pitch
        info.update(unit="rad", derive=spec.derive)
    else:
        file_unit = first.unit or None
        if file_unit and (prefer_file_unit or not spec.unit):
            unit, origin = file_unit, "file"
        elif spec.unit:
            unit, origin = spec.unit, "mapping"
        else:
            unit, origin = None, "assumed SI"
        if unit is None or unit == "":
            unit = CANONICAL_UNITS.get(spec.name, "1")
        dim = spec.dimension or None
        f = U.factor(unit, dim, where=f"{where}: channel {spec.name} ({names[0]}): ")
        values = first.values * f if f != 1.0 else first.values
        info.update(unit=unit, unit_from=origin)
        if spec.remove_gravity:
            axis = spec.field.rsplit(".", 1)[-1]
            q = [raw[n].values for n in names[1:5]]
            _quaternion_norms(info, q[0], q[1], q[2], q[3], names[1].rsplit(".", 1)[0])
            values = values - gravity_in_body(q[0], q[1], q[2], q[3], axis)
            info["remove_gravity"] = spec.remove_gravity
    if spec.scale != 1.0:
        values = values * spec.scale
    if spec.sign != 1.0:
        values = -values
    if spec.offset != 0.0:
        values = values + spec.offset
    for key in ("scale", "sign", "offset"):
        if getattr(spec, key) != (1.0 if key != "offset" else 0.0):
            info[key] = getattr(spec, key)
    return first.t, np.asarray(values, dtype=np.float64), info
