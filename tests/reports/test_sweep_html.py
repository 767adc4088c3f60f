"""The sweep report: content from a real (in-process) sweep, rendering in headless chromium."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from browser import CANVAS_CHECK, Browser, find_chromium

from importers.synth import write_demo_session
from replay.sweep import BASE_POINT, run_sweep

CHROMIUM = find_chromium()


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from distributed import Client, LocalCluster

    import replay.cluster as cluster_mod

    root = tmp_path_factory.mktemp("sweep-report")
    session = write_demo_session(root / "r.mcap", "opening", seed=4, duration_s=4.0)
    grid = root / "grid.toml"
    grid.write_text("[actual]\ntrunk_gain = [0.5, 0.8, 1.2]\ntrunk_exponent = [0.7, 0.9]\n")

    @contextlib.contextmanager
    def threads(
        cluster: str = "local", workers: int | None = None, **_: object
    ) -> Iterator[Client]:
        # one in-process worker: the report is what is tested here, not the cluster
        with (
            LocalCluster(
                n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
            ) as lc,
            Client(lc) as c,
        ):
            yield c

    mp = pytest.MonkeyPatch()
    mp.setattr(cluster_mod, "open_client", threads)
    try:
        run_sweep([session], grid, root / "out", schemes=["actual", "model_feedforward"])
    finally:
        mp.undo()
    return root / "out"


def test_report_content(sweep_dir: Path) -> None:
    text = (sweep_dir / "report.html").read_text()
    table = pq.read_table(sweep_dir / "sweep.parquet").to_pylist()
    agg: dict[tuple[int, str], float] = {
        (r["point"], r["scheme"]): r["rms_error_pa"] for r in table if r["point"] != BASE_POINT
    }
    best_actual = min((v, p) for (p, s), v in agg.items() if s == "actual")
    # the best point of actual is named with its perceived error in kPa
    best = text[text.index('class="rt best-table"') :]
    best = best[: best.index("</table>")]
    row = [r for r in best.split("<tr>") if r.startswith('<td class="l">actual</td>')][0]
    assert f'<td class="l">{best_actual[1]}</td>' in row
    assert f"<td>{best_actual[0] / 1e3:.2f}</td>" in row
    assert "against the base, turn by turn" in text
    pareto = pq.read_table(sweep_dir / "pareto.parquet")
    table_html = text[text.index('class="rt pareto-table"') :]
    table_html = table_html[: table_html.index("</table>")]
    assert table_html.count("<tr>") == pareto.num_rows + 1  # the header and one row each


@pytest.mark.browser
def test_sweep_report_in_chromium(sweep_dir: Path, tmp_path: Path) -> None:
    if CHROMIUM is None:
        pytest.skip("no chromium on this machine (Debian: apt-get install chromium)")
    with Browser(CHROMIUM) as b:
        b.open(sweep_dir / "report.html")
        b.wait_for("window.asreplayReady === true")
        assert b.errors == []
        canvases = {c["id"]: c for c in b.eval(CANVAS_CHECK)}
        # 2 parameters × 3 metrics, and the Pareto front
        assert len([k for k in canvases if k.startswith("param-")]) == 6
        assert "pareto-plot" in canvases
        for c in canvases.values():
            assert c["width"] > 300 and c["height"] > 150, c
            assert c["painted"] > 500 and c["colours"] > 5, c  # axes, labels and points drawn
        assert b.eval("document.querySelectorAll('table.best-table tbody tr').length") == 2
        assert b.eval("document.querySelectorAll('table.turn-changes tbody tr').length") >= 2
        b.screenshot(tmp_path / "sweep.png")
        assert b.errors == []
