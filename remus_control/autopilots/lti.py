"""A generic discrete LTI autopilot: any discrete ``control.StateSpace`` controller of one loop.

The controller's inputs are named signals of the loop: ``error`` (the reference minus
the tracked state, wrapped for heading, limited to ``error_max``) or a plant state
of the loop (its deviation from trim, e.g. ``theta``); its one output is the fin's
deviation from trim. The command is ``trim fin + output``, saturated at the fin
limit. Anti-windup is the observer (back-calculation) form::

    x+ = A x + B e + L (u_sat - u)

with ``L`` chosen so that ``A - L C`` is stable (the dual discrete LQR of ``(A', C')``):
while the fin saturates the controller state tracks the fin that is really applied,
instead of winding up; unsaturated the term vanishes, so :meth:`linear` (the
Jacobian of the step with the limits relaxed) is exactly the controller given.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import control
import numpy as np

from ..errors import DesignError
from ..layout import Layout
from ..loops import FIN_NAMES, LOOPS, LoopSpec
from ..model import STATE
from ..trim import TrimPoint
from .base import Autopilot, sat, step_function, step_symbols, wrap
from .pid import TRIM_FINS, command

__all__ = ["LTIAutopilot", "anti_windup_gain", "ERROR"]

#: The input name of the tracking error ``reference - tracked``.
ERROR = "error"


def anti_windup_gain(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Observer gain ``L`` (n x 1) with ``A - L C`` Schur stable: the dual discrete LQR of ``(A', C')``."""
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 1))
    K, _, _ = control.dlqr(A.T, C.T, np.eye(n), np.eye(C.shape[0]), method="scipy")
    return np.asarray(K).T


def _layout(n: int, m: int, plant_trim: tuple) -> Layout:
    return Layout(("A", n * n), ("B", n * m), ("C", n), ("D", m), ("L", n), *plant_trim, *TRIM_FINS, "fin_limit", "error_max")


@cache
def _lti_step(loop: str, inputs: tuple, n: int) -> ca.Function:
    spec = LOOPS[loop]
    m = len(inputs)
    plant_trim = tuple(f"trim_{s}" for s in inputs if s != ERROR)
    layout = _layout(n, m, plant_trim)
    xc, y, ref, g = step_symbols(n, layout)
    k = layout.split(g)
    A = ca.reshape(k["A"], n, n).T  # row-major storage
    B = ca.reshape(k["B"], m, n).T
    C = ca.reshape(k["C"], n, 1).T
    D = ca.reshape(k["D"], m, 1).T
    L = ca.reshape(k["L"], n, 1)
    meas = STATE.split(y)
    e = ref[spec.reference_index] - meas[spec.tracked]
    e = sat(wrap(e) if spec.wraps else e, k["error_max"])
    signals = ca.vertcat(*[e if s == ERROR else meas[s] - k[f"trim_{s}"] for s in inputs])
    u_dev = C @ xc + D @ signals if n else D @ signals
    trim_fin = k[f"trim_{spec.fin}"]
    u = sat(trim_fin + u_dev, k["fin_limit"])
    xn = A @ xc + B @ signals + L @ (u - trim_fin - u_dev) if n else ca.SX(0, 1)
    return step_function(f"ap_lti_{loop}_{'_'.join(inputs)}_{n}", xc, y, ref, g, xn, command(spec.fin, u, k))


class LTIAutopilot(Autopilot):
    """Any discrete LTI controller of one loop, with saturation, anti-windup and trim handling.

    Parameters
    ----------
    trim : TrimPoint
    dt : float
        Sample time (s); the controller's own ``dt`` must equal it.
    fin_limit : float
        Fin limit (rad).
    spec : LoopSpec
        The loop.
    controller : control.StateSpace
        Discrete, one output (the fin deviation, rad); inputs named ``error`` or a
        state of the loop (its deviation from trim).
    error_max : float
        The tracking error is limited to this (m or rad) before the controller sees it.
    method : str
        Name of the design method that produced the controller (for reports).
    """

    limits = ("fin_limit", "error_max")

    def __init__(
        self,
        trim: TrimPoint,
        dt: float,
        fin_limit: float,
        *,
        spec: LoopSpec,
        controller: control.StateSpace,
        error_max: float = np.inf,
        method: str = "lti",
        where: str = "LTI",
    ):
        super().__init__(trim, dt, fin_limit)
        K = controller
        if not K.isdtime(strict=True) or abs(K.dt - dt) > 1e-12:
            raise DesignError(f"the controller must be discrete with dt = {dt} s, got dt = {K.dt}", where=where)
        if K.noutputs != 1:
            raise DesignError(f"the controller must have one output (the {spec.fin} deviation), got {K.noutputs}", where=where)
        inputs = tuple(K.input_labels)
        unknown = [s for s in inputs if s != ERROR and s not in spec.states]
        if unknown:
            raise DesignError(
                f"controller inputs {unknown} are neither {ERROR!r} nor states of the {spec.name} loop {spec.states}", where=where
            )
        self.spec, self.loops, self.method, self.controller = spec, (spec.name,), method, K
        n, m = K.nstates, K.ninputs
        L = anti_windup_gain(K.A, K.C)
        plant_trim = tuple(f"trim_{s}" for s in inputs if s != ERROR)
        self.gain_layout = _layout(n, m, plant_trim)
        trims = {f"trim_{s}": trim.x[STATE.index(s)] for s in inputs if s != ERROR}
        fins = {f"trim_{f}": trim.u[LOOPS[name].fin_index] for name, f in zip(LOOPS, FIN_NAMES)}
        self.gains = self.gain_layout.pack(
            A=K.A.ravel(), B=K.B.ravel(), C=K.C.ravel(), D=K.D.ravel(), L=L.ravel(), fin_limit=fin_limit, error_max=error_max,
            **trims, **fins,
        )  # fmt: skip
        self.casadi_step = _lti_step(spec.name, inputs, n)
        self.xc0 = np.zeros(n)
        self.settings = {"error_max": error_max}
        self.gamma = None  # the H-infinity norm reached, when a synthesis made the controller

    def extra_parameters(self) -> dict:
        K = self.controller
        poles = np.linalg.eigvals(K.A) if K.nstates else np.zeros(0)
        out = {} if self.gamma is None else {"gamma": float(self.gamma)}
        return out | {
            "controller_order": int(K.nstates),
            "controller_inputs": list(K.input_labels),
            "controller_poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=lambda p: (abs(p), p.imag))],
        }
