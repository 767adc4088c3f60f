"""MDF in inspect: each channel group's own rate; a raw CAN (bus logging) MDF, as CANedge and
other loggers write it, is said to need a DBC, and ``--dbc FILE`` decodes it (asammdf).

The raw CAN file is written with asammdf (a ``CAN_DataFrame`` structure on a bus source, the
ASAM MDF 4 bus-logging layout); the DBC is written here; the expected signals are the integers
packed into the frames times the DBC's factor, computed independently of any decoder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from importers import inspect_session, load_session
from importers.plausibility import G0
from replay.errors import SessionError

DBC = """VERSION ""

NS_ :

BS_:

BU_: VEH

BO_ 256 IMU: 8 VEH
 SG_ AccLon : 0|16@1- (0.001,0) [-32|32] "g" VEH
 SG_ AccLat : 16|16@1- (0.001,0) [-32|32] "g" VEH
 SG_ AccVert : 32|16@1- (0.001,0) [-32|32] "g" VEH
 SG_ Roll : 48|16@1- (0.0001,0) [-3|3] "rad" VEH

BO_ 257 PLATFORM: 4 VEH
 SG_ Pitch : 0|16@1- (0.0001,0) [-3|3] "rad" VEH
 SG_ Unused : 16|16@1- (1,0) [0|1] "" VEH

"""
RATE = 100.0
N = 801  # 8 s


def _ints(t: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "AccLon": np.rint(0.1 * np.sin(2 * np.pi * 0.3 * t) / 0.001).astype("<i2"),
        "AccLat": np.rint(0.5 * np.sin(2 * np.pi * 0.5 * t) / 0.001).astype("<i2"),
        "AccVert": np.rint(0.02 * np.sin(2 * np.pi * 1.1 * t) / 0.001).astype("<i2"),
        "Roll": np.rint(0.02 * np.sin(2 * np.pi * 0.5 * t) / 0.0001).astype("<i2"),
    }


def write_raw_can_mdf(path: Path) -> dict[str, np.ndarray]:
    from asammdf import MDF, Signal
    from asammdf.blocks import v4_constants as v4c
    from asammdf.blocks.source_utils import Source

    t = np.arange(N) / RATE
    ints = _ints(t)
    payload = np.stack([ints[k] for k in ("AccLon", "AccLat", "AccVert", "Roll")], 1)
    fields = [
        ("CAN_DataFrame.BusChannel", "u1"),
        ("CAN_DataFrame.ID", "<u4"),
        ("CAN_DataFrame.IDE", "u1"),
        ("CAN_DataFrame.DLC", "u1"),
        ("CAN_DataFrame.DataLength", "u1"),
        ("CAN_DataFrame.DataBytes", "u1", (8,)),
        ("CAN_DataFrame.Dir", "u1"),
    ]
    rec = np.zeros(N, dtype=fields)
    rec["CAN_DataFrame.BusChannel"] = 1
    rec["CAN_DataFrame.ID"] = 256
    rec["CAN_DataFrame.DLC"] = 8
    rec["CAN_DataFrame.DataLength"] = 8
    rec["CAN_DataFrame.DataBytes"] = payload.astype("<i2").view(np.uint8).reshape(N, 8)
    src = Source(
        name="CAN1", path="CAN1", comment="", source_type=v4c.SOURCE_BUS, bus_type=v4c.BUS_TYPE_CAN
    )
    mdf = MDF(version="4.10")
    mdf.append([Signal(rec, t, name="CAN_DataFrame", source=src)], acq_name="CAN1", acq_source=src)
    mdf.save(path, overwrite=True)
    mdf.close()
    return {"t": t, **{k: v.astype(np.float64) for k, v in ints.items()}}


def test_mdf_rates_per_group_in_inspect(tmp_path: Path) -> None:
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    t1, t2 = np.arange(501) / 100.0, np.arange(2501) / 500.0
    mdf.append([Signal(np.sin(t1), t1, name="slow", unit="g")])
    mdf.append([Signal(np.sin(t2), t2, name="fast", unit="deg")])
    path = tmp_path / "two.mf4"
    mdf.save(path, overwrite=True)
    mdf.close()
    ch = {c.name: c for c in inspect_session(path).channels}
    assert ch["slow"].rate_hz == pytest.approx(100.0) and ch["fast"].rate_hz == pytest.approx(500.0)
    assert "100.00 Hz" in inspect_session(path).render()


def test_raw_can_mdf_says_it_needs_a_dbc_and_decodes_with_one(tmp_path: Path) -> None:
    path = tmp_path / "canedge.mf4"
    truth = write_raw_can_mdf(path)
    ins = inspect_session(path)
    assert any("--dbc" in n and "raw CAN frames" in n for n in ins.notes)
    dbc = tmp_path / "vehicle.dbc"
    dbc.write_text(DBC)
    decoded = inspect_session(path, dbc=dbc)
    names = {c.name: c for c in decoded.channels}
    assert {"AccLon", "AccLat", "AccVert", "Roll"} <= set(names)
    assert names["AccLat"].unit == "g" and names["AccLat"].rate_hz == pytest.approx(RATE)
    mapping = tmp_path / "can.toml"
    mapping.write_text(
        'name = "can"\n[channels]\n'
        'chassis_ax = { source = "AccLon" }\nchassis_ay = { source = "AccLat" }\n'
        'chassis_az = { source = "AccVert" }\nchassis_roll = { source = "Roll" }\n'
        "chassis_pitch = { constant = 0.0 }\n"
    )
    s = load_session(path, mapping=mapping, dbc=dbc, rate_hz=RATE)
    # the unit comes from the DBC through the file: g -> m/s^2
    np.testing.assert_allclose(s.column("chassis_ay"), truth["AccLat"] * 0.001 * G0, atol=1e-9)
    np.testing.assert_allclose(s.column("chassis_roll"), truth["Roll"] * 1e-4, atol=1e-12)
    assert s.metadata["reader"]["dbc"] == str(dbc)


def test_a_dbc_that_decodes_nothing_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "canedge.mf4"
    write_raw_can_mdf(path)
    dbc = tmp_path / "other.dbc"
    dbc.write_text(DBC.replace("BO_ 256 IMU", "BO_ 999 IMU").replace("BO_ 257", "BO_ 998"))
    with pytest.raises(SessionError, match="decodes none of its CAN frames"):
        inspect_session(path, dbc=dbc)
    with pytest.raises(SessionError, match="--dbc decodes CAN frames of MDF files"):
        inspect_session(_csv(tmp_path), dbc=dbc)


def _csv(tmp_path: Path) -> Path:
    from tests.importers import writers as W

    return W.write_csv(tmp_path / "s.csv", W.canonical_columns(6.0))
