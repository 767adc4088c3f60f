"""A bulk MCAP writer: the layout of :class:`mcap.writer.Writer`, messages added by the block.

``mcap.writer.Writer.add_message`` costs about 8 µs per message in Python (a dataclass, six
``struct.pack`` calls, index bookkeeping), which is most of the time of writing an hour of the
demo session (5.76 M messages). This writer produces **the same bytes** as ``Writer`` with the
same settings (zstd chunks, message indexes, CRCs, statistics, repeated schemas and channels,
chunk/metadata indexes and summary offsets; the tests compare the two byte for byte), but takes
messages as arrays: record headers are packed by NumPy, chunk boundaries found with a cumulative
sum, message indexes written from arrays. Everything else is written with the record classes
of ``mcap.records``.

Chunking rule (as ``Writer``): after a message is added, the chunk is finished when its
uncompressed size exceeds ``chunk_size``.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

_MSG_HEADER = np.dtype(
    [
        ("op", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)
_HDR = _MSG_HEADER.itemsize  # 31 bytes: opcode, length, then the message's fixed fields


class BulkWriter:
    """Write an MCAP file whose messages come in time-ordered blocks.

    Parameters
    ----------
    stream : binary file
        Positioned at its start (``tell()`` is used for offsets).
    chunk_size : int
        Uncompressed chunk size that, once exceeded, finishes a chunk [bytes].
    """

    def __init__(self, stream: IO[bytes], chunk_size: int = 1024 * 1024) -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._metadata_count = 0
        # the chunk in progress
        self._pieces: list[bytes | memoryview] = []
        self._size = 0
        self._n_in_chunk = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._index: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}

    # -- records outside the message stream, as Writer writes them --------------------------
    def _record(self, rec: object) -> bytes:
        rb = RecordBuilder()
        rec.write(rb)  # type: ignore[attr-defined]
        return bytes(rb.end())

    def start(self, profile: str, library: str) -> None:
        self._stream.write(MCAP0_MAGIC)
        self._stream.write(self._record(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._add_to_chunk(self._record(schema))
        return schema.id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )
        self._channels.append(channel)
        self._add_to_chunk(self._record(channel))
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self._stream.tell()
        rec = self._record(Metadata(name=name, metadata=data))
        self._stream.write(rec)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))
        self._metadata_count += 1

    def _add_to_chunk(self, rec: bytes) -> None:
        # schema/channel records go into the open chunk (Writer's chunk builder does this)
        self._pieces.append(rec)
        self._size += len(rec)

    # -- messages --------------------------------------------------------------------------
    def add_messages(
        self,
        channel: np.ndarray,
        sequence: np.ndarray,
        log_time: np.ndarray,
        publish_time: np.ndarray,
        data: list[bytes],
    ) -> None:
        """Append messages (arrays of equal length, ``data`` the payloads), in file order."""
        m = len(data)
        if m == 0:
            return
        lengths = np.fromiter(map(len, data), dtype=np.int64, count=m)
        hdr = np.empty(m, dtype=_MSG_HEADER)
        hdr["op"] = int(Opcode.MESSAGE)
        hdr["length"] = lengths + (_HDR - 9)
        hdr["channel"] = channel
        hdr["sequence"] = sequence
        hdr["log_time"] = log_time
        hdr["publish_time"] = publish_time
        hbytes = memoryview(hdr.tobytes())
        rec_len = lengths + _HDR
        csum = np.cumsum(rec_len)
        log_u = np.asarray(log_time, dtype=np.uint64)
        ch_arr = np.asarray(channel, dtype=np.int64)
        for c, k in zip(*np.unique(ch_arr, return_counts=True), strict=True):
            self._channel_counts[int(c)] = self._channel_counts.get(int(c), 0) + int(k)
        if self._message_count == 0:
            self._start_time = int(log_u.min())
            self._end_time = int(log_u.max())
            # first-message order of channels, as the statistics' dict keeps it
            order = [int(ch_arr[i]) for i in np.sort(np.unique(ch_arr, return_index=True)[1])]
            self._channel_counts = {c: self._channel_counts[c] for c in order}
        else:
            self._start_time = min(self._start_time, int(log_u.min()))
            self._end_time = max(self._end_time, int(log_u.max()))
        self._message_count += m

        i = 0
        while i < m:
            before = int(csum[i - 1]) if i else 0
            # the first message after which the chunk's size exceeds chunk_size finishes it
            j = int(np.searchsorted(csum, self._chunk_size - self._size + before, side="right"))
            last = min(j, m - 1)
            sl = slice(i, last + 1)
            offsets = self._size + (csum[sl] - rec_len[sl] - before)
            pieces = self._pieces
            for k in range(i, last + 1):
                pieces.append(hbytes[k * _HDR : (k + 1) * _HDR])
                pieces.append(data[k])
            self._size += int(csum[last]) - before
            lt = log_u[sl]
            if self._n_in_chunk == 0:
                self._chunk_start = int(lt.min())
                self._chunk_end = int(lt.max())
            else:
                self._chunk_start = min(self._chunk_start, int(lt.min()))
                self._chunk_end = max(self._chunk_end, int(lt.max()))
            self._n_in_chunk += last + 1 - i
            chs = ch_arr[sl]
            first = np.sort(np.unique(chs, return_index=True)[1])
            for f in first:
                c = int(chs[f])
                sel = chs == c
                self._index.setdefault(c, []).append((lt[sel], offsets[sel].astype(np.uint64)))
            if j < m:
                self._finish_chunk()
            i = last + 1

    def _finish_chunk(self) -> None:
        if self._n_in_chunk == 0:
            return
        chunk_data = b"".join(self._pieces)
        compressed = zstandard.compress(chunk_data)
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=self._chunk_start,
            message_end_time=self._chunk_end,
            uncompressed_crc=zlib.crc32(chunk_data),
            uncompressed_size=len(chunk_data),
        )
        start = self._stream.tell()
        rec = self._record(chunk)
        self._stream.write(rec)
        index = ChunkIndex(
            message_start_time=chunk.message_start_time,
            message_end_time=chunk.message_end_time,
            chunk_start_offset=start,
            chunk_length=len(rec),
            message_index_offsets={},
            message_index_length=0,
            compression=chunk.compression,
            compressed_size=len(compressed),
            uncompressed_size=chunk.uncompressed_size,
        )
        mi_start = self._stream.tell()
        parts = []
        pos = 0
        for c, chunks in self._index.items():
            lt = np.concatenate([a for a, _ in chunks])
            off = np.concatenate([b for _, b in chunks])
            body = np.column_stack([lt, off]).astype("<u8").tobytes()
            head = struct.pack("<BQHI", int(Opcode.MESSAGE_INDEX), 6 + len(body), c, len(body))
            index.message_index_offsets[c] = mi_start + pos
            parts.append(head + body)
            pos += len(head) + len(body)
        index.message_index_length = pos
        self._stream.write(b"".join(parts))
        self._chunk_indexes.append(index)
        self._pieces = []
        self._size = 0
        self._n_in_chunk = 0
        self._chunk_start = self._chunk_end = 0
        self._index = {}

    # -- the end: data end, summary, footer (Writer.finish) ---------------------------------
    def finish(self) -> None:
        self._finish_chunk()
        self._stream.write(self._record(DataEnd(0)))
        summary_start = self._stream.tell()
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[object]) -> None:
            begin = rb.count
            for r in records:
                r.write(rb)  # type: ignore[attr-defined]
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + begin,
                    group_length=rb.count - begin,
                )
            )

        stats = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts=self._channel_counts,
            chunk_count=len(self._chunk_indexes),
            message_count=self._message_count,
            metadata_count=self._metadata_count,
            message_start_time=self._start_time,
            message_end_time=self._end_time,
            schema_count=len(self._schemas),
        )
        group(Opcode.SCHEMA, list(self._schemas))
        group(Opcode.CHANNEL, list(self._channels))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
        summary_offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack(
                "<BQQQ",
                Opcode.FOOTER,
                8 + 8 + 4,
                summary_start if summary else 0,
                summary_offset_start,
            ),
            crc,
        )
        self._stream.write(summary)
        self._stream.write(
            self._record(
                Footer(
                    summary_start=summary_start if summary else 0,
                    summary_offset_start=summary_offset_start,
                    summary_crc=crc,
                )
            )
        )
        self._stream.write(MCAP0_MAGIC)
