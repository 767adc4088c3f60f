"""Tuning a scheme's parameters over a fleet of sessions, with held-out sessions to show overfitting.

``asreplay tune SESSIONS... --scheme ID --params TABLE.KEY,... --out DIR`` minimises an
objective (a metric of :data:`replay.sweep.METRIC_COLUMNS`, averaged over the tuning sessions)
with scipy's differential evolution (:func:`scipy.optimize.differential_evolution`): a
derivative-free global optimiser from a well-kept library asreplay already depends on. It runs
vectorized: each generation's whole population is handed over at once, and becomes one batch of
dask tasks (a point on a session each), so a generation runs in parallel on the cluster. Its
seeded generator makes a tuning run repeatable, which also makes it resumable: started again
with the same arguments it asks for the same points, and the finished tasks are found in
``DIR/points`` (see :mod:`replay.sweep`).

Constraints (``time_saturated_s <= 0.5``) are checked on the worst tuning session; a point that
breaks one scores its objective plus a penalty of 1000 × (1 + the relative violation) ×
|objective|, so a feasible point beats any infeasible one of similar objective.

Bounds come from each parameter's declared range (both ends declared) or from the command line
(``actual.trunk_gain=0.5:2.5``). Writes ``DIR/trials.parquet`` (the columns of sweep.parquet
plus ``split``: tune or holdout), ``DIR/best.toml`` (a configuration ``asreplay run --config``
takes as it is), ``DIR/tune.json`` and ``DIR/report.html``; the objective of the best point and
of the base configuration on the tuning and, separately, on the held-out sessions.
"""

from __future__ import annotations

import datetime as _dt
import math
import operator
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from replay.cluster import open_client
from replay.config import RunConfig, config_hash, config_to_dict, default_config_toml
from replay.errors import ConfigError
from replay.param_space import apply_point, parameter_space, spec_of
from replay.progress import Progress, ensure
from replay.results import atomic_file
from replay.sweep import (
    BASE_POINT,
    METRIC_COLUMNS,
    SessionRef,
    Task,
    _done_path,
    _write_json,
    _write_parquet,
    aggregate,
    assemble,
    check_out_dir,
    import_sessions,
    make_tasks,
    pareto_table,
    run_tasks,
    turn_tables,
)
from reports.html_blocks import escape
from reports.sweep_html import write_sweep_report
from schemes.registry import resolve_scheme_ids

__all__ = [
    "Constraint",
    "TuneOutcome",
    "TuneParam",
    "parse_constraint",
    "parse_tune_params",
    "run_tune",
]

_NUMERIC_METRICS = tuple(k for k in METRIC_COLUMNS if k != "worst_turn")
_OPS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le,
    "<": operator.lt,
    ">=": operator.ge,
    ">": operator.gt,
}
PENALTY = 1000.0


@dataclass(frozen=True)
class TuneParam:
    """A tuned parameter and its search range [lower, upper] (in the parameter's unit)."""

    name: str
    lower: float
    upper: float
    integer: bool = False


@dataclass(frozen=True)
class Constraint:
    """``metric op limit``, checked on the worst tuning session."""

    metric: str
    op: str
    limit: float

    def violation(self, value: float) -> float:
        """0 when met, else how far off relative to the limit (NaN counts as broken)."""
        if not math.isfinite(value):
            return 1.0
        if _OPS[self.op](value, self.limit):
            return 0.0
        return abs(value - self.limit) / max(abs(self.limit), 1e-12) + 1e-12

    def worst(self, values: Sequence[float]) -> float:
        """The session value that decides: the largest for an upper limit, else the smallest."""
        arr = np.asarray(values, dtype=np.float64)
        if arr.size == 0 or not np.all(np.isfinite(arr)):
            return math.nan
        return float(arr.max() if self.op in ("<=", "<") else arr.min())

    def __str__(self) -> str:
        return f"{self.metric} {self.op} {self.limit:g}"


def _metric(name: str, what: str) -> str:
    if name not in _NUMERIC_METRICS:
        raise ConfigError(f"{what} {name!r} is not a metric; one of: {', '.join(_NUMERIC_METRICS)}")
    return name


def parse_constraint(text: str) -> Constraint:
    """``"time_saturated_s <= 0.5"`` -> :class:`Constraint` (ConfigError when malformed).

    Parameters
    ----------
    text : str
        ``METRIC <= VALUE`` (or ``<``, ``>=``, ``>``), the metric a column of the sweep
        metrics.

    Returns
    -------
    Constraint
        The metric, the comparison and the bound [the metric's unit].
    """
    m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|<|>)\s*([-+0-9.eE]+)\s*", text)
    if not m:
        raise ConfigError(
            f"--constraint {text!r}: write METRIC <= VALUE (or <, >=, >), e.g. "
            "'time_saturated_s <= 0.5'"
        )
    try:
        limit = float(m.group(3))
    except ValueError:
        raise ConfigError(f"--constraint {text!r}: {m.group(3)!r} is not a number") from None
    if not math.isfinite(limit):
        raise ConfigError(f"--constraint {text!r}: the limit must be finite")
    return Constraint(_metric(m.group(1), f"--constraint {text!r}:"), m.group(2), limit)


def parse_tune_params(text: str, base: RunConfig) -> list[TuneParam]:
    """``"actual.trunk_gain=0.5:2.5,filters.tau_lp"`` -> checked :class:`TuneParam` list.

    Parameters
    ----------
    text : str
        Comma-separated ``table.key`` or ``table.key=LOW:HIGH`` [the parameter's unit].
    base : RunConfig
        The configuration whose declarations give the bounds left out and check the rest.

    Returns
    -------
    list of TuneParam
        In the order given.

    Raises
    ------
    ConfigError
        An unknown ``[table].key``, a non-numeric one, no bounds (neither given nor declared on
        both sides), or a bound outside the declared range.
    """
    space = parameter_space(base)
    out: list[TuneParam] = []
    for item in [s.strip() for s in text.split(",") if s.strip()]:
        name, _, rng = item.partition("=")
        name = name.strip()
        spec = spec_of(name, space, "--params")
        table, _, key = name.rpartition(".")
        where = f"[{table}].{key}"
        if spec.kind not in ("float", "int"):
            raise ConfigError(f"--params: {where} is not numeric ({spec.kind}); sweep it instead")
        if rng:
            lo_s, sep, hi_s = rng.partition(":")
            try:
                lo, hi = float(lo_s), float(hi_s)
            except ValueError:
                lo = hi = math.nan
            if not sep or not (math.isfinite(lo) and math.isfinite(hi)):
                raise ConfigError(f"--params: {where}={rng}: write LOW:HIGH, e.g. {name}=0.5:2")
        elif spec.bounded:
            lo, hi = float(spec.lower), float(spec.upper)  # type: ignore[arg-type]
            # an open declared bound (gt/lt) cannot itself be tried: step inside it
            span = hi - lo
            lo = lo + 1e-9 * span if spec.lower_open else lo
            hi = hi - 1e-9 * span if spec.upper_open else hi
        else:
            raise ConfigError(
                f"--params: {where} declares the range {spec.describe_range()}, not both ends: "
                f"give them, e.g. {name}=LOW:HIGH"
            )
        if not hi > lo:
            raise ConfigError(f"--params: {where}: the upper bound {hi:g} must be above {lo:g}")
        for end in (lo, hi):
            apply_point(base, {name: int(round(end)) if spec.kind == "int" else end}, "--params")
        if any(p.name == name for p in out):
            raise ConfigError(f"--params: {where} is given twice")
        out.append(TuneParam(name, lo, hi, spec.kind == "int"))
    if not out:
        raise ConfigError("--params names no parameter (TABLE.KEY,... e.g. actual.trunk_gain)")
    return out


@dataclass
class TuneOutcome:
    """What a tuning run found."""

    out_dir: Path
    scheme: str
    objective: str
    best_point: int
    best_values: dict[str, Any]
    tune_best: float
    tune_base: float
    holdout_best: float | None
    holdout_base: float | None
    feasible: bool
    trials: int
    computed: int
    reused: int
    failed: dict[str, str] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return 1 if (self.failed or not self.feasible) else 0

    def render(self) -> str:
        def f(v: float | None) -> str:
            return "-" if v is None or not math.isfinite(v) else f"{v:.6g}"

        vals = ", ".join(f"{k} = {v:.6g}" for k, v in self.best_values.items())
        lines = [
            f"tune {self.scheme}: {self.trials} trial(s) ({self.computed} task(s) computed, "
            f"{self.reused} reused, {len(self.failed)} failed); best point {self.best_point}: {vals}"
            + ("" if self.feasible else " (NO point met the constraints)"),
            f"{self.objective}: tuning sessions {f(self.tune_best)} (base {f(self.tune_base)})",
        ]
        if self.holdout_best is not None:
            lines.append(
                f"{self.objective}: held-out sessions {f(self.holdout_best)} "
                f"(base {f(self.holdout_base)})"
            )
        lines.append(f"wrote {self.out_dir / 'best.toml'} (asreplay run --config it)")
        return "\n".join(lines)


def _values_of(params: Sequence[TuneParam], x: np.ndarray) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for p, v in zip(params, x, strict=True):
        v = float(np.clip(v, p.lower, p.upper))
        out[p.name] = int(round(v)) if p.integer else v
    return out


def _session_values(out_dir: Path, tasks: Sequence[Task], scheme: str, metric: str) -> list[float]:
    vals = []
    for t in tasks:
        path = _done_path(out_dir, t.key)
        if not path.is_file():
            vals.append(math.nan)
            continue
        rows = [r for r in pq.read_table(path).to_pylist() if r["scheme"] == scheme]
        v = rows[0][metric] if rows else None
        vals.append(math.nan if v is None else float(v))
    return vals


def run_tune(
    sessions: Sequence[Path],
    scheme: str,
    params: str | Sequence[TuneParam],
    out_dir: Path,
    *,
    objective: str = "rms_error_pa",
    constraints: Sequence[str | Constraint] = (),
    holdout: Sequence[Path] = (),
    budget: int = 60,
    popsize: int = 8,
    seed: int = 0,
    config: RunConfig | None = None,
    mapping: str | None = None,
    cluster: str = "local",
    workers: int | None = None,
    report: bool = True,
    progress: Progress | None = None,
) -> TuneOutcome:
    """``asreplay tune``: differential evolution over ``params`` for ``scheme``.

    Parameters
    ----------
    sessions : paths
        Tuning sessions (the objective is their mean).
    scheme : str
        The scheme whose parameters are tuned (only it is run).
    params : str or TuneParam list
        ``"table.key[=LOW:HIGH],..."``.
    out_dir : Path
        The tuning folder: ``points/``, trials.parquet, best.toml and the report; points
        already computed there are reused (content-addressed tasks).
    objective : str
        A metric column, minimised.
    constraints : strings or Constraint
        ``"METRIC <= VALUE"``, on the worst tuning session.
    holdout : paths
        Sessions not tuned on; the best point and the base are evaluated on them at the end.
    budget : int
        At most this many points (each on every tuning session): the population
        (``popsize`` × parameters) times the generations.
    popsize : int
        Population size per tuned parameter (scipy's ``differential_evolution`` ``popsize``).
    seed : int
        Seeds the optimiser: the same seed and arguments, the same trials.
    config : RunConfig, optional
        Base configuration (default: the defaults).
    mapping : str, optional
        Channel mapping (preset or TOML file) for every session.
    cluster : str
        ``"local"`` or a scheduler address (:func:`replay.cluster.open_client`).
    workers : int, optional
        Local worker processes (default: the usable cores).
    report : bool
        Write ``report.html``.
    progress : Progress, optional
        Receives the import and one stage per generation.

    Raises
    ------
    ConfigError
        Bad parameter, objective, constraint or budget; a held-out session that is also a
        tuning session.
    """
    from scipy.optimize import differential_evolution

    base = config if config is not None else RunConfig()
    ids = resolve_scheme_ids([scheme])
    tparams = parse_tune_params(params, base) if isinstance(params, str) else list(params)
    objective = _metric(objective, "--objective")
    cons = [c if isinstance(c, Constraint) else parse_constraint(c) for c in constraints]
    pop = max(popsize, 5) * len(tparams)
    if budget < 2 * pop:
        raise ConfigError(
            f"--budget {budget} is below two generations of the population ({pop} points: "
            f"{max(popsize, 5)} per parameter); give at least {2 * pop}"
        )
    maxiter = budget // pop - 1
    out_dir = Path(out_dir)
    check_out_dir(out_dir, "tune.json")
    prog = ensure(progress)
    refs, loaded = import_sessions(sessions, base, mapping, progress)
    hold_refs: list[SessionRef] = []
    if holdout:
        hold_refs, more = import_sessions(holdout, base, mapping, progress)
        tuned = {r.sha256: r.path for r in refs}
        for r in hold_refs:
            if r.sha256 in tuned:
                raise ConfigError(
                    f"--holdout {r.path} is the same session as {tuned[r.sha256]} (SHA-256 "
                    "equal): a held-out session must not be tuned on"
                )
        loaded.update(more)
    all_tasks: list[Task] = []
    trial_scores: list[tuple[float, int, dict[str, Any], bool]] = []
    counts = {"computed": 0, "reused": 0}
    failed: dict[str, str] = {}
    t0 = time.perf_counter()

    with open_client(cluster, workers) as client:
        scattered: dict[str, Any] = {}  # each session sent to the workers once, not per generation

        def run(batch: list[Task], label: str) -> None:
            stats = run_tasks(
                client, batch, loaded, ids, out_dir, progress, label=label, scattered=scattered
            )
            counts["computed"] += stats.computed
            counts["reused"] += stats.reused
            failed.update(stats.failed)

        def func(x: np.ndarray) -> np.ndarray:
            cols = x.T if x.ndim == 2 else x[None, :]
            first = len(trial_scores)
            points = [_values_of(tparams, c) for c in cols]
            configs = [apply_point(base, p, "--params") for p in points]
            batch = make_tasks(points, configs, refs, ids, first_point=first)
            all_tasks.extend(batch)
            run(batch, f"tune generation ({first}..{first + len(points) - 1})")
            scores = []
            for i, point in enumerate(points):
                mine = [t for t in batch if t.point == first + i]
                obj = float(np.mean(_session_values(out_dir, mine, scheme, objective)))
                violation = sum(
                    c.violation(c.worst(_session_values(out_dir, mine, scheme, c.metric)))
                    for c in cons
                )
                if not math.isfinite(obj):
                    score = math.inf
                elif violation > 0:
                    score = obj + PENALTY * (1.0 + violation) * max(abs(obj), 1e-12)
                else:
                    score = obj
                trial_scores.append(
                    (score, first + i, point, violation == 0 and math.isfinite(obj))
                )
                scores.append(score if math.isfinite(score) else 1e300)
            return np.asarray(scores)

        result = differential_evolution(
            func,
            bounds=[(p.lower, p.upper) for p in tparams],
            maxiter=maxiter,
            popsize=max(popsize, 5),
            polish=False,
            vectorized=True,
            updating="deferred",
            init="latinhypercube",
            rng=np.random.default_rng(seed),
        )
        best_score, best_point, best_values, feasible = min(
            trial_scores, key=lambda s: (s[0], s[1])
        )
        best_cfg = apply_point(base, best_values, "--params")
        final = make_tasks([{}], [base], refs, ids, first_point=BASE_POINT)
        if hold_refs:
            final += make_tasks(
                [best_values], [best_cfg], hold_refs, ids, first_point=best_point, split="holdout"
            )
            final += make_tasks(
                [{}], [base], hold_refs, ids, first_point=BASE_POINT, split="holdout"
            )
        run(final, "tune: base and held-out sessions")
        all_tasks.extend(final)

    names = [p.name for p in tparams]
    table = assemble(all_tasks, out_dir, names, ids, with_split=True)
    _write_parquet(table, out_dir / "trials.parquet")

    def mean_over(point: int, split: str) -> float:
        tasks = [t for t in all_tasks if t.point == point and t.split == split]
        return (
            float(np.mean(_session_values(out_dir, tasks, scheme, objective)))
            if tasks
            else math.nan
        )

    tune_best, tune_base = mean_over(best_point, "tune"), mean_over(BASE_POINT, "tune")
    hold_best = mean_over(best_point, "holdout") if hold_refs else None
    hold_base = mean_over(BASE_POINT, "holdout") if hold_refs else None
    header = [
        f"# asreplay tune: {scheme}, {objective} minimised over {len(refs)} session(s)",
        f"# best point {best_point}: " + ", ".join(f"{k} = {v!r}" for k, v in best_values.items()),
        f"# {objective}: tuning {tune_best:.6g} (base {tune_base:.6g})"
        + (f"; held-out {hold_best:.6g} (base {hold_base:.6g})" if hold_refs else ""),
    ]
    if cons:
        header.append(
            "# constraints: " + "; ".join(map(str, cons)) + ("" if feasible else " (NOT met)")
        )
    text = "\n".join(header) + "\n" + default_config_toml(best_cfg)
    with atomic_file(out_dir / "best.toml") as tmp:
        tmp.write_text(text, encoding="utf-8")
    _write_json(
        {
            "command": "tune",
            "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "scheme": scheme,
            "objective": objective,
            "constraints": [str(c) for c in cons],
            "params": [asdict(p) for p in tparams],
            "budget": budget,
            "popsize": max(popsize, 5),
            "seed": seed,
            "optimiser": {
                "method": "scipy.optimize.differential_evolution (vectorized, deferred updating)",
                "message": str(result.message),
                "calls": int(result.nfev),
                "generations": int(result.nit),
                "trials": len(trial_scores),
            },
            "sessions": [asdict(r) for r in refs],
            "holdout": [asdict(r) for r in hold_refs],
            "base_config": config_to_dict(base),
            "base_config_hash": config_hash(base),
            "best": {
                "point": best_point,
                "values": best_values,
                "score": best_score,
                "feasible": feasible,
                "config_hash": config_hash(best_cfg),
            },
            "objective_values": {
                "tune_best": tune_best,
                "tune_base": tune_base,
                "holdout_best": hold_best,
                "holdout_base": hold_base,
            },
            "tasks": {**counts, "failed": failed},
            "timings_s": {"total": round(time.perf_counter() - t0, 6)},
        },
        out_dir / "tune.json",
    )
    if report:
        tune_rows = table.filter(table.column("split").to_numpy(zero_copy_only=False) == "tune")
        agg = aggregate(tune_rows, names)

        pareto = pareto_table(agg, names)
        _write_parquet(pareto, out_dir / "pareto.parquet")
        keys = [
            t.key for t in all_tasks if t.split == "tune" and t.point in (BASE_POINT, best_point)
        ]
        extra = _holdout_html(objective, tune_best, tune_base, hold_best, hold_base)
        write_sweep_report(
            out_dir / "report.html",
            table=tune_rows,
            aggregated=agg,
            pareto=pareto,
            params=names,
            tasks=[t for t in all_tasks if t.split == "tune"],
            turns=turn_tables(out_dir, keys),
            title=f"asreplay tune: {scheme}, {len(trial_scores)} trials",
            extra=extra,
        )
    prog.notice(f"tune: differential evolution: {result.message}")
    return TuneOutcome(
        out_dir=out_dir,
        scheme=scheme,
        objective=objective,
        best_point=best_point,
        best_values=best_values,
        tune_best=tune_best,
        tune_base=tune_base,
        holdout_best=hold_best,
        holdout_base=hold_base,
        feasible=feasible,
        trials=len(trial_scores),
        computed=counts["computed"],
        reused=counts["reused"],
        failed=failed,
    )


def _holdout_html(
    objective: str,
    tune_best: float,
    tune_base: float,
    hold_best: float | None,
    hold_base: float | None,
) -> str:

    def f(v: float | None) -> str:
        return "–" if v is None or not math.isfinite(v) else f"{v:.6g}"

    rows = [
        f"<tr><td class='l'>tuning sessions</td><td>{f(tune_base)}</td><td>{f(tune_best)}</td></tr>",
    ]
    if hold_best is not None:
        rows.append(
            f"<tr><td class='l'>held-out sessions</td><td>{f(hold_base)}</td><td>{f(hold_best)}</td></tr>"
        )
    return (
        f"<h3 id='holdout'>{escape(objective)}: tuning against held-out sessions</h3>"
        "<table class='rt' id='holdout-table'><thead><tr><th class='l'></th><th>base</th>"
        f"<th>best</th></tr></thead><tbody>{''.join(rows)}</tbody></table>"
        "<p class='note'>A best point much better on the tuning sessions than on the held-out "
        "ones fits the sessions it was tuned on, not the seat.</p>"
    )
