"""MCAP session logs: JSON, protobuf and ROS 2 CDR messages.

The file is read record by record (MCAP spec: magic, then ``opcode u8 | length u64 | body``),
chunks decompressed here (zstd, lz4 or none, CRC checked), so that damage is found where it is
and, with ``recover=True``, everything readable before or around it is kept.

JSON topics take the columnar path (:mod:`importers._jsonscan`): a numba kernel walks the
chunk's records and the JSON text and fills float64 columns, a few 10^6 messages/s. Chunks are
read through a read-only memory mapping of the file; two worker threads each decompress a
chunk, check its CRC-32 (libdeflate), index and tally its records in one pass and decode it
while it is still in that core's cache; the main thread keeps the records in file order
(Schema and Channel records first) and fills each topic's columns in place. Protobuf
(``mcap-protobuf-support``) and ROS 2 CDR (``mcap-ros2-support``) messages are decoded one by
one by those packages' decoders (about 10^5 messages/s), as is anything else the decoders know.

``time_source="log_time"`` uses the record's log time; ``"header"`` the message's own stamp
(``header.stamp.{sec,nanosec}``, or ``timestamp.{seconds,nanos}`` / ``timestamp.{sec,nsec}``
for foxglove schemas).
"""

from __future__ import annotations

import json
import math
import mmap
import re
import struct
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import deflate
import numpy as np

from importers import _jsonscan as js
from importers.base import ChannelInfo, RawChannel, Reader
from importers.limits import chunk_budget_bytes, gib
from importers.ros_messages import ros1_decoder
from replay.errors import SessionError

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_DATA_END, OP_STATISTICS, OP_CHUNK_INDEX = 0x0F, 0x0B, 0x08
_RECORD_NAMES = {OP_SCHEMA: "Schema", OP_CHANNEL: "Channel", OP_STATISTICS: "Statistics"}
_RECORD_NAMES |= {OP_CHUNK_INDEX: "Chunk Index", OP_CHUNK: "Chunk", OP_MESSAGE: "Message"}
HEADER_STAMPS = (
    ("header.stamp.sec", "header.stamp.nanosec"),
    ("header.stamp.secs", "header.stamp.nsecs"),
    ("timestamp.seconds", "timestamp.nanos"),
    ("timestamp.sec", "timestamp.nsec"),
)
_SPARE = 8  # first messages kept per channel while probing
_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


@dataclass
class _Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class _Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str] = field(default_factory=dict)


@dataclass
class _Topic:
    """Accumulates one topic's messages while reading."""

    name: str
    encoding: str
    paths: list[str]
    json: bool
    times: list[np.ndarray] = field(default_factory=list)
    values: list[np.ndarray] = field(default_factory=list)
    rows: list[list[float]] = field(default_factory=list)
    row_times: list[int] = field(default_factory=list)
    # JSON topics: arrays sized from the message counts the file declares, filled in place
    # (one copy per value); messages beyond the declared count go to ``times``/``values``
    out_t: np.ndarray | None = None
    out_v: np.ndarray | None = None
    filled: int = 0
    overflow: bool = False

    def add(self, lt: np.ndarray, vals: np.ndarray) -> None:
        """Append a batch of a JSON topic: log times (n,) and values (fields, n)."""
        n = lt.size
        if self.out_t is not None and not self.overflow and self.filled + n <= self.out_t.size:
            assert self.out_v is not None
            self.out_t[self.filled : self.filled + n] = lt
            self.out_v[:, self.filled : self.filled + n] = vals
            self.filled += n
            return
        self.overflow = True  # from here on in lists, which keeps the order
        self.times.append(lt.copy())
        self.values.append(vals.copy())

    def collected(self) -> tuple[np.ndarray, np.ndarray]:
        """Log times (n,) and values (fields, n) of a JSON topic, in file order."""
        parts_t, parts_v = list(self.times), list(self.values)
        if self.out_t is not None and self.out_v is not None:
            parts_t.insert(0, self.out_t[: self.filled])
            parts_v.insert(0, self.out_v[:, : self.filled])
        self.times, self.values, self.out_t, self.out_v = [], [], None, None
        if not parts_t:
            return np.zeros(0, np.int64), np.zeros((len(self.paths), 0))
        if len(parts_t) == 1:
            return parts_t[0], parts_v[0]
        return np.concatenate(parts_t), np.concatenate(parts_v, axis=1)


def _string(body: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", body, pos)
    return bytes(body[pos + 4 : pos + 4 + n]).decode("utf-8", errors="replace"), pos + 4 + n


def _parse_schema(body: bytes) -> _Schema:
    (sid,) = struct.unpack_from("<H", body, 0)
    name, pos = _string(body, 2)
    enc, pos = _string(body, pos)
    (n,) = struct.unpack_from("<I", body, pos)
    return _Schema(sid, name, enc, bytes(body[pos + 4 : pos + 4 + n]))


def _parse_channel(body: bytes) -> _Channel:
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, pos = _string(body, 4)
    enc, pos = _string(body, pos)
    return _Channel(cid, sid, topic, enc, _channel_metadata(body, pos))


def _channel_metadata(body: bytes, pos: int) -> dict[str, str]:
    """The channel record's metadata map (``rate_hz`` and the like); empty when absent or
    malformed (it is informative only)."""
    out: dict[str, str] = {}
    try:
        (n,) = struct.unpack_from("<I", body, pos)
        pos += 4
        end = min(pos + n, len(body))
        while pos < end:
            key, pos = _string(body, pos)
            value, pos = _string(body, pos)
            out[key] = value
    except struct.error:
        pass
    return out


def tokens(path: str) -> list[str | int]:
    """Split a mapping's field path into keys and list indices.

    Parameters
    ----------
    path : str
        A dotted field path with optional indices, as a mapping names a message field.

    Returns
    -------
    list of str or int
        The keys (str) and indices (int) in order.

    Examples
    --------
    >>> tokens("a.b[2].c")
    ['a', 'b', 2, 'c']
    """
    return [int(i) if i else k for k, i in _TOKEN.findall(path)]


def get_path(obj: Any, toks: Sequence[str | int]) -> Any:
    """The field of a decoded message at a tokenised path.

    Parameters
    ----------
    obj : object
        A decoded message: a dict (JSON), a ROS 2 or protobuf object, or lists of them.
    toks : sequence of str or int
        The path as :func:`tokens` splits it: keys (items of a dict, attributes of an object)
        and list indices.

    Returns
    -------
    object
        The value found there (a missing key raises KeyError, AttributeError or IndexError,
        which the caller reports with the channel's name).
    """
    for tok in toks:
        obj = obj[tok] if isinstance(tok, int) or isinstance(obj, dict) else getattr(obj, tok)
    return obj


def flatten(obj: Any, prefix: str = "", out: dict[str, Any] | None = None) -> dict[str, Any]:
    """Numeric leaves of a decoded message (dict, ROS 2 object, protobuf, lists) by path.

    Booleans, strings and bytes are left out (flags and labels, not measurements); ``None``
    is kept as ``None``; lists longer than 64 values (images, point clouds) are skipped.

    Parameters
    ----------
    obj : object
        A decoded message or a part of it.
    prefix : str
        The path of ``obj`` inside the message (``""`` at the top).
    out : dict, optional
        The dict to add the leaves to (a new one when not given).

    Returns
    -------
    dict
        Field path (as :func:`tokens` reads it) -> numeric value, in the message's units.

    Examples
    --------
    >>> flatten({"accel": {"x": 1.5, "ok": True}, "cov": [0.1, 0.2]})
    {'accel.x': 1.5, 'cov[0]': 0.1, 'cov[1]': 0.2}
    """
    out = {} if out is None else out
    if isinstance(obj, bool | np.bool_):
        pass  # a flag, not a measurement (read as NaN if a mapping names it)
    elif isinstance(obj, int | float | np.integer | np.floating):
        out[prefix] = obj
    elif obj is None:
        out[prefix] = None
    elif isinstance(obj, str | bytes | bytearray):
        pass
    elif isinstance(obj, dict):
        for k, v in obj.items():
            flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif hasattr(obj, "DESCRIPTOR") and hasattr(obj.DESCRIPTOR, "fields"):  # protobuf
        for fd in obj.DESCRIPTOR.fields:
            flatten(getattr(obj, fd.name), f"{prefix}.{fd.name}" if prefix else fd.name, out)
    elif hasattr(obj, "__slots__") and not isinstance(obj, np.ndarray):  # ROS 2 dynamic
        for k in obj.__slots__:
            flatten(getattr(obj, k), f"{prefix}.{k}" if prefix else k, out)
    # arrays of a few values (covariances, pressures); not images or point clouds
    elif hasattr(obj, "__len__") and hasattr(obj, "__getitem__") and len(obj) <= 64:
        for i in range(len(obj)):
            flatten(obj[i], f"{prefix}[{i}]", out)
    return out


def _ros1_decoder(path: Path, topic: str, schema: _Schema) -> Any:
    """ROS 1 messages in MCAP (``ros1`` encoding), decoded by ``rosbags`` from the schema."""
    try:
        return ros1_decoder(schema.name, schema.data)
    except Exception as exc:
        raise SessionError(
            f"{path}: topic {topic}: cannot read the ros1msg schema {schema.name!r}: {exc}"
        ) from exc


class McapReader(Reader):
    """Reader for ``.mcap`` files (any profile; JSON, protobuf and ROS 2 messages)."""

    format = "mcap"
    suffixes = (".mcap",)

    def __init__(self, path: Path, *, time_source: str = "log_time", recover: bool = False):
        super().__init__(path, time_source=time_source, recover=recover)
        self._schemas: dict[int, _Schema] = {}
        self._channels: dict[int, _Channel] = {}
        self._first: dict[int, bytes] = {}
        # a few more first messages per channel: one damaged message must not hide a topic
        self._spare: dict[int, list[bytes]] = {}
        self._counts: dict[int, int] = {}
        self._span: dict[int, list[int]] = {}
        self._listing: list[ChannelInfo] | None = None
        self._decoders: dict[int, Any] = {}
        self._size = self.path.stat().st_size
        self._all_topics = False
        self._topic_slot: dict[str, int] = {}
        self.damage: list[str] = []
        # what the summary section declares (None: the file has no summary to check against)
        self._stats_total: int | None = None
        self._stats_span: tuple[int, int] | None = None
        self._chunk_index: list[tuple[int, int, int]] = []  # (chunk offset, start, end log time)
        # where a Schema/Channel record came from: data-section records win over the summary's
        self._from_summary: set[tuple[int, int]] = set()
        self._known_ids = np.zeros(65536, dtype=np.bool_)  # channel ids with a Channel record
        self._reset_tally()

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:
        return head.startswith(MAGIC)

    # -- damage ---------------------------------------------------------------------------
    def _damaged(self, msg: str) -> None:
        """A damaged part of the file: an error, or with ``recover`` a note and a warning."""
        text = f"{self.path}: {msg}"
        if not self.recover:
            raise SessionError(f"{text} (recover=True / --recover reads what is readable)")
        if text not in self.damage:
            self.damage.append(text)
            warnings.warn(f"recovering: {text}", stacklevel=4)

    # -- record stream --------------------------------------------------------------------
    def _records(
        self, fh: BinaryIO, mapped: memoryview | None = None
    ) -> Iterator[tuple[int, Any, int]]:
        """The file's records in order: ``(opcode, body, byte offset)``; with ``mapped`` (the
        whole file memory-mapped) a Chunk's body is a view of the mapping, not a copy."""
        head = fh.read(8)
        if head != MAGIC:
            raise SessionError(
                f"{self.path}: not an MCAP file (the first 8 bytes are {head[:8]!r}, "
                f"expected {MAGIC!r})"
            )
        pos = 8
        while True:
            hdr = fh.read(9)
            if not hdr:
                self._damaged(f"truncated at byte {pos} of {self._size}: no footer (end of file)")
                return
            if len(hdr) < 9:
                self._damaged(f"truncated at byte {pos} of {self._size}: incomplete record header")
                return
            op, length = struct.unpack("<BQ", hdr)
            if length > self._size - pos - 9:
                self._damaged(
                    f"record at byte {pos} (opcode 0x{op:02x}) claims {length} bytes but only "
                    f"{self._size - pos - 9} remain: the file is truncated or corrupt"
                )
                return
            if op == OP_FOOTER and pos + 9 + length + len(MAGIC) != self._size:
                # a flipped opcode (a Chunk's 0x06 read as 0x02) would end the file here
                self._damaged(
                    f"the record at byte {pos} has the Footer opcode but is not at the end of "
                    f"the file ({self._size - pos - 9 - length} bytes follow it)"
                )
                fh.seek(length, 1)  # recovering: skip it and read on
                pos += 9 + length
                continue
            body: bytes | memoryview
            if op == OP_CHUNK and mapped is not None:
                body = mapped[pos + 9 : pos + 9 + length]
                fh.seek(length, 1)
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_FOOTER):
                body = fh.read(length)
            else:  # attachments, indexes, metadata...: skipped without reading them
                fh.seek(length, 1)
                body = b""
            yield op, body, pos
            pos += 9 + length
            if op == OP_FOOTER:
                return

    def _note_record(self, op: int, body: bytes, pos: int, *, in_summary: bool = False) -> None:
        """Note a Schema or Channel record; a data-section record wins over the summary's copy.

        ``pos`` is the record's byte offset in the file (or, negative, ``-(chunk offset)`` for a
        record inside the chunk at that offset), for the error message.
        """
        where = f"at byte {pos}" if pos >= 0 else f"in the chunk at byte {-pos}"
        try:
            rec: _Schema | _Channel = (
                _parse_schema(body) if op == OP_SCHEMA else _parse_channel(body)
            )
        except (struct.error, ValueError) as exc:
            self._damaged(f"the {_RECORD_NAMES[op]} record {where} is malformed ({exc})")
            return
        table: dict[int, Any] = self._schemas if op == OP_SCHEMA else self._channels
        key = (op, rec.id)
        known = table.get(rec.id)
        if known is None:
            table[rec.id] = rec
            if in_summary:
                self._from_summary.add(key)
            return
        if known == rec or in_summary:
            return
        if key in self._from_summary:
            # the summary is a copy of what the data section holds: the original decides
            self._from_summary.discard(key)
            table[rec.id] = rec
            self._listing = None
            self.warnings.append(
                f"the summary's {_RECORD_NAMES[op]} record {rec.id} ({self._describe(known)}) "
                f"disagrees with the data section's {where} ({self._describe(rec)}): the data "
                "section's is used"
            )

    @staticmethod
    def _describe(rec: _Schema | _Channel) -> str:
        if isinstance(rec, _Channel):
            return f"topic {rec.topic!r}, schema {rec.schema_id}, {rec.message_encoding!r}"
        return f"schema {rec.name!r}, {rec.encoding!r}"

    def _chunk_data(self, body: bytes, pos: int) -> np.ndarray | None:
        """Decompressed records of a chunk (None if it is damaged and we are recovering)."""
        try:
            _start, _end, usize, crc = struct.unpack_from("<QQQI", body, 0)
            comp, p = _string(body, 28)
            (n,) = struct.unpack_from("<Q", body, p)
            data = memoryview(body)[p + 8 : p + 8 + n]
            if len(data) != n:
                raise ValueError(f"records length {n} exceeds the chunk")
            self._check_chunk_size(comp, data, usize)
            if comp == "":
                raw = bytes(data)
            elif comp == "zstd":
                import zstandard

                raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
            elif comp == "lz4":
                import lz4.frame

                raw = lz4.frame.decompress(data)
            else:
                raise ValueError(f"unsupported compression {comp!r}")
            if len(raw) != usize:
                raise ValueError(f"decompressed to {len(raw)} bytes, expected {usize}")
            # libdeflate's CRC-32 (the same checksum as zlib's, several times faster)
            if crc and deflate.crc32(raw) != crc:
                raise ValueError("CRC mismatch of the decompressed records")
        except Exception as exc:  # any decoder error means this chunk is unreadable
            self._damaged(f"chunk at byte {pos} is corrupt ({type(exc).__name__}: {exc})")
            return None
        return np.frombuffer(raw, dtype=np.uint8)

    @staticmethod
    def _check_chunk_size(comp: str, data: memoryview, usize: int) -> None:
        """Believe a chunk's declared decompressed size only within bounds, before allocating."""
        budget = chunk_budget_bytes()
        if usize > budget:
            raise ValueError(
                f"it declares {gib(usize)} of records, more than the {gib(budget)} a chunk may hold"
            )
        if comp == "" and usize != len(data):
            raise ValueError(f"uncompressed, it holds {len(data)} bytes but declares {usize}")
        if comp == "zstd":
            import zstandard

            framed = zstandard.frame_content_size(bytes(data[:18]))
            if framed >= 0 and framed != usize:
                raise ValueError(f"its zstd frame holds {framed} bytes but it declares {usize}")
        elif comp == "lz4":
            import lz4.frame

            framed = int(lz4.frame.get_frame_info(bytes(data[:32])).get("content_size") or 0)
            if framed and framed != usize:
                raise ValueError(f"its lz4 frame holds {framed} bytes but it declares {usize}")

    # -- iteration over message batches ---------------------------------------------------
    def _stage1(self, op: int, body: bytes, pos: int) -> tuple[np.ndarray, Any] | None:
        """Decompress a chunk, find its records and tally its messages (a worker thread)."""
        if op == OP_CHUNK:
            buf = self._chunk_data(body, pos)
            if buf is None:
                return None
        else:  # a message record outside any chunk
            buf = np.frombuffer(struct.pack("<BQ", op, len(body)) + body, dtype=np.uint8)
        return buf, js.index_chunk(buf)

    def _stage1_decode(
        self, op: int, body: bytes, pos: int, arrays: tuple[np.ndarray, ...], want_json: bool
    ) -> tuple[np.ndarray, Any, tuple[np.ndarray, ...], Any] | None:
        """:meth:`_stage1`, then the decoding with the channel slots known when the chunk was
        queued, while the chunk is still in this core's cache. Used only if no Schema or
        Channel record changed the slots meanwhile (:meth:`_batches` checks), else decoded
        again; a chunk that holds such records itself is left to the second stage."""
        got = self._stage1(op, body, pos)
        if got is None:
            return None
        buf, scan = got
        offsets, others = scan[0], scan[1]
        decoded = None
        if offsets.size and not others.size:
            json_slots = arrays[1] if want_json else np.zeros_like(arrays[1])
            decoded = js.decode_messages(buf, offsets, arrays[0], json_slots, arrays[2], arrays[3])
        return buf, scan, arrays, decoded

    def _stage2(
        self, buf: np.ndarray, pos: int, scan: Any, slots: dict[int, int], want_json: bool
    ) -> Any:
        """In file order: note the chunk's schemas/channels, then queue the decoding."""
        offsets, offs, ops, status, ids, counts, lo, hi = scan
        if offs.size:
            raw = buf.tobytes()
            for off, opc in zip(offs.tolist(), ops.tolist(), strict=True):
                (length,) = struct.unpack_from("<Q", raw, off + 1)
                self._note_record(opc, raw[off + 9 : off + 9 + length], -pos)
            self._refresh(slots)
        if status != js.OK:
            # the messages before the bad record are intact
            self._damaged(f"chunk at byte {pos} has corrupt record framing")
        self._tally_chunk(ids, counts, int(lo), int(hi), pos)
        arr = self._arrays
        json_slots = arr[1] if want_json else np.zeros_like(arr[1])
        return offsets, (buf, offsets, arr[0], json_slots, arr[2], arr[3])

    def _finish(self, buf: np.ndarray, offsets: np.ndarray, pos: int, out: Any) -> Any:
        sl, lt, vals, doff, dlen, bad = out
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            # the channel id sits 22 bytes before the payload; the index in file order
            ch = self._channels.get(int(js._u16(buf, int(doff[first]) - 22)))
            index = int(np.searchsorted(offsets, doff[first] - 31))
            self._damaged(
                f"{int(bad.sum())} message(s) of the chunk at byte {pos} are not valid JSON "
                f"(first: message {index} of the chunk, topic {ch.topic if ch else '?'})"
            )
            keep = ~bad
            sl, lt, vals, doff, dlen = sl[keep], lt[keep], vals[:, keep], doff[keep], dlen[keep]
        return buf, sl, lt, vals, doff, dlen

    def _batches(
        self, slots: dict[int, int], want_json: bool, stop: Any = None
    ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Yield decoded message batches (per chunk, or per loose message record), in order.

        Two worker threads decompress and decode chunks (zstandard and the numba kernels
        release the GIL); schemas and channels are noted in file order between the two stages
        so that a channel is known before any later chunk is decoded. At most ``window``
        chunks are in flight: memory stays bounded for any file size.
        """
        from collections import deque
        from concurrent.futures import Future, ThreadPoolExecutor

        window = 4
        raw_q: deque[Any] = deque()
        dec_q: deque[Any] = deque()
        with ThreadPoolExecutor(max_workers=2) as pool, open(self.path, "rb") as fh:
            self._reset_tally()
            # chunks are read through a read-only mapping of the file: the workers decompress
            # straight from the page cache (no copy in the main thread); the mapping closes
            # when the last view of it is gone
            mapped = None
            if self._size > 0:
                mapped = memoryview(mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ))

            def advance() -> None:
                fut, pos = raw_q.popleft()
                got = fut.result()
                if got is None:
                    return
                buf, scan, used, decoded = got
                offsets, args = self._stage2(buf, pos, scan, slots, want_json)
                if not offsets.size:
                    return
                if decoded is not None and used is self._arrays:
                    # decoded in the first stage with the slots that still hold
                    done: Future[Any] = Future()
                    done.set_result(decoded)
                    dec_q.append((done, buf, offsets, pos))
                else:
                    dec_q.append((pool.submit(js.decode_messages, *args), buf, offsets, pos))

            def ready() -> Any:
                fut, buf, offsets, pos = dec_q.popleft()
                return self._finish(buf, offsets, pos, fut.result())

            try:
                for op, body, pos in self._records(fh, mapped):
                    if op in (OP_SCHEMA, OP_CHANNEL):
                        self._note_record(op, body, pos)
                        self._refresh(slots)
                    elif op in (OP_CHUNK, OP_MESSAGE):
                        if op == OP_CHUNK:
                            self._chunks_read.add(pos)
                        raw_q.append(
                            (
                                pool.submit(
                                    self._stage1_decode, op, body, pos, self._arrays, want_json
                                ),
                                pos,
                            )
                        )
                    else:
                        continue  # indexes, statistics, attachments, metadata, the summary
                    while len(raw_q) > window:
                        advance()
                    while len(dec_q) > window:
                        yield ready()
                        if stop is not None and stop():
                            return
                while raw_q:
                    advance()
                    while len(dec_q) > window:
                        yield ready()
                while dec_q:
                    yield ready()
                    if stop is not None and stop():
                        return
            finally:
                for fut, *_ in (*raw_q, *dec_q):
                    fut.cancel()

    # -- what was read, against what the summary declares ---------------------------------
    def _reset_tally(self) -> None:
        self._count_by_id = np.zeros(65536, dtype=np.int64)  # messages read per channel id
        self._read_counts: dict[int, int] = {}  # the same, as a dict, after a full pass
        self._read_span: list[int] = []  # [min, max] log time of every message read
        self._chunks_read: set[int] = set()
        self._undefined: dict[int, int] = {}  # channel id without a Channel record -> chunk

    def _tally_chunk(self, ids: np.ndarray, counts: np.ndarray, lo: int, hi: int, pos: int) -> None:
        """Add a chunk's messages per channel id (``ids``, ``counts``, from
        :func:`importers._jsonscan.index_chunk`) and their log-time span ``lo..hi`` [ns]."""
        if not ids.size:
            return
        self._count_by_id[ids] += counts
        span = self._read_span
        self._read_span = [min(span[0], lo), max(span[1], hi)] if span else [lo, hi]
        unknown = ids[~self._known_ids[ids]]
        if unknown.size:
            self._undefined.setdefault(int(unknown[0]), pos)

    def _check_read(self) -> None:
        """After a full pass: every message has a channel, and the summary agrees.

        A disagreement is damage (an error, or with ``recover`` a warning that says how much
        was kept), so that no session comes out silently short.
        """
        ids = np.flatnonzero(self._count_by_id)
        self._read_counts = dict(zip(ids.tolist(), self._count_by_id[ids].tolist(), strict=True))
        for cid in ids.tolist():
            if cid in self._channels:
                continue
            pos = self._undefined.get(cid)
            where = f" (first in the chunk at byte {pos})" if pos is not None else ""
            self._damaged(
                f"{self._read_counts[cid]} message(s) on channel id {cid}, which no Channel "
                f"record defines{where}: they cannot be read"
            )
        problems: list[str] = []
        if self._stats_total is not None:
            read_total = sum(self._read_counts.values())
            if read_total != self._stats_total:
                problems.append(
                    f"its Statistics record counts {self._stats_total} messages, "
                    f"{read_total} were read"
                )
            for cid, expected in sorted(self._counts.items()):
                got = self._read_counts.get(cid, 0)
                if got != expected:
                    ch = self._channels.get(cid)
                    topic = ch.topic if ch else f"channel id {cid}"
                    problems.append(f"{topic}: {got} of {expected} messages")
        missing = [off for off, _s, _e in self._chunk_index if off not in self._chunks_read]
        if missing:
            shown = ", ".join(str(m) for m in missing[:5]) + (" ..." if len(missing) > 5 else "")
            problems.append(
                f"{len(missing)} of the {len(self._chunk_index)} chunks of its chunk index were "
                f"not read (at byte {shown})"
            )
        if self._stats_span is not None and self._stats_total:
            s0, s1 = self._stats_span
            r = self._read_span
            if not r or r[0] != s0 or r[1] != s1:
                got_span = (
                    f"{(r[0] - s0) * 1e-9:.3f} .. {(r[1] - s0) * 1e-9:.3f} s" if r else "none"
                )
                problems.append(
                    f"it spans {(s1 - s0) * 1e-9:.3f} s of log time, the messages read {got_span}"
                )
        if problems:
            kept = self._kept_text()
            self._damaged(
                "the summary section disagrees with what was read: "
                + "; ".join(problems)
                + (f" ({kept})" if kept else "")
            )

    def _kept_text(self) -> str:
        """``"kept N of M messages, X of Y s"`` (empty when the summary declares nothing)."""
        if self._stats_total is None:
            return ""
        read_total = sum(self._read_counts.values())
        text = f"kept {read_total} of {self._stats_total} messages"
        if self._stats_span is not None and self._read_span:
            s0, s1 = self._stats_span
            r0, r1 = self._read_span
            # time covered: the span read, less the log time of chunks the index lists but
            # that were not read (their intervals merged)
            lost = sorted(
                (max(a, r0), min(b, r1))
                for off, a, b in self._chunk_index
                if off not in self._chunks_read and min(b, r1) > max(a, r0)
            )
            lost_ns, end = 0, r0
            for a, b in lost:
                a = max(a, end)
                if b > a:
                    lost_ns, end = lost_ns + (b - a), b
            text += f", {(r1 - r0 - lost_ns) * 1e-9:.3f} of {(s1 - s0) * 1e-9:.3f} s"
            if lost:
                gaps = ", ".join(
                    f"{(a - s0) * 1e-9:.3f}..{(b - s0) * 1e-9:.3f} s" for a, b in lost[:3]
                )
                text += f" (missing {gaps}{' ...' if len(lost) > 3 else ''})"
        return text

    def _refresh(self, slots: dict[int, int]) -> None:
        """Rebuild the kernel's lookup arrays after channels appeared."""
        chan_slot = np.full(65536, -1, dtype=np.int32)
        if self._all_topics:
            self._topic_slot = {ch.topic: 0 for ch in self._channels.values()}
        for cid, ch in self._channels.items():
            if ch.topic in self._topic_slot:
                chan_slot[cid] = self._topic_slot[ch.topic]
        slots.clear()
        slots.update({cid: int(chan_slot[cid]) for cid in self._channels})
        self._known_ids = np.zeros(65536, dtype=np.bool_)
        self._known_ids[list(self._channels)] = True
        self._arrays = (chan_slot, *self._slot_arrays)

    def _setup(self, topics: list[_Topic]) -> None:
        self._topic_slot = {tp.name: i for i, tp in enumerate(topics)}
        kmax = max([len(tp.paths) for tp in topics if tp.json] + [1])
        wanted = np.zeros((max(len(topics), 1), kmax), dtype=np.uint64)
        n_wanted = np.zeros(max(len(topics), 1), dtype=np.int64)
        is_json = np.zeros(max(len(topics), 1), dtype=np.bool_)
        for i, tp in enumerate(topics):
            if tp.json:
                wanted[i, : len(tp.paths)] = [js.path_hash(p) for p in tp.paths]
                n_wanted[i] = len(tp.paths)
                is_json[i] = True
        self._slot_arrays = (is_json, wanted, n_wanted)

    # -- summary --------------------------------------------------------------------------
    def _read_summary(self) -> bool:
        """Schemas, channels, message counts and the chunk index from the summary section."""
        try:
            return self._read_summary_records()
        except (struct.error, ValueError) as exc:
            self._damaged(f"the summary section is malformed ({exc})")
            self._counts, self._span, self._chunk_index = {}, {}, []
            self._stats_total = self._stats_span = None
            return False

    def _read_summary_records(self) -> bool:
        if self._size < 8 + 9 + 20 + 8:
            return False
        with open(self.path, "rb") as fh:
            fh.seek(self._size - 8 - 29)
            tail = fh.read(37)
            if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
                return False
            summary_start, _, _ = struct.unpack_from("<QQI", tail, 9)
            if not summary_start:
                return False
            end = self._size - 8 - 29
            if summary_start > end:
                raise ValueError(f"the Footer puts it at byte {summary_start}, past the footer")
            fh.seek(summary_start)
            pos = summary_start
            while pos < end:
                hdr = fh.read(9)
                if len(hdr) < 9:
                    raise ValueError(f"incomplete record header at byte {pos}")
                op, length = struct.unpack("<BQ", hdr)
                if length > end - pos - 9:
                    raise ValueError(
                        f"the record at byte {pos} (opcode 0x{op:02x}) claims {length} bytes, "
                        f"{end - pos - 9} remain before the footer"
                    )
                body = fh.read(length)
                if op in (OP_SCHEMA, OP_CHANNEL):
                    self._note_record(op, body, pos, in_summary=True)
                elif op == OP_STATISTICS:
                    self._note_statistics(body, pos)
                elif op == OP_CHUNK_INDEX:
                    # message start/end time u64, chunk start offset u64, chunk length u64, ...
                    t0, t1, offset = struct.unpack_from("<QQQ", body, 0)
                    self._chunk_index.append((offset, t0, t1))
                pos += 9 + length
        return bool(self._channels)

    def _note_statistics(self, body: bytes, pos: int) -> None:
        # message_count u64, schema u16, channel/attachment/metadata/chunk u32 counts,
        # start u64, end u64, then the channel -> count map
        (total,) = struct.unpack_from("<Q", body, 0)
        start, stop = struct.unpack_from("<QQ", body, 26)
        (n_map,) = struct.unpack_from("<I", body, 42)
        if n_map % 10 or 46 + n_map > len(body):
            raise ValueError(
                f"the Statistics record at byte {pos} has a channel count map of {n_map} bytes"
            )
        counts = {}
        for k in range(n_map // 10):
            cid, cnt = struct.unpack_from("<HQ", body, 46 + 10 * k)
            counts[cid] = cnt
        if sum(counts.values()) != total:
            raise ValueError(
                f"the Statistics record at byte {pos} counts {total} messages but its channels "
                f"{sum(counts.values())}"
            )
        self._stats_total = total
        self._stats_span = (start, stop) if total else None
        for cid, cnt in counts.items():
            self._counts[cid] = cnt
            self._span[cid] = [start, stop]

    def _probe(self) -> None:
        """Find every channel, its message count and a first message to learn its fields."""
        have_summary = self._read_summary()
        topics = [_Topic(name="*", encoding="", paths=[], json=False)]
        self._setup(topics)
        self._topic_slot = {}
        slots: dict[int, int] = {}
        # every channel into one slot: we only need the slot table to see each channel
        counts: dict[int, int] = {}
        spans: dict[int, list[int]] = {}

        def all_seen() -> bool:
            # channels the statistics say are empty need no first message
            return have_summary and all(
                c in self._first or self._counts.get(c, 1) == 0 for c in self._channels
            )

        self._refresh(slots)
        for buf, _sl, lt, _v, doff, dlen in self._batches_all(slots):
            # the channel id sits 22 bytes before the payload
            cid_arr = buf[doff - 22].astype(np.int64) | (buf[doff - 21].astype(np.int64) << 8)
            for cid in np.unique(cid_arr).tolist():
                sel = np.flatnonzero(cid_arr == cid)
                if cid not in self._first:
                    i = int(sel[0])
                    self._first[cid] = buf[doff[i] : doff[i] + dlen[i]].tobytes()
                    self._spare[cid] = [
                        buf[doff[j] : doff[j] + dlen[j]].tobytes() for j in sel[1:_SPARE].tolist()
                    ]
                if not have_summary:
                    counts[cid] = counts.get(cid, 0) + sel.size
                    t = lt[sel]
                    sp = spans.setdefault(cid, [int(t.min()), int(t.max())])
                    sp[0], sp[1] = min(sp[0], int(t.min())), max(sp[1], int(t.max()))
            if all_seen():
                break
        if not have_summary:
            self._counts, self._span = counts, spans

    def _batches_all(self, slots: dict[int, int]) -> Iterator[Any]:
        """Batches with every channel in slot 0 and no JSON parsing (probing)."""
        self._all_topics = True
        try:
            self._refresh(slots)
            yield from self._batches(slots, want_json=False)
        finally:
            self._all_topics = False

    # -- decoding helpers -----------------------------------------------------------------
    def _decoder(self, ch: _Channel) -> Any:
        if ch.id in self._decoders:
            return self._decoders[ch.id]
        enc = ch.message_encoding
        schema = self._schemas.get(ch.schema_id)
        dec: Any = None
        if enc == "json":
            dec = json.loads
        elif enc == "ros1" and schema is not None and schema.encoding == "ros1msg":
            dec = _ros1_decoder(self.path, ch.topic, schema)
        else:
            from mcap.records import Schema

            ms = (
                Schema(id=schema.id, name=schema.name, encoding=schema.encoding, data=schema.data)
                if schema
                else None
            )
            factories: list[Any] = []
            try:
                from mcap_ros2.decoder import DecoderFactory as Ros2

                factories.append(Ros2())
            except ImportError:  # pragma: no cover - a pinned dependency
                pass
            try:
                from mcap_protobuf.decoder import DecoderFactory as Proto

                factories.append(Proto())
            except ImportError:  # pragma: no cover
                pass
            for f in factories:
                try:
                    dec = f.decoder_for(enc, ms)
                except Exception as exc:
                    raise SessionError(
                        f"{self.path}: topic {ch.topic}: cannot build a {enc} decoder for schema "
                        f"{schema.name if schema else None!r}: {exc}"
                    ) from exc
                if dec is not None:
                    break
        self._decoders[ch.id] = dec
        return dec

    def declared_rates(self) -> dict[str, float]:
        """Rates recorders declare in the channel metadata (``rate_hz``, ``frequency``) [Hz],
        for every raw channel of the topic."""
        by_topic: dict[str, float] = {}
        for ch in self._channels.values():
            for key in ("rate_hz", "frequency", "rate"):
                try:
                    rate = float(ch.metadata.get(key, ""))
                except ValueError:
                    continue
                if rate > 0 and math.isfinite(rate):
                    by_topic.setdefault(ch.topic, rate)
                    break
        return {c.name: by_topic[c.source] for c in self.channels() if c.source in by_topic}

    def channels(self) -> list[ChannelInfo]:
        if self._listing is not None:
            return self._listing
        self._probe()
        out: list[ChannelInfo] = []
        by_topic: dict[str, _Channel] = {}
        for ch in sorted(self._channels.values(), key=lambda c: c.id):
            by_topic.setdefault(ch.topic, ch)
        for topic, ch in by_topic.items():
            ids = [c.id for c in self._channels.values() if c.topic == topic]
            count = sum(self._counts.get(i, 0) for i in ids)
            spans = [self._span[i] for i in ids if i in self._span]
            rate = None
            if spans and count > 1:
                dur = (max(s[1] for s in spans) - min(s[0] for s in spans)) * 1e-9
                rate = (count - 1) / dur if dur > 0 else None
            first = next((self._first[i] for i in ids if i in self._first), None)
            if first is None:
                out.append(ChannelInfo(name=topic, source=topic, count=count, numeric=False))
                continue
            dec = self._decoder(ch)
            if dec is None:
                schema = self._schemas.get(ch.schema_id)
                self.warnings.append(
                    f"topic {topic}: no decoder for encoding {ch.message_encoding!r} "
                    f"(schema {schema.encoding if schema else None!r}); skipped"
                )
                out.append(ChannelInfo(name=topic, source=topic, count=count, numeric=False))
                continue
            leaves = self._first_leaves(topic, dec, first, ids)
            if leaves is None:
                continue
            for p in leaves:
                out.append(
                    ChannelInfo(
                        name=f"{topic}.{p}", source=topic, field=p, count=count, rate_hz=rate
                    )
                )
        self._listing = out
        self.info.update(
            topics={
                t: {
                    "encoding": c.message_encoding,
                    "schema": (
                        self._schemas[c.schema_id].name if c.schema_id in self._schemas else ""
                    ),
                }
                for t, c in by_topic.items()
            }
        )
        return out

    def _first_leaves(
        self, topic: str, dec: Any, first: bytes, ids: list[int]
    ) -> dict[str, Any] | None:
        """The fields of a topic's first decodable message (None: none of the first few is).

        A damaged first message is damage (an error; with ``recover`` a warning) but does not
        drop the topic when one of the next messages decodes."""
        spare = [m for i in ids for m in self._spare.get(i, [])]
        for k, msg in enumerate([first, *spare]):
            try:
                leaves = flatten(dec(msg))
            except Exception as exc:
                if k == 0:
                    self._damaged(f"topic {topic}: its first message cannot be decoded ({exc})")
                continue
            if k == 0 or leaves:
                return leaves
        self._damaged(
            f"topic {topic}: none of its first {1 + len(spare)} messages can be decoded; "
            "the topic is left out"
        )
        return None

    def _stamp_paths(self, topic: str) -> tuple[str, str]:
        have = {c.field for c in self.channels() if c.source == topic}
        for sec, nsec in HEADER_STAMPS:
            if sec in have and nsec in have:
                return sec, nsec
        raise SessionError(
            f"{self.path}: time_source='header' but topic {topic} has no header stamp "
            f"(looked for {', '.join(s for s, _ in HEADER_STAMPS)}); use time_source='log_time'"
        )

    def read(self, names: Sequence[str]) -> dict[str, RawChannel]:
        listing = {c.name: c for c in self.channels()}
        per_topic: dict[str, list[str]] = {}
        for name in names:
            if name not in listing or not listing[name].field:
                raise self._unknown(name)
            c = listing[name]
            per_topic.setdefault(c.source, []).append(c.field)
        topics: list[_Topic] = []
        for topic, fields in per_topic.items():
            ch = next(c for c in self._channels.values() if c.topic == topic)
            paths = list(dict.fromkeys(fields))
            if self.time_source == "header":
                paths += list(self._stamp_paths(topic))
            topics.append(
                _Topic(topic, ch.message_encoding, paths, json=ch.message_encoding == "json")
            )
        self._setup(topics)
        for tp in topics:
            declared = sum(
                self._counts.get(c.id, 0) for c in self._channels.values() if c.topic == tp.name
            )
            if tp.json and declared:
                tp.out_t = np.empty(declared, dtype=np.int64)
                tp.out_v = np.empty((len(tp.paths), declared))
        slots: dict[int, int] = {}
        self._refresh(slots)
        n_bad_before = len(self.damage)
        msgs = 0
        batches = self._batches(slots, want_json=True)
        for buf, sl, lt, vals, doff, dlen in batches:
            msgs += sl.size
            # rows come grouped by slot: each topic is one contiguous block; copied out so
            # the chunk's matrix (sized for the widest topic) is freed now, not at the end
            bounds = np.searchsorted(sl, np.arange(len(topics) + 1))
            for i, tp in enumerate(topics):
                lo, hi = int(bounds[i]), int(bounds[i + 1])
                if hi == lo:
                    continue
                if tp.json:
                    tp.add(lt[lo:hi], vals[: len(tp.paths), lo:hi])
                else:
                    self._decode_python(tp, buf, np.arange(lo, hi), lt, doff, dlen)
        self._check_read()
        out: dict[str, RawChannel] = {}
        t_ref: int | None = None
        for tp in topics:
            if tp.json:
                # (fields, messages): each field's samples contiguous
                t_ns, vals = tp.collected()
            else:
                t_ns = np.asarray(tp.row_times, dtype=np.int64)
                vals = np.asarray(tp.rows, dtype=np.float64).reshape(-1, len(tp.paths)).T.copy()
            if self.time_source == "header":
                sec, nsec = vals[-2], vals[-1]
                bad = np.flatnonzero(~(np.isfinite(sec) & np.isfinite(nsec)))
                if bad.size:
                    raise SessionError(
                        f"{self.path}: topic {tp.name}: message {int(bad[0])} has no header stamp"
                    )
                t_ns = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
            elif t_ns.size > 1 and bool(np.any(np.diff(t_ns) < 0)):
                # the MCAP specification does not require log-time order within a file
                order = np.argsort(t_ns, kind="stable")
                t_ns, vals = t_ns[order], vals[:, order]
                self.warnings.append(
                    f"topic {tp.name}: messages are not in log-time order in the file; "
                    "sorted by log time"
                )
            if t_ref is None and t_ns.size:
                t_ref = int(t_ns[0])
            t = (t_ns - (t_ref or 0)).astype(np.float64)
            t *= 1e-9  # in place: the same product, one temporary fewer
            wanted = set(names)
            for k, p in enumerate(tp.paths):
                name = f"{tp.name}.{p}"
                if name in wanted and name not in out:
                    out[name] = RawChannel(t=t, values=vals[k])
            del vals
        self.info.update(
            time_source=self.time_source,
            time_origin_ns=t_ref,
            messages_decoded=msgs,
        )
        if self.damage:
            self.info["recovered"] = {
                "problems": self.damage,
                "bytes_total": self._size,
                "messages_recovered": msgs,
                "messages_in_summary": self._stats_total,
                "kept": self._kept_text() or None,
                "new_problems": len(self.damage) - n_bad_before,
            }
        return out

    def _decode_python(
        self,
        tp: _Topic,
        buf: np.ndarray,
        sel: np.ndarray,
        lt: np.ndarray,
        doff: np.ndarray,
        dlen: np.ndarray,
    ) -> None:
        toks = [tokens(p) for p in tp.paths]
        ch_cache: dict[int, Any] = {}
        raw = buf.tobytes()
        bad, first_error = 0, ""
        for i in sel.tolist():
            o, n = int(doff[i]), int(dlen[i])
            cid = raw[o - 22] | (raw[o - 21] << 8)
            dec = ch_cache.get(cid)
            if dec is None:
                dec = ch_cache[cid] = self._decoder(self._channels[cid])
            try:
                msg = dec(raw[o : o + n])
            except Exception as exc:
                bad += 1
                first_error = first_error or f"{type(exc).__name__}: {exc}"
                continue
            row = []
            for tk in toks:
                try:
                    v = get_path(msg, tk)
                    row.append(np.nan if v is None or isinstance(v, bool) else float(v))
                except (AttributeError, KeyError, IndexError, TypeError, ValueError):
                    row.append(np.nan)
            tp.rows.append(row)
            tp.row_times.append(int(lt[i]))
        if bad:
            # one note per topic and chunk, with the count: kept and dropped are both said
            self._damaged(
                f"topic {tp.name}: {bad} of {len(sel)} message(s) in a chunk cannot be decoded "
                f"and are left out (first: {first_error})"
            )
