"""Scheme ``model_mpc``: model-based MPC tracking the perceived chassis pressure (thesis 3.3, 3.21).

The MPC chooses the contact pressure ``p0(t)`` so that the perceived total pressure on the
platform, ``W_hp (p'_cu + W_lp p0)``, tracks the perceived chassis pressure ``W_hp p'_ch``
(docs/MODEL.md, "Model-based MPC (3.3, 3.21)"). ``p'_ch``, ``p'_cu`` are the extended trunk model's
pressures (3.9, 3.10) of each world, computed once (the trunk states do not depend on the
bladders in 3.21), so what is left is a linear-quadratic problem over the actuator and filter
states, solved as one QP per control step over a receding horizon. The prediction model, its
exact ZOH discretization and the condensed QP are documented in :mod:`schemes.qp`.

Defaults are the public MATMPC set-up of this MPC: T = 5 ms, N = 60 steps (0.3 s), decision
variable ``dp0/dt`` with ``p0`` a state, cost ``100 e^2 + 0.1 p0^2`` [Pa], no bounds, the
reference held constant over the horizon (``preview = "hold"``, causal) or previewed from the
log (``"log"``; past the end of the log the last sample is held).

Solvers (chosen by measurement, ``benchmarks/mpc.md``):

* no bounds: the optimum is the linear time-invariant law ``delta = -K x + L rho``; its first
  row is precomputed once and the receding-horizon loop runs compiled (numba), 10-50 ns a
  step;
* bounds (``auto``): the same loop computes the whole unconstrained plan and checks it against
  the bounds (a convex QP whose unconstrained minimizer is feasible is solved); where a bound
  would be violated, a compiled active-set method takes over, warm-started from the previous
  step's working set with the Cholesky factor of its Gram matrix kept across steps, and
  accepts its answer only with the KKT conditions verified; a step it cannot certify goes to
  DAQP (dual active set, workspace reused, warm-started), whose active set seeds the next
  steps;
* ``daqp`` / ``osqp``: that solver on every step (comparison, validation).

Between control steps ``p0`` ramps linearly (the rate is held, ZOH on ``dp0/dt``), which gives
the log-rate output exactly, and so does ``p0_hat = W_lp p0`` (3.19, solved in closed form
within each step). ``p0_hat`` goes to the bladder inverse (2.34-2.35) with the compenetration
of the cueing trunk displacement (2.28-2.29): the positive part of the signed pressure to the
left bladder (2), the magnitude of the negative part to the right one (5); inner pressures are
saturated to ``[0, ceiling]`` with ``pc_clipped`` where the MPC asked for more.

Per-step solve times are measured (cycle counter inside the compiled loop, calibrated against
``time.perf_counter_ns``; ``perf_counter_ns`` around each call of a QP solver) and summarized
(median, p99, max, steps over the 5 ms deadline) in :class:`MpcSolveStats`, in the scheme
table's ``solve_time_s`` column and its schema metadata key ``mpc_solve_stats`` (JSON).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from replay.errors import ConfigError, ModelInputError
from replay.params import Validated, param
from schemes.evaluation import inner_pressures
from schemes.models._validate import as_float_array, check_same_length, check_time
from schemes.models.adapters import BladderModel
from schemes.models.filters import tactile_highpass
from schemes.models.parameters import BladderParameters, FilterParameters
from schemes.qp import CondensedQP, DaqpSolver, OsqpSolver, QpBounds, condense, mpc_model
from schemes.spec import SchemeInputs, SchemeOutput, SchemeSpec

__all__ = [
    "MODEL_MPC",
    "SOLVE_STATS_KEY",
    "MpcConfig",
    "MpcResult",
    "MpcSolveStats",
    "bladder_p0_limit",
    "mpc_bounds",
    "run_model_mpc",
    "solve_mpc",
]

SOLVE_STATS_KEY = b"mpc_solve_stats"
"""Arrow schema metadata key of the scheme table holding :class:`MpcSolveStats` as JSON."""


@dataclass(frozen=True)
class MpcConfig(Validated):
    """Settings of the model-based MPC (3.3, 3.21); defaults of the public MATMPC set-up."""

    sample_time_s: float = param(0.005, "s", "control sample time T", gt=0, le=1.0)
    horizon: int = param(60, "steps", "prediction horizon N (60 x 5 ms = 0.3 s)", ge=1, le=2000)
    weight_error: float = param(
        100.0, "1", "weight on the perceived error squared (cost in Pa^2)", gt=0
    )
    weight_p0: float = param(0.1, "1", "weight on the contact pressure p0 squared", ge=0)
    weight_rate: float = param(
        0.0, "s^2", "weight on (dp0/dt)^2; 0 is well-posed (see schemes.qp)", ge=0
    )
    preview: str = param(
        "hold",
        "",
        "reference over the horizon: hold (held at its current value, causal) or log "
        "(the log's future)",
        choices=("hold", "log"),
    )
    p0_bounds: str | tuple[float, float] = param(
        "none",
        "Pa",
        "bounds on p0: none, bladder (+-what the bladder delivers at its ceiling, eps = 0) "
        "or [min, max] with min <= 0 <= max",
    )
    rate_max: float | None = param(None, "Pa/s", "bound on |dp0/dt| (unset: none)", gt=0)
    solver: str = param(
        "auto",
        "",
        "QP solver: auto (closed form; where a bound is active a compiled active-set method, "
        "DAQP when it cannot certify the optimum), closed_form (no bounds only), daqp or osqp "
        "(that solver on every step)",
        choices=("auto", "closed_form", "daqp", "osqp"),
    )
    bladder_input: str = param(
        "lagged",
        "",
        "contact pressure given to the bladder inverse: lagged (W_lp p0, docs/MODEL.md) or "
        "command (p0 itself, leaving the valve lag to the hardware)",
        choices=("lagged", "command"),
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        b = self.p0_bounds
        if isinstance(b, str):
            if b not in ("none", "bladder"):
                raise ConfigError(
                    f"p0_bounds = {b!r} is not one of 'none', 'bladder' or a [min, max] pair [Pa]"
                )
        else:
            try:
                lo, hi = (float(v) for v in b)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"p0_bounds = {b!r} must be 'none', 'bladder' or a [min, max] pair [Pa]"
                ) from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= 0.0 <= hi and lo < hi):
                raise ConfigError(
                    f"p0_bounds = {b!r} must satisfy min <= 0 <= max, min < max, finite [Pa] "
                    "(p0 starts at 0)"
                )
            object.__setattr__(self, "p0_bounds", (lo, hi))
        if self.solver == "closed_form" and (self.p0_bounds != "none" or self.rate_max is not None):
            raise ConfigError(
                "solver = 'closed_form' ignores bounds; with p0_bounds or rate_max set use "
                "'auto', 'daqp' or 'osqp'"
            )


@dataclass(frozen=True)
class MpcSolveStats:
    """Distribution of the per-step solve times of one MPC run [s]."""

    solver: str
    steps: int
    qp_steps: int
    """Steps handed to DAQP or OSQP (the others: closed form or the compiled active set)."""
    deadline_s: float
    median_s: float
    p99_s: float
    max_s: float
    mean_s: float
    total_s: float
    missed_deadlines: int
    """Steps whose solve took longer than the control sample time."""
    timer: str
    """How the times were measured (cycle counter or perf_counter_ns)."""
    qp_iterations_median: float = math.nan
    """Median solver iterations over the QP steps (DAQP active-set changes, OSQP ADMM steps)."""
    qp_iterations_max: int = 0
    active_set_steps: int = 0
    """Steps solved by the compiled active-set method (KKT-certified) instead of DAQP."""

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str | bytes) -> MpcSolveStats:
        return cls(**json.loads(text))


@dataclass(frozen=True)
class MpcResult:
    """Output of :func:`solve_mpc`."""

    t: np.ndarray
    """Log time [s]."""
    p0: np.ndarray
    """Contact pressure commanded by the MPC at the log rate [Pa] (linear between steps)."""
    p0_lagged: np.ndarray
    """``W_lp p0`` at the log rate [Pa] (3.19), exact for the ramps of p0."""
    reference: np.ndarray
    """``r = W_hp (p'_ch - p'_cu)`` at the log rate [Pa] (3.17)."""
    t_control: np.ndarray
    """Control instants ``t[0] + k T``, k = 0..K [s]."""
    states: np.ndarray
    """(K+1, 3) model state ``[p0, p0_hat, s]`` at the control instants [Pa]."""
    rate: np.ndarray
    """(K,) applied ``dp0/dt`` per step [Pa/s]."""
    reference_control: np.ndarray
    """(K+1,) reference r at the control instants [Pa]."""
    solve_time_s: np.ndarray
    """(K,) solve time of each step [s]."""
    qp_step: np.ndarray
    """(K,) bool, the step went to the QP solver."""
    stats: MpcSolveStats
    bounds: QpBounds
    """The bounds used (p0 [Pa], increment per step [Pa])."""

    @property
    def perceived_model(self) -> np.ndarray:
        """Perceived seat contribution ``W_hp p0_hat = p0_hat - s`` at the control instants [Pa]."""
        return np.asarray(self.states[:, 1] - self.states[:, 2])


# ---------------------------------------------------------------------------------- timing


@intrinsic
def _cycles(typingctx: Any) -> Any:
    """The CPU cycle counter (rdtsc on x86; 0 where the target has none)."""
    sig = types.int64()

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=fnty)
        return builder.call(fn, [])

    return sig, codegen


@numba.njit(cache=True)
def _read_cycles() -> int:
    return _cycles()  # type: ignore[call-arg]


@functools.cache
def _ns_per_cycle() -> float:
    """Nanoseconds per cycle-counter tick, calibrated once against perf_counter_ns (20 ms)."""
    _read_cycles()
    c0, t0 = _read_cycles(), time.perf_counter_ns()
    time.sleep(0.02)
    c1, t1 = _read_cycles(), time.perf_counter_ns()
    return (t1 - t0) / (c1 - c0) if c1 > c0 else math.nan


# ------------------------------------------------------------------------- compiled loop


# Constraints of the bounded step QP as rows ``C delta <= d`` (j = 0..N-1): kind 0
# ``delta_j <= dmax``, 1 ``-delta_j <= dmax``, 2 ``p0_(j+1) <= p0_max``, 3 ``-p0_(j+1) <= -p0_min``
# with ``p0_(j+1) = p0_0 + sum_{i<=j} delta_i``.
_TOL_PRIMAL = 1e-6
"""Constraint violation accepted by the compiled active-set solver [Pa] (DAQP's primal_tol)."""


@numba.njit(cache=True)
def _gram(
    ka: int, ja: int, kb: int, jb: int, Hi: np.ndarray, Hc: np.ndarray, Hcc: np.ndarray
) -> float:
    """``C_a H^-1 C_b'`` from precomputed cumulative sums of H^-1 (no matrix product)."""
    sa = 1.0 if ka % 2 == 0 else -1.0
    sb = 1.0 if kb % 2 == 0 else -1.0
    if ka < 2 and kb < 2:
        v = Hi[ja, jb]
    elif ka >= 2 and kb < 2:
        v = Hc[ja, jb]
    elif ka < 2:
        v = Hc[jb, ja]
    else:
        v = Hcc[ja, jb]
    return sa * sb * v


@numba.njit(cache=True)
def _active_set(
    x: np.ndarray,
    f: np.ndarray,
    p0_lo: float,
    p0_hi: float,
    dmax: float,
    Hi: np.ndarray,
    Hc: np.ndarray,
    Hcc: np.ndarray,
    wk: np.ndarray,
    wj: np.ndarray,
    nw: np.ndarray,
    Lc: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Bounded step QP by an active-set method started from the working set ``wk, wj[:nw[0]]``.

    Each iteration solves the equality-constrained QP of the working set W exactly,
    ``S mu = -(d_W + C_W g)``, ``delta = -g - H^-1 C_W' mu`` (``g = H^-1 f``,
    ``S = C_W H^-1 C_W'`` gathered from cumulative sums of H^-1), drops the most negative
    multiplier or adds the most violated constraint. It returns True only with the KKT
    conditions of the convex QP verified (stationarity by construction, ``mu >= 0``, every
    constraint outside the working set within ``_TOL_PRIMAL`` + 1e-9 of its bound, the
    working-set rows equalities by construction), so ``out`` is then the optimum;
    False (singular S, no progress within the iteration cap) leaves the step to DAQP. The final
    working set is left in ``wk, wj, nw`` for the next step's warm start.
    """
    n = Hi.shape[0]
    # accepted violation: DAQP's 1e-6 Pa plus 1e-9 of the bound (delta = -g - M mu cancels
    # terms ~1e5 times larger than it, leaving ~1e-10 relative round-off on p0)
    tol_d = _TOL_PRIMAL + 1e-9 * (dmax if dmax < 1e30 else 0.0)
    tol_p = _TOL_PRIMAL + 1e-9 * max(min(abs(p0_lo), 1e30), min(abs(p0_hi), 1e30))
    g = Hi @ f
    cg = np.empty(n)
    acc = 0.0
    for i in range(n):
        acc += g[i]
        cg[i] = acc
    rhs = np.empty(n)
    mu = np.empty(n)
    delta = np.empty(n)
    inw = np.zeros((4, n), dtype=np.bool_)
    # rows of the Cholesky factor Lc of S valid for the working set: S depends on W only, so
    # the factor carries over from the previous step while W stays the same
    factored = nw[2]
    for _ in range(4 * n):
        nw[1] += 1  # iteration counter (statistics)
        w = nw[0]
        for a in range(w):
            ka, ja = wk[a], wj[a]
            if ka == 0:
                da, ca = dmax, g[ja]
            elif ka == 1:
                da, ca = dmax, -g[ja]
            elif ka == 2:
                da, ca = p0_hi - x[0], cg[ja]
            else:
                da, ca = x[0] - p0_lo, -cg[ja]
            rhs[a] = -(da + ca)
        # extend the factor by the rows added since the last factorization (O(w^2) each); a
        # non-positive pivot means dependent rows: leave the step to DAQP
        for a in range(factored, w):
            for b in range(a + 1):
                sab = _gram(wk[a], wj[a], wk[b], wj[b], Hi, Hc, Hcc)
                for c in range(b):
                    sab -= Lc[a, c] * Lc[b, c]
                if b < a:
                    Lc[a, b] = sab / Lc[b, b]
                elif sab > 1e-12 * (1.0 + _gram(wk[a], wj[a], wk[a], wj[a], Hi, Hc, Hcc)):
                    Lc[a, a] = np.sqrt(sab)
                else:
                    nw[2] = 0
                    return False
        factored = w
        for a in range(w):  # forward then back substitution
            acc = rhs[a]
            for c in range(a):
                acc -= Lc[a, c] * mu[c]
            mu[a] = acc / Lc[a, a]
        for a in range(w - 1, -1, -1):
            acc = mu[a]
            for c in range(a + 1, w):
                acc -= Lc[c, a] * mu[c]
            mu[a] = acc / Lc[a, a]
        worst, arg = 0.0, -1
        scale = 0.0
        for a in range(w):
            scale = max(scale, abs(mu[a]))
        for a in range(w):
            if mu[a] < worst - 1e-10 * scale:
                worst, arg = mu[a], a
        if arg >= 0:  # drop the most negative multiplier; rows from it on are refactored
            for a in range(arg, w - 1):
                wk[a], wj[a] = wk[a + 1], wj[a + 1]
            nw[0] = w - 1
            factored = arg
            continue
        # delta = -g - sum_a mu_a H^-1 C_a'; column of a rate row j: H^-1[:, j], of a p0 row
        # j: sum_{l<=j} H^-1[:, l] = Hc[j, :]
        for i in range(n):
            delta[i] = -g[i]
        for a in range(w):
            sg = mu[a] if wk[a] % 2 == 0 else -mu[a]
            if wk[a] < 2:
                for i in range(n):
                    delta[i] -= sg * Hi[i, wj[a]]
            else:
                for i in range(n):
                    delta[i] -= sg * Hc[wj[a], i]
        # most violated constraint
        # most violated constraint outside the working set (its rows hold as equalities by
        # construction, to round-off)
        inw[:, :] = False
        for a in range(w):
            inw[wk[a], wj[a]] = True
        wkind, wjj = -1, -1
        worst = 0.0
        p = x[0]
        for i in range(n):
            d = delta[i]
            p += d
            for kd, viol, tol in (
                (0, d - dmax, tol_d),
                (1, -d - dmax, tol_d),
                (2, p - p0_hi, tol_p),
                (3, p0_lo - p, tol_p),
            ):
                if viol > tol and viol - tol > worst and not inw[kd, i]:
                    worst, wkind, wjj = viol - tol, kd, i
        if wkind < 0:
            for i in range(n):
                out[i] = delta[i]
            nw[2] = factored
            return True
        if w >= n:
            nw[2] = factored
            return False
        wk[w], wj[w] = wkind, wjj
        nw[0] = w + 1
    nw[2] = factored
    return False


@numba.njit(cache=True)
def _closed_loop(
    A: np.ndarray,
    B: np.ndarray,
    K: np.ndarray,
    L: np.ndarray,
    lsum: np.ndarray,
    r_c: np.ndarray,
    log_preview: bool,
    k0: int,
    x: np.ndarray,
    check: bool,
    p0_lo: float,
    p0_hi: float,
    dmax: float,
    deltas: np.ndarray,
    states: np.ndarray,
    cycles: np.ndarray,
    path: np.ndarray,
    Fx: np.ndarray,
    Fr: np.ndarray,
    Hi: np.ndarray,
    Hc: np.ndarray,
    Hcc: np.ndarray,
    wk: np.ndarray,
    wj: np.ndarray,
    nw: np.ndarray,
    Lc: np.ndarray,
) -> int:
    """Receding horizon from step k0; returns the first step left to DAQP (or the last + 1).

    ``x`` is the model state at step k0 and is advanced in place. With ``check`` the whole
    unconstrained plan is computed and checked against the bounds: feasible, it is the optimum
    (``path`` 0); otherwise the compiled active-set solver runs from the last working set
    (``path`` 1) and, when it cannot certify an optimum, the step is returned. Without
    ``check`` only the plan's first increment is computed.
    """
    n = L.shape[0]
    nsteps = deltas.shape[0]
    last = r_c.shape[0] - 1
    plan = np.empty(n)
    f = np.empty(n)
    rows = n if check else 1
    for k in range(k0, nsteps):
        c0: int = _cycles()  # type: ignore[call-arg]
        for i in range(rows):
            acc = -(K[i, 0] * x[0] + K[i, 1] * x[1] + K[i, 2] * x[2])
            if log_preview:
                for j in range(n):
                    idx = k + 1 + j
                    if idx > last:
                        idx = last
                    acc += L[i, j] * r_c[idx]
            else:
                acc += lsum[i] * r_c[k]
            plan[i] = acc
        ok = True
        if check:
            # p0 is a pure integrator of the increments (first row of A is [1, 0, 0])
            p = x[0]
            for i in range(n):
                d = plan[i]
                p += d
                if d > dmax or d < -dmax or p > p0_hi or p < p0_lo:
                    ok = False
                    break
        path[k] = 0
        if not ok:
            for i in range(n):
                acc = Fx[i, 0] * x[0] + Fx[i, 1] * x[1] + Fx[i, 2] * x[2]
                for j in range(n):
                    idx = k + 1 + j if log_preview else k
                    if idx > last:
                        idx = last
                    acc += Fr[i, j] * r_c[idx]
                f[i] = acc
            ok = _active_set(x, f, p0_lo, p0_hi, dmax, Hi, Hc, Hcc, wk, wj, nw, Lc, plan)
            path[k] = 1
        c1: int = _cycles()
        cycles[k] = c1 - c0
        if not ok:
            return k
        d = plan[0]
        deltas[k] = d
        x0, x1, x2 = x[0], x[1], x[2]
        for i in range(3):
            x[i] = A[i, 0] * x0 + A[i, 1] * x1 + A[i, 2] * x2 + B[i] * d
            states[k + 1, i] = x[i]
    return nsteps


def _working_set_from_daqp(
    solver: DaqpSolver, delta: np.ndarray, x0: np.ndarray, wk: np.ndarray, wj: np.ndarray
) -> int:
    """Active constraints of DAQP's last solution as (kind, j) rows; returns their number."""
    lam = solver.last_lam
    p = x0[0] + np.cumsum(delta)
    b = solver.bounds
    nw = 0
    for i in np.flatnonzero(lam != 0.0)[: wk.size]:
        if i < solver.ms:  # simple bound on delta_i: the side it sits on
            wk[nw], wj[nw] = (0 if delta[i] > 0 else 1), i
        else:
            j = int(i - solver.ms)
            wk[nw], wj[nw] = (2 if abs(p[j] - b.p0_max) <= abs(p[j] - b.p0_min) else 3), j
        nw += 1
    return nw


# ------------------------------------------------------------------------------- helpers


def bladder_p0_limit(bladder: BladderParameters | None = None) -> float:
    """Largest contact pressure a bladder delivers at its inner-pressure ceiling, eps = 0 [Pa].

    ``dR = (ceiling - offset)/K_bl`` (2.35) into the forward model (2.32) with eps = 0; with the
    defaults (1.5 bar ceiling, 0.2 bar offset) this is ~69.7 kPa.

    Parameters
    ----------
    bladder : BladderParameters, optional
        The bladders (default: the defaults).
    """
    b = bladder or BladderParameters()
    dr = (b.ceiling_pa - b.offset_pa) / b.K_bl
    return float(np.asarray(BladderModel(b).forward(dr, 0.0)))


def mpc_bounds(mpc: MpcConfig, bladder: BladderParameters | None = None) -> QpBounds:
    """The QP bounds of a configuration: p0 [Pa] and the increment per step [Pa].

    Parameters
    ----------
    mpc : MpcConfig
        ``p0_bounds``, ``rate_max`` and ``sample_time_s`` are used.
    bladder : BladderParameters, optional
        For ``p0_bounds = "bladder"`` (:func:`bladder_p0_limit`).
    """
    if mpc.p0_bounds == "none":
        lo, hi = -math.inf, math.inf
    elif mpc.p0_bounds == "bladder":
        hi = bladder_p0_limit(bladder)
        lo = -hi
    else:
        lo, hi = (float(v) for v in mpc.p0_bounds)
    dmax = math.inf if mpc.rate_max is None else float(mpc.rate_max) * mpc.sample_time_s
    return QpBounds(lo, hi, dmax)


@functools.lru_cache(maxsize=16)
def _condensed(
    ts: float, tau_lp: float, tau_hp: float, n: int, we: float, wp: float, wr: float
) -> tuple[np.ndarray, np.ndarray, CondensedQP]:
    A, B = mpc_model(ts, tau_lp, tau_hp)
    return A, B, condense(A, B, n, we, wp, wr, ts)


def _preview(r_c: np.ndarray, k: int, n: int, log: bool) -> np.ndarray | float:
    """The reference over the horizon at step k (a scalar when held)."""
    if not log:
        return float(r_c[k])
    idx = np.minimum(np.arange(k + 1, k + 1 + n), r_c.shape[0] - 1)
    return np.asarray(r_c[idx])


def _stats(
    solver: str,
    times: np.ndarray,
    qp_steps: int,
    deadline: float,
    timer: str,
    iters: np.ndarray,
) -> MpcSolveStats:
    ok = times[np.isfinite(times)]
    if ok.size == 0:
        nan = math.nan
        return MpcSolveStats(
            solver, int(times.size), qp_steps, deadline, nan, nan, nan, nan, nan, 0, timer
        )
    return MpcSolveStats(
        solver=solver,
        steps=int(times.size),
        qp_steps=int(qp_steps),
        deadline_s=float(deadline),
        median_s=float(np.median(ok)),
        p99_s=float(np.percentile(ok, 99)),
        max_s=float(ok.max()),
        mean_s=float(ok.mean()),
        total_s=float(ok.sum()),
        missed_deadlines=int(np.count_nonzero(ok > deadline)),
        timer=timer,
        qp_iterations_median=float(np.median(iters)) if iters.size else math.nan,
        qp_iterations_max=int(iters.max()) if iters.size else 0,
    )


# ----------------------------------------------------------------------------- the solver


def solve_mpc(
    t: Any,
    p_ch: Any,
    p_cu: Any,
    mpc: MpcConfig | None = None,
    filters: FilterParameters | None = None,
    bladder: BladderParameters | None = None,
    *,
    reference: Any = None,
) -> MpcResult:
    """Run the receding-horizon MPC over a log (3.3, 3.21).

    Parameters
    ----------
    t : array_like
        Uniform log time [s].
    p_ch, p_cu : array_like
        Chassis and cueing contact pressures of the extended trunk model, p'_ch and p'_cu
        [Pa] (3.9), same length as ``t``.
    mpc : MpcConfig, optional
        MPC settings (defaults: the MATMPC set-up).
    filters : FilterParameters, optional
        ``tau_lp`` (3.19) and ``tau_hp`` (3.17) of the prediction model, and the discretization
        of the log-rate filters.
    bladder : BladderParameters, optional
        Only for ``p0_bounds = "bladder"`` (the ceiling, offset and forward model).
    reference : array_like, optional
        ``W_hp (p'_ch - p'_cu)`` [Pa] when already known (the models table's
        ``chassis_p_lat_perceived - cueing_p_lat_perceived``, equal by linearity of W_hp);
        computed from ``p_ch`` and ``p_cu`` otherwise.

    Returns
    -------
    MpcResult
        The commanded ``p0`` and ``W_lp p0`` at the log rate, the control-rate trajectory and the
        per-step solve times with their summary.

    Notes
    -----
    The control instants are ``t[0] + k T``; the reference is ``r = W_hp (p'_ch - p'_cu)``
    computed at the log rate with the exact discretization of :mod:`schemes.models.filters` and
    sampled (linearly interpolated) at the control instants. The model state starts at rest
    (p0 = 0, like the filters). Step k solves the QP of :mod:`schemes.qp` from the model state
    ``x_k`` with the preview ``rho_j = r(t_k)`` (hold) or ``r(t_k + jT)`` (log), j = 1..N,
    applies the first increment, and advances the exact discrete model.

    ``hold`` holds the perceived deficit ``r``, which also holds the platform's contribution;
    the MATMPC set-up held the platform's accelerations instead and let its trunk model evolve
    over the horizon. Over 0.3 s the difference is the trunk's response to a held input, which
    a causal controller cannot know better without that model in the QP (it is nonlinear).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0.0, 2.0, 0.001)
    >>> p_ch = 2e4 * np.sin(2 * np.pi * 0.5 * t)  # chassis pressure [Pa]
    >>> res = solve_mpc(t, p_ch, 0.3 * p_ch, MpcConfig(preview="log"))
    >>> res.stats.steps, res.stats.solver
    (400, 'closed_form')
    >>> bool(np.abs(res.reference_control - res.perceived_model).max() < 0.1 * 2e4)
    True
    """
    mpc = mpc or MpcConfig()
    filters = filters or FilterParameters()
    tt = check_time(t)
    ch = as_float_array("p_ch", p_ch)
    cu = as_float_array("p_cu", p_cu)
    check_same_length("t", tt.size, p_ch=ch, p_cu=cu)
    if tt.size < 2:
        raise ModelInputError(f"solve_mpc: t has {tt.size} sample(s); at least 2 are needed")
    ts = float(mpc.sample_time_s)
    disc = filters.discretization
    if reference is None:
        r = np.asarray(tactile_highpass(tt, ch - cu, filters.tau_hp, method=disc), dtype=np.float64)
    else:
        r = as_float_array("reference", reference)
        check_same_length("t", tt.size, reference=r)

    span = float(tt[-1] - tt[0])
    nsteps = max(1, math.ceil(span / ts - 1e-9))
    t_c = tt[0] + ts * np.arange(nsteps + 1)
    r_c = np.interp(t_c, tt, r)

    n = int(mpc.horizon)
    A, B, qp = _condensed(
        ts, filters.tau_lp, filters.tau_hp, n, mpc.weight_error, mpc.weight_p0, mpc.weight_rate
    )
    bounds = mpc_bounds(mpc, bladder)
    bounded = bounds.has_p0 or bounds.has_rate
    solver = mpc.solver
    if solver == "auto":
        solver = "auto(closed_form+active_set+daqp)" if bounded else "closed_form"
    log = mpc.preview == "log"

    deltas = np.zeros(nsteps)
    states = np.zeros((nsteps + 1, 3))
    cycles = np.zeros(nsteps, dtype=np.int64)
    qp_ns = np.zeros(nsteps, dtype=np.int64)
    qp_step = np.zeros(nsteps, dtype=bool)
    iters = np.zeros(nsteps, dtype=np.int64)
    x = np.zeros(3)
    Kc = np.ascontiguousarray(qp.K)
    Lc = np.ascontiguousarray(qp.L)
    lsum = Lc.sum(axis=1)
    cyc_ns = _ns_per_cycle()
    timer = "cycle counter (rdtsc), calibrated to perf_counter_ns"

    path = np.zeros(nsteps, dtype=np.int8)
    if solver in ("closed_form", "auto(closed_form+active_set+daqp)"):
        qsolver = DaqpSolver(qp, bounds) if bounded else None
        Hi = np.ascontiguousarray(np.linalg.inv(qp.H))
        Hc = np.ascontiguousarray(np.cumsum(Hi, axis=0))  # Hc[i, l] = sum_{i'<=i} Hi[i', l]
        Hcc = np.ascontiguousarray(np.cumsum(Hc, axis=1))
        Fx, Fr = np.ascontiguousarray(qp.F_x), np.ascontiguousarray(qp.F_r)
        wk = np.zeros(n, dtype=np.int64)
        wj = np.zeros(n, dtype=np.int64)
        # working-set size, active-set iterations, rows of the factor Lc valid for it
        nw = np.zeros(3, dtype=np.int64)
        s_factor = np.zeros((n, n))
        k = 0
        while k < nsteps:
            k = _closed_loop(
                A, B, Kc, Lc, lsum, r_c, log, k, x, bounded,
                bounds.p0_min, bounds.p0_max, bounds.delta_max,
                deltas, states, cycles, path, Fx, Fr, Hi, Hc, Hcc, wk, wj, nw, s_factor,
            )  # fmt: skip
            if k >= nsteps:
                break
            assert qsolver is not None
            rho = _preview(r_c, k, n, log)
            t0 = time.perf_counter_ns()
            plan, iters[k] = qsolver.solve(x, rho)
            qp_ns[k] = time.perf_counter_ns() - t0
            nw[0] = _working_set_from_daqp(qsolver, plan, x, wk, wj)  # warm start, not timed
            nw[2] = 0  # a new working set: factor S again
            qp_step[k] = True
            path[k] = 2
            deltas[k] = plan[0]
            x = A @ x + B * plan[0]
            states[k + 1] = x
            k += 1
        times = cycles * cyc_ns * 1e-9 + qp_ns * 1e-9
        if qp_step.any():
            timer += "; perf_counter_ns around each DAQP call"
    else:
        qsolver2: DaqpSolver | OsqpSolver = (
            DaqpSolver(qp, bounds)
            if solver == "daqp"
            else OsqpSolver(A, B, n, mpc.weight_error, mpc.weight_p0, mpc.weight_rate, ts, bounds)
        )
        for k in range(nsteps):
            t0 = time.perf_counter_ns()
            rho = _preview(r_c, k, n, log)
            plan, iters[k] = qsolver2.solve(x, rho)
            qp_ns[k] = time.perf_counter_ns() - t0
            deltas[k] = plan[0]
            x = A @ x + B * plan[0]
            states[k + 1] = x
        qp_step[:] = True
        times = qp_ns * 1e-9
        timer = f"perf_counter_ns around each {solver} call (preview and linear term included)"

    stats = _stats(solver, times, int(qp_step.sum()), ts, timer, iters[qp_step])
    stats = dataclasses.replace(stats, active_set_steps=int(np.count_nonzero(path == 1)))
    p0, p0_lag = _log_rate(tt, t_c, states, deltas / ts, filters.tau_lp)
    return MpcResult(
        t=tt,
        p0=p0,
        p0_lagged=p0_lag,
        reference=r,
        t_control=t_c,
        states=states,
        rate=deltas / ts,
        reference_control=r_c,
        solve_time_s=times,
        qp_step=qp_step,
        stats=stats,
        bounds=bounds,
    )


def _log_rate(
    t: np.ndarray, t_c: np.ndarray, states: np.ndarray, rate: np.ndarray, tau_lp: float
) -> tuple[np.ndarray, np.ndarray]:
    """``p0`` and ``p0_hat = W_lp p0`` at the log times, exact within each control step.

    In step k (``t_c[k] <= t < t_c[k+1]``, ``tau = t - t_c[k]``) the rate ``u_k`` is held, so
    ``p0 = p0_k + u_k tau`` and the solution of ``p0_hat' = (p0 - p0_hat)/tau_lp`` (3.19) is
    ``p0_hat = p0 - tau_lp u_k + exp(-tau/tau_lp) (p0_hat_k - p0_k + tau_lp u_k)``.
    """
    ts = float(t_c[1] - t_c[0])
    k = np.clip(np.floor((t - t_c[0]) / ts).astype(np.int64), 0, rate.size - 1)
    tau = t - t_c[k]
    u = rate[k]
    p0 = states[k, 0] + u * tau
    p0_hat = p0 - tau_lp * u + np.exp(-tau / tau_lp) * (states[k, 1] - states[k, 0] + tau_lp * u)
    return p0, p0_hat


def _solve_time_column(t: np.ndarray, res: MpcResult) -> np.ndarray:
    """Per-step solve times on the log sample nearest each control instant, NaN elsewhere."""
    col = np.full(t.shape, np.nan)
    dt = float(t[1] - t[0])
    idx = np.searchsorted(t, res.t_control[:-1] - 0.5 * dt)
    idx = np.clip(idx, 0, t.size - 1)
    # a log slower than the control rate puts several steps on one sample: keep the slowest
    np.fmax.at(col, idx, res.solve_time_s)
    return col


def run_model_mpc(inputs: SchemeInputs, params: MpcConfig) -> SchemeOutput:
    """Scheme ``model_mpc``: the MPC of ``[model_mpc]`` on the models' p'_ch and p'_cu (3.3).

    Parameters
    ----------
    inputs : SchemeInputs
        The models table (``t``, ``chassis_p_lat``, ``cueing_p_lat``, ``cueing_d``, and the
        perceived references when present), the filters and the bladders.
    params : MpcConfig
        The ``[model_mpc]`` table.

    Returns
    -------
    SchemeOutput
        Extra columns ``solve_time_s`` [s] (NaN except on the sample of each control step)
        and ``p0_bladder`` [Pa] (the contact pressure handed to the bladder inverse); schema
        metadata ``mpc_solve_stats`` (JSON of :class:`MpcSolveStats`).
    """
    models = inputs.models
    t = models.column("t").to_numpy()
    names = set(models.column_names)
    reference = None
    if {"chassis_p_lat_perceived", "cueing_p_lat_perceived"} <= names:
        # the models already filtered both worlds with W_hp (same filters, same discretization)
        reference = (
            models.column("chassis_p_lat_perceived").to_numpy()
            - models.column("cueing_p_lat_perceived").to_numpy()
        )
    res = solve_mpc(
        t,
        models.column("chassis_p_lat").to_numpy(),
        models.column("cueing_p_lat").to_numpy(),
        params,
        inputs.filters,
        inputs.bladder,
        reference=reference,
    )
    p0_bl = res.p0_lagged if params.bladder_input == "lagged" else res.p0
    pc_l, pc_r, valid = inner_pressures(p0_bl, models.column("cueing_d").to_numpy(), inputs.bladder)
    return SchemeOutput(
        pc_left=pc_l,
        pc_right=pc_r,
        p0=res.p0,
        bladder_valid=valid,
        extra={"solve_time_s": _solve_time_column(t, res), "p0_bladder": p0_bl},
        metadata={SOLVE_STATS_KEY: res.stats.to_json().encode()},
    )


def _solve_budget_s(params: MpcConfig) -> float:
    """A live seat has one control period per QP: the deadline of one solve [s]."""
    return float(params.sample_time_s)


MODEL_MPC = SchemeSpec(
    id="model_mpc",
    params=MpcConfig,
    run=run_model_mpc,
    doc="model-based MPC (3.3, 3.21)",
    solve_budget_s=_solve_budget_s,
)
"""Declaration of the scheme ``model_mpc`` (it measures its solve times: it runs alone)."""
