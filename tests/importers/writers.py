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
    return {
        "stamp": {"sec": tns // 1_000_000_000, "nanosec": tns % 1_000_000_000},
        "frame_id": "base",
    }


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
    chunked: bool = True,
    channel_metadata: dict[str, dict[str, str]] | None = None,
    burst_ns: int = 0,
) -> Path:
    """An MCAP in the demo layout of docs/ARCHITECTURE.md written with the ``mcap`` Writer.

    ``header_offset_ns`` shifts header stamps against log_time (to tell the two apart);
    ``mutate(topic, i, msg) -> msg | None`` edits or drops messages (bad-input tests);
    ``channel_metadata`` gives a topic's channel record its metadata map (``rate_hz``);
    ``burst_ns`` > 0 gives every message of a ``burst_ns`` window the log time of the window's
    end (a recorder that batches), header stamps staying regular.
    """
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=comp[compression], use_chunking=chunked)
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
            ids[topic] = w.register_channel(
                topic=topic,
                message_encoding="json",
                schema_id=sid,
                metadata=(channel_metadata or {}).get(topic, {}),
            )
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
            if burst_ns:
                tns = t0_ns + (rel // burst_ns + 1) * burst_ns
            w.add_message(ids[topic], log_time=tns, data=data, publish_time=tns, sequence=i)
        w.finish()
    return path


# --- canonical tables in every format, each written by the format's own library -----------

CANON_HZ = 200.0


def canonical_columns(duration_s: float = 3.0, rate_hz: float = CANON_HZ) -> dict[str, np.ndarray]:
    t = np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz
    cols = {"t": t, **chassis(t), **cueing(t)}
    p = seat(t) * 1e5  # Pa
    for k in range(8):
        cols[f"recorded_pc_{k + 1}"] = p[:, k]
    return cols


def write_parquet(path: Path, cols: dict[str, np.ndarray]) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table(cols), path)
    return path


def write_feather(path: Path, cols: dict[str, np.ndarray]) -> Path:
    import pyarrow as pa
    import pyarrow.feather as feather

    feather.write_feather(pa.table(cols), path)
    return path


def write_csv(path: Path, cols: dict[str, np.ndarray]) -> Path:
    import pandas as pd

    pd.DataFrame(cols).to_csv(path, index=False)  # repr floats: round-trip exact
    return path


def write_mat5(path: Path, cols: dict[str, np.ndarray]) -> Path:
    from scipy.io import savemat

    savemat(path, cols)
    return path


def write_mat73(path: Path, cols: dict[str, np.ndarray]) -> Path:
    import hdf5storage

    hdf5storage.savemat(str(path), cols, fmt="7.3", store_python_metadata=False)
    return path


def write_mdf(path: Path, cols: dict[str, np.ndarray]) -> Path:
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    t = cols["t"]
    mdf.append(
        [Signal(v, t, name=k) for k, v in cols.items() if k != "t"], comment="asreplay tests"
    )
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


TABLE_WRITERS = {
    "parquet": (write_parquet, ".parquet"),
    "feather": (write_feather, ".arrow"),
    "csv": (write_csv, ".csv"),
    "mat5": (write_mat5, ".mat"),
    "mat73": (write_mat73, ".mat"),
    "mdf": (write_mdf, ".mf4"),
}
