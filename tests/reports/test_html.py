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
from reports_fixtures import OPENING, make_run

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
BODE = [
    f"bode-{c}-{k}"
    for c in ("ay_to_perceived", "reference_to_perceived")
    for k in ("gain", "phase")
]
BODE_AND_MAP = {*BODE, "headroom-map"}  # reports/seat_checks_html.py (tested in test_seat_report)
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
    # one clickable row per turn in the per-turn table and in the conflict/headroom table
    assert path.read_text().count('class="clickable"') == 2 * n_turns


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
    expected = {"track-map", "plot-acc", "plot-total", "plot-perceived", "plot-pc"} | BODE_AND_MAP
    assert set(canvases) == expected
    for c in canvases.values():
        assert c["width"] > 300 and c["height"] > 150, c
        assert c["painted"] > 500 and c["colours"] > 20, c  # lines drawn, not a blank canvas
    # the chassis reference (vermillion) is drawn in the pressure plots, the scheme colour too
    assert _colour_pixels(browser, "plot-total", (230, 75, 53)) > 200
    # model_feedforward (plots narrower beside the cursor readings: fewer pixels than before)
    assert _colour_pixels(browser, "plot-perceived", (0, 158, 115)) > 100
    n_turns = session_turns(run.session).num_rows
    assert n_turns == 8
    assert browser.eval("document.querySelectorAll('#turn-table tbody tr').length") == n_turns
    assert browser.eval("document.querySelectorAll('#turn-table td.best').length") == n_turns
    # clicking the third turn zooms every time plot onto it
    third = session_turns(run.session).to_pylist()[2]
    browser.eval("document.querySelectorAll('#turn-table tbody tr')[2].click()")
    lo, hi = browser.eval(
        "(() => { const p = asreplayPlots.filter(u => u.asreplayGroup === 'time');"
        " return [p[1].scales.x.min, p[3].scales.x.max]; })()"
    )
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
    # no map; the chain-response plots are there even without turns
    assert ids == sorted(["plot-acc", "plot-pc", "plot-perceived", "plot-total", *BODE])
    assert browser.eval("document.querySelectorAll('#turn-table tbody tr').length") == 0
    assert "no chassis x/y position" in path.read_text()


# JS: every table header cell whose words are broken inside (a word on two lines), and every
# header wider than its cell. A word is a run of text between spaces and <wbr> break points.
HEADER_CHECK = """
(() => {
  const broken = [], overflow = [];
  for (const th of document.querySelectorAll('table.rt th')) {
    if (th.offsetParent === null) continue;  // in a closed <details>
    if (th.scrollWidth > th.clientWidth + 1) overflow.push(th.textContent);
    const walker = document.createTreeWalker(th, NodeFilter.SHOW_TEXT);
    for (let node = walker.nextNode(); node; node = walker.nextNode()) {
      const re = /\\S+/g; let m;
      while ((m = re.exec(node.textContent))) {
        const r = document.createRange();
        r.setStart(node, m.index); r.setEnd(node, m.index + m[0].length);
        const lines = new Set(Array.from(r.getClientRects()).map(b => Math.round(b.top)));
        if (lines.size > 1) broken.push(m[0]);
      }
    }
  }
  return {broken: broken, overflow: overflow, count: document.querySelectorAll('table.rt th').length};
})()
"""


@pytest.mark.browser
def test_session_report_headers_distance_switch_and_cursors(
    browser: Browser, tmp_path: Path
) -> None:
    run = make_run(laps=2)
    path = write_session_report(run, tmp_path / "layout.html")
    browser.open(path)
    browser.wait_for("window.asreplayReady === true")
    # narrow page: the per-turn table's scheme columns must wrap their ids at underscores
    browser.call(
        "Emulation.setDeviceMetricsOverride",
        width=900,
        height=1000,
        deviceScaleFactor=1,
        mobile=False,
    )
    browser.eval("document.querySelectorAll('details').forEach(d => d.open = true)")
    check = browser.eval(HEADER_CHECK)
    assert check["count"] > 40
    assert check["broken"] == [] and check["overflow"] == [], check
    # a long id really wraps (between its parts), so the check above saw a wrapped header
    heights = browser.eval(
        "Array.from(document.querySelectorAll('#turn-table th')).map(th => [th.textContent, th.getBoundingClientRect().height])"
    )
    tallest = max(h for _, h in heights)
    assert any("model_feedforward" in text and h == tallest for text, h in heights)
    browser.call(
        "Emulation.setDeviceMetricsOverride",
        width=1400,
        height=1000,
        deviceScaleFactor=1,
        mobile=False,
    )

    # the time/distance switch: the x values become distance driven (40 m/s in the fixture)
    x_time = browser.eval("asreplayPlots.filter(u => u.asreplayGroup === 'time')[0].data[0]")
    browser.eval("document.querySelector('input[name=xmode][value=d]').click()")
    plots = browser.eval(
        "asreplayPlots.filter(u => u.asreplayGroup === 'time').map(u => [u.data[0], u.axes[0].label])"
    )
    assert len(plots) == 4
    for x_dist, label in plots:
        assert label == "distance driven [m]"
        np.testing.assert_allclose(x_dist, 40.0 * np.asarray(x_time), rtol=0, atol=0.011)
    # a turn row zooms on the turn's distance span now
    third = session_turns(run.session).to_pylist()[2]
    browser.eval("document.querySelectorAll('#turn-table tbody tr')[2].click()")
    # the time plots (a switch rebuilds them after the chain-response plots in asreplayPlots)
    lo, hi = browser.eval(
        "(() => { const p = asreplayPlots.filter(u => u.asreplayGroup === 'time');"
        " return [p[1].scales.x.min, p[1].scales.x.max]; })()"
    )
    assert lo < 40 * third["t_entry"] < 40 * third["t_exit"] < hi
    browser.eval("document.querySelector('input[name=xmode][value=t]').click()")
    assert (
        browser.eval("asreplayPlots.filter(u => u.asreplayGroup === 'time')[0].axes[0].label")
        == "t [s]"
    )

    # two cursors: a click places A, a shift-click B; the table gives B − A for every trace
    import json

    payload = json.loads(browser.eval("document.getElementById('asreplay-data').textContent"))
    spec = payload["plots"][1]  # physical pressure
    x = np.asarray(spec["x"])
    # the turn row's click scrolls smoothly to the plots: read their position once it has ended
    browser.eval(
        "new Promise(done => { let y = NaN; const still = () => {"
        " if (window.scrollY === y) done(true); else { y = window.scrollY; setTimeout(still, 150); }"
        " }; still(); })"
    )
    box = browser.eval(
        "(() => { const u = asreplayPlots.filter(u => u.asreplayGroup === 'time')[1];"
        " const r = u.over.getBoundingClientRect();"
        " return [r.left, r.top, r.width, r.height, u.scales.x.min, u.scales.x.max]; })()"
    )
    left, top, width, height, xmin, xmax = box

    def click(t: float, shift: bool) -> None:
        px = left + (t - xmin) / (xmax - xmin) * width
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            browser.call(
                "Input.dispatchMouseEvent", type=kind, x=px, y=top + height / 2,
                button="left" if kind != "mouseMoved" else "none", clickCount=1,
                modifiers=8 if shift else 0,
            )  # fmt: skip

    click(9.0, shift=False)
    click(13.5, shift=True)
    rows = browser.eval(
        "Array.from(document.querySelectorAll('#cursor-table tbody tr'))"
        ".map(r => Array.from(r.cells).map(c => c.textContent))"
    )
    groups: dict[str, dict[str, list[str]]] = {"": {}}
    current = ""
    for r in rows:
        if len(r) == 1:  # a plot's title row
            current = r[0]
            groups[current] = {}
        else:
            groups[current][r[0]] = r[1:]
    assert list(groups)[1:] == [p["title"] for p in payload["plots"]]
    by_label = {**groups[""], **groups[spec["title"]]}
    ta, tb = (float(v) for v in by_label["time [s]"][:2])
    assert abs(ta - 9.0) < 0.05 and abs(tb - 13.5) < 0.05  # within a pixel of the click
    assert float(by_label["time [s]"][2]) == pytest.approx(tb - ta, abs=1.5e-3)
    assert float(by_label["distance driven [m]"][2]) == pytest.approx(40 * (tb - ta), abs=0.15)
    # the downsampled x holds each bucket's first and last time: the readings are those of the
    # sample shown at the cursor's time (the first of equal neighbours, as the page picks it)
    ia, ib = (int(np.flatnonzero(np.abs(x - v) < 6e-4)[0]) for v in (ta, tb))
    for s in spec["series"]:
        a, b, d = by_label[f"{s['label']} [kPa]"]
        assert float(a) == pytest.approx(s["y"][ia], abs=0.006)
        assert float(b) == pytest.approx(s["y"][ib], abs=0.006)
        assert float(d) == pytest.approx(s["y"][ib] - s["y"][ia], abs=0.011)
    # both cursors are drawn in every trace plot (the cursor colours are in the canvases)
    assert _colour_pixels(browser, "plot-acc", (122, 60, 255)) > 20  # B, violet
    browser.eval("document.getElementById('clear-cursors').click()")
    assert browser.eval("document.querySelector('#cursor-readout table')") is None
    shot = browser.screenshot(tmp_path / "layout.png")
    _keep(shot)
    assert browser.errors == []


@pytest.mark.browser
def test_compare_aligns_the_same_corner_by_lap_distance(browser: Browser, tmp_path: Path) -> None:
    """Two laps of the same track, the second 25 % slower: by lap distance the corners coincide."""
    import json

    slow = 1.25
    a = make_run()
    b = make_run(
        duration=30.0 * slow,
        speed=40.0 / slow,
        bumps=[(c * slow, w * slow, p) for c, w, p in OPENING],
    )
    path = write_compare_report([a, b], ["fast", "slow"], tmp_path / "by-distance.html")
    browser.open(path)
    browser.wait_for("window.asreplayReady === true")
    payload = json.loads(browser.eval("document.getElementById('asreplay-data').textContent"))
    data = payload["compare"]["data"]
    assert len(data) == 4  # the four corners matched one to one
    for key, turn in data.items():
        # the chassis pressure is -k·a_y, a closed form of the track position: by lap distance
        # both laps give the same trace; by time from entry they do not
        fast_d, slow_d = (np.array(v, dtype=float) for v in turn["ref_d"]["total"])
        both = np.isfinite(fast_d) & np.isfinite(slow_d)
        assert both.sum() >= 0.9 * both.size, key  # the whole corner in both laps
        peak = np.nanmax(np.abs(fast_d))
        assert np.max(np.abs(fast_d - slow_d)[both]) < 0.02 * peak, key
        fast_t, slow_t = (np.array(v, dtype=float) for v in turn["ref"]["total"])
        both_t = np.isfinite(fast_t) & np.isfinite(slow_t)
        assert np.max(np.abs(fast_t - slow_t)[both_t]) > 0.1 * peak, key
        # the grid spans the corner on the lap: 40 m/s × the bump's time on the first lap
        xd = np.asarray(turn["xd"])
        assert xd[0] < xd[-1] and xd[0] + 20.0 >= 0 and xd[-1] - 20.0 <= 40.0 * 30.0
    # in the page: switching to lap distance redraws with the distance grid
    browser.eval(
        "(() => { const s = document.getElementById('cmp-align'); s.value = 'distance';"
        " s.dispatchEvent(new Event('change')); })()"
    )
    first = next(iter(data.values()))
    x, label = browser.eval(
        "(() => { const u = asreplayPlots.filter(u => u.asreplayGroup === 'aligned')[0];"
        " return [u.data[0], u.axes[0].label]; })()"
    )
    assert label == "lap distance [m]"
    np.testing.assert_allclose(x, first["xd"])
    assert _colour_pixels(browser, "cmp-total", (0, 114, 178)) > 100  # run A drawn
    assert browser.errors == []


def test_compare_two_laps_of_one_run(tmp_path: Path) -> None:
    """`asreplay compare RUN --laps 0,1`: the laps of one run, each corner matched by distance."""
    import json

    from typer.testing import CliRunner

    from replay.cli import _route, app
    from replay.results import write_run
    from reports.html import select_lap

    run = make_run(laps=2)
    run_dir = write_run(run, tmp_path / "run")
    lap1 = select_lap(run, 1)
    t = lap1.session.t
    assert t[0] >= 30.0 and lap1.models.num_rows == lap1.schemes["actual"].num_rows == t.size
    with pytest.raises(InputError, match=r"lap 7 is not in the session; its laps: 0, 1"):
        select_lap(run, 7)

    cli = CliRunner()
    out = tmp_path / "laps.html"
    result = cli.invoke(
        app, _route(["compare", str(run_dir), "--laps", "0,1", "-o", str(out), "--quiet"])
    )
    assert result.exit_code == 0, result.output
    text = out.read_text()
    payload = json.loads(text.split('type="application/json">')[1].split("</script>")[0])
    data = payload["compare"]["data"]
    assert payload["compare"]["runs"] == ["A", "B"] and "lap 0" in text and "lap 1" in text
    assert len(data) == 4  # the four corners of the lap, each on both laps
    for turn in data.values():  # both laps are the same closed form: identical by distance
        a, b = (np.array(v, dtype=float) for v in turn["ref_d"]["total"])
        ok = np.isfinite(a) & np.isfinite(b)
        assert ok.mean() > 0.9
        np.testing.assert_allclose(a[ok], b[ok], atol=0.01)
    # usage errors are exit 2, a lap the session lacks is bad input (3)
    for args, code in (
        (["compare", str(run_dir), str(run_dir), "--laps", "0,1"], 2),
        (["compare", str(run_dir), "--laps", "0"], 2),
        (["compare", str(run_dir), "--laps", "0,x"], 2),
        (["compare", str(run_dir), "--laps", "0,5"], 3),
    ):
        result = cli.invoke(app, _route([*args, "-o", str(tmp_path / "x.html"), "--quiet"]))
        assert result.exit_code == code, (args, result.output)
    assert not (tmp_path / "x.html").exists()
