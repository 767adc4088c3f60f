"""The progress protocol the library reports through, so it stays free of any UI.

Long-running library functions take ``progress: Progress | None``; they call
``with progress.stage("trunk model", total=n) as bar: bar.advance(k)`` and
``progress.notice("...")`` for something the user must be told (e.g. decimation).
:class:`NullProgress` does nothing; ``replay.ui.TerminalUI`` draws rich progress bars.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Protocol


class StageHandle(Protocol):
    def advance(self, amount: float = 1.0) -> None: ...


class Progress(Protocol):
    def stage(
        self, name: str, total: float | None = None
    ) -> contextlib.AbstractContextManager[StageHandle]: ...

    def notice(self, message: str) -> None: ...


class _NullHandle:
    def advance(self, amount: float = 1.0) -> None:
        pass


class NullProgress:
    """A progress sink that shows nothing (tests, library use, ``--quiet``)."""

    @contextlib.contextmanager
    def stage(self, name: str, total: float | None = None) -> Iterator[StageHandle]:
        yield _NullHandle()

    def notice(self, message: str) -> None:
        pass


def ensure(progress: Progress | None) -> Progress:
    """``progress``, or a :class:`NullProgress` when it is None: library code calls it once.

    Parameters
    ----------
    progress : Progress or None
        What the caller was given; None when it wants no progress shown.

    Returns
    -------
    Progress
        ``progress`` itself, or a progress that shows nothing.
    """
    return progress if progress is not None else NullProgress()
