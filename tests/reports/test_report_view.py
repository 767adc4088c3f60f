"""The reports' view models (reports/report_view.py): the figures a page shows, without HTML."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from reports_fixtures import make_run

from replay.results import load_run, write_run
from reports.html import (
    REPORT_COLUMNS,
    compare_report_html,
    report_columns,
    session_report_html,
)
from reports.metrics import BASELINE
from reports.report_view import compare_view, distance_driven, run_metrics, session_view


def _strip_stamp(html: str) -> str:
    return re.sub(r"generated \d{4}-\d\d-\d\d \d\d:\d\d UTC", "generated -", html)


def test_session_view_holds_the_ranking_and_the_best_of_each_turn() -> None:
    # gains 0.95 / 20 ms beat 0.9 / 0 ms beat 0.5 / 150 ms (tests/reports/test_html.py)
    run = make_run(laps=2)
    view = session_view(run)
    assert view.ranking.column("scheme") == ["model_feedforward", "model_mpc", "actual", BASELINE]
    assert view.best is not None and view.best[0] == "model_feedforward"
    assert view.turn_count == len(view.turns.rows) == 8 and view.corner_count == 4
    schemes = [h.text for h in view.turns.headers[6:-1]]
    assert schemes == [BASELINE, "actual", "model_feedforward", "model_mpc"]
    for row in view.turns.rows:
        marked = [schemes[k] for k, c in enumerate(row[6:-1]) if getattr(c, "cls", None) == "best"]
        assert marked == ["model_feedforward"]
        assert row[-1] == "model_feedforward"
    # the values shown are the metric table's, in kPa with two decimals
    metrics, cfg = run_metrics(run)
    values = {
        (r["occurrence"], r["scheme"]): r[cfg.rank_metric]
        for r in metrics.select(["occurrence", "scheme", cfg.rank_metric]).to_pylist()
    }
    occurrences = sorted({o for o, _ in values})
    shown = view.turns.column("model_mpc")
    assert shown == [f"{values[(o, 'model_mpc')] * 1e-3:.2f}" for o in occurrences]


def test_laps_table_against_a_per_lap_loop() -> None:
    run = make_run(laps=3)
    # laps out of order and one coming back: 0 0 2 2 1 1 0 (per sixth of the session)
    lap = np.asarray(run.session.column("lap")).copy()
    n = lap.size
    lap[:] = np.array([0, 0, 2, 2, 1, 1, 0])[np.minimum(np.arange(n) * 7 // n, 6)]
    table = run.session.table
    table = table.set_column(table.column_names.index("lap"), "lap", pa.array(lap))
    run = dataclasses.replace(run, session=dataclasses.replace(run.session, table=table))
    view = session_view(run)
    assert view.laps is not None
    t = run.session.t
    d = np.asarray(run.session.column("chassis_distance"))
    expected = []
    for value in sorted(set(lap.tolist())):  # the straightforward reference
        idx = np.flatnonzero(lap == value)
        expected.append(
            [str(value), f"{t[idx[0]]:.2f}", f"{t[idx[-1]] - t[idx[0]]:.2f}",
             f"{d[idx].max() - d[idx].min():.0f}"]
        )  # fmt: skip
    assert [row[:4] for row in view.laps.rows] == expected


def test_turn_distances_are_the_scalar_interpolation() -> None:
    run = make_run(laps=2)
    view = session_view(run)
    t = run.models.column("t").to_numpy()
    driven = distance_driven(run, t)
    assert driven is not None
    for tr in view.data["turns"]:
        for key, time_key in (("s0", "t0"), ("sa", "ta"), ("s1", "t1")):
            assert tr[key] == round(float(np.interp(tr[time_key], t, driven)), 2)


def test_compare_view_differences_and_colours() -> None:
    a = make_run()
    b = make_run(gains={"actual": (0.7, 0.05), "model_feedforward": (0.95, 0.02)})
    view = compare_view([a, b], ["A", "B"])
    assert view.schemes == [BASELINE, "actual", "model_feedforward"]  # in both runs
    assert view.full_turns == 4 and view.partial_turns == 0
    rows = {row[0].text: row for row in view.overall.rows}  # type: ignore[union-attr]
    # actual improves (gain 0.5/150 ms -> 0.7/50 ms), model_feedforward is unchanged
    for sid, cls in (("actual", "better"), ("model_feedforward", "")):
        va, vb = float(rows[sid][1]), float(rows[sid][2])  # type: ignore[arg-type]
        delta = rows[sid][3]
        assert not isinstance(delta, str) and delta.cls == cls
        assert float(delta.text.split()[0]) == pytest.approx(vb - va, abs=0.011)
    assert view.default_scheme == "model_feedforward"
    # the whole-session RMS columns: a's and b's, each the run's own
    assert float(rows["actual"][4]) > float(rows["actual"][5])  # type: ignore[arg-type]


def test_compare_view_of_identical_runs_shows_no_difference() -> None:
    run = make_run()
    view = compare_view([run, run])
    for row in view.overall.rows:
        delta = row[3]
        assert not isinstance(delta, str)
        assert delta.cls == "" and delta.text.startswith(("0.00", "-0.00", "–"))
    assert view.differences is None and view.config_known and view.same_session


@pytest.mark.parametrize("stored_metrics", [True, False])
def test_reading_only_the_report_columns_gives_the_same_pages(
    tmp_path: Path, stored_metrics: bool
) -> None:
    run = make_run(laps=2)
    if stored_metrics:
        run.turns = run_metrics(run)[0]
    folder = write_run(run, tmp_path / "run")
    whole = load_run(folder)
    some = load_run(folder, report_columns(stored_metrics))
    assert set(some.session.table.column_names) < set(whole.session.table.column_names) or (
        set(whole.session.table.column_names) <= {"t", *REPORT_COLUMNS["session"]}
    )
    for sid in some.schemes:
        assert set(some.schemes[sid].column_names) <= {
            "t",
            *report_columns(stored_metrics)["schemes"],
        }
    assert _strip_stamp(session_report_html(some)) == _strip_stamp(session_report_html(whole))
    assert _strip_stamp(compare_report_html([some, some])) == _strip_stamp(
        compare_report_html([whole, whole])
    )
