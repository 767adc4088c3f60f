"""The control schemes by id, and running them over a session.

Scheme ids, used everywhere (files, Rerun paths, reports, configuration tables):

``actual``, ``actual_enhanced``, ``model_feedforward`` (Split&Splice),
``model_feedforward_straight``, ``model_feedforward_consistency``, ``model_mpc``,
``haptic_feedforward``.

A scheme is a pure function ``(session, models, config) -> pa.Table`` returning the scheme
table of docs/ARCHITECTURE.md; every scheme builds it with
:func:`schemes.evaluation.finish_scheme`, so the common-ground evaluation is the same for all.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable, Iterable
from typing import Any

import pyarrow as pa

from importers.schema import Session
from replay.errors import ConfigError
from schemes.evaluation import SCHEME_COLUMNS

__all__ = ["SCHEMES", "SCHEME_IDS", "SchemeFn", "get_scheme", "resolve_scheme_ids", "run_scheme"]

SchemeFn = Callable[[Session, pa.Table, Any], pa.Table]

_LOCATIONS: dict[str, tuple[str, str]] = {
    "actual": ("schemes.actual", "actual"),
    "actual_enhanced": ("schemes.actual_enhanced", "actual_enhanced"),
    "model_feedforward": ("schemes.model_feedforward", "model_feedforward"),
    "model_feedforward_straight": ("schemes.model_feedforward", "model_feedforward_straight"),
    "model_feedforward_consistency": (
        "schemes.model_feedforward",
        "model_feedforward_consistency",
    ),
    "model_mpc": ("schemes.model_mpc", "model_mpc"),
    "haptic_feedforward": ("schemes.haptic_feedforward", "haptic_feedforward"),
}

SCHEME_IDS: tuple[str, ...] = tuple(_LOCATIONS)
"""Every scheme id, in the order they run and are reported."""


def get_scheme(scheme_id: str) -> SchemeFn:
    """The scheme function of an id (imported on first use)."""
    try:
        module, name = _LOCATIONS[scheme_id]
    except KeyError:
        raise ConfigError(_unknown(scheme_id)) from None
    fn: SchemeFn = getattr(importlib.import_module(module), name)
    return fn


def _lazy(scheme_id: str) -> SchemeFn:
    """A scheme function that imports its module on first call (the MPC pulls in solvers)."""

    def scheme(session: Session, models: pa.Table, config: Any) -> pa.Table:
        return get_scheme(scheme_id)(session, models, config)

    scheme.__name__ = scheme.__qualname__ = scheme_id
    scheme.__doc__ = f"Scheme {scheme_id!r} (imported from {_LOCATIONS[scheme_id][0]} when called)."
    return scheme


SCHEMES: dict[str, SchemeFn] = {scheme_id: _lazy(scheme_id) for scheme_id in SCHEME_IDS}
"""Scheme id -> :data:`SchemeFn`, in run order."""


def _unknown(scheme_id: str) -> str:
    near = difflib.get_close_matches(scheme_id, SCHEME_IDS, n=1)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return f"unknown scheme {scheme_id!r}{hint} (known: {', '.join(SCHEME_IDS)})"


def resolve_scheme_ids(ids: Iterable[str] | None) -> list[str]:
    """Validate scheme ids (None or empty: all), deduplicated, in :data:`SCHEME_IDS` order.

    Raises
    ------
    ConfigError
        For an unknown id, with a close match suggested.
    """
    if ids is None:
        return list(SCHEME_IDS)
    wanted = [i.strip() for i in ids if i.strip()]
    if not wanted:
        return list(SCHEME_IDS)
    for i in wanted:
        if i not in _LOCATIONS:
            raise ConfigError(_unknown(i))
    return [i for i in SCHEME_IDS if i in wanted]


def run_scheme(scheme_id: str, session: Session, models: pa.Table, config: Any) -> pa.Table:
    """Run one scheme and check its table against the contract.

    Raises
    ------
    ConfigError
        Unknown scheme id.
    RuntimeError
        The scheme returned a table that breaks the contract (a bug, not a user error).
    """
    table = SCHEMES[scheme_id](session, models, config)
    names = table.column_names
    if tuple(names[: len(SCHEME_COLUMNS)]) != SCHEME_COLUMNS or table.num_rows != models.num_rows:
        raise RuntimeError(
            f"scheme {scheme_id!r} returned columns {names} ({table.num_rows} rows); the contract "
            f"is {list(SCHEME_COLUMNS)} first, {models.num_rows} rows"
        )
    return table
