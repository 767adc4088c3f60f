"""The plausibility gate: every check trips on the implausible log it exists for, names the
channel, the statistic, the limit and the fix, and lets a clean log through.

Each implausible file is the clean analytic log of ``writers`` with one defect the issue saw
in real logs (gravity left in, a scale error, an angle in degrees read as radians, a unit the
file stores that the mapping contradicts, a quaternion of norm 196, a 10 ms session, a
declared rate the stamps do not keep). The statistic in each message is checked against the
value computed here from the raw arrays written to the file.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from importers import load_session
from importers.plausibility import CHECKS, G0
from replay.cli import _route, app
from replay.errors import ConfigError, ImplausibleSessionError
from tests.importers import writers as W

runner = CliRunner()


def _cols(duration_s: float = 6.0) -> dict[str, np.ndarray]:
    return W.canonical_columns(duration_s=duration_s)


def _refused(path: Path, check: str, **kw: object) -> str:
    with pytest.raises(ImplausibleSessionError) as err:
        load_session(path, **kw)  # type: ignore[arg-type]
    msg = str(err.value)
    assert f"plausibility check {check!r}" in msg
    assert f"--accept {check}" in msg and "nothing was written" in msg
    assert str(path) in msg
    return msg


def test_a_clean_log_passes_every_check(tmp_path: Path) -> None:
    s = load_session(W.write_csv(tmp_path / "clean.csv", _cols()))
    assert s.metadata["plausibility"] == {"accepted": [], "findings": []}
    assert not [w for w in s.metadata["warnings"] if "plausibility" in w]


def test_the_demo_session_passes_with_nothing_relaxed(tmp_path: Path) -> None:
    from importers.synth import write_demo_session

    s = load_session(write_demo_session(tmp_path / "demo.mcap"))
    assert s.metadata["plausibility"]["findings"] == []
    # the MCAP declares its rates in the channel metadata and keeps them
    assert s.metadata["raw"]["chassis_ax"]["declared_rate_hz"] == 500.0
    assert s.metadata["raw"]["chassis_ax"]["measured_rate_hz"] == pytest.approx(500.0)


def test_gravity_left_in_chassis_az_is_refused_with_the_fix(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_az"] = cols["chassis_az"] + G0  # an accelerometer's specific force
    path = W.write_csv(tmp_path / "g.csv", cols)
    msg = _refused(path, "gravity")
    assert "chassis_az" in msg and "remove_gravity" in msg and "offset = -9.80665" in msg
    # the statistic: the mean of the resampled column, ~ the mean of the raw one
    assert f"{abs(np.mean(cols['chassis_az'])):.4g}"[:4] in msg
    assert "limit 4.903 m/s^2 (0.5 g)" in msg


def test_gravity_in_the_platform_norm_is_refused(tmp_path: Path) -> None:
    cols = _cols()
    tilt = math.radians(40.0)  # a tilted sensor: gravity split over y and z
    cols["cueing_ay"] = cols["cueing_ay"] + G0 * math.sin(tilt)
    cols["cueing_az"] = cols["cueing_az"] + G0 * math.cos(tilt)
    msg = _refused(W.write_csv(tmp_path / "g.csv", cols), "gravity")
    assert "cueing_ax, cueing_ay, cueing_az" in msg and "norm of the mean" in msg


def test_an_accepted_check_is_a_warning_that_travels(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_az"] = cols["chassis_az"] - G0
    path = W.write_csv(tmp_path / "g.csv", cols)
    with pytest.warns(UserWarning, match="plausibility check 'gravity'"):
        s = load_session(path, accept=["gravity"])
    p = s.metadata["plausibility"]
    assert p["accepted"] == ["gravity"]
    (f,) = p["findings"]
    assert f["check"] == "gravity" and f["accepted"] and f["level"] == "refuse"
    assert f["value"] == pytest.approx(abs(np.mean(cols["chassis_az"])), rel=1e-3)
    assert any("relaxed" in w for w in s.metadata["warnings"])


def test_the_mapping_can_relax_a_check(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_az"] = cols["chassis_az"] + G0
    path = W.write_csv(tmp_path / "g.csv", cols)
    names = "\n".join(
        f'{c} = {{ source = "{c}" }}' for c in cols if c.startswith(("chassis", "cueing"))
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        f'name = "m"\naccept = ["gravity"]\n[time]\nsource = "t"\n[channels]\n{names}\n'
    )
    with pytest.warns(UserWarning, match="gravity"):
        s = load_session(path, mapping=mapping)
    assert s.metadata["plausibility"]["findings"][0]["accepted"]
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "m"\naccept = ["gravitty"]\n[channels]\n')
    with pytest.raises(ConfigError, match="did you mean 'gravity'"):
        load_session(path, mapping=bad)


def test_150_m_s2_sustained_is_refused(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_ay"] = cols["chassis_ay"] * 25.0  # 150 m/s^2 peaks
    msg = _refused(W.write_csv(tmp_path / "a.csv", cols), "acceleration_range")
    assert "chassis_ay" in msg and "limit 58.84 m/s^2 (6 g)" in msg
    # the moving mean over 0.2 s of a 150 m/s^2 sine at 0.5 Hz: 150 * sinc(0.5 * 0.2)
    expected = 150.0 * np.sinc(0.5 * 0.2)
    value = float(re.search(r"chassis_ay: [^=]+= [^=]+= ([0-9.]+) m/s\^2", msg).group(1))
    assert value == pytest.approx(expected, rel=5e-3)


def test_an_angle_in_degrees_read_as_radians_is_refused(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_roll"] = np.degrees(cols["chassis_roll"])  # 1.72 "rad" = 98 deg
    msg = _refused(W.write_csv(tmp_path / "r.csv", cols), "angle_range")
    assert "chassis_roll" in msg and "limit 30 deg" in msg and 'unit = "deg"' in msg


def test_an_impossible_roll_rate_is_refused(tmp_path: Path) -> None:
    cols = _cols()
    t = cols["t"]
    # 25 deg at 1.5 Hz: 236 deg/s peak, 202 deg/s over 0.2 s (x sinc(1.5 * 0.2))
    cols["cueing_roll"] = math.radians(25.0) * np.sin(2 * np.pi * 1.5 * t)
    msg = _refused(W.write_csv(tmp_path / "r.csv", cols), "angular_rate_range")
    assert "cueing_roll" in msg and "limit 180 deg/s" in msg
    value = float(re.search(r"cueing_roll: [^=]+= [^=]+= ([0-9.]+) deg/s", msg).group(1))
    expected = math.degrees(math.radians(25.0) * 2 * np.pi * 1.5 * np.sinc(1.5 * 0.2))
    assert value == pytest.approx(expected, rel=2e-2)


def test_a_yaw_rate_in_deg_s_read_as_rad_s_is_refused(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_yaw_rate"] = np.degrees(0.5 * np.cos(2 * np.pi * 0.1 * cols["t"]))
    msg = _refused(W.write_csv(tmp_path / "y.csv", cols), "angular_rate_range")
    assert "chassis_yaw_rate" in msg and "limit 720 deg/s" in msg


def test_a_file_unit_that_contradicts_the_mapping_is_refused_mdf_hours(tmp_path: Path) -> None:
    from asammdf import MDF, Signal

    cols = _cols()
    t = cols["t"]
    mdf = MDF(version="4.10")
    mdf.append(
        [
            Signal(v, t, name=k, unit="h" if k == "chassis_ax" else "")
            for k, v in cols.items()
            if k != "t"
        ]
    )
    path = tmp_path / "hours.mf4"
    mdf.save(path, overwrite=True)
    mdf.close()
    names = "\n".join(
        f'{c} = {{ source = "{c}", unit = "{"m/s^2" if c[-2] == "a" else "rad"}" }}'
        for c in cols
        if c.startswith(("chassis_a", "chassis_r", "chassis_p", "cueing"))
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(f'name = "m"\n[channels]\n{names}\n')
    msg = _refused(path, "unit_mismatch", mapping=mapping)
    assert "chassis_ax" in msg and "'h'" in msg and "'m/s^2'" in msg


def test_a_csv_units_row_in_g_against_a_mapping_in_m_s2_is_refused(tmp_path: Path) -> None:
    cols = _cols()
    path = tmp_path / "u.csv"
    names = list(cols)
    units = ["s", *("g" if n == "chassis_ay" else "" for n in names[1:])]
    rows = np.column_stack([cols[n] for n in names])
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n" + ",".join(f"[{u}]" for u in units) + "\n")
        for r in rows:
            fh.write(",".join(repr(float(x)) for x in r) + "\n")
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        'name = "m"\n[time]\nsource = "t"\n[channels]\n'
        + "\n".join(
            f'{c} = {{ source = "{c}"{", unit = " + chr(34) + "m/s^2" + chr(34) if c == "chassis_ay" else ""} }}'
            for c in names
            if c.startswith(("chassis", "cueing"))
        )
    )
    msg = _refused(path, "unit_mismatch", mapping=mapping)
    # ratio of the SI factors: g over m/s^2
    assert "chassis_ay" in msg and "'g'" in msg and f"{G0:.4g}" in msg


def _quat_csv(tmp_path: Path, scale: float) -> tuple[Path, Path, np.ndarray]:
    cols = _cols()
    roll = cols.pop("chassis_roll")
    cols["q.x"] = np.sin(roll / 2) * scale
    cols["q.y"] = np.zeros_like(roll)
    cols["q.z"] = np.zeros_like(roll)
    cols["q.w"] = np.cos(roll / 2) * scale
    path = W.write_csv(tmp_path / "q.csv", cols)
    lines = [
        f'{c} = {{ source = "{c}" }}'
        for c in cols
        if c.startswith(("chassis", "cueing")) and c != "chassis_roll"
    ]
    lines.append('chassis_roll = { source = "q", derive = "quaternion_roll" }')
    mapping = tmp_path / "q.toml"
    mapping.write_text('name = "q"\n[time]\nsource = "t"\n[channels]\n' + "\n".join(lines))
    return path, mapping, roll


def test_a_quaternion_of_norm_196_is_refused(tmp_path: Path) -> None:
    path, mapping, _ = _quat_csv(tmp_path, 196.0)
    msg = _refused(path, "quaternion_norm", mapping=mapping)
    assert "chassis_roll (q)" in msg and "norms from 196 to 196" in msg


def test_a_unit_quaternion_passes_and_gives_the_roll(tmp_path: Path) -> None:
    path, mapping, roll = _quat_csv(tmp_path, 1.0)
    s = load_session(path, mapping=mapping)
    assert s.metadata["plausibility"]["findings"] == []
    assert s.metadata["raw"]["chassis_roll"]["quaternion_norm_deviation"] < 1e-12
    t = W.canonical_columns(6.0)["t"]
    np.testing.assert_allclose(s.column("chassis_roll"), np.interp(s.t, t, roll), atol=1e-6)


@pytest.mark.parametrize(("duration_s", "what"), [(0.01, "session duration"), (0.4, "raw samples")])
def test_a_session_too_short_to_settle_is_refused(
    tmp_path: Path, duration_s: float, what: str
) -> None:
    # 10 ms at 200 Hz: 3 samples; 0.4 s: 81 samples (< 100)
    msg = _refused(W.write_csv(tmp_path / "s.csv", _cols(duration_s)), "too_short")
    assert what in msg


def test_a_declared_rate_the_stamps_do_not_keep_is_refused(tmp_path: Path) -> None:
    path = W.write_demo_mcap(
        tmp_path / "r.mcap",
        duration_s=3.0,
        channel_metadata={"/vehicle/state": {"rate_hz": "1000"}},  # written at 500 Hz
    )
    msg = _refused(path, "declared_rate")
    assert "declared 1000 Hz, time stamps 500 Hz" in msg and "50 %" in msg
    ok = W.write_demo_mcap(
        tmp_path / "ok.mcap",
        duration_s=6.0,
        channel_metadata={"/vehicle/state": {"rate_hz": "500"}},
    )
    assert load_session(ok).metadata["plausibility"]["findings"] == []


def test_every_check_has_a_reason_a_limit_and_a_fix() -> None:
    for name, c in CHECKS.items():
        assert c.name == name and c.reason and c.limit and c.fix and c.statistic


# --- the CLI: exit 3, nothing written; --accept per run; warnings in run.json ---------------


def _invoke(*args: str) -> tuple[int, str]:
    r = runner.invoke(app, _route(list(args)))
    return r.exit_code, r.output


def test_cli_import_refuses_with_exit_3_and_writes_nothing(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_az"] = cols["chassis_az"] + G0
    src = W.write_csv(tmp_path / "g.csv", cols)
    out = tmp_path / "g.parquet"
    code, text = _invoke("import", str(src), "--out", str(out))
    assert code == 3 and "gravity" in text and not out.exists()
    assert list(tmp_path.iterdir()) == [src]
    code, text = _invoke("import", str(src), "--out", str(out), "--accept", "gravity")
    assert code == 0, text
    meta = json.loads(pq.read_schema(out).metadata[b"asreplay"])
    assert meta["plausibility"]["accepted"] == ["gravity"]
    code, text = _invoke(
        "import", str(src), "--out", str(tmp_path / "x.parquet"), "--accept", "nope"
    )
    assert code == 2 and "no plausibility check 'nope'" in text


def test_cli_run_accept_lands_in_run_json_and_the_summary(tmp_path: Path) -> None:
    cols = _cols()
    cols["chassis_az"] = cols["chassis_az"] + G0
    src = W.write_csv(tmp_path / "g.csv", cols)
    out = tmp_path / "run"
    code, text = _invoke("run", str(src), "--out", str(out), "--schemes", "actual")
    assert code == 3 and not out.exists()
    code, text = _invoke(
        "run", str(src), "--out", str(out), "--schemes", "actual", "--accept", "gravity"
    )
    assert code == 0, text
    assert "plausibility warnings" in text and "'gravity'" in text
    info = json.loads((out / "run.json").read_text())
    assert info["config"]["session"]["accept"] == ["gravity"]
    meta = info["session"]["metadata"]
    assert meta["plausibility"]["findings"][0]["check"] == "gravity"
    assert any("gravity" in w for w in meta["warnings"])
    # the report header ("Read this first") and the Rerun About page carry it too
    from replay.rerun_log import _plausibility_lines
    from replay.results import load_run
    from reports.html import session_caveats

    run = load_run(out)
    assert any("plausibility check 'gravity'" in c for c in session_caveats(run))
    about = "\n".join(_plausibility_lines(run.session.metadata))
    assert "Plausibility warnings" in about and "'gravity'" in about and "relaxed" in about


def test_cli_nightly_fails_the_implausible_session_and_accept_relaxes_it(tmp_path: Path) -> None:
    sessions = tmp_path / "sessions"
    sessions.mkdir()
    cols = _cols()
    cols["chassis_az"] = cols["chassis_az"] + G0
    W.write_csv(sessions / "g.csv", cols)
    code, text = _invoke("nightly", str(sessions), "-o", str(tmp_path / "n1"), "-j", "1", "-q")
    assert code == 1 and "plausibility check 'gravity'" in text
    code, text = _invoke(
        "nightly", str(sessions), "-o", str(tmp_path / "n2"), "-j", "1", "-q", "--accept", "gravity"
    )
    assert code == 0, text
