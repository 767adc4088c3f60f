"""HTML reports: downsampling, content, and rendering in a real headless chromium."""

from __future__ import annotations

import math
import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from browser import CANVAS_CHECK, Browser, find_chromium
from reports_fixtures import make_run

from replay.errors import InputError
from reports.html import (
    minmax_downsample,
    rank_schemes,
    run_metrics,
    write_compare_report,
    write_session_report,
)
from reports.metrics import BASELINE
from reports.turns import session_turns

CHROMIUM = find_chromium()
# where to keep the screenshots for a human to look at (default: only in tmp_path)
SHOTS = os.environ.get("ASREPLAY_SCREENSHOT_DIR")


def test_minmax_downsample_keeps_every_extreme() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(100_000) * 1e-3
    y = np.cumsum(rng.standard_normal(t.size))
    y[54_321] = 1e4  # a one-sample spike must survive
    y2 = np.sin(t)
    y2[1000:1500] = np.nan
    t_ds, (yd, y2d) = minmax_downsample(t, [y, y2], 4000)
    assert t_ds.size <= 4000 and yd.size == t_ds.size
    assert np.all(np.diff(t_ds) >= 0)
    assert yd.max() == y.max() == 1e4 and yd.min() == y.min()
    # bucket by bucket: the pair is exactly that bucket's min and max (independent recount)
    size = math.ceil(t.size / 2000)
    for k in (0, 17, 1086, 1999):
        chunk = y[k * size : (k + 1) * size]
        assert sorted(yd[2 * k : 2 * k + 2]) == [chunk.min(), chunk.max()]
    assert np.nanmax(y2d) == pytest.approx(np.nanmax(y2)) and np.isnan(y2d).any()
    # short traces pass through unchanged
    t_s, (y_s,) = minmax_downsample(t[:100], [y[:100]], 4000)
    assert np.array_equal(y_s, y[:100])


def test_ranking_uses_known_gains() -> None:
    # gain 0.95 / 20 ms beats 0.9 / 0 ms beats 0.5 / 150 ms on perceived RMS error
    run = make_run()
    metrics, cfg = run_metrics(run)
    ranking = rank_schemes(run, metrics, cfg)
    assert [r["scheme"] for r in ranking] == ["model_feedforward", "model_mpc", "actual", BASELINE]
    assert ranking[0]["wins"] == 4 and ranking[0]["turns"] == 4
    assert "best on 4 of 4 turns" in ranking[0]["reasons"]
    assert "missed deadlines" in ranking[1]["reasons"]


def test_compare_needs_two_runs(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="at least two runs"):
        write_compare_report([make_run()], ["a"], tmp_path / "c.html")


def test_report_is_self_contained(tmp_path: Path) -> None:
    path = write_session_report(make_run(), tmp_path / "r.html")
    text = path.read_text()
    # no external resource of any kind: the page must open offline
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert "uPlot" in text and "MIT" in text
    assert oct(path.stat().st_mode & 0o777) == "0o644"
    assert not list(tmp_path.glob(".*partial"))


def test_hour_long_session_report_stays_small(tmp_path: Path) -> None:
    run = make_run(duration=30.0, laps=120, rate=100.0)  # one hour
    path = write_session_report(run, tmp_path / "hour.html")
    size = path.stat().st_size
    assert size < 5e6, size
    # and the table numbers come from full-rate data: the turn table has every turn
    n_turns = session_turns(run.session).num_rows
    assert n_turns == 480
    assert path.read_text().count('class="clickable"') == n_turns


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    if CHROMIUM is None:
        pytest.skip(
            "no chromium on this machine (Debian: apt-get install chromium, or `make browser`)"
        )
    with Browser(CHROMIUM) as b:
        yield b


def _keep(shot: Path) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(SHOTS) / shot.name)


def _colour_pixels(b: Browser, host_id: str, rgb: tuple[int, int, int]) -> int:
    r, g, bl = rgb
    return int(
        b.eval(
            f"""(() => {{ const c = document.querySelector('#{host_id} canvas');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
            for (let i = 0; i < d.length; i += 4)
              if (Math.abs(d[i]-{r}) < 30 && Math.abs(d[i+1]-{g}) < 30 && Math.abs(d[i+2]-{bl}) < 30 && d[i+3] > 200) n++;
            return n; }})()"""
        )
    )


@pytest.mark.browser
def test_session_report_in_chromium(browser: Browser, tmp_path: Path) -> None:
    run = make_run(laps=2)
    path = write_session_report(run, tmp_path / "session.html")
    browser.open(path)
    browser.wait_for("window.asreplayReady === true")
    assert browser.errors == []
    canvases = {c["id"]: c for c in browser.eval(CANVAS_CHECK)}
    expected = {"track-map", "plot-acc", "plot-total", "plot-perceived", "plot-pc"}
    assert set(canvases) == expected
    for c in canvases.values():
        assert c["width"] > 300 and c["height"] > 150, c
        assert c["painted"] > 500 and c["colours"] > 20, c  # lines drawn, not a blank canvas
    # the chassis reference (vermillion) is drawn in the pressure plots, the scheme colour too
    assert _colour_pixels(browser, "plot-total", (230, 75, 53)) > 200
    assert _colour_pixels(browser, "plot-perceived", (0, 158, 115)) > 200  # model_feedforward
    n_turns = session_turns(run.session).num_rows
    assert n_turns == 8
    assert browser.eval("document.querySelectorAll('#turn-table tbody tr').length") == n_turns
    assert browser.eval("document.querySelectorAll('#turn-table td.best').length") == n_turns
    # clicking the third turn zooms every time plot onto it
    third = session_turns(run.session).to_pylist()[2]
    browser.eval("document.querySelectorAll('#turn-table tbody tr')[2].click()")
    lo, hi = browser.eval("[asreplayPlots[1].scales.x.min, asreplayPlots[3].scales.x.max]")
    assert lo < third["t_entry"] < third["t_exit"] < hi < third["t_exit"] + 2.0
    browser.eval("document.getElementById('reset-zoom').click()")
    shot = browser.screenshot(tmp_path / "session.png")
    assert shot.stat().st_size > 50_000
    _keep(shot)
    assert browser.errors == []


@pytest.mark.browser
def test_compare_report_in_chromium(browser: Browser, tmp_path: Path) -> None:
    a = make_run(laps=2)
    b = make_run(
        laps=2,
        gains={"actual": (0.6, 0.1), "model_feedforward": (0.8, 0.02), "model_mpc": (0.9, 0.0)},
    )
    path = write_compare_report([a, b], ["before", "after"], tmp_path / "compare.html")
    browser.open(path)
    browser.wait_for("window.asreplayReady === true")
    assert browser.errors == []
    canvases = browser.eval(CANVAS_CHECK)
    ids = sorted(c["id"] for c in canvases)
    assert ids == ["cmp-perceived", "cmp-total", "r0-plot-perceived", "r1-plot-perceived"]
    for c in canvases:
        assert c["width"] > 300 and c["height"] > 150 and c["painted"] > 500, c
    # four corners, each lapped twice in both runs: four aligned rows
    assert browser.eval("document.querySelectorAll('#turn-table tbody tr').length") == 4
    # model_feedforward got worse (gain 0.95 -> 0.8): every one of its cells is red
    col = browser.eval(
        "Array.from(document.querySelectorAll('#turn-table thead th')).findIndex(th => th.textContent.trim() === 'model_feedforward')"
    )
    classes = browser.eval(
        f"Array.from(document.querySelectorAll('#turn-table tbody tr')).map(r => r.children[{col}].className)"
    )
    assert classes == ["worse"] * 4
    # another turn and scheme in the aligned plot: re-rendered, still painted, no error
    browser.eval(
        "(() => { const t = document.getElementById('cmp-turn'); t.value = t.options[2].value;"
        " t.dispatchEvent(new Event('change')); const s = document.getElementById('cmp-scheme');"
        " s.value = 'model_mpc'; s.dispatchEvent(new Event('change')); })()"
    )
    after = {c["id"]: c for c in browser.eval(CANVAS_CHECK)}
    assert after["cmp-perceived"]["painted"] > 500
    assert _colour_pixels(browser, "cmp-perceived", (0, 114, 178)) > 100  # run A colour
    assert "A03" in browser.eval("document.querySelector('#cmp-perceived .u-title').textContent")
    shot = browser.screenshot(tmp_path / "compare.png")
    _keep(shot)
    assert browser.errors == []


@pytest.mark.browser
def test_session_without_turns_or_map_in_chromium(browser: Browser, tmp_path: Path) -> None:
    # a gentle drive: a_y never reaches enter_ay; no x/y position
    run = make_run(bumps=((5.0, 3.0, 1.5), (15.0, 3.0, -1.5)), with_map=False)
    assert session_turns(run.session).num_rows == 0
    metrics, cfg = run_metrics(run)
    ranking = rank_schemes(run, metrics, cfg)
    # ranked by the whole-session RMS perceived error, still best first
    scores = [r["score"] for r in ranking if r["rank"] is not None]
    assert scores == sorted(scores) and "no turns detected" in ranking[0]["reasons"]
    path = write_session_report(run, tmp_path / "straight.html")
    browser.open(path)
    browser.wait_for("window.asreplayReady === true")
    assert browser.errors == []
    ids = sorted(c["id"] for c in browser.eval(CANVAS_CHECK))
    assert ids == ["plot-acc", "plot-pc", "plot-perceived", "plot-total"]  # no map
    assert browser.eval("document.querySelectorAll('#turn-table tbody tr').length") == 0
    assert "no chassis x/y position" in path.read_text()
