"""The nonlinear MPC's linear equivalent: its first-iteration law linearised at a trim (for margins).

The sensitivity of the first fin move of the equality-constrained Gauss-Newton QP to the
parameters (measured state, references, integrals, last command, the thrust of the
measured speed), from its KKT system at the trim guess (exact there: the cost gradient's
dependence on the parameters is linear and the multipliers' curvature is not in the QP).
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np

from ..loops import FIN_NAMES, REFERENCE_NAMES
from ..model import INPUT_INDEX, STATE_INDEX, STATE_NAMES
from .nmpc_model import INTEGRALS, PREDICTED, piecewise_linear_slope

__all__ = ["kkt_function", "linear_law"]


def kkt_function(ap) -> ca.Function:
    """``(w, par) -> (H, G_eq, d grad/d par, d g_eq/d par)`` of the equality-constrained QP, built once
    (in ``ap.cache``, shared by the copies ``NMPCAutopilot.frozen`` makes: it does not depend on the trim)."""
    if "kkt" not in ap.cache:
        nu, N, nd = ap.nu, ap.N, ap.n_dyn
        w_full = ap.w_sym
        keep = w_full[: nd + nu * N]  # the slacks sit at their active bound 0; the other bounds are inactive
        slack0 = ca.DM.zeros(N)
        J = ca.substitute(ap.cost, w_full[nd + nu * N :], slack0)
        g_eq = ca.substitute(ap.constraints, w_full[nd + nu * N :], slack0)[ap.eq_rows]
        grad = ca.gradient(J, keep)
        jac = ca.jacobian
        outs = [ca.hessian(J, keep)[0], jac(g_eq, keep), jac(grad, ap.par_sym), jac(g_eq, ap.par_sym)]
        ap.cache["kkt"] = ca.Function("kkt", [keep, ap.par_sym], outs)
    return ap.cache["kkt"]


def linear_law(ap) -> control.StateSpace:
    """The first-iteration law linearised at its trim, constraints inactive (module docstring).

    At the design trim, or at another speed's (:meth:`frozen`): the guess is that trim's
    state and fins at every node, the parameters that trim's state, fins, depth, heading
    and thrust; the equality-constrained QP's sensitivity does not depend on the integrals.
    """
    nx, nu, N, nd = ap.nx, ap.nu, ap.N, ap.n_dyn
    fun = kkt_function(ap)
    fins = np.array([ap.trim.u[INPUT_INDEX[f]] for f in FIN_NAMES])
    xt = np.concatenate([[ap.trim.x[STATE_INDEX[n]] for n in PREDICTED], np.zeros(len(INTEGRALS))])
    w0 = np.concatenate([np.tile(xt, N + 1), np.tile(fins, N)])
    par0 = np.concatenate(
        [
            w0[:nx],
            fins,
            [ap.trim.x[STATE_INDEX["z"]], ap.trim.x[STATE_INDEX["psi"]]],
            [ap.thrust(ap.trim.x[STATE_INDEX["u"]])],
        ]
    )
    H, G, Jwp, Gp = (np.array(m) for m in fun(w0, par0))
    m = G.shape[0]
    K = np.block([[H, G.T], [G, np.zeros((m, m))]])
    sens = -np.linalg.solve(K, np.vstack([Jwp, Gp]))[: len(w0)]  # dw / dpar
    Ku = sens[nd : nd + nu]  # the first move, (2, npar)
    dX_du = piecewise_linear_slope(float(ap.trim.x[STATE_INDEX["u"]]), ap.table_u, ap.table_X)
    nref, ny, ni = len(REFERENCE_NAMES), len(STATE_NAMES), len(INTEGRALS)
    D = np.zeros((nu, nref + ny))
    for k, name in enumerate(PREDICTED):
        D[:, nref + STATE_INDEX[name]] += Ku[:, k]
    D[:, nref + STATE_INDEX["u"]] += Ku[:, nx + nu + 2] * dX_du
    D[:, :nref] = Ku[:, nx + nu : nx + nu + 2]
    C = np.hstack([Ku[:, len(PREDICTED) : nx], Ku[:, nx : nx + nu]])  # integrals, last command
    A = np.zeros((ni + nu, ni + nu))
    B = np.zeros((ni + nu, nref + ny))
    A[:ni, :ni] = np.eye(ni)
    B[0, nref + STATE_INDEX["z"]], B[0, 0] = ap.dt, -ap.dt
    B[1, nref + STATE_INDEX["psi"]], B[1, 1] = ap.dt, -ap.dt
    A[ni:], B[ni:] = C, D  # the last command is the command
    return control.ss(A, B, C, D, ap.dt, inputs=list(REFERENCE_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name="nmpc")
