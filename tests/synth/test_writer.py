"""The demo MCAP: deterministic, atomic, readable by the plain mcap reader, as documented."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from importers.synth import (
    DECIMATION,
    LATENCY_NS,
    PLATFORM_TOPIC,
    SEAT_TOPIC,
    VEHICLE_TOPIC,
    SynthSession,
    write_demo_session,
)
from replay.errors import ConfigError, OutputError

DURATION = 4.0  # s: enough messages for every check, fast to write


@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SynthSession]:
    from importers.synth import synthesize

    path = write_demo_session(
        tmp_path_factory.mktemp("mcap") / "demo.mcap", "lap", 5, duration_s=DURATION
    )
    return path, synthesize("lap", 5, DURATION)


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    a = write_demo_session(tmp_path / "a.mcap", "opening", 3, duration_s=2.0)
    b = write_demo_session(tmp_path / "b.mcap", "opening", 3, duration_s=2.0)
    c = write_demo_session(tmp_path / "c.mcap", "opening", 4, duration_s=2.0)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    # nothing but the three outputs is left in the folder (no temporary files)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "b.mcap", "c.mcap"]


@pytest.mark.parametrize("chunk_size", [20_000, 1024 * 1024])
def test_bulk_writer_gives_the_mcap_writers_bytes(tmp_path: Path, chunk_size: int) -> None:
    # independent source: mcap.writer.Writer.add_message, one message at a time; small chunks
    # exercise chunk boundaries inside and across the writer's blocks
    from importers.synth import synthesize, write_session

    s = synthesize("opening", 1, duration_s=25.0)
    a = write_session(s, tmp_path / "bulk.mcap", chunk_size=chunk_size)
    b = write_session(s, tmp_path / "ref.mcap", chunk_size=chunk_size, bulk=False)
    assert a.read_bytes() == b.read_bytes()
    with a.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    assert len(summary.chunk_indexes) > (3 if chunk_size < 100_000 else 1)


def test_default_opening_file(tmp_path: Path) -> None:
    path = write_demo_session(tmp_path / "demo.mcap")
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = {
        summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()
    }
    # 30 s at 500 Hz, 1 kHz, 100 Hz, both ends included
    assert counts == {VEHICLE_TOPIC: 15001, PLATFORM_TOPIC: 30001, SEAT_TOPIC: 3001}
    # compressed chunks with message indexes: the summary has chunk indexes naming zstd
    assert summary.chunk_indexes
    assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    # the file stays small enough to ship as a demo (zstd on JSON)
    assert path.stat().st_size < 6_000_000
    # the streaming reader (no index) with CRC validation reads every message back
    from mcap.reader import NonSeekingReader

    with path.open("rb") as fh:
        n = sum(1 for _ in NonSeekingReader(fh, validate_crcs=True).iter_messages())
    assert n == 15001 + 30001 + 3001


def test_topics_schemas_and_fields(short: tuple[Path, SynthSession]) -> None:
    path, _ = short
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        by_topic = {ch.topic: ch for ch in summary.channels.values()}
        assert set(by_topic) == {VEHICLE_TOPIC, PLATFORM_TOPIC, SEAT_TOPIC}
        names = {t: summary.schemas[ch.schema_id].name for t, ch in by_topic.items()}
        # docs/ARCHITECTURE.md, "Demo session topics"
        assert names == {
            VEHICLE_TOPIC: "asreplay.VehicleState",
            PLATFORM_TOPIC: "asreplay.PlatformState",
            SEAT_TOPIC: "asreplay.SeatCommand",
        }
        for ch in by_topic.values():
            assert ch.message_encoding == "json"
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "jsonschema"
            json.loads(schema.data)  # valid JSON
        first: dict[str, dict] = {}
        for _schema, ch, msg in reader.iter_messages():
            first.setdefault(ch.topic, json.loads(msg.data))
    v = first[VEHICLE_TOPIC]
    assert set(v) == {
        "header",
        "linear_acceleration",
        "orientation",
        "yaw_rate",
        "speed",
        "position",
        "distance",
        "lap",
    }
    assert set(v["header"]) == {"stamp", "frame_id"} and set(v["header"]["stamp"]) == {
        "sec",
        "nanosec",
    }
    assert set(v["linear_acceleration"]) == {"x", "y", "z"}
    assert set(v["orientation"]) == {"roll", "pitch", "yaw"}
    assert set(v["position"]) == {"x", "y"}
    assert isinstance(v["lap"], int)
    p = first[PLATFORM_TOPIC]
    assert set(p) == {"header", "linear_acceleration", "orientation"}
    assert set(p["orientation"]) == {"roll", "pitch"}
    s = first[SEAT_TOPIC]
    assert set(s) == {"header", "inner_pressure_bar"} and len(s["inner_pressure_bar"]) == 8


def test_values_and_timestamps(short: tuple[Path, SynthSession]) -> None:
    path, truth = short
    rows: dict[str, list[tuple[int, int, int, dict]]] = {t: [] for t in DECIMATION}
    with path.open("rb") as fh:
        last = -1
        for _schema, ch, msg in make_reader(fh).iter_messages(log_time_order=False):
            # the file is written in time order (readers may stream it without sorting)
            assert msg.log_time >= last
            last = msg.log_time
            rows[ch.topic].append(
                (msg.log_time, msg.publish_time, msg.sequence, json.loads(msg.data))
            )
    n = truth.t.size
    for topic, dec in DECIMATION.items():
        got = rows[topic]
        idx = np.arange(0, n, dec)
        assert len(got) == idx.size
        stamps = np.array(
            [m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"] for *_, m in got]
        )
        logs = np.array([lt for lt, *_ in got])
        # header stamps on the sample clock; log_time a fixed 2 ms later
        assert np.all(np.diff(stamps) == dec * 1_000_000)
        assert np.all(logs - stamps == LATENCY_NS)
        assert [seq for _, _, seq, _ in got] == list(range(len(got)))

    # the values: the generator's at the message's sample, to %.9g formatting (1e-8 relative)
    def close(a: np.ndarray, b: np.ndarray) -> None:
        assert np.allclose(a, b, rtol=1e-8, atol=1e-12)

    vi = np.arange(0, n, DECIMATION[VEHICLE_TOPIC])
    veh = [m for *_, m in rows[VEHICLE_TOPIC]]
    close(np.array([m["linear_acceleration"]["y"] for m in veh]), truth.chassis_ay[vi])
    close(np.array([m["orientation"]["roll"] for m in veh]), truth.chassis_roll[vi])
    close(np.array([m["speed"] for m in veh]), truth.chassis_speed[vi])
    close(np.array([m["distance"] for m in veh]), truth.chassis_distance[vi])
    assert [m["lap"] for m in veh] == truth.lap[vi].tolist()
    plat = [m for *_, m in rows[PLATFORM_TOPIC]]
    close(np.array([m["linear_acceleration"]["y"] for m in plat]), truth.cueing_ay)
    close(np.array([m["orientation"]["pitch"] for m in plat]), truth.cueing_pitch)
    si = np.arange(0, n, DECIMATION[SEAT_TOPIC])
    seat = np.array([m["inner_pressure_bar"] for *_, m in rows[SEAT_TOPIC]])
    close(seat, truth.recorded_pc[si] / 1e5)


def test_unknown_track_and_nothing_written(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"unknown track 'monza'; known tracks: lap, opening"):
        write_demo_session(tmp_path / "x.mcap", "monza")
    assert list(tmp_path.iterdir()) == []


def test_target_is_a_directory(tmp_path: Path) -> None:
    # the rename onto an existing folder fails: an OutputError, and no temporary left behind
    (tmp_path / "d.mcap").mkdir()
    with pytest.raises(OutputError):
        write_demo_session(tmp_path / "d.mcap", duration_s=1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.mcap"]
