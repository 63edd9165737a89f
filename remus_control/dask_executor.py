"""A campaign's chunks on a dask.distributed cluster: the executor interface :func:`~remus_control.executors.iter_campaign`
submits them through (dask is imported only here, when a campaign asks for it)."""

from __future__ import annotations

import warnings
from collections.abc import Callable

from .errors import ThreadedWorkersWarning, UsageError

__all__ = ["DaskExecutor"]


class DaskExecutor:
    """Submit ``run(*task)`` to the dask scheduler at ``address``; cancel what is pending; close the client.

    Workers with several threads give the same results (a worker process flies one chunk at a time) at a
    fraction of the throughput they seem to offer: a :class:`~remus_control.errors.ThreadedWorkersWarning` says so.
    """

    def __init__(self, address: str, run: Callable, timeout: float = 10.0):
        try:
            from dask.distributed import Client
        except ImportError:
            raise UsageError(
                "the dask executor needs dask.distributed: pip install 'remus-control[dask]'", where="--executor dask"
            ) from None
        try:
            self.client = Client(address, timeout=timeout)
        except (OSError, ValueError, TypeError) as exc:
            raise UsageError(f"cannot reach a dask scheduler there: {exc}", where=f"--scheduler {address}") from None
        self.run = run
        threaded = [n for n in self.client.nthreads().values() if n > 1]
        if threaded:
            who = "1 of the cluster's workers runs" if len(threaded) == 1 else f"{len(threaded)} of the cluster's workers run"
            warnings.warn(
                f"{who} up to {max(threaded)} threads, and a worker process flies one chunk at a time: "
                "start them with one thread each (threads_per_worker=1; dask worker --nthreads 1)",
                ThreadedWorkersWarning,
                stacklevel=3,
            )

    def submit(self, task):
        return self.client.submit(self.run, *task, pure=False)

    def cancel(self, futures) -> None:
        if futures:
            self.client.cancel(futures)

    def close(self) -> None:
        self.client.close()
