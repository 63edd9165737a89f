"""Shared helper of the benchmark scripts."""

import time


def best_of(fn, repeat=7):
    """Smallest wall time (s) of ``repeat`` calls: the least disturbed by a shared machine."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
