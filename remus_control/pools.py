"""Worker processes for a campaign, a report batch or a search: forked, and stopped at once without hanging.

A pool (:func:`process_pool`) is a :class:`concurrent.futures.ProcessPoolExecutor`, forked
where possible so that its workers inherit this process's compiled loops and autopilots.
Workers leave Ctrl-C to the parent. A pool stopped before every result is in (a worker's
error, Ctrl-C, SIGTERM) has its workers terminated; a worker told to stop while it writes a
result finishes that write first (:func:`_stop_worker`), so it leaves neither the result
queue's lock held nor half a message in its pipe. ``multiprocessing.Pool.terminate``, used
before, could wait for ever on such a lock (CPython; ``benchmarks/bench_pool_stop.py``).
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator

from .errors import WorkerError

__all__ = ["WorkerPool", "process_pool", "can_fork"]

#: The signals that stop a command: Ctrl-C, and SIGTERM where there is one.
_STOPS = frozenset(s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)) if s is not None)

#: Seconds a worker told to stop may take to finish writing a result: a write whose reader has gone is not waited for.
_WRITE_GRACE = 2.0

#: Seconds a terminated worker may take to end (a long call into compiled code runs to its end first) before it is killed.
_KILL_AFTER = 5.0

#: Seconds between a worker's looks at whether the process that made it is still there.
_WATCH_EVERY = 0.2

#: Set in a pool's workers (:func:`_worker_start`): a worker does not fork workers of its own.
_IN_WORKER = False

#: Held while a pool starts its workers: they are told from other processes by appearing then (another thread's pool
#: starting at the same time would otherwise be taken for part of this one, and stopped with it).
_STARTING = threading.Lock()

#: In a worker: when it was told to stop (monotonic seconds), and the code of the queue write it must not leave half-done.
_stop_asked: float | None = None
_write_code = None

#: In a worker: set once the process that made it is gone (no one will read a result it writes).
_parent_gone = False


def can_fork() -> bool:
    """True where this process may fork workers: ``fork`` exists and this is not a pool's worker."""
    import multiprocessing as mp

    return "fork" in mp.get_all_start_methods() and not _IN_WORKER and not mp.current_process().daemon


def _writing(frame) -> bool:
    """Whether ``frame`` (a signal handler's) is inside a result queue's write (``SimpleQueue.put``)."""
    while frame is not None:
        if frame.f_code is _write_code:
            return True
        frame = frame.f_back
    return False


def _stop_worker(signum, frame) -> None:
    """A worker's SIGTERM (and the alarm it sets itself): end now, or, in the middle of writing a result its parent will
    read, as soon as the write is whole (looked at again every 2 ms, for at most :data:`_WRITE_GRACE` s)."""
    global _stop_asked
    if _stop_asked is None:
        _stop_asked = time.monotonic()
    if not _parent_gone and _writing(frame) and time.monotonic() - _stop_asked < _WRITE_GRACE:
        signal.setitimer(signal.ITIMER_REAL, 0.002)
        return
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


def _watch_parent(parent: int) -> None:
    """A worker's watch on the process that made it: once that is gone (killed, even by SIGKILL), the worker is told to
    stop, as its pool would (its queue holds no end of file to wake it: it would wait for work for ever)."""
    global _parent_gone
    while os.getppid() == parent:
        time.sleep(_WATCH_EVERY)
    _parent_gone = True  # a result being written can never be read: end at once
    signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)


def _worker_start(parent: int) -> None:
    """A worker's set-up: Ctrl-C is the parent's to handle, SIGTERM ends it (:func:`_stop_worker`), not the command line's
    handler it inherited, and it ends when ``parent`` (pid) does (:func:`_watch_parent`). The stops were blocked while
    it was forked (:func:`process_pool`); they stay blocked in the watching thread, so they reach the worker's own."""
    global _IN_WORKER, _write_code
    import multiprocessing.queues

    _IN_WORKER = True
    _write_code = multiprocessing.queues.SimpleQueue.put.__code__
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if not hasattr(signal, "pthread_sigmask"):  # Windows: no signals to defer, no parent to watch this way
        return
    signal.signal(signal.SIGTERM, _stop_worker)
    signal.signal(signal.SIGALRM, _stop_worker)
    stops = _STOPS | {signal.SIGALRM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stops)
    threading.Thread(target=_watch_parent, args=(parent,), name="remus-parent-watch", daemon=True).start()
    signal.pthread_sigmask(signal.SIG_UNBLOCK, stops)


class WorkerPool:
    """Worker processes (:func:`process_pool`): submit calls, then :meth:`stop` them (or leave a ``with`` block).

    Parameters
    ----------
    executor : concurrent.futures.ProcessPoolExecutor
        Its workers already started.
    processes : list of multiprocessing.Process
        Those workers.
    """

    def __init__(self, executor, processes: list):
        self.executor = executor
        self.processes = processes
        self.workers = len(processes)
        self._stopped = False

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, kind, value, traceback) -> None:
        self.stop(kind is None)  # left on an exception (Ctrl-C included): terminated

    def submit(self, func: Callable, *args) -> Job:
        """``func(*args)`` on the next free worker: its :class:`Job`."""
        return Job(self.executor.submit(func, *args), self)

    def imap(self, func: Callable, items: Iterable) -> Iterator:
        """``func(item)`` for every item, all submitted now; their results in order (a call's error raises there)."""
        jobs = [self.submit(func, item) for item in items]
        return (job.result() for job in jobs)

    def map(self, func: Callable, items: Iterable) -> list:
        """The results of ``func(item)`` for every item, in order, in about four batches a worker (as ``Pool.map``)."""
        from concurrent.futures.process import BrokenProcessPool

        items = list(items)
        size = max(1, math.ceil(len(items) / (4 * self.workers)))
        try:
            return list(self.executor.map(func, items, chunksize=size))
        except BrokenProcessPool as exc:
            raise self.lost() from exc

    def lost(self) -> WorkerError:
        """The error of a worker that ended while it had work (the pool is stopped first, so every exit status is known)."""
        self.stop(False)
        codes = [p.exitcode for p in self.processes]
        code = next((c for c in codes if c not in (None, 0, -signal.SIGTERM)), next((c for c in codes if c), None))
        if code is not None and code < 0:
            name = signal.Signals(-code).name
            why = {
                "SIGKILL": f"killed by {name} (the system's out-of-memory killer sends it, as does kill -9)",
                "SIGTERM": f"ended by {name} (a kill sent to the worker itself)",
            }.get(name, f"crashed with {name}: a bug in compiled code; please report it with the command line")
        else:
            why = f"exited with status {code}" if code is not None else "ended abruptly"
        return WorkerError(f"{why}; its pool was stopped and nothing more was computed", code)

    def stop(self, finished: bool) -> None:
        """End the pool: when every result is in (``finished``), its workers leave as they are told; otherwise they are
        terminated (each ends at once, or once the result it is writing is whole) and killed if they do not end.
        Only the first call does anything."""
        if self._stopped:
            return
        self._stopped = True
        if not finished:
            from multiprocessing.connection import wait

            for p in self.processes:
                p.terminate()
            # waited for by their sentinels: the executor's thread reaps them (two threads' waitpid would race)
            running = {p.sentinel: p for p in self.processes}
            deadline = time.monotonic() + _KILL_AFTER
            while running and (left := deadline - time.monotonic()) > 0:
                for ended in wait(list(running), left):
                    del running[ended]
            for p in running.values():
                p.kill()
        self.executor.shutdown(wait=True, cancel_futures=True)  # one call: a second would not wait for the first


class Job:
    """A call submitted to a :class:`WorkerPool`: :meth:`result` waits for it."""

    def __init__(self, future, pool: WorkerPool):
        self.future = future
        self.pool = pool

    def result(self):
        """The call's result; its error raises here, and a lost worker raises :class:`~remus_control.errors.WorkerError`."""
        from concurrent.futures.process import BrokenProcessPool

        try:
            return self.future.result()
        except BrokenProcessPool as exc:
            raise self.pool.lost() from exc


def process_pool(workers: int) -> WorkerPool:
    """A pool of ``workers`` processes (forked where possible: the workers inherit compiled loops), started now.

    The workers run the caller's BLAS thread count (forked, they inherit it; spawned, they
    inherit the environment's), so a batch computes the same bytes with any number of them:
    the command line runs one thread (:func:`~remus_control.reproducibility.one_blas_thread`).

    A Ctrl-C (or SIGTERM) while the workers are being forked is held until they all are, then
    stops them and is raised: raised between two forks, it would leave the first workers waiting
    for work, and the interpreter's exit waiting for them.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    method = "fork" if "fork" in mp.get_all_start_methods() and os.name == "posix" else "spawn"
    masks = threading.current_thread() is threading.main_thread() and hasattr(signal, "pthread_sigmask")
    # the stops are blocked while it is made (its workers inherit the mask and unblock it once their handlers are set)
    before = signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS) if masks else None
    try:
        with _STARTING:
            known = set(mp.active_children())
            executor = ProcessPoolExecutor(
                workers, mp_context=mp.get_context(method), initializer=_worker_start, initargs=(os.getpid(),)
            )
            try:  # starts the workers (a forked pool starts them all at its first call, a spawned one one a call)
                for started in [executor.submit(int) for _ in range(workers)]:
                    started.result()
            except BaseException:
                executor.shutdown(wait=True, cancel_futures=True)
                raise
            pool = WorkerPool(executor, [p for p in mp.active_children() if p not in known])
    except BaseException:
        if masks:
            signal.pthread_sigmask(signal.SIG_SETMASK, before)
        raise
    try:
        if masks:
            signal.pthread_sigmask(signal.SIG_SETMASK, before)  # a stop that came meanwhile is delivered now,
            time.sleep(0)  # and its handler runs here: KeyboardInterrupt, or the command line's Terminated
    except BaseException:
        pool.stop(False)
        raise
    return pool
