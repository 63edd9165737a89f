"""A generic discrete LTI autopilot: any discrete ``control.StateSpace`` controller of one loop.

The controller's inputs are named signals of the loop: ``error`` (the reference minus
the tracked state, wrapped for heading, limited to ``error_max``) or a plant state
of the loop (its deviation from trim, e.g. ``theta``); its one output is the fin's
deviation from trim. The command is ``trim fin + output``, saturated at the fin
limit.

Anti-windup has two parts. The controller is put in a block-diagonal form of its
*slow* modes (discrete poles within ``h * 0.05`` of the unit circle: integrators and
near-integrators, time constants over 20 s) and its fast ones. The slow states hold
while the fin saturates (conditional integration); while the tracking error is limited
they go on with the limited error, whose integral grows no faster than ``error_max``
per second: a disturbance that needs more fin than the trim's (neutral buoyancy: 9 deg
of stern plane) drives the vehicle beyond ``error_max`` before the integral has taken
it up, and holding the slow states there (as this law did) let it run away, 22 m off
in 60 s. The fast ones follow the observer (back-calculation) form::

    x_f+ = A_f x_f + B_f e + L (u_sat - u)

with ``L`` chosen so that ``A_f - L C_f`` is stable (the dual discrete LQR of
``(A_f', C_f')``): while the fin saturates they track the fin that is really applied.
Unsaturated, with the error within its limit, both terms vanish, so :meth:`linear`
(the Jacobian of the step with the limits relaxed) is exactly the controller given.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import scipy.linalg

from ..actuators import NO_LIMIT
from ..errors import DesignError
from ..layout import Layout
from ..loops import FIN_NAMES, LOOPS, LoopSpec
from ..model import STATE
from ..trim import TrimPoint
from .base import SAT_TOL, Autopilot, sat, step_function, step_symbols, wrap
from .pid import TRIM_FINS, command

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = ["LTIAutopilot", "anti_windup_gain", "ERROR"]

#: The input name of the tracking error ``reference - tracked``.
ERROR = "error"


#: A discrete pole within ``dt * SLOW_RATE`` of the unit circle is a slow (integrating) mode (rad/s).
SLOW_RATE = 0.05


def slow_fast_form(K: control.StateSpace, dt: float) -> tuple[control.StateSpace, int]:
    """``K`` in a block-diagonal form ``[slow; fast]`` (same transfer function) and the number of slow states."""
    import control

    n = K.nstates
    if n == 0:
        return K, 0
    slow = lambda re, im: abs(complex(re, im)) >= 1 - dt * SLOW_RATE  # noqa: E731
    T, Z, ns = scipy.linalg.schur(K.A, output="real", sort=slow)
    if ns in (0, n):
        return control.ss(T, Z.T @ K.B, K.C @ Z, K.D, K.dt, inputs=K.input_labels, outputs=K.output_labels), ns
    X = scipy.linalg.solve_sylvester(T[:ns, :ns], -T[ns:, ns:], -T[:ns, ns:])
    Tm = np.block([[np.eye(ns), X], [np.zeros((n - ns, ns)), np.eye(n - ns)]])
    Ti = np.linalg.inv(Tm)
    A, B, C = Ti @ T @ Tm, Ti @ Z.T @ K.B, K.C @ Z @ Tm
    A[:ns, ns:] = 0.0  # decoupled to rounding by the Sylvester transform
    return control.ss(A, B, C, K.D, K.dt, inputs=K.input_labels, outputs=K.output_labels), ns


def anti_windup_gain(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Observer gain ``L`` (n x 1) with ``A - L C`` Schur stable: the dual discrete LQR of ``(A', C')``."""
    import control

    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 1))
    K, _, _ = control.dlqr(A.T, C.T, np.eye(n), np.eye(C.shape[0]), method="scipy")
    return np.asarray(K).T


def _layout(n: int, m: int, plant_trim: tuple) -> Layout:
    matrices = (("A", n * n), ("B", n * m), ("C", n), ("D", m), ("L", n))
    return Layout("h", *matrices, *plant_trim, *TRIM_FINS, "fin_limit", "error_max", "reference_rate", "reference_gain")


#: The command shaping states in front of the controller's own: a flag (set after the first sample) and the shaped reference.
SHAPING = Layout("started", "reference")


@cache
def _lti_step(loop: str, inputs: tuple, n: int, n_slow: int) -> ca.Function:
    spec = LOOPS[loop]
    m = len(inputs)
    plant_trim = tuple(f"trim_{s}" for s in inputs if s != ERROR)
    layout = _layout(n, m, plant_trim)
    xs, y, ref, g = step_symbols(SHAPING.size + n, layout)
    k = layout.split(g)
    shaping, xc = SHAPING.split(xs[: SHAPING.size]), xs[SHAPING.size :]
    A = ca.reshape(k["A"], n, n).T  # row-major storage
    B = ca.reshape(k["B"], m, n).T
    C = ca.reshape(k["C"], n, 1).T
    D = ca.reshape(k["D"], m, 1).T
    L = ca.reshape(k["L"], n, 1)
    meas = STATE.split(y)
    y_t = meas[spec.tracked]
    # command shaping: a first-order reference model whose rate is limited (reference_gain 1: the rate limit alone)
    r_prev = ca.if_else(shaping["started"] > 0.5, shaping["reference"], y_t)
    gap = ref[spec.reference_index] - r_prev
    gap = wrap(gap) if spec.wraps else gap
    r_now = r_prev + sat(k["reference_gain"] * gap, k["reference_rate"] * k["h"])
    r_now = wrap(r_now) if spec.wraps else r_now
    e_raw = r_now - y_t
    e_raw = wrap(e_raw) if spec.wraps else e_raw
    e = sat(e_raw, k["error_max"])
    signals = ca.vertcat(*[e if s == ERROR else meas[s] - k[f"trim_{s}"] for s in inputs])
    u_dev = C @ xc + D @ signals if n else D @ signals
    trim_fin = k[f"trim_{spec.fin}"]
    u = sat(trim_fin + u_dev, k["fin_limit"])
    if n:
        free = ca.fabs(trim_fin + u_dev - u) < SAT_TOL
        moved = A @ xc + B @ signals + L @ (u - trim_fin - u_dev)  # L is zero on the slow states
        xn = ca.vertcat(ca.if_else(free, moved[:n_slow], xc[:n_slow]), moved[n_slow:]) if n_slow else moved
    else:
        xn = ca.SX(0, 1)
    xn = ca.vertcat(1, r_now, xn)
    return step_function(f"ap_lti_{loop}_{'_'.join(inputs)}_{n}_{n_slow}", xs, y, ref, g, xn, command(spec.fin, u, k))


def _reference_gain(dt: float, tau: float) -> float:
    """The exact discretisation ``1 - exp(-dt / tau)`` of a first-order reference model (1 without one)."""
    return 1.0 - float(np.exp(-dt / tau)) if tau > 0 else 1.0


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
    reference_rate : float
        Command shaping: the loop follows a reference that moves toward the target
        at most this fast (m/s or rad/s; inf: the step itself). A large step then
        asks the linear law for a ramp it can follow, instead of an error it saturates on.
    reference_time_constant : float
        Time constant (s) of the first-order reference model under that rate limit,
        so the shaped reference slows as it arrives (0: the rate limit alone).
    method : str
        Name of the design method that produced the controller (for reports).
    """

    limits = ("fin_limit", "error_max", "reference_rate")

    def __init__(
        self,
        trim: TrimPoint,
        dt: float,
        fin_limit: float,
        *,
        spec: LoopSpec,
        controller: control.StateSpace,
        error_max: float = np.inf,
        reference_rate: float = np.inf,
        reference_time_constant: float = 0.0,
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
        K, ns = slow_fast_form(K, dt)
        n, m = K.nstates, K.ninputs
        L = np.zeros((n, 1))
        L[ns:] = anti_windup_gain(K.A[ns:, ns:], K.C[:, ns:])
        self.n_slow = ns
        plant_trim = tuple(f"trim_{s}" for s in inputs if s != ERROR)
        self.gain_layout = _layout(n, m, plant_trim)
        trims = {f"trim_{s}": trim.x[STATE.index(s)] for s in inputs if s != ERROR}
        fins = {f"trim_{f}": trim.u[LOOPS[name].fin_index] for name, f in zip(LOOPS, FIN_NAMES)}
        rate = reference_rate if np.isfinite(reference_rate) else NO_LIMIT
        self.gains = self.gain_layout.pack(
            A=K.A.ravel(), B=K.B.ravel(), C=K.C.ravel(), D=K.D.ravel(), L=L.ravel(), fin_limit=fin_limit, error_max=error_max,
            reference_rate=rate, h=dt, reference_gain=_reference_gain(dt, reference_time_constant), **trims, **fins,
        )  # fmt: skip
        self.casadi_step = _lti_step(spec.name, inputs, n, ns)
        self.xc0 = np.zeros(SHAPING.size + n)
        self.settings = {
            "error_max": error_max,
            "reference_rate": reference_rate,
            "reference_time_constant": reference_time_constant,
        }
        self.gamma = None  # the H-infinity norm reached, when a synthesis made the controller

    @property
    def linearisation_state(self) -> np.ndarray:
        """Past the first sample, the shaped reference at the trim's tracked value."""
        x = np.array(self.xc0, float)
        x[SHAPING.slice("started")] = 1.0
        x[SHAPING.slice("reference")] = self.trim.x[self.spec.tracked_index]
        return x

    def extra_parameters(self) -> dict:
        K = self.controller
        poles = np.linalg.eigvals(K.A) if K.nstates else np.zeros(0)
        out = {} if self.gamma is None else {"gamma": float(self.gamma)}
        return out | {
            "controller_order": int(K.nstates),
            "slow_states": int(self.n_slow),
            "controller_inputs": list(K.input_labels),
            "controller_poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=lambda p: (abs(p), p.imag))],
        }
