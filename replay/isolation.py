"""Run work where a crash of a native library kills only that piece of work.

A damaged file can crash a reader's C code (asammdf, HDF5) with a signal: no Python exception,
the whole process dies. :func:`run_isolated` runs each task in its own child process, at most
``workers`` at a time; a child that dies is reported as a failed task with the signal named,
and the other tasks go on in their own processes. :func:`call_isolated` is the one-task form
(``run`` imports a log through it when the format's reader uses native code).

Children are forked from a ``forkserver`` started once and preloaded with the packages a task
imports, so a child starts in milliseconds, with none of the parent's threads or open handles
(DuckDB, Rerun) and a fresh memory image each time.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

#: modules the fork server imports once, so that each child starts warm
PRELOAD = (
    "numpy",
    "pyarrow",
    "pandas",
    "asammdf",
    "importers.load",
    "importers.csv_file",
    "importers.mat_file",
    "importers.mcap_file",
    "importers.mdf_file",
    "importers.parquet_file",
    "replay.pipeline",
    "replay.results",
)


@dataclass
class TaskOutcome:
    """What became of one task.

    ``ok``: it returned ``value``. Otherwise ``error`` says why: the exception it raised (the
    exception object is in ``exception`` when it could be sent back), or how its process died
    (``signal_name`` such as ``"SIGSEGV"``, or ``exit_code``).
    """

    ok: bool
    value: Any = None
    error: str = ""
    exception: BaseException | None = None
    signal_name: str | None = None
    exit_code: int | None = None
    timed_out: bool = False


def describe_exit(exit_code: int | None) -> tuple[str, str | None]:
    """A child's exit as words, and the signal's name when a signal ended it.

    Parameters
    ----------
    exit_code : int or None
        ``multiprocessing.Process.exitcode``: negative for a signal, None while running.

    Returns
    -------
    words : str
        ``"its process was killed by SIGSEGV"`` or ``"its process exited with code 3
        without a result"``.
    signal_name : str or None
        ``"SIGSEGV"`` when a signal ended the child.
    """
    if exit_code is not None and exit_code < 0:
        try:
            name = signal.Signals(-exit_code).name
        except ValueError:
            name = f"signal {-exit_code}"
        return f"its process was killed by {name}", name
    return f"its process exited with code {exit_code} without a result", None


_IN_CHILD = False


def in_child() -> bool:
    """Whether this process is a child of :func:`run_isolated` (no nested isolation needed)."""
    return _IN_CHILD


def _child(
    conn: Connection, fn: Callable[..., Any], args: tuple[Any, ...], env: dict[str, str]
) -> None:
    global _IN_CHILD
    _IN_CHILD = True
    _die_with_parent()
    # the fork server's environment is the one of its start; the task sees the caller's now
    os.environ.clear()
    os.environ.update(env)
    try:
        value = fn(*args)
        message: tuple[str, Any, str] = ("ok", value, "")
    except BaseException as exc:  # sent back whole: the parent decides what it means
        text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        message = ("error", exc, text)
    try:
        conn.send(message)
    except Exception as exc:  # the result or the exception does not pickle
        conn.send(("error", None, f"cannot send the result back: {exc!r}; {message[2]}"))
    finally:
        conn.close()


def _die_with_parent() -> None:
    """Have the kernel kill this child when its parent (the fork server) ends.

    The fork server ends with the process that started it; a caller that dies without running
    its ``finally`` (a dask worker stopped by its nanny, a SIGKILL) then leaves no child
    working on. Linux only (``prctl(PR_SET_PDEATHSIG)``); elsewhere a no-op.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL)


def _start_without_main(proc: Any) -> None:
    """Start ``proc`` without the child re-running the caller's ``__main__`` script.

    multiprocessing imports the parent's main module in a spawned child; a script without an
    ``if __name__ == "__main__"`` guard (a user's few lines calling ``load_session``) would
    then start its work again inside the child. The tasks run here are functions of importable
    modules, so the child needs no main module: it is hidden while the child is launched.
    """
    main = sys.modules.get("__main__")
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        proc.start()
    finally:
        if main is not None:
            sys.modules["__main__"] = main


_CONTEXT: Any = None


def _context() -> Any:
    global _CONTEXT
    if _CONTEXT is None:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(list(PRELOAD))
        _CONTEXT = ctx
    return _CONTEXT


def run_isolated(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[Any, ...]],
    *,
    workers: int = 1,
    on_done: Callable[[int, TaskOutcome], None] | None = None,
    timeouts: Sequence[float | None] | None = None,
) -> list[TaskOutcome]:
    """Run ``fn(*args)`` for every ``args`` in ``tasks``, each in its own child process.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled by reference).
    tasks : sequence of tuple
        The argument tuples, one per task.
    workers : int
        Child processes running at once (at least 1).
    on_done : callable, optional
        Called in this process as each task finishes, with its index and outcome.
    timeouts : sequence of float or None, optional
        Per task, the wall time [s] after which its process is killed (None: no limit); a
        damaged file can make a reader loop forever (a cyclic block list).

    Returns
    -------
    list of TaskOutcome
        In the order of ``tasks``. A crash (a signal, ``os._exit``) fails only its own task.
    """
    ctx = _context()
    outcomes: list[TaskOutcome | None] = [None] * len(tasks)
    pending = list(range(len(tasks)))[::-1]
    running: dict[int, tuple[Any, Connection]] = {}
    deadline: dict[int, float] = {}
    try:
        while pending or running:
            while pending and len(running) < max(1, workers):
                i = pending.pop()
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(
                    target=_child, args=(send, fn, tasks[i], dict(os.environ)), daemon=True
                )
                _start_without_main(proc)
                send.close()
                running[i] = (proc, recv)
                limit = timeouts[i] if timeouts is not None else None
                if limit is not None:
                    deadline[i] = time.monotonic() + limit
            soonest = min((deadline[i] for i in running if i in deadline), default=None)
            wait_s = None if soonest is None else max(0.0, soonest - time.monotonic())
            ready = wait([c for _, c in running.values()], timeout=wait_s)
            for i, (proc, conn) in list(running.items()):
                if conn not in ready:
                    if i in deadline and time.monotonic() >= deadline[i]:
                        proc.kill()
                        proc.join()
                        conn.close()
                        del running[i]
                        limit = timeouts[i] if timeouts is not None else None
                        out = TaskOutcome(
                            ok=False,
                            error=f"it did not finish within {limit:g} s and was stopped",
                            exit_code=proc.exitcode,
                            timed_out=True,
                        )
                        outcomes[i] = out
                        if on_done is not None:
                            on_done(i, out)
                    continue
                try:
                    kind, value, text = conn.recv()
                except (EOFError, OSError):  # died before sending anything
                    kind, value, text = "crash", None, ""
                conn.close()
                proc.join()
                if kind == "ok":
                    out = TaskOutcome(ok=True, value=value)
                elif kind == "error":
                    exc = value if isinstance(value, BaseException) else None
                    out = TaskOutcome(ok=False, error=text, exception=exc)
                else:
                    words, name = describe_exit(proc.exitcode)
                    out = TaskOutcome(
                        ok=False, error=words, signal_name=name, exit_code=proc.exitcode
                    )
                del running[i]
                outcomes[i] = out
                if on_done is not None:
                    on_done(i, out)
    finally:
        for proc, conn in running.values():  # interrupted: no orphan keeps working
            proc.terminate()
            proc.join(5)
            conn.close()
    return [o for o in outcomes if o is not None]


def call_isolated(
    fn: Callable[..., Any], *args: Any, timeout_s: float | None = None
) -> TaskOutcome:
    """``fn(*args)`` in a child process (see :func:`run_isolated`).

    Parameters
    ----------
    fn : callable
        A module-level function (pickled by reference).
    *args
        Its arguments (pickled).
    timeout_s : float, optional
        Wall time [s] after which the child is killed (None: no limit).

    Returns
    -------
    TaskOutcome
        The result, or the exception, signal or timeout that ended the child.
    """
    return run_isolated(fn, [args], workers=1, timeouts=[timeout_s])[0]


def time_limit_s(size_bytes: int, base_s: float, per_mb_s: float) -> float:
    """A task's wall-time limit for an input of ``size_bytes``: ``base_s + per_mb_s`` per MB.

    ``ASREPLAY_TIME_LIMIT_BASE_S`` overrides ``base_s`` (a slow machine; the fuzz tests).

    Parameters
    ----------
    size_bytes : int
        Size of the input file [bytes].
    base_s : float
        Fixed allowance [s] (start-up, imports).
    per_mb_s : float
        Allowance per megabyte of input [s/MB].

    Returns
    -------
    float
        The limit [s] (``ASREPLAY_TIME_LIMIT_BASE_S`` replaces ``base_s`` when set).
    """
    env = os.environ.get("ASREPLAY_TIME_LIMIT_BASE_S")
    if env:
        with contextlib.suppress(ValueError):
            base_s = float(env)
    return base_s + per_mb_s * size_bytes / 1e6
