"""run.json is strict JSON: any JSON parser (a browser's JSON.parse, Go, a Foxglove panel)
reads it. Python's json writes ``NaN`` for "not applicable" (e.g. the solve times of a scheme
without a solver), which only Python and a few lenient parsers accept; those are ``null``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa

from importers.schema import REQUIRED, make_session
from replay.results import RunResults, load_run, write_run


def _reject(name: str) -> None:
    raise ValueError(f"not strict JSON: {name}")


def test_run_json_has_no_nan_or_infinity(tmp_path: Path) -> None:
    t = np.arange(11) / 1000.0
    session = make_session({"t": t, **{c: np.zeros_like(t) for c in REQUIRED}}, {"source": "x"})
    info = {
        "summary": {"actual": {"solve_time": {"count": 0, "p99_s": math.nan, "max_s": math.nan}}},
        "limits": [1.0, math.inf, -math.inf],
        "ok": 2.5,
    }
    run = RunResults(session=session, models=pa.table({"t": t}), schemes={}, run_info=info)
    out = write_run(run, tmp_path / "run")
    text = (out / "run.json").read_text()
    data = json.loads(text, parse_constant=_reject)  # NaN / Infinity / -Infinity refused
    assert data["summary"]["actual"]["solve_time"] == {"count": 0, "p99_s": None, "max_s": None}
    assert data["limits"] == [1.0, None, None]
    assert data["ok"] == 2.5
    # the run in memory is left as it was
    assert math.isnan(info["summary"]["actual"]["solve_time"]["p99_s"])
    assert load_run(out).run_info["ok"] == 2.5
