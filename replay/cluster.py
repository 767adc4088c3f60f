"""Where parallel work runs: a dask.distributed cluster, made here or reached by address.

``--cluster local`` (the default) starts a :class:`distributed.LocalCluster` sized to the
machine: one single-threaded worker process per core (the models and schemes are NumPy and
numba code; processes keep one task's timing and memory out of another's). Any other value is
the address of a running scheduler (``tcp://host:8786``), which is how a Slurm or PBS cluster
(dask-jobqueue) or a Kubernetes one (dask-kubernetes) is used: start the scheduler and workers
there, give its address here. Workers need asreplay installed at the same version.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from replay.errors import ClusterError, ConfigError

__all__ = ["FINAL_STATES", "LOCAL", "open_client", "worker_count"]

LOCAL = "local"

FINAL_STATES = frozenset({"finished", "error", "cancelled"})
"""A future's states once dask is done with it. ``as_completed`` may yield a future that is
back to ``"pending"`` or ``"lost"``: it finished, then the worker holding its result was lost
before the caller fetched it, and dask computes it again."""


def _local_workers(workers: int | None) -> int:
    if workers is not None:
        if workers < 1:
            raise ConfigError(f"--workers must be at least 1, got {workers}")
        return workers
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def open_client(
    cluster: str = LOCAL,
    workers: int | None = None,
    *,
    timeout_s: float = 30.0,
    worker_children: bool = False,
) -> Iterator[Any]:
    """A ``distributed.Client`` on ``cluster``, closed (and a local cluster shut down) on exit.

    Parameters
    ----------
    cluster : str
        ``"local"``: a LocalCluster of ``workers`` single-threaded processes (default: the
        cores this process may use). Otherwise a scheduler address, ``tcp://host:port``.
    workers : int, optional
        Local worker processes; with an address, ignored (the cluster has its own).
    timeout_s : float
        How long to wait for a scheduler [s].
    worker_children : bool
        The local workers may start child processes (``nightly`` runs each session in one):
        they are not daemonic processes, dask's default for a nanny's worker.

    Raises
    ------
    ConfigError
        ``workers`` below 1, or an address that is not one.
    ClusterError
        No scheduler answered at the address within ``timeout_s``.
    """
    import dask
    from distributed import Client, LocalCluster

    if cluster == LOCAL:
        n = _local_workers(workers)
        # dask's nanny sets MALLOC_TRIM_THRESHOLD_ in its workers, which turns off glibc's
        # adaptive mmap threshold: every large NumPy array is then mmapped and zero-filled
        # afresh, and a task costs about 1.6x the CPU it takes in one process (measured, see
        # benchmarks/sweep.md). The other settings (one BLAS thread) stay.
        settings: dict[str, Any] = {
            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None
        }
        if worker_children:
            # multiprocessing refuses children to a daemonic process; the nanny still stops
            # its worker when the cluster closes
            settings["distributed.worker.daemon"] = False
        with dask.config.set(settings):
            local = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # no fixed port: another cluster may hold 8787
                silence_logs=logging.ERROR,
                host="127.0.0.1",
            )
        try:
            client = Client(local, timeout=timeout_s)
        except BaseException:
            local.close()
            raise
        try:
            yield client
        finally:
            client.close()
            local.close()
        return
    if "://" not in cluster and ":" not in cluster:
        raise ConfigError(
            f"--cluster {cluster!r} is neither 'local' nor a scheduler address (tcp://host:port)"
        )
    try:
        client = Client(cluster, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(
            f"--cluster {cluster}: no dask scheduler answered within {timeout_s:g} s ({exc})"
        ) from None
    try:
        yield client
    finally:
        client.close()


def worker_count(client: Any) -> int:
    """Worker threads the client's scheduler has right now (at least 1).

    Parameters
    ----------
    client : distributed.Client
        A client of a running scheduler.

    Returns
    -------
    int
        Total threads of its workers, at least 1 (none have joined yet: 1).
    """
    info = client.scheduler_info()
    return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))
