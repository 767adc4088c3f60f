"""A real dask scheduler and workers, started as separate processes on 127.0.0.1 (tests)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path

BIN = Path(sys.executable).parent


class DaskProcesses:
    """``dask scheduler`` and ``n_workers`` × ``dask worker --nthreads 1``, each its own process
    group; :meth:`stop` ends them (the fixtures call it whatever the test did).

    ``nanny``: workers under a nanny (dask's default, a daemonic worker process unless the
    environment says otherwise) instead of ``--no-nanny``; ``env``: added to the workers'
    environment. Waits are generous: a loaded machine or a fresh clone (cold numba caches) is
    slow to start processes, and nothing here depends on how fast they are.
    """

    START_TIMEOUT_S = 240.0

    def __init__(
        self,
        root: Path,
        n_workers: int,
        *,
        nanny: bool = False,
        env: Mapping[str, str] | None = None,
    ) -> None:
        self.root = root
        self.file = root / "scheduler.json"
        env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False", **(env or {})}
        self.workers: list[subprocess.Popen[bytes]] = []
        try:
            self._start(n_workers, nanny, env)
        except BaseException:
            self.stop()  # nothing started here outlives a failed start
            raise

    def _start(self, n_workers: int, nanny: bool, env: Mapping[str, str]) -> None:
        root = self.root
        self.scheduler = subprocess.Popen(
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(self.file),
            ],
            stdout=subprocess.DEVNULL,
            stderr=open(root / "scheduler.log", "w"),  # noqa: SIM115
            env=env,
            start_new_session=True,
        )
        self.address = self._scheduler_address(time.monotonic() + self.START_TIMEOUT_S)
        self.workers = [
            subprocess.Popen(
                [
                    str(BIN / "dask"),
                    "worker",
                    self.address,
                    "--nthreads",
                    "1",
                    "--nanny" if nanny else "--no-nanny",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                    "--name",
                    f"w{i}",
                ],
                stdout=subprocess.DEVNULL,
                stderr=open(root / f"worker{i}.log", "w"),  # noqa: SIM115
                env=env,
                start_new_session=True,
            )
            for i in range(n_workers)
        ]
        from distributed import Client

        with Client(self.address, timeout=self.START_TIMEOUT_S) as c:
            c.wait_for_workers(n_workers, timeout=self.START_TIMEOUT_S)

    def kill_worker(self, i: int) -> None:
        os.killpg(self.workers[i].pid, signal.SIGKILL)
        self.workers[i].wait(timeout=30)

    def kill_a_busy_worker(self) -> int:
        """SIGKILL a worker that is running a task now (the first one when none is: the test
        then covers a worker lost between tasks); its index."""
        from distributed import Client

        with Client(self.address, timeout=self.START_TIMEOUT_S) as c:
            names = {a: str(w["name"]) for a, w in c.scheduler_info()["workers"].items()}
            busy = [names[a] for a, keys in c.processing().items() if keys and a in names]
        index = int(busy[0][1:]) if busy else 0  # names are w0, w1, ...
        self.kill_worker(index)
        return index

    def stop(self) -> None:
        scheduler = getattr(self, "scheduler", None)
        procs = [*self.workers, *([scheduler] if scheduler is not None else [])]
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)

    def _scheduler_address(self, deadline: float) -> str:
        """The address in the scheduler file, once the file is whole (it is not written
        atomically: a half-written file is read again)."""
        while time.monotonic() < deadline:
            if self.scheduler.poll() is not None:
                break
            try:
                return str(json.loads(self.file.read_text())["address"])
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        raise AssertionError(
            "the dask scheduler did not start: " + (self.root / "scheduler.log").read_text()
        )
