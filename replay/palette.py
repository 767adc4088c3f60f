"""One colour per scheme and per world, shared by the Rerun recording and the HTML reports.

The scheme colours follow the thesis's figures where it fixes one (black for the actual VI
control, green for the feedforward, orange for the MPC, purple for the haptic feedforward,
figures 5.13, 5.17 and 5.19), taken from the Okabe–Ito colour-blind-safe set, and lightened
where the thesis's colour would vanish on the viewer's dark background (black becomes grey).
This module imports nothing heavy: reports import it without importing ``rerun``.
"""

from __future__ import annotations

RGB = tuple[int, int, int]

#: Colour of each scheme id of ``schemes.registry.SCHEMES``, everywhere (RGB, 0–255).
SCHEME_COLORS: dict[str, RGB] = {
    "actual": (160, 160, 160),  # thesis: black (p_c^VI); grey shows on dark and light backgrounds
    "actual_enhanced": (0, 114, 178),  # Okabe–Ito blue
    "model_feedforward": (0, 158, 115),  # thesis: green (p_c^FF); Okabe–Ito bluish green
    "model_feedforward_straight": (86, 180, 233),  # Okabe–Ito sky blue
    "model_feedforward_consistency": (213, 190, 40),  # Okabe–Ito yellow, darkened for white pages
    "model_mpc": (230, 159, 0),  # thesis: orange (p_c^MPC); Okabe–Ito orange
    "haptic_feedforward": (204, 121, 167),  # thesis: purple (p_c^*); Okabe–Ito reddish purple
}

#: Colour of each world: the real car (chassis) and the motion platform (cueing).
WORLD_COLORS: dict[str, RGB] = {
    "chassis": (230, 75, 53),  # vermillion: the reference everything is compared with
    "cueing": (120, 150, 255),  # light blue
}

#: The perceived-pressure reference (the chassis world's perceived lateral pressure).
REFERENCE_COLOR: RGB = WORLD_COLORS["chassis"]

#: The reference in the Rerun viewer (dark background): white, a colour no scheme or world uses,
#: drawn thicker than every scheme so that it stays visible on top of them.
VIEWER_REFERENCE_COLOR: RGB = (255, 255, 255)

#: Inner-pressure lines by bladder group (figure 2.1), for plots that show one scheme's bladders:
#: the group is the hue; left is lighter and thicker, right darker and thinner. No group uses
#: white (the reference).
BLADDER_GROUP_COLORS: dict[str, RGB] = {
    "trunk": (0, 200, 255),  # 2 and 5: the pair every scheme drives
    "leg": (255, 150, 40),  # 1 and 6
    "back": (200, 120, 255),  # 3 and 4
    "seat": (120, 220, 90),  # 7 and 8 (seat pan)
}

#: Colour for anything not listed (an unknown scheme id, an undriven bladder).
FALLBACK_COLOR: RGB = (128, 128, 128)


def scheme_color(scheme_id: str) -> RGB:
    """The colour of ``scheme_id`` (a fixed fallback grey for unknown ids).

    Parameters
    ----------
    scheme_id : str
        A scheme id (``actual``, ``model_mpc``...).

    Returns
    -------
    RGB
        ``(r, g, b)``, 0-255.
    """
    return SCHEME_COLORS.get(scheme_id, FALLBACK_COLOR)


def shade(rgb: RGB, factor: float) -> RGB:
    """Darken (``factor`` < 1) or lighten (``factor`` > 1, towards white) a colour.

    Used to tell apart the quantities of one scheme (p0, delivered, total, perceived) while
    keeping the scheme's hue.

    Parameters
    ----------
    rgb : RGB
        ``(r, g, b)``, 0-255.
    factor : float
        Brightness factor [1]: 0.7 scales each channel by 0.7; 1.3 moves 30 % of the way to
        white (2 and above: white).

    Returns
    -------
    RGB
        The shaded colour, 0-255.
    """
    if factor <= 1.0:
        return (round(rgb[0] * factor), round(rgb[1] * factor), round(rgb[2] * factor))
    w = min(factor - 1.0, 1.0)
    return (
        round(rgb[0] + (255 - rgb[0]) * w),
        round(rgb[1] + (255 - rgb[1]) * w),
        round(rgb[2] + (255 - rgb[2]) * w),
    )


def hex_color(rgb: RGB) -> str:
    """``#rrggbb`` for HTML/CSS.

    Parameters
    ----------
    rgb : RGB
        ``(r, g, b)``, 0-255.

    Returns
    -------
    str
        ``#rrggbb``, lower case.
    """
    return "#{:02x}{:02x}{:02x}".format(*rgb)
