"""Compile casadi functions to native code once, cache the shared library.

The generated C depends only on the structure of a function, never on a vehicle's
numbers (those are runtime inputs), so one library serves every parameter set. It
is cached in ``$REMUS_CONTROL_CACHE`` (default ``~/.cache/remus_control``) under the
hash of its source. Without a C compiler, or with ``REMUS_CONTROL_NO_COMPILE=1``,
the casadi virtual machine evaluates the same function (slower, same numbers up
to rounding).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from functools import cache
from pathlib import Path

import casadi as ca

__all__ = ["compiled", "cache_dir", "compiler_available"]


def cache_dir() -> Path:
    """Folder of the compiled libraries."""
    root = os.environ.get("REMUS_CONTROL_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "remus_control")
    return Path(root)


def compiler_available() -> str | None:
    """Path of the C compiler used (``$CC`` or gcc/cc), None if there is none."""
    if os.environ.get("REMUS_CONTROL_NO_COMPILE"):
        return None
    for cc in (os.environ.get("CC"), "gcc", "cc"):
        if cc and shutil.which(cc):
            return shutil.which(cc)
    return None


def _build(fun: ca.Function, cc: str) -> Path:
    name = fun.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": "double"})
        cg.add(fun)
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            cg.generate()
        finally:
            os.chdir(cwd)
        src = Path(tmp) / f"{name}.c"
        code = src.read_bytes()
        digest = hashlib.sha256(code + ca.__version__.encode()).hexdigest()[:16]
        target = cache_dir() / f"{name}_{digest}.so"
        if target.exists():
            return target
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp_so = Path(tmp) / "out.so"
        subprocess.run(
            [cc, "-O3", "-fPIC", "-shared", "-fno-math-errno", str(src), "-o", str(tmp_so), "-lm"],
            check=True,
            capture_output=True,
        )
        partial = target.with_suffix(f".{os.getpid()}.tmp")
        shutil.copyfile(tmp_so, partial)
        os.replace(partial, target)  # atomic: concurrent processes never see half a file
        return target


@cache
def _compiled_cached(fun: ca.Function, key: str) -> ca.Function:
    cc = compiler_available()
    if cc is None:
        return fun
    try:
        so = _build(fun, cc)
        return ca.external(fun.name(), str(so))
    except (OSError, subprocess.CalledProcessError, RuntimeError):
        return fun


def compiled(fun: ca.Function) -> ca.Function:
    """A native-code version of ``fun`` (same inputs and outputs), or ``fun`` itself.

    Parameters
    ----------
    fun : casadi.Function
        A function whose name is unique for its structure.
    """
    return _compiled_cached(fun, fun.name() + str(os.environ.get("REMUS_CONTROL_NO_COMPILE", "")))
