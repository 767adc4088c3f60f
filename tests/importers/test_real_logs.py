"""The corpus of real public logs (``tests/data/real/``, licence and source beside each) through
inspect -> import -> run, with channels and magnitudes checked against values decoded here
independently from the raw bytes of the file.

``canedge-gnss-imu``: a CANedge3 logger's raw CAN frames (MDF4 bus logging) of its GNSS/IMU
module. The expected accelerations are unpacked by hand from the ``CAN_DataFrame`` bytes of
message 25 (``gnss_imu``: 10-bit unsigned fields at bits 1, 11, 21, factor 0.125, offset -64, as
the DBC says), not by the DBC decoder the importer uses.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from importers import inspect_session, load_session
from importers.plausibility import G0
from replay.cli import _route, app
from replay.errors import ImplausibleSessionError

REAL = Path(__file__).resolve().parents[1] / "data" / "real"
CANEDGE = REAL / "canedge-gnss-imu"
LOG = CANEDGE / "00000002-63BEFDF9.MF4"
DBC = CANEDGE / "gnss.dbc"
MAPPING = CANEDGE / "mapping.toml"


def _imu_by_hand() -> dict[str, np.ndarray]:
    """gnss_imu (ID 25) frames unpacked from the raw bytes: t [s], ax, ay, az [m/s^2]."""
    from asammdf import MDF

    mdf = MDF(LOG)
    ts, rows = [], []
    for gi, group in enumerate(mdf.groups):
        names = [c.name for c in group.channels]
        if "CAN_DataFrame.ID" not in names:
            continue
        ids = mdf.get("CAN_DataFrame.ID", group=gi)
        data = mdf.get("CAN_DataFrame.DataBytes", group=gi).samples
        mask = (np.asarray(ids.samples).astype(np.uint64) & 0x1FFFFFFF) == 25
        if mask.any():
            ts.append(np.asarray(ids.timestamps)[mask])
            rows.append(np.asarray(data)[mask][:, :8].astype(np.uint8))
    mdf.close()
    t = np.concatenate(ts)
    raw = np.concatenate(rows).copy().view("<u8").ravel()
    order = np.argsort(t, kind="stable")
    t, raw = t[order], raw[order]

    def field(start: int) -> np.ndarray:
        return ((raw >> np.uint64(start)) & np.uint64(0x3FF)).astype(np.float64) * 0.125 - 64.0

    return {"t": t, "ax": field(1), "ay": field(11), "az": field(21)}


def test_inspect_names_the_dbc_then_lists_the_decoded_signals() -> None:
    raw = inspect_session(LOG)
    assert any("raw CAN frames" in n and "--dbc" in n for n in raw.notes)
    ins = inspect_session(LOG, dbc=DBC, mapping=MAPPING)
    ch = {c.name: c for c in ins.channels}
    assert ch["AccelerationY"].unit == "m/s^2" and ch["Roll"].unit == "deg"
    truth = _imu_by_hand()
    assert ch["AccelerationY"].count == truth["t"].size
    assert ch["AccelerationY"].rate_hz == pytest.approx(
        (truth["t"].size - 1) / (truth["t"][-1] - truth["t"][0]), rel=1e-9
    )
    assert ins.mapping == "canedge-gnss-imu"


def test_import_matches_the_frames_decoded_by_hand() -> None:
    s = load_session(LOG, mapping=MAPPING, dbc=DBC, rate_hz=100.0, allow_gaps=True)
    truth = _imu_by_hand()
    start = s.metadata["resampling"]["start_s"]
    # upsampled from ~10 Hz by linear interpolation: the same interpolation of the hand decode
    for axis, offset in (("ax", 0.0), ("ay", 0.0), ("az", -9.80665)):
        want = np.interp(s.t + start, truth["t"], truth[axis]) + offset
        np.testing.assert_allclose(s.column(f"chassis_{axis}"), want, atol=1e-9, err_msg=axis)
    # magnitudes of a slow drive: gravity on z before the offset, well under 1 g after
    assert np.mean(truth["az"]) == pytest.approx(10.08, abs=0.01)
    assert abs(np.mean(s.column("chassis_az"))) < 0.05 * G0
    assert s.metadata["plausibility"]["findings"] == []
    assert s.metadata["units_found"]["chassis_roll"] == "deg"


def test_the_real_log_with_gravity_left_in_is_refused(tmp_path: Path) -> None:
    naive = tmp_path / "naive.toml"
    naive.write_text(MAPPING.read_text().replace(", offset = -9.80665", ""))
    with pytest.raises(ImplausibleSessionError, match="gravity") as err:
        load_session(LOG, mapping=naive, dbc=DBC, rate_hz=100.0, allow_gaps=True)
    assert "chassis_az" in str(err.value) and "1.03 g" in str(err.value)


def test_the_real_log_runs_end_to_end(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "s.parquet"
    args = ["--mapping", str(MAPPING), "--dbc", str(DBC), "--allow-gaps", "--rate", "100"]
    r = runner.invoke(app, _route(["import", str(LOG), "-o", str(out), *args]))
    assert r.exit_code == 0, r.output
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f'[session]\nrate_hz = 100.0\nallow_gaps = true\nmapping = "{MAPPING}"\ndbc = "{DBC}"\n'
    )
    run = tmp_path / "run"
    r = runner.invoke(
        app, _route(["run", str(LOG), "-o", str(run), "-c", str(cfg), "-s", "actual", "-q"])
    )
    assert r.exit_code == 0, r.output
    info = json.loads((run / "run.json").read_text())
    assert info["session"]["metadata"]["reader"]["dbc"] == str(DBC)
    assert info["session"]["duration_s"] == pytest.approx(188.12, abs=0.05)
