"""Tasks for the isolation tests, importable by the child processes (module level)."""

from __future__ import annotations

import os
import signal

from replay.errors import SessionError


def square_or_crash(x: int) -> int:
    """``x * x``; 3 dies by SIGSEGV (as a native reader crashing on a damaged file does),
    4 raises a SessionError, 5 exits without a result."""
    if x == 3:
        os.kill(os.getpid(), signal.SIGSEGV)
    if x == 4:
        raise SessionError(f"bad input {x}")
    if x == 5:
        os._exit(7)
    return x * x


def sleep_for(seconds: float) -> float:
    """Stand-in for a reader looping on a damaged file."""
    import time

    time.sleep(seconds)
    return seconds
