"""Screenshots of every tab of the Rerun recording and of the HTML reports, for docs/screenshots/.

One script regenerates them all (the README links them):

    .venv/bin/python docs/screenshots/make_screenshots.py            # demo session, all tabs
    .venv/bin/python docs/screenshots/make_screenshots.py --run RUN  # an existing run folder

What it needs (Debian): ``apt-get install xvfb mesa-vulkan-drivers`` (a virtual X display and a
software Vulkan driver, for the viewer without a GPU) and ``chromium`` (the reports). Without a
``DISPLAY`` it starts ``Xvfb :99 -screen 0 1920x1080x24 -extension Composite`` itself (Rerun's
32-bit transparent window needs the Composite extension) and stops it at the end.

How: the viewer is the ``rerun`` of rerun-sdk, started with a fixed window size and driven with
``rerun.Viewer``; the recording is streamed to it as ``--open-rerun`` does, then the blueprint
is sent again with each tab active, the time cursor put at the apex of a turn and paused, and
after a wait for the view to draw the screenshot is taken. The reports are
printed by headless chromium. Each PNG is reduced to a 256-colour palette so that it stays a few
hundred kB.
"""

from __future__ import annotations

import argparse
import io
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import rerun as rr  # noqa: E402
from PIL import Image  # noqa: E402

from replay import rerun_log, rerun_plan, rerun_viewer  # noqa: E402
from replay.results import load_run  # noqa: E402

WINDOW = "1920x1080"  # logical points (the 1080p screen of the issue); PNG scaled to MAX_SIDE
MAX_SIDE = 1600
#: How long a tab gets to load its chunks and draw before the screenshot [s]: the viewer loads
#: a recording's chunks as the views ask for them, so a first visit draws from partial data for
#: a moment (docs/screenshots/README.md, "first visit").
SETTLE_S = 8.0


def _retry(call, tries: int = 5):  # type: ignore[no-untyped-def]
    """``call()``, again after a viewer timeout (each call waits 15 s; a busy machine is slow)."""
    for attempt in range(tries):
        try:
            return call()
        except TimeoutError:
            if attempt == tries - 1:
                raise
            time.sleep(2.0)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _save_png(png: bytes, path: Path) -> None:
    img = Image.open(io.BytesIO(png)).convert("RGB")
    img.thumbnail((MAX_SIDE, MAX_SIDE))
    img = img.quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    img.save(path, optimize=True)
    print(f"  {path}: {path.stat().st_size / 1e3:.0f} kB")


def _apex_time(run) -> float | None:
    turns = run.turns
    if turns is None or not turns.num_rows or "t_apex" not in turns.column_names:
        return None
    apexes = sorted(float(v) for v in turns.column("t_apex").to_pylist() if v is not None)
    return apexes[len(apexes) // 2] if apexes else None


def viewer_screenshots(
    run_dir: Path, out: Path, settle_s: float, only: list[str] | None = None
) -> None:
    run = load_run(run_dir)
    plan = rerun_plan.make_plan(run, None)
    port = _free_port()
    viewer = rr.Viewer.spawn(
        port=port,
        hide_welcome_screen=True,
        executable_path=rerun_viewer.rerun_executable(),
        extra_args=["--window-size", WINDOW],
    )
    try:
        # streamed as --open-rerun streams it; then the same stream gets each tab's blueprint
        rec = rerun_log._new_stream(plan)
        rec.connect_grpc(f"rerun+http://127.0.0.1:{port}/proxy")
        rerun_log._emit(rec, plan)
        rec.flush()
        time.sleep(settle_s)
        apex = _apex_time(run)
        tabs = rerun_log.blueprint_views(plan)
        clock = plan.clocks["session"]
        for i, tab in enumerate(rerun_log.TAB_NAMES):
            if tab not in tabs or (only and tab not in only):  # no track, or no lap distance
                continue
            rec.send_blueprint(rerun_log.build_blueprint(plan, active_tab=tab), make_active=True)
            rec.flush()
            time.sleep(1.0)  # the blueprint first, then the time cursor
            if apex is not None and tab == "By lap distance" and clock.distance_mm is not None:
                # the lap-distance timeline, the cursor at the same apex
                k = int(np.clip(np.searchsorted(clock.t_ns, apex * 1e9), 0, clock.t_ns.size - 1))
                mm = int(clock.distance_mm[k])
                _retry(
                    lambda mm=mm: viewer.set_time(
                        rerun_log.DISTANCE, sequence=mm, play_state="paused"
                    )
                )
            elif apex is not None:
                _retry(lambda: viewer.set_time(rerun_log.TIME, duration=apex, play_state="paused"))
            time.sleep(settle_s)
            slug = tab.lower().replace(" ", "-")
            _save_png(_retry(viewer.take_screenshot), out / f"rerun-{i + 1:02d}-{slug}.png")
        rec.disconnect()
    finally:
        viewer.quit()


def _page_shot(browser, html: Path, out: Path, setup: str, anchor: str) -> None:  # type: ignore[no-untyped-def]
    """Open ``html``, run the JS ``setup``, scroll to ``anchor`` and save the viewport."""
    import base64

    browser.open(html)
    browser.wait_for("window.asreplayReady === true")
    browser.call(
        "Emulation.setDeviceMetricsOverride", width=1400, height=1500, deviceScaleFactor=1,
        mobile=False,
    )  # fmt: skip
    time.sleep(0.5)
    if setup:
        browser.eval(setup)
    browser.eval(f"document.querySelector({anchor!r}).scrollIntoView()")
    time.sleep(0.5)
    png = base64.b64decode(browser.call("Page.captureScreenshot", format="png")["data"])
    _save_png(png, out)


def report_screenshots(run_dir: Path, session: Path | None, work: Path, out: Path) -> None:
    """The session report (top, and the traces with two cursors) and a compare report."""
    sys.path.insert(0, str(ROOT / "tests" / "reports"))
    from browser import Browser, find_chromium  # the test suite's DevTools driver

    from reports.html import write_compare_report, write_session_report

    chromium = find_chromium()
    if chromium is None:
        print("chromium not found (apt-get install chromium): no report screenshots")
        return
    run = load_run(run_dir)
    html = write_session_report(run, work / "report.html")
    other = None
    if session is not None:  # the same session with the MPC handing p0 itself to the bladder
        from replay.config import load_config
        from replay.pipeline import run_session

        tuned = work / "tuned.toml"
        tuned.write_text('[model_mpc]\nbladder_input = "command"\n')
        run_session(session, work / "tuned", load_config(tuned))
        other = load_run(work / "tuned")
    compare = write_compare_report(
        [run, other or run], ["default", "mpc command" if other else "again"], work / "cmp.html"
    )
    apex = _apex_time(run) or 1.0
    with Browser(chromium) as b:
        _page_shot(b, html, out / "report-session.png", "", "h2")
        _page_shot(
            b,
            html,
            out / "report-traces.png",
            f"asreplayCursor('A', {apex - 1.5}); asreplayCursor('B', {apex});",
            "#plots",
        )
        _page_shot(
            b,
            compare,
            out / "report-compare.png",
            "(() => { const s = document.getElementById('cmp-align'); s.value = 'distance';"
            " s.dispatchEvent(new Event('change')); const m = document.getElementById("
            "'cmp-scheme'); m.value = 'model_mpc'; m.dispatchEvent(new Event('change')); })()",
            "#aligned",
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="a run folder (default: run the demo session)")
    ap.add_argument("--out", type=Path, default=HERE, help="where the PNGs go")
    ap.add_argument("--settle", type=float, default=SETTLE_S, help="seconds per tab to draw")
    ap.add_argument("--skip-viewer", action="store_true")
    ap.add_argument("--tab", action="append", help="only this viewer tab (repeatable)")
    ap.add_argument("--skip-report", action="store_true")
    args = ap.parse_args(argv)
    xvfb = None
    if not os.environ.get("DISPLAY"):
        xvfb = subprocess.Popen(
            ["Xvfb", ":99", "-screen", "0", "1920x1080x24", "-extension", "Composite"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.environ["DISPLAY"] = ":99"
        time.sleep(1.0)
    os.environ["CI"] = "1"  # no viewer analytics
    try:
        with tempfile.TemporaryDirectory(prefix="asreplay-shots-") as tmp:
            work = Path(tmp)
            run_dir = args.run
            session = None
            if run_dir is None:
                from replay.pipeline import run_demo

                run_demo(work / "demo")
                run_dir = work / "demo" / "results"
            meta_input = (load_run(run_dir).run_info.get("input") or {}).get("path")
            if meta_input and Path(meta_input).is_file():
                session = Path(meta_input)
            args.out.mkdir(parents=True, exist_ok=True)
            if not args.skip_viewer:
                viewer_screenshots(run_dir, args.out, args.settle, args.tab)
            if not args.skip_report:
                report_screenshots(run_dir, session, work, args.out)
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(5)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
