"""Logs of the robotics ecosystem read without hand work: EuRoC / TUM-VI / Kalibr CSV (``#``
header, units in brackets, nanosecond integer stamps), mapping fallbacks for channels a log
does not measure (an angle integrated from its rate, a stated constant).

The EuRoC-format file is written here with the header of the EuRoC MAV dataset verbatim
(``imu0/data.csv``) from analytic car-like signals; the expected values are computed from
those signals independently (scipy's cumulative trapezoid for the integrated roll).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from importers import inspect_session, load_session
from importers.plausibility import G0
from replay.errors import ImplausibleSessionError

EUROC_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)
T0_NS = 1_403_636_579_758_555_392  # the first stamp of EuRoC MH_01_easy imu0
RATE_HZ = 200.0


def _signals(duration_s: float = 8.0) -> dict[str, np.ndarray]:
    n = int(duration_s * RATE_HZ) + 1
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * 5_000_000
    t = (t_ns - T0_NS) * 1e-9
    return {
        "t_ns": t_ns,
        "t": t,
        "wx": 0.05 * np.cos(2 * np.pi * 0.4 * t),  # roll rate [rad/s]
        "wy": -0.02 * np.sin(2 * np.pi * 0.3 * t),
        "wz": 0.3 * np.sin(2 * np.pi * 0.1 * t),
        "ax": 1.5 * np.sin(2 * np.pi * 0.2 * t),
        "ay": 5.0 * np.sin(2 * np.pi * 0.4 * t),
        # a car IMU, z up: the specific force holds +g
        "az": G0 + 0.3 * np.sin(2 * np.pi * 1.1 * t),
    }


def write_euroc(path: Path, sig: dict[str, np.ndarray]) -> Path:
    with open(path, "w") as fh:
        fh.write(EUROC_HEADER + "\n")
        for i in range(sig["t_ns"].size):
            vals = ",".join(repr(float(sig[k][i])) for k in ("wx", "wy", "wz", "ax", "ay", "az"))
            fh.write(f"{int(sig['t_ns'][i])},{vals}\n")
    return path


def _mapping(tmp_path: Path, gravity_offset: bool = True) -> Path:
    offset = ", offset = -9.80665" if gravity_offset else ""
    text = f"""name = "euroc-car"
[time]
source = "timestamp"
[channels]
chassis_ax = {{ source = "a_RS_S_x" }}
chassis_ay = {{ source = "a_RS_S_y" }}
chassis_az = {{ source = "a_RS_S_z"{offset} }}
chassis_roll = {{ source = "w_RS_S_x", derive = "integrate" }}
chassis_pitch = {{ constant = 0.0 }}
chassis_yaw_rate = {{ source = "w_RS_S_z" }}
"""
    path = tmp_path / "euroc.toml"
    path.write_text(text)
    return path


def test_euroc_header_units_and_nanoseconds_are_read(tmp_path: Path) -> None:
    sig = _signals()
    path = write_euroc(tmp_path / "data.csv", sig)
    ins = inspect_session(path)
    names = {c.name: c for c in ins.channels}
    assert set(names) == {
        "timestamp",
        "w_RS_S_x",
        "w_RS_S_y",
        "w_RS_S_z",
        "a_RS_S_x",
        "a_RS_S_y",
        "a_RS_S_z",
    }
    assert names["a_RS_S_x"].unit == "m s^-2" and names["w_RS_S_z"].unit == "rad s^-1"
    assert names["timestamp"].unit == "ns"
    # 8 s of nanosecond stamps: exact, not 1e18 read as seconds
    assert ins.duration_s == pytest.approx(8.0, abs=1e-9)
    assert names["a_RS_S_x"].rate_hz == pytest.approx(RATE_HZ, rel=1e-9)


def test_euroc_imports_runs_and_says_what_is_not_measured(tmp_path: Path) -> None:
    sig = _signals()
    path = write_euroc(tmp_path / "data.csv", sig)
    s = load_session(path, mapping=_mapping(tmp_path), rate_hz=RATE_HZ)
    t = s.t
    assert s.duration_s == pytest.approx(8.0, abs=1e-9)
    np.testing.assert_allclose(s.column("chassis_ay"), 5.0 * np.sin(2 * np.pi * 0.4 * t), atol=1e-9)
    np.testing.assert_allclose(s.column("chassis_az"), 0.3 * np.sin(2 * np.pi * 1.1 * t), atol=1e-9)
    roll = cumulative_trapezoid(sig["wx"], sig["t"], initial=0.0)
    np.testing.assert_allclose(s.column("chassis_roll"), roll, atol=1e-12)
    # the exact integral: 0.05 / (2 pi 0.4) sin(2 pi 0.4 t); trapezoid error at 200 Hz ~1e-7
    np.testing.assert_allclose(
        s.column("chassis_roll"), 0.05 / (2 * np.pi * 0.4) * np.sin(2 * np.pi * 0.4 * t), atol=1e-6
    )
    assert np.all(s.column("chassis_pitch") == 0.0)
    assert s.metadata["not_measured"] == ["chassis_pitch", "chassis_roll"]
    assert s.metadata["channels"]["chassis_pitch"]["measured"] is False
    assert any("chassis_roll is not measured" in w for w in s.metadata["warnings"])
    assert s.metadata["units_found"]["chassis_ax"] == "m s^-2"

    from replay.config import RunConfig, SessionConfig
    from replay.pipeline import run_session

    cfg = RunConfig(session=SessionConfig(rate_hz=RATE_HZ))
    res = run_session(path, tmp_path / "run", cfg, ["actual"], str(_mapping(tmp_path)))
    assert res.run_info["session"]["metadata"]["not_measured"] == ["chassis_pitch", "chassis_roll"]
    assert math.isfinite(res.run_info["summary"]["actual"]["rms_error_pa"])


def test_euroc_with_gravity_left_in_is_refused(tmp_path: Path) -> None:
    path = write_euroc(tmp_path / "data.csv", _signals())
    with pytest.raises(ImplausibleSessionError, match="gravity.*chassis_az") as err:
        load_session(path, mapping=_mapping(tmp_path, gravity_offset=False))
    assert "offset = -9.80665" in str(err.value)


def test_kalibr_style_header_without_hash_still_reads(tmp_path: Path) -> None:
    # Kalibr's imu.csv: "timestamp,omega_x,...": a plain header, ns integers
    sig = _signals(6.0)
    path = tmp_path / "imu.csv"
    with open(path, "w") as fh:
        fh.write("timestamp,omega_x,omega_y,omega_z,alpha_x,alpha_y,alpha_z\n")
        for i in range(sig["t_ns"].size):
            vals = ",".join(repr(float(sig[k][i])) for k in ("wx", "wy", "wz", "ax", "ay", "az"))
            fh.write(f"{int(sig['t_ns'][i])},{vals}\n")
    ins = inspect_session(path)
    assert ins.duration_s == pytest.approx(6.0, abs=1e-9)
    assert any("nanoseconds" in n for n in ins.notes)


def test_bursty_mcap_log_times_fall_back_to_regular_header_stamps(tmp_path: Path) -> None:
    from tests.importers import writers as W

    # every message of a 50 ms window logged at the window's end; header stamps regular
    path = W.write_demo_mcap(tmp_path / "b.mcap", duration_s=6.0, burst_ns=50_000_000)
    with pytest.warns(UserWarning, match="come in bursts"):
        s = load_session(path)
    assert s.metadata["time_source"] == "header"
    ref = load_session(W.write_demo_mcap(tmp_path / "r.mcap", duration_s=6.0))
    np.testing.assert_array_equal(s.column("chassis_ay"), ref.column("chassis_ay"))


def test_bursty_log_times_without_header_stamps_are_refused(tmp_path: Path) -> None:
    from tests.importers import writers as W

    def no_header(topic: str, i: int, msg: dict) -> dict:
        msg.pop("header", None)
        return msg

    path = W.write_demo_mcap(
        tmp_path / "b.mcap", duration_s=6.0, burst_ns=50_000_000, mutate=no_header
    )
    from replay.errors import SessionError

    with pytest.raises(SessionError, match="come in bursts.*header stamps cannot replace"):
        load_session(path)


def _mat_without_time(tmp_path: Path, n: int, rate: float) -> tuple[Path, Path]:
    from scipy.io import savemat

    from tests.importers import writers as W

    cols = W.canonical_columns(duration_s=(n - 1) / rate, rate_hz=rate)
    cols.pop("t")
    path = tmp_path / "notime.mat"
    savemat(path, cols)
    names = "\n".join(
        f'{c} = {{ source = "{c}" }}' for c in cols if c.startswith(("chassis", "cueing"))
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(f'name = "fixed"\n[time]\nrate_hz = {rate}\n[channels]\n{names}\n')
    return path, mapping


def test_a_fixed_rate_gives_time_to_a_matlab_file_without_one(tmp_path: Path) -> None:
    from tests.importers import writers as W

    path, mapping = _mat_without_time(tmp_path, 1201, 200.0)
    ins = inspect_session(path, mapping=mapping)
    assert ins.duration_s == pytest.approx(6.0) and "rate" not in " ".join(ins.notes)
    s = load_session(path, mapping=mapping, rate_hz=200.0)
    assert s.duration_s == pytest.approx(6.0, abs=1e-12)
    ref = W.canonical_columns(duration_s=6.0, rate_hz=200.0)
    np.testing.assert_allclose(s.column("chassis_ay"), ref["chassis_ay"], atol=1e-12)
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[time]\nrate_hz = 200\nsource = "t"\n[channels]\n')
    from replay.errors import ConfigError

    with pytest.raises(ConfigError, match="not both"):
        load_session(path, mapping=bad)


def test_duplicate_and_backward_stamps_dropped_by_name(tmp_path: Path) -> None:
    from replay.errors import SessionError
    from tests.importers import writers as W

    cols = W.canonical_columns(duration_s=6.0)
    order = np.arange(cols["t"].size)
    # a repeated row at 100 and a short backward step: rows 500..502 re-sent after row 505
    order = np.concatenate([order[:101], [100], order[101:506], [500, 501, 502], order[506:]])
    bad = {k: v[order] for k, v in cols.items()}
    path = W.write_csv(tmp_path / "stamps.csv", bad)
    with pytest.raises(SessionError, match='repair = "drop"'):
        load_session(path)
    ins = inspect_session(path)
    assert any("steps backward 1 time(s)" in n for n in ins.notes)
    assert any("repeats a stamp" in n for n in ins.notes)
    names = "\n".join(
        f'{c} = {{ source = "{c}" }}' for c in cols if c.startswith(("chassis", "cueing"))
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(f'name = "m"\n[time]\nsource = "t"\nrepair = "drop"\n[channels]\n{names}\n')
    with pytest.warns(UserWarning, match="4 sample"):
        s = load_session(path, mapping=mapping, rate_hz=W.CANON_HZ)
    # what is left is the clean log, exactly
    np.testing.assert_array_equal(
        s.column("chassis_ay"),
        load_session(
            W.write_csv(tmp_path / "clean.csv", cols), mapping=mapping, rate_hz=W.CANON_HZ
        ).column("chassis_ay"),
    )


# --- VI-grade DiM motion-system logs -------------------------------------------------------
# The layout of a DiM export (seen in public test data of an active-seat project, not
# vendored: no licence): ';'-separated, 'time.TIME', 'cueing_position.*' [rad],
# 'cueing_acceleration.*' [m/s^2], 'in_chassis_acceleration.*' [g], 'in_chassis_velocity.*',
# empty column names, a trailing ';', names repeated, hundreds of columns.


def write_dim_csv(path: Path, with_rates: bool = True, duration_s: float = 8.0) -> dict:
    rate = 200.0
    t = np.arange(int(duration_s * rate) + 1) / rate
    cols: list[tuple[str, np.ndarray]] = [("time.TIME", t)]
    truth = {
        "cueing_position.pitch": 0.02 * np.sin(2 * np.pi * 0.2 * t),
        "cueing_position.roll": -0.03 * np.sin(2 * np.pi * 0.5 * t),
        "cueing_acceleration.longitudinal": 0.4 * np.sin(2 * np.pi * 0.3 * t),
        "cueing_acceleration.lateral": 1.2 * np.sin(2 * np.pi * 0.5 * t),
        "cueing_acceleration.vertical": 0.1 * np.sin(2 * np.pi * 1.0 * t),
        "in_chassis_acceleration.longitudinal": 0.15 * np.sin(2 * np.pi * 0.3 * t),  # g
        "in_chassis_acceleration.lateral": 0.6 * np.sin(2 * np.pi * 0.5 * t),
        "in_chassis_acceleration.vertical": 0.03 * np.sin(2 * np.pi * 1.3 * t),
        "in_chassis_velocity.longitudinal": 30 + np.sin(2 * np.pi * 0.05 * t),
        "in_chassis_velocity.yaw": 0.2 * np.sin(2 * np.pi * 0.5 * t),
    }
    if with_rates:
        truth["in_chassis_velocity.roll"] = 0.05 * np.cos(2 * np.pi * 0.5 * t)
        truth["in_chassis_velocity.pitch"] = -0.01 * np.cos(2 * np.pi * 0.3 * t)
    for axis in ("longitudinal", "lateral", "vertical", "yaw"):
        cols.append((f"cueing_position.{axis}", 0.01 * np.sin(t)))
    cols += [(k, v) for k, v in truth.items()]
    cols += [("", np.zeros_like(t))] * 3  # the export's empty columns
    cols += [
        ("cueing_velocity.roll", np.zeros_like(t)),
        ("in_cueing_velocity.yaw", np.zeros_like(t)),
    ]
    for k in range(190):  # the rest of a DiM export: seat, driver, engine channels
        cols.append((f"out_channel_{k % 95}.value", np.full_like(t, float(k))))  # names repeat
    with open(path, "w") as fh:
        fh.write(";".join(n for n, _ in cols) + ";\n")
        data = np.column_stack([v for _, v in cols])
        for row in data:
            fh.write(";".join(f"{x:.9g}" for x in row) + ";\n")
    return {"t": t, **truth}


def test_vi_grade_dim_layout_detected_with_its_units(tmp_path: Path) -> None:
    truth = write_dim_csv(tmp_path / "dim.csv")
    ins = inspect_session(tmp_path / "dim.csv")
    assert ins.mapping == "vi-grade-dim"
    assert sum(c.numeric for c in ins.channels) > 200
    s = load_session(tmp_path / "dim.csv", rate_hz=200.0)
    t = truth["t"]
    np.testing.assert_allclose(
        s.column("chassis_ay"), truth["in_chassis_acceleration.lateral"] * G0, atol=1e-7
    )
    np.testing.assert_allclose(
        s.column("cueing_ay"), truth["cueing_acceleration.lateral"], atol=1e-8
    )
    np.testing.assert_allclose(s.column("cueing_roll"), truth["cueing_position.roll"], atol=1e-9)
    roll = cumulative_trapezoid(truth["in_chassis_velocity.roll"], t, initial=0.0)
    np.testing.assert_allclose(s.column("chassis_roll"), roll, atol=1e-8)
    assert s.metadata["not_measured"] == ["chassis_pitch", "chassis_roll"]
    assert s.metadata["platform_simulated"] is False
    assert s.metadata["plausibility"]["findings"] == []


def test_vi_grade_dim_without_rates_states_a_level_chassis(tmp_path: Path) -> None:
    write_dim_csv(tmp_path / "dim.csv", with_rates=False)
    with pytest.warns(
        UserWarning, match="chassis_roll is not measured: the mapping states a constant 0"
    ):
        s = load_session(tmp_path / "dim.csv", rate_hz=200.0)
    assert np.all(s.column("chassis_roll") == 0.0) and np.all(s.column("chassis_pitch") == 0.0)
    assert s.metadata["channels"]["chassis_roll"]["from"] == "constant"
    text = inspect_session(tmp_path / "dim.csv").render()
    assert "chassis_roll" in text and "a stated constant (not measured)" in text


def test_vi_grade_dim_runs_end_to_end_and_the_report_says_what_is_not_measured(
    tmp_path: Path,
) -> None:
    from typer.testing import CliRunner

    from replay.cli import _route, app

    write_dim_csv(tmp_path / "dim.csv")
    runner = CliRunner()
    r = runner.invoke(app, _route(["inspect", str(tmp_path / "dim.csv")]))
    assert r.exit_code == 0 and "vi-grade-dim" in r.output
    r = runner.invoke(
        app, _route(["import", str(tmp_path / "dim.csv"), "-o", str(tmp_path / "dim.parquet")])
    )
    assert r.exit_code == 0, r.output
    out = tmp_path / "run"
    r = runner.invoke(
        app, _route(["run", str(tmp_path / "dim.csv"), "-o", str(out), "-s", "actual", "-q"])
    )
    assert r.exit_code == 0, r.output
    from replay.results import load_run
    from reports.html import session_caveats

    caveats = " ".join(session_caveats(load_run(out)))
    assert "chassis_roll is not measured" in caveats


def test_a_clock_restart_joined_as_segments(tmp_path: Path) -> None:
    from tests.importers import writers as W

    cols = W.canonical_columns(duration_s=8.0)  # 200 Hz
    t = cols["t"].copy()
    # the recorder restarted its clock at row 800 (t = 4 s): stamps begin again at 0.5 s
    restarted = t.copy()
    restarted[800:] = t[800:] - t[800] + 0.5
    path = W.write_csv(tmp_path / "restart.csv", {**cols, "t": restarted})
    names = "\n".join(
        f'{c} = {{ source = "{c}" }}' for c in cols if c.startswith(("chassis", "cueing"))
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        f'name = "m"\n[time]\nsource = "t"\nrepair = "segments"\n[channels]\n{names}\n'
    )
    with pytest.warns(UserWarning, match="1 backward step"):
        s = load_session(path, mapping=mapping, rate_hz=W.CANON_HZ)
    # laid end to end at the 5 ms step, the original clock comes back exactly
    assert s.duration_s == pytest.approx(8.0, abs=1e-9)
    np.testing.assert_allclose(s.column("chassis_ay"), cols["chassis_ay"], atol=1e-9)
    assert s.metadata["reader"]["time_segments"] == [pytest.approx(4.0)]


def test_a_motec_style_csv_export_with_a_preamble_reads(tmp_path: Path) -> None:
    # the layout of a MoTeC i2 CSV export (what racing games' and simulators' telemetry goes
    # through): quoted key/value lines, the names, the units, a blank line, the data
    from tests.importers import writers as W

    cols = W.canonical_columns(duration_s=6.0)
    names = ["Time", "G Force Lat", "G Force Long", "G Force Vert", "Roll", "Pitch"]
    data = np.column_stack(
        [
            cols["t"],
            cols["chassis_ay"] / G0,
            cols["chassis_ax"] / G0,
            cols["chassis_az"] / G0,
            np.degrees(cols["chassis_roll"]),
            np.degrees(cols["chassis_pitch"]),
        ]
    )
    lines = [
        '"Format","MoTeC CSV File","","","Workbook","Untitled"',
        '"Venue","calabogie","","","Worksheet","Lap"',
        '"Vehicle","gt3","","","Vehicle Desc",""',
        '"Driver","","","","Engine ID",""',
        '"Device","ACC","","","Session","1"',
        '"Sample Rate","200.000","","","Duration","6.000"',
        "",
        ",".join(f'"{n}"' for n in names),
        ",".join(f'"{u}"' for u in ("s", "G", "G", "G", "deg", "deg")),
        "",
    ]
    lines += [",".join(f'"{x!r}"' for x in map(float, row)) for row in data]
    path = tmp_path / "motec.csv"
    path.write_text("\n".join(lines) + "\n")
    ins = inspect_session(path)
    units = {c.name: c.unit for c in ins.channels}
    assert units["G Force Lat"] == "G" and units["Roll"] == "deg"
    assert ins.duration_s == pytest.approx(6.0)
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        'name = "motec"\n[time]\nsource = "Time"\n[channels]\n'
        'chassis_ax = { source = "G Force Long" }\nchassis_ay = { source = "G Force Lat" }\n'
        'chassis_az = { source = "G Force Vert" }\nchassis_roll = { source = "Roll" }\n'
        'chassis_pitch = { source = "Pitch" }\n'
    )
    s = load_session(path, mapping=mapping, rate_hz=W.CANON_HZ)
    np.testing.assert_allclose(s.column("chassis_ay"), cols["chassis_ay"], atol=1e-9)
    np.testing.assert_allclose(s.column("chassis_roll"), cols["chassis_roll"], atol=1e-12)
