"""The Rerun recording (issue #5), read back from the .rrd with ``rerun.chunk.RrdReader``.

Every check compares what the file holds with the run it was made from (the RunResults built
here, or the Parquet folder ``write_run`` makes of it); no test needs a display or the network.
"""

from __future__ import annotations

import math
import uuid
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from rerun.chunk import RrdReader

from importers.schema import make_session
from replay import rerun_log, rerun_plan
from replay.errors import ConfigError, InputError, OutputError
from replay.palette import SCHEME_COLORS, VIEWER_REFERENCE_COLOR, WORLD_COLORS
from replay.rerun_log import BLADDERS, build_blueprint, minmax_indices, write_recording
from replay.results import RunResults, load_run

SCHEME_IDS = (
    "actual",
    "actual_enhanced",
    "model_feedforward",
    "model_feedforward_straight",
    "model_feedforward_consistency",
    "model_mpc",
    "haptic_feedforward",
)
ALL_PC = (
    "pc_leg_left",
    "pc_trunk_left",
    "pc_back_left",
    "pc_back_right",
    "pc_trunk_right",
    "pc_leg_right",
    "pc_seat_left",
    "pc_seat_right",
)


def fabricate_run(
    duration_s: float = 3.0,
    rate_hz: float = 1000.0,
    schemes: tuple[str, ...] = ("actual", "model_feedforward", "model_mpc"),
    seed: int = 0,
    track: bool = True,
    distance: bool = True,
    turns: bool = True,
) -> RunResults:
    """A run with every column of docs/ARCHITECTURE.md, from smooth signals plus noise."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    w = 2 * np.pi * 0.3
    cols: dict[str, np.ndarray] = {"t": t}
    for k, world in enumerate(("chassis", "cueing")):
        gain = 1.0 if world == "chassis" else 0.4
        cols[f"{world}_ax"] = gain * 2.0 * np.cos(w * t + k) + 0.01 * rng.normal(size=n)
        cols[f"{world}_ay"] = gain * 6.0 * np.sin(w * t) + 0.01 * rng.normal(size=n)
        cols[f"{world}_az"] = 0.05 * rng.normal(size=n)
        cols[f"{world}_roll"] = gain * 0.02 * np.sin(w * t + 0.3)
        cols[f"{world}_pitch"] = 0.01 * np.cos(w * t)
    speed = 40.0
    if distance:
        lap_len = speed * duration_s / 2.0  # two laps: the lap distance resets once
        cols["chassis_distance"] = np.mod(speed * t, lap_len)
        cols["lap"] = (speed * t // lap_len).astype(np.int64)
    if track:
        cols["chassis_x"] = 300.0 * np.cos(speed * t / 300.0)
        cols["chassis_y"] = 200.0 * np.sin(speed * t / 300.0)
    session = make_session(cols, {"source": "fabricated.mcap"})

    models: dict[str, np.ndarray] = {"t": t}
    for k, world in enumerate(("chassis", "cueing")):
        gain = 1.0 if world == "chassis" else 0.5
        models[f"{world}_d"] = gain * 0.02 * np.sin(w * t + 0.1)
        models[f"{world}_v"] = gain * 0.02 * w * np.cos(w * t + 0.1)
        models[f"{world}_p_lat"] = gain * 4.0e3 * np.sin(w * t + 0.1) + 10 * rng.normal(size=n)
        models[f"{world}_p_lat_original"] = models[f"{world}_p_lat"] * 0.9
        models[f"{world}_p_star"] = gain * 3.5e3 * np.sin(w * t)
        models[f"{world}_p_star_filtered"] = gain * 3.4e3 * np.sin(w * t - 0.05)
        models[f"{world}_f_vest"] = -cols[f"{world}_ay"] * 0.9
        models[f"{world}_p_lat_perceived"] = gain * 3.0e3 * np.sin(w * t + 0.2 + k)
    model_tbl = pa.table(models)

    out: dict[str, pa.Table] = {}
    ref = models["chassis_p_lat_perceived"]
    for j, sid in enumerate(schemes):
        pc_left = 2.0e4 + 4.0e4 * (1 + np.sin(w * t + j)) + 100 * rng.normal(size=n)
        pc_right = 2.0e4 + 4.0e4 * (1 - np.sin(w * t + j)) + 100 * rng.normal(size=n)
        p0 = 3.0e3 * np.sin(w * t + 0.1 * j)
        if sid.startswith("model_feedforward"):
            p0 = p0.copy()
            p0[: n // 4] = np.nan  # the scheme has no p0 there
        tbl: dict[str, Any] = {
            "t": t,
            "pc_trunk_left": pc_left,
            "pc_trunk_right": pc_right,
            "p0": np.full(n, np.nan) if sid.startswith("actual") else p0,
            "p0_delivered": 0.9 * np.nan_to_num(p0),
            "y_total": ref * (1.1 + 0.05 * j) + 50 * rng.normal(size=n),
            "y_perceived": ref * (1.0 + 0.1 * j) + 20 * rng.normal(size=n),
            "pc_clipped": np.zeros(n, dtype=bool),
            "bladder_valid": np.ones(n, dtype=bool),
        }
        if sid.startswith("actual"):
            for c in ALL_PC:
                if c not in tbl:
                    tbl[c] = 2.0e4 + 1.0e4 * (1 + np.cos(w * t + len(c))) + 50 * rng.normal(size=n)
        if sid == "model_mpc":
            st = np.full(n, np.nan)
            st[:: max(1, int(rate_hz * 0.05))] = (
                1e-3 + 1e-4 * rng.random(n)[:: max(1, int(rate_hz * 0.05))]
            )
            tbl["solve_time_s"] = st
        out[sid] = pa.table(tbl)

    turns_tbl = None
    if turns:
        rows = []
        # one row per turn and scheme, as reports.metrics writes it; the worst turn alternates
        for j, sid in enumerate(("platform_only", *schemes)):
            rows.append(
                {
                    "turn_id": 1,
                    "direction": "left",
                    "t_entry": 0.25 * duration_s,
                    "t_apex": 0.3 * duration_s,
                    "t_exit": 0.4 * duration_s,
                    "scheme": sid,
                    "rms_err_perceived": 1000.0 + 100.0 * j * (-1) ** j,
                }
            )
            rows.append(
                {
                    "turn_id": 2,
                    "direction": "right",
                    "t_entry": 0.6 * duration_s,
                    "t_apex": 0.7 * duration_s,
                    "t_exit": 0.8 * duration_s,
                    "scheme": sid,
                    "rms_err_perceived": 1000.0,
                }
            )
        turns_tbl = pa.Table.from_pylist(rows)
    return RunResults(
        session=session,
        models=model_tbl,
        schemes=out,
        turns=turns_tbl,
        run_info={"input": "fabricated.mcap"},
    )


def read_rrd(path: Path) -> dict[str, dict[str, Any]]:
    """Entity path -> {"static": {component: list}, "time": ns, "distance": mm, component: array}.

    Temporal chunks of one entity are concatenated in time order.
    """
    reader = RrdReader(path)
    parts: dict[str, list[pa.RecordBatch]] = defaultdict(list)
    out: dict[str, dict[str, Any]] = defaultdict(lambda: {"static": {}})
    for chunk in reader.stream():
        rb = chunk.to_record_batch()
        if chunk.is_static:
            static = out[chunk.entity_path]["static"]
            for name in rb.schema.names:
                if not name.startswith("rerun."):  # components, and AnyValues' plain names
                    static[name] = rb.column(name).to_pylist()[-1]
        else:
            parts[chunk.entity_path].append(rb)
    for ent, batches in parts.items():
        tbl = (
            pa.Table.from_batches(batches)
            if len({b.schema for b in batches}) == 1
            else pa.concat_tables(
                [pa.Table.from_batches([b]) for b in batches], promote_options="default"
            )
        )
        order = np.argsort(tbl.column("time").cast(pa.int64()).to_numpy(), kind="stable")
        tbl = tbl.take(order)
        rec = out[ent]
        rec["time"] = tbl.column("time").cast(pa.int64()).to_numpy()
        if "distance" in tbl.column_names:
            rec["distance"] = tbl.column("distance").to_numpy()
        rec["timelines"] = sorted(
            {
                n
                for b in batches
                for n in b.schema.names
                if (b.schema.field(n).metadata or {}).get(b"rerun:kind") == b"index"
            }
        )
        for name in tbl.column_names:
            if ":" in name:
                rec[name] = tbl.column(name).combine_chunks()
    return dict(out)


def flat(arr: pa.Array) -> np.ndarray:
    """A column of one-element lists (one instance per row) as a NumPy array."""
    lengths = pc.list_value_length(arr).to_numpy(zero_copy_only=False)
    assert np.all(lengths == 1), "one instance per row expected"
    values = pc.list_flatten(arr)
    if pa.types.is_fixed_size_list(values.type):
        width = values.type.list_size
        return pc.list_flatten(values).to_numpy(zero_copy_only=False).reshape(-1, width)
    return values.to_numpy(zero_copy_only=False)


@pytest.fixture(scope="module")
def small_run() -> RunResults:
    return fabricate_run()


@pytest.fixture(scope="module")
def small_rrd(tmp_path_factory: pytest.TempPathFactory, small_run: RunResults):
    from replay.results import load_run, write_run

    base = tmp_path_factory.mktemp("rrd")
    run_dir = write_run(small_run, base / "run")
    notices: list[str] = []
    info = write_recording(
        load_run(run_dir), base / "out" / "session.rrd", on_notice=notices.append
    )
    return info, read_rrd(base / "out" / "session.rrd"), run_dir, notices


# Unit conversion is one float64 division or multiplication of the stored value: at most one
# rounding (0.5 ulp) away from the test's own conversion, so 1e-15 relative is the right scale.
RTOL_UNITS = 2e-15


def _rgba(rgb: tuple[int, int, int]) -> int:
    return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | 255


def test_entities_and_timelines(small_rrd) -> None:
    info, rrd, _run_dir, notices = small_rrd
    expected = {
        "/world/accel_y/chassis",
        "/world/accel_y/cueing",
        "/world/accel_x/chassis",
        "/world/roll/cueing",
        "/world/d/chassis",
        "/world/d/cueing",
        "/world/chassis/p_lat",
        "/world/cueing/p_star",
        "/world/chassis/p_star_filtered",
        "/world/perceived/reference",
        "/schemes/actual/contact/p0_delivered",
        "/schemes/actual/contact/y_total",
        "/compare/perceived/actual",
        *(f"/schemes/actual/pc/{n}" for n in range(1, 9)),
        "/schemes/model_feedforward/contact/p0",
        "/schemes/model_feedforward/pc/2",
        "/schemes/model_feedforward/pc/5",
        "/schemes/model_mpc/solve_time",
        *(f"/seat/actual/bladders/{n}" for n in range(1, 9)),
        *(f"/seat/model_mpc/bladders/{n}" for n in range(1, 9)),
        "/seat/actual/labels",
        "/seat/trunk/cueing",
        "/seat/trunk/chassis",
        "/track/car",
        "/track/error/actual",
        "/track/error/model_mpc",
        "/track/legend",
        "/track/turns",
        "/turns/log",
        "/compare/error/platform_only",
        *(f"/compare/error/{sid}" for sid in ("actual", "model_feedforward", "model_mpc")),
        "/scores",
        "/about",
    }
    assert expected <= set(rrd), sorted(expected - set(rrd))
    # a scheme without p0 (actual: all NaN) gets no empty entity
    assert "/schemes/actual/contact/p0" not in rrd
    # model schemes drive only bladders 2 and 5
    assert "/schemes/model_feedforward/pc/1" not in rrd
    for ent in (
        "/world/accel_y/chassis",
        "/compare/perceived/model_mpc",
        "/seat/actual/bladders/2",
        "/compare/error/model_mpc",
    ):
        assert rrd[ent]["timelines"] == ["distance", "time"]
    assert not info.decimated and info.bucket == 1 and notices == []
    assert info.bytes == (info.path.stat().st_size) > 0
    assert info.entities == sum(1 for e in rrd if e != "/__properties")


def test_rows_and_values_equal_the_parquet_results(small_rrd) -> None:
    _info, rrd, run_dir, _ = small_rrd
    back = load_run(run_dir)  # whatever the layout stores, the values read back
    session, models = back.session.table, back.models
    mpc, ff, actual = (back.schemes[s] for s in ("model_mpc", "model_feedforward", "actual"))
    t = session.column("t").to_numpy()
    n = t.size
    dist_mm = np.round(session.column("chassis_distance").to_numpy() * 1e3).astype(np.int64)
    cases = [
        ("/world/accel_y/chassis", session.column("chassis_ay").to_numpy()),
        ("/world/roll/cueing", np.degrees(session.column("cueing_roll").to_numpy())),
        ("/world/d/cueing", models.column("cueing_d").to_numpy() * 1e3),
        (
            "/world/perceived/reference",
            models.column("chassis_p_lat_perceived").to_numpy() / 1e3,
        ),
        ("/compare/perceived/model_mpc", mpc.column("y_perceived").to_numpy() / 1e3),
        ("/schemes/actual/pc/7", actual.column("pc_seat_left").to_numpy() / 1e5),
        ("/schemes/model_feedforward/pc/5", ff.column("pc_trunk_right").to_numpy() / 1e5),
    ]
    chosen = np.array([0, 1, 777, n // 2, n - 2, n - 1])
    for ent, expected in cases:
        got = rrd[ent]
        assert got["Scalars:scalars"].__len__() == n, ent  # full rate: one row per sample
        values = flat(got["Scalars:scalars"])
        np.testing.assert_allclose(
            values[chosen], expected[chosen], rtol=RTOL_UNITS, atol=0, err_msg=ent
        )
        np.testing.assert_allclose(values, expected, rtol=RTOL_UNITS, atol=0, err_msg=ent)
        # time stamps are the sample times in ns; the distance timeline is the lap distance in mm
        np.testing.assert_array_equal(got["time"], np.round(t * 1e9).astype(np.int64))
        np.testing.assert_array_equal(got["distance"], dist_mm)
    # NaN samples are left out, not logged as NaN: p0 of model_feedforward is NaN on its first quarter
    p0 = ff.column("p0").to_numpy()
    got = rrd["/schemes/model_feedforward/contact/p0"]
    keep = np.isfinite(p0)
    assert len(got["Scalars:scalars"]) == keep.sum() < n
    np.testing.assert_allclose(flat(got["Scalars:scalars"]), p0[keep] / 1e3, rtol=RTOL_UNITS)
    np.testing.assert_array_equal(got["time"], np.round(t[keep] * 1e9).astype(np.int64))
    st = mpc.column("solve_time_s").to_numpy()
    got = rrd["/schemes/model_mpc/solve_time"]
    np.testing.assert_allclose(
        flat(got["Scalars:scalars"]), st[np.isfinite(st)] * 1e3, rtol=RTOL_UNITS
    )


def test_series_names_units_and_colours(small_rrd) -> None:
    _info, rrd, _, _ = small_rrd

    def style(ent: str) -> tuple[str, int]:
        s = rrd[ent]["static"]
        return s["SeriesLines:names"][0], s["SeriesLines:colors"][0]

    # short legend names (units are in the view titles): the perceived y is the scheme's id
    name, color = style("/compare/perceived/model_mpc")
    assert name == "model_mpc"
    assert color == _rgba(SCHEME_COLORS["model_mpc"])  # the scheme's own colour, as in reports
    name, color = style("/compare/perceived/model_feedforward")
    assert color == _rgba(SCHEME_COLORS["model_feedforward"])
    assert style("/schemes/actual/pc/2")[0] == "2 trunk L"
    assert style("/schemes/actual/pc/5")[0] == "5 trunk R"
    assert style("/world/d/chassis")[0] == "chassis d"
    assert style("/world/roll/cueing")[0] == "cueing roll"
    assert style("/world/accel_y/cueing")[1] == _rgba(WORLD_COLORS["cueing"])
    # the reference: white, a colour no scheme or world uses, and the thickest line
    ref = rrd["/world/perceived/reference"]["static"]
    assert ref["SeriesLines:names"][0] == "reference"
    assert ref["SeriesLines:colors"][0] == _rgba(VIEWER_REFERENCE_COLOR)
    assert VIEWER_REFERENCE_COLOR not in {*SCHEME_COLORS.values(), *WORLD_COLORS.values()}
    widths = [
        rrd[e]["static"]["SeriesLines:widths"][0]
        for e in rrd
        if "SeriesLines:widths" in rrd[e]["static"] and e != "/world/perceived/reference"
    ]
    assert ref["SeriesLines:widths"][0] > max(widths)
    # left and right bladders of a group: one hue family, told apart by width and lightness
    left, right = rrd["/schemes/actual/pc/2"]["static"], rrd["/schemes/actual/pc/5"]["static"]
    assert left["SeriesLines:widths"][0] > right["SeriesLines:widths"][0]
    assert left["SeriesLines:colors"][0] != right["SeriesLines:colors"][0]
    groups = {
        rrd[f"/schemes/actual/pc/{n}"]["static"]["SeriesLines:colors"][0] for n in (2, 1, 3, 7)
    }
    assert len(groups) == 4  # trunk, leg, back, seat pan: four colours
    # every y_perceived series has a distinct colour
    colours = {
        style(f"/compare/perceived/{s}")[1] for s in ("actual", "model_feedforward", "model_mpc")
    }
    assert len(colours) == 3


def read_blueprint(path: Path) -> dict[str, Any]:
    """The blueprint store of a .rrd/.rbl: views and containers by id, and the root's tabs.

    ``views[id]``: name, class, origin, contents (queries), y_range, bounds (2D), time_ranges.
    ``containers[id]``: kind, name, contents (child ids), active (child id).
    """
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    views: dict[str, dict[str, Any]] = defaultdict(dict)
    containers: dict[str, dict[str, Any]] = defaultdict(dict)
    root = None
    for chunk in reader.stream(store=store):
        rb = chunk.to_record_batch()
        parts = chunk.entity_path.strip("/").split("/")
        row = {c: rb.column(c).to_pylist()[-1] for c in rb.schema.names if ":" in c}
        if parts[0] == "view":
            v = views[parts[1]]
            prop = parts[2] if len(parts) > 2 else None
            if prop is None:
                v["name"] = (row.get("ViewBlueprint:display_name") or [None])[0]
                v["class"] = row["ViewBlueprint:class_identifier"][0]
                v["origin"] = row["ViewBlueprint:space_origin"][0]
            elif prop == "ViewContents":
                v["contents"] = row["ViewContents:query"]
            elif prop == "ScalarAxis" and "ScalarAxis:range" in row:
                v["y_range"] = tuple(row["ScalarAxis:range"][0])
            elif prop == "VisualBounds2D":
                v["bounds"] = row["VisualBounds2D:range"][0]
            elif prop == "TimeAxis" and "TimeAxis:view_range" in row:
                v["x_view_range"] = row["TimeAxis:view_range"][0]
            elif prop == "VisibleTimeRanges":
                v["time_ranges"] = {
                    r["timeline"]: r["range"] for r in row["VisibleTimeRanges:ranges"]
                }
        elif parts[0] == "container":
            c = containers[parts[1]]
            c["kind"] = row["ContainerBlueprint:container_kind"][0]
            c["name"] = (row.get("ContainerBlueprint:display_name") or [None])[0]
            c["contents"] = [x.split("/")[1] for x in row.get("ContainerBlueprint:contents") or []]
            active = row.get("ContainerBlueprint:active_tab")
            c["active"] = active[0].split("/")[1] if active else None
        elif parts[0] == "viewport":
            root = str(uuid.UUID(bytes=bytes(row["ViewportBlueprint:root_container"][0])))
    return {"views": dict(views), "containers": dict(containers), "root": root}


def views_under(bp: dict[str, Any], node: str) -> list[dict[str, Any]]:
    """Every view below a container (depth first, in layout order)."""
    if node in bp["views"]:
        return [bp["views"][node]]
    return [v for child in bp["containers"][node]["contents"] for v in views_under(bp, child)]


def tab(bp: dict[str, Any], name: str) -> str:
    (tid,) = [c for c in bp["containers"][bp["root"]]["contents"] if _name(bp, c) == name]
    return tid


def _name(bp: dict[str, Any], node: str) -> str | None:
    return (bp["views"].get(node) or bp["containers"].get(node) or {}).get("name")


def shown(view: dict[str, Any], entities: Iterable[str]) -> list[str]:
    """The entities a view shows, by Rerun's documented query rule, in entity-tree order.

    Each query is ``+``/``-`` a path, ``/**`` for its subtree; ``$origin`` is the view's origin.
    Of the rules matching a path the most specific wins (a longer path; an exact rule over a
    subtree rule of the same path), and of equally specific ones the last.
    (https://rerun.io/docs/reference/entity-queries)
    """
    rules = []
    for k, q in enumerate(view.get("contents") or []):
        q = q.strip()
        sign = q[0] if q[0] in "+-" else "+"
        body = q.lstrip("+-").strip().replace("$origin", view["origin"].rstrip("/"))
        subtree = body.endswith("/**")
        root = body[: -len("/**")] if subtree else body
        rules.append((root.rstrip("/") or "/", subtree, sign, k))

    def matches(path: str, root: str, subtree: bool) -> bool:
        return path == root or (subtree and (root == "/" or path.startswith(root + "/")))

    out = []
    for path in sorted(entities):
        hits = [r for r in rules if matches(path, r[0], r[1])]
        if hits:
            best = max(hits, key=lambda r: (len(r[0].strip("/").split("/")), not r[1], r[3]))
            if best[2] == "+":
                out.append(path)
    return out


def expected_range(values: list[np.ndarray], symmetric: bool = False) -> tuple[float, float]:
    """The documented axis rule, from the Parquet values: extent plus AXIS_MARGIN of the span."""
    allv = np.concatenate([v[np.isfinite(v)] for v in values])
    lo, hi = float(allv.min()), float(allv.max())
    if symmetric:
        lo, hi = -max(-lo, hi), max(-lo, hi)
    m = rerun_plan.AXIS_MARGIN * (hi - lo)
    return lo - m, hi + m


def test_blueprint_tabs_views_and_axis_ranges(small_rrd, small_run) -> None:
    info, rrd, run_dir, _ = small_rrd
    bp = read_blueprint(info.path)
    root = bp["containers"][bp["root"]]
    assert [_name(bp, c) for c in root["contents"]] == list(rerun_log.TAB_NAMES)
    assert root["active"] == tab(bp, "Overview")
    schemes = list(small_run.schemes)
    back = load_run(run_dir)  # the run folder's values, whatever its layout stores
    models = back.models
    ref = models.column("chassis_p_lat_perceived").to_numpy()
    tables = {sid: back.schemes[sid] for sid in schemes}

    # few plots per tab, every time-series view with a y range from the data
    for name in ("Overview", "Comparison", "Around the cursor"):
        views = views_under(bp, tab(bp, name))
        assert len([v for v in views if v["class"] == "TimeSeries"]) <= 3, name
    for v in bp["views"].values():
        if v["class"] == "TimeSeries" and v.get("contents"):
            assert "y_range" in v, v["name"]
            # a plot is a subtree: its origin and everything below, plus other whole subtrees
            assert v["contents"][0] == "+ $origin/**", v
            assert all(q.startswith("+ /") and q.endswith("/**") for q in v["contents"][1:]), v
            assert shown(v, rrd), v["name"]  # every plot shows something
    overview = views_under(bp, tab(bp, "Overview"))
    session = back.session.table
    ay = overview[0]
    assert ay["origin"] == "/world/accel_y"
    assert shown(ay, rrd) == ["/world/accel_y/chassis", "/world/accel_y/cueing"]
    assert shown(overview[2], rrd) == [
        "/world/perceived/platform_only",
        "/world/perceived/reference",
    ]
    np.testing.assert_allclose(
        ay["y_range"],
        expected_range([session.column(c).to_numpy() for c in ("chassis_ay", "cueing_ay")]),
        rtol=1e-12,
    )

    # comparison: every scheme's perceived y with the reference last in the tree (drawn on top)
    perceived, error, scores = views_under(bp, tab(bp, "Comparison"))
    assert shown(perceived, rrd) == [f"/compare/perceived/{s}" for s in sorted(schemes)] + [
        "/world/perceived/reference"
    ]
    y_kpa = [tables[s].column("y_perceived").to_numpy() / 1e3 for s in schemes]
    np.testing.assert_allclose(
        perceived["y_range"], expected_range([*y_kpa, ref / 1e3]), rtol=1e-12
    )
    assert error["origin"] == "/compare/error"
    assert shown(error, rrd) == sorted(f"/compare/error/{s}" for s in ("platform_only", *schemes))
    errors = [y - ref / 1e3 for y in y_kpa] + [
        (models.column("cueing_p_lat_perceived").to_numpy() - ref) / 1e3
    ]
    np.testing.assert_allclose(error["y_range"], expected_range(errors, symmetric=True), rtol=1e-9)
    assert scores["class"] == "TextDocument" and scores["origin"] == "/scores"

    # schemes and bladders: one shared y scale across the schemes
    scheme_views = views_under(bp, tab(bp, "Schemes"))
    assert [v["name"] for v in scheme_views] == [f"{s} [kPa]" for s in schemes]
    assert len({v["y_range"] for v in scheme_views}) == 1
    for sid, v in zip(schemes, scheme_views, strict=True):
        assert v["origin"] == f"/schemes/{sid}/contact"
        got = shown(v, rrd)
        assert got[-1] == "/world/perceived/reference" and f"/compare/perceived/{sid}" in got
        assert {f"/schemes/{sid}/contact/{c}" for c in ("p0_delivered", "y_total")} <= set(got)
        assert not any("/pc/" in e for e in got)
    pc_views = views_under(bp, tab(bp, "Bladders"))
    assert len({v["y_range"] for v in pc_views}) == 1
    pcs = [
        tables[s].column(c).to_numpy() / 1e5
        for s in schemes
        for c in ALL_PC
        if c in tables[s].column_names
    ]
    top = float(np.max(np.concatenate(pcs)))
    lo, hi = pc_views[0]["y_range"]
    assert lo == 0.0 and hi == pytest.approx(
        top + rerun_plan.AXIS_MARGIN * (top - min(map(np.min, pcs))), rel=1e-12
    )

    # 3D seat: one tab per scheme, opening on the seat scheme, each showing its own bladders
    seat = bp["containers"][tab(bp, "3D seat")]
    assert [_name(bp, c) for c in seat["contents"]] == schemes
    assert _name(bp, seat["active"]) == info.seat_scheme == "actual"
    for sid, child in zip(schemes, seat["contents"], strict=True):
        view3d = [v for v in views_under(bp, child) if v["class"] == "3D"]
        assert view3d[0]["origin"] == "/seat"
        assert shown(view3d[0], rrd) == sorted(
            e for e in rrd if e.startswith((f"/seat/{sid}/", "/seat/trunk/"))
        )

    # track: one map per scheme, fitted to the track (all of it inside, margins under 25 %)
    x = session.column("chassis_x").to_numpy()
    y = -session.column("chassis_y").to_numpy()
    track = bp["containers"][tab(bp, "Track")]
    assert [_name(bp, c) for c in track["contents"]] == schemes
    for sid, child in zip(schemes, track["contents"], strict=True):
        (map2d,) = [v for v in views_under(bp, child) if v["class"] == "2D"]
        assert shown(map2d, rrd) == sorted(
            [
                f"/track/error/{sid}",
                "/track/legend",
                "/track/legend_labels",
                "/track/turns",
                "/track/car",
            ]
        )
        (x0, x1), (y0, y1) = map2d["bounds"]["x_range"], map2d["bounds"]["y_range"]
        assert x0 < x.min() and x1 > x.max() and y0 < y.min() and y1 > y.max()
        span = max(np.ptp(x), np.ptp(y))  # margins: 5 % of the larger side, legend below
        assert (x1 - x0) < np.ptp(x) + 0.15 * span and (y1 - y0) < np.ptp(y) + 0.6 * span

    # around the cursor: a window on both timelines, time in ns and lap distance in mm
    for name in ("Around the cursor", "By lap distance"):
        for v in views_under(bp, tab(bp, name)):
            tr = v["time_ranges"]
            assert tr["time"]["start"] == -6_000_000_000 and tr["time"]["end"] == 6_000_000_000
            assert tr["distance"]["start"] == -150_000 and tr["distance"]["end"] == 150_000
    # by lap distance the x axis itself spans ±150 m (the viewer's default was a few mm)
    for v in views_under(bp, tab(bp, "By lap distance")):
        assert v["x_view_range"] == {"start": -150_000, "end": 150_000}  # cursor-relative mm


def test_error_series_and_scores_equal_the_parquet_values(small_rrd, small_run) -> None:
    _info, rrd, run_dir, _ = small_rrd
    back = load_run(run_dir)  # the run folder's values, whatever its layout stores
    models = back.models
    turns = pq.read_table(run_dir / "turns.parquet")
    ref = models.column("chassis_p_lat_perceived").to_numpy()
    t = models.column("t").to_numpy()
    sources = {"platform_only": models.column("cueing_p_lat_perceived").to_numpy()}
    for sid in small_run.schemes:
        sources[sid] = back.schemes[sid].column("y_perceived").to_numpy()
    table_rows = rrd["/scores"]["static"]["TextDocument:text"][0].splitlines()
    for sid, y in sources.items():
        got = rrd[f"/compare/error/{sid}"]
        np.testing.assert_allclose(flat(got["Scalars:scalars"]), (y - ref) / 1e3, rtol=RTOL_UNITS)
        np.testing.assert_array_equal(got["time"], np.round(t * 1e9).astype(np.int64))
        rms = float(np.sqrt(np.mean((y - ref) ** 2)))
        mine = turns.filter(pc.equal(turns.column("scheme"), sid))
        k = int(np.argmax(mine.column("rms_err_perceived").to_numpy()))
        worst_id = f"T{mine.column('turn_id')[k].as_py()}"
        worst = mine.column("rms_err_perceived")[k].as_py()
        score = rrd[f"/scores/{sid}"]["static"]
        assert score["session_rms_kpa"] == [pytest.approx(rms / 1e3, rel=1e-12)]
        assert score["worst_turn"] == [worst_id[1:]]
        assert score["worst_turn_rms_kpa"] == [pytest.approx(worst / 1e3, rel=1e-12)]
        # visible without hovering: in the error plot's legend and in the score table
        name = got_name = rrd[f"/compare/error/{sid}"]["static"]["SeriesLines:names"][0]
        assert got_name == f"{sid}: {rms / 1e3:.2f} (worst {worst_id} {worst / 1e3:.2f})", name
        assert f"| {sid} | {rms / 1e3:.2f} | {worst_id} | {worst / 1e3:.2f} |" in table_rows
    # the worst turns differ by scheme here (the fixture alternates them): both ids appear
    assert {rrd[f"/scores/{s}"]["static"]["worst_turn"][0] for s in sources} == {"1", "2"}


def test_blueprint_for_every_scheme_opens_on_any_tab(tmp_path) -> None:
    """All seven schemes, saved (``Blueprint.save``) and read back as a viewer would load it."""
    run = fabricate_run(duration_s=0.5, schemes=tuple(SCHEME_COLORS))
    for name in rerun_log.TAB_NAMES:
        bp_path = tmp_path / f"{name}.rbl"
        build_blueprint(run, seat_scheme="haptic_feedforward", active_tab=name).save(
            "asreplay", bp_path
        )
        bp = read_blueprint(bp_path)
        assert _name(bp, bp["containers"][bp["root"]]["active"]) == name
    assert len(SCHEME_COLORS) == 7
    names = [v["name"] for v in bp["views"].values()]
    series = [x.path for x in rerun_plan.make_plan(run, None).series]
    queries = {e for v in bp["views"].values() if "contents" in v for e in shown(v, series)}
    for sid in SCHEME_COLORS:
        assert f"{sid} [kPa]" in names and f"{sid} [bar]" in names, sid
        assert f"/compare/perceived/{sid}" in queries and f"/compare/error/{sid}" in queries
        assert f"/schemes/{sid}/pc/2" in queries and f"/schemes/{sid}/pc/5" in queries, sid
    seat = bp["containers"][tab(bp, "3D seat")]
    assert _name(bp, seat["active"]) == "haptic_feedforward"
    with pytest.raises(ConfigError, match="no tab 'Nope'"):
        build_blueprint(run, active_tab="Nope")


def test_seat_colours_follow_inner_pressure_and_trunk_follows_d(small_rrd, small_run) -> None:
    _info, rrd, _, _ = small_rrd
    actual = small_run.schemes["actual"]
    t = small_run.session.t
    stride = round(1000.0 / rerun_plan.SEAT_RATE_HZ)
    idx = np.arange(0, t.size, stride)
    for n, (col, _label, center, half) in BLADDERS.items():
        ent = rrd[f"/seat/actual/bladders/{n}"]
        colors = flat(ent["Boxes3D:colors"])
        assert colors.size == idx.size
        np.testing.assert_array_equal(ent["time"], np.round(t[idx] * 1e9).astype(np.int64))
        # independent check of the scale: the colour's green channel of viridis rises with
        # pressure over the whole 0-1.5 bar range, so ordering by pressure orders the greens
        pcv = actual.column(col).to_numpy()[idx]
        green = (colors >> 16) & 0xFF
        order = np.argsort(pcv)
        assert np.all(np.diff(green[order].astype(int)) >= 0), col
        assert ent["static"]["Boxes3D:centers"][0] == pytest.approx(list(center))
        assert ent["static"]["Boxes3D:half_sizes"][0] == pytest.approx(list(half))
    # trunk: translated laterally by the world's d, at the seat rate
    for w in ("cueing", "chassis"):
        tr = flat(rrd[f"/seat/trunk/{w}"]["Transform3D:translation"])
        d = small_run.models.column(f"{w}_d").to_numpy()[idx]
        np.testing.assert_allclose(tr[:, 1], d, rtol=1e-6, atol=1e-9)  # float32 in Rerun: ~6e-8
        assert np.all(tr[:, [0, 2]] == 0)


def test_seat_for_a_model_scheme_greys_undriven_bladders(tmp_path, small_run) -> None:
    path = tmp_path / "ff.rrd"
    info = write_recording(small_run, path, seat_scheme="model_feedforward")
    rrd = read_rrd(path)
    assert info.seat_scheme == "model_feedforward"
    for n in (2, 5):
        assert "Boxes3D:colors" in rrd[f"/seat/model_feedforward/bladders/{n}"]
    for n in (1, 3, 4, 6, 7, 8):
        ent = rrd[f"/seat/model_feedforward/bladders/{n}"]
        assert "Boxes3D:colors" not in ent  # nothing over time: not driven
        assert "not driven by model_feedforward" in ent["static"]["Boxes3D:labels"][0]
    # the numbers are white points beside the boxes (readable whatever the box colour)
    labels = rrd["/seat/model_feedforward/labels"]["static"]
    assert labels["Points3D:labels"] == [
        "1 (not driven)", "2", "3 (not driven)", "4 (not driven)",
        "5", "6 (not driven)", "7 (not driven)", "8 (not driven)",
    ]  # fmt: skip
    assert labels["Points3D:colors"] == [_rgba((255, 255, 255))]


def test_bad_seat_scheme_names_the_choices(tmp_path, small_run) -> None:
    with pytest.raises(ConfigError, match="model_mpc") as exc:
        write_recording(small_run, tmp_path / "x.rrd", seat_scheme="mpc")
    assert "'mpc'" in str(exc.value)
    assert not (tmp_path / "x.rrd").exists()


def test_track_map_error_colours(tmp_path) -> None:
    run = fabricate_run(duration_s=2.0)
    # make one scheme perfect: its perceived pressure is the reference itself
    ref = run.models.column("chassis_p_lat_perceived")
    tbl = run.schemes["model_mpc"]
    run.schemes["model_mpc"] = tbl.set_column(
        tbl.schema.get_field_index("y_perceived"), "y_perceived", ref
    )
    path = tmp_path / "track.rrd"
    write_recording(run, path)
    rrd = read_rrd(path)
    perfect = rrd["/track/error/model_mpc"]["static"]
    colors = np.array(perfect["Points2D:colors"], dtype=np.uint32)
    assert len(perfect["Points2D:positions"]) == colors.size == run.session.t.size  # < 20 000 pts
    assert np.all(colors == _rgba((26, 150, 65)))  # zero error: the bottom (green) of the scale
    worst = np.array(rrd["/track/error/actual"]["static"]["Points2D:colors"], dtype=np.uint32)
    assert np.any(worst != _rgba((26, 150, 65)))
    # the colour legend: the five stops of the scale, numbered 0 .. the 99th percentile [kPa]
    legend = np.array(rrd["/track/legend"]["static"]["Points2D:colors"], dtype=np.uint32)
    stops = [(26, 150, 65), (166, 217, 106), (255, 255, 191), (253, 174, 97), (215, 25, 28)]
    assert legend.tolist() == [_rgba(c) for c in stops]
    ref_v = ref.to_numpy()
    errs = np.concatenate(
        [np.abs(run.schemes[s].column("y_perceived").to_numpy() - ref_v) / 1e3 for s in run.schemes]
    )
    top = max(float(np.percentile(errs, 99)), 0.05)
    words = rrd["/track/legend_labels"]["static"]["Points2D:labels"]
    assert words[0] == "0" and words[-1] == f"≥ {top:.2g} kPa |error|"
    pos = np.array(perfect["Points2D:positions"])
    np.testing.assert_allclose(pos[:, 0], run.session.column("chassis_x"), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(pos[:, 1], -run.session.column("chassis_y"), rtol=1e-6, atol=1e-4)


def test_turn_annotations(small_rrd, small_run) -> None:
    _info, rrd, _, _ = small_rrd
    log = rrd["/turns/log"]
    texts = flat(log["TextLog:text"]).tolist()
    # two turns, each listed once although turns.parquet repeats them per scheme
    assert texts == [
        "turn 1 (left): entry",
        "turn 1 (left): apex",
        "turn 1 (left): exit",
        "turn 2 (right): entry",
        "turn 2 (right): apex",
        "turn 2 (right): exit",
    ]
    np.testing.assert_array_equal(
        log["time"], np.round(np.array([0.75, 0.9, 1.2, 1.8, 2.1, 2.4]) * 1e9).astype(np.int64)
    )
    assert "/turns/direction" not in rrd  # the ±1 line is gone (it sat on the m/s² axis)
    # the track labels each corner once, at its apex, with its direction
    labels = rrd["/track/turns"]["static"]
    assert labels["Points2D:labels"] == ["T1 L", "T2 R"]


def test_without_distance_or_track(tmp_path) -> None:
    run = fabricate_run(duration_s=1.0, track=False, distance=False, turns=False)
    path = tmp_path / "plain.rrd"
    write_recording(run, path)
    rrd = read_rrd(path)
    assert rrd["/world/accel_y/chassis"]["timelines"] == ["time"]
    assert not any(e.startswith("/track") for e in rrd)
    assert "/turns/log" not in rrd
    assert "no track map" in rrd["/about"]["static"]["TextDocument:text"][0]


def _naive_minmax(v: np.ndarray, bucket: int) -> set[int]:
    """Reference: a plain loop over the buckets, NaN skipped."""
    keep: set[int] = set()
    for start in range(0, v.size, bucket):
        block = [
            (x, start + i) for i, x in enumerate(v[start : start + bucket]) if math.isfinite(x)
        ]
        if block:  # first sample holding the minimum, first holding the maximum
            keep.add(min(block, key=lambda p: (p[0], p[1]))[1])
            keep.add(max(block, key=lambda p: (p[0], -p[1]))[1])
    return keep


@pytest.mark.parametrize("bucket", [1, 2, 3, 7, 64])
@pytest.mark.parametrize("with_nan", [True, False])
def test_minmax_indices_against_a_loop(bucket: int, with_nan: bool) -> None:
    rng = np.random.default_rng(bucket)
    v = rng.normal(size=1001)
    if with_nan:
        v[rng.random(1001) < 0.1] = np.nan
        v[500:520] = np.nan  # a whole NaN stretch
    v[600:640] = 3.0  # a flat stretch: one sample per bucket, no duplicate
    got = minmax_indices(v, bucket)
    assert np.all(np.diff(got) > 0)  # sorted, unique
    assert set(got.tolist()) == _naive_minmax(v, bucket)


def test_long_session_is_decimated_and_keeps_extremes(tmp_path) -> None:
    # 620 s (> 10 min) at 20 Hz: the rule is the duration, so a low rate keeps the test small
    run = fabricate_run(duration_s=620.0, rate_hz=20.0, schemes=("actual", "model_mpc"))
    notices: list[str] = []
    path = tmp_path / "long.rrd"
    info = write_recording(run, path, on_notice=notices.append)
    n = run.session.t.size
    rows_10min = 600 * 20
    expected_bucket = math.ceil(n / (rows_10min / 2))
    assert info.decimated and info.bucket == expected_bucket == 3
    assert len(notices) == 1 and "decimated" in notices[0] and "10 min" in notices[0]
    rrd = read_rrd(path)
    about = rrd["/about"]["static"]["TextDocument:text"][0]
    assert "**Decimated**" in about
    t = run.session.t
    for ent, values in (
        ("/world/accel_y/chassis", run.session.column("chassis_ay")),
        (
            "/compare/perceived/model_mpc",
            run.schemes["model_mpc"].column("y_perceived").to_numpy() / 1e3,
        ),
        ("/schemes/actual/pc/8", run.schemes["actual"].column("pc_seat_right").to_numpy() / 1e5),
    ):
        got = rrd[ent]
        y = flat(got["Scalars:scalars"])
        assert y.size <= rows_10min
        idx = np.round(got["time"] / 1e9 * 20).astype(int)  # back to sample numbers
        np.testing.assert_allclose(t[idx] * 1e9, got["time"], atol=1)
        assert set(idx.tolist()) == _naive_minmax(values, expected_bucket)
        np.testing.assert_allclose(y, values[idx], rtol=RTOL_UNITS)
        assert y.max() == values.max() and y.min() == values.min()  # extremes kept exactly


def test_ten_minutes_is_full_rate(tmp_path) -> None:
    run = fabricate_run(duration_s=599.0, rate_hz=10.0, schemes=("model_mpc",), turns=False)
    info = write_recording(run, tmp_path / "ten.rrd")
    assert not info.decimated
    rrd = read_rrd(tmp_path / "ten.rrd")
    assert len(rrd["/schemes/model_mpc/contact/y_total"]["Scalars:scalars"]) == run.session.t.size


def test_written_atomically(tmp_path, small_run, monkeypatch) -> None:
    path = tmp_path / "atomic.rrd"
    path.write_bytes(b"previous")

    def boom(self):  # fail halfway through the recording
        raise OutputError("disk full (simulated)")

    monkeypatch.setattr(rerun_log._Emitter, "seat", boom)
    with pytest.raises(OutputError, match="disk full"):
        write_recording(small_run, path)
    assert path.read_bytes() == b"previous"  # the old file is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["atomic.rrd"]  # no temporary left behind


def test_unwritable_target(tmp_path, small_run) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError, match="cannot write"):
        write_recording(small_run, blocker / "x.rrd")


def test_rerun_disabled_by_the_environment_is_an_error(tmp_path, small_run, monkeypatch) -> None:
    monkeypatch.setenv("RERUN", "off")  # Rerun's own switch: would silently write nothing
    with pytest.raises(OutputError, match="disabled"):
        write_recording(small_run, tmp_path / "off.rrd")
    assert list(tmp_path.iterdir()) == []


def test_seat_colour_scale_at_its_knots(tmp_path, small_run) -> None:
    # viridis knots of the documented scale: 0 bar, 0.75 bar (middle), >= 1.5 bar (the ceiling)
    n = small_run.session.t.size
    tbl = small_run.schemes["actual"]
    for col, value in (
        ("pc_leg_left", 0.0),
        ("pc_leg_right", 0.75e5),
        ("pc_seat_left", 1.5e5),
        ("pc_seat_right", 3.0e5),
    ):
        tbl = tbl.set_column(tbl.schema.get_field_index(col), col, pa.array(np.full(n, value)))
    run = RunResults(
        session=small_run.session,
        models=small_run.models,
        schemes={**small_run.schemes, "actual": tbl},
    )
    write_recording(run, tmp_path / "knots.rrd")
    rrd = read_rrd(tmp_path / "knots.rrd")
    for num, rgb in (
        (1, (68, 1, 84)),
        (6, (33, 145, 140)),
        (7, (253, 231, 37)),
        (8, (253, 231, 37)),
    ):
        colors = flat(rrd[f"/seat/actual/bladders/{num}"]["Boxes3D:colors"])
        assert np.all(colors == _rgba(rgb)), num


def test_full_rate_limit_is_a_parameter(tmp_path, small_run) -> None:
    notices: list[str] = []
    info = write_recording(
        small_run, tmp_path / "short.rrd", max_full_rate_s=1.0, on_notice=notices.append
    )
    n = small_run.session.t.size  # 3 s at 1 kHz: decimated to the rows of 1 s
    assert info.decimated and info.bucket == math.ceil(n / (1000 / 2))
    assert "3 s (> 1 s)" in notices[0]
    rrd = read_rrd(tmp_path / "short.rrd")
    assert len(rrd["/world/accel_y/chassis"]["Scalars:scalars"]) <= 1000
    with pytest.raises(ConfigError, match="max_full_rate_s"):
        write_recording(small_run, tmp_path / "bad.rrd", max_full_rate_s=0.0)


def test_bad_results_tables_are_named(tmp_path, small_run) -> None:
    t = small_run.models.column("t").to_numpy().copy()
    t[5] = t[4]  # time stands still at row 5
    models = small_run.models.set_column(0, "t", pa.array(t))
    bad = RunResults(session=small_run.session, models=models, schemes=small_run.schemes)
    with pytest.raises(InputError, match=r"models: time 't' .* row 5"):
        write_recording(bad, tmp_path / "bad.rrd")
    no_t = RunResults(
        session=small_run.session,
        models=small_run.models,
        schemes={"actual": small_run.schemes["actual"].drop_columns(["t"])},
    )
    with pytest.raises(InputError, match="scheme 'actual' has no time column"):
        write_recording(no_t, tmp_path / "bad.rrd")
    with pytest.raises(InputError, match="no scheme results"):
        write_recording(
            RunResults(session=small_run.session, models=small_run.models, schemes={}),
            tmp_path / "bad.rrd",
        )
    assert list(tmp_path.iterdir()) == []


def test_chunks_are_sorted_on_both_timelines(small_rrd, small_run) -> None:
    info, _rrd, _, _ = small_rrd
    resets = int(np.sum(np.diff(small_run.session.column("chassis_distance")) < 0))
    seen = 0
    for chunk in RrdReader(info.path).stream():
        if chunk.entity_path != "/world/accel_y/chassis" or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        d = rb.column("distance").to_numpy()
        t = rb.column("time").cast(pa.int64()).to_numpy()
        assert np.all(np.diff(t) > 0) and np.all(np.diff(d) >= 0)  # cut at the lap reset
        assert rb.num_rows <= rerun_plan.CHUNK_ROWS
        seen += 1
    assert resets >= 1 and seen == resets + 1  # one chunk per lap (each < CHUNK_ROWS here)


def test_without_the_perceived_reference(tmp_path, small_run) -> None:
    models = small_run.models.drop_columns(["chassis_p_lat_perceived"])
    run = RunResults(session=small_run.session, models=models, schemes=small_run.schemes)
    write_recording(run, tmp_path / "noref.rrd")
    rrd = read_rrd(tmp_path / "noref.rrd")
    assert "/world/perceived/reference" not in rrd
    assert "/track/error/none" in rrd and not any(e.startswith("/track/error/a") for e in rrd)
    assert "no perceived-pressure reference" in rrd["/about"]["static"]["TextDocument:text"][0]


@pytest.mark.parametrize(
    ("lo", "hi", "ticks"),
    [
        (-9.5, 9.2, [-10.0, 0.0, 10.0]),  # was labelled "0" only: widened to the tens
        (-66.0, 66.0, None),  # tens inside already: unchanged
        (0.0, 1.55, None),  # 0 and 1 inside: unchanged
        (0.31, 0.93, None),
    ],
)
def test_axis_ranges_hold_two_labelled_ticks(
    lo: float, hi: float, ticks: list[float] | None
) -> None:
    got_lo, got_hi = rerun_plan.labelled(lo, hi)
    assert got_lo <= lo and got_hi >= hi
    if ticks is None:
        assert (got_lo, got_hi) == (lo, hi)
    else:
        assert all(got_lo < t < got_hi for t in ticks)
        assert got_hi - got_lo < 1.1 * (max(ticks) - min(ticks))  # no wider than the ticks need
    # the finest power of ten with at most LABELLED_STEPS steps: two of its multiples inside
    span = got_hi - got_lo
    step = next(10.0**k for k in range(-6, 7) if span / 10.0**k <= rerun_plan.LABELLED_STEPS)
    inside = [k * step for k in range(math.ceil(got_lo / step), math.floor(got_hi / step) + 1)]
    assert len(inside) >= 2


def test_component_columns_equal_the_archetype_columns() -> None:
    """The emitter builds its columns straight from component batches: the same Arrow data and
    descriptors as the archetypes' own ``columns()`` (which validate each call, slowly)."""
    import rerun as rr

    rng = np.random.default_rng(3)
    scalars = rng.normal(size=257)
    colors = rng.integers(0, 2**32, size=257, dtype=np.uint64).astype(np.uint32)
    xyz = rng.normal(size=(257, 3))
    xy = rng.normal(size=(257, 2))
    cases = [
        (
            rr.Scalars.columns(scalars=scalars),
            rerun_log._column(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(scalars)),
        ),
        (
            rr.Boxes3D.columns(colors=colors),
            rerun_log._column(rr.Boxes3D.descriptor_colors(), rr.components.ColorBatch(colors)),
        ),
        (
            rr.Transform3D.columns(translation=xyz),
            rerun_log._column(
                rr.Transform3D.descriptor_translation(), rr.components.Translation3DBatch(xyz)
            ),
        ),
        (
            rr.Points2D.columns(positions=xy),
            rerun_log._column(
                rr.Points2D.descriptor_positions(), rr.components.Position2DBatch(xy)
            ),
        ),
    ]
    for archetype, direct in cases:
        (a,) = list(archetype)
        (b,) = direct
        assert a.component_descriptor() == b.component_descriptor()
        assert a.as_arrow_array().equals(b.as_arrow_array()), a.component_descriptor()


@pytest.mark.parametrize("bucket", [1, 2, 5, 15, 1000])
def test_the_compiled_min_max_kernel_against_a_loop(bucket: int) -> None:
    from replay.decimate import bucket_extremes

    rng = np.random.default_rng(bucket)
    v = rng.normal(size=2003)
    v[rng.random(v.size) < 0.05] = np.nan
    v[rng.random(v.size) < 0.01] = np.inf  # not finite either: skipped like NaN
    v[100:140] = np.nan
    v[700:760] = 1.5  # ties: the first occurrence
    first, second, finite = bucket_extremes(v, bucket)
    for k, start in enumerate(range(0, v.size, bucket)):
        block = v[start : start + bucket]
        ok = np.flatnonzero(np.isfinite(block))
        assert finite[k] == (ok.size > 0)
        if ok.size:
            lo = start + ok[np.argmin(block[ok])]
            hi = start + ok[np.argmax(block[ok])]
            assert (first[k], second[k]) == (min(lo, hi), max(lo, hi))
        else:
            assert first[k] == second[k] == start


def test_the_size_budget_counts_the_seat_and_car_frames() -> None:
    # one hour at 1 kHz, 78 series, 26 driven bladders + 2 trunks + the car at 50 Hz
    n, fixed = 3_600_001, 180_001 * 29
    plain = rerun_plan.bucket_for(n, 3600.0, 1000.0, 78, 600.0)
    bucket = rerun_plan.bucket_for(n, 3600.0, 1000.0, 78, 600.0, fixed_rows=fixed)
    rows = 78 * 2 * -(-n // bucket) + fixed
    assert bucket > plain
    assert rows * rerun_plan.BYTES_PER_ROW <= rerun_plan.SIZE_BUDGET_BYTES
    # one sample less per bucket would overrun it: the bucket is the smallest that fits
    over = 78 * 2 * -(-n // (bucket - 1)) + fixed
    assert over * rerun_plan.BYTES_PER_ROW > rerun_plan.SIZE_BUDGET_BYTES
