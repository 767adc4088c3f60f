"""Each scheme against an independent computation (MODEL.md "The five control outputs")."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import scipy.signal
from scheme_sessions import G, step_session, turns_session

from replay.config import RunConfig
from replay.errors import ConfigError
from replay.pipeline import run_scheme
from schemes.actual import ActualConfig, actual_preset
from schemes.registry import SCHEME_IDS, SCHEMES, resolve_scheme_ids
from schemes.world_models import MODEL_COLUMNS, compute_models

NON_MPC = [s for s in SCHEME_IDS if s != "model_mpc"]
BAR = 1e5


@pytest.fixture(scope="module")
def turns():
    session = turns_session()
    config = RunConfig()
    models = compute_models(session, config)
    tables = {sid: run_scheme(sid, session, models, config) for sid in NON_MPC}
    return session, models, config, tables


# ----------------------------------------------------------------------------------------------
# independent references


def ref_split_splice(p_ch, p_cu):
    """3.15 written sample by sample in plain Python."""
    out = np.empty_like(p_ch)
    for i, (a, b) in enumerate(zip(p_ch, p_cu, strict=True)):
        total = 0.0
        for part in (lambda x: max(x, 0.0), lambda x: min(x, 0.0)):
            pa_, pb_ = part(a), part(b)
            if abs(pa_) >= abs(pb_):
                total += pa_ - pb_
        out[i] = total
    return out


def ref_consistency(p_ch, p_cu, f_vest):
    """3.14 sample by sample."""
    out = np.empty_like(p_ch)
    for i, (a, b, f) in enumerate(zip(p_ch, p_cu, f_vest, strict=True)):
        ok = np.sign(a) == np.sign(b) and abs(a) >= abs(b) and np.sign(a) == np.sign(f)
        out[i] = a - b if ok else a
    return out


def ref_pc(p0, eps, bl):
    """Inner pressure from the cubic 2.34 solved with numpy.roots, then 2.35 + offset."""
    if p0 == 0:
        return bl.offset_pa
    g2 = 4 * bl.G_bl**2
    roots = np.roots([g2, g2 * eps, -(math.pi**2) * p0**2, -(math.pi**2) * p0**2 * bl.r0])
    real = roots[np.abs(roots.imag) < 1e-12 * np.abs(roots).max()].real
    dr = real[real > 0]
    assert dr.size == 1  # Descartes: one positive root
    return bl.offset_pa + bl.K_bl * dr[0]


def check_pc_against_roots(table, p0, d, bl, step=37):
    """Both sides' pc at every ``step``-th sample against :func:`ref_pc`."""
    pcl = table.column("pc_trunk_left").to_numpy()
    pcr = table.column("pc_trunk_right").to_numpy()
    idx = np.arange(0, len(p0), step)
    for i in idx:
        eps_l = max(d[i], 0.0) if d is not None else 0.0
        eps_r = max(-d[i], 0.0) if d is not None else 0.0
        want_l = min(ref_pc(max(p0[i], 0.0), eps_l, bl), bl.ceiling_pa)
        want_r = min(ref_pc(max(-p0[i], 0.0), eps_r, bl), bl.ceiling_pa)
        # numpy.roots (companion-matrix eigenvalues) is accurate to ~1e-12 relative on this
        # well-scaled cubic; 1e-9 Pa-relative leaves margin and is still far below 1 Pa
        assert pcl[i] == pytest.approx(want_l, rel=1e-9, abs=1e-6), i
        assert pcr[i] == pytest.approx(want_r, rel=1e-9, abs=1e-6), i
    return idx


# ----------------------------------------------------------------------------------------------
# actual (VI baseline)


def _step_reference(m, k, amp):
    """First-order bilinear low-pass of a unit step, closed form: y[m] = 1 - q^m / (1 + K)."""
    q = (1 - k) / (1 + k)
    return amp * (1 - q**m / (1 + k))


@pytest.mark.parametrize("preset", ["vi-offline-2018", "default"])
def test_actual_step_by_hand(preset):
    """Driver pushed left by 0.5 g from t = 0.5 s: pc derived by hand from MODEL.md."""
    session = step_session(-0.5 * G)  # a_drv = -a/g = +0.5 g (pushed left)
    config = dataclasses.replace(RunConfig(), actual=actual_preset(preset))
    table = run_scheme("actual", session, compute_models(session, config), config)
    delay = 100 if preset == "vi-offline-2018" else 0  # 0.1 s at 1 kHz
    # designed at 200 Hz for 0.7 Hz, run at 1 kHz (MODEL.md): K = tan(pi 0.7 / 200)
    k = math.tan(math.pi * 0.7 / 200.0)
    pcl = table.column("pc_trunk_left").to_numpy()
    pcr = table.column("pc_trunk_right").to_numpy()
    onset = 500 + delay
    for m in (0, 1, 10, 45, 200, 2000):
        f = _step_reference(m, k, 0.5)
        # trunk 2: offset 0 + 1.4 * 1.27 * f^0.8 [bar]; 5: 0 - ..., saturated at 0
        assert pcl[onset + m] == pytest.approx(1.4 * 1.27 * f**0.8 * BAR, rel=1e-12)
        assert pcr[onset + m] == 0.0
        legl = table.column("pc_leg_left").to_numpy()[onset + m]
        assert legl == pytest.approx(1.4 * 0.3 * f**1.1 * BAR, rel=1e-12)
        # back: f_x = 0 -> b = 0.2 bar; asym: 0.2 * 0.1 * (2/pi) * atan(+inf) = 0.02 bar
        assert table.column("pc_back_left").to_numpy()[onset + m] == pytest.approx(0.22 * BAR)
        assert table.column("pc_back_right").to_numpy()[onset + m] == pytest.approx(0.18 * BAR)
    # before the (delayed) step every input is 0: the 0/0 of the back pair gives the offset
    assert np.all(pcl[:onset] == 0.0)
    assert np.all(table.column("pc_back_left").to_numpy()[:onset] == 0.2 * BAR)
    assert np.all(table.column("pc_seat_left").to_numpy() == 0.0)  # seat gain 0, offset 0
    assert not np.isnan(table.column("pc_back_right").to_numpy()).any()
    assert not table.column("pc_clipped").to_numpy().any()


def test_actual_saturations_by_hand():
    """3 g exceeds 1.5 bar (clipped, flagged); 8 g is limited to 5 g before the power law."""
    session = step_session(-3.0 * G)
    config = RunConfig()
    table = run_scheme("actual", session, compute_models(session, config), config)
    pcl = table.column("pc_trunk_left").to_numpy()
    clipped = table.column("pc_clipped").to_numpy()
    assert pcl[-1] == 1.5 * BAR  # 1.778 * 3^0.8 = 4.0 bar asked
    assert clipped[-1] and not clipped[:500].any()
    # the first sample above 1.5 bar by hand: 1.778 (3 y)^0.8 > 1.5
    k = math.tan(math.pi * 0.7 / 200.0)
    m = np.arange(3000)
    f = _step_reference(m, k, 3.0)
    first = int(np.argmax(1.4 * 1.27 * f**0.8 > 1.5))
    assert np.argmax(clipped) == 500 + first

    session8 = step_session(-8.0 * G)
    cfg8 = dataclasses.replace(config, actual=ActualConfig(trunk_gain=0.1))
    t8 = run_scheme("actual", session8, compute_models(session8, cfg8), cfg8)
    # steady state: 1.4 * 0.1 * min(8, 5)^0.8 bar (q^2500 ~ 1e-24: fully settled)
    assert t8.column("pc_trunk_left").to_numpy()[-1] == pytest.approx(1.4 * 0.1 * 5**0.8 * BAR)


def test_actual_preset_matches_scipy_butterworth_at_35hz(turns):
    """The 0.7 Hz/200 Hz design run at 1 kHz equals scipy's 3.5 Hz first-order Butterworth."""
    session, _, _, _ = turns
    config = dataclasses.replace(RunConfig(), actual=actual_preset("vi-offline-2018"))
    table = run_scheme("actual", session, compute_models(session, config), config)
    ay = session.column("chassis_ay")
    ax = session.column("chassis_ax")
    delayed = np.concatenate([np.zeros(100), -ay[:-100] / 9.81])
    b, a = scipy.signal.butter(1, 3.5, fs=1000.0)
    fy = np.clip(scipy.signal.lfilter(b, a, delayed), -5, 5)
    raw = 1.4 * 1.27 * np.sign(fy) * np.abs(fy) ** 0.8
    # same filter, coefficients from two formulas: agreement to rounding (1e-12 relative)
    np.testing.assert_allclose(
        table.column("pc_trunk_left").to_numpy(), np.clip(raw, 0, 1.5) * BAR, rtol=1e-10, atol=1e-6
    )
    np.testing.assert_allclose(
        table.column("pc_trunk_right").to_numpy(),
        np.clip(-raw, 0, 1.5) * BAR,
        rtol=1e-10,
        atol=1e-6,
    )
    # back pair with f_x through scipy's 20 Hz design
    b, a = scipy.signal.butter(1, 20.0, fs=1000.0)
    fx = np.clip(
        scipy.signal.lfilter(b, a, np.concatenate([np.zeros(100), -ax[:-100] / 9.81])), -5, 5
    )
    base = 0.2 + 1.4 * 0.7 * np.sign(fx) * np.abs(fx) ** 1.1
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where((fx == 0) & (fy == 0), 0.0, fy / np.abs(fx))
    left = base + base * 0.1 * (2 / np.pi) * np.arctan(ratio)
    np.testing.assert_allclose(
        table.column("pc_back_left").to_numpy(), np.clip(left, 0, 1.5) * BAR, rtol=1e-9, atol=1e-6
    )


def test_actual_preset_config_values():
    p = actual_preset("vi-offline-2018")
    assert p.delay_s == 0.1 and p.preset == "vi-offline-2018"
    assert dataclasses.replace(p, delay_s=0.0, preset="default") == ActualConfig()
    with pytest.raises(ConfigError, match="cutoff_lat_hz"):
        ActualConfig(cutoff_lat_hz=150.0)  # above the 200 Hz design's Nyquist
    with pytest.raises(ConfigError, match="preset"):
        actual_preset("vi-2019")


# ----------------------------------------------------------------------------------------------
# actual_enhanced (4.6)


@pytest.mark.parametrize("model", ["filtered", "unfiltered"])
def test_actual_enhanced_sample_by_sample(turns, model):
    session, models, config, tables = turns
    from schemes.actual_enhanced import ActualEnhancedConfig

    cfg = dataclasses.replace(
        config, actual_enhanced=ActualEnhancedConfig(V=3.0, pressure_model=model)
    )
    enh = run_scheme("actual_enhanced", session, models, cfg)
    act = tables["actual"]
    col = "cueing_p_star_filtered" if model == "filtered" else "cueing_p_star"
    p = models.column(col).to_numpy()
    vi_l = act.column("pc_trunk_left").to_numpy()
    vi_r = act.column("pc_trunk_right").to_numpy()
    got_l = enh.column("pc_trunk_left").to_numpy()
    got_r = enh.column("pc_trunk_right").to_numpy()
    offset = 0.0  # the trunk pair's VI offset
    for i in range(0, len(p), 13):
        assert got_l[i] == max(offset, vi_l[i] - 3.0 * max(p[i], 0.0))
        assert got_r[i] == max(offset, vi_r[i] - 3.0 * abs(min(p[i], 0.0)))
    # the enhancement really removed something (the platform pushes at times)
    assert (got_l < vi_l).any() and (got_r < vi_r).any()
    for other in ("pc_leg_left", "pc_back_right", "pc_seat_left"):
        assert enh.column(other).equals(act.column(other))


# ----------------------------------------------------------------------------------------------
# model-based feedforward (3.2) and haptic feedforward (4.2.2)


def test_model_feedforward_split_splice_by_roots(turns):
    session, models, config, tables = turns
    p_ch = models.column("chassis_p_lat").to_numpy()
    p_cu = models.column("cueing_p_lat").to_numpy()
    p0 = ref_split_splice(p_ch, p_cu)
    table = tables["model_feedforward"]
    np.testing.assert_array_equal(table.column("p0").to_numpy(), p0)
    idx = check_pc_against_roots(table, p0, models.column("cueing_d").to_numpy(), config.bladder)
    assert len(idx) > 100


def test_model_feedforward_straight_and_consistency_by_roots(turns):
    session, models, config, tables = turns
    p_ch = models.column("chassis_p_lat").to_numpy()
    p_cu = models.column("cueing_p_lat").to_numpy()
    d = models.column("cueing_d").to_numpy()
    straight = p_ch - p_cu
    cons = ref_consistency(p_ch, p_cu, models.column("chassis_f_vest").to_numpy())
    # both branches of the consistency conditions occur on this session
    assert (cons == p_ch).any() and (cons != p_ch).any()
    for sid, p0 in (
        ("model_feedforward_straight", straight),
        ("model_feedforward_consistency", cons),
    ):
        np.testing.assert_allclose(tables[sid].column("p0").to_numpy(), p0, rtol=0, atol=1e-9)
        check_pc_against_roots(tables[sid], p0, d, config.bladder, step=53)


def test_haptic_feedforward_eps_zero_by_roots(turns):
    session, models, config, tables = turns
    p0 = ref_split_splice(
        models.column("chassis_p_star_filtered").to_numpy(),
        models.column("cueing_p_star_filtered").to_numpy(),
    )
    table = tables["haptic_feedforward"]
    np.testing.assert_array_equal(table.column("p0").to_numpy(), p0)
    check_pc_against_roots(table, p0, None, config.bladder)


@pytest.mark.parametrize("sid", ["model_feedforward", "model_feedforward_consistency"])
def test_policy_never_exceeds_chassis_or_flips_sign(turns, sid):
    """Split&Splice and Consistency: |p0| <= |p_ch| and p0 never of the other sign."""
    _, models, _, tables = turns
    p_ch = models.column("chassis_p_lat").to_numpy()
    p0 = tables[sid].column("p0").to_numpy()
    assert np.all(np.abs(p0) <= np.abs(p_ch) + 1e-9)
    assert np.all(p0 * p_ch >= 0.0)
    # the straight policy does both on the same session: the property is not vacuous
    s = tables["model_feedforward_straight"].column("p0").to_numpy()
    assert (np.abs(s) > np.abs(p_ch) + 1.0).any() and (s * p_ch < 0).any()


def test_all_pc_within_ceiling_and_clipping_reported(turns):
    session, models, config, tables = turns
    for sid, table in tables.items():
        for col in ("pc_trunk_left", "pc_trunk_right"):
            pc = table.column(col).to_numpy()
            assert np.all(pc >= 0.0) and np.all(pc <= config.bladder.ceiling_pa), (sid, col)
    low = dataclasses.replace(config, bladder=dataclasses.replace(config.bladder, ceiling_pa=4.0e4))
    for sid in ("model_feedforward_straight", "haptic_feedforward"):
        free = tables[sid]  # same scheme under the 1.5 bar ceiling: what it asks for
        asked = np.maximum(
            free.column("pc_trunk_left").to_numpy(), free.column("pc_trunk_right").to_numpy()
        )
        assert asked.max() < config.bladder.ceiling_pa  # unclipped under the default ceiling
        table = run_scheme(sid, session, models, low)
        pc = np.maximum(
            table.column("pc_trunk_left").to_numpy(), table.column("pc_trunk_right").to_numpy()
        )
        assert pc.max() == 4.0e4
        np.testing.assert_array_equal(table.column("pc_clipped").to_numpy(), asked > 4.0e4)
        assert table.column("pc_clipped").to_numpy().any()


# ----------------------------------------------------------------------------------------------
# common-ground evaluation


def test_evaluation_against_lsim_and_forward_formula(turns):
    """valve lag -> 2.32 by hand -> y -> W_hp, with scipy.signal.lsim as the reference."""
    session, models, config, tables = turns
    table = tables["model_feedforward"]
    t = models.column("t").to_numpy()
    bl, fl = config.bladder, config.filters
    d = models.column("cueing_d").to_numpy()
    p0 = np.zeros_like(t)
    for col, sign, eps in (
        ("pc_trunk_left", 1.0, np.maximum(d, 0)),
        ("pc_trunk_right", -1.0, np.maximum(-d, 0)),
    ):
        pc = table.column(col).to_numpy()
        _, lagged, _ = scipy.signal.lsim(([1.0], [fl.tau_lp, 1.0]), pc, t)
        dr = np.maximum(lagged - bl.offset_pa, 0.0) / bl.K_bl
        p0 += sign * (2 * bl.G_bl * dr / np.pi) * np.sqrt((dr + eps) / (dr + bl.r0))
    y = models.column("cueing_p_lat").to_numpy() + p0
    _, y_hp, _ = scipy.signal.lsim(([fl.tau_hp, 0.0], [fl.tau_hp, 1.0]), y, t)
    # lsim interpolates the input linearly (first-order hold) like the default "foh"
    # discretization, so both are exact for the same input: agreement to ~1e-9 of the range
    scale = np.abs(y).max()
    np.testing.assert_allclose(table.column("p0_delivered").to_numpy(), p0, atol=1e-7 * scale)
    np.testing.assert_allclose(table.column("y_total").to_numpy(), y, atol=1e-7 * scale)
    np.testing.assert_allclose(table.column("y_perceived").to_numpy(), y_hp, atol=1e-7 * scale)


def test_models_table_columns_and_perceived_reference(turns):
    session, models, config, _ = turns
    assert tuple(models.column_names) == MODEL_COLUMNS
    t = models.column("t").to_numpy()
    _, ref, _ = scipy.signal.lsim(
        ([config.filters.tau_hp, 0.0], [config.filters.tau_hp, 1.0]),
        models.column("chassis_p_lat").to_numpy(),
        t,
    )
    scale = np.abs(ref).max()
    np.testing.assert_allclose(
        models.column("chassis_p_lat_perceived").to_numpy(), ref, atol=1e-7 * scale
    )
    # 4.4 by hand
    p_star = (
        67.0 * -session.column("cueing_ay") - 67.0 * 9.81 * session.column("cueing_roll")
    ) / 0.016
    np.testing.assert_allclose(models.column("cueing_p_star").to_numpy(), p_star, rtol=1e-12)


# ----------------------------------------------------------------------------------------------
# registry


def test_registry_ids_and_errors():
    assert list(SCHEMES) == list(SCHEME_IDS)
    assert len(SCHEME_IDS) == 7
    assert resolve_scheme_ids(["model_mpc", "actual", "actual"]) == ["actual", "model_mpc"]
    assert resolve_scheme_ids(None) == list(SCHEME_IDS)
    with pytest.raises(ConfigError, match="did you mean 'actual_enhanced'"):
        resolve_scheme_ids(["actual_enhance"])


def _parquet_bytes(table) -> bytes:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd", use_dictionary=False)
    return sink.getvalue().to_pybytes()


def test_schemes_deterministic(turns):
    """Same input, same bytes (Table.equals would treat the NaN of p0 as unequal)."""
    session, models, config, tables = turns
    again = compute_models(session, config)
    assert _parquet_bytes(again) == _parquet_bytes(models)
    for sid in NON_MPC:
        assert _parquet_bytes(run_scheme(sid, session, again, config)) == _parquet_bytes(
            tables[sid]
        )
