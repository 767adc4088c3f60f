"""ROS logs read directly: ROS 1 ``.bag``, ROS 2 bag folders (sqlite3 and mcap storage), ROS 1
messages inside MCAP; ``sensor_msgs/Imu`` found by message type whatever the topic name, and
gravity removed as REP-145 says (the specific force holds +g).

Every file is written by the real libraries (``rosbags`` writers and serializers, the ``mcap``
Writer with the ``ros1msg`` schema text ``rosbags`` generates); the expected kinematic
accelerations and angles are the analytic inputs, independent of asreplay's gravity and
quaternion code.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from importers import inspect_session, load_session
from importers.plausibility import G0
from replay.errors import SessionError

RATE_HZ = 200.0
DURATION_S = 6.0
T0_NS = 1_700_000_000_000_000_000


def _truth(t: np.ndarray, world: str = "chassis") -> dict[str, np.ndarray]:
    k = 1.0 if world == "chassis" else 0.2
    return {
        "ax": k * 1.2 * np.sin(2 * np.pi * 0.3 * t),
        "ay": k * 4.0 * np.sin(2 * np.pi * 0.5 * t),
        "az": k * 0.3 * np.sin(2 * np.pi * 1.1 * t),
        "roll": k * 0.04 * np.sin(2 * np.pi * 0.5 * t + 0.2),
        "pitch": k * -0.02 * np.sin(2 * np.pi * 0.3 * t),
        "yaw": 0.1 * t,
        "wz": np.full_like(t, 0.1),
    }


def _quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Tait-Bryan angles to (x, y, z, w), written out (not asreplay's code)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def _specific_force(a: np.ndarray, roll: float, pitch: float) -> np.ndarray:
    """f = a + R^T [0, 0, g]: gravity seen in the body frame (yaw does not matter)."""
    g_body = G0 * np.array(
        [-math.sin(pitch), math.sin(roll) * math.cos(pitch), math.cos(roll) * math.cos(pitch)]
    )
    return a + g_body


def _imu_messages(store, world: str = "chassis", zero_orientation: bool = False):  # noqa: ANN001, ANN202
    Imu = store.types["sensor_msgs/msg/Imu"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    n = int(DURATION_S * RATE_HZ) + 1
    t = np.arange(n) / RATE_HZ
    tr = _truth(t, world)
    ros1 = "seq" in {f for f in Header.__dataclass_fields__}
    for i in range(n):
        tns = T0_NS + i * 5_000_000
        stamp = Time(sec=tns // 1_000_000_000, nanosec=tns % 1_000_000_000)
        hdr = (
            Header(seq=i, stamp=stamp, frame_id="imu")
            if ros1
            else Header(stamp=stamp, frame_id="imu")
        )
        q = (
            (0.0, 0.0, 0.0, 0.0)
            if zero_orientation
            else _quat(tr["roll"][i], tr["pitch"][i], tr["yaw"][i])
        )
        f = _specific_force(
            np.array([tr["ax"][i], tr["ay"][i], tr["az"][i]]), tr["roll"][i], tr["pitch"][i]
        )
        cov = np.zeros(9)
        msg = Imu(
            header=hdr,
            orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
            orientation_covariance=cov if not zero_orientation else np.array([-1.0, *[0.0] * 8]),
            angular_velocity=Vector3(x=0.0, y=0.0, z=float(tr["wz"][i])),
            angular_velocity_covariance=cov,
            linear_acceleration=Vector3(x=float(f[0]), y=float(f[1]), z=float(f[2])),
            linear_acceleration_covariance=cov,
        )
        yield tns, msg


def write_ros1_bag(path: Path, topics: dict[str, str], zero_orientation: bool = False) -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as w:
        conns = {t: w.add_connection(t, "sensor_msgs/msg/Imu", typestore=store) for t in topics}
        streams = {
            t: list(_imu_messages(store, world, zero_orientation)) for t, world in topics.items()
        }
        for t, msgs in streams.items():
            for tns, msg in msgs:
                w.write(conns[t], tns, store.serialize_ros1(msg, "sensor_msgs/msg/Imu"))
    return path


def write_ros2_bag(path: Path, topics: dict[str, str], storage: str = "sqlite3") -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    with Writer(path, version=8, storage_plugin=plugin) as w:
        for t, world in topics.items():
            conn = w.add_connection(t, "sensor_msgs/msg/Imu", typestore=store)
            for tns, msg in _imu_messages(store, world):
                w.write(conn, tns, store.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    return path


def write_ros1_mcap(path: Path, topic: str) -> Path:
    """ROS 1 messages in MCAP: ``ros1`` encoding, the ``ros1msg`` concatenated definition."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    msgdef, _ = store.generate_msgdef("sensor_msgs/msg/Imu")
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros1", library="asreplay-tests")
        sid = w.register_schema(name="sensor_msgs/Imu", encoding="ros1msg", data=msgdef.encode())
        cid = w.register_channel(topic=topic, message_encoding="ros1", schema_id=sid)
        for i, (tns, msg) in enumerate(_imu_messages(store)):
            data = store.serialize_ros1(msg, "sensor_msgs/msg/Imu")
            w.add_message(cid, log_time=tns, publish_time=tns, data=bytes(data), sequence=i)
        w.finish()
    return path


def _assert_world(session, world: str = "chassis") -> None:  # noqa: ANN001
    t = session.t
    tr = _truth(t, world)
    for c in ("ax", "ay", "az"):
        # gravity removed through the message's own quaternion: float round-off only
        np.testing.assert_allclose(session.column(f"{world}_{c}"), tr[c], atol=1e-6, err_msg=c)
    for c in ("roll", "pitch"):
        np.testing.assert_allclose(session.column(f"{world}_{c}"), tr[c], atol=1e-6, err_msg=c)


def test_ros1_bag_imu_found_by_type_on_any_topic(tmp_path: Path) -> None:
    path = write_ros1_bag(tmp_path / "drive.bag", {"/xsens/data": "chassis"})
    ins = inspect_session(path)
    assert ins.format == "rosbag" and ins.mapping == "sensor_msgs/Imu by type"
    assert ins.found["chassis_ax"][0] == "/xsens/data.linear_acceleration.x"
    s = load_session(path, rate_hz=RATE_HZ)
    _assert_world(s)
    assert s.metadata["platform_simulated"] is True
    assert s.metadata["plausibility"]["findings"] == []
    np.testing.assert_allclose(s.column("chassis_yaw_rate"), 0.1, atol=1e-12)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_folder_two_imus_told_apart_by_name(tmp_path: Path, storage: str) -> None:
    bag = write_ros2_bag(
        tmp_path / "bag", {"/car/imu": "chassis", "/motion_platform/imu": "cueing"}, storage
    )
    s = load_session(bag, rate_hz=RATE_HZ)
    _assert_world(s, "chassis")
    _assert_world(s, "cueing")
    assert s.metadata["platform_simulated"] is False
    if storage == "sqlite3":  # the .db3 file inside the folder names the bag too
        (db3,) = bag.glob("*.db3")
        assert load_session(db3, rate_hz=RATE_HZ).metadata["format"] == "rosbag"


def test_two_imus_whose_names_do_not_say_ask_for_a_mapping(tmp_path: Path) -> None:
    path = write_ros1_bag(tmp_path / "two.bag", {"/imu_a": "chassis", "/imu_b": "cueing"})
    with pytest.raises(SessionError, match="do not say which is the vehicle"):
        load_session(path)


def test_ros1_messages_inside_mcap(tmp_path: Path) -> None:
    path = write_ros1_mcap(tmp_path / "ros1.mcap", "/vehicle/imu")
    s = load_session(path, rate_hz=RATE_HZ)
    _assert_world(s)
    # header stamps equal the log times here: the same session either way
    h = load_session(path, rate_hz=RATE_HZ, time_source="header")
    np.testing.assert_array_equal(h.column("chassis_ay"), s.column("chassis_ay"))


def test_an_imu_without_orientation_is_refused_not_imported_with_gravity(tmp_path: Path) -> None:
    path = write_ros1_bag(tmp_path / "noq.bag", {"/imu": "chassis"}, zero_orientation=True)
    with pytest.raises(SessionError, match="has norm 0") as err:
        load_session(path)
    assert "/imu.orientation" in str(err.value) and "orientation_covariance" in str(err.value)


def test_cli_runs_a_ros2_bag_folder(tmp_path: Path) -> None:
    import json

    from typer.testing import CliRunner

    from replay.cli import _route, app

    bag = write_ros2_bag(tmp_path / "bag", {"/car/imu": "chassis"})
    out = tmp_path / "run"
    r = CliRunner().invoke(
        app, _route(["run", str(bag), "--out", str(out), "--schemes", "actual", "-q"])
    )
    assert r.exit_code == 0, r.output
    info = json.loads((out / "run.json").read_text())
    assert info["session"]["metadata"]["format"] == "rosbag"
    assert info["input"]["size_bytes"] == sum(
        p.stat().st_size for p in bag.rglob("*") if p.is_file()
    )
