"""Track descriptions for the demo session: straights and arcs joined by clothoids.

A track is a sequence of :class:`Segment` s whose curvature varies linearly along each one
(a straight has 0 → 0, an arc k → k, a clothoid transition 0 → k), so the curvature is a
continuous, piecewise-linear function of the distance and the lateral acceleration of a car
following it never jumps. Each segment also carries a road grade (rise over run); the grade is
interpolated linearly between segment mid-points, so the elevation is smooth and its vertical
curvature finite.

The geometry is of our own making, *Calabogie-like* (Calabogie Motorsports Park, Ontario: a
5.05 km road course with 20 turns; no public centreline exists): the opening sequence from the
start/finish line holds the Kink (a very fast left), Jacques (hard braking downhill, then
right), Gilles (an uphill right linked to Jacques) and Easy (a slight left onto the Rocky Road
straight), then the slow Big Rock complex. The full lap is closed: three of its straights are
sized by a small linear solve so that it ends exactly where it starts, heading the same way,
with the total length 5050 m; one grade is solved so that the elevation closes too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from replay.errors import ConfigError

LAP_LENGTH_M = 5050.0


@dataclass(frozen=True)
class Segment:
    """A piece of centreline with linearly varying curvature.

    Attributes
    ----------
    length : float
        Arc length [m], > 0.
    k_start, k_end : float
        Curvature at the start and end [1/m]; positive = turning left (ISO 8855, y left).
    grade : float
        Road grade at the segment's mid-point [1] (rise over run; positive = uphill).
    name : str
        The turn the segment belongs to ("" on straights).
    """

    length: float
    k_start: float = 0.0
    k_end: float = 0.0
    grade: float = 0.0
    name: str = ""

    def heading_change(self) -> float:
        """Heading change over the segment [rad] (the integral of the curvature)."""
        return 0.5 * (self.k_start + self.k_end) * self.length


@dataclass(frozen=True)
class Corner:
    """A turn: clothoid in, constant-radius arc, clothoid out.

    Attributes
    ----------
    name : str
    angle_deg : float
        Heading change [deg]; positive = left-hander.
    radius : float
        Radius of the constant-curvature arc [m].
    clothoid : float
        Length of each clothoid transition [m].
    grade : float
        Road grade through the corner [1].
    """

    name: str
    angle_deg: float
    radius: float
    clothoid: float
    grade: float = 0.0

    def segments(self) -> list[Segment]:
        k = math.copysign(1.0 / self.radius, self.angle_deg)
        arc = abs(math.radians(self.angle_deg)) * self.radius - self.clothoid
        if arc <= 0:
            raise ConfigError(
                f"corner {self.name!r}: clothoids of {self.clothoid} m are too long for "
                f"{self.angle_deg} deg at radius {self.radius} m"
            )
        return [
            Segment(self.clothoid, 0.0, k, self.grade, self.name),
            Segment(arc, k, k, self.grade, self.name),
            Segment(self.clothoid, k, 0.0, self.grade, self.name),
        ]


@dataclass(frozen=True)
class TrackGeometry:
    """A track sampled on a uniform distance grid ``s`` (``s[0] = 0``, ``s[-1] = length``).

    Arrays: ``s`` [m], ``curvature`` [1/m], ``heading`` [rad], ``x, y`` [m], ``z`` (elevation)
    [m], ``grade`` [1], ``vertical_curvature`` (d grade / ds) [1/m].
    """

    name: str
    length: float
    closed: bool
    s: np.ndarray
    curvature: np.ndarray
    heading: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    grade: np.ndarray
    vertical_curvature: np.ndarray
    corners: tuple[tuple[str, float, float], ...]
    """(name, start distance, end distance) of each corner [m]."""


@dataclass(frozen=True)
class Track:
    """A named track description.

    Attributes
    ----------
    name : str
    description : str
    segments : tuple of Segment
    closed : bool
        The end joins the start (laps can be repeated).
    default_duration_s : float or None
        Session length when none is asked for [s]; None = one lap.
    """

    name: str
    description: str
    segments: tuple[Segment, ...]
    closed: bool
    default_duration_s: float | None = None

    @property
    def length(self) -> float:
        return float(sum(seg.length for seg in self.segments))

    def sample(self, ds: float = 0.5) -> TrackGeometry:
        """Sample the centreline every ``ds`` metres (the last step is shortened to fit)."""
        return sample_segments(self.name, self.segments, self.closed, ds)


def sample_segments(
    name: str, segments: tuple[Segment, ...], closed: bool, ds: float = 0.5
) -> TrackGeometry:
    """Curvature, heading, position and elevation of ``segments`` on a uniform grid.

    The heading is the exact integral of the curvature; position and elevation are
    integrated with the trapezoidal rule (error O(ds²): about a millimetre over a lap at the
    default 0.5 m).

    Parameters
    ----------
    name : str
        The track's name (kept in the geometry).
    segments : tuple of Segment
        The centreline pieces, in driving order.
    closed : bool
        The track is a loop (the last segment ends where the first starts).
    ds : float
        Grid step along the centreline [m].

    Returns
    -------
    TrackGeometry
        ``s`` [m], curvature [1/m], heading [rad], position [m] and elevation [m] per grid
        point.
    """
    lengths = np.array([seg.length for seg in segments])
    bounds = np.concatenate([[0.0], np.cumsum(lengths)])
    total = float(bounds[-1])
    n = int(math.ceil(total / ds)) + 1
    s = np.linspace(0.0, total, n)
    # curvature knots: every segment boundary; segments join continuously (clothoids)
    k_knots = np.array([seg.k_start for seg in segments] + [segments[-1].k_end])
    curvature = np.interp(s, bounds, k_knots)
    # heading: the exact integral of the piecewise-linear curvature, segment by segment
    k0 = np.array([seg.k_start for seg in segments])
    k1 = np.array([seg.k_end for seg in segments])
    theta0 = np.concatenate([[0.0], np.cumsum(0.5 * (k0 + k1) * lengths)])
    j = np.clip(np.searchsorted(bounds, s, side="right") - 1, 0, len(segments) - 1)
    u = s - bounds[j]
    heading = theta0[j] + k0[j] * u + 0.5 * (k1[j] - k0[j]) * u**2 / lengths[j]
    x = _cumtrapz(np.cos(heading), s)
    y = _cumtrapz(np.sin(heading), s)
    mids = 0.5 * (bounds[:-1] + bounds[1:])
    grades = np.array([seg.grade for seg in segments])
    if closed:
        # periodic interpolation of the grade across the start/finish line
        gs = np.concatenate([[mids[-1] - total], mids, [mids[0] + total]])
        gg = np.concatenate([[grades[-1]], grades, [grades[0]]])
    else:
        gs, gg = mids, grades
    grade = np.interp(s, gs, gg)
    z = _cumtrapz(grade, s)
    # d(grade)/ds is piecewise constant between mid-points: evaluate it exactly per interval
    slopes = np.diff(gg) / np.diff(gs)
    idx = np.clip(np.searchsorted(gs, s, side="right") - 1, 0, len(slopes) - 1)
    vertical_curvature = slopes[idx]
    if not closed:
        vertical_curvature = np.where((s < mids[0]) | (s > mids[-1]), 0.0, vertical_curvature)
    corners: list[tuple[str, float, float]] = []
    for seg, a, b in zip(segments, bounds[:-1], bounds[1:], strict=True):
        if not seg.name:
            continue
        if corners and corners[-1][0] == seg.name and abs(corners[-1][2] - a) < 1e-9:
            corners[-1] = (seg.name, corners[-1][1], float(b))
        else:
            corners.append((seg.name, float(a), float(b)))
    return TrackGeometry(
        name=name,
        length=total,
        closed=closed,
        s=s,
        curvature=curvature,
        heading=heading,
        x=x,
        y=y,
        z=z,
        grade=grade,
        vertical_curvature=vertical_curvature,
        corners=tuple(corners),
    )


def _cumtrapz(f: np.ndarray, s: np.ndarray) -> np.ndarray:
    out = np.empty_like(f)
    out[0] = 0.0
    np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(s), out=out[1:])
    return out


def _displacement(seg: Segment, heading0: float, steps: int = 400) -> tuple[float, float]:
    """End point of one segment relative to its start, heading ``heading0`` at the start."""
    u = np.linspace(0.0, seg.length, steps + 1)
    th = heading0 + seg.k_start * u + 0.5 * (seg.k_end - seg.k_start) * u**2 / seg.length
    # Simpson's rule on an even number of intervals: exact enough (< 1e-9 m) for these arcs
    w = np.ones(steps + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    h = seg.length / steps / 3.0
    return float(h * np.sum(w * np.cos(th))), float(h * np.sum(w * np.sin(th)))


def close_loop(
    segments: list[Segment], adjustable: tuple[int, int, int], length: float, grade_index: int
) -> tuple[Segment, ...]:
    """Size three straights (and one grade) so that the loop closes with the given length.

    With the corners fixed, every straight's heading is fixed, so the end point is linear in
    the straights' lengths: three of them solve ``Σ L_i·(cos θ_i, sin θ_i) = −(corners'
    displacement)`` and ``Σ L_i = length − (corners' length)``. The heading closes by
    construction (the corners' angles sum to ±360°). The elevation closes when the mean
    grade is zero; ``grade_index``'s grade is solved for that.

    Parameters
    ----------
    segments : list of Segment
        The track with provisional straights.
    adjustable : tuple of int
        Indices of the three straights whose lengths are solved for [m].
    length : float
        The lap length wanted [m].
    grade_index : int
        Index of the segment whose grade [1] closes the elevation.

    Returns
    -------
    tuple of Segment
        The segments with those lengths and that grade.

    Raises
    ------
    ConfigError
        The corners do not turn ±360°, or no positive straight lengths close the loop.
    """
    total_turn = sum(seg.heading_change() for seg in segments)
    if abs(abs(total_turn) - 2 * math.pi) > 1e-9:
        raise ConfigError(f"the corners turn {math.degrees(total_turn):.6f} deg, not ±360")
    heading = 0.0
    fixed = np.zeros(2)
    directions = {}
    for i, seg in enumerate(segments):
        if i in adjustable:
            directions[i] = (math.cos(heading), math.sin(heading))
        else:
            dx, dy = _displacement(seg, heading)
            fixed += (dx, dy)
        heading += seg.heading_change()
    fixed_len = sum(seg.length for i, seg in enumerate(segments) if i not in adjustable)
    a = np.array(
        [
            [directions[i][0] for i in adjustable],
            [directions[i][1] for i in adjustable],
            [1.0, 1.0, 1.0],
        ]
    )
    rhs = np.array([-fixed[0], -fixed[1], length - fixed_len])
    sol = np.linalg.solve(a, rhs)
    if np.any(sol <= 1.0):
        raise ConfigError(f"the loop cannot close with positive straights: {sol}")
    out = list(segments)
    for i, L in zip(adjustable, sol, strict=True):
        out[i] = Segment(float(L), 0.0, 0.0, out[i].grade, out[i].name)
    # elevation: the grade integral is linear in grade_index's grade; make it zero
    probe = [
        sample_segments("probe", tuple(_with_grade(out, grade_index, g)), True, 1.0)
        for g in (0.0, 1.0)
    ]
    z0, z1 = probe[0].z[-1], probe[1].z[-1]
    out = _with_grade(out, grade_index, float(-z0 / (z1 - z0)))
    return tuple(out)


def _with_grade(segments: list[Segment], i: int, grade: float) -> list[Segment]:
    out = list(segments)
    s = out[i]
    out[i] = Segment(s.length, s.k_start, s.k_end, grade, s.name)
    return out


def _straight(length: float, grade: float = 0.0) -> Segment:
    return Segment(length, 0.0, 0.0, grade, "")


# The lap, corner by corner. Angles in degrees (positive = left), radii in metres; the
# opening four are sized so the first 30 s from the line hold exactly them. Names beyond
# Big Rock are not public: "T7" ... "T20".
_CORNERS: tuple[tuple[Corner, float, float], ...] = (
    # (corner, straight after it [m], grade of that straight)
    (Corner("Kink", 20.0, 260.0, 25.0, 0.0), 300.0, -0.045),
    (Corner("Jacques", -85.0, 33.0, 12.0, -0.03), 40.0, 0.05),
    (Corner("Gilles", -70.0, 55.0, 15.0, 0.06), 190.0, 0.01),
    (Corner("Easy", 16.0, 320.0, 25.0, 0.0), 500.0, 0.0),
    (Corner("Mulligans", 93.0, 28.0, 10.0, -0.01), 45.0, 0.0),
    (Corner("Big Rock", 106.0, 38.0, 12.0, 0.0), 116.0, 0.02),
    (Corner("T7", -59.0, 80.0, 15.0, 0.02), 82.0, 0.0),
    (Corner("T8", 34.0, 120.0, 15.0, 0.0), 70.0, -0.02),
    (Corner("T9", -104.0, 45.0, 12.0, -0.03), 109.0, 0.0),
    (Corner("T10", -41.0, 150.0, 20.0, 0.0), 45.0, 0.02),
    (Corner("T11", 54.0, 55.0, 12.0, 0.03), 78.0, 0.0),
    (Corner("T12", -121.0, 35.0, 10.0, 0.0), 179.0, -0.02),
    (Corner("T13", 25.0, 200.0, 20.0, 0.0), 64.0, 0.0),
    (Corner("T14", -79.0, 50.0, 12.0, 0.02), 59.0, 0.0),
    (Corner("T15", 60.0, 70.0, 12.0, 0.0), 60.0, -0.03),
    (Corner("T16", -82.0, 40.0, 12.0, -0.02), 610.0, 0.0),
    (Corner("T17", -25.0, 250.0, 25.0, 0.0), 87.0, 0.01),
    (Corner("T18", 59.0, 90.0, 15.0, 0.0), 64.0, 0.0),
    (Corner("T19", -106.0, 30.0, 10.0, 0.0), 92.0, 0.0),
    (Corner("T20", -53.0, 110.0, 15.0, 0.0), 212.0, 0.0),
)
_START_STRAIGHT = 150.0  # from the start/finish line to the Kink [m]


def _lap_segments() -> tuple[Segment, ...]:
    segs: list[Segment] = [_straight(_START_STRAIGHT)]
    straights: dict[str, int] = {}
    for corner, after, grade in _CORNERS:
        segs.extend(corner.segments())
        straights[corner.name] = len(segs)
        segs.append(_straight(after, grade))
    # the last corner's angle closes the heading exactly: -360 deg in all (clockwise)
    turned = sum(seg.heading_change() for seg in segs)
    last = _CORNERS[-1][0]
    fix = math.degrees(-2 * math.pi - (turned - math.radians(last.angle_deg)))
    i_last = straights[last.name] - 3
    segs[i_last : i_last + 3] = Corner(
        last.name, fix, last.radius, last.clothoid, last.grade
    ).segments()
    # the main straight's grade closes the elevation; the runs to T7 and T13 and the main
    # straight absorb the closure in position and length (a few metres each)
    return close_loop(
        segs,
        adjustable=(straights["Big Rock"], straights["T12"], straights["T20"]),
        length=LAP_LENGTH_M,
        grade_index=straights["T20"],
    )


_LAP = _lap_segments()

TRACKS: dict[str, Track] = {
    "opening": Track(
        name="opening",
        description=(
            "Calabogie-like opening: 30 s from the start/finish line through the Kink (fast "
            "left), Jacques (hard braking downhill, right), Gilles (uphill right) and Easy "
            "(slight left onto the Rocky Road straight)"
        ),
        segments=_LAP,
        closed=True,
        default_duration_s=30.0,
    ),
    "lap": Track(
        name="lap",
        description=(
            "Calabogie-like full lap: 5.05 km, 20 turns (Kink, Jacques, Gilles, Easy, "
            "Mulligans, Big Rock, T7-T20), closed; longer sessions repeat it"
        ),
        segments=_LAP,
        closed=True,
        default_duration_s=None,
    ),
}


def get_track(name: str) -> Track:
    """The track called ``name``, or a :class:`ConfigError` listing the known ones.

    Parameters
    ----------
    name : str
        A key of :data:`TRACKS` (``opening``, ``lap``).

    Returns
    -------
    Track
        Its name, description, segments, whether it is closed and its default duration.
    """
    try:
        return TRACKS[name]
    except KeyError:
        raise ConfigError(
            f"unknown track {name!r}; known tracks: {', '.join(sorted(TRACKS))}"
        ) from None
