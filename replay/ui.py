"""Terminal output of the CLI: rich progress bars per stage, notices and the summary table.

Bars are drawn only on a terminal and without ``--quiet``; notices and the summary go to
stderr/stdout as plain text otherwise, so logs of scheduled jobs stay readable.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    Progress,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from importers.plausibility import plausibility_warnings
from replay.progress import StageHandle
from reports.analysis import summary_rows


class _Bar:
    def __init__(self, progress: Progress | None, task: Any) -> None:
        self._progress = progress
        self._task = task

    def advance(self, amount: float = 1.0) -> None:
        if self._progress is not None:
            self._progress.advance(self._task, amount)


class TerminalUI:
    """Implements :class:`replay.progress.Progress` for a terminal."""

    def __init__(self, quiet: bool = False, stream: Any = None) -> None:
        self.quiet = quiet
        self.out = Console(file=stream or sys.stdout, highlight=False, soft_wrap=True)
        if not self.out.is_terminal:
            # a log file or pipe: wide enough that the summary table's columns stay whole
            self.out = Console(file=stream or sys.stdout, highlight=False, width=160)
        self.err = Console(file=sys.stderr, highlight=False, soft_wrap=True)
        self.interactive = (not quiet) and self.err.is_terminal

    @contextlib.contextmanager
    def stage(self, name: str, total: float | None = None) -> Iterator[StageHandle]:
        if not self.interactive:
            yield _Bar(None, None)
            return
        columns = [
            TextColumn("[bold]{task.description:<28}"),
            BarColumn(),
            TaskProgressColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        ]
        with Progress(*columns, console=self.err, transient=False) as progress:
            task = progress.add_task(name, total=total if total else 1.0)
            yield _Bar(progress, task)
            progress.update(task, completed=total if total else 1.0)

    def notice(self, message: str) -> None:
        if not self.quiet:
            # messages carry paths and [table].key names: never read them as rich markup
            self.err.print(f"[yellow]note:[/yellow] {escape(message)}")

    def info(self, message: str) -> None:
        if not self.quiet:
            self.out.print(escape(message))

    def summary(self, results: Any, out_dir: Path | None = None) -> None:
        """The per-scheme summary table (from ``reports.analysis.summary_rows``)."""
        if self.quiet:
            return
        rows = summary_rows(results)
        table = Table(title="asreplay summary" + (f" - {out_dir}" if out_dir else ""))
        if not rows:
            self.out.print("no scheme was run")
            return
        for key in rows[0]:
            if key == "scheme":
                # ids are what users type in --schemes: never cut them
                table.add_column(escape(str(key)), justify="left", no_wrap=True)
            else:
                table.add_column(escape(str(key)), justify="right")
        for row in rows:
            table.add_row(*(escape(_fmt(v)) for v in row.values()))
        self.out.print(table)
        self.plausibility(results)

    def plausibility(self, results: Any) -> None:
        """The plausibility gate's warnings under the summary: the numbers above rest on them."""
        texts = plausibility_warnings(results.session.metadata or {})
        if texts:
            self.out.print(
                "[bold yellow]plausibility warnings[/bold yellow] (relaxed or borderline):"
            )
            for text in texts:
                self.out.print(f"  - {escape(text)}")


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        if value != value:  # NaN: not applicable to this scheme
            return "-"
        return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)
