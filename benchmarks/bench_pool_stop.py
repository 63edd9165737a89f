"""How many worker pools end before one hangs, stopped at once on an error or left normally (figures, not a test).

Run: python benchmarks/bench_pool_stop.py [--pools 400] [--rounds 3] [--timeout 40]

The README's known limitation: CPython's ``Pool.terminate``, killing a worker while it writes a
result, can leave the result queue's lock held and wait for ever. Each round runs, in a child
process (killed at ``--timeout`` s), ``--pools`` two-worker ``forked_map`` pools one after
another, either each stopped on an error at once (terminated) or each left with every result in
(closed and joined, :func:`~remus_control.executors.stop_pool`), and prints how many ended
before the child was killed.
"""

import argparse
import subprocess
import sys

from _timing import ROOT

LOOP = """
import sys
import remus_control.executors as ex
def fails(k):
    raise ValueError("a worker's error")
stopped = sys.argv[1] == "error"
for i in range(int(sys.argv[2])):
    try:
        with ex.forked_map(fails if stopped else (lambda k: k * k), 4, jobs=2) as results:
            results()
    except ValueError:
        pass
    print(i + 1, flush=True)
"""


def pools_ended(kind: str, pools: int, timeout: float) -> tuple[int, bool]:
    """``(pools that ended, whether the child hung)`` for one round of ``kind`` ("error" or "normal")."""
    try:
        out = subprocess.run(
            [sys.executable, "-c", LOOP, kind, str(pools)], cwd=ROOT, capture_output=True, text=True, timeout=timeout
        ).stdout
        hung = False
    except subprocess.TimeoutExpired as exc:  # run() kills the child
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
        hung = True
    lines = out.split()
    return (int(lines[-1]) if lines else 0), hung


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pools", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=40.0)
    args = ap.parse_args()
    for kind, how in (("error", "stopped on an error at once (terminated)"), ("normal", "left with every result in")):
        rounds = [pools_ended(kind, args.pools, args.timeout) for _ in range(args.rounds)]
        said = ", ".join(f"{n} (hung)" if hung else f"{n}" for n, hung in rounds)
        print(f"pools {how}: {said} of {args.pools} ended, {args.rounds} rounds of at most {args.timeout:g} s")


if __name__ == "__main__":
    main()
