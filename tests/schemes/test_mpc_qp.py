"""The MPC's per-step QP and receding horizon against independent solvers (schemes.qp, solve_mpc).

Independent sources: scipy.signal.cont2discrete for the ZOH model, cvxpy + Clarabel for the
per-step QP (with and without bounds, states kept as variables, not condensed), and
numpy.linalg.lstsq on a stacked least-squares system built by simulating unit responses.
"""

from __future__ import annotations

import functools

import cvxpy as cp
import numpy as np
import pytest
import scipy.signal

from schemes.model_mpc import MpcConfig, solve_mpc
from schemes.models.parameters import FilterParameters
from schemes.qp import DaqpSolver, OsqpSolver, QpBounds, condense, mpc_model, unconstrained_plan

TS, TAU_LP, TAU_HP = 0.005, 0.1, 20.99
CZ = np.array([0.0, 1.0, -1.0])  # perceived seat pressure W_hp p0_hat = p0_hat - s


def scipy_model(ts: float = TS, tau_lp: float = TAU_LP, tau_hp: float = TAU_HP):
    """ZOH model with input u = dp0/dt [Pa/s], from scipy (independent of schemes.qp)."""
    ac = np.array([[0.0, 0.0, 0.0], [1 / tau_lp, -1 / tau_lp, 0.0], [0.0, 1 / tau_hp, -1 / tau_hp]])
    bc = np.array([[1.0], [0.0], [0.0]])
    ad, bd, *_ = scipy.signal.cont2discrete((ac, bc, np.eye(3), np.zeros((3, 1))), ts, "zoh")
    return ad, bd[:, 0]


def cvxpy_step(x0, rho, n, we, wp, wr, bounds: QpBounds | None, ts: float = TS):
    """The per-step QP with the states as variables, solved by Clarabel.

    Inside cvxpy the variables are the increments and states in kPa (an interior-point method
    wants O(1) data; in pascals and Pa/s Clarabel stopped ~1 % off the optimum).
    """
    ad, bd = scipy_model(ts)
    kx0, krho = np.asarray(x0) / 1e3, np.asarray(rho) / 1e3
    u = cp.Variable(n)
    x = cp.Variable((n + 1, 3))
    cons = [x[0] == kx0]
    cost = 0
    for j in range(n):
        cons.append(x[j + 1] == ad @ x[j] + (bd / ts) * u[j])
        cost += we * cp.square(krho[j] - CZ @ x[j + 1]) + wp * cp.square(x[j + 1, 0])
        cost += wr / ts**2 * cp.square(u[j])
    if bounds is not None:
        if np.isfinite(bounds.p0_max):
            cons += [x[1:, 0] <= bounds.p0_max / 1e3, x[1:, 0] >= bounds.p0_min / 1e3]
        if np.isfinite(bounds.delta_max):
            cons += [cp.abs(u) <= bounds.delta_max / 1e3]
    prob = cp.Problem(cp.Minimize(cost / (we * n * (1.0 + float(np.mean(krho**2))))), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert prob.status == "optimal"
    return np.asarray(u.value) * 1e3  # increments [Pa per step]


@functools.lru_cache(maxsize=8)
def _unit_responses(n: int, ts: float = TS) -> np.ndarray:
    """(n, 3, n): state at step j+1 after a unit rate in step i only, simulated step by step."""
    ad, bd = scipy_model(ts)
    x = np.zeros((3, n))  # one column per experiment i
    out = np.empty((n, 3, n))
    for j in range(n):
        x = ad @ x
        x[:, j] += bd  # experiment j applies u = 1 during step j
        out[j] = x
    return out


def lstsq_plan(x0, rho, n, we, wp, wr, ts: float = TS):
    """Unconstrained optimum of the same cost by lstsq on unit responses simulated step by step."""
    ad, _ = scipy_model(ts)
    free = np.empty((n, 3))
    xk = np.array(x0, dtype=float)
    for j in range(n):
        xk = ad @ xk
        free[j] = xk
    resp = _unit_responses(n, ts)
    rows = [np.sqrt(we) * (resp[:, 1, :] - resp[:, 2, :]), np.sqrt(wp) * resp[:, 0, :]]
    rhs = [np.sqrt(we) * (rho - (free[:, 1] - free[:, 2])), -np.sqrt(wp) * free[:, 0]]
    if wr > 0:
        rows.append(np.sqrt(wr) * np.eye(n))
        rhs.append(np.zeros(n))
    u, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return u * ts


def test_zoh_model_matches_scipy():
    A, B = mpc_model(TS, TAU_LP, TAU_HP)
    ad, bd = scipy_model()
    # both are expm of the same augmented matrix: agreement to round-off
    np.testing.assert_allclose(A, ad, rtol=0, atol=1e-13)
    np.testing.assert_allclose(B, bd / TS, rtol=1e-12)  # B acts on delta = T u


def _instance(rng, n):
    x0 = rng.uniform(-1, 1, 3) * np.array([2e4, 2e4, 300.0])
    rho = rng.uniform(-3e4, 3e4) + np.cumsum(rng.normal(0, 500, n))
    return x0, rho


@pytest.mark.parametrize(
    ("n", "we", "wp", "wr"), [(60, 100.0, 0.1, 0.0), (25, 100.0, 0.1, 1e-4), (40, 10.0, 1.0, 0.0)]
)
def test_unconstrained_step_vs_cvxpy(n, we, wp, wr):
    rng = np.random.default_rng(n)
    A, B = mpc_model(TS, TAU_LP, TAU_HP)
    qp = condense(A, B, n, we, wp, wr, TS)
    assert qp.regularization == 0.0
    for _ in range(3):
        x0, rho = _instance(rng, n)
        ref = cvxpy_step(x0, rho, n, we, wp, wr, None)
        plan = unconstrained_plan(qp, x0, rho)
        # Clarabel (1e-10 tolerances) stops up to ~6.5e-5 of the plan's scale off along H's flat
        # directions (cond 2.5e6; measured; the closed form matches lstsq to 4e-11): 1e-4
        np.testing.assert_allclose(plan, ref, rtol=0, atol=1e-4 * np.abs(ref).max())
        # and the closed form is never costlier than Clarabel's point (1e-9 relative slack)
        j_plan, j_ref = (_cost(p, x0, rho, n, we, wp, wr) for p in (plan, ref))
        assert j_plan <= j_ref * (1 + 1e-9)


@pytest.mark.parametrize(
    "bounds",
    [QpBounds(-8e3, 1.2e4, np.inf), QpBounds(-np.inf, np.inf, 150.0), QpBounds(-9e3, 9e3, 300.0)],
)
def test_bounded_step_vs_cvxpy(bounds):
    n, we, wp, wr = 30, 100.0, 0.1, 0.0
    rng = np.random.default_rng(7)
    A, B = mpc_model(TS, TAU_LP, TAU_HP)
    qp = condense(A, B, n, we, wp, wr, TS)
    daqp_s = DaqpSolver(qp, bounds)
    osqp_s = OsqpSolver(A, B, n, we, wp, wr, TS, bounds)
    active = 0
    for _ in range(4):
        x0, rho = _instance(rng, n)
        x0[0] = np.clip(x0[0], bounds.p0_min, bounds.p0_max)  # p0 starts feasible
        ref = cvxpy_step(x0, rho, n, we, wp, wr, bounds)
        free = unconstrained_plan(qp, x0, rho)
        p_free = x0[0] + np.cumsum(free)
        active += bool(
            (np.abs(free) > bounds.delta_max).any()
            or (p_free > bounds.p0_max).any()
            or (p_free < bounds.p0_min).any()
        )
        d, _ = daqp_s.solve(x0, rho)
        o, _ = osqp_s.solve(x0, rho)
        scale = np.abs(ref).max()
        # DAQP is an exact active-set method (primal tolerance 1e-6 Pa); Clarabel stops up to
        # ~1e-5 of the scale off along H's flat directions: 1e-4 of the scale, and DAQP's cost
        # never above Clarabel's (1e-9 relative slack)
        np.testing.assert_allclose(d, ref, rtol=0, atol=1e-4 * scale)
        j_d, j_o, j_ref = (_cost(p, x0, rho, n, we, wp, wr) for p in (d, o, ref))
        assert j_d <= j_ref * (1 + 1e-9)
        # OSQP is first order, eps_abs = 1e-3, eps_rel = 1e-9: ~0.1 Pa per step measured
        np.testing.assert_allclose(o, ref, rtol=0, atol=1e-3 * scale + 0.5)
        assert j_o <= j_ref * (1 + 1e-6)
        p = x0[0] + np.cumsum(d)
        assert (p <= bounds.p0_max + 1e-6).all() and (p >= bounds.p0_min - 1e-6).all()
        assert (np.abs(d) <= bounds.delta_max * (1 + 1e-9) + 1e-9).all()
    assert active >= 3, "the instances must exercise the bounds"


def _cost(plan, x0, rho, n, we, wp, wr):
    """J of the per-step QP evaluated by simulating the scipy model (independent)."""
    ad, bd = scipy_model()
    x, j = np.array(x0, dtype=float), 0.0
    for k in range(n):
        u = plan[k] / TS
        x = ad @ x + bd * u
        j += we * (rho[k] - CZ @ x) ** 2 + wp * x[0] ** 2 + wr * u**2
    return j


@pytest.mark.parametrize(
    "bounds",
    [QpBounds(-8e3, 1.2e4, np.inf), QpBounds(-np.inf, np.inf, 150.0), QpBounds(-9e3, 9e3, 300.0)],
)
def test_compiled_active_set_vs_cvxpy_and_daqp(bounds):
    """The compiled active-set solver of model_mpc: the optimum whenever it certifies one.

    It is a heuristic (add the most violated row, drop the most negative multiplier) that
    returns False, leaving the step to DAQP, when it cannot certify the KKT conditions; the
    receding horizon needed no fallback on the benchmark sessions.
    """
    from schemes.model_mpc import _active_set

    n, we, wp, wr = 30, 100.0, 0.1, 0.0
    rng = np.random.default_rng(11)
    A, B = mpc_model(TS, TAU_LP, TAU_HP)
    qp = condense(A, B, n, we, wp, wr, TS)
    hi = np.linalg.inv(qp.H)
    hc = np.cumsum(hi, axis=0)
    hcc = np.cumsum(hc, axis=1)
    daqp_s = DaqpSolver(qp, bounds)

    def run(x0, rho, warm):
        wk = np.zeros(n, dtype=np.int64)
        wj = np.zeros(n, dtype=np.int64)
        nw = np.zeros(3, dtype=np.int64)
        if warm:  # a wrong working set to start from: it must drop and add its way out
            kinds = (
                (0, 3, 1)
                if bounds.has_rate and bounds.has_p0
                else ((0, 1, 0) if bounds.has_rate else (2, 3, 2))
            )
            wk[:3], wj[:3], nw[0] = kinds, (0, 5, 9), 3
        out = np.zeros(n)
        f = qp.F_x @ x0 + qp.F_r @ rho
        lo, up, dm = bounds
        return _active_set(x0, f, lo, up, dm, hi, hc, hcc, wk, wj, nw, np.zeros((n, n)), out), out

    def tol(ref):
        # as for DAQP (test_bounded_step_vs_cvxpy), plus the solver's own acceptance of 1e-6 Pa
        # + 1e-9 of the bound on each constraint: 1e-4 Pa absolute when the optimum is ~0
        return 1e-4 * np.abs(ref).max() + 1e-4

    for _ in range(3):  # against Clarabel, cold start
        x0, rho = _instance(rng, n)
        x0[0] = np.clip(x0[0], bounds.p0_min, bounds.p0_max)
        ref = cvxpy_step(x0, rho, n, we, wp, wr, bounds)
        ok, out = run(x0, rho, False)
        assert ok
        np.testing.assert_allclose(out, ref, rtol=0, atol=tol(ref))
        assert _cost(out, x0, rho, n, we, wp, wr) <= _cost(ref, x0, rho, n, we, wp, wr) * (1 + 1e-9)
    certified = 0
    for i in range(120):  # against DAQP, cold and warm from a wrong set
        x0, rho = _instance(rng, n)
        x0[0] = np.clip(x0[0], bounds.p0_min, bounds.p0_max)
        ref, _ = daqp_s.solve(x0, rho)
        ok, out = run(x0, rho, bool(i % 2))
        if ok:
            certified += 1
            np.testing.assert_allclose(out, ref, rtol=0, atol=tol(ref))
    # measured: 100 %, 100 % and 96 % of cold starts certified on these bound sets
    assert certified >= 0.85 * 120


@pytest.mark.parametrize("n", [60, 300])
def test_zero_input_weights_well_posed(n):
    """w_p = w_r = 0: H is non-singular but ill-conditioned (cond 1.1e10 at N = 60, no ridge);
    at N = 300 it passes COND_LIMIT and the ridge is added. Either way the plan reaches the
    optimal cost of an SVD least-squares solution of the stacked system."""
    A, B = mpc_model(TS, TAU_LP, TAU_HP)
    qp = condense(A, B, n, 100.0, 0.0, 0.0, TS)
    assert qp.cond > 1e10
    assert (qp.regularization > 0) == (qp.cond >= 1e12)
    rng = np.random.default_rng(3)
    x0, rho = _instance(rng, n)
    ref = lstsq_plan(x0, rho, n, 100.0, 0.0, 0.0)
    plan = unconstrained_plan(qp, x0, rho)
    j_ref = _cost(ref, x0, rho, n, 100.0, 0.0, 0.0)
    j_plan = _cost(plan, x0, rho, n, 100.0, 0.0, 0.0)
    # perfect tracking is possible without input weights, so the optimal cost is ~0; the plans
    # may differ along H's flat directions, which barely change the cost: compare with the
    # cost of the zero plan (~1e12 Pa^2), to 1e-7 of it
    j_zero = _cost(np.zeros(n), x0, rho, n, 100.0, 0.0, 0.0)
    assert abs(j_plan - j_ref) <= 1e-7 * j_zero
    assert np.isfinite(plan).all()


def _signal(seconds: float, seed: int = 0):
    t = np.arange(0.0, seconds, 0.001)
    rng = np.random.default_rng(seed)
    p_ch = 2.5e4 * np.sin(2 * np.pi * 0.7 * t) + 8e3 * np.sin(2 * np.pi * 2.3 * t + rng.uniform())
    p_cu = 1.0e4 * np.sin(2 * np.pi * 0.7 * t + 0.4)
    return t, p_ch, p_cu


def test_receding_horizon_vs_batch_lstsq():
    """Horizon covering the whole signal, log preview: step 0 is the batch optimum, and every
    applied step is the first move of the lstsq optimum from the loop's own state."""
    t, p_ch, p_cu = _signal(0.4)
    filters = FilterParameters()
    steps = int(round((t[-1] - t[0]) / TS))  # 80 control steps
    n = steps + 1
    cfg = MpcConfig(horizon=n, preview="log")
    res = solve_mpc(t, p_ch, p_cu, cfg, filters)
    assert res.rate.shape == (steps,)
    r_c = res.reference_control
    # the reference over the horizon, held after the end of the log
    rho0 = r_c[np.minimum(np.arange(1, n + 1), r_c.size - 1)]
    batch = lstsq_plan(np.zeros(3), rho0, n, 100.0, 0.1, 0.0)
    # lstsq (SVD) and Cholesky on cond ~1e7: 1e-6 of the plan's scale
    tol = 1e-6 * np.abs(batch).max()
    assert abs(res.rate[0] * TS - batch[0]) <= tol
    ad, bd = scipy_model()
    for k in range(0, steps, 9):
        rho = r_c[np.minimum(np.arange(k + 1, k + 1 + n), r_c.size - 1)]
        ref = lstsq_plan(res.states[k], rho, n, 100.0, 0.1, 0.0)
        assert abs(res.rate[k] * TS - ref[0]) <= 1e-6 * np.abs(ref).max() + 1e-9
    # the recorded states are the exact discrete model driven by the applied rates; both
    # matrices are expm of the same system (1e-13 apart): measured 3e-12 Pa on 4e4 Pa over
    # the 80 steps, so 1e-7 Pa (+ 1e-9 relative) is round-off with margin
    x = np.zeros(3)
    for k in range(steps):
        x = ad @ x + bd * res.rate[k]
        np.testing.assert_allclose(res.states[k + 1], x, rtol=1e-9, atol=1e-7)


def test_log_rate_output_consistent_with_model():
    """p0 ramps between steps; its W_lp at the log rate meets the model's p0_hat at each step
    and agrees with the generic FOH filter of schemes.models.filters in between."""
    from schemes.models.filters import valve_lag

    t, p_ch, p_cu = _signal(2.0, 1)
    res = solve_mpc(t, p_ch, p_cu, MpcConfig(), FilterParameters())
    idx = np.rint((res.t_control[:-1] - t[0]) / 0.001).astype(int)
    np.testing.assert_allclose(res.p0[idx], res.states[:-1, 0], rtol=0, atol=1e-9)
    # the closed-form lag within each step and the discrete model: round-off only
    np.testing.assert_allclose(res.p0_lagged[idx], res.states[:-1, 1], rtol=0, atol=1e-6)
    # FOH is exact for a piecewise-linear input sampled at its corners (every 5th sample)
    foh = valve_lag(t, res.p0, 0.1, method="foh")
    np.testing.assert_allclose(res.p0_lagged, foh, rtol=0, atol=1e-8 * np.abs(res.p0).max())
    # between control instants p0 is the linear ramp of the held rate
    k = 17
    mid = idx[k] + 2
    expected = res.states[k, 0] + res.rate[k] * (t[mid] - res.t_control[k])
    assert abs(res.p0[mid] - expected) < 1e-8


def test_bounds_respected_in_closed_loop_and_solvers_agree():
    t, p_ch, p_cu = _signal(1.5, 2)
    free = solve_mpc(t, p_ch, p_cu, MpcConfig())
    lim = 1.2e4
    assert np.abs(free.p0).max() > 1.5 * lim  # the bound will be active
    cfg = MpcConfig(p0_bounds=(-lim, lim), rate_max=4e5)
    auto = solve_mpc(t, p_ch, p_cu, cfg)
    assert np.abs(auto.p0).max() <= lim + 1e-6  # DAQP primal tolerance 1e-6
    assert np.abs(auto.rate).max() <= 4e5 * (1 + 1e-9) + 1e-6
    # closed form where no bound is active, the compiled active set (or DAQP) elsewhere
    assert 0 < auto.stats.qp_steps + auto.stats.active_set_steps < auto.stats.steps
    daqp = solve_mpc(t, p_ch, p_cu, MpcConfig(p0_bounds=(-lim, lim), rate_max=4e5, solver="daqp"))
    assert daqp.stats.qp_steps == daqp.stats.steps
    # same optimum step by step: the closed-loop trajectories agree
    np.testing.assert_allclose(daqp.p0, auto.p0, rtol=0, atol=1e-4 * lim)


def test_osqp_closed_loop_close_to_daqp():
    t, p_ch, p_cu = _signal(0.3, 4)
    d = solve_mpc(t, p_ch, p_cu, MpcConfig(solver="daqp", p0_bounds=(-1.0e4, 1.0e4), horizon=30))
    o = solve_mpc(t, p_ch, p_cu, MpcConfig(solver="osqp", p0_bounds=(-1.0e4, 1.0e4), horizon=30))
    assert np.abs(d.p0).max() > 0.99e4  # the bound is active
    # OSQP's ~0.1 Pa per step accumulate over the 60 steps: 20 Pa on a 1e4 Pa signal
    np.testing.assert_allclose(o.p0, d.p0, rtol=0, atol=20.0)


def test_log_preview_anticipates_hold_does_not():
    t = np.arange(0.0, 3.0, 0.001)
    step_t = 1.0
    p_ch = np.where(t >= step_t, 2.0e4, 0.0)
    p_cu = np.zeros_like(t)
    hold = solve_mpc(t, p_ch, p_cu, MpcConfig(preview="hold"))
    log = solve_mpc(t, p_ch, p_cu, MpcConfig(preview="log"))
    before = t < step_t - 0.01
    # causal: nothing before the step
    assert np.abs(hold.p0[before]).max() == 0.0
    # preview: p0 rises up to the horizon (0.3 s) ahead of the step, not before
    assert log.p0[(t > step_t - 0.1) & (t < step_t)].max() > 1e3
    assert np.abs(log.p0[t < step_t - 0.31]).max() == 0.0
    # and the perceived tracking error is smaller with the preview
    e_hold = hold.reference_control - hold.perceived_model
    e_log = log.reference_control - log.perceived_model
    assert np.sqrt(np.mean(e_log**2)) < 0.7 * np.sqrt(np.mean(e_hold**2))


def test_all_solvers_agree_without_bounds():
    """DAQP and OSQP on the unbounded QP reproduce the closed-form closed loop."""
    t = np.arange(0.0, 0.5, 0.001)
    p = 2e4 * np.sin(2 * np.pi * t)
    cf = solve_mpc(t, p, 0 * p, MpcConfig(solver="closed_form"))
    for solver, tol in (("daqp", 1e-5), ("osqp", 1e-2)):
        # DAQP solves the unconstrained QP by one Cholesky (round-off on ~1e4 Pa); OSQP to its
        # eps_abs 1e-3 per step, accumulated over the run: 1e-2 Pa
        other = solve_mpc(t, p, 0 * p, MpcConfig(solver=solver))
        np.testing.assert_allclose(other.p0, cf.p0, rtol=0, atol=tol)
