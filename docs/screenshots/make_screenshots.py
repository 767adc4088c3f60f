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
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

import rerun as rr  # noqa: E402
from PIL import Image  # noqa: E402

from replay import rerun_log  # noqa: E402
from replay.results import load_run  # noqa: E402

WINDOW = "1600x900"  # logical points; the PNG is scaled to at most MAX_SIDE pixels
MAX_SIDE = 1600
#: How long a tab gets to load its chunks and draw before the screenshot [s]: the viewer loads
#: a recording's chunks as the views ask for them, so a first visit draws from partial data for
#: a moment (docs/screenshots/README.md, "first visit").
SETTLE_S = 8.0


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


def viewer_screenshots(run_dir: Path, out: Path, settle_s: float) -> None:
    run = load_run(run_dir)
    plan = rerun_log._plan(run, None, rerun_log.MAX_FULL_RATE_S)
    port = _free_port()
    viewer = rr.Viewer.spawn(
        port=port,
        hide_welcome_screen=True,
        executable_path=rerun_log._rerun_executable(),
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
        for i, tab in enumerate(rerun_log.TAB_NAMES):
            if tab == "Track" and not plan.has_track:
                continue
            rec.send_blueprint(rerun_log.build_blueprint(plan, active_tab=tab), make_active=True)
            rec.flush()
            if apex is not None:
                viewer.set_time(rerun_log.TIME, duration=apex, play_state="paused")
            time.sleep(settle_s)
            slug = tab.lower().replace(" ", "-")
            _save_png(viewer.take_screenshot(), out / f"rerun-{i + 1:02d}-{slug}.png")
        rec.disconnect()
    finally:
        viewer.quit()


def report_screenshots(run_dir: Path, work: Path, out: Path) -> None:
    from reports.html import write_session_report

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("chromium not found (apt-get install chromium): no report screenshots")
        return
    html = write_session_report(load_run(run_dir), work / "report.html")
    png = work / "report.png"
    subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1400,2600",
            f"--screenshot={png}",
            "--virtual-time-budget=8000",
            html.as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=180,
    )
    _save_png(png.read_bytes(), out / "report-session.png")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="a run folder (default: run the demo session)")
    ap.add_argument("--out", type=Path, default=HERE, help="where the PNGs go")
    ap.add_argument("--settle", type=float, default=SETTLE_S, help="seconds per tab to draw")
    ap.add_argument("--skip-viewer", action="store_true")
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
            if run_dir is None:
                from replay.pipeline import run_demo

                run_demo(work / "demo")
                run_dir = work / "demo" / "results"
            args.out.mkdir(parents=True, exist_ok=True)
            if not args.skip_viewer:
                viewer_screenshots(run_dir, args.out, args.settle)
            if not args.skip_report:
                report_screenshots(run_dir, work, args.out)
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(5)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
