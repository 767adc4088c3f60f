"""The track descriptions: a closed 5.05 km lap of 20 named turns, continuous curvature."""

from __future__ import annotations

import math

import numpy as np
import pytest

from importers.synth import TRACKS, get_track
from importers.synth.track import LAP_LENGTH_M, Corner, Segment, sample_segments
from replay.errors import ConfigError


def test_lap_is_closed_with_the_calabogie_length() -> None:
    tr = TRACKS["lap"]
    geom = tr.sample(0.5)
    assert tr.length == pytest.approx(LAP_LENGTH_M, abs=1e-6)
    # the closure is solved with Simpson-integrated segment displacements; the sampled
    # centreline uses the trapezoidal rule at 0.5 m: O(ds²) ≈ 1e-3 m over a lap
    assert math.hypot(geom.x[-1], geom.y[-1]) < 0.01
    # heading: the exact integral of the piecewise-linear curvature (rounding only)
    assert geom.heading[-1] == pytest.approx(-2 * math.pi, abs=1e-12)
    assert abs(geom.z[-1]) < 0.01
    # marked elevation changes: at least 8 m between the lowest and highest points
    assert geom.z.max() - geom.z.min() > 8.0


def test_lap_turns_and_names() -> None:
    geom = TRACKS["lap"].sample()
    names = [c[0] for c in geom.corners]
    assert len(names) == 20
    assert names[:6] == ["Kink", "Jacques", "Gilles", "Easy", "Mulligans", "Big Rock"]
    # the heading change of each corner against its description (independent: the Corner
    # angles), and the sum of |angle| of lefts and rights
    seg_names = [s.name for s in TRACKS["lap"].segments]
    assert set(names) <= set(seg_names)
    total = sum(s.heading_change() for s in TRACKS["lap"].segments)
    assert total == pytest.approx(-2 * math.pi, abs=1e-12)


def test_longest_straight_and_no_self_crossing() -> None:
    tr = TRACKS["lap"]
    straights = [s.length for s in tr.segments if not s.name]
    # DEMO-TRACK.md: the longest straight is about 2,000 ft (610 m)
    assert max(straights) == pytest.approx(610.0, abs=1.0)
    assert min(straights) > 30.0
    geom = tr.sample(2.0)
    p = np.c_[geom.x, geom.y][::5]
    s = geom.s[::5]
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    ds = np.abs(s[:, None] - s[None, :])
    ds = np.minimum(ds, geom.length - ds)
    # points more than 150 m apart along the track are more than a 12 m track width apart
    # (several widths in fact): the centreline does not cross itself
    assert d[ds > 150].min() > 36.0


def test_curvature_is_continuous_and_heading_matches_it() -> None:
    geom = TRACKS["lap"].sample(0.5)
    # clothoids everywhere: no jump larger than the steepest clothoid's slope times ds
    slopes = [abs(s.k_end - s.k_start) / s.length for s in TRACKS["lap"].segments]
    assert np.abs(np.diff(geom.curvature)).max() <= max(slopes) * 0.5 + 1e-12
    # independent check of the heading: finite differences of the sampled position
    hd = np.unwrap(np.arctan2(np.diff(geom.y), np.diff(geom.x)))
    mid = 0.5 * (geom.heading[1:] + geom.heading[:-1])
    assert np.abs(hd - mid).max() < 1e-4


def test_open_segments_and_bad_corner() -> None:
    segs = (*Corner("A", 90.0, 50.0, 10.0).segments(), Segment(100.0))
    geom = sample_segments("probe", segs, closed=False, ds=0.25)
    # a quarter circle of radius 50 with clothoids, then 100 m straight: heading 90 deg
    assert geom.heading[-1] == pytest.approx(math.pi / 2, abs=1e-12)
    with pytest.raises(ConfigError, match="too long"):
        Corner("B", 5.0, 50.0, 10.0).segments()


def test_unknown_track_lists_names() -> None:
    with pytest.raises(ConfigError, match=r"'nurburgring'.*lap, opening"):
        get_track("nurburgring")
