"""Write the demo session as an MCAP file: JSON messages with JSON schemas, three rates.

Topics, schemas and fields are those of docs/ARCHITECTURE.md ("Demo session topics"), which the
``asreplay`` import preset reads. Every message has a ``header.stamp`` (the sample's time) and a
``log_time`` 2 ms later (a fixed transport latency, so the two time sources differ measurably);
``publish_time`` equals ``log_time``. Chunks are zstd-compressed, with message indexes and the
summary (statistics, chunk indexes): the layout of :class:`mcap.writer.Writer`, byte for byte,
written by :class:`importers.synth._mcapbulk.BulkWriter`, which takes messages by the block
(``bulk=False`` uses ``Writer.add_message`` itself; the tests check both give the same bytes).

The file is deterministic: same track, seed and duration → the same bytes (every timestamp is
derived from the sample index and a fixed epoch; nothing reads the wall clock). It is written to
a temporary file beside the target and renamed onto it.

Speed: messages are formatted with ``%`` templates on rows of floats (several times faster than
``json.dumps`` of nested dicts) and written block by block, so the text in memory stays bounded
by one block.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from importers.synth._mcapbulk import BulkWriter
from importers.synth.seat import BAR
from importers.synth.session import SynthSession, synthesize
from replay.atomic import atomic_file
from replay.errors import OutputError

EPOCH_SEC = 1_717_250_400  # 2024-06-01T14:00:00Z: the session's fixed start (no wall clock)
LATENCY_NS = 2_000_000  # log_time - header.stamp [ns]
BLOCK = 20_000  # base samples (20 s) formatted and written per step

VEHICLE_TOPIC, PLATFORM_TOPIC, SEAT_TOPIC = "/vehicle/state", "/platform/state", "/seat/command"
# decimation of the 1 kHz base clock per topic: 500 Hz, 1 kHz, 100 Hz
DECIMATION = {VEHICLE_TOPIC: 2, PLATFORM_TOPIC: 1, SEAT_TOPIC: 10}

_HEADER_SCHEMA = {
    "type": "object",
    "properties": {
        "stamp": {
            "type": "object",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nanosec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
            "required": ["sec", "nanosec"],
        },
        "frame_id": {"type": "string"},
    },
    "required": ["stamp", "frame_id"],
}


def _vector(keys: str, unit: str, doc: str) -> dict[str, object]:
    return {
        "type": "object",
        "description": f"{doc} [{unit}]",
        "properties": {k: {"type": "number"} for k in keys},
        "required": list(keys),
    }


SCHEMAS: dict[str, tuple[str, dict[str, object]]] = {
    VEHICLE_TOPIC: (
        "asreplay.VehicleState",
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "asreplay.VehicleState",
            "description": "Vehicle body motion, ISO 8855 axes (x forward, y left, z up), SI",
            "type": "object",
            "properties": {
                "header": _HEADER_SCHEMA,
                "linear_acceleration": _vector(
                    "xyz", "m/s^2", "body acceleration, gravity excluded"
                ),
                "orientation": {
                    "type": "object",
                    "description": "roll (left side up +), pitch (nose down +), yaw [rad]",
                    "properties": {k: {"type": "number"} for k in ("roll", "pitch", "yaw")},
                    "required": ["roll", "pitch", "yaw"],
                },
                "yaw_rate": {"type": "number", "description": "[rad/s]"},
                "speed": {"type": "number", "description": "[m/s]"},
                "position": _vector("xy", "m", "track position"),
                "distance": {"type": "number", "description": "lap distance [m]"},
                "lap": {"type": "integer", "minimum": 1},
            },
            "required": [
                "header",
                "linear_acceleration",
                "orientation",
                "yaw_rate",
                "speed",
                "position",
                "distance",
                "lap",
            ],
        },
    ),
    PLATFORM_TOPIC: (
        "asreplay.PlatformState",
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "asreplay.PlatformState",
            "description": "Motion platform (cueing) state, ISO 8855 axes, SI",
            "type": "object",
            "properties": {
                "header": _HEADER_SCHEMA,
                "linear_acceleration": _vector(
                    "xyz", "m/s^2", "platform acceleration, gravity excluded"
                ),
                "orientation": {
                    "type": "object",
                    "description": "roll (left side up +), pitch (nose down +) [rad]",
                    "properties": {k: {"type": "number"} for k in ("roll", "pitch")},
                    "required": ["roll", "pitch"],
                },
            },
            "required": ["header", "linear_acceleration", "orientation"],
        },
    ),
    SEAT_TOPIC: (
        "asreplay.SeatCommand",
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "asreplay.SeatCommand",
            "description": "Active seat inner-pressure commands, bladders 1..8",
            "type": "object",
            "properties": {
                "header": _HEADER_SCHEMA,
                "inner_pressure_bar": {
                    "type": "array",
                    "items": {"type": "number"},
                    "minItems": 8,
                    "maxItems": 8,
                    "description": "bladders 1..8 [bar]",
                },
            },
            "required": ["header", "inner_pressure_bar"],
        },
    ),
}

_STAMP = '{"header":{"stamp":{"sec":%d,"nanosec":%d},"frame_id":"'
_VEHICLE = (
    _STAMP + 'base_link"},"linear_acceleration":{"x":%.9g,"y":%.9g,"z":%.9g},'
    '"orientation":{"roll":%.9g,"pitch":%.9g,"yaw":%.9g},"yaw_rate":%.9g,"speed":%.9g,'
    '"position":{"x":%.9g,"y":%.9g},"distance":%.9g,"lap":%d}'
)
_PLATFORM = (
    _STAMP + 'platform"},"linear_acceleration":{"x":%.9g,"y":%.9g,"z":%.9g},'
    '"orientation":{"roll":%.9g,"pitch":%.9g}}'
)
_SEAT = _STAMP + 'seat"},"inner_pressure_bar":[' + ",".join(["%.9g"] * 8) + "]}"
_TEMPLATES = {VEHICLE_TOPIC: _VEHICLE, PLATFORM_TOPIC: _PLATFORM, SEAT_TOPIC: _SEAT}
LIBRARY = "asreplay synth (python mcap)"


def _rows(session: SynthSession, topic: str, idx: np.ndarray) -> list[list[float]]:
    """Per-message value rows (sec, nanosec, fields...) for the base-sample indices ``idx``."""
    ns = idx.astype(np.int64) * 1_000_000  # exact: the base clock is 1 ms
    sec = (EPOCH_SEC + ns // 1_000_000_000).astype(np.float64)
    nsec = (ns % 1_000_000_000).astype(np.float64)
    s = session
    # select the block's samples first, then convert (never the whole session per block)
    if topic == VEHICLE_TOPIC:
        cols = [
            c[idx]
            for c in (
                s.chassis_ax,
                s.chassis_ay,
                s.chassis_az,
                s.chassis_roll,
                s.chassis_pitch,
                s.chassis_yaw,
                s.chassis_yaw_rate,
                s.chassis_speed,
                s.chassis_x,
                s.chassis_y,
                s.chassis_distance,
                s.lap,
            )
        ]
    elif topic == PLATFORM_TOPIC:
        cols = [
            c[idx] for c in (s.cueing_ax, s.cueing_ay, s.cueing_az, s.cueing_roll, s.cueing_pitch)
        ]
    else:
        cols = list((s.recorded_pc[idx] / BAR).T)
    table = np.column_stack([sec, nsec, *cols]).astype(np.float64, copy=False)
    out: list[list[float]] = table.tolist()
    return out


def _block(
    session: SynthSession, start: int, stop: int, channels: dict[str, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[bytes]]:
    """Messages of base samples [start, stop) in file order: time, then vehicle, platform, seat.

    Returns channel ids, sequence numbers, log times [ns] and payloads.
    """
    keys, chans, seqs, payloads = [], [], [], []
    for rank, topic in enumerate((VEHICLE_TOPIC, PLATFORM_TOPIC, SEAT_TOPIC)):
        dec = DECIMATION[topic]
        first = -(-start // dec) * dec
        idx = np.arange(first, stop, dec, dtype=np.int64)
        tmpl = _TEMPLATES[topic]
        # one encode per block; payloads never contain a newline
        text = "\n".join([tmpl % tuple(row) for row in _rows(session, topic, idx)])
        payloads.extend(text.encode().split(b"\n") if idx.size else [])
        keys.append(idx * 3 + rank)
        chans.append(np.full(idx.size, channels[topic], dtype=np.uint16))
        seqs.append(idx // dec)
    key = np.concatenate(keys)
    order = np.argsort(key, kind="stable")
    log_time = (key[order] // 3) * 1_000_000 + (EPOCH_SEC * 1_000_000_000 + LATENCY_NS)
    return (
        np.concatenate(chans)[order],
        np.concatenate(seqs)[order].astype(np.uint32),
        log_time.astype(np.uint64),
        [payloads[k] for k in order.tolist()],
    )


def write_session(
    session: SynthSession, path: Path, *, chunk_size: int = 1024 * 1024, bulk: bool = True
) -> Path:
    """Write ``session`` as MCAP at ``path`` (atomically); return the path.

    ``bulk=False`` adds the messages one by one through :class:`mcap.writer.Writer` (the
    reference; same bytes, several times slower).

    Parameters
    ----------
    session : SynthSession
        The synthesized session (:func:`synthesize`).
    path : Path
        The MCAP file to write.
    chunk_size : int
        Uncompressed size of an MCAP chunk [bytes].
    bulk : bool
        Encode whole chunks at once (fast); False: message by message through ``mcap``.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    n = session.t.size
    try:
        with atomic_file(path) as tmp, open(tmp, "wb") as stream:
            writer: BulkWriter | Writer
            if bulk:
                writer = BulkWriter(stream, chunk_size=chunk_size)
            else:
                writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            writer.start(profile="", library=LIBRARY)
            channels = {}
            for topic, (name, schema) in SCHEMAS.items():
                data = json.dumps(schema, sort_keys=True, separators=(",", ":")).encode()
                sid = writer.register_schema(name=name, encoding="jsonschema", data=data)
                rate = session.rate_hz / DECIMATION[topic]
                channels[topic] = writer.register_channel(
                    topic=topic,
                    message_encoding="json",
                    schema_id=sid,
                    metadata={"rate_hz": f"{rate:g}"},
                )
            writer.add_metadata(
                "asreplay.synth",
                {
                    "track": session.track,
                    "seed": str(session.seed),
                    "duration_s": f"{session.duration_s:.3f}",
                    "base_rate_hz": f"{session.rate_hz:g}",
                    "lap_time_s": f"{session.lap_time_s:.3f}",
                    "transport_latency_ns": str(LATENCY_NS),
                    "epoch_sec": str(EPOCH_SEC),
                },
            )
            for start in range(0, n, BLOCK):
                ch, seq, log_time, payloads = _block(
                    session, start, min(start + BLOCK, n), channels
                )
                if isinstance(writer, BulkWriter):
                    writer.add_messages(ch, seq, log_time, log_time, payloads)
                else:
                    for c, q, lt, p in zip(
                        ch.tolist(), seq.tolist(), log_time.tolist(), payloads, strict=True
                    ):
                        writer.add_message(c, lt, p, lt, q)
            writer.finish()
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    return path


def write_demo_session(
    path: Path | str, track: str = "opening", seed: int = 0, *, duration_s: float | None = None
) -> Path:
    """Synthesize the demo session and write it as MCAP (see :func:`synthesize`).

    Parameters
    ----------
    path : path
        Output file; written to a temporary file beside it and renamed (nothing half-written).
    track : str
        "opening" (30 s) or "lap" (one flying lap, 5.05 km).
    seed : int
        Vibration seed; the same arguments give a byte-identical file.
    duration_s : float, optional
        Session length [s] (laps repeat), e.g. 3600 for a benchmark hour.

    Returns
    -------
    Path

    Raises
    ------
    ConfigError
        Unknown track (the message lists the known ones), bad seed or duration.
    OutputError
        The file cannot be written.
    """
    session = synthesize(track, seed, duration_s)
    return write_session(session, Path(path))
