"""MCAP: what was read is checked against the summary, so no session comes out silently short.

Regression tests of issue #15, defects 2 and 5/6 (MCAP): a chunk's opcode flipped to a Footer
(0x06 -> 0x02) stopped the reader with exit 0 and a 2.4 s session; 0x86 (a private record)
dropped a chunk silently; a damaged summary copy of a Channel record won over the intact one
in the chunk; messages on an undefined channel id were dropped and the hole interpolated; chunks
declaring 1 GiB each were believed. Files are written by the ``mcap`` library's Writer and
counted by its reader (independent of the importer).
"""

from __future__ import annotations

import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from mcap.reader import make_reader

from importers import load_session
from importers.mcap_file import McapReader
from replay.errors import SessionError
from tests.importers import writers as W

DURATION_S = 4.0


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of every top-level record (MCAP framing, spec section 'Records')."""
    out, pos = [], 8
    while pos < len(data) - 8:
        op, n = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, n))
        pos += 9 + n
    return out


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "demo.mcap"
    return W.write_demo_mcap(path, duration_s=DURATION_S, chunk_size=64 * 1024)


def _summary(path: Path):
    with open(path, "rb") as fh:
        return make_reader(fh).get_summary()


def _mutated(demo: Path, tmp_path: Path, name: str, edit) -> Path:
    data = bytearray(demo.read_bytes())
    edit(data)
    out = tmp_path / name
    out.write_bytes(bytes(data))
    return out


def _chunks(data: bytes) -> list[int]:
    return [pos for pos, op, _ in _records(data) if op == 0x06]


def test_the_seed_file_reads_whole(demo: Path) -> None:
    summary = _summary(demo)
    assert len(summary.chunk_indexes) > 10
    session = load_session(demo)
    assert session.duration_s == pytest.approx(DURATION_S, abs=1e-9)
    assert "recovered" not in session.metadata


def test_a_chunk_read_as_a_footer_is_an_error_not_a_short_session(demo, tmp_path) -> None:
    """0x06 -> 0x02 on the 3rd chunk: the reader stopped there, exit 0, no warning."""
    pos = _chunks(demo.read_bytes())[2]

    def flip(data: bytearray) -> None:
        data[pos] = 0x02

    bad = _mutated(demo, tmp_path, "footer.mcap", flip)
    with pytest.raises(SessionError, match=rf"byte {pos} has the Footer opcode.*--recover"):
        load_session(bad)
    with pytest.warns(UserWarning, match="recovering"):
        session = load_session(bad, recover=True, allow_gaps=True)
    rec = session.metadata["recovered"]
    total = _summary(demo).statistics.message_count
    assert rec["messages_in_summary"] == total
    kept = rec["kept"]
    assert kept.startswith("kept ") and f"of {total} messages" in kept
    assert any("summary section disagrees" in p and "chunk index" in p for p in rec["problems"])


def test_a_chunk_skipped_as_a_private_record_is_found_missing(demo, tmp_path) -> None:
    """0x06 -> 0x86 on the first chunk: a private record, skipped; the first 0.3 s were gone."""
    pos = _chunks(demo.read_bytes())[0]

    def flip(data: bytearray) -> None:
        data[pos] = 0x86

    bad = _mutated(demo, tmp_path, "private.mcap", flip)
    with pytest.raises(
        SessionError, match=rf"chunks of its chunk index were not read \(at byte {pos}"
    ):
        load_session(bad)


def test_statistics_that_disagree_with_the_messages_are_an_error(demo, tmp_path) -> None:
    data = demo.read_bytes()
    stats_pos = next(pos for pos, op, _ in _records(data) if op == 0x0B)

    def more(data: bytearray) -> None:
        body = stats_pos + 9
        (total,) = struct.unpack_from("<Q", data, body)
        struct.pack_into("<Q", data, body, total + 1)
        # and the first channel's count, so the record itself stays consistent
        (cid, cnt) = struct.unpack_from("<HQ", data, body + 46)
        struct.pack_into("<HQ", data, body + 46, cid, cnt + 1)

    bad = _mutated(demo, tmp_path, "stats.mcap", more)
    with pytest.raises(SessionError, match=r"Statistics record counts \d+ messages, \d+ were read"):
        load_session(bad)


def test_the_data_sections_channel_record_wins_over_a_damaged_summary_copy(demo, tmp_path) -> None:
    """A summary Channel record with its topic renamed made the seat's eight pressures vanish."""
    data = demo.read_bytes()
    data_end = next(pos for pos, op, _ in _records(data) if op == 0x0F)
    at = data.index(b"/seat/command", data_end)

    def rename(data: bytearray) -> None:
        data[at : at + len(b"/seat/command")] = b"/seat/cxmmand"

    bad = _mutated(demo, tmp_path, "renamed.mcap", rename)
    reader = McapReader(bad)
    topics = {c.source for c in reader.channels()}
    assert "/seat/command" in topics and "/seat/cxmmand" not in topics
    assert any("disagrees with the data section" in w for w in reader.warnings)
    with pytest.warns(UserWarning, match="the data section's is used"):
        session = load_session(bad)
    assert all(session.has(f"recorded_pc_{k}") for k in range(1, 9))


def test_messages_on_an_undefined_channel_are_an_error(tmp_path) -> None:
    """They were dropped and the hole interpolated."""
    path = W.write_demo_mcap(tmp_path / "orphan.mcap", duration_s=1.0)
    data = bytearray(path.read_bytes())
    # a loose Message record on channel 77 before the Data End record
    data_end = next(pos for pos, op, _ in _records(bytes(data)) if op == 0x0F)
    body = struct.pack("<HIQQ", 77, 0, 1_700_000_000_500_000_000, 1_700_000_000_500_000_000) + b"{}"
    record = struct.pack("<BQ", 0x05, len(body)) + body
    # the summary offsets move: write a file without summary so only the data section speaks
    out = tmp_path / "orphan2.mcap"
    footer = struct.pack("<BQQQI", 0x02, 20, 0, 0, 0)
    end = data_end + 9 + struct.unpack_from("<Q", data, data_end + 1)[0]
    out.write_bytes(bytes(data[:data_end]) + record + bytes(data[data_end:end]) + footer + W_MAGIC)
    with pytest.raises(SessionError, match=r"1 message\(s\) on channel id 77, which no Channel"):
        load_session(out)


W_MAGIC = b"\x89MCAP0\r\n"


def test_chunks_declaring_a_gibibyte_are_refused_before_allocating(demo, tmp_path) -> None:
    """Six chunks declaring 1 GiB each (a 2.9 MB file) reached 4.3 GB of memory before the error."""
    data = demo.read_bytes()
    chunks = _chunks(data)[:6]

    def inflate(data: bytearray) -> None:
        for pos in chunks:
            # chunk body: start u64, end u64, uncompressed_size u64, crc u32, compression, ...
            struct.pack_into("<Q", data, pos + 9 + 16, 1 << 30)

    bad = _mutated(demo, tmp_path, "gib.mcap", inflate)
    with pytest.raises(SessionError, match=rf"chunk at byte {chunks[0]} is corrupt.*declares"):
        load_session(bad)
    script = textwrap.dedent(
        f"""
        import resource
        from importers import load_session
        from replay.errors import SessionError
        try:
            load_session({str(bad)!r}, recover=True)
        except SessionError:
            pass
        print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)
        """
    )
    proc = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", script], capture_output=True, text=True, check=True
    )
    assert int(proc.stdout.split()[-1]) < 800, proc.stdout  # MiB; it was 4.3 GB


def test_a_truncated_record_names_its_offset_and_recover(demo, tmp_path) -> None:
    data = demo.read_bytes()
    pos = _chunks(data)[1]

    def longer(data: bytearray) -> None:
        struct.pack_into("<Q", data, pos + 1, len(data))

    bad = _mutated(demo, tmp_path, "long.mcap", longer)
    with pytest.raises(
        SessionError, match=rf"record at byte {pos} \(opcode 0x06\) claims .*--recover"
    ):
        load_session(bad)


def test_recover_keeps_a_topic_whose_first_message_is_damaged(tmp_path) -> None:
    """--recover dropped the whole topic for its one bad first message."""

    def damage_first(topic, i, msg):
        return b'{"header": {"stamp": ' if topic == "/seat/command" and i == 0 else msg

    path = W.write_demo_mcap(tmp_path / "first.mcap", duration_s=1.0, mutate=damage_first)
    with pytest.raises(SessionError, match=r"/seat/command: its first message cannot be decoded"):
        load_session(path)
    with pytest.warns(UserWarning, match="first message cannot be decoded"):
        session = load_session(path, recover=True)
    assert all(session.has(f"recorded_pc_{k}") for k in range(1, 9))
    problems = session.metadata["recovered"]["problems"]
    assert any("not valid JSON" in p and "/seat/command" in p for p in problems)
