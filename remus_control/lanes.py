"""Several closed-loop runs in one compiled call, side by side in SIMD lanes.

A Monte Carlo campaign flies hundreds of runs of one loop body, and most of a compiled
run is the RK4 plant step: straight-line casadi SX code, about 1,700 additions and
multiplications in dependency chains, which one run at a time leaves the processor's
vector units idle. A :class:`LaneLoop` advances ``width`` runs of the same body in
lockstep, each plant step in four parts (:class:`LaneParts`):

- the sensors of all runs, vectorised;
- each run's autopilot step at its sample instants, casadi's scalar C called once per run
  (between samples its state and command pass through, as the loop body's short-circuit
  ``if_else`` has them);
- what follows the autopilot (the command in effect, the servos, the plant's inputs),
  vectorised;
- the RK4 plant steps of all runs, vectorised: one library shared by every autopilot.

:func:`vector_lanes` rewrites casadi's generated C of an SX function so that every work
variable is a GCC vector of ``width`` doubles, one run per lane. Additions, subtractions,
multiplications and divisions are made on the vectors: IEEE 754 rounds each lane exactly
as the scalar operation. Every other operation (``sin``, ``cos``, ``tan``, ``fabs``,
``fmin``, ``fmax``, comparisons, ``if_else``) is made lane by lane with the scalar code's
own call. So each run's states are the numbers of the run flown alone, and its bits but for
two things no compiled loop fixes: which NaN an operation on two NaNs returns, and the sign
of ``fmin``/``fmax`` of -0.0 and 0.0 (gcc takes both operations as commutative and glibc
returns a tie's second operand, so that sign depends on how each library was compiled).
Neither occurs in the shipped runs, which are compared bit for bit.

The lanes are used on x86-64 only, where neither they nor the loop of one run can fuse a
multiply and an add (no FMA without ``-mfma``, which neither is compiled with; other
processors fuse, and might fuse differently in vector and scalar code). A lane is 4
doubles where the processor has AVX2 (the vectorised functions alone are compiled for it),
otherwise SSE2's 2, the x86-64 baseline. A run whose state stops being finite is left
to finish with the others and its rows after that step are zeroed, as
:meth:`~remus_control.codegen.Loop.run` leaves them.

Runs reach a lane loop as :class:`~remus_control.flights.LoopCall` requests of flights
(:mod:`remus_control.flights`).
"""

from __future__ import annotations

import ctypes
import os
import platform
import re
import subprocess
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .codegen import NATIVE_CALLS, OPTIMISE, compiler_available, generate_c, load_library, named
from .errors import SolverError

__all__ = ["lane_width", "step_library", "LaneLoop", "LaneParts", "lanes_enabled", "vector_lanes"]


@lru_cache(maxsize=1)
def lane_width() -> int:
    """Runs per lane call: 4 (an AVX2 register of doubles) where the processor has AVX2, else 2 (SSE2's, the x86-64
    baseline); 0 (no lanes) off x86-64."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return 0
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            return 4 if re.search(r"^flags\s*:.*\bavx2\b", f.read(), re.M) else 2
    except OSError:
        return 2


_SIGNATURE = r"\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, casadi_real\* w, int mem\)"
_WRAPPER = r"CASADI_SYMBOL_EXPORT int {name}" + _SIGNATURE + r"\{{\n  return (casadi_f\d+)\(arg, res, iw, w, mem\);\n\}}"
_VARIABLE = re.compile(r"\ba\d+\b")
_LOAD = re.compile(r"(a\d+)=arg\[(\d+)\]\? arg\[\2\]\[(\d+)\] : 0;")
_STORE = re.compile(r"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=(a\d+);")
_CONSTANT = re.compile(r"(a\d+)=(-?[0-9.]+(?:e[+-]?\d+)?);")
#: A vector operation with the scalar's rounding: two variables, or a literal and a variable, under + - * /.
_ARITHMETIC = re.compile(r"(a\d+)=\((?:a\d+|-?[0-9.]+(?:e[+-]?\d+)?)[-+*/](?:a\d+|-?[0-9.]+(?:e[+-]?\d+)?)\);|(a\d+)=\(-a\d+\);")
_ASSIGNMENT = re.compile(r"(a\d+)=(.+);")


def vector_lanes(source: str, name: str, width: int) -> str | None:
    """``source`` with ``void {name}_lanes(arg, res)`` appended: SX function ``name`` over ``width`` runs at once.

    ``arg[i * width + j]`` and ``res[i * width + j]`` are input and output ``i`` of run ``j``
    (never null). None when ``name`` is not a straight-line SX function of casadi's code
    generator or holds a statement this rewrite does not know (then the runs go one at a time).
    """
    wrapper = re.search(_WRAPPER.format(name=re.escape(name)), source)
    if wrapper is None:
        return None
    head = re.search(rf"static int {wrapper.group(1)}{_SIGNATURE} \{{\n", source)
    if head is None:
        return None
    end = source.find("\n  return 0;\n}\n", head.end())
    if end < 0:
        return None
    vec = "remus_lane_t"
    out = []
    for line in source[head.end() : end].splitlines():
        s = line.strip()
        if not s:
            continue
        if s.startswith("casadi_real a") and s.endswith(";"):
            out.append("  " + vec + s[len("casadi_real") :])
        elif m := _LOAD.fullmatch(s):
            a, i, k = m.groups()
            out.append(f"  {a}=({vec}){{" + ", ".join(f"arg[{i}*{width}+{j}][{k}]" for j in range(width)) + "};")
        elif m := _STORE.fullmatch(s):
            i, k, a = m.groups()
            out.append("  " + " ".join(f"res[{i}*{width}+{j}][{k}]={a}[{j}];" for j in range(width)))
        elif m := _CONSTANT.fullmatch(s):
            out.append(f"  {m.group(1)}=({vec}){{" + ", ".join([m.group(2)] * width) + "};")
        elif _ARITHMETIC.fullmatch(s):
            out.append("  " + s)
        elif m := _ASSIGNMENT.fullmatch(s):
            a, expr = m.groups()
            if not re.fullmatch(r"[\w.+\-*/()<>=!?:&|, ]+", expr) or re.search(r"\b(arg|res|w|iw)\b", expr):
                return None
            lanes = [_VARIABLE.sub(lambda v, j=j: f"{v.group(0)}[{j}]", expr) for j in range(width)]
            out.append(f"  {a}=({vec}){{" + ", ".join(lanes) + "};")
        else:
            return None
    return (
        source
        + "\n#ifndef REMUS_LANE_T\n#define REMUS_LANE_T\n"
        + f"typedef double {vec} __attribute__((vector_size({8 * width})));\n#endif\n"
        + ('__attribute__((target("avx2"))) ' if width == 4 else "")  # AVX2's 4 doubles; no FMA
        + f"void {name}_lanes(const casadi_real** arg, casadi_real** res) {{\n"
        + "\n".join(out)
        + "\n}\n"
    )


_DRIVER = r"""
#include <math.h>
#include <stddef.h>
#include <string.h>

/* n plant steps of REMUS_WIDTH runs side by side: run j's state s0[j], its per-step inputs
   seq[j] (n rows), its fixed inputs fixed[j], its states after each step s_out[j] (n rows).
   Each step: the sensors of all runs (remus_lane_sense_lanes), each run's autopilot at its
   sample instants (remus_lane_ctrl; between them its state and command pass through), what
   follows for all runs (remus_lane_act_lanes), the plant steps of all runs (step(), a
   vectorised step's library). done[j]: steps completed (n, or k < n when its state became
   non-finite at step k; its rows after k are zeroed). Returns 0, or -1 - k when an
   autopilot's step failed at step k. */
typedef void (*remus_lane_step_t)(const double** arg, double** res);

int remus_lanes(remus_lane_step_t step, int n, const double** s0, const double** seq, const double** fixed,
                double** s_out, double* w, casadi_int* iw, int* done) {
  enum { W = REMUS_WIDTH };
  const double* carg[REMUS_CTRL_SZ_ARG];
  double* cres[REMUS_CTRL_SZ_RES];
  const double* aarg[5 * W];
  double* ares[3 * W];
  const double* sarg[6 * W];
  double* sres[W];
  double cv[W][2 * REMUS_NX], stepped[W][REMUS_NC + REMUS_NCMD + 1], u[W][2 * REMUS_NU];
  const double* s[W];
  int alive = W;
  for (int j = 0; j < W; ++j) { s[j] = s0[j]; done[j] = n; }
  for (int k = 0; k < n && alive; ++k) {
    for (int j = 0; j < W; ++j) {
      const double* q = seq[j] + (size_t)k * REMUS_NQ;
      double* row = s_out[j] + (size_t)k * REMUS_NS;
      aarg[0 * W + j] = s[j]; aarg[1 * W + j] = q; aarg[2 * W + j] = fixed[j];
      aarg[3 * W + j] = cv[j]; aarg[4 * W + j] = stepped[j];
      ares[0 * W + j] = u[j]; ares[1 * W + j] = u[j] + REMUS_NU; ares[2 * W + j] = row + REMUS_NX;
      sres[j] = cv[j];
    }
    remus_lane_sense_lanes(aarg, sres);
    for (int j = 0; j < W; ++j) {
      const double* q = seq[j] + (size_t)k * REMUS_NQ;
      if (q[REMUS_SAMPLE] > REMUS_SAMPLE_THRESHOLD) {
        carg[0] = s[j] + REMUS_XC; carg[1] = cv[j] + REMUS_NX; carg[2] = q + REMUS_REF; carg[3] = fixed[j] + REMUS_GAINS;
        cres[0] = stepped[j]; cres[1] = stepped[j] + REMUS_NC;
        if (remus_lane_ctrl(carg, cres, iw, w, 0)) return -1 - k;
      } else {
        memcpy(stepped[j], s[j] + REMUS_XC, sizeof(double) * REMUS_NC);
        memcpy(stepped[j] + REMUS_NC, s[j] + REMUS_CMD, sizeof(double) * REMUS_NCMD);
      }
    }
    remus_lane_act_lanes(aarg, ares);
    for (int j = 0; j < W; ++j) {
      sarg[0 * W + j] = s[j]; sarg[1 * W + j] = u[j]; sarg[2 * W + j] = u[j] + REMUS_NU;
      sarg[3 * W + j] = fixed[j] + REMUS_P; sarg[4 * W + j] = fixed[j] + REMUS_VC; sarg[5 * W + j] = fixed[j] + REMUS_DT;
      sres[j] = s_out[j] + (size_t)k * REMUS_NS;
    }
    step(sarg, sres);
    for (int j = 0; j < W; ++j) {
      double* row = s_out[j] + (size_t)k * REMUS_NS;
      if (done[j] == n)
        for (int i = 0; i < REMUS_NS; ++i)
          if (!isfinite(row[i])) { done[j] = k; --alive; break; }
      s[j] = row;
    }
  }
  for (int j = 0; j < W; ++j)
    if (done[j] < n - 1)
      memset(s_out[j] + (size_t)(done[j] + 1) * REMUS_NS, 0, sizeof(double) * (size_t)(n - 1 - done[j]) * REMUS_NS);
  return 0;
}

int remus_lanes_work(casadi_int* sz_w, casadi_int* sz_iw) {
  casadi_int a, r;
  return remus_lane_ctrl_work(&a, &r, sz_iw, sz_w);
}
"""


def lanes_enabled() -> bool:
    """False when ``REMUS_CONTROL_NO_LANES`` is set to anything but ``0`` or empty: every run then goes on its own."""
    return os.environ.get("REMUS_CONTROL_NO_LANES", "") in ("", "0")


@dataclass(frozen=True)
class LaneParts:
    """A closed-loop body in the parts a :class:`LaneLoop` flies (:func:`~remus_control.closedloop.lane_parts`).

    ``sense(s, seq, fixed) -> [captured; visible]`` and ``act(s, seq, fixed, cv, stepped) -> (u0,
    u1, rest)`` are SX (vectorised over the runs); ``control(xc, visible, ref, gains) -> (xc, cmd)``
    is the autopilot's step, run for each run at its sample instants; ``step`` the SX plant step
    ``(x, u0, u1, p, vc, dt) -> x_next``; ``offsets`` the driver's constants (where things lie in
    the state, sequence and fixed inputs).
    """

    sense: ca.Function
    control: ca.Function
    act: ca.Function
    step: ca.Function
    offsets: dict


@lru_cache(maxsize=8)
def step_library(step: ca.Function, width: int, optimise: tuple[str, ...]) -> ctypes.CDLL | None:
    """The compiled library of SX function ``step`` vectorised over ``width`` runs (``remus_lane_step_lanes``).

    One per step, width and flags, shared by every body that steps the same plant: the RK4
    step is compiled once per machine, not once per autopilot. None when it cannot be
    vectorised or compiled.
    """
    cc = compiler_available()
    source = vector_lanes(generate_c([named(step, "remus_lane_step")]), "remus_lane_step", width) if cc is not None else None
    try:
        return None if source is None else load_library(source, cc, optimise, symbols=("remus_lane_step_lanes",))
    except (OSError, subprocess.CalledProcessError):
        return None


class LaneLoop:
    """``width`` runs of one closed-loop body at once: vectorised sensors, servos and plant step, per-run autopilot steps.

    Parameters
    ----------
    parts : callable
        ``parts()`` gives the body's :class:`LaneParts`; called when the lanes are first needed
        (so a body whose runs never go side by side costs no compilation).
    width : int, optional
        Runs side by side (default :func:`lane_width`).

    :attr:`is_compiled` is False (and the runs go one at a time) without a compiler, off
    x86-64, or when the step cannot be vectorised.
    """

    def __init__(self, parts, optimise=OPTIMISE, width: int | None = None):
        self._parts, self._optimise = parts, tuple(optimise)
        self.width = lane_width() if width is None else width
        self._lib = None
        self._built = False

    def _build(self) -> None:
        self._built = True
        cc = compiler_available()
        if cc is None or self.width < 2:
            return
        parts: LaneParts = self._parts()
        step = parts.step
        if not (step.is_a("SXFunction") and parts.sense.is_a("SXFunction") and parts.act.is_a("SXFunction")):
            return
        self.nx, self.nu = step.size1_out(0), step.size1_in(1)
        self.ns = self.nx + parts.act.size1_out(2)
        self.nq, self.nf = parts.act.size1_in(1), parts.act.size1_in(2)
        self._step = step_library(step, self.width, self._optimise)
        if self._step is None:
            return

        control = named(parts.control, "remus_lane_ctrl")
        source = generate_c([named(parts.sense, "remus_lane_sense"), named(parts.act, "remus_lane_act"), control])
        for name in ("remus_lane_sense", "remus_lane_act"):
            source = vector_lanes(source, name, self.width)
            if source is None:
                return
        defines = {
            **parts.offsets,
            "REMUS_WIDTH": self.width,
            "REMUS_NX": self.nx,
            "REMUS_NU": self.nu,
            "REMUS_NS": self.ns,
            "REMUS_NQ": self.nq,
            "REMUS_CTRL_SZ_ARG": max(control.sz_arg(), 4),
            "REMUS_CTRL_SZ_RES": max(control.sz_res(), 2),
        }
        source += "".join(f"#define {k} {v}\n" for k, v in defines.items()) + _DRIVER
        try:
            lib = load_library(source, cc, self._optimise, symbols=("remus_lanes", "remus_lanes_work"))
        except (OSError, subprocess.CalledProcessError):
            return  # the runs go one at a time, on loops that compiled
        lib.remus_lanes.restype = ctypes.c_int
        szw, sziw = ctypes.c_longlong(0), ctypes.c_longlong(0)
        lib.remus_lanes_work(ctypes.byref(szw), ctypes.byref(sziw))
        self._w = np.zeros(max(int(szw.value), 1))
        self._iw = np.zeros(max(int(sziw.value), 1), dtype=np.int64)
        self._step_address = ctypes.c_void_p(ctypes.cast(self._step.remus_lane_step_lanes, ctypes.c_void_p).value)
        self._lib = lib

    @property
    def is_compiled(self) -> bool:
        """True when the lanes run in native code (built, or loaded from the cache, on first asking)."""
        if not self._built:
            self._build()
        return self._lib is not None

    def run(self, calls: list) -> list[tuple[np.ndarray, np.ndarray, int]]:
        """Run up to ``width`` :class:`~remus_control.flights.LoopCall` of this body; each result as its ``call.run()``'s.

        The runs go side by side for as many steps as the shortest has; the rest of a longer
        one goes on its own loop from the state it reached (the loop carries nothing else,
        so that is the same run).
        """
        if not self.is_compiled or not 1 <= len(calls) <= self.width:
            raise ValueError(f"a compiled lane loop runs 1 to {self.width} runs")
        real = len(calls)
        calls = [*calls, *[calls[0]] * (self.width - real)]  # idle lanes fly a copy of the first, whose results are dropped
        s0 = [np.ascontiguousarray(c.s0, dtype=float).reshape(self.ns) for c in calls]
        seq = [np.ascontiguousarray(c.seq, dtype=float).reshape(-1, self.nq) for c in calls]
        fixed = [np.ascontiguousarray(c.fixed, dtype=float).reshape(self.nf) for c in calls]
        n = min(q.shape[0] for q in seq)
        S = [np.zeros((q.shape[0], self.ns)) for q in seq[:real]] + [np.zeros((n, self.ns)) for _ in range(self.width - real)]
        pointers = ctypes.c_void_p * self.width
        done = (ctypes.c_int * self.width)()
        with NATIVE_CALLS:  # its work arrays are this object's (codegen.NATIVE_CALLS)
            status = self._lib.remus_lanes(
                self._step_address,
                ctypes.c_int(n),
                pointers(*(a.ctypes.data for a in s0)),
                pointers(*(a.ctypes.data for a in seq)),
                pointers(*(a.ctypes.data for a in fixed)),
                pointers(*(a.ctypes.data for a in S)),
                self._w.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                self._iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
                done,
            )
        if status < 0:
            raise SolverError(f"an autopilot step failed at iteration {-1 - status}", where="compiled lane loop")
        out = []
        for call, start, q, f, states, d in zip(calls[:real], s0, seq, fixed, S, done):
            if d == n and len(q) > n:  # the longer run's remaining steps, on its own
                tail, _, dt = call.loop.run(states[n - 1] if n else start, q[n:], f)
                states[n:] = tail
                d = n + dt
            out.append((states, np.zeros((len(q), 0)), int(d)))
        return out
