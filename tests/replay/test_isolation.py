"""replay.isolation: a crash (a signal) fails only its own task; the others go on.

Issue #15, defect 4: one MDF4 with a flipped byte segfaulted inside asammdf and took the night
down (``-j 1``: no index, nothing stored; ``-j 2``: the pool broke and every good session was
marked failed). These tests express the behaviour independent of the executor.
"""

from __future__ import annotations

import pytest
from isolation_tasks import square_or_crash

from replay.errors import SessionError
from replay.isolation import call_isolated, run_isolated


@pytest.mark.parametrize("workers", [1, 2])
def test_a_crashing_task_fails_alone_with_its_signal_named(workers: int) -> None:
    seen: list[int] = []
    out = run_isolated(
        square_or_crash,
        [(x,) for x in range(7)],
        workers=workers,
        on_done=lambda i, _o: seen.append(i),
    )
    assert sorted(seen) == list(range(7))
    assert [o.ok for o in out] == [True, True, True, False, False, False, True]
    assert [o.value for o in out if o.ok] == [0, 1, 4, 36]
    crash = out[3]
    assert crash.signal_name == "SIGSEGV" and "killed by SIGSEGV" in crash.error
    assert isinstance(out[4].exception, SessionError) and "bad input 4" in out[4].error
    assert out[5].exit_code == 7 and out[5].signal_name is None


def test_call_isolated_returns_the_value_or_the_crash() -> None:
    assert call_isolated(square_or_crash, 9).value == 81
    crashed = call_isolated(square_or_crash, 3)
    assert not crashed.ok and crashed.signal_name == "SIGSEGV"


def test_a_task_over_its_time_limit_is_stopped_and_the_others_finish() -> None:
    from isolation_tasks import sleep_for

    out = run_isolated(sleep_for, [(60.0,), (0.0,)], workers=2, timeouts=[3.0, 30.0])
    assert out[0].timed_out and not out[0].ok and "within 3 s" in out[0].error
    assert out[1].ok and out[1].value == 0.0
