"""Units a mapping may name, and their conversion to SI.

Each unit belongs to one dimension; a canonical channel accepts only units of its own
dimension (``chassis_ax`` in ``bar`` is refused). Unknown units are refused with the list of
known ones: a silent factor-of-9.81 error is the worst kind of import bug.
"""

from __future__ import annotations

import math

from replay.errors import SessionError

G0 = 9.80665  # standard gravity [m/s^2], ISO 80000-3

# unit -> (dimension, factor to SI)
UNITS: dict[str, tuple[str, float]] = {
    # acceleration
    "m/s^2": ("acceleration", 1.0),
    "m/s2": ("acceleration", 1.0),
    "m/s**2": ("acceleration", 1.0),
    "m s^-2": ("acceleration", 1.0),
    "m/s²": ("acceleration", 1.0),
    "m.s^-2": ("acceleration", 1.0),
    "mm/s^2": ("acceleration", 1e-3),
    "g": ("acceleration", G0),
    "g0": ("acceleration", G0),
    "G": ("acceleration", G0),  # MoTeC and game telemetry write G
    # angle
    "rad": ("angle", 1.0),
    "mrad": ("angle", 1e-3),
    "deg": ("angle", math.pi / 180.0),
    "degree": ("angle", math.pi / 180.0),
    "degrees": ("angle", math.pi / 180.0),
    "°": ("angle", math.pi / 180.0),
    # angular velocity
    "rad/s": ("angular_velocity", 1.0),
    "deg/s": ("angular_velocity", math.pi / 180.0),
    "rad s^-1": ("angular_velocity", 1.0),
    "rad.s^-1": ("angular_velocity", 1.0),
    "°/s": ("angular_velocity", math.pi / 180.0),
    # speed
    "m/s": ("speed", 1.0),
    "m s^-1": ("speed", 1.0),
    "km/h": ("speed", 1.0 / 3.6),
    "kph": ("speed", 1.0 / 3.6),
    "kmh": ("speed", 1.0 / 3.6),
    "mph": ("speed", 0.44704),
    # length
    "m": ("length", 1.0),
    "mm": ("length", 1e-3),
    "cm": ("length", 1e-2),
    "km": ("length", 1e3),
    # pressure
    "pa": ("pressure", 1.0),
    "hpa": ("pressure", 1e2),
    "kpa": ("pressure", 1e3),
    "mpa": ("pressure", 1e6),
    "bar": ("pressure", 1e5),
    "mbar": ("pressure", 1e2),
    "psi": ("pressure", 6894.757293168361),
    # time
    "s": ("time", 1.0),
    "ms": ("time", 1e-3),
    "us": ("time", 1e-6),
    "µs": ("time", 1e-6),
    "ns": ("time", 1e-9),
    "min": ("time", 60.0),
    "h": ("time", 3600.0),
    "hour": ("time", 3600.0),
    "hours": ("time", 3600.0),
    # dimensionless (lap counters, flags)
    "1": ("dimensionless", 1.0),
    "-": ("dimensionless", 1.0),
    "count": ("dimensionless", 1.0),
}

# canonical unit of each dimension
SI = {
    "acceleration": "m/s^2",
    "angle": "rad",
    "angular_velocity": "rad/s",
    "speed": "m/s",
    "length": "m",
    "pressure": "Pa",
    "time": "s",
    "dimensionless": "1",
}


def _key(unit: str) -> str:
    u = unit.strip().strip("[]()").strip()
    # pressure prefixes are case-sensitive in SI (mPa vs MPa) but nobody logs milli-pascal
    return u.lower() if u.lower() in ("pa", "hpa", "kpa", "mpa", "bar", "mbar", "psi") else u


def dimension(unit: str, where: str = "") -> str:
    """The dimension of ``unit``; :class:`SessionError` naming ``where`` if unknown.

    Parameters
    ----------
    unit : str
        A unit as a file or mapping writes it (``"m/s^2"``, ``"deg"``, ``"bar"``, ``"g"``).
    where : str
        Prefix of the message (the file and channel).

    Returns
    -------
    str
        The dimension (``"acceleration"``, ``"angle"``, ``"pressure"``...).
    """
    key = _key(unit)
    if key not in UNITS:
        raise SessionError(
            f"{where}unknown unit {unit!r}; known units: {', '.join(sorted(set(UNITS)))}"
        )
    return UNITS[key][0]


def factor(unit: str, expected_dimension: str | None = None, where: str = "") -> float:
    """The factor taking values in ``unit`` to SI, checking the dimension if given.

    Parameters
    ----------
    unit : str
        A unit as a file or mapping writes it.
    expected_dimension : str, optional
        The channel's dimension; a unit of another one is a :class:`SessionError`.
    where : str
        Prefix of the messages (the file and channel).

    Returns
    -------
    float
        SI value = factor × value in ``unit`` [SI unit / unit].
    """
    dim = dimension(unit, where)
    if expected_dimension is not None and dim != expected_dimension:
        choices = sorted(u for u, (d, _) in UNITS.items() if d == expected_dimension)
        raise SessionError(
            f"{where}unit {unit!r} is a {dim.replace('_', ' ')}, but this channel is a "
            f"{expected_dimension.replace('_', ' ')} (use one of: {', '.join(choices)})"
        )
    return UNITS[_key(unit)][1]


def dimension_of_si(si_unit: str) -> str:
    """The dimension of a canonical SI unit string (``importers.schema.UNITS`` values).

    Parameters
    ----------
    si_unit : str
        A canonical unit (``"m/s^2"``, ``"rad"``, ``"Pa"``).

    Returns
    -------
    str
        Its dimension.
    """
    for dim, u in SI.items():
        if u == si_unit:
            return dim
    return dimension(si_unit)
