"""The control schemes by id: one declaration (:class:`schemes.spec.SchemeSpec`) per line.

Scheme ids, used everywhere (files, Rerun paths, reports, configuration tables):

``actual``, ``actual_enhanced``, ``model_feedforward`` (Split&Splice),
``model_feedforward_straight``, ``model_feedforward_consistency``, ``model_mpc``,
``haptic_feedforward``.

A new scheme is one module defining its :class:`~schemes.spec.SchemeSpec` and one line in
:data:`REGISTRY`; the run configuration gets its table, the pipeline runs it, the reports and
the Rerun recording show it. The order of :data:`REGISTRY` is the order schemes run and are
reported.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Iterable, Mapping
from typing import Any

from replay.errors import ConfigError
from schemes.actual import ACTUAL
from schemes.actual_enhanced import ACTUAL_ENHANCED
from schemes.haptic_feedforward import HAPTIC_FEEDFORWARD
from schemes.model_feedforward import (
    MODEL_FEEDFORWARD,
    MODEL_FEEDFORWARD_CONSISTENCY,
    MODEL_FEEDFORWARD_STRAIGHT,
)
from schemes.model_mpc import MODEL_MPC
from schemes.spec import SchemeSpec, SharedStage

__all__ = [
    "REGISTRY",
    "SCHEMES",
    "SCHEME_IDS",
    "ParameterInfo",
    "get_scheme",
    "parameters",
    "resolve_scheme_ids",
    "shared_stages",
]

REGISTRY: tuple[SchemeSpec, ...] = (
    ACTUAL,
    ACTUAL_ENHANCED,
    MODEL_FEEDFORWARD,
    MODEL_FEEDFORWARD_STRAIGHT,
    MODEL_FEEDFORWARD_CONSISTENCY,
    MODEL_MPC,
    HAPTIC_FEEDFORWARD,
)
"""Every scheme's declaration, in run order."""

SCHEMES: dict[str, SchemeSpec] = {spec.id: spec for spec in REGISTRY}
"""Scheme id -> declaration, in run order."""

SCHEME_IDS: tuple[str, ...] = tuple(SCHEMES)
"""Every scheme id, in the order they run and are reported."""


def _unknown(scheme_id: str, known: Mapping[str, SchemeSpec] | None = None) -> str:
    ids = list(SCHEMES if known is None else known)
    near = difflib.get_close_matches(scheme_id, ids, n=1)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return f"unknown scheme {scheme_id!r}{hint} (known: {', '.join(ids)})"


def get_scheme(scheme_id: str) -> SchemeSpec:
    """The declaration of a scheme id.

    Parameters
    ----------
    scheme_id : str
        A registered scheme id.

    Returns
    -------
    SchemeSpec

    Raises
    ------
    ConfigError
        For an unknown id, with a close match suggested.
    """
    try:
        return SCHEMES[scheme_id]
    except KeyError:
        raise ConfigError(_unknown(scheme_id)) from None


def resolve_scheme_ids(
    ids: Iterable[str] | None, known: Mapping[str, SchemeSpec] | None = None
) -> list[str]:
    """Validate scheme ids (None or empty: all), deduplicated, in registry order.

    Parameters
    ----------
    ids : iterable of str or None
        Scheme ids as given (surrounding blanks ignored).
    known : mapping, optional
        The schemes to choose from, id -> declaration (default: :data:`SCHEMES`; a
        configuration's ``SCHEME_SPECS`` when it was built with more).

    Returns
    -------
    list of str
        The ids in the order of ``known``.

    Raises
    ------
    ConfigError
        For an unknown id, with a close match suggested.
    """
    known = SCHEMES if known is None else known
    if ids is None:
        return list(known)
    wanted = [i.strip() for i in ids if i.strip()]
    if not wanted:
        return list(known)
    for i in wanted:
        if i not in known:
            raise ConfigError(_unknown(i, known))
    return [i for i in known if i in wanted]


def shared_stages(ids: Iterable[str]) -> list[SharedStage]:
    """The shared stages the schemes ``ids`` need, each once, in first-use order.

    Parameters
    ----------
    ids : iterable of str
        Registered scheme ids.

    Returns
    -------
    list of SharedStage
    """
    stages: dict[str, SharedStage] = {}
    for scheme_id in ids:
        for stage in get_scheme(scheme_id).stages:
            stages.setdefault(stage.name, stage)
    return list(stages.values())


@dataclasses.dataclass(frozen=True)
class ParameterInfo:
    """One parameter of a scheme's table, as its declaration gives it (for sweeps and tuning).

    Attributes
    ----------
    scheme : str
        The scheme id.
    table : str
        The configuration table (``[table].name`` in TOML).
    name : str
        The key in the table.
    type : object
        The annotated type (``float``, ``int``, ``str``, ...).
    default : object
        The default value.
    unit : str
        The unit (``"1"`` when dimensionless, empty for text and flags).
    doc : str
        One line saying what it does.
    bounds : dict
        The declared range and choices: any of ``gt``, ``ge``, ``lt``, ``le``, ``choices``.
    """

    scheme: str
    table: str
    name: str
    type: Any
    default: Any
    unit: str
    doc: str
    bounds: dict[str, Any]


def parameters(ids: Iterable[str] | None = None) -> list[ParameterInfo]:
    """Every parameter of the schemes ``ids`` (default: all), from their declarations.

    Parameters
    ----------
    ids : iterable of str, optional
        Scheme ids (validated as :func:`resolve_scheme_ids` does).

    Returns
    -------
    list of ParameterInfo
        Per scheme in run order, its own table's fields, then those of its shared stages'
        tables (``actual_enhanced`` lists ``[actual_enhanced]`` then the ``[actual]`` of the VI
        baseline it reads).

    Examples
    --------
    >>> [p.name for p in parameters(["model_feedforward_straight"])]
    ['pressure_model', 'compenetration']
    """
    out: list[ParameterInfo] = []
    for scheme_id in resolve_scheme_ids(ids):
        spec = SCHEMES[scheme_id]
        tables = [(spec.table, spec.params)] + [(st.table, st.params) for st in spec.stages]
        seen: set[str] = set()
        for table, cls in tables:
            if table in seen:
                continue
            seen.add(table)
            hints = typing.get_type_hints(cls)
            defaults = cls()
            for f in dataclasses.fields(defaults):  # type: ignore[arg-type]
                meta = f.metadata
                bounds = {
                    k: meta[k]
                    for k in ("gt", "ge", "lt", "le", "choices")
                    if meta.get(k) is not None
                }
                out.append(
                    ParameterInfo(
                        scheme=scheme_id,
                        table=table,
                        name=f.name,
                        type=hints[f.name],
                        default=getattr(defaults, f.name),
                        unit=meta.get("unit", ""),
                        doc=meta.get("doc", ""),
                        bounds=bounds,
                    )
                )
    return out
