"""Is the C export the verified autopilot? Compile it, replay what the Python autopilot saw, fly it.

:func:`check_export` compiles an export (:mod:`remus_control.export`) with the system C
compiler, feeds it the sensor sequence the Python autopilot saw during the design's
manoeuvre (noisy, held, late, as the sensor model makes it; for a scheduled design also
through a speed change across its grid) and requires the same commands to
:data:`COMMAND_TOL`; then it flies the nonlinear closed loop with the *compiled*
autopilot in the loop (:class:`CompiledAutopilot`, through ctypes) and requires the
trajectory of the Python autopilot and of the compiled closed loop the verification
flies, to :data:`TRAJECTORY_TOL`. The external symbols of the object file are listed
(libm only).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .closedloop import SteppedFromPython
from .codegen import compiler_available
from .errors import ExportError
from .export import COMMANDS, REFERENCES, Export
from .model import STATE_INDEX

__all__ = ["CheckResult", "CompiledAutopilot", "check_export", "build_library", "COMMAND_TOL", "TRAJECTORY_TOL"]

#: Largest command difference (rad) between the C export and the Python autopilot that ``check_export`` accepts.
COMMAND_TOL = 1e-12
#: Largest state difference (m, m/s, rad) between the closed loops flown with either.
TRAJECTORY_TOL = 1e-9


class CompiledAutopilot:
    """A compiled export, driven from Python through ctypes; flies in ``simulate_closed_loop`` like any autopilot.

    It has no casadi step (``casadi_step = None``), so the closed loop calls :meth:`step`
    every sample, which calls the C ``step``. Everything else (trim, loops, dt, ...) is the
    exported autopilot's.
    """

    casadi_step = None
    gains = np.zeros(0)
    xc0 = np.zeros(0)
    n_state = 0

    def __init__(self, export: Export, library: Path):
        self._export, self._lib = export, ctypes.CDLL(str(library))
        self.source = export.autopilot  # the autopilot exported (propulsion reads its depth reference model)
        c, d = export.c_name, ctypes.c_double
        self._M = type("Measured", (ctypes.Structure,), {"_fields_": [(s, d) for s in export.signals]})
        self._R = type("Reference", (ctypes.Structure,), {"_fields_": [(k, d) for k in REFERENCES]})
        self._C = type("Command", (ctypes.Structure,), {"_fields_": [(k, d) for k in COMMANDS]})
        sz = export.sizes
        self._S = type(
            "State",
            (ctypes.Structure,),
            {
                "_fields_": [
                    ("xc", d * max(export.n_state, 1)),
                    ("last", d * 2),
                    ("iw", ctypes.c_longlong * max(sz["iw"], 1)),
                    ("w", d * max(sz["w"], 1)),
                ]
            },
        )
        if self._lib.remus_check_state_size() != ctypes.sizeof(self._S):
            raise ExportError("the state struct's size in C differs from its Python mirror", where=str(library))
        self._step = getattr(self._lib, f"{c}_step")
        self._step.restype = ctypes.c_int
        self._state = self._S()
        getattr(self._lib, f"{c}_init")(ctypes.byref(self._state))
        self._reset = getattr(self._lib, f"{c}_reset")
        self._m, self._r, self._c = self._M(), self._R(), self._C()
        self.solver_peak = 0

    def __getattr__(self, name):
        return getattr(self._export.autopilot, name)

    def reset(self) -> None:
        self._reset(ctypes.byref(self._state))

    def step(self, y, ref) -> np.ndarray:
        for s in self._export.signals:
            setattr(self._m, s, float(y[STATE_INDEX[s]]))
        self._r.z_ref, self._r.psi_ref = float(ref[0]), float(ref[1])
        rc = self._step(ctypes.byref(self._state), ctypes.byref(self._m), ctypes.byref(self._r), ctypes.byref(self._c))
        if rc != 0:
            why = "a non-finite input" if rc == 1 else "the QP solver failed"
            raise ExportError(f"step returned {rc} ({why})", where=self._export.c_name)
        if self._export.qps:
            peak, capacity, in_use = self.solver_memory()
            self.solver_peak = max(self.solver_peak, peak)
            if in_use != 0 or peak > capacity:
                raise ExportError(
                    f"the QP solver's arena holds {in_use} bytes after a step (peak {peak} of {capacity})",
                    where=self._export.c_name,
                )
        return np.array([self._c.delta_s, self._c.delta_r])

    def solver_memory(self) -> tuple[int, int, int]:
        """The QP solver's arena: peak bytes, capacity bytes, bytes in use (an MPC export only)."""
        vals = [ctypes.c_size_t(0) for _ in range(3)]
        getattr(self._lib, f"{self._export.c_name}_solver_memory")(*(ctypes.byref(v) for v in vals))
        return tuple(int(v.value) for v in vals)


@dataclass
class CheckResult:
    """What :func:`check_export` measured; ``passed`` when both differences are within tolerance."""

    design: str
    runs: list
    samples: int
    command_error: float
    trajectory_error: float
    compiler: str
    warnings: str
    undefined_symbols: list
    #: the QP solver's arena (MPC exports): (peak bytes used, bytes available); None without a QP
    solver_memory: tuple | None = None

    @property
    def passed(self) -> bool:
        return self.command_error <= COMMAND_TOL and self.trajectory_error <= TRAJECTORY_TOL

    def text(self) -> str:
        return (
            f"{'PASS' if self.passed else 'FAIL'}  {self.design}: {self.samples} samples over {len(self.runs)} run(s) "
            f"({'; '.join(self.runs)}); largest command difference C vs Python {self.command_error:.3g} rad "
            f"(<= {COMMAND_TOL:g}); nonlinear closed loop with the C autopilot vs the Python and the verification's loop, "
            "largest state difference "
            f"{self.trajectory_error:.3g} (<= {TRAJECTORY_TOL:g}); compiled with {Path(self.compiler).name}, "
            f"external symbols: {', '.join(self.undefined_symbols) or 'none'}"
            + (f"; QP solver arena peak {self.solver_memory[0]} of {self.solver_memory[1]} bytes" if self.solver_memory else "")
        )


_CHECK_FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wno-unused-parameter", "-pedantic"]


def build_library(export: Export, cc: str, tmp: Path) -> tuple[Path, str, list]:
    """Compile the export (strict C99 warnings) into a shared library in ``tmp``: (library, warnings, external symbols)."""
    c = export.c_name
    src = export.folder / f"{c}.c"
    probe = tmp / "remus_check.c"
    probe.write_text(
        f'#include <stddef.h>\n#include "{c}.h"\nsize_t remus_check_state_size(void) {{ return sizeof({c}_state); }}\n'
    )
    obj = tmp / f"{c}.o"
    try:
        # compiled once, position-independent: the object is both what nm reads and what the library links
        built = subprocess.run(
            [cc, *_CHECK_FLAGS, "-fPIC", "-c", str(src), "-o", str(obj)], capture_output=True, text=True, check=False
        )
        if built.returncode != 0:
            raise ExportError(f"the export does not compile: {built.stderr.strip().splitlines()[0]}", where=str(src))
        lib = tmp / f"lib{c}.so"
        linked = subprocess.run(
            [cc, *_CHECK_FLAGS, "-fPIC", "-shared", f"-I{export.folder}", str(obj), str(probe), "-o", str(lib), "-lm"],
            capture_output=True,
            text=True,
            check=False,
        )
        if linked.returncode != 0:
            raise ExportError(f"the export does not link: {linked.stderr.strip().splitlines()[0]}", where=str(src))
    except OSError as exc:
        raise ExportError(f"cannot run the C compiler: {exc.strerror or exc}", where=cc) from None
    undefined = []
    nm = shutil.which("nm")
    if nm:
        out = subprocess.run([nm, "-u", str(obj)], capture_output=True, text=True, check=False).stdout
        undefined = sorted({line.split()[-1] for line in out.splitlines() if line.strip()})
    return lib, built.stderr.strip(), undefined


def check_export(export: Export, *, compiler: str | None = None) -> CheckResult:
    """Compile an export and require it to be the verified autopilot (see the module docstring).

    Raises
    ------
    ExportError
        No C compiler, or the export does not compile.
    """
    from .manoeuvre import run_manoeuvre

    cc = compiler or compiler_available()
    if cc is None:
        raise ExportError("no C compiler found (set $CC or install gcc)", where="--check")
    design, ap = export.design, export.autopilot
    runs = [("the design's manoeuvre", {})]
    # a speed change across the schedule's grid, or across the envelope of any law that adapts to the
    # measured speed (``frozen`` gives another law there: the nonlinear MPC's thrust and linearisation follow u)
    envelope = design.envelope_speeds() if design.envelope else []
    adapts = len(envelope) > 1 and ap.frozen(envelope[-1]) is not ap
    s = getattr(ap, "speeds", None) or (envelope if adapts else None)
    if s:
        runs.append(
            (
                f"speed {s[0]:g} -> {s[-1]:g} -> {s[len(s) // 2]:g} m/s",
                {"speed_profile": [(0.0, s[0]), (15.0, s[-1]), (30.0, s[len(s) // 2])]},
            )
        )
    cmd_err = traj_err = 0.0
    samples = 0
    with tempfile.TemporaryDirectory(prefix="remus-export-") as tmp:
        lib, warn, undefined = build_library(export, cc, Path(tmp))
        compiled = CompiledAutopilot(export, lib)
        for _, kw in runs:
            rec = SteppedFromPython(ap)
            python = run_manoeuvre(design, autopilot=rec, **kw)
            compiled.reset()
            for y, ref, cmd in zip(rec.y, rec.ref, rec.cmd):
                cmd_err = max(cmd_err, float(np.max(np.abs(compiled.step(y, ref) - cmd))))
            samples += len(rec.y)
            flown = run_manoeuvre(design, autopilot=compiled, **kw).trajectory.x
            verified = run_manoeuvre(design, autopilot=ap, **kw).trajectory.x  # the compiled loop verification flies
            for other in (python.trajectory.x, verified):
                same = other.shape == flown.shape and np.array_equal(np.isnan(other), np.isnan(flown))
                traj_err = max(traj_err, float(np.nanmax(np.abs(other - flown))) if same else math.inf)
        memory = (compiled.solver_peak, compiled.solver_memory()[1]) if export.qps else None
    return CheckResult(design.name, [name for name, _ in runs], samples, cmd_err, traj_err, cc, warn, undefined, memory)
