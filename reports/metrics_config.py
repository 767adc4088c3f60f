"""The per-turn metric columns of ``turns.parquet`` and their thresholds (``[metrics]``).

Declarations only, so that the run configuration can hold :class:`MetricsConfig` without
importing the metric computation (``reports.metrics``), which reads run results.
"""

from __future__ import annotations

from dataclasses import dataclass

from replay.errors import ConfigError
from replay.params import Validated, param

__all__ = ["BASELINE", "COLUMNS", "RANK_METRICS", "MetricsConfig"]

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
    regression_min_abs_s: float = param(
        0.05,
        "s",
        "nightly: the absolute floor for metrics in seconds (cue durations, onset delay)",
        ge=0,
    )
    regression_window: int = param(
        7, "nights", "nightly: trailing nights whose median is the reference", ge=1
    )
    regression_metrics: tuple[str, ...] = param(
        ("rms_err_perceived", "rms_err_total", "false_cue_s", "missing_cue_s"),
        "",
        "nightly: metrics (lower is better) checked for regressions, per scheme and turn",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        unknown = [m for m in self.regression_metrics if m not in COLUMNS or m in _NOT_METRICS]
        if unknown:
            raise ConfigError(
                f"metrics.regression_metrics: unknown metric(s) {', '.join(map(repr, unknown))}; "
                f"known: {', '.join(k for k in COLUMNS if k not in _NOT_METRICS)}"
            )


BASELINE = "platform_only"
"""Pseudo-scheme id of the passive seat: only the platform moves the driver."""

# name -> (unit, meaning) of every metric column of turns.parquet; rendered into the reports
COLUMNS: dict[str, tuple[str, str]] = {
    "scheme": ("", f"scheme id, or {BASELINE!r}: the passive seat (platform motion alone)"),
    "n_samples": ("1", "samples in the turn window [t_entry, t_exit]"),
    "rms_err_perceived": (
        "Pa",
        "RMS of y_perceived - chassis_p_lat_perceived: the perceived (tactile high-passed) "
        "pressure error",
    ),
    "peak_err_perceived": ("Pa", "largest |y_perceived - chassis_p_lat_perceived|"),
    "rms_err_total": ("Pa", "RMS of y_total - chassis_p_lat: the physical pressure error"),
    "peak_err_total": ("Pa", "largest |y_total - chassis_p_lat|"),
    "corr_total": ("1", "Pearson correlation of y_total with chassis_p_lat (zero lag)"),
    "lag_s": (
        "s",
        "lag of y_total behind chassis_p_lat at the peak of the normalised cross-correlation "
        "within ±max_lag_s (positive: the seat is late), parabolic sub-sample interpolation",
    ),
    "corr_at_lag": ("1", "the normalised cross-correlation at lag_s"),
    "onset_delay_s": (
        "s",
        "time from turn entry until the loaded side's pc (left bladder when chassis_p_lat > 0 "
        "at the apex) has risen onset_rise_pa above its value at entry; NaN if it never does",
    ),
    "false_cue_s": (
        "s",
        "time where |y_total| >= cue_threshold_pa and the chassis has no cue or one of the "
        "other sign",
    ),
    "missing_cue_s": (
        "s",
        "time where |chassis_p_lat| >= cue_threshold_pa and |y_total| < cue_threshold_pa",
    ),
    "pc_peak_pa": ("Pa", "largest trunk bladder inner pressure pc (left or right)"),
    "ceiling_s": ("s", "time with a trunk pc within ceiling_tolerance_pa of the ceiling"),
    "clipped_s": ("s", "time the scheme asked for more than the ceiling (pc_clipped)"),
    "invalid_s": ("s", "time the bladder model was outside its valid range (not bladder_valid)"),
    "valve_tv_pa": ("Pa", "valve activity: total variation sum |Δpc| of both trunk bladders"),
    "solve_p99_s": ("s", "model_mpc: 99th percentile of the QP solve times in the turn"),
    "missed_deadlines": ("1", "model_mpc: QP solves longer than deadline_s in the turn"),
}

_NOT_METRICS = ("scheme", "n_samples")
