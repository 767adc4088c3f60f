"""The same tests over every reader implementation (mcap-python style).

Each format's file is written by that format's own library (pyarrow, pandas, scipy.io,
hdf5storage, asammdf, the mcap Writer); the reader must hand back exactly what was written.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from importers import load_session
from importers.readers import open_reader
from replay.errors import SessionError
from tests.importers import writers as W

FORMATS = [*W.TABLE_WRITERS, "mcap"]


def make_file(fmt: str, tmp_path: Path) -> tuple[Path, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Write the test signals in ``fmt``; return the path and raw name -> (t, values)."""
    if fmt == "mcap":
        path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=2.0)
        tv = np.arange(1001) / W.VEHICLE_HZ
        tp = np.arange(2001) / W.PLATFORM_HZ
        v, c = W.chassis(tv), W.cueing(tp)
        expected = {
            "/vehicle/state.linear_acceleration.y": (tv, v["chassis_ay"]),
            "/vehicle/state.orientation.roll": (tv, v["chassis_roll"]),
            "/platform/state.linear_acceleration.x": (tp, c["cueing_ax"]),
            "/platform/state.orientation.pitch": (tp, c["cueing_pitch"]),
        }
        return path, expected
    writer, suffix = W.TABLE_WRITERS[fmt]
    cols = W.canonical_columns()
    path = writer(tmp_path / f"s{suffix}", cols)
    return path, {k: (cols["t"], v) for k, v in cols.items() if k != "t"}


@pytest.mark.parametrize("fmt", FORMATS)
def test_channels_listed(fmt: str, tmp_path: Path) -> None:
    path, expected = make_file(fmt, tmp_path)
    reader = open_reader(path)
    names = {c.name for c in reader.channels() if c.numeric}
    assert set(expected) <= names


@pytest.mark.parametrize("fmt", FORMATS)
def test_read_gives_back_what_was_written(fmt: str, tmp_path: Path) -> None:
    path, expected = make_file(fmt, tmp_path)
    reader = open_reader(path)
    raw = reader.read(list(expected))
    for name, (t, values) in expected.items():
        got = raw[name]
        # CSV goes through decimal text (17 significant digits, pandas' parser): 1e-15
        # relative; MCAP JSON numbers parsed by the kernel: within 2 ulp (see _jsonscan);
        # binary formats store float64 as is: exact.
        rtol = 1e-15 if fmt in ("csv", "mcap") else 0.0
        np.testing.assert_allclose(got.values, values, rtol=rtol, atol=1e-300, err_msg=name)
        # MCAP times are relative to the first message (integer ns); others as stored
        np.testing.assert_allclose(got.t - got.t[0], t - t[0], rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("fmt", FORMATS)
def test_unknown_channel_is_named(fmt: str, tmp_path: Path) -> None:
    path, expected = make_file(fmt, tmp_path)
    reader = open_reader(path)
    with pytest.raises(SessionError, match="no channel 'nope'.*the file has: .*") as err:
        reader.read(["nope"])
    assert str(path) in str(err.value)


@pytest.mark.parametrize("fmt", FORMATS)
def test_load_session_same_rate_is_exact(fmt: str, tmp_path: Path) -> None:
    """Source rate = output rate: the session holds the written samples themselves."""
    path, _ = make_file(fmt, tmp_path)
    rate = W.PLATFORM_HZ if fmt == "mcap" else W.CANON_HZ
    s = load_session(path, rate_hz=rate)
    t = s.t
    assert s.metadata["format"] == ("mcap" if fmt == "mcap" else open_reader(path).format)
    exp = W.cueing(t) if fmt == "mcap" else W.cueing(t)
    for name in ("cueing_ay", "cueing_roll"):
        # grid instants coincide with samples (1 ns rounding of MCAP times at most):
        # equal to the analytic values to float64 precision
        np.testing.assert_allclose(s.column(name), exp[name], rtol=0, atol=1e-12)
    assert s.metadata["sha256"]
    assert s.metadata["platform_simulated"] is False


@pytest.mark.parametrize("fmt", ["mcap", "parquet", "feather", "mat5", "mat73", "mdf"])
def test_truncated_file_is_refused(fmt: str, tmp_path: Path) -> None:
    path, _ = make_file(fmt, tmp_path)
    data = path.read_bytes()
    cut = tmp_path / f"cut{path.suffix}"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(SessionError) as err:
        load_session(cut)
    assert str(cut) in str(err.value)


@pytest.mark.parametrize("fmt", FORMATS)
def test_empty_file_is_refused(fmt: str, tmp_path: Path) -> None:
    suffix = ".mcap" if fmt == "mcap" else W.TABLE_WRITERS[fmt][1]
    empty = tmp_path / f"empty{suffix}"
    empty.write_bytes(b"")
    with pytest.raises(SessionError, match="empty"):
        load_session(empty)


@pytest.mark.parametrize(
    ("compression", "chunked"), [("lz4", True), ("none", True), ("none", False)]
)
def test_mcap_layouts(compression: str, chunked: bool, tmp_path: Path) -> None:
    """lz4 and uncompressed chunks, and messages outside any chunk, decode the same."""
    ref = load_session(W.write_demo_mcap(tmp_path / "ref.mcap", duration_s=1.0))
    path = W.write_demo_mcap(
        tmp_path / "x.mcap", duration_s=1.0, compression=compression, chunked=chunked
    )
    s = load_session(path)
    assert s.table.column_names == ref.table.column_names
    for name in s.table.column_names:
        # the same messages in another container: bit-identical columns
        np.testing.assert_array_equal(s.column(name), ref.column(name), err_msg=name)
