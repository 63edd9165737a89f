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
