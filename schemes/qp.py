"""The linear-quadratic problem of the model-based MPC (thesis 3.3, 3.21) and its QP solvers.

Prediction model
----------------
The trunk states of 3.21 do not depend on the bladders, so the trunk model runs once per world
(``schemes.world_models``) and only the actuator and tactile-filter states are left in the MPC
(docs/MODEL.md, "Model-based MPC"). With ``u = dp0/dt`` the decision variable and

* ``p0``: the contact pressure the MPC commands (a state, as in the MATMPC set-up),
* ``p0_hat = W_lp p0``: the lagged contact pressure on the trunk, ``W_lp = 1/(1 + tau_lp s)``
  (3.19; the p0_hat line of 3.21 written as ``p0_hat' = (p0 - p0_hat)/tau_lp``, docs/MODEL.md),
* ``s``: the low-pass part of the tactile high-pass applied to ``p0_hat``,
  ``W_hp = tau_hp s/(1 + tau_hp s) = 1 - 1/(1 + tau_hp s)`` (3.17), so that the perceived seat
  contribution is ``W_hp p0_hat = p0_hat - s``,

the continuous-time model is::

    d/dt [p0, p0_hat, s] = [[0, 0, 0], [1/tau_lp, -1/tau_lp, 0], [0, 1/tau_hp, -1/tau_hp]] x
                           + [1, 0, 0] u
    z = p0_hat - s = W_hp p0_hat                    (perceived seat pressure, 3.17 + 3.21)

and, by linearity of W_hp, the perceived tracking error of 3.21 is
``e = W_hp p'_ch - W_hp (p'_cu + p0_hat) = r - z`` with the exogenous reference
``r = W_hp (p'_ch - p'_cu)`` computed once from the log. It is discretized exactly at the control
sample time T with a zero-order hold on ``u`` (``p0`` ramps linearly within a step):
``[[Ad, Bd], [0, 1]] = expm([[Ac, Bc], [0, 0]] T)``. For conditioning the QP works with the
per-step increment ``delta = T u`` [Pa] (so ``B = Bd / T``).

Condensed QP (one per control step)
-----------------------------------
Over a horizon of N steps, ``x_j = A^j x_0 + sum_{i<j} A^{j-1-i} B delta_i`` (j = 1..N), and::

    J = sum_{j=1..N} w_e (rho_j - z_j)^2 + w_p p0_j^2  +  sum_{j=0..N-1} w_r (delta_j / T)^2
      = 1/2 delta' H delta + (F_x x_0 + F_r rho)' delta + const

with ``rho_j`` the reference preview (held ``r(t_k)`` or the log's ``r(t_k + j T)``). Bounds:
``p0_min <= p0_j <= p0_max`` (general rows ``Gamma_p delta``) and ``|delta_j| <= T rate_max``
(simple bounds). Without bounds the optimum is the linear time-invariant law
``delta* = -K x_0 + L rho`` (``K = H^-1 F_x``, ``L = -H^-1 F_r``), and the receding-horizon
control applies its first row.

Well-posedness: ``Gamma_p`` is lower-triangular with ones on the diagonal, so ``w_p > 0`` alone
makes H positive definite (``lambda_min >= 2 w_p sigma_min(Gamma_p)^2``); the perceived-error
block ``Gamma_z`` is lower-triangular Toeplitz with a non-zero diagonal (the p0_hat response one
step after a ramp), so even ``w_p = w_r = 0`` is non-singular in exact arithmetic, but badly
conditioned for long horizons. :func:`condense` therefore measures ``cond(H)`` and, only when it
exceeds ``COND_LIMIT``, adds the ridge ``REG_REL * max(diag H)`` to the diagonal (reported in
``CondensedQP.regularization``). At the defaults (T = 5 ms, N = 60, w_e = 100, w_p = 0.1,
w_r = 0) ``cond(H)`` is 2.5e6 and no ridge is added; with ``w_p = w_r = 0`` it is 1.1e10 at
N = 60 (no ridge: Cholesky is still accurate) and passes 1e12 for N of a few hundred, where
the ridge is added. The plans then differ only along H's flat directions (oscillating
increments that barely change the cost); the cost matches an SVD least-squares optimum to
1e-7 of the zero plan's cost (tests).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
import scipy.sparse

from replay.errors import ConfigError

__all__ = [
    "COND_LIMIT",
    "REG_REL",
    "CondensedQP",
    "DaqpSolver",
    "OsqpSolver",
    "QpBounds",
    "condense",
    "mpc_model",
    "unconstrained_plan",
]

COND_LIMIT = 1e12
"""Condition number of H above which a ridge is added (double precision keeps ~4 digits)."""
REG_REL = 1e-12
"""Ridge added to H's diagonal, relative to its largest diagonal entry, when ill-conditioned."""


def mpc_model(sample_time: float, tau_lp: float, tau_hp: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretization of the MPC's actuator and tactile-filter model (3.17, 3.19, 3.21).

    Parameters
    ----------
    sample_time : float
        Control sample time T [s].
    tau_lp : float
        Valve lag time constant of W_lp (3.19) [s].
    tau_hp : float
        Tactile adaptation time constant of W_hp (3.17) [s].

    Returns
    -------
    A : numpy.ndarray, shape (3, 3)
        State transition over one step, state ``[p0, p0_hat, s]`` [Pa].
    B : numpy.ndarray, shape (3,)
        Response to one step of increment ``delta = T u`` [Pa] (u held over the step).
    """
    for name, v in (("sample_time", sample_time), ("tau_lp", tau_lp), ("tau_hp", tau_hp)):
        if not (np.isfinite(v) and v > 0):
            raise ConfigError(f"mpc_model: {name} = {v!r} must be a positive finite time [s]")
    ac = np.array(
        [[0.0, 0.0, 0.0], [1.0 / tau_lp, -1.0 / tau_lp, 0.0], [0.0, 1.0 / tau_hp, -1.0 / tau_hp]]
    )
    aug = np.zeros((4, 4))
    aug[:3, :3] = ac
    aug[0, 3] = 1.0
    e = scipy.linalg.expm(aug * sample_time)
    return e[:3, :3].copy(), e[:3, 3] / sample_time


class CondensedQP(NamedTuple):
    """The condensed QP ``min 1/2 d'Hd + (F_x x0 + F_r rho)'d`` of one control step."""

    H: np.ndarray
    """Hessian (N, N) [1]."""
    F_x: np.ndarray
    """Linear term per initial state (N, 3)."""
    F_r: np.ndarray
    """Linear term per reference sample rho_1..rho_N (N, N)."""
    Phi_p: np.ndarray
    """p0_j = Phi_p x0 + Gamma_p delta, j = 1..N: (N, 3)."""
    Gamma_p: np.ndarray
    """(N, N), lower-triangular ones."""
    K: np.ndarray
    """Unconstrained plan delta* = -K x0 + L rho: (N, 3)."""
    L: np.ndarray
    """(N, N)."""
    cond: float
    """Condition number of H before any ridge."""
    regularization: float
    """Ridge added to H's diagonal (0 when H is well conditioned)."""


def condense(
    A: np.ndarray,
    B: np.ndarray,
    horizon: int,
    weight_error: float,
    weight_p0: float,
    weight_rate: float,
    sample_time: float,
) -> CondensedQP:
    """Condense the horizon-N tracking problem into one QP in the increments (module docstring).

    Parameters
    ----------
    A, B : numpy.ndarray
        From :func:`mpc_model`: the one-step transition [1] of the state ``[p0, p0_hat, s]``
        [Pa] and its response to one increment [1].
    horizon : int
        N, number of steps.
    weight_error : float
        w_e on the perceived error squared [1/Pa^2 scaled, as MATMPC: 100].
    weight_p0 : float
        w_p on p0 squared [1/Pa^2 scaled like w_e; 0.1].
    weight_rate : float
        w_r on (dp0/dt)^2 [s^2 relative to the others].
    sample_time : float
        T [s], converts the rate weight to the increment.

    Returns
    -------
    CondensedQP
    """
    n = int(horizon)
    if n < 1:
        raise ConfigError(f"condense: horizon = {horizon!r} must be >= 1 step")
    cz = np.array([0.0, 1.0, -1.0])
    cp = np.array([1.0, 0.0, 0.0])
    # powers A^j x for j = 1..N, and the impulse responses A^(j-1) B
    phi = np.empty((n, 3, 3))
    resp = np.empty((n, 3))
    ap = np.eye(3)
    for j in range(n):
        resp[j] = ap @ B
        ap = A @ ap
        phi[j] = ap
    phi_z = phi.transpose(0, 2, 1) @ cz  # (N, 3): z_j = phi_z[j-1] . x0 + ...
    phi_p = phi.transpose(0, 2, 1) @ cp
    gz = resp @ cz  # z response at j steps after an increment (j = 1..N)
    gp = resp @ cp
    idx = np.subtract.outer(np.arange(n), np.arange(n))
    mask = idx >= 0
    gam_z = np.where(mask, gz[np.clip(idx, 0, None)], 0.0)
    gam_p = np.where(mask, gp[np.clip(idx, 0, None)], 0.0)
    wr = weight_rate / sample_time**2
    H = 2.0 * (weight_error * gam_z.T @ gam_z + weight_p0 * gam_p.T @ gam_p + wr * np.eye(n))
    H = 0.5 * (H + H.T)
    F_x = 2.0 * (weight_error * gam_z.T @ phi_z + weight_p0 * gam_p.T @ phi_p)
    F_r = -2.0 * weight_error * gam_z.T
    ev = np.linalg.eigvalsh(H)
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf")
    reg = 0.0
    if not cond < COND_LIMIT:
        reg = REG_REL * float(np.max(np.diag(H)))
        if reg <= 0:
            raise ConfigError("condense: the MPC cost is identically zero (all weights 0)")
        H = H + reg * np.eye(n)
    cho = scipy.linalg.cho_factor(H)
    K = scipy.linalg.cho_solve(cho, F_x)
    L = -scipy.linalg.cho_solve(cho, F_r)
    return CondensedQP(H, F_x, F_r, phi_p, gam_p, K, L, cond, reg)


def unconstrained_plan(qp: CondensedQP, x0: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Minimizer of the condensed QP without bounds, ``-K x0 + L rho`` [Pa per step].

    Parameters
    ----------
    qp : CondensedQP
        From :func:`condense` (its gains ``K`` and ``L``).
    x0 : numpy.ndarray, shape (3,)
        The state ``[p0, p0_hat, s]`` at the start of the horizon [Pa].
    rho : numpy.ndarray, shape (N,)
        The reference (perceived pressure to track) over the horizon [Pa].

    Returns
    -------
    numpy.ndarray, shape (N,)
        The increments of p0 [Pa per step].
    """
    return np.asarray(-qp.K @ x0 + qp.L @ rho)


class QpBounds(NamedTuple):
    """Bounds of the MPC: p0 in [p0_min, p0_max] [Pa], |delta| <= delta_max [Pa per step]."""

    p0_min: float
    p0_max: float
    delta_max: float

    @property
    def has_p0(self) -> bool:
        return bool(np.isfinite(self.p0_min) or np.isfinite(self.p0_max))

    @property
    def has_rate(self) -> bool:
        return bool(np.isfinite(self.delta_max))


def _finite(v: np.ndarray, big: float = 1e30) -> np.ndarray:
    return np.clip(v, -big, big)


class DaqpSolver:
    """Bounded step QP with DAQP (dual active set), its workspace reused and warm-started.

    The increments' rate bounds are DAQP simple bounds, the p0 bounds the general rows
    ``Gamma_p``. ``daqp.Model`` keeps its working set between ``solve`` calls, so a step whose
    active set equals the previous one's is solved in one factorization.
    """

    def __init__(self, qp: CondensedQP, bounds: QpBounds) -> None:
        import daqp

        self.qp, self.bounds = qp, bounds
        n = qp.H.shape[0]
        self.n = n
        self.A = np.ascontiguousarray(qp.Gamma_p if bounds.has_p0 else np.zeros((0, n)))
        self.ms = n if bounds.has_rate else 0
        self.model: Any = daqp.Model()
        self.ready = False
        # limit vectors filled in place each step (rate rows constant, p0 rows shift by p0_0:
        # the first row of A is [1, 0, 0], so Phi_p x0 = p0_0 for every j)
        m = self.ms + self.A.shape[0]
        self.up, self.lo = np.empty(m), np.empty(m)
        self.up[: self.ms], self.lo[: self.ms] = bounds.delta_max, -bounds.delta_max
        self.p0_hi = float(_finite(np.array(bounds.p0_max)))
        self.p0_lo = float(_finite(np.array(bounds.p0_min)))
        self.f = np.empty(n)
        self.fr_sum = qp.F_r.sum(axis=1)
        self.active = False
        """Whether a constraint was active at the last solution (non-zero multiplier)."""
        self.last_lam = np.zeros(m)
        """Multipliers of the last solution (simple bounds first, then the p0 rows)."""

    def _limits(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.A.shape[0]:
            p = float(x0[0])
            self.up[self.ms :] = self.p0_hi - p
            self.lo[self.ms :] = self.p0_lo - p
        return self.up, self.lo

    def solve(self, x0: np.ndarray, rho: np.ndarray | float) -> tuple[np.ndarray, int]:
        """Optimal increments and the number of active-set iterations for state x0.

        ``rho`` is the reference preview (N values) or a scalar held over the horizon.
        """
        f = np.dot(self.qp.F_x, x0, out=self.f)
        if np.ndim(rho) == 0:
            f += self.fr_sum * float(rho)
        else:
            f += self.qp.F_r @ rho
        up, lo = self._limits(x0)
        if not self.ready:
            flag, _ = self.model.setup(self.qp.H, f, self.A, up, lo)
            if flag < 0:
                raise ConfigError(f"DAQP setup failed (exit flag {flag}) for the MPC QP")
            self.ready = True
        elif up.size:
            self.model.update(f=f, bupper=up, blower=lo)
        else:  # no bounds at all (comparison runs): DAQP refuses empty limit vectors here
            self.model.update(f=f)
        x, _, flag, info = self.model.solve()
        if flag < 1:
            raise ConfigError(f"DAQP did not solve the MPC QP (exit flag {flag})")
        self.last_lam = np.array(info["lam"], dtype=np.float64)
        self.active = bool(np.any(self.last_lam != 0.0))
        return np.array(x, dtype=np.float64), int(info["iterations"])  # copy: DAQP reuses x


class OsqpSolver:
    """Bounded step QP with OSQP (ADMM), in the sparse (non-condensed) form OSQP is built for.

    Variables ``[delta_0..delta_{N-1}, x_1..x_N]``; the dynamics are equality rows
    ``x_{j+1} - A x_j - B delta_j = 0`` (only the first row's right-hand side ``A x_0`` changes
    per step), the rate bounds identity rows, the p0 bounds rows on ``x_j[0]``. On the dense
    condensed QP (cond(H) ~ 2.5e6 at the defaults) OSQP needed ~6e4 iterations and still
    missed the optimum by ~1 kPa per step; in this form, warm-started from the previous step, it
    meets DAQP's optimum to ~0.1 Pa per step with ``eps_abs = 1e-3``, ``eps_rel = 1e-9``.
    Polishing is off: it did not improve the result here and OSQP 1.1 prints a line per solve
    when it is on and no constraint is active.
    """

    def __init__(
        self,
        A: np.ndarray,
        B: np.ndarray,
        horizon: int,
        weight_error: float,
        weight_p0: float,
        weight_rate: float,
        sample_time: float,
        bounds: QpBounds,
        eps_abs: float = 1e-3,
        eps_rel: float = 1e-9,
    ) -> None:
        import osqp

        n = int(horizon)
        self.n, self.A_d, self.B_d, self.bounds = n, A, B, bounds
        nv = n + 3 * n
        cz = np.array([0.0, 1.0, -1.0])
        cp = np.array([1.0, 0.0, 0.0])
        wr = weight_rate / sample_time**2
        Q = 2.0 * (weight_error * np.outer(cz, cz) + weight_p0 * np.outer(cp, cp))
        P = scipy.sparse.block_diag(
            [scipy.sparse.identity(n) * 2.0 * wr, scipy.sparse.kron(scipy.sparse.identity(n), Q)],
            format="csc",
        )
        self.we, self.cz = weight_error, cz
        # dynamics: x_{j+1} - A x_j - B d_j = 0 (j = 0..N-1, x_0 given)
        eq_x = scipy.sparse.kron(scipy.sparse.identity(n), np.eye(3)) - scipy.sparse.kron(
            scipy.sparse.eye(n, k=-1), A
        )
        eq_d = scipy.sparse.kron(scipy.sparse.identity(n), -B.reshape(3, 1))
        rows = [scipy.sparse.hstack([eq_d, eq_x])]
        if bounds.has_rate:
            rows.append(
                scipy.sparse.hstack([scipy.sparse.identity(n), scipy.sparse.csc_matrix((n, 3 * n))])
            )
        if bounds.has_p0:
            sel = scipy.sparse.kron(scipy.sparse.identity(n), cp.reshape(1, 3))
            rows.append(scipy.sparse.hstack([scipy.sparse.csc_matrix((n, n)), sel]))
        self.Acon = scipy.sparse.vstack(rows, format="csc")
        self.P = scipy.sparse.triu(P, format="csc")
        self.nv = nv
        lo = [np.zeros(3 * n)]
        up = [np.zeros(3 * n)]
        if bounds.has_rate:
            lo.append(np.full(n, -bounds.delta_max))
            up.append(np.full(n, bounds.delta_max))
        if bounds.has_p0:
            lo.append(np.full(n, _finite(np.array(bounds.p0_min))))
            up.append(np.full(n, _finite(np.array(bounds.p0_max))))
        self.lo, self.up = np.concatenate(lo), np.concatenate(up)
        self.solver: Any = osqp.OSQP()
        self.eps_abs, self.eps_rel = eps_abs, eps_rel
        self.ready = False

    def solve(self, x0: np.ndarray, rho: np.ndarray | float) -> tuple[np.ndarray, int]:
        """Optimal increments and the number of ADMM iterations for state x0, preview rho.

        ``rho`` is the reference preview (N values) or a scalar held over the horizon.
        """
        n = self.n
        q = np.zeros(self.nv)
        rho_v = np.broadcast_to(np.asarray(rho, dtype=np.float64), (n,))
        # d/dx of w_e (rho_j - cz.x_j)^2 = -2 w_e rho_j cz
        q[n:] = np.kron(-2.0 * self.we * rho_v, self.cz)
        lo, up = self.lo.copy(), self.up.copy()
        ax0 = self.A_d @ x0
        lo[:3] = ax0
        up[:3] = ax0
        if not self.ready:
            self.solver.setup(
                self.P,
                q,
                self.Acon,
                lo,
                up,
                eps_abs=self.eps_abs,
                eps_rel=self.eps_rel,
                polishing=False,
                warm_starting=True,
                verbose=False,
                max_iter=200000,
            )
            self.ready = True
        else:
            self.solver.update(q=q, l=lo, u=up)
        res = self.solver.solve(raise_error=False)  # we check the status ourselves
        if res.x is None or res.info.status_val not in (1, 2):
            raise ConfigError(f"OSQP did not solve the MPC QP (status {res.info.status!r})")
        return np.asarray(res.x[:n], dtype=np.float64), int(res.info.iter)
