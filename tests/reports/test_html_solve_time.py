"""The ranking's MPC solve time is readable at any scale (it said "solve p99 0.00 ms" for
the tens of nanoseconds the unbounded closed-form MPC takes per step)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from reports_fixtures import make_run

from reports.html import rank_schemes, run_metrics


def _mpc_reason(scale: float) -> str:
    run = make_run()
    table = run.schemes["model_mpc"]
    solve = table.column("solve_time_s").to_numpy(zero_copy_only=False)
    i = table.schema.get_field_index("solve_time_s")
    run.schemes["model_mpc"] = table.set_column(i, "solve_time_s", pa.array(solve * scale))
    metrics, cfg = run_metrics(run)
    p99 = pc.mean(metrics.filter(pc.equal(metrics["scheme"], "model_mpc"))["solve_p99_s"])
    (row,) = [r for r in rank_schemes(run, metrics, cfg) if r["scheme"] == "model_mpc"]
    return f"{row['reasons']}|{p99.as_py()}"


@pytest.mark.parametrize(("scale", "unit", "factor"), [(1e-5, "ns", 1e9), (1e-2, "µs", 1e6)])
def test_small_solve_times_keep_their_digits(scale: float, unit: str, factor: float) -> None:
    reasons, _, p99 = _mpc_reason(scale).rpartition("|")
    assert "0.00 ms" not in reasons
    shown = reasons.split("solve p99 ")[1].split(",")[0]
    value, shown_unit = shown.split(" ")
    assert shown_unit == unit
    # three significant digits of the scheme's own p99 (rank_schemes: the mean over turns)
    assert float(value) == pytest.approx(
        float(
            np.format_float_positional(
                float(p99) * factor, precision=3, unique=False, fractional=False
            )
        ),
        rel=1e-9,
    )


def test_millisecond_solve_times_stay_in_ms() -> None:
    reasons = _mpc_reason(1.0).rpartition("|")[0]
    assert " ms, " in reasons.split("solve p99 ")[1]
