"""Native loops over casadi functions: generate C once, compile, cache, call via ctypes.

A *loop body* is a casadi Function ``F(s, seq, fixed) -> (s_next, y)``: the state
``s`` is carried from one iteration to the next, ``seq`` is a per-iteration input
(row k of an array), ``fixed`` is the same every iteration, and ``y`` is recorded.
:class:`Loop` runs ``n`` iterations of such a body in compiled C (the generated
body plus the small driver below), stopping early when the state stops being
finite. The open-loop RK4 simulator and the closed-loop simulator are both loops
of this kind; their physics stays in the one casadi model.

The generated C depends only on the structure of the body, never on a vehicle's or
controller's numbers (those are inputs), so a library is compiled once per machine
and cached in ``$REMUS_CONTROL_CACHE`` (default ``~/.cache/remus_control``) under the
hash of its source. Without a C compiler, or with ``REMUS_CONTROL_NO_COMPILE=1``,
casadi's ``mapaccum`` evaluates the same body in its virtual machine (slower, same
numbers up to rounding).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["Loop", "cache_dir", "compiler_available"]

_DRIVER = r"""
#include <math.h>
#include <string.h>

/* run n iterations of the loop body; returns the number of iterations completed
   (n, or k < n when s became non-finite at iteration k) */
int remus_loop(int n, const double* s0, const double* seq, const double* fixed,
               double* s_out, double* y_out, double* w, casadi_int* iw) {
  casadi_int ns = remus_loop_body_sparsity_out(0)[0];
  casadi_int nq = remus_loop_body_sparsity_in(1)[0];
  casadi_int ny = remus_loop_body_sparsity_out(1)[0];
  const double* arg[3];
  double* res[2];
  const double* s = s0;
  for (int k = 0; k < n; ++k) {
    arg[0] = s; arg[1] = seq + k * nq; arg[2] = fixed;
    res[0] = s_out + k * ns; res[1] = y_out + k * ny;
    remus_loop_body(arg, res, iw, w, 0);
    for (casadi_int i = 0; i < ns; ++i)
      if (!isfinite(s_out[k * ns + i])) return k;
    s = s_out + k * ns;
  }
  return n;
}

int remus_loop_work(casadi_int* sz_w, casadi_int* sz_iw) {
  casadi_int a, r;
  return remus_loop_body_work(&a, &r, sz_iw, sz_w);
}
"""


def cache_dir() -> Path:
    """Folder of the compiled libraries."""
    root = os.environ.get("REMUS_CONTROL_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "remus_control")
    return Path(root)


def compiler_available() -> str | None:
    """Path of the C compiler used (``$CC`` or gcc/cc), None if there is none or it is disabled."""
    if os.environ.get("REMUS_CONTROL_NO_COMPILE"):
        return None
    for cc in (os.environ.get("CC"), "gcc", "cc"):
        if cc and shutil.which(cc):
            return shutil.which(cc)
    return None


def _generate(body: ca.Function) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("remus_loop.c", {"with_header": False, "casadi_int": "long long int"})
        cg.add(body)
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            cg.generate()
        finally:
            os.chdir(cwd)
        return (Path(tmp) / "remus_loop.c").read_text() + _DRIVER


def _build(source: str, cc: str) -> Path:
    digest = hashlib.sha256((source + ca.__version__).encode()).hexdigest()[:20]
    target = cache_dir() / f"remus_loop_{digest}.so"
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "loop.c"
        src.write_text(source)
        out = Path(tmp) / "loop.so"
        subprocess.run([cc, "-O2", "-fPIC", "-shared", str(src), "-o", str(out), "-lm"], check=True, capture_output=True)
        partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        shutil.copyfile(out, partial)
        os.replace(partial, target)  # atomic: concurrent processes never load half a file
    return target


class Loop:
    """``n`` iterations of a loop body ``F(s, seq, fixed) -> (s_next, y)``, compiled when possible.

    Parameters
    ----------
    body : casadi.Function
        Three inputs (column vectors) and two outputs, as above. Its name is
        replaced by ``remus_loop_body`` in the generated code.
    """

    def __init__(self, body: ca.Function):
        if body.n_in() != 3 or body.n_out() != 2:
            raise ValueError("a loop body has inputs (s, seq, fixed) and outputs (s_next, y)")
        self.ns = body.size1_out(0)
        self.nq = body.size1_in(1)
        self.nf = body.size1_in(2)
        self.ny = body.size1_out(1)
        self.body = body
        self._lib = None
        cc = compiler_available()
        if cc is not None:
            renamed = ca.Function("remus_loop_body", body.sx_in(), body.call(body.sx_in())) if body.is_a("SXFunction") else body
            try:
                so = _build(_generate(renamed), cc)
                lib = ctypes.CDLL(str(so))
                lib.remus_loop.restype = ctypes.c_int
                szw, sziw = ctypes.c_longlong(0), ctypes.c_longlong(0)
                lib.remus_loop_work(ctypes.byref(szw), ctypes.byref(sziw))
                self._w = np.zeros(max(int(szw.value), 1))
                self._iw = np.zeros(max(int(sziw.value), 1), dtype=np.int64)
                self._lib = lib
            except (OSError, subprocess.CalledProcessError, RuntimeError):
                self._lib = None

    @property
    def is_compiled(self) -> bool:
        """True when the loop runs in native code."""
        return self._lib is not None

    def run(self, s0, seq, fixed) -> tuple[np.ndarray, np.ndarray, int]:
        """Run ``len(seq)`` iterations.

        Returns
        -------
        S : numpy.ndarray, shape (n, ns)
            The state after each iteration.
        Y : numpy.ndarray, shape (n, ny)
            The recorded output of each iteration.
        done : int
            Iterations completed; ``< n`` when the state became non-finite (the
            rows from ``done`` on hold the non-finite iterate and zeros).
        """
        s0 = np.ascontiguousarray(s0, dtype=float).reshape(self.ns)
        seq = np.ascontiguousarray(seq, dtype=float).reshape(-1, self.nq)
        fixed = np.ascontiguousarray(fixed, dtype=float).reshape(self.nf)
        n = seq.shape[0]
        if self._lib is None:
            S, Y = _vm_loop(self.body, n)(s0, seq.T, fixed)
            S, Y = np.array(S).T.reshape(n, self.ns), np.array(Y).T.reshape(n, self.ny)
            bad = ~np.all(np.isfinite(S), axis=1)
            return S, Y, int(np.argmax(bad)) if bad.any() else n
        S = np.zeros((n, self.ns))
        Y = np.zeros((n, self.ny))
        ptr = ctypes.POINTER(ctypes.c_double)
        done = self._lib.remus_loop(
            ctypes.c_int(n),
            s0.ctypes.data_as(ptr),
            seq.ctypes.data_as(ptr),
            fixed.ctypes.data_as(ptr),
            S.ctypes.data_as(ptr),
            Y.ctypes.data_as(ptr),
            self._w.ctypes.data_as(ptr),
            self._iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
        )
        return S, Y, int(done)


@lru_cache(maxsize=32)
def _vm_loop(body: ca.Function, n: int) -> ca.Function:
    return body.mapaccum(n)
