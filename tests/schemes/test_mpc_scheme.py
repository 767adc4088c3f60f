"""Scheme ``model_mpc``: log-rate output, bladder commands, solve-time records, configuration.

Independent sources: scipy.signal.lsim for the valve lag, numpy.roots for the bladder cubic
(2.34), the bladder formula (2.32) written out here, and hand-made bad configurations.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyarrow as pa
import pytest
import scipy.signal

from replay.errors import ConfigError, ModelInputError
from replay.params import from_mapping
from schemes.model_mpc import (
    MODEL_MPC,
    SOLVE_STATS_KEY,
    MpcConfig,
    MpcSolveStats,
    bladder_p0_limit,
    mpc_bounds,
    solve_mpc,
)
from schemes.models.parameters import BladderParameters, FilterParameters
from schemes.spec import SchemeInputs, run_spec


def model_mpc(
    models: pa.Table, mpc: MpcConfig, bladder: BladderParameters | None = None
) -> pa.Table:
    """The ``model_mpc`` scheme table of a models table (the MPC reads nothing else)."""
    inputs = SchemeInputs(
        models=models, bladder=bladder or BladderParameters(), filters=FilterParameters()
    )
    return run_spec(MODEL_MPC, inputs, mpc)


def models_table(seconds: float = 4.0, amp: float = 3.0e4) -> pa.Table:
    """Models-like table: a chassis pressure the platform only partly gives, trunk swaying."""
    t = np.arange(0.0, seconds, 0.001)
    p_ch = amp * np.sin(2 * np.pi * 0.5 * t) ** 3
    p_cu = 0.3 * amp * np.sin(2 * np.pi * 0.5 * t - 0.5)
    d = 0.02 * np.sin(2 * np.pi * 0.5 * t + 0.2)  # cueing trunk displacement [m]
    return pa.table({"t": t, "chassis_p_lat": p_ch, "cueing_p_lat": p_cu, "cueing_d": d})


def roots_pc(p0: float, eps: float, b: BladderParameters) -> float:
    """Inner pressure for contact pressure p0 >= 0 via numpy.roots of 2.34, then 2.35."""
    if p0 == 0.0:
        return b.offset_pa
    g2 = 4 * b.G_bl**2
    r = np.roots([g2, g2 * eps, -(np.pi**2) * p0**2, -(np.pi**2) * p0**2 * b.r0])
    dr = max(z.real for z in r if abs(z.imag) < 1e-9 * abs(z) and z.real > 0)
    return b.offset_pa + b.K_bl * dr


def test_bladder_bound_is_what_the_bladder_delivers_at_its_ceiling():
    b = BladderParameters()
    lim = bladder_p0_limit(b)
    dr = (b.ceiling_pa - b.offset_pa) / b.K_bl
    # 2.32 written out, eps = 0
    assert lim == pytest.approx(2 * b.G_bl * dr / np.pi * math.sqrt(dr / (dr + b.r0)), rel=1e-14)
    assert lim == pytest.approx(69.68e3, rel=1e-3)
    # and the inverse at that pressure (numpy.roots) lands on the ceiling
    assert roots_pc(lim, 0.0, b) == pytest.approx(b.ceiling_pa, rel=1e-9)
    bd = mpc_bounds(MpcConfig(p0_bounds="bladder", rate_max=2e6), b)
    assert (bd.p0_min, bd.p0_max) == (-lim, lim)
    assert bd.delta_max == pytest.approx(2e6 * 0.005)


def test_scheme_table_pc_and_solve_times():
    models = models_table()
    b = BladderParameters()
    table = model_mpc(models, MpcConfig(), b)
    names = table.column_names
    assert names[:9] == [
        "t",
        "pc_trunk_left",
        "pc_trunk_right",
        "p0",
        "p0_delivered",
        "y_total",
        "y_perceived",
        "pc_clipped",
        "bladder_valid",
    ]
    assert {"solve_time_s", "p0_bladder"} <= set(names)
    t = table["t"].to_numpy()
    p0 = table["p0"].to_numpy()
    p0_bl = table["p0_bladder"].to_numpy()
    # bladder input = W_lp p0, here by scipy.signal.lsim (linear interpolation of the input)
    _, lag, _ = scipy.signal.lsim(([1.0], [0.1, 1.0]), p0, t)
    # lsim and the FOH filter are both exact for the piecewise-linear p0: round-off only
    np.testing.assert_allclose(p0_bl, lag, rtol=0, atol=1e-6 * np.abs(p0).max())
    d = models["cueing_d"].to_numpy()
    pcl, pcr = table["pc_trunk_left"].to_numpy(), table["pc_trunk_right"].to_numpy()
    assert (pcl >= 0).all() and (pcr >= 0).all()
    assert (pcl <= b.ceiling_pa).all() and (pcr <= b.ceiling_pa).all()
    for i in range(0, t.size, 397):
        left = roots_pc(max(p0_bl[i], 0.0), max(d[i], 0.0), b)
        right = roots_pc(max(-p0_bl[i], 0.0), max(-d[i], 0.0), b)
        # numpy.roots (companion eigenvalues) is good to ~1e-9 relative here
        assert pcl[i] == pytest.approx(min(left, b.ceiling_pa), rel=1e-8)
        assert pcr[i] == pytest.approx(min(right, b.ceiling_pa), rel=1e-8)
    # one solve time per control step, on the sample of its instant
    st = table["solve_time_s"].to_numpy()
    steps = math.ceil((t[-1] - t[0]) / 0.005 - 1e-9)
    assert np.count_nonzero(np.isfinite(st)) == steps
    assert np.isfinite(st[::5][:steps]).all()
    assert (st[np.isfinite(st)] > 0).all()
    stats = MpcSolveStats.from_json(table.schema.metadata[SOLVE_STATS_KEY])
    assert stats.steps == steps and stats.solver == "closed_form" and stats.qp_steps == 0
    ok = st[np.isfinite(st)]
    assert stats.max_s == pytest.approx(ok.max()) and stats.median_s == pytest.approx(np.median(ok))
    assert stats.missed_deadlines == int(np.count_nonzero(ok > 0.005))


def test_pc_clipped_when_the_mpc_asks_for_more_than_the_ceiling():
    b = BladderParameters()
    models = models_table(amp=3e5)  # beyond the 70-110 kPa a bladder delivers (eps 0-2 cm)
    table = model_mpc(models, MpcConfig(), b)
    p0_bl = table["p0_bladder"].to_numpy()
    d = models["cueing_d"].to_numpy()
    clipped = table["pc_clipped"].to_numpy()
    pcl = table["pc_trunk_left"].to_numpy()
    assert clipped.any() and not clipped.all()
    assert pcl.max() == b.ceiling_pa
    # the flag is exactly where the unsaturated inverse exceeds the ceiling (numpy.roots)
    for i in np.flatnonzero(clipped)[::211].tolist() + np.flatnonzero(~clipped)[::523].tolist():
        want = max(
            roots_pc(max(p0_bl[i], 0.0), max(d[i], 0.0), b),
            roots_pc(max(-p0_bl[i], 0.0), max(-d[i], 0.0), b),
        )
        assert clipped[i] == (want > b.ceiling_pa)


def test_bladder_bound_keeps_pc_under_the_ceiling_with_eps_zero():
    b = BladderParameters()
    models = models_table(amp=1.4e5)
    models = models.set_column(3, "cueing_d", pa.array(np.zeros(models.num_rows)))
    table = model_mpc(models, MpcConfig(p0_bounds="bladder"), b)
    assert np.abs(table["p0"].to_numpy()).max() <= bladder_p0_limit(b) + 1e-6
    # with eps = 0 the bound is exactly the ceiling: nothing asked above it (round-off only)
    assert table["pc_trunk_left"].to_numpy().max() <= b.ceiling_pa * (1 + 1e-9)
    stats = MpcSolveStats.from_json(table.schema.metadata[SOLVE_STATS_KEY])
    # the bound was active: those steps went to the compiled active set (or DAQP)
    assert stats.qp_steps + stats.active_set_steps > 0 and stats.solver.startswith("auto")


def test_command_mode_feeds_p0_itself():
    models = models_table(2.0)
    lagged = model_mpc(models, MpcConfig())
    command = model_mpc(models, MpcConfig(bladder_input="command"))
    np.testing.assert_array_equal(command["p0_bladder"].to_numpy(), command["p0"].to_numpy())
    np.testing.assert_array_equal(lagged["p0"].to_numpy(), command["p0"].to_numpy())
    assert not np.allclose(lagged["p0_bladder"].to_numpy(), command["p0_bladder"].to_numpy())


def test_deterministic_commands():
    models = models_table(2.0)
    a = model_mpc(models, MpcConfig(preview="log"))
    b = model_mpc(models, MpcConfig(preview="log"))
    # everything but the measured solve times is bit-identical run to run
    for name in a.column_names:
        if name != "solve_time_s":
            assert a[name].equals(b[name]), name


def test_registry_runs_model_mpc_with_the_real_config():
    from replay.config import RunConfig
    from replay.pipeline import run_scheme

    cfg = RunConfig()
    cfg = dataclasses.replace(cfg, model_mpc=MpcConfig(preview="log"))
    table = run_scheme("model_mpc", None, models_table(1.0), cfg)  # type: ignore[arg-type]
    assert table.num_rows == 1000 and "solve_time_s" in table.column_names


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"horizon": 0}, "horizon"),
        ({"sample_time_s": 0.0}, "sample_time_s"),
        ({"weight_error": 0.0}, "weight_error"),
        ({"weight_p0": -1.0}, "weight_p0"),
        ({"preview": "future"}, "preview"),
        ({"p0_bounds": "bladdr"}, "p0_bounds"),
        ({"p0_bounds": (1e3, 2e4)}, "min <= 0 <= max"),
        ({"p0_bounds": (1.0, 2.0, 3.0)}, "p0_bounds"),
        ({"rate_max": -5.0}, "rate_max"),
        ({"solver": "qpoases"}, "solver"),
        ({"solver": "closed_form", "p0_bounds": "bladder"}, "closed_form"),
        ({"solver": "closed_form", "rate_max": 1e5}, "closed_form"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        MpcConfig(**kwargs)


def test_bad_toml_table():
    with pytest.raises(ConfigError, match="horizon"):
        from_mapping(MpcConfig, {"horizn": 30}, "model_mpc")
    with pytest.raises(ConfigError, match=r"\[model_mpc\]\.p0_bounds"):
        from_mapping(MpcConfig, {"p0_bounds": [5.0, 9.0]}, "model_mpc")
    assert from_mapping(MpcConfig, {"p0_bounds": [-5, 9]}, "model_mpc").p0_bounds == (-5.0, 9.0)


def test_bad_input():
    t = np.arange(0.0, 0.5, 0.001)
    p = np.sin(t)
    bad = p.copy()
    bad[123] = np.nan
    with pytest.raises(ModelInputError, match=r"p_ch.*123"):
        solve_mpc(t, bad, p)
    with pytest.raises(ModelInputError, match="p_cu"):
        solve_mpc(t, p, p[:-1])
    with pytest.raises(ModelInputError, match="at least 2"):
        solve_mpc(t[:1], p[:1], p[:1])


def test_models_perceived_columns_give_the_same_reference():
    """With the models' W_hp columns the scheme skips its own filtering: same result."""
    from schemes.models.filters import tactile_highpass

    models = models_table(2.0)
    t = models["t"].to_numpy()
    plain = model_mpc(models, MpcConfig())
    for w in ("chassis", "cueing"):
        p = models[f"{w}_p_lat"].to_numpy()
        models = models.append_column(
            f"{w}_p_lat_perceived", pa.array(tactile_highpass(t, p, FilterParameters().tau_hp))
        )
    fast = model_mpc(models, MpcConfig())
    # W_hp is linear: W_hp p_ch - W_hp p_cu = W_hp (p_ch - p_cu) up to round-off
    p0 = plain["p0"].to_numpy()
    np.testing.assert_allclose(fast["p0"].to_numpy(), p0, rtol=0, atol=1e-9 * np.abs(p0).max())


@pytest.mark.parametrize("rate_hz", [200.0, 120.0, 400.0])  # no control instant half-way
def test_other_log_rates(rate_hz):
    """Log slower than, equal to or not a multiple of the control rate: one record per step,
    on the nearest sample (the slowest kept when several steps share one)."""
    t = np.arange(0.0, 2.0, 1.0 / rate_hz)
    p_ch = 2e4 * np.sin(2 * np.pi * 0.5 * t)
    res = solve_mpc(t, p_ch, 0.3 * p_ch)
    steps = res.rate.size
    assert steps == math.ceil((t[-1] - t[0]) / 0.005 - 1e-9)
    models = pa.table(
        {"t": t, "chassis_p_lat": p_ch, "cueing_p_lat": 0.3 * p_ch, "cueing_d": 0.0 * t}
    )
    st = model_mpc(models, MpcConfig())["solve_time_s"].to_numpy()
    # the samples nearest the control instants t0 + 5 ms k, k < steps
    near = np.unique(np.clip(np.rint(np.arange(steps) * 0.005 * rate_hz), 0, t.size - 1))
    assert np.flatnonzero(np.isfinite(st)).tolist() == near.astype(int).tolist()
    # p0 at the log samples is the ramp between the control instants (p0_k + u_k tau in the
    # scheme, np.interp of the states here): round-off, measured 5e-12 Pa on 1.5e4 Pa
    np.testing.assert_allclose(res.p0, np.interp(t, res.t_control, res.states[:, 0]), atol=1e-8)


def test_bladder_input_command_beats_the_double_lag() -> None:
    """README: feeding p0 itself (not W_lp p0) to the bladder avoids the evaluation's second
    valve lag, so the MPC's perceived error on common ground falls clearly (measured here
    about 2x on the turns session; asserted with margin: at least 30 % lower)."""
    import dataclasses

    import numpy as np
    from scheme_sessions import turns_session

    from replay.config import RunConfig
    from replay.pipeline import run_results

    session = turns_session()

    def rms(cfg: RunConfig) -> float:
        res = run_results(session, cfg, ["model_mpc"], threads=1)
        y = res.schemes["model_mpc"].column("y_perceived").to_numpy()
        ref = res.models.column("chassis_p_lat_perceived").to_numpy()
        return float(np.sqrt(np.mean((y - ref) ** 2)))

    base = RunConfig()
    lagged = rms(base)
    command = rms(
        dataclasses.replace(
            base, model_mpc=dataclasses.replace(base.model_mpc, bladder_input="command")
        )
    )
    assert command < 0.7 * lagged, (command, lagged)
