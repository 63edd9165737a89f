"""Several closed-loop runs in one compiled call, their plant steps side by side in SIMD lanes.

A Monte Carlo campaign flies hundreds of runs of one loop body, and most of a compiled
run is the RK4 plant step: straight-line casadi SX code, about 1,700 additions and
multiplications in dependency chains, which one run at a time leaves the processor's
vector units idle. A :class:`LaneLoop` advances ``width`` runs of the same body in
lockstep:

- each run's *pre-step* (sensors, the sampled autopilot, the fin servos: the loop body
  up to the plant's inputs) is casadi's generated C, called once per run;
- the plant steps of all runs are one call of the RK4 step rewritten by
  :func:`vector_lanes`: every work variable a GCC vector of ``width`` doubles, one per
  run. Additions, subtractions, multiplications and divisions are made on the vectors:
  IEEE 754 rounds each lane exactly as the scalar operation, so every lane holds the
  same bits as the run flown alone. Every other operation (``sin``, ``cos``, ``tan``,
  ``fabs``, comparisons, ``if_else``) is made lane by lane with the scalar code's own
  call.

The lanes are used on x86-64 only, where neither they nor the loop of one run can fuse a
multiply and an add (no FMA without ``-mfma``, which neither is compiled with; other
processors fuse, and might fuse differently in vector and scalar code). A lane is 4
doubles where the processor has AVX2 (the vectorised step alone is compiled for it),
otherwise SSE2's 2, the x86-64 baseline. A run whose state stops being finite is left
to finish with the others and its rows after that step are zeroed, as
:meth:`~remus_control.codegen.Loop.run` leaves them.

Runs reach a lane loop as :class:`LoopCall` requests: a flight is a generator that yields
its compiled loop's call and receives the result (:func:`drive` runs one,
:func:`drive_many` runs many with their calls grouped into lanes). The Python of a
flight, before and after its loop, is the same either way.
"""

from __future__ import annotations

import ctypes
import functools
import os
import platform
import re
import subprocess
from collections.abc import Generator, Iterable
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .codegen import OPTIMISE, Loop, compiler_available, generate_c, load_library

__all__ = ["driven", "lane_width", "step_library", "LaneLoop", "LoopCall", "drive", "drive_many", "lanes_enabled", "vector_lanes"]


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
        + f"\ntypedef double {vec} __attribute__((vector_size({8 * width})));\n"
        + ('__attribute__((target("avx2"))) ' if width == 4 else "")  # AVX2's 4 doubles; no FMA
        + f"void {name}_lanes(const casadi_real** arg, casadi_real** res) {{\n"
        + "\n".join(out)
        + "\n}\n"
    )


_DRIVER = r"""
#include <math.h>
#include <stddef.h>
#include <string.h>

/* n plant steps of REMUS_WIDTH runs side by side, the plant steps by step() (a vectorised
   step's library): run j's state s0[j], its per-step inputs seq[j] (n rows), its fixed
   inputs fixed[j], its states after each step s_out[j] (n rows). done[j]: steps completed
   (n, or k < n when its state became non-finite at step k; its rows after k are zeroed).
   Returns 0, or -1 - k when a pre-step failed at step k. */
typedef void (*remus_lane_step_t)(const double** arg, double** res);

int remus_lanes(remus_lane_step_t step, int n, const double** s0, const double** seq, const double** fixed, double** s_out,
                double* w, casadi_int* iw, int* done) {
  const double* arg[REMUS_PRE_SZ_ARG];
  double* res[REMUS_PRE_SZ_RES];
  const double* sarg[6 * REMUS_WIDTH];
  double* sres[REMUS_WIDTH];
  double u[REMUS_WIDTH][2 * REMUS_NU];
  const double* s[REMUS_WIDTH];
  int alive = REMUS_WIDTH;
  for (int j = 0; j < REMUS_WIDTH; ++j) { s[j] = s0[j]; done[j] = n; }
  for (int k = 0; k < n && alive; ++k) {
    for (int j = 0; j < REMUS_WIDTH; ++j) {
      double* row = s_out[j] + (size_t)k * REMUS_NS;
      arg[0] = s[j]; arg[1] = seq[j] + (size_t)k * REMUS_NQ; arg[2] = fixed[j];
      res[0] = u[j]; res[1] = u[j] + REMUS_NU; res[2] = row + REMUS_NX;
      if (remus_lane_pre(arg, res, iw, w, 0)) return -1 - k;
      sarg[0 * REMUS_WIDTH + j] = s[j];
      sarg[1 * REMUS_WIDTH + j] = u[j];
      sarg[2 * REMUS_WIDTH + j] = u[j] + REMUS_NU;
      sarg[3 * REMUS_WIDTH + j] = fixed[j] + REMUS_P;
      sarg[4 * REMUS_WIDTH + j] = fixed[j] + REMUS_VC;
      sarg[5 * REMUS_WIDTH + j] = fixed[j] + REMUS_DT;
      sres[j] = row;
    }
    step(sarg, sres);
    for (int j = 0; j < REMUS_WIDTH; ++j) {
      double* row = s_out[j] + (size_t)k * REMUS_NS;
      if (done[j] == n)
        for (int i = 0; i < REMUS_NS; ++i)
          if (!isfinite(row[i])) { done[j] = k; --alive; break; }
      s[j] = row;
    }
  }
  for (int j = 0; j < REMUS_WIDTH; ++j)
    if (done[j] < n - 1)
      memset(s_out[j] + (size_t)(done[j] + 1) * REMUS_NS, 0, sizeof(double) * (size_t)(n - 1 - done[j]) * REMUS_NS);
  return 0;
}

int remus_lanes_work(casadi_int* sz_w, casadi_int* sz_iw) {
  casadi_int a, r;
  return remus_lane_pre_work(&a, &r, sz_iw, sz_w);
}
"""


def lanes_enabled() -> bool:
    """False when ``REMUS_CONTROL_NO_LANES`` is set to anything but ``0`` or empty: every run then goes on its own."""
    return os.environ.get("REMUS_CONTROL_NO_LANES", "") in ("", "0")


_STEPS: dict = {}


def step_library(step: ca.Function, width: int, optimise: tuple[str, ...]) -> ctypes.CDLL | None:
    """The compiled library of SX function ``step`` vectorised over ``width`` runs (``remus_lane_step_lanes``).

    One per step, width and flags, shared by every body that steps the same plant: the RK4
    step is compiled once per machine, not once per autopilot. None when it cannot be
    vectorised or compiled.
    """
    key = (step, width, optimise)
    if key not in _STEPS:
        cc = compiler_available()
        named = ca.Function("remus_lane_step", step.sx_in(), step.call(step.sx_in()))
        source = vector_lanes(generate_c([named]), "remus_lane_step", width) if cc is not None else None
        try:
            _STEPS[key] = None if source is None else load_library(source, cc, optimise, symbols=("remus_lane_step_lanes",))
        except (OSError, subprocess.CalledProcessError):
            _STEPS[key] = None
    return _STEPS[key]


class LaneLoop:
    """``width`` runs of one closed-loop body at once: per-run pre-steps, one vectorised plant step.

    Parameters
    ----------
    parts : callable
        ``parts() -> (pre, step, fixed_offsets)``, called when the lanes are first needed
        (so a body whose runs never go side by side costs no compilation):

        - ``pre(s, seq, fixed) -> (u0, u1, rest)``: the plant's inputs at the step's start
          and end, and the carried state after the plant's (``s_next = [x_next; rest]``); no solver;
        - ``step``: the SX plant step ``(x, u0, u1, p, vc, dt) -> x_next``; ``x`` is the
          first ``step.size1_out(0)`` entries of the carried state;
        - ``fixed_offsets``: where ``p``, ``vc`` and ``dt`` start in the fixed inputs.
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
        pre, step, (p, vc, dt) = self._parts()
        if not step.is_a("SXFunction"):
            return
        self.nx, self.nu = step.size1_out(0), step.size1_in(1)
        self.ns = self.nx + pre.size1_out(2)
        self.nq, self.nf = pre.size1_in(1), pre.size1_in(2)
        self._step = step_library(step, self.width, self._optimise)
        if self._step is None:
            return
        sym = pre.mx_in() if pre.is_a("MXFunction") else pre.sx_in()
        pre = ca.Function("remus_lane_pre", sym, pre.call(sym))
        source = generate_c([pre])
        defines = {
            "REMUS_WIDTH": self.width,
            "REMUS_NX": self.nx,
            "REMUS_NU": self.nu,
            "REMUS_NS": self.ns,
            "REMUS_NQ": self.nq,
            "REMUS_P": p,
            "REMUS_VC": vc,
            "REMUS_DT": dt,
            "REMUS_PRE_SZ_ARG": max(pre.sz_arg(), 3),
            "REMUS_PRE_SZ_RES": max(pre.sz_res(), 3),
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

    def run(self, calls: list[LoopCall]) -> list[tuple[np.ndarray, np.ndarray, int]]:
        """Run up to ``width`` calls of this body; each result as its own ``call.run()``'s.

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
            raise ValueError(f"a lane loop's pre-step failed at iteration {-1 - status}")
        out = []
        for call, q, f, states, d in zip(calls[:real], seq, fixed, S, done):
            if d == n and len(q) > n:  # the longer run's remaining steps, on its own
                tail, _, dt = call.loop.run(states[n - 1] if n else s0[0], q[n:], f)
                states[n:] = tail
                d = n + dt
            out.append((states, np.zeros((len(q), 0)), int(d)))
        return out


@dataclass(frozen=True)
class LoopCall:
    """A flight's request to run its compiled loop: ``loop.run(s0, seq, fixed)``, or in lanes with others of ``lanes``."""

    loop: Loop
    lanes: LaneLoop | None
    s0: np.ndarray
    seq: np.ndarray
    fixed: np.ndarray

    def run(self):
        """The loop's result for this call alone."""
        return self.loop.run(self.s0, self.seq, self.fixed)


def _resume(flight: Generator, call: LoopCall | None, result=None, error: BaseException | None = None):
    """The flight's next call (or StopIteration): started (``call`` None), sent ``result``, or ``error`` raised at its yield."""
    if call is None:
        return next(flight)
    if error is not None:
        return flight.throw(error)
    return flight.send(result)


def _run_alone(call: LoopCall):
    """``(result, None)`` of the call on its own loop, or ``(None, error)``: the flight's to raise where it yields."""
    try:
        return call.run(), None
    except Exception as exc:  # noqa: BLE001 - handed to the flight, which raises or handles it
        return None, exc


def driven(flight, name: str, summary: str):
    """The function that flies ``flight(*args, **kwargs)`` to its end (:func:`drive`) and returns its value.

    Its signature is ``flight``'s; its docstring is ``summary`` followed by ``flight``'s from its
    ``Parameters`` section on, so the two never drift apart.
    """

    @functools.wraps(flight)
    def run(*args, **kwargs):
        return drive(flight(*args, **kwargs))

    run.__name__ = run.__qualname__ = name
    doc = flight.__doc__ or ""
    at = doc.find("Parameters\n")
    start = doc.rfind("\n", 0, at) + 1 if at >= 0 else len(doc)
    run.__doc__ = summary + ("\n\n" + doc[start:] if at >= 0 else "")
    return run


def drive(flight: Generator):
    """Run one flight generator to its end, each :class:`LoopCall` it yields on its own loop; its return value."""
    try:
        call = _resume(flight, None)
        while True:
            call = _resume(flight, call, *_run_alone(call))
    except StopIteration as stop:
        return stop.value


def drive_many(flights: Iterable[Generator]) -> list:
    """The return values of ``flights``, in order; their loop calls of one lane loop run ``width`` at a time.

    A few flights are in progress at once (at most 12 wait for partners; then the
    oldest runs on its own), so memory does not grow with the number of flights. An exception
    from a flight goes on at once, as from a loop over them.
    """
    results: dict[int, object] = {}
    waiting: list[tuple[int, Generator, LoopCall]] = []
    use_lanes = lanes_enabled()

    def advance(i: int, flight: Generator, call: LoopCall | None, result=None, error=None) -> None:
        try:
            nxt = _resume(flight, call, result, error)
        except StopIteration as stop:
            results[i] = stop.value
            return
        waiting.append((i, flight, nxt))

    def run_first(force: bool) -> bool:
        """Run the oldest waiting call, in lanes with partners if it has them; False if it waits for one instead."""
        call = waiting[0][2]
        lanes = call.lanes if use_lanes and call.lanes is not None and call.lanes.is_compiled else None
        group = [w for w in waiting if lanes is not None and w[2].lanes is lanes]
        if lanes is not None and (len(group) >= lanes.width or (force and len(group) >= 2)):
            # the oldest with the runs closest to it in length: the shortest sets the steps flown side by side
            group = [group[0], *sorted(group[1:], key=lambda w: abs(len(w[2].seq) - len(call.seq)))[: lanes.width - 1]]
            outs = [(out, None) for out in lanes.run([w[2] for w in group])]
        elif lanes is not None and not force:
            return False
        else:
            group, outs = [waiting[0]], [_run_alone(call)]
        for w in group:
            waiting.remove(w)
        for (j, flight, c), out in zip(group, outs):
            advance(j, flight, c, *out)
        return True

    count = 0
    for i, flight in enumerate(flights):
        count += 1
        advance(i, flight, None)
        while waiting and run_first(force=len(waiting) > 12):
            pass
    while waiting:
        run_first(force=True)
    return [results[i] for i in range(count)]
