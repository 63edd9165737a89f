"""Worker pools (remus_control.pools): their results, and stops that end, whatever a worker was doing."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import remus_control.executors as ex
import remus_control.pools as pools

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not ex.can_fork(), reason="forks its workers")

STOPPED_WHILE_WRITING = """
import sys, time
import remus_control.executors as ex
def call(k):
    if k == 0:
        raise ValueError("a worker's error")
    time.sleep(0.001)
    return bytes(4 << 20)  # a pipe holds 64 kB: the stop lands while this is written
for i in range(int(sys.argv[1])):
    try:
        with ex.forked_map(call, 4, jobs=2) as results:
            results()
    except ValueError:
        pass
    print(i + 1, flush=True)
"""


def test_pools_stopped_while_a_worker_writes_a_large_result_end():
    """A pool stopped on one worker's error while the other writes a large result: before, ``Pool.terminate`` killed
    that worker mid-write and waited for ever on the result queue (hung within the first 1-6 of 400 such pools,
    ``benchmarks/bench_pool_stop.py``). Now each worker finishes its write before it ends: every pool ends, and
    nothing is printed."""
    n = 15
    try:
        done = subprocess.run(
            [sys.executable, "-c", STOPPED_WHILE_WRITING, str(n)], cwd=ROOT, capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
        pytest.fail(f"hung after {(out.split() or ['0'])[-1]} of {n} pools")
    assert done.returncode == 0 and done.stdout.split()[-1] == str(n), done.stderr[-2000:]
    assert done.stderr == ""


def _pid(_):
    return os.getpid()


def _square(k):
    return k * k


def test_a_pools_map_and_imap_give_results_in_order_and_its_stop_leaves_no_worker():
    with pools.process_pool(2) as pool:
        assert pool.workers == 2 and len({p.pid for p in pool.processes}) == 2
        assert pool.map(_square, range(37)) == [k * k for k in range(37)]
        assert list(pool.imap(_square, range(5))) == [0, 1, 4, 9, 16]
        assert set(pool.map(_pid, range(40))) <= {p.pid for p in pool.processes}  # its calls ran on its workers
    assert all(p.exitcode == 0 for p in pool.processes)  # they left as told
    pool.stop(False)  # a second stop does nothing
    assert all(p.exitcode == 0 for p in pool.processes)
    with pytest.raises(KeyError), pools.process_pool(2) as pool:
        pool.submit(_square, 3).result()
        raise KeyError("left on an error")
    # terminated, or (idle) told to leave as the pool shut down: none left running
    assert {p.exitcode for p in pool.processes} <= {0, -signal.SIGTERM} and not any(p.is_alive() for p in pool.processes)


def _deaf(_):
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})  # a call that will not be stopped
    time.sleep(60)


def test_a_worker_that_does_not_end_when_terminated_is_killed(monkeypatch):
    """A stopped pool's worker stuck where SIGTERM does not reach it (a long call into compiled code) is killed after
    the grace period, rather than the stop waiting for its call to end."""
    monkeypatch.setattr(pools, "_KILL_AFTER", 0.5)
    pool = pools.process_pool(2)
    pool.submit(_deaf, 0)
    time.sleep(0.5)  # the call is under way
    t0 = time.monotonic()
    pool.stop(False)
    assert time.monotonic() - t0 < 10
    deaf, idle = sorted(pool.processes, key=lambda p: p.exitcode != -signal.SIGKILL)
    assert deaf.exitcode == -signal.SIGKILL and idle.exitcode in (0, -signal.SIGTERM), [p.exitcode for p in pool.processes]


def _dies(k):
    if k == 2:
        os.kill(os.getpid(), signal.SIGKILL)  # as the out-of-memory killer would
    time.sleep(0.05)
    return k


def test_a_worker_killed_while_it_has_work_is_one_clear_error():
    """A worker killed from outside (the out-of-memory killer's SIGKILL): before, ``multiprocessing.Pool`` replaced it
    and waited for ever for the call it lost (``verify --jobs 2`` hung); now the call's result, ``imap`` and ``map``
    raise one :class:`WorkerError` naming the signal, and the pool is stopped."""
    from remus_control.errors import RemusControlError, WorkerError

    with pools.process_pool(2) as pool:
        jobs = [pool.submit(_dies, k) for k in range(6)]
        with pytest.raises(WorkerError, match="killed by SIGKILL") as lost:
            [job.result() for job in jobs]
    assert isinstance(lost.value, RemusControlError) and lost.value.exitcode == -signal.SIGKILL
    assert not any(p.is_alive() for p in pool.processes)
    with pools.process_pool(2) as pool, pytest.raises(WorkerError, match="SIGKILL"):
        list(pool.imap(_dies, range(6)))
    with pools.process_pool(2) as pool, pytest.raises(WorkerError, match="SIGKILL"):
        pool.map(_dies, range(6))
    assert not any(p.is_alive() for p in pool.processes)


ORPHANED = """
import sys, time
from remus_control.pools import process_pool
pool = process_pool(2)
pool.submit(time.sleep, 60)  # one worker busy, the other waiting for work
time.sleep(0.5)
print(*[p.pid for p in pool.processes], flush=True)
time.sleep(60)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_workers_end_when_the_process_that_made_them_is_killed():
    """The command killed with SIGKILL (by the out-of-memory killer, or a scheduler after its grace time): its workers
    end within a second or so, the busy one and the idle one, rather than computing on, or waiting for work, for ever."""
    p = subprocess.Popen([sys.executable, "-c", ORPHANED], stdout=subprocess.PIPE, text=True)
    try:
        workers = [int(w) for w in p.stdout.readline().split()]
        assert len(workers) == 2
    finally:
        p.kill()
        p.wait()

    def running(pid: int) -> bool:
        try:
            return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
        except OSError:
            return False

    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(running(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if running(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"{len(left)} worker(s) outlived the process that made them"


def test_pools_started_from_threads_at_once_each_know_only_their_own_workers():
    """Each pool's workers are the processes that appeared as it started: two threads starting pools at the same time
    must not take each other's workers for their own (a stop would end the other pool's)."""
    from concurrent.futures import ThreadPoolExecutor

    def start(_):
        return pools.process_pool(2)

    with ThreadPoolExecutor(4) as threads:
        made = list(threads.map(start, range(8)))
    try:
        assert [len(pool.processes) for pool in made] == [2] * 8
        pids = [p.pid for pool in made for p in pool.processes]
        assert len(set(pids)) == 16
        for pool in made:  # each runs its calls on its own workers
            assert set(pool.map(_pid, range(8))) <= {p.pid for p in pool.processes}
    finally:
        for pool in made:
            pool.stop(True)
