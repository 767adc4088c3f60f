"""The VI-grade baseline haptic control of the Active Seat ("actual control", thesis 2.2).

The thesis gives only its shape (chassis accelerations -> low-pass -> saturation -> gain map ->
inner pressure per bladder; the platform is ignored). docs/MODEL.md fixes the rest from a public
offline model of the same seat (VI-grade, 2018):

- inputs are the driver's accelerations in g, ``a_drv = -a/g`` per axis of the chassis world;
- an optional transport delay (0.1 s in that model);
- per axis a first-order Butterworth low-pass, bilinear; the 2018 model's coefficients were
  designed for 5 ms steps at 0.7 Hz (lateral), 4 Hz (longitudinal), 5 Hz (vertical) but ran
  every 1 ms, so at 1 kHz they act as 3.5, 20 and 25 Hz. Here the coefficients are designed at
  ``filter_design_rate_hz`` and applied at every session sample, which reproduces that;
- saturation of the filtered accelerations to +-5 g;
- lateral pairs (trunk 2/5, legs 1/6): ``p_left = offset + k sign(f_y)|f_y|^n``,
  ``p_right = offset - k sign(f_y)|f_y|^n``;
- back pair (3 left, 4 right): ``b = offset + k sign(f_x)|f_x|^n``,
  ``p = b +- b asym (2/pi) atan(f_y/|f_x|)``; seat-pan pair (7, 8) the same with ``f_z``;
  a 0/0 in the atan gives the offset (atan2(0, 0) = 0), never NaN;
- every output saturated to [0, 1.5] bar.

``k`` is the global gain times the pair's gain. Pressures of this model are in bar; the scheme
table is in pascals.

The default configuration is the ``vi-offline-2018`` preset without its 0.1 s delay;
``[actual] preset = "vi-offline-2018"`` selects the preset (delay included).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from importers.schema import Session
from replay.errors import ConfigError
from replay.params import Validated, param
from schemes.models.parameters import BladderParameters
from schemes.spec import SchemeInputs, SchemeOutput, SchemeSpec, SharedStage

__all__ = [
    "ACTUAL",
    "PRESETS",
    "VI_BASELINE",
    "ActualConfig",
    "VIBaseline",
    "actual_preset",
    "butterworth1",
    "run_actual",
    "vi_baseline",
    "vi_outputs",
    "vi_rate_notes",
]

BAR = 1.0e5  # Pa per bar


@dataclass(frozen=True)
class ActualConfig(Validated):
    """Parameters of the VI baseline (docs/MODEL.md "The five control outputs", 1)."""

    preset: str = param(
        "default",
        "",
        "named parameter set the other keys of this table override: default (the "
        "vi-offline-2018 model without its delay) or vi-offline-2018 (the public VI-grade "
        "offline model, 0.1 s delay included)",
        choices=("default", "vi-offline-2018"),
    )
    delay_s: float = param(0.0, "s", "transport delay of the chassis accelerations", ge=0, le=10)
    filter_design_rate_hz: float = param(
        200.0,
        "Hz",
        "sample rate the low-pass coefficients are designed for; they run at every session "
        "sample (the 2018 model: designed for 5 ms, run every 1 ms); 0 = the session rate",
        ge=0,
    )
    cutoff_lat_hz: float = param(0.7, "Hz", "lateral low-pass design cut-off", gt=0)
    cutoff_lon_hz: float = param(4.0, "Hz", "longitudinal low-pass design cut-off", gt=0)
    cutoff_vert_hz: float = param(5.0, "Hz", "vertical low-pass design cut-off", gt=0)
    g: float = param(9.81, "m/s^2", "the g the driver's accelerations are expressed in", gt=0)
    accel_limit_g: float = param(5.0, "g", "saturation of the filtered accelerations", gt=0)
    global_gain: float = param(1.4, "bar", "global gain, multiplies every pair's gain", ge=0)
    trunk_gain: float = param(1.27, "1", "trunk pair (bladders 2/5) gain", ge=0)
    trunk_exponent: float = param(0.8, "1", "trunk pair power-law exponent n", gt=0)
    trunk_offset_bar: float = param(0.0, "bar", "trunk pair offset", ge=0)
    leg_gain: float = param(0.3, "1", "leg pair (bladders 1/6) gain", ge=0)
    leg_exponent: float = param(1.1, "1", "leg pair power-law exponent n", gt=0)
    leg_offset_bar: float = param(0.0, "bar", "leg pair offset", ge=0)
    back_gain: float = param(0.7, "1", "back pair (bladders 3/4) gain on f_x", ge=0)
    back_exponent: float = param(1.1, "1", "back pair power-law exponent n", gt=0)
    back_offset_bar: float = param(0.2, "bar", "back pair offset", ge=0)
    back_asym: float = param(0.1, "1", "back pair left/right asymmetry from atan(f_y/|f_x|)", ge=0)
    seat_gain: float = param(0.0, "1", "seat-pan pair (bladders 7/8) gain on f_z", ge=0)
    seat_exponent: float = param(1.1, "1", "seat-pan pair power-law exponent n", gt=0)
    seat_offset_bar: float = param(0.0, "bar", "seat-pan pair offset", ge=0)
    seat_asym: float = param(0.1, "1", "seat-pan pair left/right asymmetry", ge=0)
    pc_min_bar: float = param(0.0, "bar", "lower saturation of every output", ge=0)
    pc_max_bar: float = param(1.5, "bar", "upper saturation of every output", gt=0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.filter_design_rate_hz > 0:
            for key in ("cutoff_lat_hz", "cutoff_lon_hz", "cutoff_vert_hz"):
                fc = getattr(self, key)
                if fc >= self.filter_design_rate_hz / 2:
                    raise ConfigError(
                        f"{key} = {fc!r} must be below half filter_design_rate_hz = "
                        f"{self.filter_design_rate_hz!r} [Hz]"
                    )
        if self.pc_max_bar <= self.pc_min_bar:
            raise ConfigError(
                f"pc_max_bar = {self.pc_max_bar!r} must be > pc_min_bar = {self.pc_min_bar!r} [bar]"
            )


PRESETS: dict[str, ActualConfig] = {
    "default": ActualConfig(),
    "vi-offline-2018": ActualConfig(preset="vi-offline-2018", delay_s=0.1),
}
"""Named parameter sets of ``[actual]``; the keys of a table override its preset."""


def actual_preset(name: str) -> ActualConfig:
    """The :class:`ActualConfig` of a named preset (``default`` or ``vi-offline-2018``).

    Parameters
    ----------
    name : str
        The preset's name.

    Raises
    ------
    ConfigError
        For another name (the presets listed).
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(
            f"[actual].preset = {name!r} is not one of {', '.join(map(repr, PRESETS))}"
        ) from None


def butterworth1(cutoff_hz: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """First-order Butterworth low-pass, bilinear transform with pre-warping.

    ``H(z) = K (1 + z^-1) / ((1 + K) + (K - 1) z^-1)``, ``K = tan(pi f_c / f_s)``.

    Parameters
    ----------
    cutoff_hz : float
        Cut-off frequency [Hz], below the Nyquist frequency ``rate_hz/2``.
    rate_hz : float
        Sample rate the coefficients are designed for [Hz].

    Returns
    -------
    b, a : arrays
        Numerator and denominator (``a[0] = 1``).
    """
    if not 0 < cutoff_hz < rate_hz / 2:
        raise ConfigError(
            f"[actual] low-pass cut-off {cutoff_hz!r} Hz must be below half the design rate "
            f"{rate_hz!r} Hz"
        )
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    b = np.array([k, k]) / (1.0 + k)
    a = np.array([1.0, (k - 1.0) / (k + 1.0)])
    return b, a


def _delayed(t: np.ndarray, x: np.ndarray, delay_s: float) -> np.ndarray:
    """``x(t - delay)``, 0 before the start (a transport delay from rest).

    A delay that is a whole number of sample steps (0.1 s at 1 kHz) is an exact shift, like a
    fixed-step transport delay; otherwise ``x`` is linearly interpolated.
    """
    if delay_s <= 0:
        return x
    dt = (t[-1] - t[0]) / (len(t) - 1)
    k = delay_s / dt
    if abs(k - round(k)) < 1e-6:
        n = int(round(k))
        out = np.zeros_like(x)
        if n < len(x):
            out[n:] = x[: len(x) - n]
        return out
    return np.interp(t - delay_s, t, x, left=0.0)


def _power(f: np.ndarray, k: float, n: float) -> np.ndarray:
    return k * np.sign(f) * np.abs(f) ** n


def vi_baseline(
    t: np.ndarray,
    ax: np.ndarray,
    ay: np.ndarray,
    az: np.ndarray,
    config: ActualConfig = PRESETS["default"],
) -> dict[str, np.ndarray]:
    """Inner pressures of all eight bladders from the VI baseline, before the bladder ceiling.

    Parameters
    ----------
    t : array
        Time [s], uniform.
    ax, ay, az : arrays
        Chassis (vehicle body) acceleration in the seat frame, gravity excluded [m/s^2].
    config : ActualConfig

    Returns
    -------
    dict
        ``pc_leg_left`` (1), ``pc_trunk_left`` (2), ``pc_back_left`` (3), ``pc_back_right``
        (4), ``pc_trunk_right`` (5), ``pc_leg_right`` (6), ``pc_seat_left`` (7),
        ``pc_seat_right`` (8) [Pa], each saturated to [pc_min_bar, pc_max_bar]; and
        ``trunk_clipped`` (bool): the unsaturated trunk pair asked for more than pc_max_bar;
        ``trunk_demand_left``, ``trunk_demand_right`` [Pa]: the trunk pair before saturation.

    References
    ----------
    Thesis 2.2 (shape); docs/MODEL.md "The five control outputs", 1 (the VI-grade 2018 offline model).
    """
    t = np.asarray(t, dtype=np.float64)
    rate = (len(t) - 1) / (t[-1] - t[0])
    design = config.filter_design_rate_hz or rate
    filtered = []
    for acc, fc in (
        (ax, config.cutoff_lon_hz),
        (ay, config.cutoff_lat_hz),
        (az, config.cutoff_vert_hz),
    ):
        a_drv = -np.asarray(acc, dtype=np.float64) / config.g
        b, a = butterworth1(fc, design)
        f = lfilter(b, a, _delayed(t, a_drv, config.delay_s))
        filtered.append(np.clip(f, -config.accel_limit_g, config.accel_limit_g))
    fx, fy, fz = filtered

    gg = config.global_gain
    trunk = _power(fy, gg * config.trunk_gain, config.trunk_exponent)
    leg = _power(fy, gg * config.leg_gain, config.leg_exponent)
    raw: dict[str, np.ndarray] = {
        "pc_trunk_left": config.trunk_offset_bar + trunk,
        "pc_trunk_right": config.trunk_offset_bar - trunk,
        "pc_leg_left": config.leg_offset_bar + leg,
        "pc_leg_right": config.leg_offset_bar - leg,
    }
    # 2/pi atan(f_y/|f_x|) written as atan2 so that 0/0 gives 0 (the offset), never NaN
    for pair, fv, k, n, off, asym in (
        (
            "back",
            fx,
            config.back_gain,
            config.back_exponent,
            config.back_offset_bar,
            config.back_asym,
        ),
        (
            "seat",
            fz,
            config.seat_gain,
            config.seat_exponent,
            config.seat_offset_bar,
            config.seat_asym,
        ),
    ):
        base = off + _power(fv, gg * k, n)
        skew = base * asym * (2.0 / np.pi) * np.arctan2(fy, np.abs(fv))
        raw[f"pc_{pair}_left"] = base + skew
        raw[f"pc_{pair}_right"] = base - skew

    out = {name: np.clip(v, config.pc_min_bar, config.pc_max_bar) * BAR for name, v in raw.items()}
    # the trunk pair's demand before the limits (the headroom analysis reports the cut)
    out["trunk_demand_left"] = raw["pc_trunk_left"] * BAR
    out["trunk_demand_right"] = raw["pc_trunk_right"] * BAR
    out["trunk_clipped"] = (raw["pc_trunk_left"] > config.pc_max_bar) | (
        raw["pc_trunk_right"] > config.pc_max_bar
    )
    return out


OTHER_BLADDERS = (
    "pc_leg_left",
    "pc_leg_right",
    "pc_back_left",
    "pc_back_right",
    "pc_seat_left",
    "pc_seat_right",
)


@dataclass(frozen=True)
class VIBaseline:
    """The VI baseline of a session: the shared stage ``actual`` and ``actual_enhanced`` read.

    Attributes
    ----------
    pressures : mapping
        Inner pressure of every bladder [Pa] by column name (``pc_trunk_left`` ... as in
        :func:`vi_baseline`), the six other bladders clipped to the bladder ceiling; read-only.
    trunk_clipped : bool array
        The unsaturated trunk pair asked for more than ``pc_max_bar``.
    trunk_demand_left, trunk_demand_right : array
        The trunk pair [Pa] before the ``[pc_min_bar, pc_max_bar]`` saturation: what the
        baseline demanded (the scheme table's ``pc_cut_trunk_*`` is measured from it); read-only.
    trunk_offset_pa : float
        Offset of the trunk pair [Pa] (the lower saturation of ``actual_enhanced``).
    """

    pressures: Mapping[str, np.ndarray]
    trunk_clipped: np.ndarray
    trunk_offset_pa: float
    trunk_demand_left: np.ndarray
    trunk_demand_right: np.ndarray


def vi_outputs(session: Session, config: ActualConfig, bladder: BladderParameters) -> VIBaseline:
    """:func:`vi_baseline` on the session's chassis accelerations, other bladders at the ceiling.

    Parameters
    ----------
    session : Session
        The canonical session (``chassis_ax``, ``chassis_ay``, ``chassis_az`` are used).
    config : ActualConfig
        The ``[actual]`` table.
    bladder : BladderParameters
        Its ``ceiling_pa`` [Pa] clips the six bladders that have no evaluation.

    Returns
    -------
    VIBaseline
        Read-only arrays: computed once per run and shared by two schemes, maybe on two threads.
    """
    out = vi_baseline(
        session.t,
        session.column("chassis_ax"),
        session.column("chassis_ay"),
        session.column("chassis_az"),
        config,
    )
    ceiling_pa = bladder.ceiling_pa
    if ceiling_pa < config.pc_max_bar * BAR:
        for name in OTHER_BLADDERS:
            out[name] = np.minimum(out[name], ceiling_pa)
    for arr in out.values():
        arr.flags.writeable = False
    clipped = out.pop("trunk_clipped")
    demand_left = out.pop("trunk_demand_left")
    demand_right = out.pop("trunk_demand_right")
    return VIBaseline(
        pressures=out,
        trunk_clipped=clipped,
        trunk_offset_pa=config.trunk_offset_bar * BAR,
        trunk_demand_left=demand_left,
        trunk_demand_right=demand_right,
    )


def vi_rate_notes(rate_hz: float, config: ActualConfig) -> list[str]:
    """What the VI baseline's filters do when the session is not at 1 kHz (for run.json).

    Its coefficients are designed at ``filter_design_rate_hz`` and applied at every sample (as
    the 2018 model ran them every 1 ms), so the physical cut-offs scale with the session rate.

    Parameters
    ----------
    rate_hz : float
        The session's sample rate [Hz].
    config : ActualConfig
        The ``[actual]`` table.

    Returns
    -------
    list of str
        One note, or none at 1 kHz or with ``filter_design_rate_hz = 0``.
    """
    rate = float(rate_hz)
    if config.filter_design_rate_hz <= 0 or abs(rate - 1000.0) <= 1e-6 * rate:
        return []
    scale = rate / config.filter_design_rate_hz
    return [
        f"the VI baseline's low-pass filters are designed at {config.filter_design_rate_hz:g} Hz "
        f"and run at every sample: at this session's {rate:g} Hz they act as "
        f"{config.cutoff_lat_hz * scale:.3g}/{config.cutoff_lon_hz * scale:.3g}/"
        f"{config.cutoff_vert_hz * scale:.3g} Hz (lateral/longitudinal/vertical), not the 2018 "
        "model's 3.5/20/25 Hz at 1 kHz; set [session] rate_hz = 1000 to reproduce it, or "
        "[actual] filter_design_rate_hz = 0 to design at the session rate"
    ]


VI_BASELINE = SharedStage(
    name="vi_baseline",
    table="actual",
    params=ActualConfig,
    compute=vi_outputs,
    notes=vi_rate_notes,
)
"""The VI baseline as a shared stage: computed once, read by ``actual`` and ``actual_enhanced``."""


def run_actual(inputs: SchemeInputs, params: ActualConfig) -> SchemeOutput:
    """Scheme ``actual``: the VI baseline on all eight bladders.

    Parameters
    ----------
    inputs : SchemeInputs
        ``inputs.shared["vi_baseline"]`` (:class:`VIBaseline`) is used; the platform is ignored.
    params : ActualConfig
        The ``[actual]`` table (already applied by the shared stage).

    Returns
    -------
    SchemeOutput
        ``p0`` None (the baseline has no contact pressure), the six other bladders [Pa] as
        extra columns, the trunk pair's demand before the VI saturation.
    """
    vi: VIBaseline = inputs.shared[VI_BASELINE.name]
    return SchemeOutput(
        pc_left=vi.pressures["pc_trunk_left"],
        pc_right=vi.pressures["pc_trunk_right"],
        pc_clipped=vi.trunk_clipped,
        extra={name: vi.pressures[name] for name in OTHER_BLADDERS},
        pc_demand_left=vi.trunk_demand_left,
        pc_demand_right=vi.trunk_demand_right,
    )


ACTUAL = SchemeSpec(
    id="actual",
    params=ActualConfig,
    run=run_actual,
    doc="VI baseline (2.2)",
    stages=(VI_BASELINE,),
    preset=actual_preset,
)
"""Declaration of the scheme ``actual``."""
