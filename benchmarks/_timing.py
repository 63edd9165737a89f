"""Shared helpers of the benchmark scripts."""

import os
import resource
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, repeat=7):
    """Smallest wall time (s) of ``repeat`` calls: the least disturbed by a shared machine."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


@contextmanager
def worktree(rev: str):
    """A detached git worktree of revision ``rev`` (its path), removed afterwards."""
    tree = Path(tempfile.mkdtemp(prefix="remus-before-"))
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev], check=True, capture_output=True)
    try:
        yield tree
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)


def timed_cli(args, src: Path = ROOT) -> tuple[float, float, subprocess.CompletedProcess]:
    """``(wall s, CPU s of the process and its workers, the finished process)`` of ``python -m remus_control.cli ARGS``
    run with the package of the tree ``src`` (CPU from ``getrusage``: the workers a command waited for included)."""
    env = dict(os.environ, PYTHONPATH=str(src))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "remus_control.cli", *map(str, args)], capture_output=True, text=True, env=env, cwd=src
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), proc


def interleaved(trees: dict, setup: str, step: str, rounds: int, clock: str = "process_time") -> dict[str, list[float]]:
    """CPU seconds of ``step`` in one long-lived process per tree, the processes taking turns, ``rounds`` times.

    ``trees`` maps a label to a source tree (its package first on ``PYTHONPATH``); ``setup``
    runs once in each process, ``step`` (Python, may read the round number ``k``) once a round
    in each, the order alternating from round to round. Turns of a fraction of a second put the
    trees side by side within the same few seconds of a shared machine, where separate
    commands a minute apart see it at other speeds. ``clock``: the :mod:`time` function read
    (``"perf_counter"``: wall time, for a step whose work is on worker processes). Returns each
    round's seconds, by label.
    """
    child = (
        "import sys, time\n"
        f"{setup}\n"
        "print('ready', flush=True)\n"
        "for line in sys.stdin:\n"
        "    k = int(line)\n"
        f"    t0 = time.{clock}()\n"
        + "".join(f"    {line}\n" for line in step.splitlines())
        + f"    print(time.{clock}() - t0, flush=True)\n"
    )
    procs = {
        label: subprocess.Popen(
            [sys.executable, "-c", child],
            env=dict(os.environ, PYTHONPATH=str(tree)),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=tempfile.gettempdir(),
        )
        for label, tree in trees.items()
    }
    try:
        for label, p in procs.items():
            if p.stdout.readline().strip() != "ready":
                raise RuntimeError(f"the {label} process failed to start")
        spent = {label: [] for label in trees}
        order = list(trees)
        for k in range(rounds):
            for label in order if k % 2 == 0 else order[::-1]:
                procs[label].stdin.write(f"{k}\n")
                procs[label].stdin.flush()
                spent[label].append(float(procs[label].stdout.readline()))
        return spent
    finally:
        for p in procs.values():
            p.stdin.close()
            p.wait()


def ratio_summary(a: list, b: list) -> str:
    """Median and quartiles of the round-by-round ratios ``a / b``."""
    r = sorted(x / y for x, y in zip(a, b))
    q = [r[int(f * (len(r) - 1))] for f in (0.25, 0.5, 0.75)]
    return f"median {q[1]:.3f} (quartiles {q[0]:.3f}-{q[2]:.3f}, {len(r)} rounds)"


def replay_in_turn(loops: dict, calls: list, rounds: int) -> tuple[dict[str, list[float]], bool]:
    """Each compiled loop runs the recorded ``calls`` (``Loop.recorded``), the loops taking turns, ``rounds`` times.

    The order alternates from round to round. Returns each round's CPU seconds by label, and
    whether every loop's states and outputs were the same bytes as the first loop's.
    """
    times: dict[str, list[float]] = {label: [] for label in loops}
    outs: dict[str, list[bytes]] = {}
    for k in range(rounds):
        for label in list(loops) if k % 2 == 0 else list(loops)[::-1]:
            t0 = time.process_time()
            runs = [loops[label].run(*args) for args in calls]
            times[label].append(time.process_time() - t0)
            outs[label] = [S.tobytes() + Y.tobytes() + str(done).encode() for S, Y, done in runs]
    first = next(iter(outs.values()))
    return times, all(o == first for o in outs.values())


def round_ratio(times: dict[str, list[float]], slower: str, faster: str) -> str:
    """``slower / faster``, round by round: the median and quartiles, as text."""
    import numpy as np

    r = np.array(times[slower]) / np.array(times[faster])
    q1, med, q3 = np.percentile(r, [25, 50, 75])
    return f"{med:.2f}x (quartiles {q1:.2f}-{q3:.2f})"
