"""How many worker pools end before one hangs, stopped at once on an error or left normally (figures, not a test).

Run: python benchmarks/bench_pool_stop.py [--pools 400] [--rounds 3] [--timeout 40] [--before REV] [--kills N]

Each round runs, in a child process (killed at ``--timeout`` s), ``--pools`` two-worker
``forked_map`` pools one after another, and prints how many ended before the child was killed:

- ``error``: each pool stopped at once on a worker's error (its workers terminated);
- ``large``: the same, while the other worker writes a 4 MB result (a pipe holds 64 kB: the
  stop lands in the middle of the write);
- ``normal``: each pool left with every result in (its workers leave as told).

``--before REV`` runs the same rounds on a git worktree of REV first (the tree of an older pool,
``multiprocessing.Pool``, whose ``terminate`` could wait for ever on a result-queue lock that a
worker killed mid-write held). Lines the children wrote to stderr (a traceback) are counted too.

``--kills N`` instead runs ``verify designs/depth_lqr.toml --monte-carlo 20000 --jobs 2`` N times
(on REV's tree first with ``--before``) and, once its campaign is under way, kills one worker with
SIGKILL (the out-of-memory killer's signal): how long the command took to end (at most 60 s), its
exit code and its stderr's last line; then N times kills the command itself with SIGKILL: how long
its two workers took to end (looked at for at most 10 s).
"""

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from _timing import ROOT, worktree

LOOP = """
import sys, time
import remus_control.executors as ex
kind = sys.argv[1]
def fails(k):
    if k == 0 or kind == "error":
        raise ValueError("a worker's error")
    if kind == "large":
        time.sleep(0.001)
        return bytes(4 << 20)
    return k * k
for i in range(int(sys.argv[2])):
    try:
        with ex.forked_map(fails if kind != "normal" else (lambda k: k * k), 4, jobs=2) as results:
            results()
    except ValueError:
        pass
    print(i + 1, flush=True)
"""

KINDS = {
    "error": "stopped on an error at once",
    "large": "stopped on an error while a 4 MB result is written",
    "normal": "left with every result in",
}


def pools_ended(kind: str, pools: int, timeout: float, src) -> tuple[int, bool, int]:
    """``(pools that ended, whether the child hung, lines it wrote to stderr)`` for one round of ``kind``."""
    env = dict(os.environ, PYTHONPATH=str(src))
    try:
        done = subprocess.run(
            [sys.executable, "-c", LOOP, kind, str(pools)], cwd=src, env=env, capture_output=True, text=True, timeout=timeout
        )
        out, err, hung = done.stdout, done.stderr, False
    except subprocess.TimeoutExpired as exc:  # run() kills the child
        text = lambda b: b.decode() if isinstance(b, bytes) else b or ""  # noqa: E731
        out, err, hung = text(exc.stdout), text(exc.stderr), True
    lines = out.split()
    return (int(lines[-1]) if lines else 0), hung, len(err.splitlines())


def rounds_of(label: str, src, args) -> None:
    for kind, how in KINDS.items():
        rounds = [pools_ended(kind, args.pools, args.timeout, src) for _ in range(args.rounds)]
        said = ", ".join(f"{n} (hung)" if hung else f"{n}" for n, hung, _ in rounds)
        err = sum(e for _, _, e in rounds)
        print(
            f"{label}: pools {how}: {said} of {args.pools} ended ({args.rounds} rounds of at most {args.timeout:g} s)"
            + (f", {err} lines on stderr" if err else ""),
            flush=True,
        )


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _campaign(src):
    """A two-job campaign of ``src``'s tree under way: its process and its workers' pids."""
    cmd = [sys.executable, "-m", "remus_control.cli", "verify", "designs/depth_lqr.toml", "--monte-carlo", "20000"]
    env = dict(os.environ, PYTHONPATH=str(src), MPLBACKEND="Agg")
    p = subprocess.Popen([*cmd, "--jobs", "2", "--quiet"], cwd=src, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: list[int] = []
    while len(workers) < 2 and p.poll() is None:
        time.sleep(0.2)
        workers = [int(w) for w in Path(f"/proc/{p.pid}/task/{p.pid}/children").read_text().split()]
    time.sleep(2.0)  # under way
    return p, workers


def kills_of(label: str, src, n: int) -> None:
    for _ in range(n):  # a worker killed
        p, workers = _campaign(src)
        t0 = time.monotonic()
        os.kill(workers[0], signal.SIGKILL)
        try:
            err = p.communicate(timeout=60)[1].decode().strip().splitlines()
            said = f"ended in {time.monotonic() - t0:.2f} s, exit {p.returncode}: {err[-1] if err else ''}"
        except subprocess.TimeoutExpired:
            said = "still running 60 s later (killed)"
        for pid in [p.pid, *workers]:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        p.wait()
        print(f"{label}: a worker killed with SIGKILL: the command {said}", flush=True)
    for _ in range(n):  # the command killed
        p, workers = _campaign(src)
        p.kill()
        p.wait()
        t0 = time.monotonic()
        while any(_running(w) for w in workers) and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        left = [w for w in workers if _running(w)]
        for w in left:
            os.kill(w, signal.SIGKILL)
        said = f"{len(left)} still running 10 s later (killed)" if left else f"ended {time.monotonic() - t0:.2f} s later"
        print(f"{label}: the command killed with SIGKILL: its workers {said}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pools", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=40.0)
    ap.add_argument("--before", metavar="REV", help="also run the rounds on a worktree of this revision, first")
    ap.add_argument("--kills", type=int, default=0, help="instead, N runs of each kill (a worker, the command)")
    args = ap.parse_args()
    if args.kills:
        if args.before:
            with worktree(args.before) as tree:
                kills_of(args.before, tree, args.kills)
        kills_of("now", ROOT, args.kills)
        return
    if args.before:
        with worktree(args.before) as tree:
            rounds_of(args.before, tree, args)
    rounds_of("now", ROOT, args)


if __name__ == "__main__":
    main()
