"""One BLAS kernel on every x86-64 machine (remus_control/reproducibility.py): the verdicts do not depend on the CPU."""

import os
import subprocess
import sys

import pytest

from remus_control.reproducibility import BLAS_KERNEL, _cpu_has_avx2_fma


def _python(code: str, drop: tuple = ("OPENBLAS_CORETYPE",), **env) -> str:
    """The output of ``python -c code`` in this environment without the variables ``drop``, plus ``env``."""
    base = {k: v for k, v in os.environ.items() if k not in drop}
    out = subprocess.run([sys.executable, "-c", code], env=base | env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


KERNEL = (
    "import threadpoolctl; "
    "print(sorted({i.get('architecture') for i in threadpoolctl.threadpool_info() if i.get('internal_api') == 'openblas'}))"
)


@pytest.mark.skipif(not _cpu_has_avx2_fma(), reason="the kernel is pinned on x86-64 CPUs with AVX2 and FMA only")
def test_importing_the_package_first_pins_openblas_to_one_kernel():
    # the kernel is the package's choice, not the machine's (on AMD Zen OpenBLAS would pick Haswell itself: the
    # variable is what says the package chose), and a user's own choice stands (Prescott rounds differently)
    code = f"import os, remus_control, numpy, scipy.linalg; print(os.environ.get('OPENBLAS_CORETYPE')); {KERNEL}"
    assert _python(code).splitlines() == [BLAS_KERNEL, str([BLAS_KERNEL])]
    assert _python(code, OPENBLAS_CORETYPE="Prescott").splitlines()[1] != str([BLAS_KERNEL])


def test_the_kernel_is_not_claimed_when_numpy_was_loaded_first():
    out = _python(
        "import os, numpy, remus_control; from remus_control.reproducibility import blas_kernel_pinned; "
        "print(blas_kernel_pinned(), os.environ.get('OPENBLAS_CORETYPE'))"
    )
    assert out == "False None"


THREADS = (
    "import threadpoolctl; "
    "print(sorted({i['num_threads'] for i in threadpoolctl.threadpool_info() if i.get('internal_api') == 'openblas'}))"
)


NO_THREAD_CHOICE = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")
multi_core = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="OpenBLAS runs one thread on one core whatever is asked")


@multi_core
def test_the_command_line_runs_one_blas_thread_and_a_users_count_stands():
    # numpy's OpenBLAS is loaded before the command runs (told at run time), scipy's after (reads the variable)
    code = (
        "import contextlib, io, remus_control.cli as cli\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert cli.main(['trim', '--speed', '1.5']) == 0\n"
        "from remus_control.reproducibility import blas_threads_limited; print(blas_threads_limited())\n"
        f"import scipy.linalg; {THREADS}"
    )
    assert _python(code, NO_THREAD_CHOICE).splitlines() == ["True", "[1]"]
    assert _python(code, NO_THREAD_CHOICE, OPENBLAS_NUM_THREADS="2").splitlines() == ["False", "[2]"]
    # a user's own process keeps its threads: only the command line's (and the workers it starts) are limited
    user = "import remus_control.campaign, scipy.linalg; from remus_control.reproducibility import blas_threads_limited; "
    assert _python(f"{user}print(blas_threads_limited()); {THREADS}", NO_THREAD_CHOICE).splitlines()[0] == "False"
    assert _python(f"{user}{THREADS}", NO_THREAD_CHOICE) != "[1]"


@multi_core
def test_pool_workers_run_their_callers_blas_thread_count():
    # so a batch is the same bytes with one worker (in process) or many: a Python caller's threads, then the command line's one
    code = (
        "import threadpoolctl, scipy.linalg\n"
        "from remus_control.executors import process_pool\n"
        "from remus_control.reproducibility import one_blas_thread\n"
        "def count(info):\n"
        "    return sorted({i['num_threads'] for i in info if i.get('internal_api') == 'openblas'})\n"
        "for limit in (False, True):\n"
        "    if limit:\n"
        "        one_blas_thread()\n"
        "    with process_pool(2) as pool:\n"
        "        theirs = pool.submit(threadpoolctl.threadpool_info).result()\n"
        "        print(count(threadpoolctl.threadpool_info()), count(theirs), sep='|')\n"
    )
    (caller, worker), (caller_limited, worker_limited) = (
        line.split("|") for line in _python(code, NO_THREAD_CHOICE).splitlines()
    )
    assert caller != "[1]" and worker == caller
    assert caller_limited == worker_limited == "[1]"
