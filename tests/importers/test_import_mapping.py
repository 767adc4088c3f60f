"""Units, mappings, derivations and presets."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from importers import load_session
from importers import mapping as M
from importers import units as U
from replay.errors import ConfigError, SessionError
from tests.importers import writers as W


@pytest.mark.parametrize(
    ("unit", "dim", "si"),
    [
        ("g", "acceleration", 9.80665),  # standard gravity, CGPM 1901 (exact)
        ("m/s^2", "acceleration", 1.0),
        ("deg", "angle", math.pi / 180.0),
        ("rad", "angle", 1.0),
        ("deg/s", "angular_velocity", math.pi / 180.0),
        ("km/h", "speed", 1000.0 / 3600.0),
        ("mph", "speed", 1609.344 / 3600.0),  # international mile, 1959 (exact)
        ("bar", "pressure", 1e5),
        ("kPa", "pressure", 1e3),
        ("Pa", "pressure", 1.0),
        ("psi", "pressure", 0.45359237 * 9.80665 / 0.0254**2),  # lbf/in^2 from its definition
        ("ms", "time", 1e-3),
        ("us", "time", 1e-6),
        ("ns", "time", 1e-9),
        ("mm", "length", 1e-3),
    ],
)
def test_unit_factors_match_definitions(unit: str, dim: str, si: float) -> None:
    assert U.factor(unit, dim) == pytest.approx(si, rel=1e-15)


def test_unknown_and_mismatched_units() -> None:
    with pytest.raises(SessionError, match="unknown unit 'stone'; known units: .*km/h"):
        U.factor("stone")
    with pytest.raises(
        SessionError, match="'deg' is a angle, but this channel is a acceleration.*m/s\\^2"
    ):
        U.factor("deg", "acceleration")


def test_quaternion_angles_match_scipy() -> None:
    rng = np.random.default_rng(3)
    eul = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, 500),
            rng.uniform(-1.5, 1.5, 500),
            rng.uniform(-np.pi, np.pi, 500),
        ]
    )
    q = Rotation.from_euler("ZYX", eul).as_quat()  # x, y, z, w
    roll, pitch = M.quaternion_roll_pitch(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    ref = Rotation.from_quat(q).as_euler("ZYX")
    # two implementations of the same trigonometry in float64: 1e-12
    np.testing.assert_allclose(roll, ref[:, 2], atol=1e-12)
    np.testing.assert_allclose(pitch, ref[:, 1], atol=1e-12)
    for k, axis in enumerate("xyz"):
        g = M.gravity_in_body(q[:, 0], q[:, 1], q[:, 2], q[:, 3], axis)
        np.testing.assert_allclose(
            g, Rotation.from_quat(q).inv().apply([0, 0, U.G0])[:, k], atol=1e-12
        )


def test_left_side_up_is_positive_roll() -> None:
    """ISO 8855 / REP-103: a rotation about +x (forward) lifts the +y (left) side."""
    q = Rotation.from_euler("x", 0.1).as_quat()
    roll, _ = M.quaternion_roll_pitch(*q)
    assert roll == pytest.approx(0.1)
    assert Rotation.from_quat(q).apply([0, 1, 0])[2] > 0  # the left side went up


def test_mapping_keys_are_checked(tmp_path: Path) -> None:
    p = tmp_path / "m.toml"
    p.write_text('[channels.chassis_ay]\nsorce = "ay"\n')
    with pytest.raises(ConfigError, match="unknown key 'sorce' \\(did you mean 'source'\\?\\)"):
        M.load_mapping(p)
    p.write_text('[channels.chasis_ay]\nsource = "ay"\n')
    with pytest.raises(
        ConfigError, match="not a canonical channel \\(did you mean 'chassis_ay'\\?\\)"
    ):
        M.load_mapping(p)
    p.write_text('[channels.chassis_ay]\nsource = "ay"\nsign = 2\n')
    with pytest.raises(ConfigError, match="sign must be 1 or -1"):
        M.load_mapping(p)
    with pytest.raises(
        ConfigError, match="no mapping preset 'vi-grad' \\(did you mean 'vi-grade'\\?\\)"
    ):
        M.get_mapping("vi-grad")


def test_presets_parse() -> None:
    assert set(M.preset_names()) >= {"asreplay", "ros2-imu", "vi-grade", "canonical"}
    for name in M.preset_names():
        m = M.preset(name)
        assert set(m.channels) >= {
            "chassis_ax",
            "chassis_ay",
            "chassis_az",
            "chassis_roll",
            "chassis_pitch",
        }


def test_scale_sign_offset_units_time_unit_and_extras(tmp_path: Path) -> None:
    """A CSV in lab units: time in ms, lateral acceleration in g with y pointing right,
    roll in deg (right side up), a pressure in kPa and an extra channel."""
    t = np.arange(501) / 250.0
    sig = {**W.chassis(t), **W.cueing(t)}
    cols = {
        "Zeit": t * 1e3,
        "ax": sig["chassis_ax"],
        "ay_right": -sig["chassis_ay"] / U.G0,
        "az": sig["chassis_az"] + 9.81,
        "roll_right": -np.degrees(sig["chassis_roll"]),
        "pitch": sig["chassis_pitch"],
        "steer": 0.1 * t,
        "p2": 123.0 + t,
        **{k: v for k, v in sig.items() if k.startswith("cueing")},
    }
    path = W.write_csv(tmp_path / "lab.csv", cols)
    mapping = tmp_path / "lab.toml"
    mapping.write_text(
        """
name = "lab"
[time]
source = "Zeit"
unit = "ms"
[channels.chassis_ax]
source = "ax"
[channels.chassis_ay]
source = "ay_right"
unit = "g"
sign = -1
[channels.chassis_az]
source = "az"
offset = -9.81
[channels.chassis_roll]
source = "roll_right"
unit = "deg"
sign = -1
[channels.chassis_pitch]
source = "pitch"
unit = "rad"
[channels.recorded_pc_2]
source = "p2"
unit = "kPa"
[channels.extra_steer]
source = "steer"
unit = "rad"
[channels.cueing_ax]
source = "cueing_ax"
[channels.cueing_ay]
source = "cueing_ay"
[channels.cueing_az]
source = "cueing_az"
[channels.cueing_roll]
source = "cueing_roll"
[channels.cueing_pitch]
source = "cueing_pitch"
"""
    )
    s = load_session(path, mapping=mapping, rate_hz=250.0)
    assert s.duration_s == pytest.approx(2.0, abs=1e-12)
    ref = {**W.chassis(s.t), **W.cueing(s.t)}
    for c in (
        "chassis_ax",
        "chassis_ay",
        "chassis_az",
        "chassis_roll",
        "chassis_pitch",
        "cueing_ay",
    ):
        # decimal text (repr) and one or two float64 operations: 1e-12 absolute
        np.testing.assert_allclose(s.column(c), ref[c], atol=1e-12, err_msg=c)
    np.testing.assert_allclose(s.column("recorded_pc_2"), (123.0 + s.t) * 1e3, rtol=1e-15)
    np.testing.assert_allclose(s.column("extra_steer"), 0.1 * s.t, atol=1e-15)
    assert s.metadata["channels"]["chassis_ay"] == {
        "from": "ay_right",
        "unit": "g",
        "unit_from": "mapping",
        "sign": -1.0,
    }
    assert s.metadata["time_unit"] == "ms"


def test_lenient_names(tmp_path: Path) -> None:
    """VI-grade names match case-, separator- and in_-prefix-insensitively."""
    t = np.arange(201) / 100.0
    sig = {**W.chassis(t), **W.cueing(t)}
    cols = {"TIME": t}
    from tests.importers.test_import_foreign import VI_NAMES

    for canon, (name, unit) in VI_NAMES.items():
        key = "IN_" + name.upper().replace(".", "/")
        cols[key] = sig[canon] / U.G0 if unit == "g" else np.degrees(sig[canon])
    s = load_session(W.write_parquet(tmp_path / "x.parquet", cols), rate_hz=100.0)
    assert s.metadata["mapping"]["name"] == "vi-grade"
    np.testing.assert_allclose(
        s.column("chassis_ay"), W.chassis(s.t)["chassis_ay"], rtol=1e-14, atol=1e-15
    )
