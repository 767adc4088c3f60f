"""The shared palette: one distinct colour per registered scheme, valid for HTML too."""

from __future__ import annotations

import re

from replay.palette import (
    REFERENCE_COLOR,
    SCHEME_COLORS,
    WORLD_COLORS,
    hex_color,
    scheme_color,
    shade,
)
from schemes.registry import SCHEME_IDS


def test_every_registered_scheme_has_its_own_colour() -> None:
    assert set(SCHEME_COLORS) == set(SCHEME_IDS)  # the registry is the source of scheme ids
    colours = list(SCHEME_COLORS.values())
    assert len(set(colours)) == len(colours)
    assert REFERENCE_COLOR not in colours and WORLD_COLORS["cueing"] not in colours
    for rgb in (*colours, *WORLD_COLORS.values()):
        assert all(isinstance(c, int) and 0 <= c <= 255 for c in rgb)


def test_hex_and_shades() -> None:
    assert hex_color((0, 114, 178)) == "#0072b2"
    assert re.fullmatch(r"#[0-9a-f]{6}", hex_color(scheme_color("model_mpc")))
    assert scheme_color("unknown_scheme") == (128, 128, 128)
    assert shade((200, 100, 50), 0.5) == (100, 50, 25)
    assert shade((200, 100, 50), 2.0) == (255, 255, 255)  # lightened all the way to white
    assert shade((200, 100, 50), 1.5) == (228, 178, 152)  # halfway: 200 + 55/2 rounds to 228
    assert shade((10, 20, 30), 1.0) == (10, 20, 30)
