"""Running a campaign's scenarios: in this process, on a process pool, or on a Dask cluster.

Results come back in scenario order and are identical bit for bit whatever the
executor or the number of workers (each run draws from its own seeded generator).
A Monte Carlo campaign is drawn inside the workers (a chunk is a seed and a range of
run indices), at most a few chunks are in flight, and Ctrl-C stops the workers at
once: the process pool's workers are terminated (they ignore SIGINT, the parent decides:
:mod:`~remus_control.pools`), dask and user-given executors have their pending work cancelled.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import threading
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

from .campaign import fly, fly_many
from .dask_executor import DaskExecutor
from .designs import Design, as_design, design_from_table, load_design
from .errors import ArgumentError, DesignError, UsageError
from .lanes import lane_width
from .memo import DigestMemo
from .pools import can_fork, process_pool
from .scenarios import MonteCarlo

__all__ = [
    "run_campaign",
    "iter_campaign",
    "process_pool",
    "available_memory",
    "flown_autopilot",
    "available_cores",
    "fly_many_across",
    "flights_across",
    "forked_map",
    "can_fork",
    "chunk_bounds",
    "chunk_plan",
]


@lru_cache(maxsize=4)
def _worker_design(path: str, digest: str):
    d = load_design(path)
    if d.digest != digest:
        raise DesignError("the design file changed during the campaign", where=path)
    return d, d.build_flown()


#: Designs held in Python (``Design.with_params``), built once per process by the digest of their table.
_HELD: DigestMemo = DigestMemo(4)


def _design_of(path: str, digest: str, table: dict | None = None):
    """The design and its autopilot as it flies: of the file at ``path`` (``digest`` its SHA-256), or, given
    ``table`` (``Design.raw``), of that table as held in Python; forked workers inherit what this process built."""
    if table is None:
        return _worker_design(path, digest)

    def build():
        d = design_from_table(table, path, digest)
        return d, d.build_flown()

    key = hashlib.sha256(json.dumps([path, digest, table], sort_keys=True, default=repr).encode()).hexdigest()
    return _HELD.get(key, build)


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it, else the machine's count).

    The command line's default number of workers for a report batch and a verification campaign.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no sched_getaffinity (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def available_memory() -> int | None:
    """Bytes of memory the machine can give without swapping (Linux's ``MemAvailable``); None where it does not say."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("MemAvailable:"))
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def flown_autopilot(design, held: bool = False):
    """A loaded design's autopilot as it flies (``Design.build_flown``), built once per process and file content.

    The one this process's campaign runs of that file fly (forked workers inherit it): a
    campaign's margins are read from it rather than from a second build (an H-infinity
    schedule's twelve syntheses). A file that changed since ``design`` was read raises
    :class:`~remus_control.errors.DesignError`, as a campaign's workers do. ``held=True``:
    the design as held in Python (its ``raw`` table), the one :func:`iter_campaign` flies given the design.
    """
    return _design_of(str(Path(design.path).resolve()), design.digest, design.raw if held else None)[1]


#: One chunk flies at a time in a process: casadi's solvers (the trim's Newton method) and the compiled loops' work
#: arrays are not safe to share between threads (a thread pool or a Dask worker's threads crashed in the trim).
_FLYING = threading.RLock()  # re-entrant: a chunk that started a campaign of its own would not deadlock


def _run_chunk(path: str, digest: str, source, start: int, stop: int, table: dict | None = None) -> list[dict]:
    """Fly runs ``start..stop-1`` of ``source`` (a :class:`MonteCarlo` or the chunk's own scenarios), of the file
    at ``path`` or of the design ``table`` held in Python; one chunk at a time in a process (:data:`_FLYING`)."""
    with _FLYING:
        design, ap = _design_of(path, digest, table)
        scenarios = source.draw(design, start, stop) if isinstance(source, MonteCarlo) else source
        return fly_many(design, ap, scenarios)


def chunk_bounds(n: int, size: int, workers: int = 1, step: int = 1) -> Iterator[tuple[int, int]]:
    """``(start, stop)`` of a campaign's chunks: ``size`` runs each, smaller over the last runs when on workers.

    With ``workers`` > 1 no chunk is more than the runs left over twice the workers (in whole
    multiples of ``step``, the lane width): the chunks shrink as the campaign ends, so the
    workers finish together rather than one flying the last full chunk alone (guided
    self-scheduling). Where a run flies does not change its result.
    """
    a = 0
    while a < n:
        k = size
        if workers > 1:
            share = math.ceil(math.ceil((n - a) / (2 * workers)) / step) * step
            k = min(size, max(step, share))
        b = min(n, a + k)
        yield a, b
        a = b


def chunk_plan(n: int, jobs: int, chunk: int | None = None, pool: bool = True) -> tuple[Iterator[tuple[int, int]], int]:
    """A campaign of ``n`` runs in chunks: their ``(start, stop)`` (:func:`chunk_bounds`) and the workers they keep busy.

    By default about four chunks a worker, at most 64 runs each, in whole lane widths
    (:mod:`~remus_control.lanes`); ``chunk`` fixes their size. On a ``pool`` of this machine's
    processes no worker is left without a chunk, and the last chunks shrink.
    """
    size = chunk or max(1, min(64, math.ceil(n / (jobs * 4))))
    width = lane_width() if chunk is None else 1
    if width > 1:
        size = math.ceil(size / width) * width  # whole lane calls (remus_control.lanes)
    workers = (min(jobs, math.ceil(n / size)) if n else 1) if pool else jobs  # a few chunks fly in fewer processes
    return chunk_bounds(n, size, workers if pool and chunk is None else 1, width), workers


def _tasks(path: str, digest: str, source, bounds, table: dict | None):
    """The chunks of a campaign, made one at a time as they are submitted."""
    for a, b in bounds:
        yield (path, digest, source if isinstance(source, MonteCarlo) else list(source[a:b]), a, b, table)


def _in_order(submit, tasks, window: int, cancel):
    """Submit tasks keeping at most ``window`` in flight; yield their results in task order.

    ``submit(task)`` returns a future (``.result()``: concurrent.futures' or dask's); on any
    exception, Ctrl-C included, ``cancel(pending)`` stops the rest before the exception goes on.
    """
    pending: deque = deque()
    try:
        for task in tasks:
            pending.append(submit(task))
            if len(pending) >= window:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    except BaseException:
        cancel(list(pending))
        raise


def iter_campaign(
    design_file: str | Path | Design,
    scenarios,
    *,
    jobs: int = 1,
    executor: str | Executor = "process",
    scheduler: str | None = None,
    scheduler_timeout: float = 10.0,
    progress: bool = False,
    chunk: int | None = None,
) -> Iterator[dict]:
    """Fly every scenario, yielding each run's result in scenario order (identical for any ``jobs`` or executor).

    Nothing per run is kept: a campaign of any size runs in flat memory when the caller
    folds the results as they come (:func:`run_campaign` keeps them in a list).

    Parameters
    ----------
    design_file : path or Design
        Workers load a file by its path (it must not change during the campaign); a
        :class:`~remus_control.designs.Design` flies as held in Python (``Design.with_params``):
        its table goes to the workers, and forked ones inherit the autopilot built here.
    scenarios : list of Scenario, or MonteCarlo
        A list is shipped to the workers chunk by chunk; a :class:`MonteCarlo` is
        drawn inside the workers, so nothing per run exists up front.
    jobs : int
        Worker processes (``executor="process"``); 1 runs in this process.
    executor : ``"process"``, ``"dask"`` or a ``concurrent.futures.Executor``
        A process flies one chunk at a time, whatever its threads (casadi's solvers and the compiled
        loops are not shared between threads): a thread pool or a Dask worker's extra threads add no speed.
    scheduler : str
        Address of the dask scheduler (``executor="dask"``).
    scheduler_timeout : float
        Seconds to wait for that scheduler before giving up (one clear error).
    progress : bool
        Show a progress bar (tqdm).

    Ctrl-C stops the workers at once (process pool: terminated; dask and a given
    executor: pending work cancelled) and re-raises ``KeyboardInterrupt``.
    """
    from tqdm import tqdm

    if not (isinstance(jobs, int) and jobs >= 1):
        raise ArgumentError(f"must be an integer >= 1, got {jobs!r}", where="jobs")
    held = isinstance(design_file, Design)
    design = as_design(design_file, "design_file")
    path, digest, table = str(Path(design.path).resolve()), design.digest, design.raw if held else None
    n = len(scenarios)
    bounds, workers = chunk_plan(n, jobs, chunk, pool=executor == "process")
    tasks = _tasks(path, digest, scenarios, bounds, table)
    window = 2 * workers + 2
    bar = tqdm(total=n, desc=f"verify {design.name}", unit="run", disable=not progress)
    try:
        if executor == "dask":
            if not scheduler:
                raise UsageError("needs --scheduler ADDRESS", where="--executor dask")
            ex = DaskExecutor(scheduler, _run_chunk, scheduler_timeout)
            try:
                for res in _in_order(ex.submit, tasks, max(window, 16), ex.cancel):
                    bar.update(len(res))
                    yield from res
            finally:
                ex.close()
        elif isinstance(executor, Executor):
            submit = lambda task: executor.submit(_run_chunk, *task)  # noqa: E731
            cancel = lambda futs: [f.cancel() for f in futs]  # noqa: E731
            for res in _in_order(submit, tasks, window, cancel):
                bar.update(len(res))
                yield from res
        elif executor != "process":
            raise ArgumentError(f"must be 'process', 'dask' or a concurrent.futures.Executor, got {executor!r}", where="executor")
        elif workers > 1:
            from .closedloop import prepare

            prepare(_design_of(path, digest, table)[1], lanes=True)  # forked workers inherit the compiled loops
            pool = process_pool(workers)
            flown = False
            try:
                submit = lambda task: pool.submit(_run_chunk, *task)  # noqa: E731
                for res in _in_order(submit, tasks, window, lambda _: pool.stop(False)):
                    bar.update(len(res))
                    yield from res
                flown = True
            finally:
                pool.stop(flown)
        else:
            for task in tasks:
                res = _run_chunk(*task)
                bar.update(len(res))
                yield from res
    finally:
        bar.close()


def run_campaign(design_file: str | Path | Design, scenarios, **kw) -> list[dict]:
    """Every run's result of :func:`iter_campaign`, in scenario order, as a list (same arguments)."""
    return list(iter_campaign(design_file, scenarios, **kw))


#: What :func:`forked_map`'s workers call, by token: set just before their pool forks (they inherit it), removed after.
_INHERITED: dict[int, Callable[[int], object]] = {}


def _call_inherited(task: tuple[int, int]):
    token, k = task
    return _INHERITED[token](k)


@contextmanager
def forked_map(func: Callable[[int], object], n: int, jobs: int = 1):
    """Start ``func(0)``, ..., ``func(n - 1)`` on up to ``jobs`` forked workers; yields a function that waits
    for their results, in order.

    The workers inherit ``func`` through ``fork``: it may be a closure over anything this
    process holds (a report's autopilot, its figures' data); only ``k`` and the results are
    pickled. Each worker takes the next ``k`` as it is free, so a long call does not hold
    up the rest. This process goes on with other work until it calls the function
    yielded; leaving the block stops what is still running. With ``jobs`` 1, ``n`` at most
    1 or no ``fork`` (see :func:`can_fork`), the calls run in this process, in order, when
    that function is called.
    """
    if jobs <= 1 or n <= 1 or not can_fork():
        yield functools.cache(lambda: [func(k) for k in range(n)])
        return
    with _inheriting_pool(func, min(jobs, n)) as (token, pool, done):
        running = pool.imap(_call_inherited, [(token, k) for k in range(n)])  # dispatched at once
        yield functools.cache(lambda: done.append(list(running)) or done[0])  # a worker's error raises here


@contextmanager
def _inheriting_pool(func: Callable[[int], object], workers: int):
    """A pool of ``workers`` forked once ``func`` is registered: yields its token, the pool and a list the caller fills
    once every result is in; then the pool's workers leave as told, else they are terminated
    (:meth:`~remus_control.pools.WorkerPool.stop`)."""
    token = max(_INHERITED, default=0) + 1
    _INHERITED[token] = func
    done: list = []
    try:
        pool = process_pool(workers)
        try:
            yield token, pool, done
        finally:
            pool.stop(bool(done))
    finally:
        del _INHERITED[token]


@contextmanager
def flights_across(design, autopilot, scenarios, jobs: int = 1, along: list[Callable[[], object]] = ()):
    """Start :func:`fly_many_across`'s flights now, or the calls ``along`` if the flights stay here; yields a
    function that waits for both and returns ``(runs, the calls' results)``, each in order.

    The workers (:func:`forked_map`) run while this process goes on with other work (a
    report's own margins and manoeuvres) until it calls the function yielded. An autopilot
    whose step calls a solver has its scenarios flown on the workers, and the calls made
    here, when that function is called, before it waits: analysing such an autopilot can
    need set-up each process would repeat (an NMPC's KKT functions: 2.4 s), and the
    workers have the flights. Otherwise (see :func:`fly_many_across`: a linear autopilot's
    runs, in SIMD lanes) the scenarios fly here, when that function is called, while the
    workers make the calls. With ``jobs`` 1 everything runs here, then. Leaving the block
    stops whatever is still running.
    """
    from .closedloop import prepare, solver_in_loop

    scenarios, along = list(scenarios), list(along)
    here = jobs <= 1 or len(scenarios) <= 1 or not can_fork() or not solver_in_loop(autopilot)
    if not here:
        prepare(autopilot)  # compiled (or loaded) once, here: the workers inherit the loop
    tasks = along if here else [functools.partial(fly, design, autopilot, sc) for sc in scenarios]
    with forked_map(lambda k: tasks[k](), len(tasks), jobs) as done:

        @functools.cache
        def results() -> tuple[list[dict], list]:
            if here:
                return fly_many(design, autopilot, scenarios), done()
            made = [call() for call in along]  # first: made while the workers fly
            return done(), made

        yield results


def fly_many_across(design, autopilot, scenarios, jobs: int = 1) -> list[dict]:
    """:func:`~remus_control.campaign.fly_many` on up to ``jobs`` forked workers: the same results, in order.

    For an autopilot this process built (a report's), which a campaign's workers could not
    rebuild from a file: the workers inherit it through ``fork`` and take the scenarios one
    at a time, so a long run does not hold up the rest. A run's result does not depend on
    where it flies, so the results are those of :func:`~remus_control.campaign.fly_many`
    here, bit for bit. Only an autopilot whose step calls a solver (an MPC's or NMPC's QP:
    up to half a second a run, the NMPC's) goes to workers; the others' runs go side by side in
    SIMD lanes (:mod:`~remus_control.lanes`), and a report's whole steps set of them costs a
    few tenths of a second, about what forking would (measured: no gain). Flown in this
    process also when ``jobs`` is 1, for one scenario, inside a pool's worker (which may not
    fork its own) and where ``fork`` is not available. :func:`flights_across` starts them
    and lets this process work while they fly.
    """
    with flights_across(design, autopilot, scenarios, jobs) as results:
        return results()[0]
