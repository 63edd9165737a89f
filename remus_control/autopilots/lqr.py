"""LQR autopilots with integral action, designed on a loop's decoupled model (python-control ``dlqr``).

State of the design model: the loop's plant states as deviations from trim, with the
tracked state replaced by the tracking error (wrapped for heading), plus the integral
of that error. Depth: ``[w - w0, q, z - z_ref, theta - theta0, int]``; heading:
``[v - v0, r - r0, psi - psi_ref, int]``. The tracked error is limited to
``error_max`` (a large step flies at the limit's rate instead of commanding a dive the
linear model never saw), and the integrator holds while the fin saturates or the
error is beyond ``error_max`` (anti-windup). The integrator makes the loop
offset-free under the vehicle's net buoyancy and any trim error.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np

from ..errors import DesignError
from ..layout import Layout
from ..loops import FIN_NAMES, LOOPS, LoopSpec
from ..model import STATE
from ..trim import TrimPoint
from .base import SAT_TOL, Autopilot, sat, step_function, step_symbols, wrap
from .method import DEG, Method, Param
from .pid import TRIM_FINS, command

__all__ = ["LQRAutopilot", "LQRMethod", "augmented_model", "design_state"]


def augmented_model(model, dt: float, tracked: str) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of a decoupled model plus a forward-Euler integrator of ``tracked``."""
    import control

    sys = getattr(model, "sys", model)
    d = control.c2d(sys, dt, method="zoh")
    n = d.nstates
    k = sys.find_state(tracked)
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = d.A
    A[n, k] = dt
    A[n, n] = 1.0
    B = np.vstack([d.B, [[0.0]]])
    return A, B


def _dlqr(A, B, Q, R, where):
    import control

    try:
        K, _, _ = control.dlqr(A, B, np.diag(Q), np.atleast_2d(R), method="scipy")
    except Exception as exc:  # python-control raises ValueError/LinAlgError on bad weights
        raise DesignError(f"LQR design failed: {exc}", where=where) from None
    return np.asarray(K).ravel()


def design_state(spec: LoopSpec, y: dict, ref, trim: dict, error_max, wrap_fn=wrap):
    """The design model's state from a measurement (by name): plant deviations, the tracked one as the error.

    Returns ``(states, error, limited_error)``; ``trim`` maps each plant state to its trim value.
    """
    e = y[spec.tracked] - ref[spec.reference_index]
    e = wrap_fn(e) if spec.wraps else e
    ez = sat(e, error_max)
    return [ez if s == spec.tracked else y[s] - trim[s] for s in spec.states], e, ez


def gain_layout(spec: LoopSpec) -> Layout:
    n = len(spec.states) + 1
    plant_trim = [f"trim_{s}" for s in spec.states if s != spec.tracked]
    return Layout("h", ("K", n), *plant_trim, *TRIM_FINS, "fin_limit", "error_max")


@cache
def _lqr_step(loop: str) -> ca.Function:
    spec = LOOPS[loop]
    layout = gain_layout(spec)
    xc, y, ref, g = step_symbols(1, layout)
    k = layout.split(g)
    m = STATE.split(y)
    trim = {s: k[f"trim_{s}"] for s in spec.states if s != spec.tracked}
    dev, e, ez = design_state(spec, m, ref, trim, k["error_max"])
    xa = ca.vertcat(*dev, xc[0])
    u_unsat = k[f"trim_{spec.fin}"] - ca.dot(k["K"], xa)
    u = sat(u_unsat, k["fin_limit"])
    free = ca.logic_and(ca.fabs(u_unsat - u) < SAT_TOL, ca.fabs(e) < k["error_max"])
    I_next = ca.if_else(free, xc[0] + k["h"] * ez, xc[0])
    return step_function(f"ap_lqr_{loop}", xc, y, ref, g, I_next, command(spec.fin, u, k))


class LQRAutopilot(Autopilot):
    """Discrete LQR on a loop's decoupled model plus the integral of the tracking error.

    Parameters
    ----------
    trim : TrimPoint
    dt, fin_limit : float
        Sample time (s), fin limit (rad).
    spec : LoopSpec
        The loop.
    model : LinearModel
        The loop's decoupled model at the trim.
    Q : sequence of float
        Weights of the loop's states and the integral (SI: e.g. depth (m/s)^-2,
        (rad/s)^-2, m^-2, rad^-2, (m s)^-2).
    R : float
        Fin weight (rad^-2).
    error_max : float
        Tracking error used at most (m or rad).
    """

    method = "lqr"
    limits = ("fin_limit", "error_max")

    def __init__(self, trim: TrimPoint, dt: float, fin_limit: float, *, spec: LoopSpec, model, Q, R, error_max, where="LQR"):
        super().__init__(trim, dt, fin_limit)
        self.spec = spec
        self.loops = (spec.name,)
        self.declared = LQRMethod.parameters[spec.name]
        self.gain_layout = gain_layout(spec)
        A, B = augmented_model(model, dt, spec.tracked)
        if len(Q) != A.shape[0]:
            raise DesignError(f"Q needs {A.shape[0]} weights, got {len(Q)}", where=where)
        self.K = _dlqr(A, B, Q, R, where)
        self.settings = dict(Q=list(Q), R=float(R), error_max=error_max)
        self.casadi_step = _lqr_step(spec.name)
        plant_trim = {f"trim_{s}": trim.x[i] for s, i in zip(spec.states, spec.state_indices) if s != spec.tracked}
        fins = {f"trim_{f}": trim.u[LOOPS[name].fin_index] for name, f in zip(LOOPS, FIN_NAMES)}
        self.gains = self.gain_layout.pack(h=dt, K=self.K, fin_limit=fin_limit, error_max=error_max, **plant_trim, **fins)
        self.xc0 = np.zeros(1)

    def extra_parameters(self) -> dict:
        spec = self.spec
        return {"K": [float(k) for k in self.K], "K_states": [*spec.states, f"int_{spec.tracked}"]}


LQR_PARAMS = {
    "depth": (
        Param("Q", "list:5", 0.0, None, None, doc="weights of w (m/s), q (rad/s), z (m), theta (rad), int z (m s); each > 0"),
        Param("R", "float>", 0.0, None, None, doc="stern-plane weight (rad^-2)"),
        Param("error_max_m", "float", 0.1, 100.0, 2.0, attr="error_max", doc="depth error used at most (m)"),
    ),
    "heading": (
        Param("Q", "list:4", 0.0, None, None, doc="weights of v (m/s), r (rad/s), psi (rad), int psi (rad s); each > 0"),
        Param("R", "float>", 0.0, None, None, doc="rudder weight (rad^-2)"),
        Param("error_max_deg", "float", 1.0, 180.0, 30.0, DEG, "error_max", "heading error used at most"),
    ),
}


class LQRMethod(Method):
    """Discrete LQR with integral action on the decoupled model of each loop."""

    authority_keys = {"depth": "error_max_m"}
    name = "lqr"
    description = "discrete LQR with integral action (python-control dlqr) on the loop's decoupled ZOH model"
    parameters = LQR_PARAMS

    @classmethod
    def build(cls, loop, setup, settings):
        s = dict(settings)
        s["R"] = s["R"] * setup.fin_weight_ratio(loop)  # default: the fin's force is weighed at every scheduled speed
        return LQRAutopilot(
            setup.trim, setup.dt, setup.fin_limit, spec=LOOPS[loop], model=setup.models[loop], where=setup.where, **s
        )
