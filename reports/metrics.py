"""Per-turn metrics of every scheme against the chassis reference (``turns.parquet``)."""

from __future__ import annotations

from dataclasses import dataclass

from replay.params import Validated, param

RANK_METRICS = (
    "rms_err_perceived",
    "peak_err_perceived",
    "rms_err_total",
    "peak_err_total",
)


@dataclass(frozen=True)
class MetricsConfig(Validated):
    """Thresholds of the per-turn metrics and of the nightly regression check."""

    cue_threshold_pa: float = param(
        1000.0,
        "Pa",
        "a signed lateral pressure smaller than this in magnitude counts as no cue "
        "(false and missing cue durations)",
        ge=0,
    )
    onset_rise_pa: float = param(
        1000.0,
        "Pa",
        "bladder onset: the loaded side's pc has risen this much above its value at turn entry",
        gt=0,
    )
    ceiling_tolerance_pa: float = param(
        500.0,
        "Pa",
        "pc within this of the bladder ceiling (bladder.ceiling_pa) counts as at the ceiling",
        ge=0,
    )
    max_lag_s: float = param(
        1.0, "s", "largest lag searched by the cross-correlation against chassis_p_lat", gt=0
    )
    deadline_s: float = param(
        0.005, "s", "MPC solve-time deadline (one control step); longer solves are missed", gt=0
    )
    rank_metric: str = param(
        "rms_err_perceived",
        "",
        "metric (lower is better) that picks the best scheme per turn and ranks the session",
        choices=RANK_METRICS,
    )
    regression_margin: float = param(
        0.10,
        "1",
        "nightly: a metric worse than its trailing median by more than this fraction is a "
        "regression",
        ge=0,
    )
    regression_min_abs_pa: float = param(
        200.0,
        "Pa",
        "nightly: and worse by at least this much in absolute terms (ignores noise on tiny errors)",
        ge=0,
    )
    regression_window: int = param(
        7, "nights", "nightly: trailing nights whose median is the reference", ge=1
    )
