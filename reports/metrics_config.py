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
    conflict_threshold_pa: float = param(
        1000.0,
        "Pa",
        "platform-seat conflict: both the seat's p0_delivered and the platform's p'_cu at least "
        "this large in magnitude (smaller is no cue, like cue_threshold_pa)",
        ge=0,
    )
    conflict_rate_pa_s: float = param(
        2000.0,
        "Pa/s",
        "platform-seat conflict: one magnitude rising and the other washing out at least this "
        "fast (a cue_threshold_pa change within half a second)",
        gt=0,
    )
    conflict_rate_window_s: float = param(
        0.5,
        "s",
        "platform-seat conflict: window of the centred difference giving the rates (a trend "
        "shorter than this, e.g. the trunk breaking away from friction, is not a washout)",
        gt=0,
    )
    conflict_min_duration_s: float = param(
        0.1,
        "s",
        "platform-seat conflict: shorter conflicts are dropped (tactile and vestibular onsets "
        "take about this long)",
        ge=0,
    )
    response_segment_s: float = param(
        10.0,
        "s",
        "chain response: Welch segment (frequency resolution 1/segment; shortened to average at "
        "least five segments)",
        gt=0,
    )
    response_coherence_min: float = param(
        0.6,
        "1",
        "chain response: a frequency is identified where the coherence reaches this (the "
        "flight-test system-identification level: gain error below about 20 %)",
        gt=0,
        le=1,
    )
    response_excitation_db: float = param(
        30.0,
        "dB",
        "chain response: and where the input PSD is within this of its peak (coherence alone "
        "reports noise where nothing is excited)",
        gt=0,
    )
    response_max_hz: float = param(
        10.0, "Hz", "chain response: highest frequency reported (the haptic low-pass)", gt=0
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
    "conflict_s": (
        "s",
        "platform-seat conflict: time the seat's p0_delivered and the platform's p'_cu (or their "
        "perceived forms) push opposite ways, or one rises while the other washes out, both "
        "above conflict_threshold_pa (reports/README.md)",
    ),
    "conflict_peak_pa": (
        "Pa",
        "largest min(|seat|, |platform|) while in conflict: the pressure spent against each other",
    ),
    "at_ceiling_left_s": ("s", "left trunk bladder (2) within ceiling_tolerance_pa of the ceiling"),
    "at_ceiling_right_s": (
        "s",
        "right trunk bladder (5) within ceiling_tolerance_pa of the ceiling",
    ),
    "headroom_left_pa": ("Pa", "smallest margin of the left trunk pc to the ceiling"),
    "headroom_right_pa": ("Pa", "smallest margin of the right trunk pc to the ceiling"),
    "floor_margin_left_pa": (
        "Pa",
        "smallest margin of the left trunk pc above the valve floor (0)",
    ),
    "floor_margin_right_pa": (
        "Pa",
        "smallest margin of the right trunk pc above the valve floor (0)",
    ),
    "cut_peak_left_pa": ("Pa", "largest part of the left trunk demand the valve limits cut"),
    "cut_peak_right_pa": ("Pa", "largest part of the right trunk demand the valve limits cut"),
    "cut_left_pa_s": ("Pa·s", "left trunk demand cut by the valve limits, integrated over time"),
    "cut_right_pa_s": ("Pa·s", "right trunk demand cut by the valve limits, integrated over time"),
    "solve_p99_s": ("s", "model_mpc: 99th percentile of the QP solve times in the turn"),
    "missed_deadlines": ("1", "model_mpc: QP solves longer than deadline_s in the turn"),
}

_NOT_METRICS = ("scheme", "n_samples")
