"""Files written by other libraries import correctly.

Expected values come from the writer's side, computed independently of the importer:
quaternions and gravity by ``scipy.spatial.transform.Rotation``, unit factors from their
definitions (1 g = 9.80665 m/s^2, CGPM 1901; 1 deg = pi/180 rad).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from importers import inspect_session, load_session
from tests.importers import writers as W

G0 = 9.80665
IMU_HZ = 200.0
DUR = 3.0
LATENCY_NS = 3_000_000  # log_time - header stamp
T0_NS = 1_700_000_000_000_000_000

ROS2_IMU_MSGDEF = """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""


def imu_truth(t: np.ndarray, world: str) -> dict[str, np.ndarray]:
    """Kinematic accelerations and attitude of a body, its quaternion and specific force."""
    sig = W.chassis(t) if world == "chassis" else W.cueing(t)
    roll, pitch = sig[f"{world}_roll"], sig[f"{world}_pitch"]
    yaw = 0.3 * np.sin(2 * np.pi * 0.05 * t)
    rot = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]))
    acc = np.column_stack([sig[f"{world}_ax"], sig[f"{world}_ay"], sig[f"{world}_az"]])
    # what an accelerometer reads: f = a - R^T g_world, g_world = (0, 0, -g0)
    force = acc + rot.inv().apply([0.0, 0.0, G0])
    return {
        "quat": rot.as_quat(),  # x, y, z, w
        "force": force,
        "gyro_z": sig.get("chassis_yaw_rate", np.zeros_like(t)),
        **{k: v for k, v in sig.items() if k.startswith(world)},
    }


def _imu_times() -> tuple[np.ndarray, np.ndarray]:
    n = int(DUR * IMU_HZ) + 1
    rel = np.arange(n) * int(1e9 / IMU_HZ)
    return rel / 1e9, T0_NS + rel


def write_ros2_imu_mcap(path: Path) -> Path:
    """sensor_msgs/msg/Imu on /vehicle/imu and /platform/imu with mcap-ros2-support."""
    from mcap_ros2.writer import Writer

    t, tns = _imu_times()
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef("sensor_msgs/msg/Imu", ROS2_IMU_MSGDEF)
        for topic, world in (("/vehicle/imu", "chassis"), ("/platform/imu", "cueing")):
            tr = imu_truth(t, world)
            for i in range(t.size):
                stamp = int(tns[i]) - LATENCY_NS
                q, f = tr["quat"][i], tr["force"][i]
                msg = {
                    "header": {
                        "stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9},
                        "frame_id": world,
                    },
                    "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
                    "orientation_covariance": [0.0] * 9,
                    "angular_velocity": {"x": 0.0, "y": 0.0, "z": float(tr["gyro_z"][i])},
                    "angular_velocity_covariance": [0.0] * 9,
                    "linear_acceleration": {"x": f[0], "y": f[1], "z": f[2]},
                    "linear_acceleration_covariance": [0.0] * 9,
                }
                w.write_message(topic, schema, msg, log_time=int(tns[i]), publish_time=int(tns[i]))
        w.finish()
    return path


def write_rosbags_imu(folder: Path) -> Path:
    """The same topics as a rosbag2 with MCAP storage, written by rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Imu = ts.types["sensor_msgs/msg/Imu"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    t, tns = _imu_times()
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for topic, world in (("/vehicle/imu", "chassis"), ("/platform/imu", "cueing")):
            conn = w.add_connection(topic, "sensor_msgs/msg/Imu", typestore=ts)
            tr = imu_truth(t, world)
            for i in range(t.size):
                stamp = int(tns[i]) - LATENCY_NS
                q, f = tr["quat"][i], tr["force"][i]
                msg = Imu(
                    header=Header(
                        stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=world
                    ),
                    orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
                    orientation_covariance=np.zeros(9),
                    angular_velocity=Vector3(x=0.0, y=0.0, z=float(tr["gyro_z"][i])),
                    angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=Vector3(x=f[0], y=f[1], z=f[2]),
                    linear_acceleration_covariance=np.zeros(9),
                )
                w.write(conn, int(tns[i]), ts.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    (mcap,) = folder.glob("*.mcap")
    return mcap


def check_imu_session(path: Path, time_source: str = "log_time") -> None:
    s = load_session(path, rate_hz=IMU_HZ, time_source=time_source)
    assert s.metadata["mapping"]["name"] == "ros2-imu"
    t = s.t
    for world in ("chassis", "cueing"):
        truth = imu_truth(t, world)
        for c in ("ax", "ay", "az", "roll", "pitch"):
            # samples fall on the output clock; quaternion -> angles and gravity removal are
            # float64 round trips through scipy's Rotation: 1e-12
            np.testing.assert_allclose(
                s.column(f"{world}_{c}"),
                truth[f"{world}_{c}"],
                rtol=0,
                atol=1e-12,
                err_msg=f"{world}_{c}",
            )
    np.testing.assert_allclose(
        s.column("chassis_yaw_rate"), W.chassis(t)["chassis_yaw_rate"], atol=1e-12
    )


def test_ros2_imu_written_by_mcap_ros2(tmp_path: Path) -> None:
    path = write_ros2_imu_mcap(tmp_path / "imu.mcap")
    check_imu_session(path)
    check_imu_session(path, time_source="header")


def test_ros2_imu_written_by_rosbags(tmp_path: Path) -> None:
    path = write_rosbags_imu(tmp_path / "bag")
    check_imu_session(path)


def test_header_stamps_differ_from_log_time(tmp_path: Path) -> None:
    path = write_ros2_imu_mcap(tmp_path / "imu.mcap")
    a = load_session(path, rate_hz=IMU_HZ)
    b = load_session(path, rate_hz=IMU_HZ, time_source="header")
    assert (
        a.metadata["reader"]["time_origin_ns"] - b.metadata["reader"]["time_origin_ns"]
        == LATENCY_NS
    )
    assert b.metadata["time_source"] == "header"


def test_foxglove_protobuf(tmp_path: Path) -> None:
    """foxglove.JointStates (platform joints: surge, sway, heave, roll, pitch) carry the
    platform's accelerations and angles; foxglove.PoseInFrame the vehicle's attitude and
    foxglove.Vector3 its accelerations. A mapping TOML says where each channel is."""
    from foxglove_schemas_protobuf.JointState_pb2 import JointState
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from mcap_protobuf.writer import Writer

    t, tns = _imu_times()
    veh = imu_truth(t, "chassis")
    cue = W.cueing(t)
    path = tmp_path / "fox.mcap"
    with open(path, "wb") as fh, Writer(fh) as w:
        for i in range(t.size):
            lt = int(tns[i])
            q = veh["quat"][i]
            pose = PoseInFrame(frame_id="world")
            pose.timestamp.FromNanoseconds(lt)
            pose.pose.orientation.x, pose.pose.orientation.y = q[0], q[1]
            pose.pose.orientation.z, pose.pose.orientation.w = q[2], q[3]
            w.write_message("/vehicle/pose", pose, log_time=lt, publish_time=lt)
            acc = Vector3(x=veh["chassis_ax"][i], y=veh["chassis_ay"][i], z=veh["chassis_az"][i])
            w.write_message("/vehicle/accel", acc, log_time=lt, publish_time=lt)
            js = JointStates()
            js.timestamp.FromNanoseconds(lt)
            for name in ("surge", "sway", "heave"):
                axis = {"surge": "ax", "sway": "ay", "heave": "az"}[name]
                js.joints.append(
                    JointState(name=name, position=0.0, acceleration=cue[f"cueing_{axis}"][i])
                )
            for name in ("roll", "pitch"):
                js.joints.append(JointState(name=name, position=cue[f"cueing_{name}"][i]))
            w.write_message("/platform/joints", js, log_time=lt, publish_time=lt)
    mapping = tmp_path / "fox.toml"
    lines = ['name = "foxglove-test"']
    for c, axis in zip(("ax", "ay", "az"), "xyz", strict=True):
        lines += [
            f"[channels.chassis_{c}]",
            'source = "/vehicle/accel"',
            f'field = "{axis}"',
            'unit = "m/s^2"',
        ]
    for c in ("roll", "pitch"):
        lines += [
            f"[channels.chassis_{c}]",
            'source = "/vehicle/pose"',
            'field = "pose.orientation"',
            f'derive = "quaternion_{c}"',
        ]
    for k, c in enumerate(("ax", "ay", "az")):
        lines += [
            f"[channels.cueing_{c}]",
            'source = "/platform/joints"',
            f'field = "joints[{k}].acceleration"',
            'unit = "m/s^2"',
        ]
    for k, c in enumerate(("roll", "pitch"), start=3):
        lines += [
            f"[channels.cueing_{c}]",
            'source = "/platform/joints"',
            f'field = "joints[{k}].position"',
            'unit = "rad"',
        ]
    mapping.write_text("\n".join(lines) + "\n")
    from replay.errors import SessionError

    # foxglove.Vector3 has no stamp: header time is refused, naming the topic
    with pytest.raises(SessionError, match="topic /vehicle/accel has no header stamp"):
        load_session(path, mapping=mapping, rate_hz=IMU_HZ, time_source="header")
    s = load_session(path, mapping=mapping, rate_hz=IMU_HZ)
    for world, truth in (("chassis", veh), ("cueing", cue)):
        for c in ("ax", "ay", "az", "roll", "pitch"):
            # protobuf doubles are exact; the angles go through the quaternion: 1e-12
            np.testing.assert_allclose(
                s.column(f"{world}_{c}"), truth[f"{world}_{c}"][: s.table.num_rows], atol=1e-12
            )
    assert s.metadata["reader"]["topics"]["/platform/joints"]["schema"] == "foxglove.JointStates"


VI_NAMES = {
    "chassis_ax": ("chassis_accelerations.longitudinal", "g"),
    "chassis_ay": ("chassis_accelerations.lateral", "g"),
    "chassis_az": ("chassis_accelerations.vertical", "g"),
    "chassis_roll": ("chassis_displacements.roll", "deg"),
    "chassis_pitch": ("chassis_displacements.pitch", "deg"),
    "cueing_ax": ("cueing_acceleration.longitudinal", "g"),
    "cueing_ay": ("cueing_acceleration.lateral", "g"),
    "cueing_az": ("cueing_acceleration.vertical", "g"),
    "cueing_roll": ("cueing_position.roll", "deg"),
    "cueing_pitch": ("cueing_position.pitch", "deg"),
}


def vi_values(t: np.ndarray) -> dict[str, np.ndarray]:
    """The canonical signals in VI-grade units (g, deg) under VI-grade names."""
    sig = {**W.chassis(t), **W.cueing(t)}
    out = {}
    for canon, (name, unit) in VI_NAMES.items():
        out[name] = sig[canon] / G0 if unit == "g" else np.degrees(sig[canon])
    return out


def check_vi_session(path: Path, rate: float, filtered: tuple[str, ...] = ()) -> None:
    s = load_session(path, rate_hz=rate)
    assert s.metadata["mapping"]["name"] == "vi-grade"
    sig = {**W.chassis(s.t), **W.cueing(s.t)}
    for canon in VI_NAMES:
        got, want = s.column(canon), sig[canon]
        if canon in filtered:
            # downsampled through the anti-alias Butterworth (cutoff 0.4 x rate): its gain at
            # the signals' <= 1.3 Hz is 1 - (1.3/80)^8; what remains is the zero-phase
            # filter's start/end transient, gone after 0.1 s
            np.testing.assert_allclose(got[20:-20], want[20:-20], atol=1e-9, err_msg=canon)
            np.testing.assert_allclose(got, want, atol=1e-5, err_msg=canon)
            continue
        # g and deg factors are exact definitions; the two multiplications cost 1 ulp each
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15, err_msg=canon)


def test_mdf4_by_asammdf_with_units(tmp_path: Path) -> None:
    """MDF4 with VI-grade names; the units are stored in the file (g, deg) and honoured."""
    from asammdf import MDF, Signal

    t = np.arange(601) / 200.0
    vals = vi_values(t)
    mdf = MDF(version="4.10")
    units = {name: unit for name, unit in VI_NAMES.values()}
    # vehicle and platform in two channel groups of different rates: 200 Hz and 400 Hz
    t2 = np.arange(1201) / 400.0
    vals2 = vi_values(t2)
    mdf.append([Signal(vals[n], t, name=n, unit=units[n]) for n in vals if n.startswith("chassis")])
    mdf.append(
        [Signal(vals2[n], t2, name=n, unit=units[n]) for n in vals2 if n.startswith("cueing")]
    )
    path = tmp_path / "vi.mf4"
    mdf.save(path, overwrite=True)
    mdf.close()
    check_vi_session(path, 200.0, filtered=tuple(c for c in VI_NAMES if c.startswith("cueing")))
    s = load_session(path, rate_hz=200.0)
    assert s.metadata["channels"]["chassis_ay"]["unit_from"] == "file"
    assert "anti-alias" in s.metadata["resampling"]["channels"]["cueing_ay"]["action"]


def test_mat_v5_structs_by_scipy(tmp_path: Path) -> None:
    from scipy.io import savemat

    t = np.arange(601) / 200.0
    vals = vi_values(t)
    structs: dict[str, dict[str, np.ndarray]] = {"time": {"TIME": t}}
    for name, v in vals.items():
        group, fld = name.split(".")
        structs.setdefault(group, {})[fld] = v
    path = tmp_path / "vi.mat"
    savemat(path, structs)
    check_vi_session(path, 200.0)


def test_mat_v73_by_hdf5storage_prefixed_names(tmp_path: Path) -> None:
    """v7.3 (HDF5) with `in_`-prefixed, `_`-separated VI names."""
    import hdf5storage

    t = np.arange(601) / 200.0
    vals = {"in_" + k.replace(".", "_"): v for k, v in vi_values(t).items()}
    path = tmp_path / "vi73.mat"
    hdf5storage.savemat(str(path), {"time_TIME": t, **vals}, fmt="7.3", store_python_metadata=False)
    check_vi_session(path, 200.0)


def test_csv_semicolon_comma_decimals_duplicates_units_row(tmp_path: Path) -> None:
    t = np.arange(401) / 100.0
    vals = vi_values(t)
    names = ["time.TIME", *vals, "chassis_accelerations.lateral"]  # a duplicated column
    units = ["[s]", *[f"[{VI_NAMES_BY_NAME[n]}]" for n in vals], "[g]"]
    rows = [";".join(names), ";".join(units)]
    for i in range(t.size):
        fields = [repr(float(t[i])), *[repr(float(vals[n][i])) for n in vals], "0.0"]
        rows.append(";".join(f.replace(".", ",") for f in fields))
    path = tmp_path / "vi.csv"
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    with pytest.warns(UserWarning, match="more than once"):
        check_vi_session(path, 100.0)
    insp = inspect_session(path)
    assert "chassis_accelerations.lateral#2" in insp.render()
    assert insp.mapping == "vi-grade"


VI_NAMES_BY_NAME = {name: unit for name, unit in VI_NAMES.values()}
