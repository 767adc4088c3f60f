"""A report must say up front when the session is not what the simulator recorded.

A vehicle-only log has its platform simulated by the built-in washout; a damaged log was read
only as far as it goes; gaps were bridged. Each changes what the numbers mean, so the report's
summary says so in words, not only as a ``platform_simulated: true`` row further down.
"""

from __future__ import annotations

import re
from pathlib import Path

from reports_fixtures import make_run

from reports.html import write_compare_report, write_session_report

RECOVERY = "recovering: s.mcap: record at byte 1871164 (opcode 0x06) is truncated"


def _summary(text: str) -> str:
    m = re.search(r"<section><h2>Summary</h2>(.*?)</section>", text, flags=re.S)
    assert m is not None
    return m.group(1)


def test_simulated_platform_and_import_warnings_lead_the_summary(tmp_path: Path) -> None:
    run = make_run()
    run.session.metadata.update(
        platform_simulated=True,
        warnings=[
            "s.mcap: no platform (cueing_*) channels: the platform is simulated by the "
            "built-in washout motion cueing (metadata platform_simulated = true)",
            RECOVERY,
        ],
    )
    summary = _summary(write_session_report(run, tmp_path / "r.html").read_text())
    assert "platform motion was simulated" in summary
    assert "recovering: s.mcap: record at byte 1871164" in summary
    # the platform note is said once, in plain words, not repeated from the warnings list
    assert summary.count("simulated") == 1


def test_bridged_gaps_are_said(tmp_path: Path) -> None:
    run = make_run()
    gap = {"duration_s": 0.41, "start_s": 0.895, "end_s": 1.305, "sample": 179}
    run.session.metadata["gaps"] = [
        {**gap, "channel": c, "source": c} for c in ("chassis_ax", "chassis_ay")
    ]
    summary = _summary(write_session_report(run, tmp_path / "r.html").read_text())
    assert "1 gap(s) in the log were bridged by interpolation (2 channel gap(s) in all)" in summary
    assert "chassis_ax 0.410 s from t = 0.895 s" in summary


def test_a_clean_session_has_no_caveats(tmp_path: Path) -> None:
    summary = _summary(write_session_report(make_run(), tmp_path / "r.html").read_text())
    assert 'class="caveats"' not in summary


def test_compare_names_the_run_whose_platform_was_simulated(tmp_path: Path) -> None:
    a, b = make_run(), make_run(seed=1)
    b.session.metadata["platform_simulated"] = True
    text = write_compare_report([a, b], ["rig", "desk"], tmp_path / "c.html").read_text()
    summary = _summary(text)
    assert "desk: the log has no platform channels: the platform motion was simulated" in summary
    assert "rig:" not in summary


def _what_was_run(text: str) -> str:
    m = re.search(r'<section id="what"><h2>What was run</h2>(.*?)</section>', text, flags=re.S)
    assert m is not None
    return m.group(1)


def test_what_was_run_says_how_the_session_was_imported(tmp_path: Path) -> None:
    """Resampling by source rate, the platform in words, no empty rows for a CSV."""
    run = make_run()
    run.session.metadata.update(
        format="csv",
        platform_simulated=False,
        time_source="log_time",  # an importer default: meaningless for a CSV, not shown
        gaps=[],
        resampling={
            "rate_hz": 1000.0,
            "method": "linear interpolation",
            "channels": {
                "chassis_ay": {"source_rate_hz": 500.0},
                "chassis_ax": {"source_rate_hz": 500.0},
                "cueing_ay": {"source_rate_hz": 1000.0},
            },
        },
    )
    what = _what_was_run(write_session_report(run, tmp_path / "r.html").read_text())
    assert "onto 1000 Hz from 1 channel(s) at 1000 Hz, 2 channel(s) at 500 Hz" in what
    assert "recorded in the log" in what
    assert "MCAP time source" not in what
    assert re.search(r"gaps</t[dh]>\s*<td[^>]*>none<", what), what
