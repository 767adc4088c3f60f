"""The plausibility gate between import and the schemes: a log that imports cleanly can still
hold numbers no car or motion platform produces, and the schemes would rank them with
confidence. Every check here has a physical reason, a named limit and a likely fix.

:data:`CHECKS` is the table (name -> :class:`Check`); :func:`check_session` runs every check
on an imported :class:`~importers.schema.Session` (its columns and the per-channel metadata
the importer recorded: file units, raw sample counts and rates, quaternion norms). A failed
check raises :class:`~replay.errors.ImplausibleSessionError` (exit 3) naming the channel, the
statistic, the limit and the fix; a check relaxed by name (``--accept CHECK``, ``[session]
accept``, a mapping's ``accept``) or a borderline value becomes a warning stored in the session
metadata (``plausibility``, ``warnings``), which travels into run.json and the reports.
Nothing is relaxed by default.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from importers import units as U
from importers.schema import Session
from replay.errors import ConfigError, ImplausibleSessionError, SessionError

G0 = U.G0

#: window of the "sustained" statistics [s]: kerb strikes and sensor spikes last a few
#: milliseconds and are physical; a mean over 0.2 s is what the body and the seat respond to
SUSTAINED_S = 0.2

# -- limits (refuse, warn) ------------------------------------------------------------------
#: |session-mean acceleration| [m/s^2] over the axes where a mean of one g is impossible: a
#: vehicle stays on the road, so its mean vertical acceleration is ~0 (the longitudinal and
#: lateral means are left out: hard braking for a short session and sustained cornering are
#: real); a platform stays in its workspace, so all three of its means are ~0 (the norm of
#: the three is judged). One g there is gravity left in the "gravity excluded" acceleration.
GRAVITY_LIMIT = (0.5 * G0, 0.2 * G0)
#: sustained |a| per axis [m/s^2]: racing cars brake and corner at up to ~6 g (F1), road cars
#: at ~1.5 g; motion platforms for driving simulators reach 1-2 g
ACCEL_LIMIT = {"chassis": (6.0 * G0, 4.0 * G0), "cueing": (3.0 * G0, 2.0 * G0)}
#: |roll|, |pitch| [rad]: body roll and pitch of a car stay within ~10 deg and the steepest
#: road grade is ~20 deg; simulator hexapods tilt at most ~25-30 deg
ANGLE_LIMIT = (math.radians(30.0), math.radians(20.0))
#: sustained |d roll/dt|, |d pitch/dt| [rad/s]: a car body rolls at tens of deg/s, a platform
#: tilts at < 60 deg/s; yaw rate [rad/s]: a spinning car reaches ~1 rev/s
ROLL_RATE_LIMIT = (math.radians(180.0), math.radians(90.0))
YAW_RATE_LIMIT = (math.radians(720.0), math.radians(360.0))
#: | ||q|| - 1 |: a rotation quaternion is unit by definition; recorders keep it within float
#: round-off. Far from 1 the fields are not a quaternion (or the IMU sends none: all zeros)
QUAT_NORM_LIMIT = (0.1, 0.01)
#: session duration [s] and raw samples per channel: the models start at rest and the valve
#: lag (tau = 0.1 s) needs five time constants to settle; warned below 5 s, where a turn or two
#: at most fits and the tactile adaptation (tau_hp = 21 s) is far from steady state
MIN_DURATION_S = (0.5, 5.0)
MIN_SAMPLES = 100
#: relative difference of a rate the file declares and the rate its time stamps show
RATE_LIMIT = (0.05, 0.01)

WORLDS = ("chassis", "cueing")


@dataclass(frozen=True)
class Check:
    """One plausibility check: what it measures, its limits, why, and the usual fix."""

    name: str
    statistic: str
    limit: str
    reason: str
    fix: str


CHECKS: dict[str, Check] = {
    c.name: c
    for c in (
        Check(
            "gravity",
            "|mean chassis_az|; norm of the mean (cueing_ax, cueing_ay, cueing_az)",
            f"refused above {GRAVITY_LIMIT[0] / G0:g} g, warned above {GRAVITY_LIMIT[1] / G0:g} g",
            "a car stays on the road (mean vertical acceleration ~0) and a platform in its "
            "workspace (every mean ~0); one g there is gravity left in an acceleration the "
            "schema says excludes it (an accelerometer's specific force)",
            'looks like gravity is included: add remove_gravity = "orientation" (quaternion '
            "field) to the mapping's acceleration channels, or offset = -9.80665 on the axis "
            "that holds it",
        ),
        Check(
            "acceleration_range",
            f"largest |a| per axis, mean over {SUSTAINED_S:g} s",
            f"chassis {ACCEL_LIMIT['chassis'][0] / G0:g} g, cueing "
            f"{ACCEL_LIMIT['cueing'][0] / G0:g} g (warned at {ACCEL_LIMIT['chassis'][1] / G0:g} g "
            f"and {ACCEL_LIMIT['cueing'][1] / G0:g} g)",
            "racing cars brake and corner at up to ~6 g, motion platforms reach 1-2 g; more, "
            "sustained, is a unit or scale error (g read as m/s^2 is 9.8 times too much)",
            "check the unit of the channel (unit = ...) and scale in the mapping",
        ),
        Check(
            "angle_range",
            "largest |roll|, |pitch|",
            f"{math.degrees(ANGLE_LIMIT[0]):g} deg (warned at {math.degrees(ANGLE_LIMIT[1]):g} deg)",
            "car bodies roll and pitch by ~10 deg, the steepest roads are ~20 deg, simulator "
            "hexapods tilt at most ~30 deg; more is degrees read as radians or an unwrapped angle",
            'check the unit of the channel (unit = "deg" or "rad") in the mapping',
        ),
        Check(
            "angular_rate_range",
            f"largest |d roll/dt|, |d pitch/dt| and |yaw rate|, mean over {SUSTAINED_S:g} s",
            f"roll/pitch {math.degrees(ROLL_RATE_LIMIT[0]):g} deg/s, yaw "
            f"{math.degrees(YAW_RATE_LIMIT[0]):g} deg/s",
            "a car body rolls at tens of deg/s, a platform tilts at < 60 deg/s, a spinning car "
            "yaws at ~1 rev/s; faster is a unit error or a wrapping angle",
            "check the channel's unit (deg vs rad, deg/s vs rad/s) in the mapping",
        ),
        Check(
            "unit_mismatch",
            "the unit the file stores for a channel against the unit the mapping applies",
            "any difference in dimension or factor",
            "a file that says 'h' or 'g' beside a channel a mapping reads as m/s^2 is scaled "
            "wrongly by that mapping, silently",
            "correct (or drop) the unit in the mapping; the file's unit is used by the presets",
        ),
        Check(
            "quaternion_norm",
            "largest | ||q|| - 1 | of a quaternion a roll, pitch or gravity is derived from",
            f"refused above {QUAT_NORM_LIMIT[0]:g}, warned above {QUAT_NORM_LIMIT[1]:g}",
            "a rotation quaternion has unit norm; far from 1 the four fields are not a "
            "quaternion (wrong fields, scaled) or the sensor sends none (all zeros)",
            "map roll and pitch from another source (an angle channel, or derive = "
            '"integrate" from a rate), or point field = at the real quaternion',
        ),
        Check(
            "too_short",
            "session duration and raw samples of each mapped channel",
            f"refused below {MIN_DURATION_S[0]:g} s or {MIN_SAMPLES} samples, warned below "
            f"{MIN_DURATION_S[1]:g} s",
            "the models start at rest: the valve lag (0.1 s) needs five time constants to "
            "settle, a turn lasts a second or more, the tactile adaptation 21 s",
            "import a longer recording (or check the time unit: ms read as s shortens it 1000x)",
        ),
        Check(
            "declared_rate",
            "a sample rate the file declares against the rate of its time stamps",
            f"refused above {RATE_LIMIT[0]:.0%} difference, warned above {RATE_LIMIT[1]:.0%}",
            "a recorder that declares 500 Hz and stamps at 50 Hz has dropped samples, or the "
            "time stamps are in another unit",
            "check the time unit and the recorder; --time-source header for MCAP log times",
        ),
    )
}


@dataclass(frozen=True)
class Finding:
    """One check that tripped (or came close) on one channel."""

    check: str
    channel: str
    statistic: str
    value: float
    limit: float
    unit: str
    level: Literal["refuse", "warn"]
    detail: str = ""

    def text(self) -> str:
        value = _fmt(self.value, self.unit)
        limit = _fmt(self.limit, self.unit)
        cmp = "beyond" if self.level == "refuse" else "near"
        extra = f"; {self.detail}" if self.detail else ""
        return (
            f"plausibility check {self.check!r}: {self.channel}: {self.statistic} = {value}, "
            f"{cmp} the limit {limit}{extra}"
        )


def _fmt(x: float, unit: str) -> str:
    if unit == "m/s^2":
        return f"{x:.4g} m/s^2 ({x / G0:.3g} g)"
    if unit == "rad":
        return f"{math.degrees(x):.4g} deg"
    if unit == "rad/s":
        return f"{math.degrees(x):.4g} deg/s"
    if unit == "%":
        return f"{100 * x:.3g} %"
    return f"{x:.4g}{' ' + unit if unit else ''}"


def validate_names(names: Iterable[str], where: str = "--accept") -> tuple[str, ...]:
    """The check names, each known (:class:`ConfigError` with a suggestion otherwise).

    Parameters
    ----------
    names : iterable of str
        Check names given by the user.
    where : str
        The option or key naming them, for messages.

    Returns
    -------
    tuple of str
        The names, in order, duplicates dropped.
    """
    out = []
    for n in names:
        if n not in CHECKS:
            close = difflib.get_close_matches(n, list(CHECKS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(
                f"{where}: no plausibility check {n!r}{hint}; checks: {', '.join(CHECKS)}"
            )
        out.append(n)
    return tuple(dict.fromkeys(out))


def _sustained_max(t: np.ndarray, x: np.ndarray) -> tuple[float, int]:
    """max |moving mean of x over SUSTAINED_S| and its sample index (uniform clock)."""
    if x.size == 0:
        return 0.0, 0
    w = _window(t, x.size)
    value, i = _moving_mean_max(np.ascontiguousarray(x, dtype=np.float64), w)
    return float(value), int(i) + w // 2


def _window(t: np.ndarray, n: int) -> int:
    """Samples in SUSTAINED_S on the clock ``t`` (at least 1, at most ``n``)."""
    dt = float((t[-1] - t[0]) / (t.size - 1)) if t.size > 1 else 1.0
    return max(1, min(n, int(round(SUSTAINED_S / dt))))


@njit(cache=True, nogil=True)
def _moving_mean_max(x: np.ndarray, w: int) -> tuple[float, int]:
    """``m = abs((c[w:] - c[:-w]) / w)`` with ``c = [0, cumsum(x)]``: ``(max(m), argmax(m))``,
    bit for bit as numpy computes them, in one pass and without the temporaries: the two
    prefix sums are the same sequential sums numpy's cumsum forms."""
    n = x.size
    hi = 0.0  # c[k + w]
    for k in range(w):
        hi = x[k] if k == 0 else hi + x[k]
    lo = 0.0  # c[k]
    best = np.abs((hi - lo) / w)
    arg = 0
    for k in range(1, n - w + 1):
        hi += x[k + w - 1]
        lo = x[0] if k == 1 else lo + x[k - 1]
        m = np.abs((hi - lo) / w)
        if m > best or (np.isnan(m) and not np.isnan(best)):
            best, arg = m, k
    return best, arg


@njit(cache=True, nogil=True, inline="always")
def _gradient_at(f: np.ndarray, t: np.ndarray, k: int, uniform: bool) -> float:
    """``numpy.gradient(f, t)[k]`` (edge_order 1): the same expressions in the same order."""
    n = f.size
    if k == 0:
        return (f[1] - f[0]) / (t[1] - t[0])
    if k == n - 1:
        d = (t[n - 1] - t[n - 2]) if not uniform else (t[1] - t[0])
        return (f[n - 1] - f[n - 2]) / d
    if uniform:
        return (f[k + 1] - f[k - 1]) / (2.0 * (t[1] - t[0]))
    dx1 = t[k] - t[k - 1]
    dx2 = t[k + 1] - t[k]
    a = -(dx2) / (dx1 * (dx1 + dx2))
    b = (dx2 - dx1) / (dx1 * dx2)
    c = dx1 / (dx2 * (dx1 + dx2))
    return a * f[k - 1] + b * f[k] + c * f[k + 1]


@njit(cache=True, nogil=True)
def _rate_moving_mean_max(f: np.ndarray, t: np.ndarray, w: int) -> tuple[float, int]:
    """:func:`_moving_mean_max` of ``numpy.gradient(f, t)``, the gradient formed on the fly
    (numpy's uniform formula when every step of ``t`` is equal, else its non-uniform one)."""
    n = f.size
    d0 = t[1] - t[0]
    uniform = True
    for k in range(1, n - 1):
        if t[k + 1] - t[k] != d0:
            uniform = False
            break
    ring = np.empty(w)  # the last w gradient values: each is formed once
    hi = 0.0
    for k in range(w):
        g = _gradient_at(f, t, k, uniform)
        ring[k] = g
        hi = g if k == 0 else hi + g
    lo = 0.0
    best = np.abs((hi - lo) / w)
    arg = 0
    slot = 0  # (k - 1) mod w: the gradient at k - 1; its slot then takes the one at k + w - 1
    for k in range(1, n - w + 1):
        g_new = _gradient_at(f, t, k + w - 1, uniform)
        hi += g_new
        g = ring[slot]
        ring[slot] = g_new
        slot = slot + 1 if slot + 1 < w else 0
        lo = g if k == 1 else lo + g
        m = np.abs((hi - lo) / w)
        if m > best or (np.isnan(m) and not np.isnan(best)):
            best, arg = m, k
    return best, arg


def _sustained_rate_max(t: np.ndarray, x: np.ndarray) -> tuple[float, int]:
    """:func:`_sustained_max` of ``numpy.gradient(x, t)`` [unit of x per s] (x.size > 2)."""
    w = _window(t, x.size)
    value, i = _rate_moving_mean_max(
        np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(t, dtype=np.float64), w
    )
    return float(value), int(i) + w // 2


def _level(value: float, limits: tuple[float, float]) -> Literal["refuse", "warn"] | None:
    if value > limits[0]:
        return "refuse"
    if value > limits[1]:
        return "warn"
    return None


def _gravity(session: Session, out: list[Finding]) -> None:
    for w in WORLDS:
        names = [f"{w}_a{c}" for c in ("z" if w == "chassis" else "xyz")]
        if not all(session.has(n) for n in names):
            continue
        means = [float(np.mean(session.column(n))) for n in names]
        norm = math.hypot(*means)
        lvl = _level(norm, GRAVITY_LIMIT)
        if lvl:
            axis = names[int(np.argmax(np.abs(means)))]
            out.append(
                Finding(
                    "gravity",
                    ", ".join(names),
                    "|mean|" if len(names) == 1 else "norm of the mean acceleration",
                    norm,
                    GRAVITY_LIMIT[0 if lvl == "refuse" else 1],
                    "m/s^2",
                    lvl,
                    f"mean ({', '.join(f'{m:.3g}' for m in means)}) m/s^2, mostly {axis}",
                )
            )


def _ranges(session: Session, out: list[Finding]) -> None:
    t = session.t
    for w in WORLDS:
        for c in "xyz":
            name = f"{w}_a{c}"
            if session.has(name):
                v, i = _sustained_max(t, session.column(name))
                lvl = _level(v, ACCEL_LIMIT[w])
                if lvl:
                    out.append(
                        Finding(
                            "acceleration_range",
                            name,
                            f"|mean over {SUSTAINED_S:g} s| at t = {t[min(i, t.size - 1)]:.3f} s",
                            v,
                            ACCEL_LIMIT[w][0 if lvl == "refuse" else 1],
                            "m/s^2",
                            lvl,
                        )
                    )
        for a in ("roll", "pitch"):
            name = f"{w}_{a}"
            if not session.has(name):
                continue
            x = session.column(name)
            i = int(np.argmax(np.abs(x)))
            lvl = _level(abs(float(x[i])), ANGLE_LIMIT)
            if lvl:
                out.append(
                    Finding(
                        "angle_range",
                        name,
                        f"|{a}| at t = {t[i]:.3f} s",
                        abs(float(x[i])),
                        ANGLE_LIMIT[0 if lvl == "refuse" else 1],
                        "rad",
                        lvl,
                    )
                )
            if x.size > 2:
                v, i = _sustained_rate_max(t, x)
                lvl = _level(v, ROLL_RATE_LIMIT)
                if lvl:
                    out.append(
                        Finding(
                            "angular_rate_range",
                            name,
                            f"|d{a}/dt|, mean over {SUSTAINED_S:g} s at t = {t[min(i, t.size - 1)]:.3f} s",
                            v,
                            ROLL_RATE_LIMIT[0 if lvl == "refuse" else 1],
                            "rad/s",
                            lvl,
                        )
                    )
    if session.has("chassis_yaw_rate"):
        v, i = _sustained_max(t, session.column("chassis_yaw_rate"))
        lvl = _level(v, YAW_RATE_LIMIT)
        if lvl:
            out.append(
                Finding(
                    "angular_rate_range",
                    "chassis_yaw_rate",
                    f"|mean over {SUSTAINED_S:g} s| at t = {t[min(i, t.size - 1)]:.3f} s",
                    v,
                    YAW_RATE_LIMIT[0 if lvl == "refuse" else 1],
                    "rad/s",
                    lvl,
                )
            )


def _unit_key(unit: str) -> tuple[str, float] | None:
    try:
        return U.dimension(unit), U.factor(unit)
    except SessionError:
        return None


_NO_UNIT = {"", "-", "1", "none", "n/a", "na", "[]", "()", "unitless"}


def _units(channels: dict[str, Any], out: list[Finding]) -> None:
    for name, info in channels.items():
        file_unit = info.get("file_unit")
        used = info.get("rate_unit") or info.get("unit")  # an integrated angle: its rate's
        if not file_unit or not used or info.get("unit_from") == "file":
            continue
        if str(file_unit).strip().lower() in _NO_UNIT:
            continue
        fk, uk = _unit_key(str(file_unit)), _unit_key(str(used))
        if fk is None:
            out.append(
                Finding(
                    "unit_mismatch",
                    f"{name} ({info.get('from')})",
                    f"unit stored in the file {file_unit!r} (unknown to asreplay)",
                    0.0,
                    0.0,
                    "",
                    "warn",
                    f"the mapping's {used!r} was applied",
                )
            )
            continue
        if uk is None or fk[0] != uk[0] or not math.isclose(fk[1], uk[1], rel_tol=1e-9):
            out.append(
                Finding(
                    "unit_mismatch",
                    f"{name} ({info.get('from')})",
                    f"the file stores it in {file_unit!r} ({fk[0].replace('_', ' ')}), the "
                    f"mapping reads it as {used!r}; ratio of the SI factors",
                    fk[1] / uk[1] if uk else 0.0,
                    1.0,
                    "",
                    "refuse",
                )
            )


def _quaternions(channels: dict[str, Any], out: list[Finding]) -> None:
    for name, info in channels.items():
        dev = info.get("quaternion_norm_deviation")
        if dev is None:
            continue
        lvl = _level(float(dev), QUAT_NORM_LIMIT)
        if lvl:
            lo, hi = info.get("quaternion_norm_range", (math.nan, math.nan))
            out.append(
                Finding(
                    "quaternion_norm",
                    f"{name} ({info.get('quaternion')})",
                    "largest | ||q|| - 1 |",
                    float(dev),
                    QUAT_NORM_LIMIT[0 if lvl == "refuse" else 1],
                    "",
                    lvl,
                    f"norms from {lo:.4g} to {hi:.4g}",
                )
            )


def _duration(session: Session, channels: dict[str, Any], out: list[Finding]) -> None:
    d = session.duration_s
    lvl = _level(-d, (-MIN_DURATION_S[0], -MIN_DURATION_S[1]))
    if lvl:
        out.append(
            Finding(
                "too_short",
                "t",
                "session duration",
                d,
                MIN_DURATION_S[0 if lvl == "refuse" else 1],
                "s",
                lvl,
            )
        )
    for name, info in channels.items():
        n = info.get("samples")
        if isinstance(n, int) and n < MIN_SAMPLES:
            out.append(
                Finding(
                    "too_short",
                    f"{name} ({info.get('from')})",
                    "raw samples in the file",
                    float(n),
                    float(MIN_SAMPLES),
                    "",
                    "refuse",
                )
            )


def _rates(channels: dict[str, Any], out: list[Finding]) -> None:
    for name, info in channels.items():
        declared, measured = info.get("declared_rate_hz"), info.get("measured_rate_hz")
        if not declared or not measured:
            continue
        rel = abs(float(measured) - float(declared)) / float(declared)
        lvl = _level(rel, RATE_LIMIT)
        if lvl:
            out.append(
                Finding(
                    "declared_rate",
                    f"{name} ({info.get('from')})",
                    f"declared {float(declared):.6g} Hz, time stamps {float(measured):.6g} Hz "
                    "(median step); relative difference",
                    rel,
                    RATE_LIMIT[0 if lvl == "refuse" else 1],
                    "%",
                    lvl,
                )
            )


def findings(session: Session) -> list[Finding]:
    """Every check on ``session``: the refusals and the borderline values (nothing relaxed).

    Parameters
    ----------
    session : Session
        An imported session (metadata ``channels`` and ``raw``: the importer's per-channel
        facts).

    Returns
    -------
    list of Finding
        One per check that failed or came near its limit.
    """
    channels: dict[str, dict[str, Any]] = {}
    for key in ("channels", "raw"):  # what the mapping applied; what the file holds
        for k, v in (session.metadata.get(key) or {}).items():
            if isinstance(v, dict):
                channels.setdefault(k, {}).update(v)
    out: list[Finding] = []
    _duration(session, channels, out)
    _units(channels, out)
    _quaternions(channels, out)
    _rates(channels, out)
    _gravity(session, out)
    _ranges(session, out)
    return out


def check_session(session: Session, accept: Iterable[str] = (), where: str = "") -> Session:
    """Run the gate: raise on a failed check, else return ``session`` with the outcome.

    Parameters
    ----------
    session
        An imported session (its metadata ``channels`` holds the importer's per-channel facts).
    accept
        Checks relaxed by name (:data:`CHECKS`): their failures become warnings.
    where
        The file, for messages.

    Returns
    -------
    Session
        With metadata ``plausibility`` = ``{"accepted": [...], "findings": [...]}`` and each
        warning appended to metadata ``warnings``.

    Raises
    ------
    ImplausibleSessionError
        A check failed that is not accepted: names the channel, statistic, limit and fix.
    ConfigError
        ``accept`` names an unknown check.
    """
    accepted = validate_names(accept)
    found = findings(session)
    refused = [f for f in found if f.level == "refuse" and f.check not in accepted]
    prefix = f"{where}: " if where else ""
    if refused:
        # one line (errors are, see replay.errors.one_line): numbered findings
        items = " ".join(
            f"({i}) {f.text()}. {CHECKS[f.check].reason}. Fix: {CHECKS[f.check].fix}."
            for i, f in enumerate(refused, 1)
        )
        names = sorted({f.check for f in refused})
        raise ImplausibleSessionError(
            f"{prefix}refused, nothing was written: {len(refused)} plausibility check(s) "
            f"failed. {items} If the data really is like this, relax the check by name: "
            + " ".join(f"--accept {n}" for n in names)
            + f" (or accept = {names!r} in the mapping or [session])"
        )
    warnings_text = []
    for f in found:
        if f.level == "refuse":
            warnings_text.append(f"{f.text()} (accepted: the check is relaxed for this run)")
        else:
            warnings_text.append(f"{f.text()} (borderline)")
    meta = {
        "accepted": list(accepted),
        "findings": [
            {**asdict(f), "accepted": f.level == "refuse", "text": w}
            for f, w in zip(found, warnings_text, strict=True)
        ],
    }
    old = list(session.metadata.get("warnings") or [])
    return session.with_metadata(
        plausibility=meta, warnings=old + [w for w in warnings_text if w not in old]
    )


def plausibility_warnings(metadata: dict[str, Any]) -> list[str]:
    """The gate's warnings stored in a session's metadata (for summaries and reports).

    Parameters
    ----------
    metadata : dict
        A session's metadata.

    Returns
    -------
    list of str
        The text of each finding :func:`check_session` stored, in order.
    """
    p = metadata.get("plausibility") or {}
    return [str(f.get("text")) for f in p.get("findings") or [] if isinstance(f, dict)]
