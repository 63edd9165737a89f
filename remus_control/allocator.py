"""glibc's allocator asked to keep the memory a run frees, so that the next run does not fault it in again.

A 60 s closed-loop run allocates a few arrays of 2-3 MB (its per-step inputs, the states
of the compiled loop). glibc serves arrays that large from fresh ``mmap`` pages, or trims
them off the heap when they are freed, so every run touched about 1,300 new pages; on
the virtual machines this project runs on a page fault costs about 3 us, which was half of
a run's time (``simulate_closed_loop`` of ``depth_lqr``: 7.4 -> 3.2 ms a call, the faults
1,300 -> 0 per call; ``benchmarks/bench_closed_loop.py`` prints both settings).
Importing :mod:`remus_control` therefore sets, with ``mallopt``:

- ``M_MMAP_THRESHOLD`` to :data:`MMAP_THRESHOLD` (blocks below it come from the heap), and
- ``M_TRIM_THRESHOLD`` to :data:`TRIM_THRESHOLD` (free memory at the heap's top is kept up
  to that much, for the next run to reuse),

so a process keeps at most :data:`TRIM_THRESHOLD` of freed memory. Nothing is computed
differently: allocation changes no arithmetic. Left alone: allocators other than glibc's,
and a process whose user chose (``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``,
``MALLOC_TOP_PAD_`` or ``GLIBC_TUNABLES`` in the environment). Forked workers inherit the
setting; spawned ones import the package and set it again.
"""

from __future__ import annotations

import os

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "glibc_allocator", "keep_freed_memory", "freed_memory_kept"]

#: Blocks this large (bytes) or larger are still given their own ``mmap``.
MMAP_THRESHOLD = 16 * 2**20
#: Free memory (bytes) at the top of the heap kept for reuse instead of given back.
TRIM_THRESHOLD = 64 * 2**20

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's <malloc.h>
_USER_CHOICE = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_", "GLIBC_TUNABLES")
_KEPT = False


def glibc_allocator() -> bool:
    """True when this process allocates with glibc's ``malloc`` (the thresholds are glibc's)."""
    try:
        return os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")
    except (AttributeError, OSError, ValueError):
        return False


def keep_freed_memory() -> bool:
    """Set glibc's thresholds (above) unless the user chose them or another allocator runs; True if in force."""
    global _KEPT
    if _KEPT:
        return True
    if any(os.environ.get(name) for name in _USER_CHOICE) or not glibc_allocator():
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    _KEPT = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _KEPT


def freed_memory_kept() -> bool:
    """True when :func:`keep_freed_memory` set the thresholds in this process (or the process it was forked from)."""
    return _KEPT
