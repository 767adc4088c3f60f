"""The exception hierarchy of asreplay: one root, each class also a builtin.

Every error a user can cause (a bad log, a bad configuration, an unwritable output) is an
:class:`AsreplayError`; the CLI maps each family to an exit code (see ``EXIT_CODES``).
"""

from __future__ import annotations


class AsreplayError(Exception):
    """Root of every error asreplay raises on purpose."""

    exit_code = 1


def one_line(text: str) -> str:
    """``text`` on one line: the lines of a library's message embedded in ours joined by "; ".

    Parameters
    ----------
    text : str
        A message, possibly over several lines.

    Returns
    -------
    str
        Its non-empty lines, stripped, joined by ``"; "``.
    """
    return "; ".join(part.strip() for part in str(text).splitlines() if part.strip())


class _OneLine:
    """An error a user reads on one line, whatever a library put into its message."""

    def __str__(self) -> str:
        return one_line(super().__str__())


class ConfigError(_OneLine, AsreplayError, ValueError):
    """A configuration key is unknown, mistyped or out of its physical range."""

    exit_code = 2


class InputError(_OneLine, AsreplayError, ValueError):
    """Input data is unusable: names the file, channel and first bad sample where known."""

    exit_code = 3


class ModelInputError(InputError):
    """Arrays handed to a model are non-finite, mismatched or out of range."""


class SessionError(InputError):
    """A session log cannot be imported (format, mapping, units, timing)."""


class MissingChannelError(SessionError, KeyError):
    """A required canonical channel is absent; the message lists what the file has."""

    def __str__(self) -> str:  # KeyError would quote the message
        return one_line(str(self.args[0])) if self.args else ""


class ImplausibleSessionError(SessionError):
    """A session imported cleanly but fails a physical plausibility check
    (:mod:`importers.plausibility`): gravity left in, impossible magnitudes, contradicting units."""


class OutputError(AsreplayError, OSError):
    """An output cannot be written (permissions, disk full, existing file)."""

    exit_code = 4


class ClusterError(AsreplayError, ConnectionError):
    """The dask cluster cannot be reached or lost every worker (exit 1)."""

    exit_code = 1


EXIT_CODES = {
    "ok": 0,
    "failure_or_regression": 1,
    "usage_or_config": 2,
    "bad_input": 3,
    "output": 4,
    "interrupted": 130,
}
