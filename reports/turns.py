"""Segment a session into turns from the chassis lateral acceleration.

A turn is a stretch where the low-passed chassis lateral acceleration ``|a_y|`` stays above the
exit threshold and somewhere reaches the enter threshold (a hysteresis comparator run forward,
with the entry moved back to where ``|a_y|`` rose above the exit level, so entry and exit are
measured at the same level). Segments shorter than the minimum duration are dropped;
same-direction segments separated by a short dip merge into one turn (a double-apex corner).
Opposite-direction segments back to back form a chicane: they stay **two turns** (each with its
own direction) linked by the same ``complex`` id, and so do same-direction corners linked by a
short straight (Jacques → Gilles at Calabogie), which are *not* merged when the car straightens
between them.

Sign convention (ISO 8855, y left): a left turn has a positive chassis ``a_y``.

When the session has lap distance, each turn's apex is located on the lap; apexes of the same
direction within ``match_tolerance_m`` of each other on different laps are the same corner and
get the same ``turn_id`` (numbered by position on the lap), so a corner keeps its id across laps
and across sessions of the same track. Without distance, turns are numbered in order within each
lap (or over the whole session without a lap column).
"""

from __future__ import annotations

from dataclasses import dataclass

from replay.params import Validated, param


@dataclass(frozen=True)
class TurnConfig(Validated):
    """Thresholds of the turn detector (every default documented here and in the report)."""

    lowpass_hz: float = param(
        1.0,
        "Hz",
        "cut-off of the Butterworth low-pass applied to chassis a_y before detection "
        "(applied forward and backward: zero phase, effective order doubled)",
        gt=0,
        le=50,
    )
    lowpass_order: int = param(2, "1", "order of the Butterworth low-pass (per pass)", ge=1, le=8)
    enter_ay: float = param(2.0, "m/s^2", "|a_y| a turn must reach (about 0.2 g)", gt=0)
    exit_ay: float = param(
        1.0,
        "m/s^2",
        "|a_y| below which a turn ends; entry and exit are measured at this level "
        "(hysteresis: must not exceed enter_ay)",
        gt=0,
    )
    min_duration_s: float = param(
        1.0, "s", "turns shorter than this (entry to exit) are dropped", ge=0
    )
    merge_gap_s: float = param(
        0.5,
        "s",
        "same-direction segments whose dip below exit_ay lasts less than this merge into one "
        "turn (double apex); longer dips leave two linked turns",
        ge=0,
    )
    link_gap_s: float = param(
        2.0,
        "s",
        "turns separated by less than this (exit to next entry) share a complex id; opposite "
        "directions make it a chicane",
        ge=0,
    )
    match_tolerance_m: float = param(
        60.0,
        "m",
        "apexes of the same direction closer than this in lap distance are the same corner "
        "(same turn id across laps)",
        gt=0,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.exit_ay > self.enter_ay:
            from replay.errors import ConfigError

            raise ConfigError(
                f"turns.exit_ay = {self.exit_ay} must not exceed turns.enter_ay = {self.enter_ay} "
                "[m/s^2] (hysteresis: a turn ends at a lower level than it starts)"
            )
