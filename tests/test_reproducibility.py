"""One BLAS kernel on every x86-64 machine (remus_control/reproducibility.py): the verdicts do not depend on the CPU."""

import os
import subprocess
import sys

import pytest

from remus_control.reproducibility import BLAS_KERNEL, _cpu_has_avx2_fma


def _python(code: str, **env) -> str:
    base = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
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
