"""Memory bounds of the importers: what a file may declare before it is believed.

A damaged or hostile file can declare any length (a chunk of 1 GiB in a 3 MB file, a clock of
10^9 Hz); every such number is checked against the file and against :func:`memory_budget_bytes`
before anything of that size is allocated.
"""

from __future__ import annotations

import os

#: the largest decompressed MCAP chunk believed [bytes]; writers use 1-10 MiB, 4 are in flight
MAX_CHUNK_BYTES = 1 << 30


def memory_budget_bytes() -> int:
    """The memory an import may plan to use [bytes]: the machine's physical memory.

    ``ASREPLAY_MEMORY_BUDGET_MB`` overrides it (a smaller machine, a shared host, tests).
    """
    env = os.environ.get("ASREPLAY_MEMORY_BUDGET_MB")
    if env:
        try:
            return max(1, int(float(env) * (1 << 20)))
        except ValueError:
            pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 16 << 30


def chunk_budget_bytes() -> int:
    """The largest decompressed chunk believed [bytes]: a few are in flight at once."""
    return min(MAX_CHUNK_BYTES, memory_budget_bytes() // 8)


def gib(n_bytes: float) -> str:
    """``n_bytes`` as a short human figure (``"224 GiB"``, ``"3.1 MiB"``).

    Parameters
    ----------
    n_bytes : float
        A size [bytes].

    Returns
    -------
    str
        Three significant digits in the largest binary unit the size reaches (bytes below 1 KiB).
    """
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n_bytes >= size:
            return f"{n_bytes / size:.3g} {unit}"
    return f"{int(n_bytes)} B"
