"""The fuzz suite: byte and bit flips, truncations and record-level mutations of every format.

The invariant (issue #15): an import ends with a session that matches what the file declares
(for MCAP: its summary; the seed's duration) or with one :class:`replay.errors.AsreplayError`
on one line; never another exception (a traceback for the user), never a process crash, and
through the CLI nothing is written on failure.

``make test`` runs each property for ``ASREPLAY_FUZZ_EXAMPLES`` examples (default 25,
derandomized: the same inputs every run, about a minute in all on two workers); ``make fuzz``
runs 3000 random ones per property. Seeds are written by each format's own library.
"""

from __future__ import annotations

import os
import struct
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from importers import load_session
from replay.errors import AsreplayError
from tests.importers import writers as W

EXAMPLES = int(os.environ.get("ASREPLAY_FUZZ_EXAMPLES", "25"))
LONG = "ASREPLAY_FUZZ_EXAMPLES" in os.environ
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=not LONG,  # `make test`: the same examples every run
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
# each MDF example is an import in a child process (asammdf may crash) and a mutated MDF can
# send asammdf round in circles until the time limit: fewer of those in `make test`
FUZZ_SLOW = settings(FUZZ, max_examples=EXAMPLES if LONG else max(4, EXAMPLES // 3))
SEED_S = 2.0


@pytest.fixture(autouse=True)
def _short_time_limit(monkeypatch):
    # an isolated import of a 100 kB seed takes well under a second; a mutation that makes a
    # reader loop (a cyclic MDF block list) is stopped after 5 s instead of 2 minutes
    monkeypatch.setenv("ASREPLAY_TIME_LIMIT_BASE_S", "5")


class Seed:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.session = load_session(path)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, Seed]:
    from scipy.io import savemat

    d = tmp_path_factory.mktemp("seeds")
    cols = W.canonical_columns(SEED_S)
    mat = d / "s.mat"
    savemat(mat, cols, do_compression=True)
    paths = {
        "mcap": W.write_demo_mcap(d / "s.mcap", duration_s=SEED_S, chunk_size=32 * 1024),
        "mcap_lz4": W.write_demo_mcap(
            d / "l.mcap", duration_s=SEED_S, chunk_size=32 * 1024, compression="lz4"
        ),
        "csv": W.write_csv(d / "s.csv", cols),
        "parquet": W.write_parquet(d / "s.parquet", cols),
        "arrow": W.write_feather(d / "s.arrow", cols),
        "mat": mat,
        "mdf": W.write_mdf(d / "s.mf4", cols),
    }
    return {k: Seed(p) for k, p in paths.items()}


def _mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    out, pos = [], 8
    while pos + 9 <= len(data) - 8:
        op, n = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, n))
        pos += 9 + n
    return out


def check_invariant(seed: Seed, data: bytes, tmp: Path, name: str, *, exact: bool) -> None:
    """Import ``data``: either an AsreplayError on one line, or a session as long as the seed
    (``exact``: the format declares its length, MCAP's summary) or at most as long."""
    path = tmp / name
    path.write_bytes(data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            session = load_session(path)
    except AsreplayError as exc:
        text = str(exc)
        assert text.strip() and "\n" not in text.strip(), f"not one line: {text!r}"
        return
    finally:
        path.unlink(missing_ok=True)
    want = seed.session.duration_s
    step = 1.0 / seed.session.rate_hz
    if exact:
        assert abs(session.duration_s - want) <= step, (
            f"silently short: {session.duration_s} s of {want} s"
        )
    else:
        assert session.duration_s <= want + step
    assert session.table.num_rows == len(session.t)


# -- byte-level mutations, every format -------------------------------------------------------

FORMATS = ["mcap", "mcap_lz4", "csv", "parquet", "arrow", "mat"]
EXACT = {"mcap", "mcap_lz4"}


def _flip(seed: Seed, tmp: Path, fmt: str, where: float, bit: int) -> None:
    data = bytearray(seed.data)
    data[int(where * len(data))] ^= 1 << bit
    check_invariant(seed, bytes(data), tmp, f"f{seed.path.suffix}", exact=fmt in EXACT)


def _write(seed: Seed, tmp: Path, fmt: str, where: float, value: int) -> None:
    data = bytearray(seed.data)
    data[int(where * len(data))] = value
    check_invariant(seed, bytes(data), tmp, f"b{seed.path.suffix}", exact=fmt in EXACT)


def _truncate(seed: Seed, tmp: Path, fmt: str, keep: float) -> None:
    data = seed.data[: max(1, int(keep * len(seed.data)))]
    # a text table cut at a row boundary is a shorter valid table: only the error is checked
    check_invariant(seed, data, tmp, f"t{seed.path.suffix}", exact=fmt in EXACT)


WHERE = st.floats(0, 1, exclude_max=True)


@pytest.mark.parametrize("fmt", FORMATS)
@FUZZ
@given(where=WHERE, bit=st.integers(0, 7))
def test_bit_flips(seeds, tmp_path, fmt, where, bit) -> None:
    _flip(seeds[fmt], tmp_path, fmt, where, bit)


@pytest.mark.parametrize("fmt", FORMATS)
@FUZZ
@given(where=WHERE, value=st.integers(0, 255))
def test_byte_writes(seeds, tmp_path, fmt, where, value) -> None:
    _write(seeds[fmt], tmp_path, fmt, where, value)


@pytest.mark.parametrize("fmt", FORMATS)
@FUZZ
@given(keep=WHERE)
def test_truncations(seeds, tmp_path, fmt, keep) -> None:
    _truncate(seeds[fmt], tmp_path, fmt, keep)


@FUZZ_SLOW
@given(where=WHERE, bit=st.integers(0, 7))
def test_bit_flips_mdf(seeds, tmp_path, where, bit) -> None:
    _flip(seeds["mdf"], tmp_path, "mdf", where, bit)


@FUZZ_SLOW
@given(where=WHERE, value=st.integers(0, 255))
def test_byte_writes_mdf(seeds, tmp_path, where, value) -> None:
    _write(seeds["mdf"], tmp_path, "mdf", where, value)


@FUZZ_SLOW
@given(keep=WHERE)
def test_truncations_mdf(seeds, tmp_path, keep) -> None:
    _truncate(seeds["mdf"], tmp_path, "mdf", keep)


# -- record-level mutations of MCAP -----------------------------------------------------------

MUTATIONS = ["opcode", "length", "body_u64", "body_u32", "body_byte", "drop", "duplicate"]


@FUZZ
@given(
    record=st.floats(0, 1, exclude_max=True),
    mutation=st.sampled_from(MUTATIONS),
    where=st.floats(0, 1, exclude_max=True),
    value=st.sampled_from([0, 1, 2, 0x86, 0xFF, 1 << 31, 1 << 40, (1 << 64) - 1]),
)
def test_mcap_record_mutations(seeds, tmp_path, record, mutation, where, value) -> None:
    seed = seeds["mcap"]
    data = bytearray(seed.data)
    recs = _mcap_records(seed.data)
    pos, op, n = recs[int(record * len(recs))]
    body = pos + 9
    if mutation == "opcode":
        data[pos] = value & 0xFF
    elif mutation == "length":
        struct.pack_into("<Q", data, pos + 1, value)
    elif mutation == "body_u64" and n >= 8:
        off = body + int(where * (n - 7))
        struct.pack_into("<Q", data, off, value)
    elif mutation == "body_u32" and n >= 4:
        off = body + int(where * (n - 3))
        struct.pack_into("<I", data, off, value & 0xFFFFFFFF)
    elif mutation == "body_byte" and n >= 1:
        data[body + int(where * n)] = value & 0xFF
    elif mutation == "drop":
        del data[pos : body + n]
    elif mutation == "duplicate":
        data[pos:pos] = data[pos : body + n]
    check_invariant(seed, bytes(data), tmp_path, "r.mcap", exact=True)


# -- the CLI: one line, exit 3, nothing written -----------------------------------------------


@FUZZ_SLOW
@given(where=WHERE, bit=st.integers(0, 7))
def test_cli_import_writes_a_whole_file_or_nothing(seeds, tmp_path, where, bit) -> None:
    from replay.cli import app

    seed = seeds["mcap"]
    data = bytearray(seed.data)
    data[int(where * len(data))] ^= 1 << bit
    src = tmp_path / "in.mcap"
    src.write_bytes(bytes(data))
    out_dir = tmp_path / "out"
    out_dir.mkdir(exist_ok=True)
    for p in out_dir.iterdir():
        p.unlink()
    res = CliRunner().invoke(app, ["import", str(src), "--out", str(out_dir / "s.parquet")])
    assert res.exit_code in (0, 3), res.output
    assert "Traceback" not in res.output
    if res.exit_code == 0:
        assert [p.name for p in out_dir.iterdir()] == ["s.parquet"]
    else:
        assert [ln for ln in res.output.splitlines() if ln.startswith("asreplay: error:")]
        assert list(out_dir.iterdir()) == []


# -- configuration files and run folders -------------------------------------------------------


@FUZZ
@given(where=st.floats(0, 1, exclude_max=True), value=st.integers(0, 255))
def test_config_byte_writes(tmp_path, where, value) -> None:
    from replay.config import default_config_toml, load_config

    text = bytearray(default_config_toml().encode())
    text[int(where * len(text))] = value
    path = tmp_path / "c.toml"
    path.write_bytes(bytes(text))
    try:
        load_config(path)
    except AsreplayError as exc:
        assert exc.exit_code == 2 and "\n" not in str(exc).strip()


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    from replay.pipeline import run_session

    d = tmp_path_factory.mktemp("run")
    src = W.write_parquet(d / "in.parquet", W.canonical_columns(SEED_S))
    out = d / "run"
    run_session(src, out, schemes=["actual"])
    return out


@FUZZ
@given(
    part=st.sampled_from(
        ["run.json", "models.parquet", "session.parquet", "schemes/actual.parquet"]
    ),
    keep=st.floats(0, 1, exclude_max=True),
    where=st.floats(0, 1, exclude_max=True),
    bit=st.integers(0, 7),
)
def test_run_folder_damage(run_folder, tmp_path, part, keep, where, bit) -> None:
    import shutil

    from replay.results import load_run

    run = tmp_path / "run"
    if run.exists():
        shutil.rmtree(run)
    shutil.copytree(run_folder, run)
    target = run / part
    data = bytearray(target.read_bytes())
    data[int(where * len(data))] ^= 1 << bit
    target.write_bytes(bytes(data[: max(1, int(keep * len(data)))]))
    try:
        load_run(run)
    except AsreplayError as exc:
        assert exc.exit_code == 3 and "\n" not in str(exc).strip()
