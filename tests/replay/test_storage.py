"""replay.storage: run-folder layout 2 stores the same float64 bits as layout 1, in less space.

The reference values are the in-memory tables of a run (what layout 1 wrote column for column);
a layout 1 folder is written here the way that version wrote it (every column, no ``layout``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from replay import pipeline
from replay.errors import InputError
from replay.results import RUN_JSON, RunResults, load_run, write_run
from replay.storage import (
    DERIVED_KEY,
    HIDDEN,
    LAYOUT_VERSION,
    derived_entries,
    encode_run,
    read_stored_run,
    write_table,
)
from tests.replay.turn_session import left_turn_session


def _session(duration_s: float = 8.0, seed: int = 3):
    return left_turn_session(
        duration_s, seed, turn_end_s=6.0, peak_g=0.9, vibration_ms2=0.2, source="test_storage"
    )


@pytest.fixture(scope="module")
def results() -> RunResults:
    return pipeline.run_results(_session(), threads=1)


def _bits_equal(a: pa.Table, b: pa.Table) -> list[str]:
    """Names of the columns that differ (float64 compared bit for bit, NaN payloads included)."""
    assert a.column_names == b.column_names
    bad = []
    for name in a.column_names:
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype == np.float64:
            same = np.array_equal(x.view(np.uint64), y.view(np.uint64))
        else:
            same = np.array_equal(x, y)
        if not same or a.column(name).type != b.column(name).type:
            bad.append(name)
    return bad


def _check_same_run(loaded: RunResults, ref: RunResults) -> None:
    assert _bits_equal(loaded.session.table, ref.session.table) == []
    assert _bits_equal(loaded.models, ref.models) == []
    assert list(loaded.schemes) == sorted(ref.schemes)
    for sid, table in ref.schemes.items():
        assert _bits_equal(loaded.schemes[sid], table) == [], sid
        assert (loaded.schemes[sid].schema.metadata or {}) == (table.schema.metadata or {}), sid


def test_layout2_round_trip_is_bit_identical(results, tmp_path):
    write_run(results, tmp_path / "run")
    _check_same_run(load_run(tmp_path / "run"), results)
    assert json.loads((tmp_path / "run" / RUN_JSON).read_text())["layout"] == LAYOUT_VERSION


def test_derived_columns_are_not_stored(results, tmp_path):
    write_run(results, tmp_path / "run")
    models = pq.read_table(tmp_path / "run" / "models.parquet")
    gone = {"t", "chassis_p_lat", "cueing_p_lat", "chassis_p_lat_perceived"}
    gone |= {f"{w}_{c}" for w in ("chassis", "cueing") for c in ("p_star", "f_vest")}
    assert gone.isdisjoint(models.column_names)
    stored = {name.removeprefix(HIDDEN) for name in models.column_names}  # or as differences
    assert {"chassis_d", "chassis_v"} <= stored
    # the original trunk model, which no report reads, is simulated again when asked for
    recipes = {e["column"]: e["recipe"] for e in derived_entries(models)}
    assert recipes["cueing_p_lat_original"] == "trunk_simulation"
    for sid in results.schemes:
        stored = pq.read_table(tmp_path / "run" / "schemes" / f"{sid}.parquet")
        # p0_delivered: the valve lag and bladder forward model of the stored commands
        assert {"t", "y_total", "y_perceived", "p0_delivered"}.isdisjoint(stored.column_names)
        assert {"pc_trunk_left", f"{HIDDEN}pc_trunk_left"} & set(stored.column_names), sid
        recipes = {e["column"]: e["recipe"] for e in derived_entries(stored)}
        assert recipes["p0_delivered"] == "delivered", sid
        # a feedforward scheme's p0 is its policy of the models' pressures
        if sid.startswith(("model_feedforward", "haptic_feedforward")):
            assert recipes["p0"] == "policy", sid
        else:
            assert recipes.get("p0") != "policy", sid
    enhanced = pq.read_table(tmp_path / "run" / "schemes" / "actual_enhanced.parquet")
    copies = {e["column"]: e["inputs"] for e in derived_entries(enhanced) if e["recipe"] == "copy"}
    # the VI legs, back and seat pan are the baseline's own: stored once
    assert copies["pc_leg_left"] == ["schemes/actual:pc_leg_left"]
    assert "pc_trunk_left" not in copies


def test_float_columns_are_byte_stream_split(results, tmp_path):
    write_run(results, tmp_path / "run")
    meta = pq.ParquetFile(tmp_path / "run" / "models.parquet").metadata
    encodings = {meta.row_group(0).column(i).encodings for i in range(meta.num_columns)}
    assert all("BYTE_STREAM_SPLIT" in e for e in encodings)
    assert meta.row_group(0).column(0).compression == "ZSTD"


def test_layout2_is_smaller_than_layout1(results, tmp_path):
    write_run(results, tmp_path / "new")
    _write_layout1(results, tmp_path / "old")

    def size(d: Path) -> int:
        return sum(p.stat().st_size for p in d.rglob("*.parquet"))

    assert size(tmp_path / "new") < 0.6 * size(tmp_path / "old")


def _write_layout1(results: RunResults, out: Path) -> None:
    """A run folder as the previous version wrote it: every column, PLAIN + zstd, no layout."""
    (out / "schemes").mkdir(parents=True)

    def put(table: pa.Table, path: Path) -> None:
        pq.write_table(table, path, compression="zstd", use_dictionary=False, store_schema=True)

    put(results.session.table, out / "session.parquet")
    put(results.models, out / "models.parquet")
    for sid, table in results.schemes.items():
        put(table, out / "schemes" / f"{sid}.parquet")
    if results.turns is not None:
        put(results.turns, out / "turns.parquet")
    info = {k: v for k, v in results.run_info.items() if k != "layout"}
    (out / RUN_JSON).write_text(json.dumps(info, default=str))


def test_layout1_folder_still_loads(results, tmp_path):
    _write_layout1(results, tmp_path / "old")
    _check_same_run(load_run(tmp_path / "old"), results)


def test_a_column_that_is_not_its_recipe_stays_stored(results, tmp_path):
    sid = "model_feedforward"
    table = results.schemes[sid]
    i = table.column_names.index("y_total")
    odd = table.column("y_total").to_numpy() + 1.0  # no longer cueing_p_lat + p0_delivered
    changed = table.set_column(i, "y_total", pa.array(odd))
    run = RunResults(
        session=results.session,
        models=results.models,
        schemes={**results.schemes, sid: changed},
        turns=None,
        run_info=results.run_info,
    )
    write_run(run, tmp_path / "run")
    stored = pq.read_table(tmp_path / "run" / "schemes" / f"{sid}.parquet")
    assert "y_total" in stored.column_names
    loaded = load_run(tmp_path / "run")
    np.testing.assert_array_equal(loaded.schemes[sid].column("y_total").to_numpy(), odd)
    # y_perceived was filtered from the original y_total: not W_hp of the stored one either
    assert "y_perceived" in stored.column_names


def test_rebuilt_values_that_differ_are_refused(results, tmp_path):
    write_run(results, tmp_path / "run")
    path = tmp_path / "run" / "models.parquet"
    table = pq.read_table(path)
    entries = derived_entries(table)
    for e in entries:
        if e["column"] == "chassis_p_lat_perceived":
            e["crc32"] ^= 1  # as if another version's W_hp had written it
    meta = dict(table.schema.metadata)
    meta[DERIVED_KEY] = json.dumps(entries).encode()
    pq.write_table(table.replace_schema_metadata(meta), path)
    with pytest.raises(InputError, match=r"models\.parquet: column 'chassis_p_lat_perceived'"):
        load_run(tmp_path / "run")


def test_unknown_recipe_names_the_writer(results, tmp_path):
    write_run(results, tmp_path / "run")
    path = tmp_path / "run" / "schemes" / "actual.parquet"
    table = pq.read_table(path)
    entries = derived_entries(table)
    entries[0]["recipe"] = "from_the_future"
    meta = dict(table.schema.metadata)
    meta[DERIVED_KEY] = json.dumps(entries).encode()
    pq.write_table(table.replace_schema_metadata(meta), path)
    with pytest.raises(InputError, match=r"from_the_future.*written by asreplay"):
        load_run(tmp_path / "run")


def test_a_later_layout_is_refused_with_its_version(results, tmp_path):
    write_run(results, tmp_path / "run")
    info_path = tmp_path / "run" / RUN_JSON
    info = json.loads(info_path.read_text())
    info["layout"] = LAYOUT_VERSION + 1
    info["versions"]["asreplay"] = "9.9.9"
    info_path.write_text(json.dumps(info))
    with pytest.raises(InputError, match=r"asreplay 9\.9\.9 in run-folder layout 3"):
        load_run(tmp_path / "run")


def test_a_reader_gets_only_the_columns_it_asks_for(results, tmp_path):
    write_run(results, tmp_path / "run")
    wanted = {"models": ["chassis_p_lat_perceived"], "schemes": ["y_perceived"]}
    part = load_run(tmp_path / "run", wanted)
    assert part.models.column_names == ["t", "chassis_p_lat_perceived"]
    assert _bits_equal(part.models, results.models.select(part.models.column_names)) == []
    for sid, table in results.schemes.items():
        assert part.schemes[sid].column_names == ["t", "y_perceived"], sid
        # y_perceived is rebuilt through y_total, itself rebuilt from p0_delivered and the
        # models' cueing_p_lat: both read for it, neither handed out
        assert _bits_equal(part.schemes[sid], table.select(["t", "y_perceived"])) == [], sid
    assert _bits_equal(part.session.table, results.session.table) == []


def test_a_recipe_input_outside_the_run_folder_is_refused(results, tmp_path):
    write_run(results, tmp_path / "run")
    path = tmp_path / "run" / "schemes" / "actual.parquet"
    table = pq.read_table(path)
    entries = derived_entries(table)
    entries[0]["inputs"] = ["../../elsewhere:t"]
    meta = dict(table.schema.metadata)
    meta[DERIVED_KEY] = json.dumps(entries).encode()
    pq.write_table(table.replace_schema_metadata(meta), path)
    with pytest.raises(InputError, match=r"not a table of this run folder"):
        load_run(tmp_path / "run")


def test_smooth_columns_stored_as_differences(tmp_path):
    # a slow ramp plus a small wiggle: its bit patterns' differences compress, noise's do not
    n = 400_000
    rng = np.random.default_rng(4)
    x = np.arange(n) * 1e-3
    smooth = 0.02 * np.sin(0.3 * x) + 1e-4 * np.sin(7.0 * x) - 0.001
    noise = rng.standard_normal(n)
    table = pa.table({"smooth": smooth, "noise": noise, "flags": np.arange(n) % 3 == 0})
    session = pa.table({"t": x})
    stored = encode_run(session, table, {}, None).tables["models"]
    assert f"{HIDDEN}smooth" in stored.column_names and "smooth" not in stored.column_names
    assert "noise" in stored.column_names and f"{HIDDEN}noise" not in stored.column_names
    entry = next(e for e in derived_entries(stored) if e["column"] == "smooth")
    assert entry["recipe"] == "undelta" and entry["params"]["order"] in (1, 2)
    # wrapping differences of the int64 bit patterns, summed back, are the same bits
    (tmp_path / "run").mkdir()
    write_table(session, tmp_path / "run" / "session.parquet")
    write_table(stored, tmp_path / "run" / "models.parquet")
    back = read_stored_run(tmp_path / "run", ["models"])["models"]
    assert back.column_names == ["smooth", "noise", "flags"]
    assert _bits_equal(back, table) == []
    assert (tmp_path / "run" / "models.parquet").stat().st_size < 0.97 * (
        _size_as_is(table, tmp_path / "plain.parquet")
    )
    # only the columns asked for (and the stored differences they need) are read
    only = read_stored_run(tmp_path / "run", ["models"], columns={"models": ["smooth"]})
    assert only["models"].column_names == ["smooth"]


def _size_as_is(table: pa.Table, path: Path) -> int:
    write_table(table, path)
    return path.stat().st_size
