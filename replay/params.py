"""Typed parameter sets: frozen dataclasses whose fields carry unit, doc and physical range.

Every configurable object of asreplay (model parameters, scheme settings, turn thresholds) is a
frozen dataclass whose fields are declared with :func:`param`. This module gives them, in one
place, range validation with errors that name the key, loading from a TOML table with unknown
keys refused (and a close match suggested), and dumping back to TOML with units in comments.

Example
-------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Spring(Validated):
...     k: float = param(100.0, "N/m", "stiffness", gt=0)
>>> Spring(k=-1.0)
Traceback (most recent call last):
...
replay.errors.ConfigError: k = -1.0 is out of range: must be > 0 [N/m] (stiffness)
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from replay.errors import ConfigError

T = TypeVar("T", bound="Validated")


def param(
    default: Any,
    unit: str = "",
    doc: str = "",
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[Any, ...] | None = None,
) -> Any:
    """Declare a parameter field with its unit, a one-line doc and its valid range.

    Parameters
    ----------
    default : object
        The field's default value, or a nested parameter class (each instance then gets a
        fresh default instance of it).
    unit : str
        The unit of the value (``"Pa"``, ``"s"``, ``"1"`` for a dimensionless number, ``""``
        for text and flags); shown in TOML comments and reports.
    doc : str
        One line saying what the parameter is (and its thesis equation).
    gt, ge, lt, le : float, optional
        Exclusive / inclusive lower and upper bounds of the value [the field's unit];
        ``ConfigError`` outside them.
    choices : tuple, optional
        The only values allowed.

    Returns
    -------
    dataclasses.Field
        A frozen-dataclass field carrying ``unit``, ``doc`` and the bounds in its metadata.
    """
    meta = {"unit": unit, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices}
    if isinstance(default, type) and dataclasses.is_dataclass(default):
        # a nested parameter table: pass the class, get a fresh default instance
        return dataclasses.field(default_factory=default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _check_field(owner: str, f: dataclasses.Field[Any], value: Any) -> None:
    m = f.metadata
    where = f"{owner}{f.name}"
    unit = f" [{m['unit']}]" if m.get("unit") else ""
    doc = f" ({m['doc']})" if m.get("doc") else ""
    if m.get("choices") is not None and value not in m["choices"]:
        raise ConfigError(
            f"{where} = {value!r} is not one of {', '.join(map(repr, m['choices']))}{doc}"
        )
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r} must be finite{unit}{doc}")
    for key, ok, text in (
        ("gt", lambda b: value > b, ">"),
        ("ge", lambda b: value >= b, ">="),
        ("lt", lambda b: value < b, "<"),
        ("le", lambda b: value <= b, "<="),
    ):
        bound = m.get(key)
        if bound is not None and not ok(bound):
            raise ConfigError(
                f"{where} = {value!r} is out of range: must be {text} {bound}{unit}{doc}"
            )


class Validated:
    """Mixin for frozen parameter dataclasses: checks every field's range on construction."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            _check_field("", f, getattr(self, f.name))


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(where: str, tp: Any, value: Any) -> Any:
    """Coerce a TOML value to the annotated type, or raise a ConfigError naming ``where``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        errors = []
        for a in args:
            try:
                return _coerce(where, a, value)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0])
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(
                f"{where} = {value!r} is not one of {', '.join(map(repr, typing.get_args(tp)))}"
            )
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        item_types = typing.get_args(tp)
        item = item_types[0] if item_types else Any
        items = [_coerce(f"{where}[{i}]", item, v) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is Any:
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a table, got {value!r}")
        return from_mapping(tp, value, where)  # type: ignore[type-var]
    return value


def from_mapping(
    cls: type[T], data: Mapping[str, Any], where: str = "", base: T | None = None
) -> T:
    """Build ``cls`` from a TOML table, over ``base`` (default: the class defaults).

    Unknown keys are refused with a close match suggested; every error names
    ``[where].key``.

    Parameters
    ----------
    cls : type
        A ``Validated`` parameter dataclass.
    data : mapping
        The TOML table: key -> value; nested tables for nested parameter classes.
    where : str
        The table's name for messages (``"trunk"``, ``"model_mpc.weights"``).
    base : instance of cls, optional
        Values the table overrides (default: the class defaults).

    Returns
    -------
    instance of cls
        Validated (types, bounds and choices).

    Raises
    ------
    ConfigError
        An unknown key (with the closest known one), a value of the wrong type or out of
        range, naming ``[where].key``.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    label = f"[{where}]." if where else ""
    changes: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            near = difflib.get_close_matches(key, list(fields), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; known keys: {', '.join(fields)}"
            raise ConfigError(f"unknown key {label}{key}{hint}")
        sub = f"{where}.{key}" if where else key
        if dataclasses.is_dataclass(hints[key]) and isinstance(value, Mapping):
            current = getattr(base, key) if base is not None else None
            changes[key] = from_mapping(hints[key], value, sub, current)
        else:
            changes[key] = _coerce(f"{label}{key}", hints[key], value)
    try:
        if base is not None:
            return dataclasses.replace(base, **changes)  # type: ignore[type-var]
        return cls(**changes)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(f"{label}{msg}" if label and not msg.startswith("[") else msg) from None


def to_mapping(obj: Any) -> dict[str, Any]:
    """Plain dict of a parameter dataclass (nested), TOML-ready (None values dropped).

    Parameters
    ----------
    obj : Validated
        A parameter dataclass instance.

    Returns
    -------
    dict
        Field -> value, nested tables as dicts, tuples as lists; None values left out.
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if v is None:
            continue
        if dataclasses.is_dataclass(v):
            out[f.name] = to_mapping(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


def describe(obj: Any) -> dict[str, tuple[str, str]]:
    """``{field: (unit, doc)}`` for a parameter dataclass, for TOML comments and reports.

    Parameters
    ----------
    obj : Validated
        A parameter dataclass instance (or class).

    Returns
    -------
    dict
        Field -> ``(unit, doc)`` as declared with :func:`param`.
    """
    return {
        f.name: (f.metadata.get("unit", ""), f.metadata.get("doc", ""))
        for f in dataclasses.fields(obj)
    }


def non_defaults(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Flattened ``{"table.key": value}`` of every field that differs from its default.

    Parameters
    ----------
    obj : Validated
        A parameter dataclass instance.
    prefix : str
        Prepended to each key as it is (``"trunk."`` gives ``"trunk.m"``).

    Returns
    -------
    dict
        ``"table.key"`` -> value for the fields (nested ones flattened) that differ from the
        class defaults.
    """
    out: dict[str, Any] = {}
    default = type(obj)()
    for f in dataclasses.fields(obj):
        v, d = getattr(obj, f.name), getattr(default, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(v):
            out.update(non_defaults(v, key + "."))
        elif v != d:
            out[key] = v
    return out
