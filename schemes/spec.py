"""What a control scheme declares about itself, and running a declared scheme on common ground.

A scheme is one :class:`SchemeSpec`: its id, the parameter class of the TOML table it owns, the
shared stages it needs, whether it measures its own solve times, and a ``run(inputs, params)``
that returns the commands (:class:`SchemeOutput`). Everything after the commands — saturation
to the bladder ceiling, the common-ground evaluation and the scheme table — is
:func:`run_spec`'s, the same for every scheme. A new scheme is one module defining a spec and
one line in :data:`schemes.registry.REGISTRY`.

A shared stage (:class:`SharedStage`) is work several schemes read: the VI baseline that
``actual`` and ``actual_enhanced`` both start from is computed once per run by the pipeline and
handed to both in :attr:`SchemeInputs.shared`. The world models (``models.parquet``) are the
one stage every scheme gets, as :attr:`SchemeInputs.models`.

Example
-------
>>> import numpy as np
>>> import pyarrow as pa
>>> from dataclasses import dataclass
>>> from replay.params import Validated, param
>>> @dataclass(frozen=True)
... class HalfParams(Validated):
...     gain: float = param(0.5, "1", "fraction of the chassis pressure asked for", ge=0)
>>> def half(inputs, params):
...     p0 = params.gain * inputs.models.column("chassis_p_lat").to_numpy()
...     return SchemeOutput(pc_left=2e4 + p0, pc_right=np.full(p0.shape, 2e4), p0=p0)
>>> HALF = SchemeSpec("half", HalfParams, half, "half the chassis pressure")
>>> HALF.table, HALF.timed
('half', False)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from importers.schema import Session
from replay.params import Validated
from schemes.evaluation import SCHEME_COLUMNS, finish_scheme
from schemes.models.parameters import BladderParameters, FilterParameters

__all__ = ["SchemeInputs", "SchemeOutput", "SchemeSpec", "SharedStage", "run_spec"]


@dataclass(frozen=True)
class SharedStage:
    """Work computed once per run and shared by the schemes that declare it.

    Attributes
    ----------
    name : str
        Key of the result in :attr:`SchemeInputs.shared`.
    table : str
        The configuration table holding its parameters.
    params : type
        The parameter class of that table (a frozen :class:`replay.params.Validated`).
    compute : callable
        ``compute(session, params, bladder) -> result``.
    notes : callable, optional
        ``notes(rate_hz, params) -> list of str``: what run.json's ``notes`` must say about
        this stage on a session sampled at ``rate_hz`` [Hz].
    """

    name: str
    table: str
    params: type[Validated]
    compute: Callable[[Session, Any, BladderParameters], Any]
    notes: Callable[[float, Any], list[str]] | None = None


@dataclass(frozen=True)
class SchemeInputs:
    """What a scheme's ``run`` reads.

    Attributes
    ----------
    models : pa.Table
        The world models table (:data:`schemes.world_models.MODEL_COLUMNS`).
    bladder : BladderParameters
        The seat's bladders (ceiling, inverse and forward model).
    filters : FilterParameters
        The perception and valve filters.
    shared : mapping
        Result of every shared stage the scheme declared, by stage name.
    session : Session or None
        The canonical session (None where a scheme is run on a models table alone).
    """

    models: pa.Table
    bladder: BladderParameters = field(default_factory=BladderParameters)
    filters: FilterParameters = field(default_factory=FilterParameters)
    shared: Mapping[str, Any] = field(default_factory=dict)
    session: Session | None = None


@dataclass(frozen=True)
class SchemeOutput:
    """The commands of a scheme, before the ceiling and the common-ground evaluation.

    Attributes
    ----------
    pc_left, pc_right : array
        Inner pressures asked of bladders 2 and 5 [Pa], unsaturated.
    p0 : array, optional
        Signed contact pressure the scheme asks for [Pa]; None when it has none (NaN column).
    pc_clipped : bool array, optional
        The scheme's own clipping flags, OR-ed with the ceiling's.
    bladder_valid : bool array, optional
        Validity of the scheme's own bladder inverse, AND-ed with dR < max_delta_r.
    extra : mapping
        Further columns of the scheme table (other bladders [Pa], solve times [s]).
    pc_demand_left, pc_demand_right : array, optional
        What the scheme demanded of bladders 2 and 5 before any limit [Pa], when ``pc_left``,
        ``pc_right`` are already limited by the scheme itself (the VI baseline's own
        saturation); None: ``pc_left``, ``pc_right``. The table's ``pc_cut_trunk_*`` is this
        demand minus the delivered command (the headroom analysis, reports/headroom.py).
    metadata : mapping
        Arrow schema metadata of the scheme table (bytes keys and values).
    """

    pc_left: np.ndarray
    pc_right: np.ndarray
    p0: np.ndarray | None = None
    pc_clipped: np.ndarray | None = None
    bladder_valid: np.ndarray | None = None
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)
    metadata: Mapping[bytes, bytes] = field(default_factory=dict)
    pc_demand_left: np.ndarray | None = None
    pc_demand_right: np.ndarray | None = None


@dataclass(frozen=True)
class SchemeSpec:
    """The declaration of one control scheme.

    Attributes
    ----------
    id : str
        Scheme id, used for files, Rerun paths, reports.
    params : type
        Parameter class of the scheme's TOML table (a frozen :class:`replay.params.Validated`).
    run : callable
        ``run(inputs: SchemeInputs, params) -> SchemeOutput``.
    doc : str
        One line describing the scheme (the comment of its table in the configuration).
    table : str
        The configuration table the scheme owns; default: its id.
    stages : tuple of SharedStage
        Shared stages the scheme reads from :attr:`SchemeInputs.shared`.
    solve_budget_s : callable, optional
        For a scheme that measures its own solve times (an MPC): ``solve_budget_s(params)``
        is the deadline of one solve [s]. Such a scheme runs alone, so that other threads do
        not inflate its timings, and run.json's summary counts its missed deadlines.
    preset : callable, optional
        ``preset(name) -> params``: the named base the other keys of the table override, when
        the table has a ``preset`` key.
    """

    id: str
    params: type[Validated]
    run: Callable[[SchemeInputs, Any], SchemeOutput]
    doc: str
    table: str = ""
    stages: tuple[SharedStage, ...] = ()
    solve_budget_s: Callable[[Any], float] | None = None
    preset: Callable[[str], Any] | None = None

    def __post_init__(self) -> None:
        if not self.table:
            object.__setattr__(self, "table", self.id)

    @property
    def timed(self) -> bool:
        """True for a scheme that measures its own solve times (it runs alone)."""
        return self.solve_budget_s is not None


def run_spec(spec: SchemeSpec, inputs: SchemeInputs, params: Any) -> pa.Table:
    """Run a declared scheme and build its scheme table on common ground.

    Parameters
    ----------
    spec : SchemeSpec
        The scheme.
    inputs : SchemeInputs
        Its inputs; ``inputs.shared`` must hold every stage of ``spec.stages``.
    params : object
        An instance of ``spec.params``.

    Returns
    -------
    pa.Table
        The scheme table (``schemes.evaluation.SCHEME_COLUMNS`` first, then the extra
        columns), with the scheme's schema metadata.

    Raises
    ------
    TypeError
        ``params`` is not an instance of ``spec.params`` (a bug, not a user error).
    RuntimeError
        A declared shared stage is missing, or the table breaks the contract.
    """
    if not isinstance(params, spec.params):
        raise TypeError(
            f"scheme {spec.id!r} takes {spec.params.__name__}, got {type(params).__name__}"
        )
    missing = [s.name for s in spec.stages if s.name not in inputs.shared]
    if missing:
        raise RuntimeError(f"scheme {spec.id!r}: shared stage(s) {missing} were not computed")
    out = spec.run(inputs, params)
    table = finish_scheme(
        inputs.models,
        bladder=inputs.bladder,
        filters=inputs.filters,
        pc_left=out.pc_left,
        pc_right=out.pc_right,
        p0=out.p0,
        pc_clipped=out.pc_clipped,
        bladder_valid=out.bladder_valid,
        extra=out.extra,
        pc_demand_left=out.pc_demand_left,
        pc_demand_right=out.pc_demand_right,
    )
    if out.metadata:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **out.metadata})
    names = table.column_names
    n = inputs.models.num_rows
    if tuple(names[: len(SCHEME_COLUMNS)]) != SCHEME_COLUMNS or table.num_rows != n:
        raise RuntimeError(
            f"scheme {spec.id!r} returned columns {names} ({table.num_rows} rows); the contract "
            f"is {list(SCHEME_COLUMNS)} first, {n} rows"
        )
    return table
