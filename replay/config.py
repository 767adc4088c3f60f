"""The run configuration: one TOML table per model and per scheme, every default documented.

A configuration file overrides the defaults table by table::

    [actual]
    preset = "vi-offline-2018"   # the public VI-grade offline model, its 0.1 s delay included

    [bladder]
    ceiling_pa = 1.2e5

An unknown table or key, a mistyped value or one out of its physical range is a
:class:`replay.errors.ConfigError` naming ``[table].key``. ``asreplay config --defaults`` prints
:func:`default_config_toml`, itself a valid configuration file giving the defaults.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import tomllib
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from importers.plausibility import validate_names
from replay.errors import ConfigError
from replay.params import Validated, from_mapping, param
from reports.metrics_config import MetricsConfig
from reports.turns import TurnConfig
from schemes.models.parameters import (
    BladderParameters,
    FilterParameters,
    HapticParameters,
    TrunkParameters,
)
from schemes.registry import REGISTRY
from schemes.spec import SchemeSpec, SharedStage

__all__ = [
    "RunConfig",
    "SessionConfig",
    "config_from_mapping",
    "config_hash",
    "config_to_dict",
    "default_config_toml",
    "load_config",
    "with_scheme_tables",
]


@dataclass(frozen=True)
class SessionConfig(Validated):
    """How the session log is imported (importers.load_session)."""

    rate_hz: float = param(
        1000.0,
        "Hz",
        "rate of the canonical session clock; at least 100 Hz, since the trunk, valve and "
        "perception dynamics reach tens of hertz (1000 Hz reproduces the VI model)",
        ge=100.0,
        le=1.0e5,
    )
    mapping: str = param(
        "", "", "channel mapping: a preset name or a TOML file; empty = detected from the file"
    )
    time_source: str = param(
        "log_time",
        "",
        "MCAP timestamps to use: log_time or header (header.stamp)",
        choices=("log_time", "header"),
    )
    allow_gaps: bool = param(False, "", "bridge gaps by interpolation (recorded in the metadata)")
    max_gap_s: float = param(0.05, "s", "longest gap accepted without allow_gaps", gt=0)
    recover: bool = param(False, "", "recover what is readable from a damaged file")
    dbc: str = param(
        "", "", "CAN database (.dbc) decoding an MDF file's raw CAN frames; empty = none"
    )
    accept: tuple[str, ...] = param(
        (),
        "",
        "plausibility checks relaxed by name (a failure becomes a warning): gravity, "
        "acceleration_range, angle_range, angular_rate_range, unit_mismatch, quaternion_norm, "
        "too_short, declared_rate; none by default",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        validate_names(self.accept, "[session].accept")


T = typing.TypeVar("T")

_TRAILING_TABLES = ("turns", "metrics")
"""Tables written after the scheme tables in :func:`default_config_toml`."""


def _scheme_tables(specs: Iterable[SchemeSpec]) -> dict[str, tuple[type, str]]:
    """``table -> (parameter class, doc)`` of every scheme and shared stage, in run order."""
    tables: dict[str, tuple[type, str]] = {}
    for spec in specs:
        owned = [(spec.table, spec.params, spec.doc)]
        owned += [(stage.table, stage.params, "") for stage in spec.stages]
        for table, cls, doc in owned:
            if table in tables:
                if tables[table][0] is not cls:
                    raise TypeError(
                        f"table [{table}] is declared with {tables[table][0].__name__} and "
                        f"{cls.__name__}"
                    )
                continue
            tables[table] = (cls, doc)
    return tables


def with_scheme_tables(specs: Iterable[SchemeSpec]) -> typing.Callable[[type[T]], type[T]]:
    """Class decorator: a subclass of a configuration with one table per declared scheme.

    Parameters
    ----------
    specs : iterable of SchemeSpec
        The schemes (:data:`schemes.registry.REGISTRY`, or that plus a scheme under test); each
        one's ``table`` and each of its shared stages' tables become a field holding their
        parameter class, defaults included.

    Returns
    -------
    callable
        The decorator; the class it returns keeps the decorated class's name and methods and
        knows its schemes (``SCHEME_SPECS``: the decorated class's, then ``specs``).
    """
    specs = tuple(specs)

    def decorate(base: type[T]) -> type[T]:
        fields = [
            (table, cls, param(cls, "", doc)) for table, (cls, doc) in _scheme_tables(specs).items()
        ]
        cls = dataclasses.make_dataclass(
            base.__name__,
            fields,
            bases=(base,),
            frozen=True,
            namespace={"__doc__": base.__doc__, "__module__": base.__module__},
        )
        cls.__qualname__ = base.__qualname__
        known = {**getattr(base, "SCHEME_SPECS", {}), **{spec.id: spec for spec in specs}}
        cls.SCHEME_SPECS = known  # type: ignore[attr-defined]
        return cls

    return decorate


@with_scheme_tables(REGISTRY)
@dataclass(frozen=True)
class RunConfig(Validated):
    """Everything a run depends on besides the session (one TOML table per field).

    The model, session and report tables are fields here; every registered scheme (and
    shared stage) adds the table it owns (``schemes.registry.REGISTRY``), read with
    :meth:`scheme_params`.
    """

    session: SessionConfig = param(SessionConfig, "", "session import")
    trunk: TrunkParameters = param(TrunkParameters, "", "trunk model (2.16, 3.10)")
    bladder: BladderParameters = param(BladderParameters, "", "bladder model (2.32-2.35)")
    filters: FilterParameters = param(FilterParameters, "", "perception and valve filters")
    haptic: HapticParameters = param(HapticParameters, "", "haptic pressure low-pass (4.5)")
    turns: TurnConfig = param(TurnConfig, "", "turn detection")
    metrics: MetricsConfig = param(MetricsConfig, "", "per-turn metrics")

    SCHEME_SPECS: typing.ClassVar[dict[str, SchemeSpec]] = {}

    def scheme_spec(self, scheme_id: str) -> SchemeSpec:
        """The declaration of a scheme this configuration has a table for.

        Raises
        ------
        ConfigError
            For a scheme id this configuration does not know.
        """
        try:
            return self.SCHEME_SPECS[scheme_id]
        except KeyError:
            raise ConfigError(
                f"unknown scheme {scheme_id!r} (known: {', '.join(self.SCHEME_SPECS)})"
            ) from None

    def scheme_params(self, scheme_id: str) -> Validated:
        """The parameters of a scheme: its own table."""
        params: Validated = getattr(self, self.scheme_spec(scheme_id).table)
        return params

    def stage_params(self, stage: SharedStage) -> Validated:
        """The parameters of a shared stage: the table it declares."""
        params: Validated = getattr(self, stage.table)
        return params


def _table_classes(config_class: type[RunConfig] = RunConfig) -> dict[str, type]:
    hints = typing.get_type_hints(config_class)
    return {f.name: hints[f.name] for f in dataclasses.fields(config_class)}


def _presets(config_class: type[RunConfig]) -> dict[str, typing.Callable[[str], Any]]:
    return {s.table: s.preset for s in config_class.SCHEME_SPECS.values() if s.preset is not None}


def config_from_mapping(
    data: Mapping[str, Any],
    source: str = "<config>",
    config_class: type[RunConfig] = RunConfig,
) -> RunConfig:
    """A :class:`RunConfig` from a parsed TOML document (tables over the defaults).

    A scheme table with a preset (``[actual].preset``) takes the named preset as its base;
    its other keys override it.

    Parameters
    ----------
    data : mapping
        The parsed TOML document.
    source : str
        Where it comes from, for the messages.
    config_class : type
        :class:`RunConfig`, or a class built by :func:`with_scheme_tables` for more schemes.

    Returns
    -------
    RunConfig

    Raises
    ------
    ConfigError
        Naming ``source`` and ``[table].key`` for an unknown table or key, a mistyped or
        out-of-range value.
    """
    classes = _table_classes(config_class)
    presets = _presets(config_class)
    tables: dict[str, Any] = {}
    for name, table in data.items():
        if name not in classes:
            near = difflib.get_close_matches(name, list(classes), n=1)
            hint = (
                f"; did you mean [{near[0]}]?" if near else f"; known tables: {', '.join(classes)}"
            )
            raise ConfigError(f"{source}: unknown table [{name}]{hint}")
        if not isinstance(table, Mapping):
            raise ConfigError(f"{source}: [{name}] must be a table, got {table!r}")
        try:
            base = None
            if name in presets:
                preset = table.get("preset", "default")
                if not isinstance(preset, str):
                    raise ConfigError(f"[{name}].preset must be a string, got {preset!r}")
                base = presets[name](preset)
            tables[name] = from_mapping(classes[name], table, name, base=base)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    try:
        return config_class(**tables)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_config(path: str | Path) -> RunConfig:
    """Read a TOML configuration file over the defaults.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Raises
    ------
    ConfigError
        The file cannot be read or parsed (with the TOML error's line), or names an unknown
        table/key or a bad value (``[table].key`` in the message).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read configuration {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    return config_from_mapping(data, str(path))


def _plain(obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = _plain(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


def config_to_dict(cfg: RunConfig | None = None) -> dict[str, Any]:
    """Every parameter of ``cfg``, defaults included, as JSON-ready data (unset values: None).

    Parameters
    ----------
    cfg : RunConfig, optional
        The configuration (default: the defaults).
    """
    plain = _plain(cfg if cfg is not None else RunConfig())
    # the order of the TOML file: model tables, scheme tables, report tables
    return {
        **{k: v for k, v in plain.items() if k not in _TRAILING_TABLES},
        **{k: plain[k] for k in _TRAILING_TABLES if k in plain},
    }


def config_hash(cfg: RunConfig | None = None) -> str:
    """SHA-256 (hex) of the canonical JSON of :func:`config_to_dict`: equal configs, equal hash.

    Parameters
    ----------
    cfg : RunConfig, optional
        The configuration (default: the defaults).
    """
    blob = json.dumps(config_to_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def _comment(text: str) -> str:
    return "\n".join(f"# {line}".rstrip() for line in text.splitlines())


def _value(key: str, value: Any) -> str:
    return tomli_w.dumps({key: value}).strip()


def _emit(obj: Any, name: str, doc: str, lines: list[str]) -> None:
    lines.append("")
    if doc:
        lines.append(_comment(doc))
    lines.append(f"[{name}]")
    subtables = []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        unit, fdoc = f.metadata.get("unit", ""), f.metadata.get("doc", "")
        if dataclasses.is_dataclass(v):
            subtables.append((f.name, v, fdoc))
            continue
        if v is None:
            lines.append(_comment(f"{f.name}: {fdoc} (unset)"))
            continue
        note = f"[{unit}] {fdoc}" if unit else fdoc
        if f.metadata.get("choices"):
            note += f" (one of: {', '.join(map(str, f.metadata['choices']))})"
        if note:
            lines.append(_comment(note))
        lines.append(_value(f.name, list(v) if isinstance(v, tuple) else v))
    for sub, v, fdoc in subtables:
        _emit(v, f"{name}.{sub}", fdoc, lines)


def default_config_toml(cfg: RunConfig | None = None) -> str:
    """The whole configuration (default: the defaults) as TOML, units and docs as comments.

    The text is itself a configuration file: ``load_config`` of it gives ``cfg`` back.

    Parameters
    ----------
    cfg : RunConfig, optional
        The configuration (default: the defaults).
    """
    cfg = cfg if cfg is not None else RunConfig()
    lines = [
        "# asreplay run configuration. Every key is shown with its default; a file only needs",
        "# the keys it changes. Units in brackets; SI unless a key's name says otherwise.",
    ]
    fields = dataclasses.fields(cfg)
    # the scheme tables between the model tables and the report tables, as they always were
    ordered = [f for f in fields if f.name not in _TRAILING_TABLES]
    ordered += [f for name in _TRAILING_TABLES for f in fields if f.name == name]
    for f in ordered:
        obj = getattr(cfg, f.name)
        cls_doc = (type(obj).__doc__ or "").strip().splitlines()
        doc = f.metadata.get("doc", "")
        head = f"{f.name}: {doc}" if doc else f.name
        if cls_doc and cls_doc[0]:
            head += f"\n{cls_doc[0]}"
        _emit(obj, f.name, head, lines)
    return "\n".join(lines) + "\n"
