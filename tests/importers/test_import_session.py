"""load_session end to end: synth round trip, resampling, time sources, simulated platform."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import signal

from importers import inspect_session, load_session
from importers.resample import ANTI_ALIAS_FRACTION, ANTI_ALIAS_ORDER
from importers.schema import REQUIRED
from tests.importers import writers as W


@pytest.fixture(scope="module")
def synth_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    from importers.synth.session import synthesize
    from importers.synth.writer import write_demo_session

    path = tmp_path_factory.mktemp("synth") / "demo.mcap"
    write_demo_session(path, "opening", seed=0, duration_s=8.0)
    return path, synthesize("opening", seed=0, duration_s=8.0)


def test_synth_round_trip(synth_file: tuple[Path, Any]) -> None:
    """synth -> MCAP -> import gives the generator's signals back (to resampling error)."""
    path, gen = synth_file
    s = load_session(path, time_source="header")
    assert s.metadata["mapping"]["name"] == "asreplay"
    ref = gen.columns()
    n = s.table.num_rows
    # header stamps are the base clock: the session's samples are the generator's samples
    np.testing.assert_allclose(s.t, ref["t"][:n] - ref["t"][0], atol=1e-9)
    # the writer prints 9 significant digits (%.9g): relative rounding <= 5e-9
    rtol = 5.01e-9
    for c in ("cueing_ax", "cueing_ay", "cueing_roll", "cueing_pitch"):
        # 1 kHz topic on the 1 kHz clock: the text round trip only
        np.testing.assert_allclose(s.column(c), ref[c][:n], rtol=rtol, atol=0, err_msg=c)
    for c in ("chassis_ax", "chassis_ay", "chassis_roll", "chassis_speed"):
        got, want = s.column(c), ref[c][:n]
        # 500 Hz topic: the written samples on its own instants (even indices) ...
        np.testing.assert_allclose(got[::2], want[::2], rtol=rtol, atol=0, err_msg=c)
        # ... and the mean of the two neighbours between them (linear interpolation)
        mid = 0.5 * (want[:-2:2] + want[2::2])
        atol = rtol * np.max(np.abs(want))
        np.testing.assert_allclose(
            got[1:-1:2], mid[: got[1:-1:2].size], rtol=0, atol=atol, err_msg=c
        )
    for j in (1, 5, 8):
        c = f"recorded_pc_{j}"
        # + 1e-9 Pa: source times (integer ns x 1e-9) and the clock (k / rate) differ in the
        # last bit, and the pressures change by up to ~1e5 Pa/s
        np.testing.assert_allclose(
            s.column(c)[::10], ref[c][:n:10], rtol=rtol, atol=1e-9, err_msg=c
        )
    np.testing.assert_array_equal(s.column("lap")[::2], ref["lap"][:n:2])


def test_log_time_and_header_differ_by_the_latency(synth_file: tuple[Path, Any]) -> None:
    from importers.synth.writer import LATENCY_NS

    path, _ = synth_file
    a = load_session(path)
    b = load_session(path, time_source="header")
    assert (
        a.metadata["reader"]["time_origin_ns"] - b.metadata["reader"]["time_origin_ns"]
        == LATENCY_NS
    )
    # same samples, both clocks re-zeroed at their first message: identical columns
    np.testing.assert_array_equal(a.column("cueing_ay"), b.column("cueing_ay")[: a.table.num_rows])


def test_upsampling_error_within_linear_bound(tmp_path: Path) -> None:
    """500 Hz -> 2 kHz: |error| <= h^2/8 max|f''| (linear interpolation), h = 2 ms."""
    path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=3.0)
    s = load_session(path, rate_hz=2000.0)
    assert s.rate_hz == pytest.approx(2000.0, rel=1e-9)
    ref = W.chassis(s.t)
    h = 1 / W.VEHICLE_HZ
    for c, amp, f in (("chassis_ay", 6.0, 0.5), ("chassis_az", 0.4, 1.3)):
        bound = h**2 / 8 * amp * (2 * np.pi * f) ** 2
        err = np.max(np.abs(s.column(c) - ref[c]))
        assert err <= bound * 1.0001 + 1e-12, (c, err, bound)
        assert err > 0.2 * bound  # it is interpolation, not a copy of the truth
    assert (
        "linear interpolation (upsampled)"
        in s.metadata["resampling"]["channels"]["chassis_ay"]["action"]
    )


def test_downsampling_anti_aliases(tmp_path: Path) -> None:
    """2 kHz -> 500 Hz with a 450 Hz tone: it would alias to 50 Hz at full amplitude; the
    anti-alias filter leaves |H(450 Hz)|^2 of it and keeps the 5 Hz tone. The filter is a
    digital (bilinear) Butterworth run forward and backward: squared magnitude
    1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^(2n)), fc = 0.4 x 500 Hz, n = 4."""
    rate_in, rate_out = 2000.0, 500.0
    t = np.arange(int(4 * rate_in) + 1) / rate_in
    slow = np.sin(2 * np.pi * 5 * t)
    fast = 0.5 * np.sin(2 * np.pi * 450 * t)
    cols = W.canonical_columns(4.0, rate_in)
    cols["chassis_ay"] = slow + fast
    s = load_session(W.write_parquet(tmp_path / "s.parquet", cols), rate_hz=rate_out)
    fc = ANTI_ALIAS_FRACTION * rate_out

    def gain(f: float) -> float:
        ratio = np.tan(np.pi * f / rate_in) / np.tan(np.pi * fc / rate_in)
        return float(1 / (1 + ratio ** (2 * ANTI_ALIAS_ORDER)))

    gain_fast, gain_slow = gain(450.0), gain(5.0)
    inner = slice(100, -100)  # past the filter's start/end transients (0.2 s)
    resid = s.column("chassis_ay")[inner] - gain_slow * np.sin(2 * np.pi * 5 * s.t[inner])
    alias_amp = np.max(np.abs(resid))
    assert alias_amp <= 0.5 * gain_fast * 1.05, alias_amp
    assert alias_amp >= 0.5 * gain_fast * 0.9  # the predicted residue is there
    # the straightforward reference without anti-aliasing keeps the full alias
    naive = np.interp(s.t, t - t[0], slow + fast)[inner] - np.sin(2 * np.pi * 5 * s.t[inner])
    assert np.max(np.abs(naive)) > 0.4
    # scipy's own frequency response of the same design agrees with the closed form
    sos = signal.butter(ANTI_ALIAS_ORDER, fc, fs=rate_in, output="sos")
    _, hresp = signal.sosfreqz(sos, worN=[450.0], fs=rate_in)
    assert abs(hresp[0]) ** 2 == pytest.approx(gain_fast, rel=1e-9)


def test_vehicle_only_log_simulates_the_platform(tmp_path: Path) -> None:
    from importers.synth.washout import simulate_platform

    path = W.write_demo_mcap(tmp_path / "veh.mcap", duration_s=4.0, platform=False)
    with pytest.warns(UserWarning, match="simulated"):
        s = load_session(path)
    assert s.metadata["platform_simulated"] is True
    assert all(s.has(c) for c in REQUIRED)
    ch = [s.column(f"chassis_{c}") for c in ("ax", "ay", "az", "roll", "pitch")]
    ref = simulate_platform(s.t, ch[0], ch[1], ch[2], ch[3], ch[4])
    for c in ("cueing_ax", "cueing_ay", "cueing_az", "cueing_roll", "cueing_pitch"):
        np.testing.assert_array_equal(s.column(c), ref[c])
    assert "simulated" in inspect_session(path).render()


def test_inspect_lists_channels_rates_mapping_and_missing(tmp_path: Path) -> None:
    path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=2.0)
    insp = inspect_session(path)
    text = insp.render()
    assert insp.mapping == "asreplay"
    assert insp.duration_s == pytest.approx(2.0)
    rates = {c.name: c.rate_hz for c in insp.channels}
    assert rates["/vehicle/state.linear_acceleration.y"] == pytest.approx(500.0)
    assert rates["/platform/state.orientation.roll"] == pytest.approx(1000.0)
    assert rates["/seat/command.inner_pressure_bar[7]"] == pytest.approx(100.0)
    assert "recorded_pc_8      <- /seat/command.inner_pressure_bar[7]" in text
    assert "chassis_ay         <- /vehicle/state.linear_acceleration.y" in text
    # a file missing things says so
    cols = W.canonical_columns()
    del cols["chassis_ay"]
    bad = inspect_session(W.write_parquet(tmp_path / "b.parquet", cols))
    assert bad.mapping is None
    assert "none of the built-in presets matches" in bad.render()
    assert "chassis_ay" in bad.render()


def test_rate_and_metadata(tmp_path: Path) -> None:
    path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=2.0)
    s = load_session(path, rate_hz=250.0)
    meta = s.metadata
    assert s.rate_hz == pytest.approx(250.0, rel=1e-9)
    import hashlib

    assert meta["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert meta["format"] == "mcap" and meta["mapping"]["name"] == "asreplay"
    assert meta["units_found"]["recorded_pc_1"] == "bar"
    assert "Butterworth" in meta["resampling"]["method"]
    assert meta["resampling"]["channels"]["cueing_ay"]["source_rate_hz"] == pytest.approx(1000.0)
    assert meta["gaps"] == [] and meta["platform_simulated"] is False


def test_written_session_reimports_identically(tmp_path: Path) -> None:
    """import -> write_session_parquet -> import: same columns, provenance kept."""
    from importers import write_session_parquet

    src = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=2.0)
    first = load_session(src)
    out = write_session_parquet(first, tmp_path / "session.parquet")
    again = load_session(out)
    assert again.metadata["mapping"]["name"] == "canonical"
    assert again.table.column_names == first.table.column_names
    for name in first.table.column_names:
        # same clock (k / rate) and samples on it: bit-identical
        np.testing.assert_array_equal(again.column(name), first.column(name), err_msg=name)
    assert again.metadata["reader"]["previous_import"]["sha256"] == first.metadata["sha256"]


def test_session_hash_is_the_file_sha256(tmp_path) -> None:
    """The importer's background hash equals hashlib's over the whole file."""
    import hashlib

    from importers import load_session
    from importers.synth import write_demo_session

    path = write_demo_session(tmp_path / "d.mcap", duration_s=3.0)
    session = load_session(path)
    assert session.metadata["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
