"""One BLAS kernel on every x86-64 machine, so that verdicts are the same bit for bit across machines.

The designs are computed with LAPACK and BLAS (Riccati equations, Kalman filters, the
H-infinity synthesis in slycot), and OpenBLAS — the BLAS that numpy, scipy and slycot
wheels ship — picks its kernels by the CPU it runs on. Two kernels round differently:
an LQR's gains then differ by 1e-14 (relative, median) and an H-infinity controller's by
2e-7 (its gamma iteration and its Schur forms amplify the rounding), and a closed-loop
run that ends on a bound (``depth_heading_hinf``, with its earlier 0.73 m depth error limit, on
Prestero's table 8.2 coefficients ended its dive 0.04996 m off with OpenBLAS's ``Haswell`` kernel and 0.05004 m off with
``Prescott``, 0.05 m allowed) passes on one machine and fails on another.

So importing :mod:`remus_control` asks OpenBLAS for its ``Haswell`` kernel (AVX2 and
FMA: every x86-64 CPU since 2013, Intel and AMD; on AMD Zen it is OpenBLAS's own
choice) before numpy loads, unless the user set ``OPENBLAS_CORETYPE`` already. Elsewhere
(no AVX2/FMA, another architecture, or numpy imported first) nothing is changed, and
:func:`blas_kernel_pinned` says so. Worker processes inherit the variable.

The figures this changes are rounding-level only; what it buys is that a verdict
printed on one machine is the verdict printed on another.

The command line also runs OpenBLAS on one thread (:func:`one_blas_thread`): its default
count is the machine's cores, and a product split among threads can round by their number.
"""

from __future__ import annotations

import os
import platform
import sys

__all__ = [
    "BLAS_KERNEL",
    "BLAS_THREAD_VARIABLES",
    "pin_blas_kernel",
    "blas_kernel_pinned",
    "one_blas_thread",
    "blas_threads_limited",
]

#: The OpenBLAS kernel asked for on x86-64 CPUs with AVX2 and FMA.
BLAS_KERNEL = "Haswell"

_PINNED = False

#: The variables OpenBLAS reads its thread count from when it loads (the first set wins); any set is the user's choice.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")

_ONE_THREAD = False


def _cpu_has_avx2_fma() -> bool:
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return {"avx2", "fma"} <= flags
    except OSError:
        return False
    return False


def pin_blas_kernel() -> bool:
    """Set ``OPENBLAS_CORETYPE`` to :data:`BLAS_KERNEL` if it can still take effect; True if it is in force."""
    global _PINNED
    if os.environ.get("OPENBLAS_CORETYPE"):
        _PINNED = os.environ["OPENBLAS_CORETYPE"] == BLAS_KERNEL
        return _PINNED
    if "numpy" in sys.modules or not _cpu_has_avx2_fma():
        return False
    os.environ["OPENBLAS_CORETYPE"] = BLAS_KERNEL
    _PINNED = True
    return True


def blas_kernel_pinned() -> bool:
    """True when this process runs OpenBLAS's :data:`BLAS_KERNEL` kernel by :func:`pin_blas_kernel` (or the user's choice)."""
    return _PINNED


def one_blas_thread() -> bool:
    """One BLAS thread in this process, unless the user chose a count (:data:`BLAS_THREAD_VARIABLES`); True if in force.

    Called by the command line (``remus-control``), whose workers inherit it, not on import: a
    user's own process keeps its threads (its large products may want them); ``with
    threadpoolctl.threadpool_limits(1)`` or ``OPENBLAS_NUM_THREADS=1`` gives it the command
    line's bytes. The libraries loaded from now on read ``OPENBLAS_NUM_THREADS=1`` (forked
    and spawned workers inherit it), those loaded already are told at run time by threadpoolctl.

    Why: the matrices here are small, so OpenBLAS's threads buy nothing, but a product big
    enough to wake them (a run's limit-cycle fit, 1501 x 12) leaves them spinning on the
    other core, where a second worker should be running: the cold report of four designs on
    2 cores took 22.3 s of CPU with them and 17.4 s without (13.2 against 11.1 s wall), every
    PNG and metrics.json the same bytes. And a product OpenBLAS splits among its threads can
    round by their number, that is by the machine's cores (the default count): with one
    thread and with two, ``depth_heading_nmpc``'s report differs in 4 files (closed-loop zeros
    of a multiple zero near 0, a steady-state error in the 12th digit). One thread takes the
    core count out of the results.
    """
    global _ONE_THREAD
    if _ONE_THREAD:
        return True
    if any(os.environ.get(v) for v in BLAS_THREAD_VARIABLES):
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    if "numpy" in sys.modules:  # its OpenBLAS (and scipy's, if loaded) read the variable already
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")
    _ONE_THREAD = True
    return True


def blas_threads_limited() -> bool:
    """True when :func:`one_blas_thread` is in force in this process."""
    return _ONE_THREAD
