"""The Rerun viewer processes asreplay starts: the native viewer and the web server (issue #5).

Rerun-free: the viewer is the ``rerun`` executable shipped in the rerun-sdk wheel (package
``rerun_cli``), started as a child process bound to 127.0.0.1; ``replay.rerun_log`` then streams
the recording to it over gRPC.

Analytics: the viewer processes started here get ``CI=1`` (the switch Rerun 0.46 reads to turn
its analytics off) and no ``FORCE_RERUN_ANALYTICS``.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import IO

from replay.errors import OutputError
from replay.rerun_plan import RecordingInfo

__all__ = [
    "SAVE_HINT",
    "WebViewer",
    "check_viewer_can_open",
    "child_env",
    "free_port",
    "has_display",
    "log_tail",
    "rerun_executable",
    "start_process",
]

SAVE_HINT = (
    "Write the recording instead with `--save-rrd FILE.rrd` and open it where there is a screen "
    "(`rerun FILE.rrd`), or use `--serve` for the web viewer."
)


@dataclass
class WebViewer:
    """A web viewer served on localhost by a ``rerun --serve-web`` process this module started."""

    url: str
    grpc_url: str
    process: subprocess.Popen[bytes]
    info: RecordingInfo

    def wait(self) -> int:
        """Block until the server exits or Ctrl-C; stop it on Ctrl-C. Returns its exit code."""
        try:
            return self.process.wait()
        except KeyboardInterrupt:
            self.stop()
            return 130

    def stop(self, timeout_s: float = 5.0) -> None:
        """Terminate the server process (this one only, by its pid).

        Parameters
        ----------
        timeout_s : float
            How long to wait for it to exit before killing it [s].
        """
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)


def rerun_executable() -> str:
    """The viewer binary shipped in the rerun-sdk wheel (``rerun_cli``), else ``rerun`` on PATH."""
    candidates: list[str] = []
    try:
        # lazy: a third-party locator, only needed when a viewer is started
        import rerun_cli

        base = os.path.dirname(rerun_cli.__file__)
        candidates += [
            os.path.join(base, "Rerun.app", "Contents", "MacOS", "Rerun"),
            os.path.join(base, "rerun"),
            os.path.join(base, "rerun.exe"),
        ]
    except ImportError:  # pragma: no cover - the wheel always ships it
        pass
    for c in candidates:
        if os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    found = shutil.which("rerun")
    if found:
        return found
    raise OutputError(
        "the Rerun viewer executable was not found (rerun-sdk installs it as `rerun`); "
        "write the recording with --save-rrd FILE.rrd instead"
    )


def child_env(extra: Mapping[str, str] | None) -> dict[str, str]:
    """The environment of a viewer process: ours, analytics off, plus ``extra``.

    Parameters
    ----------
    extra : mapping or None
        Variables to add or override.
    """
    env = dict(os.environ)
    env["CI"] = "1"  # Rerun 0.46 turns its viewer analytics off when CI is set
    env.pop("FORCE_RERUN_ANALYTICS", None)
    if extra:
        env.update(extra)
    return env


def check_viewer_can_open(env: Mapping[str, str] | None = None) -> None:
    """Raise the ``spawn_viewer`` error now, before a long run, when no window can open.

    Parameters
    ----------
    env : mapping, optional
        Extra environment the viewer would get.
    """
    if not has_display(env):
        raise OutputError(
            "cannot open the Rerun viewer: there is no display (neither DISPLAY nor "
            f"WAYLAND_DISPLAY is set). {SAVE_HINT}"
        )


def has_display(env: Mapping[str, str] | None = None) -> bool:
    """Whether a window can open (Linux: DISPLAY or WAYLAND_DISPLAY; other systems: yes).

    Parameters
    ----------
    env : mapping, optional
        Extra environment the viewer would get.
    """
    if not sys.platform.startswith("linux"):
        return True
    merged = {**os.environ, **(env or {})}
    return bool(merged.get("DISPLAY") or merged.get("WAYLAND_DISPLAY"))


def free_port(preferred: int = 0) -> int:
    """``preferred`` if it is free on 127.0.0.1, else a free port (0: any free port).

    Parameters
    ----------
    preferred : int
        The port to try first.
    """
    for candidate in (preferred, 0) if preferred else (0,):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", candidate))
            except OSError:
                continue
            return int(s.getsockname()[1])
    raise OutputError("no free TCP port on 127.0.0.1 for the Rerun viewer")  # pragma: no cover


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def log_tail(log: IO[bytes], limit: int = 1500) -> str:
    """The viewer's own words on why it stopped: its error lines, else its last lines.

    Parameters
    ----------
    log : binary file
        The log file the process wrote.
    limit : int
        At most this many characters.
    """
    try:
        log.flush()
        log.seek(0)
        text = _ANSI.sub("", log.read().decode("utf-8", "replace"))
    except (OSError, ValueError):
        return ""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower()]
    return "\n".join(errors or lines[-5:])[-limit:]


#: Viewer processes this program started, with their log files (kept open for them).
CHILDREN: list[tuple[subprocess.Popen[bytes], IO[bytes]]] = []


def start_process(
    args: list[str],
    ports: Sequence[int],
    what: str,
    env: Mapping[str, str] | None,
    timeout_s: float,
    hint: str,
) -> tuple[subprocess.Popen[bytes], IO[bytes]]:
    """Start a viewer process and wait until it listens on every port of ``ports``.

    Parameters
    ----------
    args : list of str
        The command line (the executable first).
    ports : sequence of int
        Ports on 127.0.0.1 it must listen on.
    what : str
        Its name in error messages.
    env : mapping or None
        Extra environment (see :func:`child_env`).
    timeout_s : float
        How long to wait for the ports [s].
    hint : str
        What the user can do instead, appended to errors.

    Raises
    ------
    OutputError
        It cannot start, exits at start, or does not listen in time (its log says why).
    """
    log = tempfile.TemporaryFile(prefix="asreplay-rerun-")  # noqa: SIM115 - lives with the child
    try:
        proc = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=log,
            env=child_env(env),
            start_new_session=True,  # Ctrl-C in the terminal does not take the viewer down
        )
    except OSError as exc:
        log.close()
        raise OutputError(f"cannot start {what} ({args[0]}): {exc}; {hint}") from exc
    deadline = time.monotonic() + timeout_s
    pending = list(ports)
    while pending:
        code = proc.poll()
        if code is not None:
            detail = log_tail(log)
            log.close()
            raise OutputError(
                f"{what} exited at start (code {code}){': ' + detail if detail else ''}\n{hint}"
            )
        try:
            with socket.create_connection(("127.0.0.1", pending[0]), timeout=0.2):
                pending.pop(0)
                continue
        except OSError:
            pass
        if time.monotonic() > deadline:
            proc.kill()
            proc.wait(5)
            detail = log_tail(log)
            log.close()
            raise OutputError(
                f"{what} did not listen on 127.0.0.1:{pending[0]} within {timeout_s:.0f} s"
                f"{': ' + detail if detail else ''}\n{hint}"
            )
        time.sleep(0.1)
    CHILDREN.append((proc, log))  # referenced for the program's life: no "still running" warning
    return proc, log


def viewer_args(grpc_port: int, memory_limit: str, headless: bool) -> list[str]:
    """The command line of the native viewer listening for a stream on ``grpc_port``.

    Parameters
    ----------
    grpc_port : int
        Port of its gRPC server on 127.0.0.1.
    memory_limit : str
        Its memory limit (Rerun syntax: ``75%``, ``16GiB``).
    headless : bool
        Without a window (``--headless``).
    """
    return [
        rerun_executable(),
        "--bind",
        "127.0.0.1",
        "--port",
        str(grpc_port),
        "--memory-limit",
        memory_limit,
        "--hide-welcome-screen",
        "--expect-data-soon",
        *(["--headless"] if headless else []),
    ]


def web_server_args(grpc_port: int, web_port: int, server_memory_limit: str) -> list[str]:
    """The command line of ``rerun --serve-web`` on 127.0.0.1.

    Parameters
    ----------
    grpc_port : int
        Port of its gRPC proxy.
    web_port : int
        Port of the web viewer.
    server_memory_limit : str
        The server's memory limit (Rerun syntax).
    """
    return [
        rerun_executable(),
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(web_port),
        "--server-memory-limit",
        server_memory_limit,
    ]
