"""A large Monte Carlo campaign on a Dask LocalCluster: runs/s, memory, and bit-identity with the process pool.

Run: python benchmarks/bench_scale.py [--runs 100000] [--workers 2] [--check 2000] [--design designs/depth_lqr.toml]

Results are streamed (``executors.iter_campaign``): the parent folds each run's result into
a pass count and a running SHA-256 of the results as they arrive, so its memory does not
grow with the number of runs; the script prints the parent's resident memory every tenth
of the campaign. ``--check N`` first flies N runs on both the Dask cluster and the process
pool and compares the SHA-256 of the two result streams. Figures, not a test.
"""

import argparse
import hashlib
import json
import time
from pathlib import Path

from remus_control.executors import iter_campaign
from remus_control.reproducibility import one_blas_thread
from remus_control.scenarios import MonteCarlo

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    """Resident memory of this process (MB), from /proc (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def stream_digest(results) -> tuple[str, int, int]:
    h, n, passed = hashlib.sha256(), 0, 0
    for r in results:
        h.update(json.dumps(r, sort_keys=True, default=repr).encode())
        n += 1
        passed += bool(r["passed"])
    return h.hexdigest(), n, passed


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--check", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--design", default=str(ROOT / "designs/depth_lqr.toml"))
    args = ap.parse_args(argv)
    one_blas_thread()  # as the command line runs (its workers inherit it; Dask's set it themselves)
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        addr = cluster.scheduler_address
        if args.check:
            a = stream_digest(iter_campaign(args.design, MonteCarlo(args.check, args.seed), executor="dask", scheduler=addr))
            b = stream_digest(iter_campaign(args.design, MonteCarlo(args.check, args.seed), jobs=args.workers))
            print(f"{args.check} runs: dask and process pool result streams identical (SHA-256): {a == b}  ({a[0][:16]}...)")
        t0 = time.perf_counter()
        h, n, passed = hashlib.sha256(), 0, 0
        step = max(1, args.runs // 10)
        for r in iter_campaign(args.design, MonteCarlo(args.runs, args.seed), executor="dask", scheduler=addr):
            h.update(json.dumps(r, sort_keys=True, default=repr).encode())
            n += 1
            passed += bool(r["passed"])
            if n % step == 0:
                dt = time.perf_counter() - t0
                print(f"  {n:>9,} runs  {n / dt:8.1f} runs/s  parent RSS {rss_mb():7.1f} MB", flush=True)
        wall = time.perf_counter() - t0
    print(
        f"{n:,} runs of {Path(args.design).name} on a dask LocalCluster of {args.workers} workers: {wall:.1f} s, "
        f"{n / wall:.1f} runs/s ({wall / n * 1e3 * args.workers:.2f} core-ms per run); {passed:,} passed; "
        f"results SHA-256 {h.hexdigest()[:16]}..."
    )


if __name__ == "__main__":
    main()
