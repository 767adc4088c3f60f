"""The parameter space of a run configuration: what can be swept or tuned, and its ranges.

This is the one place that reads the parameter declarations of :class:`replay.config.RunConfig`
(``replay.params.param``: type, unit, doc, ``gt/ge/lt/le``, ``choices``) for sweeps and tuning.
:func:`parameter_space` lists every leaf parameter as ``"table.key"``; :func:`apply_point`
builds the configuration of one point over a base configuration, through the same validation as
a configuration file (so an out-of-range value is a :class:`~replay.errors.ConfigError` naming
``[table].key``); :func:`load_grid` reads a ``GRID.toml`` and :func:`grid_points` /
:func:`sample_points` turn it into points.

A grid file has the tables and keys of the configuration; a value is a list of the values to
try, or a range ``{ min = 0.5, max = 2.0, steps = 7, log = false }``; a single value fixes the
key for every point::

    [actual]
    trunk_gain = { min = 0.8, max = 1.8, steps = 6 }
    trunk_exponent = [0.7, 0.8, 0.9]

    [filters]
    tau_lp = 0.08
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
import tomllib
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from replay.config import RunConfig, config_from_mapping
from replay.errors import ConfigError
from replay.params import to_mapping

__all__ = [
    "FIXED_TABLES",
    "Axis",
    "ParamSpec",
    "apply_point",
    "grid_points",
    "load_grid",
    "parameter_space",
    "parse_grid",
    "sample_points",
]

FIXED_TABLES = frozenset({"session"})
"""Tables that cannot vary between points: the session is imported once for every point."""

_RANGE_KEYS = frozenset({"min", "max", "steps", "log"})


@dataclass(frozen=True)
class ParamSpec:
    """One leaf parameter of the configuration.

    Attributes
    ----------
    name : ``"table.key"`` (``"table.sub.key"`` for a nested table)
    kind : ``"float"``, ``"int"``, ``"bool"``, ``"str"`` or ``"other"`` (lists: not sweepable)
    default : its value in the configuration the space was built from
    unit, doc : as declared
    lower, upper : declared bounds (None: unbounded); ``lower_open``/``upper_open`` for gt/lt
    choices : the declared choices, if any
    """

    name: str
    kind: str
    default: Any
    unit: str
    doc: str
    lower: float | None
    upper: float | None
    lower_open: bool
    upper_open: bool
    choices: tuple[Any, ...] | None

    @property
    def bounded(self) -> bool:
        """Both bounds are declared (a tuner can search the range without being told one)."""
        return self.lower is not None and self.upper is not None

    def describe_range(self) -> str:
        if self.choices:
            return "one of " + ", ".join(map(repr, self.choices))
        lo = "(" if self.lower_open else "["
        hi = ")" if self.upper_open else "]"
        a = "-inf" if self.lower is None else f"{self.lower:g}"
        b = "inf" if self.upper is None else f"{self.upper:g}"
        return f"{lo}{a}, {b}{hi}" + (f" [{self.unit}]" if self.unit else "")


def _kind(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is not None:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if origin is typing.Literal:
            return "str"
        if len(args) == 1 and origin is not tuple and origin is not list:
            return _kind(args[0])
        return "other"
    return {float: "float", int: "int", bool: "bool", str: "str"}.get(tp, "other")


def _walk(obj: Any, prefix: str, out: dict[str, ParamSpec]) -> None:
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            _walk(value, name + ".", out)
            continue
        m = f.metadata
        lower = m.get("gt") if m.get("gt") is not None else m.get("ge")
        upper = m.get("lt") if m.get("lt") is not None else m.get("le")
        out[name] = ParamSpec(
            name=name,
            kind=_kind(hints[f.name]),
            default=value,
            unit=m.get("unit", ""),
            doc=m.get("doc", ""),
            lower=None if lower is None else float(lower),
            upper=None if upper is None else float(upper),
            lower_open=m.get("gt") is not None,
            upper_open=m.get("lt") is not None,
            choices=tuple(m["choices"]) if m.get("choices") else None,
        )


def parameter_space(base: RunConfig | None = None) -> dict[str, ParamSpec]:
    """Every leaf parameter of the configuration, ``{"table.key": ParamSpec}`` in file order.

    ``default`` of each spec is its value in ``base`` (default: the built-in defaults).

    Parameters
    ----------
    base : RunConfig, optional
        The configuration whose values become the specs' defaults (default: the built-in
        defaults).

    Returns
    -------
    dict
        ``"table.key"`` -> :class:`ParamSpec` (kind, default, unit, doc, bounds, choices);
        ``[session]`` is listed too, though no point may vary it (:data:`FIXED_TABLES`).
    """
    out: dict[str, ParamSpec] = {}
    _walk(base if base is not None else RunConfig(), "", out)
    return out


def _bracket(name: str) -> str:
    table, _, key = name.rpartition(".")
    return f"[{table}].{key}"


def _unknown(name: str, space: Mapping[str, ParamSpec], source: str) -> ConfigError:
    near = difflib.get_close_matches(name, list(space), n=1)
    hint = f"; did you mean {_bracket(near[0])}?" if near else ""
    return ConfigError(f"{source}: unknown parameter {_bracket(name)}{hint}")


def spec_of(name: str, space: Mapping[str, ParamSpec], source: str) -> ParamSpec:
    """The spec of ``name``, or a ConfigError naming ``[table].key`` (with a close match)."""
    if name not in space:
        raise _unknown(name, space, source)
    spec = space[name]
    if name.split(".", 1)[0] in FIXED_TABLES:
        raise ConfigError(
            f"{source}: {_bracket(name)} cannot vary between points (the session is imported "
            "once for every point); set it in --config"
        )
    if spec.kind == "other":
        raise ConfigError(f"{source}: {_bracket(name)} is a list and cannot be swept")
    return spec


def apply_point(base: RunConfig, point: Mapping[str, Any], source: str = "<point>") -> RunConfig:
    """``base`` with the ``{"table.key": value}`` of ``point`` set, validated as a config file.

    Parameters
    ----------
    base : RunConfig
        The configuration the point changes.
    point : mapping
        ``"table.key"`` -> value [the parameter's declared unit].
    source : str
        What the point came from, for messages (a grid file, ``--params``).

    Returns
    -------
    RunConfig
        ``base`` with the point's values, validated.

    Raises
    ------
    ConfigError
        Naming ``source`` and ``[table].key`` for an unknown key or a bad value.
    """
    data = to_mapping(base)
    space = parameter_space(base)
    for name, value in point.items():
        spec_of(name, space, source)
        *tables, key = name.split(".")
        node = data
        for table in tables:
            node = node.setdefault(table, {})
        node[key] = value
    return config_from_mapping(data, source)


@dataclass(frozen=True)
class Axis:
    """One swept parameter: the values of a grid, or the range a sample is drawn from."""

    name: str
    values: tuple[Any, ...]
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False

    @property
    def is_range(self) -> bool:
        return self.low is not None


def _number(source: str, where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{source}: {where} {key} must be a finite number, got {value!r}")
    return float(value)


def _range_axis(source: str, spec: ParamSpec, table: Mapping[str, Any]) -> Axis:
    where = _bracket(spec.name)
    unknown = set(table) - _RANGE_KEYS
    if unknown:
        raise ConfigError(
            f"{source}: {where}: unknown range key(s) {', '.join(sorted(unknown))}; "
            "a range is { min, max, steps, log = false }"
        )
    if spec.kind not in ("float", "int"):
        raise ConfigError(f"{source}: {where} is not numeric: give a list of values")
    for key in ("min", "max"):
        if key not in table:
            raise ConfigError(f"{source}: {where}: the range needs {key}")
    low, high = (
        _number(source, where, "min", table["min"]),
        _number(source, where, "max", table["max"]),
    )
    if not high > low:
        raise ConfigError(f"{source}: {where}: max = {high:g} must be above min = {low:g}")
    log = table.get("log", False)
    if not isinstance(log, bool):
        raise ConfigError(f"{source}: {where}: log must be true or false, got {log!r}")
    if log and low <= 0:
        raise ConfigError(f"{source}: {where}: a log range needs min > 0, got {low:g}")
    steps = table.get("steps")
    values: tuple[Any, ...] = ()
    if steps is not None:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 2:
            raise ConfigError(f"{source}: {where}: steps must be an integer >= 2, got {steps!r}")
        grid = np.geomspace(low, high, steps) if log else np.linspace(low, high, steps)
        if spec.kind == "int":
            values = tuple(dict.fromkeys(int(round(v)) for v in grid))
        else:
            values = tuple(float(v) for v in grid)
    return Axis(spec.name, values, low, high, log, spec.kind == "int")


def _leaves(
    data: Mapping[str, Any], prefix: str, space: Mapping[str, ParamSpec]
) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for key, value in data.items():
        name = f"{prefix}{key}"
        # a top-level mapping is always a table (an unknown one is then named with its key)
        is_table = not prefix or any(n.startswith(name + ".") for n in space)
        if is_table and isinstance(value, Mapping):
            out.extend(_leaves(value, name + ".", space))
        else:
            out.append((name, value))
    return out


def parse_grid(data: Mapping[str, Any], base: RunConfig, source: str = "<grid>") -> list[Axis]:
    """The axes of a parsed grid file, every value checked against its declaration.

    Parameters
    ----------
    data : mapping
        The parsed TOML of a grid file: ``[table]`` -> key -> a value, a list of values or a
        range table (``min``, ``max``, ``steps``, ``log``).
    base : RunConfig
        The configuration whose declarations check the values.
    source : str
        The grid file's name, for messages.

    Returns
    -------
    list of Axis
        One axis per swept parameter, in file order.

    Raises
    ------
    ConfigError
        ``source`` and ``[table].key`` for an unknown table or key, a malformed range, a
        value of the wrong type or out of the declared range (checked before anything runs).
    """
    space = parameter_space(base)
    axes: list[Axis] = []
    for name, value in _leaves(data, "", space):
        if "." not in name:
            raise ConfigError(
                f"{source}: {name} = {value!r} is outside any table; write it under [table]"
            )
        spec = spec_of(name, space, source)
        if isinstance(value, Mapping):
            axis = _range_axis(source, spec, value)
            # the ends must be valid values (a range reaching a bound it may not touch is refused)
            for end in (axis.low, axis.high):
                apply_point(base, {name: int(end) if axis.integer else end}, source)  # type: ignore[arg-type]
        else:
            values = tuple(value) if isinstance(value, list) else (value,)
            if not values:
                raise ConfigError(f"{source}: {_bracket(name)} = [] gives no value to try")
            axis = Axis(name, values)
        for v in axis.values:
            apply_point(base, {name: v}, source)
        axes.append(axis)
    if not axes:
        raise ConfigError(f"{source}: the grid names no parameter")
    return axes


def load_grid(path: str | Path, base: RunConfig) -> list[Axis]:
    """Read ``GRID.toml`` (see the module docstring) into checked axes.

    Parameters
    ----------
    path : str or Path
        The grid file (TOML).
    base : RunConfig
        The configuration whose declarations check the values.

    Returns
    -------
    list of Axis
        As :func:`parse_grid`.

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, or a value is refused (naming ``[table].key``).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read grid {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    return parse_grid(data, base, str(path))


def grid_points(axes: Sequence[Axis], source: str = "<grid>") -> list[dict[str, Any]]:
    """The product of the axes' values, the last axis varying fastest.

    Parameters
    ----------
    axes : sequence of Axis
        From :func:`load_grid`.
    source : str
        The grid file's name, for messages.

    Returns
    -------
    list of dict
        ``"table.key"`` -> value, one dict per grid point.

    Raises
    ------
    ConfigError
        A range without ``steps`` (give steps, or use ``--samples``).
    """
    for axis in axes:
        if not axis.values:
            raise ConfigError(
                f"{source}: {_bracket(axis.name)} is a range without steps: give steps, or "
                "draw points with --samples N"
            )
    return [
        dict(zip([a.name for a in axes], combo, strict=True))
        for combo in itertools.product(*(a.values for a in axes))
    ]


def sample_points(axes: Sequence[Axis], n: int, seed: int = 0) -> list[dict[str, Any]]:
    """``n`` points by Latin hypercube (scipy.stats.qmc), seeded: the same seed, the same points.

    A range is sampled continuously (log-uniformly with ``log = true``; rounded for an integer
    parameter); a list is sampled by index, each value about equally often; a single value is
    fixed.

    Parameters
    ----------
    axes : sequence of Axis
        From :func:`load_grid`.
    n : int
        Number of points, >= 1.
    seed : int
        Seed of the Latin hypercube.

    Returns
    -------
    list of dict
        ``"table.key"`` -> value, ``n`` dicts.
    """
    from scipy.stats import qmc

    if n < 1:
        raise ConfigError(f"--samples must be at least 1, got {n}")
    free = [a for a in axes if a.is_range or len(a.values) > 1]
    u = qmc.LatinHypercube(d=max(len(free), 1), seed=seed).random(n) if free else np.zeros((n, 1))
    points: list[dict[str, Any]] = []
    for i in range(n):
        point: dict[str, Any] = {}
        j = 0
        for axis in axes:
            if axis in free:
                x = float(u[i, j])
                j += 1
                if axis.is_range:
                    lo, hi = float(axis.low), float(axis.high)  # type: ignore[arg-type]
                    v = (
                        math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo)))
                        if axis.log
                        else lo + x * (hi - lo)
                    )
                    point[axis.name] = int(round(v)) if axis.integer else v
                else:
                    point[axis.name] = axis.values[
                        min(int(x * len(axis.values)), len(axis.values) - 1)
                    ]
            else:
                point[axis.name] = axis.values[0]
        points.append(point)
    return points
