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
hash of its source and compiler flags (:data:`OPTIMISE`). Without a C compiler, or with ``REMUS_CONTROL_NO_COMPILE=1``,
casadi's ``mapaccum`` evaluates the same body in its virtual machine (slower, same
numbers up to rounding).

The cache is trusted only as far as it can be checked: the folder must belong to
the user and be private (mode 700); every library is written atomically with its
SHA-256 beside it, checked before it is loaded, and rebuilt (with one warning)
when it is missing, truncated, foreign or lacks the driver's symbols. Entries are
built under a lock, so concurrent processes never race. An unusable cache compiles
into a temporary folder instead; no compiler falls back to the virtual machine,
saying so once (:class:`~remus_control.errors.SlowFallbackWarning`).
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
import threading
import warnings
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import SlowFallbackWarning, SolverError
from .fileio import sha256_file
from .qp_setup import keep_setup
from .sparse_products import contiguous_columns

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks
    fcntl = None

__all__ = [
    "OPTIMISE",
    "REWRITES",
    "EXPRESSIONS",
    "Loop",
    "NATIVE_CALLS",
    "cache_dir",
    "compiler_available",
    "generates_c",
    "made_of",
    "named",
    "generate_c",
    "load_library",
]

#: One compiled loop runs at a time in a process: its work arrays (an MPC's kept QP set-up) outlive a call, and ctypes
#: lets threads in meanwhile (an MPC's manoeuvres from four threads at once failed "a QP inside the autopilot").
NATIVE_CALLS = threading.RLock()

_DRIVER = r"""
#include <math.h>
#include <string.h>

/* run n iterations of the loop body; returns the number of iterations completed
   (n, or k < n when s became non-finite at iteration k), or -1 - k when the body
   itself failed at iteration k (a solver inside it) */
int remus_loop(int n, const double* s0, const double* seq, const double* fixed,
               double* s_out, double* y_out, double* w, casadi_int* iw) {
  casadi_int ns = remus_loop_body_sparsity_out(0)[0];
  casadi_int nq = remus_loop_body_sparsity_in(1)[0];
  casadi_int ny = remus_loop_body_sparsity_out(1)[0];
  const double* arg[REMUS_LOOP_SZ_ARG];
  double* res[REMUS_LOOP_SZ_RES];
  const double* s = s0;
  for (int k = 0; k < n; ++k) {
    arg[0] = s; arg[1] = seq + k * nq; arg[2] = fixed;
    res[0] = s_out + k * ns; res[1] = y_out + k * ny;
    if (remus_loop_body(arg, res, iw, w, 0)) return -1 - k;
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
    """Folder of the compiled libraries (``$REMUS_CONTROL_CACHE``, default ``~/.cache/remus_control``)."""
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


#: Version of the cache entry format (library + checksum file); older entries are ignored, not trusted.
_FORMAT = "checked-v2"

#: How a loop is compiled unless told otherwise. ``-fno-semantic-interposition`` lets the compiler inline the
#: helpers casadi generates as exported functions (``casadi_fabs`` and the like): a call through the PLT made
#: the caller spill every live floating-point register, about a tenth of a linear closed loop's time
#: (``benchmarks/bench_flags.py``). Inlining changes no arithmetic, so the states are the same bits. A
#: compiler that rejects a flag after the first compiles with the first alone.
OPTIMISE = ("-O2", "-fno-semantic-interposition")
#: Rewrites of casadi's generated C a loop is compiled with unless told otherwise; each gives the same bits as casadi's
#: C, faster: a DAQP QP keeps its set-up between solves of the same matrices (:func:`~remus_control.qp_setup.keep_setup`),
#: a sparse product's contiguous columns are updated without their row index
#: (:func:`~remus_control.sparse_products.contiguous_columns`).
REWRITES = (keep_setup, contiguous_columns)
_VM_COST = "simulations run in casadi's virtual machine instead, about 100x slower"


def _warn(message: str) -> None:
    warnings.warn(message, SlowFallbackWarning, stacklevel=4)


def _usable_cache() -> tuple[Path | None, str]:
    """The cache folder if it is a writable folder of this user that no one else can write; else None and why not.

    A missing folder is made private (mode 700). An existing one is never changed: pointing
    ``$REMUS_CONTROL_CACHE`` at ``/tmp`` or a home folder once made it mode 700 (as root, ``/proc`` too).
    """
    root = cache_dir()
    try:
        root.mkdir(parents=True, mode=0o700, exist_ok=True)
        st = root.stat()
        if not stat.S_ISDIR(st.st_mode):
            return None, "it is not a folder"
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            return None, "it belongs to another user"
        if st.st_mode & 0o022:  # another user could swap a library for their own code
            return None, f"others can write in it (mode {stat.S_IMODE(st.st_mode):o}); give it mode 700 or choose another"
        fd, probe = tempfile.mkstemp(prefix=".probe.", dir=root)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return None, exc.strerror or str(exc)
    return root, ""


@lru_cache(maxsize=1)
def _session_folder() -> Path:
    """A private temporary folder for this process's libraries when the cache cannot be used (removed at exit)."""
    folder = Path(tempfile.mkdtemp(prefix="remus_control_"))
    atexit.register(shutil.rmtree, folder, True)
    return folder


@lru_cache(maxsize=1)
def _library_folder() -> Path:
    root, why = _usable_cache()
    if root is not None:
        return root
    _warn(
        f"the compiled-loop cache {cache_dir()} cannot be used ({why}); "
        "compiling into a temporary folder for this run only (about 1 s per loop)"
    )
    return _session_folder()


@contextlib.contextmanager
def _locked(path: Path):
    """Exclusive advisory lock on ``path`` (a lock file in the private cache), released on exit."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _intact(lib: Path, check: Path) -> bool:
    """The library is a regular file of this user, not writable by others, with the checksum recorded beside it."""
    try:
        st = lib.lstat()
        if not stat.S_ISREG(st.st_mode) or st.st_mode & 0o022:
            return False
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            return False
        recorded = check.read_text(encoding="ascii").split()
        return len(recorded) == 2 and recorded[0] == "sha256" and recorded[1] == sha256_file(lib)
    except (OSError, ValueError):
        return False


def _compile(source: str, cc: str, target: Path, optimise: tuple[str, ...]) -> None:
    """Compile ``source`` and move the library into place atomically, its checksum beside it."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "loop.c"
        src.write_text(source)
        out = Path(tmp) / "loop.so"
        for flags in dict.fromkeys((optimise, optimise[:1])):
            command = [cc, *flags, "-fPIC", "-shared", str(src), "-o", str(out), *_solver_flags(source), "-lm"]
            done = subprocess.run(command, capture_output=True)
            if done.returncode == 0:
                break
        done.check_returncode()
        partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        shutil.copyfile(out, partial)
        os.chmod(partial, 0o700)
        digest = sha256_file(partial)
        check_tmp = target.with_name(f".{target.name}.{os.getpid()}.sha256")
        check_tmp.write_text(f"sha256 {digest}\n", encoding="ascii")
        os.replace(partial, target)  # atomic: a reader never maps half a file
        os.replace(check_tmp, _check_path(target))


def _solver_flags(source: str) -> list[str]:
    """Compiler flags for the solvers a generated body calls: DAQP (the linear MPC's QP) from casadi's own copy.

    casadi ships DAQP's headers and a static library beside its plugin, so a compiled loop
    runs the very solver the Python autopilot calls.
    """
    if "#include <daqp/api.h>" not in source:
        return []
    root = Path(ca.__file__).parent
    lib = root / "libdaqpstat.a"
    if not lib.is_file() or not (root / "include" / "daqp" / "api.h").is_file():
        raise OSError(f"casadi at {root} lacks DAQP's header or static library (include/daqp, libdaqpstat.a)")
    return [f"-I{root / 'include'}", str(lib)]


#: casadi function classes of expressions (no solver, no map)
EXPRESSIONS = frozenset({"SXFunction", "MXFunction"})
#: casadi function classes whose generated C compiles here: expressions, maps of them, and DAQP (linked from casadi's copy)
_GENERATES_C = EXPRESSIONS | {"Map", "DaqpInterface"}


@lru_cache(maxsize=256)
def made_of(f: ca.Function, classes: frozenset) -> bool:
    """Whether ``f`` and every function it calls, all the way down, are of casadi ``classes``."""
    return f.class_name() in classes and all(made_of(f.get_function(name), classes) for name in f.get_function())


def generates_c(f: ca.Function) -> bool:
    """Whether the loop can compile ``f``: every function it calls is an expression, a map or DAQP (not qpOASES, OSQP)."""
    return made_of(f, _GENERATES_C)


def named(f: ca.Function, name: str) -> ca.Function:
    """``f`` under the C symbol ``name`` (the same expression graph, SX or MX), for the code generator."""
    sym = f.sx_in() if f.is_a("SXFunction") else f.mx_in()
    return ca.Function(name, sym, f.call(sym))


def generate_c(functions, rewrites: tuple = ()) -> str:
    """C source of casadi functions (one code generator, named as they are), each of ``rewrites`` applied to it."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("remus_loop.c", {"with_header": False, "casadi_int": "long long int"})
        for f in functions:
            cg.add(f)
        # written under the prefix: a chdir there would move every thread of the process (and a crash left the file
        # in the caller's folder)
        source = Path(cg.generate(tmp + os.sep)).read_text()
    for rewrite in rewrites:
        source = rewrite(source)
    return source


def _generate(body: ca.Function, rewrites: tuple = ()) -> str:
    """C source of a loop body (casadi's code generator), each of ``rewrites`` applied to it, followed by the driver."""
    # a body that calls functions (MX) needs argument and result arrays beyond its own ports
    sizes = f"#define REMUS_LOOP_SZ_ARG {max(body.sz_arg(), 3)}\n#define REMUS_LOOP_SZ_RES {max(body.sz_res(), 2)}\n"
    return generate_c([body], rewrites) + sizes + _DRIVER


def _check_path(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def load_library(source: str, cc: str, optimise: tuple[str, ...], symbols: tuple[str, ...] = ("remus_loop", "remus_loop_work")):
    """The compiled library of ``source``: taken from the cache if intact, else (re)built, then loaded.

    Everything happens under a lock on the entry, so processes compiling the same
    loop at once wait for one another instead of racing. A library that lacks one of
    ``symbols`` is rebuilt once.
    """
    digest = hashlib.sha256((source + ca.__version__ + _FORMAT + " ".join(optimise)).encode()).hexdigest()[:20]
    folder = _library_folder()
    target = folder / f"remus_loop_{digest}.so"
    with _locked(folder / f"remus_loop_{digest}.lock"):
        for attempt in (1, 2):
            if not _intact(target, _check_path(target)):
                if target.exists() or target.is_symlink():
                    _warn(f"cache entry {target} is damaged or not ours (checksum mismatch); rebuilding it")
                    target.unlink()
                _compile(source, cc, target, optimise)
            lib = ctypes.CDLL(str(target))
            try:
                for name in symbols:
                    getattr(lib, name)  # the symbols the driver needs
                return lib
            except AttributeError:
                if attempt == 2:
                    raise OSError(f"{target} lacks the loop symbols even after a rebuild") from None
                _warn(f"cache entry {target} lacks the loop symbols; rebuilding it")
                target.unlink()
    raise AssertionError("unreachable")


class Loop:
    """``n`` iterations of a loop body ``F(s, seq, fixed) -> (s_next, y)``, compiled when possible.

    Parameters
    ----------
    body : casadi.Function
        Three inputs (column vectors) and two outputs, as above. Its name is
        replaced by ``remus_loop_body`` in the generated code.
    optimise : tuple of str, optional
        The compiler's optimisation flags (default :data:`OPTIMISE`). Part of the
        cache key: loops compiled with other flags are other libraries.
    rewrites : tuple of callable, optional
        Rewrites of casadi's generated C, source to source, applied in turn (default
        :data:`REWRITES`; ``()`` compiles casadi's C as it is). Part of the cache key.
    """

    def __init__(self, body: ca.Function, optimise: tuple[str, ...] = OPTIMISE, rewrites: tuple | None = None):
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
            renamed = named(body, "remus_loop_body")
            try:
                lib = load_library(_generate(renamed, REWRITES if rewrites is None else tuple(rewrites)), cc, tuple(optimise))
                lib.remus_loop.restype = ctypes.c_int
                szw, sziw = ctypes.c_longlong(0), ctypes.c_longlong(0)
                lib.remus_loop_work(ctypes.byref(szw), ctypes.byref(sziw))
                self._w = np.zeros(max(int(szw.value), 1))
                self._iw = np.zeros(max(int(sziw.value), 1), dtype=np.int64)
                self._lib = lib
            except subprocess.CalledProcessError as exc:
                first = (exc.stderr or b"").decode(errors="replace").strip().splitlines()[:1]
                _warn(f"compiling a loop with {cc} failed ({first[0] if first else exc}); {_VM_COST}")
                self._lib = None
            except OSError as exc:
                _warn(f"a compiled loop could not be built or loaded ({exc}); {_VM_COST}")
                self._lib = None
        elif not os.environ.get("REMUS_CONTROL_NO_COMPILE"):
            _warn_no_compiler()

    @contextlib.contextmanager
    def recorded(self):
        """Within the block, every :meth:`run` also appends copies of its inputs ``(s0, seq, fixed)`` to the list
        yielded (to replay a closed loop's runs on another build of the same body). Runs flown side by side in
        lanes (:func:`~remus_control.flights.drive_many`) do not go through :meth:`run`: record a campaign
        with ``REMUS_CONTROL_NO_LANES=1``."""
        calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        run = self.run

        def recording(s0, seq, fixed):
            calls.append((np.array(s0, float), np.array(seq, float), np.array(fixed, float)))
            return run(s0, seq, fixed)

        self.run = recording
        try:
            yield calls
        finally:
            del self.run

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
        with NATIVE_CALLS:
            return self._run(s0, seq, fixed, seq.shape[0])

    def _run(self, s0, seq, fixed, n: int) -> tuple[np.ndarray, np.ndarray, int]:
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
        if done < 0:
            raise SolverError(f"the loop body failed at iteration {-1 - done} (a QP inside the autopilot)", where="compiled loop")
        return S, Y, int(done)


@lru_cache(maxsize=1)
def _warn_no_compiler() -> None:
    _warn(f"no C compiler found ($CC, gcc or cc); {_VM_COST} (install gcc for speed)")


@lru_cache(maxsize=32)
def _vm_loop(body: ca.Function, n: int) -> ca.Function:
    return body.mapaccum(n)
