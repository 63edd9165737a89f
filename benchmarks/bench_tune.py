"""``tune`` with each candidate's runs on 2 workers against one process, in turn (figures, not a test).

Run: python benchmarks/bench_tune.py [--rounds 2] [--monte-carlo 40 121] [--design tests/data/heading_pid_poor.toml]

A candidate's campaign of at least ``tune.POOLED_RUNS`` runs goes to the workers while its margins are
computed here (a pool forked per candidate); a smaller one stays in this process. For the steps set
and for each Monte Carlo size, the tuning runs with ``jobs=1`` and ``jobs=2`` in turn, ``rounds`` times;
printed: the medians of the wall time and of the ratio pair by pair, and whether the two found the same
values, figures and verdict.
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from remus_control.reproducibility import one_blas_thread
from remus_control.tune import POOLED_RUNS, tune

ROOT = Path(__file__).resolve().parents[1]


def timed(design: Path, out: Path, jobs: int, **kw):
    t0 = time.perf_counter()
    res = tune(design, out, jobs=jobs, force=True, **kw)
    return time.perf_counter() - t0, res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default=str(ROOT / "tests/data/heading_pid_poor.toml"))
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--monte-carlo", type=int, nargs="*", default=[40, 121])
    args = ap.parse_args()
    one_blas_thread()  # as the command line runs
    cases = [("steps set", {})] + [(f"{n} Monte Carlo runs", {"monte_carlo": n}) for n in args.monte_carlo]
    print(f"tune {Path(args.design).name}: each candidate's runs on 2 workers when at least {POOLED_RUNS}, against 1")
    with tempfile.TemporaryDirectory() as tmp:
        for name, kw in cases:
            one, two, ratios, same = [], [], [], True
            for _ in range(args.rounds):
                t1, r1 = timed(Path(args.design), Path(tmp) / "one.toml", 1, **kw)
                t2, r2 = timed(Path(args.design), Path(tmp) / "two.toml", 2, **kw)
                one.append(t1)
                two.append(t2)
                ratios.append(t2 / t1)
                same &= all(repr(getattr(r1, f)) == repr(getattr(r2, f)) for f in ("values", "after", "passed", "binding"))
            print(
                f"  {name:<24} 1 worker {statistics.median(one):6.2f} s, 2 workers {statistics.median(two):6.2f} s: "
                f"{statistics.median(ratios):.3f} of the wall time (rounds {', '.join(f'{x:.3f}' for x in ratios)}); "
                f"the same result: {same}"
            )


if __name__ == "__main__":
    main()
