"""The models table and the schemes' sign conventions against references built from MODEL.md.

The scheme tests of ``test_schemes.py`` read the models table and compare each scheme with a
reference computed from that same table, so a wrong wiring in ``compute_models`` (a world fed
the other world's ``a_x`` or roll, a column of the wrong variant) would pass them. Here every
column of the table is recomputed from the session's own inputs with independent tools
(``solve_ivp`` Radau on the trunk ODE written out from MODEL.md in tests/models, and
``scipy.signal.lsim`` for the filters, their transfer functions written out by hand), and one
physical case (a sustained 1 g left turn, platform at rest) is followed through every scheme
to the side of the seat that inflates.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from importers.schema import make_session
from replay.config import RunConfig
from replay.pipeline import run_scheme
from schemes.actual import ActualConfig, vi_baseline
from schemes.models.adapters import TrunkModel
from schemes.registry import SCHEME_IDS
from schemes.world_models import compute_models

G = 9.81
BAR = 1e5


def _reference_module():
    """tests/models/models_reference.py (written from MODEL.md, independent of schemes.models)."""
    path = Path(__file__).resolve().parent.parent / "models" / "models_reference.py"
    spec = importlib.util.spec_from_file_location("models_reference_for_schemes", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _two_world_session(seconds: float = 1.2):
    """Worlds with deliberately different lateral, longitudinal and roll inputs."""
    n = int(round(seconds * 1000)) + 1
    t = np.arange(n) / 1000.0
    cols = {
        "t": t,
        # chassis: a left turn building up while braking (unloads the backrest: g_N -> 0.05)
        "chassis_ay": 7.0 * np.sin(2 * np.pi * 0.6 * t) ** 2,
        "chassis_ax": -6.0 * np.sin(2 * np.pi * 0.4 * t),
        "chassis_az": np.zeros(n),
        "chassis_roll": -0.03 * np.sin(2 * np.pi * 0.5 * t),
        "chassis_pitch": np.zeros(n),
        # cueing: smaller lateral, accelerating (loads the backrest), strong tilt coordination
        "cueing_ay": 2.5 * np.sin(2 * np.pi * 0.9 * t + 0.4),
        "cueing_ax": 3.0 * np.sin(2 * np.pi * 0.7 * t),
        "cueing_az": np.zeros(n),
        "cueing_roll": 0.08 * np.sin(2 * np.pi * 0.8 * t + 1.0),
        "cueing_pitch": np.zeros(n),
    }
    return make_session(cols, {"source": "test_models_table_physics"})


def test_models_table_each_world_from_its_own_inputs():
    ref = _reference_module()
    session = _two_world_session()
    config = RunConfig()
    models = compute_models(session, config, threads=1)
    p, flt, hap = config.trunk, config.filters, config.haptic
    t = session.t
    # 3.13 written out: 0.4 (1 + 10 s) / ((1 + 5 s)(1 + 0.016 s))
    vest = (np.polymul([0.4], [10.0, 1.0]), np.polymul([5.0, 1.0], [0.016, 1.0]))
    butter = scipy.signal.butter(hap.order, 2 * math.pi * hap.cutoff_hz, analog=True)
    for w, other in (("chassis", "cueing"), ("cueing", "chassis")):
        ay, ax, roll = (session.column(f"{w}_{c}") for c in ("ay", "ax", "roll"))
        col = {c: models.column(f"{w}_{c}").to_numpy() for c in ("d", "p_lat", "p_star_filtered")}
        d, _, _, p_lat = ref.trunk_radau(t, ay, ax, roll, p, "extended")
        scale = np.abs(p_lat).max()
        # the integrator agrees with Radau (rtol 1e-9) to ~1e-5 of the peak pressure at 1 kHz
        # (schemes/models/trunk.py, measured 4e-6 here): 1e-4 leaves margin for the machine
        tol = 1e-4 * scale
        np.testing.assert_allclose(col["p_lat"], p_lat, rtol=0, atol=tol)
        np.testing.assert_allclose(col["d"], d, rtol=0, atol=1e-4 * np.abs(d).max())
        # the check discriminates: the other world's a_x (friction scale) or roll is far off
        wrong_ax = TrunkModel(p).simulate(t, ay, session.column(f"{other}_ax"), roll).p_lat
        wrong_roll = TrunkModel(p).simulate(t, ay, ax, session.column(f"{other}_roll")).p_lat
        assert np.abs(wrong_ax - p_lat).max() > 10 * tol
        assert np.abs(wrong_roll - p_lat).max() > 10 * tol
        # f_y = a_y,drv - g sin(phi) through 3.13; lsim and the default FOH are both exact for
        # the piecewise-linear input: round-off only (1e-9 of the range)
        f_y = -ay - p.g * np.sin(roll)
        _, f_ref, _ = scipy.signal.lsim(vest, f_y, t)
        np.testing.assert_allclose(
            models.column(f"{w}_f_vest").to_numpy(), f_ref, rtol=0, atol=1e-9 * np.abs(f_ref).max()
        )
        # 4.5: a_y,drv through the analog Butterworth, phi unfiltered (same exactness argument)
        _, a_f, _ = scipy.signal.lsim(butter, -ay, t)
        p_hat = (p.m * a_f - p.m * p.g * roll) / p.A
        np.testing.assert_allclose(
            col["p_star_filtered"], p_hat, rtol=0, atol=1e-9 * np.abs(p_hat).max()
        )
        # perceived pressure W_hp = tau s / (1 + tau s) of the Radau pressure: the trunk
        # tolerance passes through the high-pass (gain <= 1)
        _, perceived, _ = scipy.signal.lsim(([flt.tau_hp, 0.0], [flt.tau_hp, 1.0]), p_lat, t)
        np.testing.assert_allclose(
            models.column(f"{w}_p_lat_perceived").to_numpy(), perceived, rtol=0, atol=tol
        )
    # the original variant (2.16, 2.17) on one world: the column holds that variant
    ay, ax, roll = (session.column(f"cueing_{c}") for c in ("ay", "ax", "roll"))
    _, _, _, p_orig = ref.trunk_radau(t, ay, ax, roll, p, "original")
    np.testing.assert_allclose(
        models.column("cueing_p_lat_original").to_numpy(),
        p_orig,
        rtol=0,
        atol=1e-4 * np.abs(p_orig).max(),
    )


@pytest.fixture(scope="module")
def left_turn():
    """A 1 g left turn (a_y = +9.81) held for 7 s on the chassis; the platform stays at rest."""
    n = 8001
    t = np.arange(n) / 1000.0
    z = np.zeros(n)
    ay = G * np.clip((t - 0.5) / 0.5, 0.0, 1.0)
    cols = {"t": t}
    for w in ("chassis", "cueing"):
        cols |= {f"{w}_ax": z, f"{w}_ay": ay if w == "chassis" else z, f"{w}_az": z}
        cols |= {f"{w}_roll": z, f"{w}_pitch": z}
    session = make_session(cols, {"source": "test_models_table_physics left turn"})
    config = RunConfig()
    models = compute_models(session, config, threads=1)
    return session, models, config


def test_one_g_left_turn_presses_the_right_side_in_every_scheme(left_turn):
    """MODEL.md's sanity figures and sign conventions, end to end.

    a_y = +9.81 (left turn) pushes the driver right: d ~ -0.060 m, p_lat ~ -41 kPa (negative =
    the right side, bladder 5), and 41 kPa needs ~1.09 bar in that bladder. Every scheme must
    inflate the right bladder, leave the left one at (or below) its offset, and deliver a
    negative contact pressure.
    """
    session, models, config = left_turn
    bl = config.bladder
    d = models.column("chassis_d").to_numpy()[-1]
    p_ch = models.column("chassis_p_lat").to_numpy()[-1]
    # MODEL.md gives these to two significant figures
    assert d == pytest.approx(-0.060, abs=5e-4)
    assert p_ch == pytest.approx(-41e3, abs=5e2)
    p_star = models.column("chassis_p_star").to_numpy()[-1]
    assert p_star == pytest.approx(-67.0 * G / 0.016, rel=1e-12)  # 4.4 by hand
    assert models.column("chassis_f_vest").to_numpy()[-1] < 0  # pushed right
    assert not models.column("cueing_p_lat").to_numpy().any()  # platform at rest

    for sid in SCHEME_IDS:
        table = run_scheme(sid, session, models, config)
        pcl = table.column("pc_trunk_left").to_numpy()[-1]
        pcr = table.column("pc_trunk_right").to_numpy()[-1]
        delivered = table.column("p0_delivered").to_numpy()[-1]
        assert pcr > bl.offset_pa and pcl <= bl.offset_pa, sid
        assert delivered < -30e3, sid
        if sid in ("actual", "actual_enhanced"):
            # 1.4 * 1.27 * 1^0.8 = 1.778 bar asked on the right, clipped to 1.5; left 0 - ...
            assert (pcl, pcr) == (0.0, 1.5 * BAR), sid
            assert table.column("pc_clipped").to_numpy()[-1], sid
        elif sid == "model_mpc":
            # w_p p0^2 pulls p0 slightly towards 0: within 1 % of the chassis pressure
            assert delivered == pytest.approx(p_ch, rel=1e-2)
        else:
            # MODEL.md: 41 kPa -> 1.09 bar (two decimals; p_ch is 40.7 kPa, p* 41.08 kPa)
            assert pcr == pytest.approx(1.09 * BAR, abs=0.01 * BAR), sid
            assert pcl == bl.offset_pa, sid
            # valve settled (7 s >> tau_lp) and forward(inverse) is exact: delivered = asked
            want = p_star if sid == "haptic_feedforward" else p_ch
            assert delivered == pytest.approx(want, rel=1e-9), sid


def test_vi_seat_pan_pair_follows_the_vertical_axis():
    """Seat pan (7, 8) with a non-zero gain: f_z = -a_z/g through the 5 Hz design run at 1 kHz.

    The default seat gain is 0, so the other VI tests never see the vertical channel; scipy's
    first-order Butterworth at 25 Hz (5 Hz designed for 200 Hz, run at 1 kHz, MODEL.md) and
    the pair formula written out here are the reference.
    """
    n = 3001
    t = np.arange(n) / 1000.0
    az = 4.0 * np.sin(2 * np.pi * 2.0 * t) + 1.5 * np.sin(2 * np.pi * 31.0 * t)
    ay = -5.0 * np.sin(2 * np.pi * 0.5 * t)
    ax = np.zeros(n)
    cfg = dataclasses.replace(ActualConfig(), seat_gain=0.5, seat_offset_bar=0.3, seat_asym=0.2)
    out = vi_baseline(t, ax, ay, az, cfg)

    def lowpass(x, fc):
        b, a = scipy.signal.butter(1, fc, fs=1000.0)
        return np.clip(scipy.signal.lfilter(b, a, x), -5.0, 5.0)

    fz = lowpass(-az / G, 25.0)
    fy = lowpass(-ay / G, 3.5)
    base = 0.3 + 1.4 * 0.5 * np.sign(fz) * np.abs(fz) ** 1.1
    with np.errstate(divide="ignore", invalid="ignore"):
        ang = np.where((fz == 0) & (fy == 0), 0.0, np.arctan(fy / np.abs(fz)))
    skew = base * 0.2 * (2 / np.pi) * ang
    # same filters, coefficients from two formulas: round-off (1e-12 relative) with margin
    for side, want in (("left", base + skew), ("right", base - skew)):
        np.testing.assert_allclose(
            out[f"pc_seat_{side}"], np.clip(want, 0.0, 1.5) * BAR, rtol=1e-9, atol=1e-6
        )
    # the 31 Hz component really distinguishes 25 Hz from the other axes' cut-offs
    assert np.abs(lowpass(-az / G, 20.0) - fz).max() > 1e-3
