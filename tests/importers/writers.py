"""Test-data writers: files in each format, written by the format's own library.

Signals are analytic (sines of a few Hz) so tests can compare imported columns against the
exact values on the output clock.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

VEHICLE_HZ, PLATFORM_HZ, SEAT_HZ = 500.0, 1000.0, 100.0


def chassis(t: np.ndarray) -> dict[str, np.ndarray]:
    """Smooth vehicle signals [SI] (content <= 1.3 Hz: linear interpolation error ~1e-6)."""
    return {
        "chassis_ax": 2.0 * np.sin(2 * np.pi * 0.3 * t),
        "chassis_ay": 6.0 * np.sin(2 * np.pi * 0.5 * t + 0.3),
        "chassis_az": 0.4 * np.sin(2 * np.pi * 1.3 * t),
        "chassis_roll": 0.03 * np.sin(2 * np.pi * 0.5 * t + 0.2),
        "chassis_pitch": -0.01 * np.sin(2 * np.pi * 0.3 * t),
        "chassis_yaw_rate": 0.2 * np.cos(2 * np.pi * 0.1 * t),
        "chassis_speed": 30.0 + 3.0 * np.sin(2 * np.pi * 0.05 * t),
        "chassis_x": 30.0 * t,
        "chassis_y": np.sin(t),
        "chassis_distance": 30.0 * t,
    }


def cueing(t: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "cueing_ax": 0.5 * np.sin(2 * np.pi * 0.7 * t),
        "cueing_ay": 1.5 * np.sin(2 * np.pi * 0.5 * t + 0.1),
        "cueing_az": 0.1 * np.sin(2 * np.pi * 1.1 * t),
        "cueing_roll": 0.02 * np.sin(2 * np.pi * 0.4 * t),
        "cueing_pitch": 0.015 * np.sin(2 * np.pi * 0.2 * t),
    }


def seat(t: np.ndarray) -> np.ndarray:
    """Inner pressures [bar] of bladders 1..8, shape (n, 8)."""
    k = np.arange(1, 9)
    return 0.2 + 0.05 * k + 0.1 * np.sin(2 * np.pi * 0.25 * t[:, None] + k)


def _header(tns: int) -> dict:
    return {"stamp": {"sec": tns // 1_000_000_000, "nanosec": tns % 1_000_000_000}, "frame_id": "base"}


def vehicle_msg(v: dict[str, np.ndarray], i: int, tns: int, lap: int = 1) -> dict:
    return {
        "header": _header(tns),
        "linear_acceleration": {
            "x": float(v["chassis_ax"][i]),
            "y": float(v["chassis_ay"][i]),
            "z": float(v["chassis_az"][i]),
        },
        "orientation": {
            "roll": float(v["chassis_roll"][i]),
            "pitch": float(v["chassis_pitch"][i]),
            "yaw": 0.0,
        },
        "yaw_rate": float(v["chassis_yaw_rate"][i]),
        "speed": float(v["chassis_speed"][i]),
        "position": {"x": float(v["chassis_x"][i]), "y": float(v["chassis_y"][i])},
        "distance": float(v["chassis_distance"][i]),
        "lap": lap,
    }


def platform_msg(c: dict[str, np.ndarray], i: int, tns: int) -> dict:
    return {
        "header": _header(tns),
        "linear_acceleration": {
            "x": float(c["cueing_ax"][i]),
            "y": float(c["cueing_ay"][i]),
            "z": float(c["cueing_az"][i]),
        },
        "orientation": {"roll": float(c["cueing_roll"][i]), "pitch": float(c["cueing_pitch"][i])},
    }


def write_demo_mcap(
    path: Path,
    duration_s: float = 4.0,
    *,
    platform: bool = True,
    t0_ns: int = 1_700_000_000_000_000_000,
    header_offset_ns: int = 0,
    compression: str = "zstd",
    chunk_size: int = 256 * 1024,
    mutate=None,
) -> Path:
    """An MCAP in the demo layout of docs/ARCHITECTURE.md written with the ``mcap`` Writer.

    ``header_offset_ns`` shifts header stamps against log_time (to tell the two apart);
    ``mutate(topic, i, msg) -> msg | None`` edits or drops messages (bad-input tests).
    """
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=comp[compression])
        w.start(profile="", library="asreplay-tests")
        ids = {}
        for topic, name in (
            ("/vehicle/state", "asreplay.VehicleState"),
            ("/platform/state", "asreplay.PlatformState"),
            ("/seat/command", "asreplay.SeatCommand"),
        ):
            if topic == "/platform/state" and not platform:
                continue
            sid = w.register_schema(name=name, encoding="jsonschema", data=b'{"type":"object"}')
            ids[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        events = []
        for topic, rate in (
            ("/vehicle/state", VEHICLE_HZ),
            ("/platform/state", PLATFORM_HZ),
            ("/seat/command", SEAT_HZ),
        ):
            if topic not in ids:
                continue
            n = int(round(duration_s * rate)) + 1
            for i in range(n):
                events.append((i * int(round(1e9 / rate)), topic, i))
        events.sort()
        tv = np.arange(int(round(duration_s * VEHICLE_HZ)) + 1) / VEHICLE_HZ
        tp = np.arange(int(round(duration_s * PLATFORM_HZ)) + 1) / PLATFORM_HZ
        ts = np.arange(int(round(duration_s * SEAT_HZ)) + 1) / SEAT_HZ
        v, c, s = chassis(tv), cueing(tp), seat(ts)
        for rel, topic, i in events:
            tns = t0_ns + rel
            hns = tns + header_offset_ns
            if topic == "/vehicle/state":
                msg = vehicle_msg(v, i, hns, lap=1 + int(tv[i] >= duration_s / 2))
            elif topic == "/platform/state":
                msg = platform_msg(c, i, hns)
            else:
                msg = {"header": _header(hns), "inner_pressure_bar": [float(x) for x in s[i]]}
            if mutate is not None:
                msg = mutate(topic, i, msg)
                if msg is None:
                    continue
            data = msg if isinstance(msg, bytes) else json.dumps(msg).encode()
            w.add_message(ids[topic], log_time=tns, data=data, publish_time=tns, sequence=i)
        w.finish()
    return path
