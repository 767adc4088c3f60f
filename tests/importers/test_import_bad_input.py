"""Bad input: each a clear SessionError / MissingChannelError naming file, channel, sample."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from importers import load_session, write_session_parquet
from replay.errors import ConfigError, InputError, MissingChannelError, SessionError
from tests.importers import writers as W


def _chunk_offsets(path: Path) -> list[tuple[int, int]]:
    """(offset, length) of the Chunk records, found with the mcap library's own reader."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    out = []
    with open(path, "rb") as fh:
        reader = StreamReader(fh, emit_chunks=True)
        pos = 8
        for rec in reader.records:
            end = reader._stream.count
            if isinstance(rec, Chunk):
                out.append((pos, end - pos))
            pos = end
    return out


def test_truncated_mcap_refused_then_recovered(tmp_path: Path) -> None:
    path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=6.0, chunk_size=64 * 1024)
    data = path.read_bytes()
    chunks = _chunk_offsets(path)
    # cut in the middle of a chunk about 60 % into the file
    off, length = next(c for c in chunks if c[0] > 0.6 * len(data))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: off + length // 2])
    with pytest.raises(
        SessionError, match=r"cut\.mcap: record at byte \d+ .*truncated or corrupt.*recover=True"
    ):
        load_session(cut)
    with pytest.warns(UserWarning, match="recovering"):
        s = load_session(cut, recover=True)
    rec = s.metadata["recovered"]
    assert rec["bytes_total"] == off + length // 2
    assert rec["problems"] and "truncated" in rec["problems"][0]
    # everything before the damaged chunk is kept: the session ends within one chunk's
    # duration (64 KiB of messages is < 0.3 s here) of the damage
    full = load_session(path)
    assert 0.4 * full.duration_s < s.duration_s < full.duration_s
    np.testing.assert_array_equal(
        s.column("cueing_ay"), full.column("cueing_ay")[: s.table.num_rows]
    )


def test_corrupt_chunk_refused_then_recovered(tmp_path: Path) -> None:
    path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=6.0, chunk_size=64 * 1024)
    data = bytearray(path.read_bytes())
    chunks = _chunk_offsets(path)
    off, length = chunks[len(chunks) // 2]
    # scribble over the compressed records of a middle chunk (framing intact)
    mid = off + length // 2
    data[mid : mid + 64] = bytes(range(64))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(SessionError, match=rf"bad\.mcap: chunk at byte {off} is corrupt"):
        load_session(bad)
    # recovering drops that chunk: the hole is a gap, refused unless allowed
    with pytest.warns(UserWarning), pytest.raises(SessionError, match="gap"):
        load_session(bad, recover=True)
    with pytest.warns(UserWarning):
        s = load_session(bad, recover=True, allow_gaps=True)
    assert any(f"chunk at byte {off}" in p for p in s.metadata["recovered"]["problems"])
    assert s.metadata["gaps"], "the dropped chunk must be listed as a gap"
    assert s.duration_s == pytest.approx(6.0, abs=0.01)


def test_not_an_mcap(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not a log")
    with pytest.raises(SessionError, match="not an MCAP file"):
        load_session(p)


def test_mcap_without_messages(tmp_path: Path) -> None:
    from mcap.writer import Writer

    p = tmp_path / "nothing.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start()
        w.finish()
    with pytest.raises(MissingChannelError, match="nothing.mcap"):
        load_session(p)


def test_missing_required_channel_lists_what_is_there(tmp_path: Path) -> None:
    def drop_ay(topic: str, i: int, msg: dict) -> dict:
        if topic == "/vehicle/state":
            del msg["linear_acceleration"]["y"]
        return msg

    path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=1.0, mutate=drop_ay)
    with pytest.raises(MissingChannelError) as err:
        load_session(path, mapping="asreplay")
    text = str(err.value)
    assert "chassis_ay" in text and "/vehicle/state.linear_acceleration.y" in text
    assert "/vehicle/state.linear_acceleration.x" in text  # what the file has
    # auto-detection says no preset matches, and why
    with pytest.raises(MissingChannelError, match="no built-in mapping matches.*chassis_ay"):
        load_session(path)


def test_partial_platform_is_an_error(tmp_path: Path) -> None:
    cols = W.canonical_columns()
    del cols["cueing_roll"]
    path = W.write_parquet(tmp_path / "s.parquet", cols)
    with pytest.raises(MissingChannelError, match="cueing_roll"):
        load_session(path)


def test_unknown_unit_in_mapping(tmp_path: Path) -> None:
    path = W.write_parquet(tmp_path / "s.parquet", W.canonical_columns())
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        "\n".join(
            f'[channels.{c}]\nsource = "{c}"'
            + ('\nunit = "furlongs/fortnight^2"' if c == "chassis_ay" else "")
            for c in ("chassis_ax", "chassis_ay", "chassis_az", "chassis_roll", "chassis_pitch")
        )
    )
    # a mistake in the mapping file is a configuration error (exit 2), not a bad log (exit 3)
    with pytest.raises(
        ConfigError, match=r"channels\.chassis_ay.*unknown unit 'furlongs/fortnight\^2'"
    ):
        load_session(path, mapping=mapping)


def test_wrong_dimension_unit(tmp_path: Path) -> None:
    path = W.write_parquet(tmp_path / "s.parquet", W.canonical_columns())
    mapping = tmp_path / "m.toml"
    mapping.write_text('[channels.chassis_ay]\nsource = "chassis_ay"\nunit = "bar"\n')
    with pytest.raises(
        ConfigError,  # the mapping is wrong, not the log
        match="'bar' is a pressure, but this channel is a acceleration|'bar' is a pressure",
    ):
        load_session(path, mapping=mapping)


def test_unknown_unit_in_file(tmp_path: Path) -> None:
    from asammdf import MDF, Signal

    cols = W.canonical_columns()
    mdf = MDF(version="4.10")
    mdf.append(
        [
            Signal(v, cols["t"], name=k, unit="parsecs" if k == "chassis_az" else "")
            for k, v in cols.items()
            if k != "t"
        ]
    )
    path = tmp_path / "u.mf4"
    mdf.save(path, overwrite=True)
    mdf.close()
    with pytest.raises(SessionError, match=r"u\.mf4: channel chassis_az .*unknown unit 'parsecs'"):
        load_session(path)


def test_nan_names_channel_and_sample(tmp_path: Path) -> None:
    cols = W.canonical_columns()
    cols["chassis_ay"][123] = np.nan
    path = W.write_csv(tmp_path / "s.csv", cols)
    with pytest.raises(
        SessionError,
        match=r"s\.csv: channel chassis_ay \(chassis_ay\): value nan at sample 123 \(t = 0\.615000 s\)",
    ):
        load_session(path)


def test_nan_in_mcap_json(tmp_path: Path) -> None:
    def nan_roll(topic: str, i: int, msg: dict) -> dict:
        if topic == "/platform/state" and i == 77:
            msg["orientation"]["roll"] = None  # JSON null
        return msg

    path = W.write_demo_mcap(tmp_path / "s.mcap", duration_s=1.0, mutate=nan_roll)
    with pytest.raises(
        SessionError,
        match=r"channel cueing_roll \(/platform/state\.orientation\.roll\): value nan at sample 77",
    ):
        load_session(path)


def test_time_going_backwards(tmp_path: Path) -> None:
    cols = W.canonical_columns()
    cols["t"][300], cols["t"][301] = cols["t"][301], cols["t"][300]
    path = W.write_parquet(tmp_path / "s.parquet", cols)
    with pytest.raises(
        SessionError,
        match=r"time goes backwards at sample 301 \(t\[300\] = 1\.505000000 s, t\[301\] = 1\.500000000 s\)",
    ):
        load_session(path)


def test_mcap_out_of_log_time_order_is_sorted_but_header_time_going_backwards_is_not(
    tmp_path: Path,
) -> None:
    """The MCAP specification allows messages out of log-time order (issue #15: they were
    refused as "time goes backwards"); a message's own header clock going backwards still is."""
    from mcap.writer import Writer

    from importers.mcap_file import McapReader

    path = tmp_path / "back.mcap"
    t = np.arange(200) / 100.0
    v = W.chassis(t)
    log_times = 10**18 + np.arange(t.size) * 10_000_000
    log_times[150] -= 25_000_000  # between messages 147 and 148
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("asreplay.VehicleState", "jsonschema", b"{}")
        cid = w.register_channel("/vehicle/state", "json", sid)
        for i in range(t.size):
            lt = int(log_times[i])
            w.add_message(cid, lt, json.dumps(W.vehicle_msg(v, i, lt)).encode(), lt)
        w.finish()
    reader = McapReader(path)
    rc = reader.read(["/vehicle/state.linear_acceleration.y"])[
        "/vehicle/state.linear_acceleration.y"
    ]
    order = np.argsort(log_times, kind="stable")
    # the JSON kernel's number parser is within 1 ulp of float()
    np.testing.assert_allclose(rc.values, v["chassis_ay"][order], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(rc.t, (log_times[order] - log_times[order][0]) * 1e-9)
    assert any("not in log-time order" in text for text in reader.warnings)
    with pytest.warns(UserWarning, match="sorted by log time"):
        session = load_session(path)
    assert session.duration_s == pytest.approx(1.99, abs=1e-9)
    with pytest.raises(
        SessionError, match=r"back\.mcap: channel chassis_ax .*time goes backwards at sample 150"
    ):
        load_session(path, time_source="header")


def test_duplicate_timestamps(tmp_path: Path) -> None:
    cols = W.canonical_columns()
    cols["t"][200] = cols["t"][199]
    path = W.write_csv(tmp_path / "s.csv", cols)
    with pytest.raises(
        SessionError,
        match=r"duplicate timestamp at sample 200 \(t\[199\] = t\[200\] = 0\.995000000 s\)",
    ):
        load_session(path)


def test_gap_refused_then_reported(tmp_path: Path) -> None:
    cols = W.canonical_columns()
    keep = (cols["t"] < 1.0) | (cols["t"] > 1.2)  # samples 1.0 .. 1.2 s dropped: 0.995 -> 1.205
    cols = {k: v[keep] for k, v in cols.items()}
    path = W.write_parquet(tmp_path / "s.parquet", cols)
    with pytest.raises(
        SessionError, match=r"gap of 0\.2100 s at sample 200 \(t = 0\.995000 \.\. 1\.205000 s\)"
    ):
        load_session(path)
    with pytest.warns(UserWarning, match="gap"):
        s = load_session(path, allow_gaps=True)
    gaps = s.metadata["gaps"]
    assert {g["channel"] for g in gaps} >= {"chassis_ax", "cueing_ay"}
    assert gaps[0]["duration_s"] == pytest.approx(0.21, abs=1e-12)


def test_empty_csv_and_header_only(tmp_path: Path) -> None:
    p = tmp_path / "h.csv"
    p.write_text("t,chassis_ax\n")
    with pytest.raises(SessionError, match="no data rows"):
        load_session(p)


def test_errors_are_input_errors_with_exit_code(tmp_path: Path) -> None:
    p = tmp_path / "missing.mcap"
    with pytest.raises(InputError) as err:
        load_session(p)
    assert err.value.exit_code == 3


def test_nothing_half_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """write_session_parquet is atomic: a failing write leaves neither target nor temp file."""
    import importers.load as load_module

    s = load_session(W.write_parquet(tmp_path / "s.parquet", W.canonical_columns()))
    out = tmp_path / "out" / "session.parquet"

    def boom(table, path):  # the disk fills up half-way
        Path(path).write_bytes(b"PAR1 partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(load_module, "write_table", boom)
    with pytest.raises(OSError):
        write_session_parquet(s, out)
    assert not out.exists()
    assert list(out.parent.iterdir()) == []
    monkeypatch.undo()
    write_session_parquet(s, out)
    import pyarrow.parquet as pq

    back = pq.read_table(out)
    assert back.equals(s.table)
    assert json.loads(back.schema.metadata[b"asreplay"])["sha256"] == s.metadata["sha256"]


@pytest.mark.bigfile
@pytest.mark.skipif(
    os.environ.get("ASREPLAY_BIG_FILE_TEST") != "1", reason="set ASREPLAY_BIG_FILE_TEST=1"
)
def test_two_gigabyte_file_streams_in_bounded_memory(tmp_path: Path) -> None:
    """A 2 GiB MCAP imports with peak memory far below the file size (streamed by chunk).

    Messages carry a 1 KiB padding string (a log with bulky fields we do not import), so the
    file is 2 GiB while the session is ~1.5 M messages; memory is measured in a subprocess
    from its VmHWM (reset after imports) so the test's own allocations do not count.
    """
    import subprocess
    import sys

    path = tmp_path / "big.mcap"
    pad = "x" * 1024
    target = 2 * 1024**3
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=4 << 20, compression=CompressionType.NONE)
        w.start()
        ids = {}
        for topic in ("/vehicle/state", "/platform/state"):
            sid = w.register_schema(topic, "jsonschema", b"{}")
            ids[topic] = w.register_channel(topic, "json", sid)
        i = 0
        base = 10**18
        block = np.arange(1000) / 1000.0
        while fh.tell() < target:
            t = i + block
            v, c = W.chassis(t), W.cueing(t)
            for k in range(block.size):
                lt = base + int(round(t[k] * 1e9))
                if k % 2 == 0:
                    m = W.vehicle_msg(v, k, lt)
                    m["padding"] = pad
                    w.add_message(ids["/vehicle/state"], lt, json.dumps(m).encode(), lt)
                m = W.platform_msg(c, k, lt)
                m["padding"] = pad
                w.add_message(ids["/platform/state"], lt, json.dumps(m).encode(), lt)
            i += 1
        w.finish()
    size = path.stat().st_size
    assert size >= target
    root = str(Path(__file__).resolve().parents[2])
    code = (
        f"import sys, json, pathlib, tempfile; sys.path.insert(0, {root!r})\n"
        "import importers, importers.mcap_file\n"
        "from tests.importers.writers import write_demo_mcap\n"
        "with tempfile.TemporaryDirectory() as d:  # warm up imports and the numba cache\n"
        "    importers.load_session(write_demo_mcap(pathlib.Path(d) / 'w.mcap', 1.0))\n"
        "rss = lambda k: [int(l.split()[1]) * 1024 for l in open('/proc/self/status') if l.startswith(k)][0]\n"
        "base = rss('VmRSS')\n"
        "open('/proc/self/clear_refs', 'w').write('5')  # reset the high-water mark\n"
        f"s = importers.load_session({str(path)!r})\n"
        "print(json.dumps({'rows': s.table.num_rows, 'table': s.table.nbytes, 'base': base,\n"
        "                  'hwm': rss('VmHWM'), 'dur': s.duration_s}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["dur"] == pytest.approx(i - 0.001, abs=0.01)
    grew = res["hwm"] - res["base"]
    # bounded: what the import adds is a small multiple of the session it builds (raw
    # channels + resampled columns, as in benchmarks/import.md), not of the 2 GiB file;
    # holding the file (or its decoded messages) whole would need at least its size.
    # Measured: +311 MB for a 139 MB table from a 2.15 GB file.
    assert grew < 3 * res["table"], res
    assert grew < size / 4, res
