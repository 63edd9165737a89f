"""The nonlinear MPC's linear equivalent: its first-iteration law linearised at a trim (for margins).

The sensitivity of the first fin move of the equality-constrained Gauss-Newton QP to the
parameters (measured state, references, integrals, last command, the thrust of the
measured speed), from its KKT system at the trim guess: the QP's step and multipliers
there are solved for, and the parameters' effect on the whole KKT residual (gradient,
Hessian times the step, constraint Jacobian times the multipliers) is differentiated, so it
is exact where the step is not zero too (another speed's trim, where the fin weights, a
function of the measured speed, pull the fins towards the design trim's).
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..loops import FIN_NAMES, REFERENCE_NAMES
from ..memo import DigestMemo
from ..model import INPUT_INDEX, STATE_INDEX, STATE_NAMES
from .nmpc_model import DISTURBED, INTEGRALS, PREDICTED, piecewise_linear_slope

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = ["kkt_function", "linear_law"]

#: KKT functions of the problems built in this process, by the digest of the problem's expressions (a few: each
#: holds the differentiated horizon, megabytes).
_BUILT: DigestMemo[tuple[ca.Function, ca.Function]] = DigestMemo(4)


def _problem_digest(ap) -> str:
    """SHA-256 of what :func:`kkt_function` differentiates: the cost and constraints as functions of the variables
    and parameters (casadi's serialisation of the expression graph, constants included), and the equality rows."""
    problem = ca.Function("nmpc_problem", [ap.w_sym, ap.par_sym], [ap.cost, ap.constraints])
    h = hashlib.sha256(problem.serialize().encode())
    h.update(repr((ap.nu, ap.N, ap.n_dyn, list(ap.eq_rows))).encode())
    return h.hexdigest()


def kkt_function(ap) -> tuple[ca.Function, ca.Function]:
    """The equality-constrained QP about the guess ``w``: ``(w, par) -> (H, G_eq, grad, g_eq)``, and
    ``(w, par, dw, lam) -> (d r1/d par, d r2/d par)`` of its KKT residual ``r1 = H dw + grad + G_eq' lam``,
    ``r2 = G_eq dw + g_eq`` at the step ``dw`` and multipliers ``lam``; built once (in ``ap.cache``, shared by the
    copies ``NMPCAutopilot.frozen`` makes: they do not depend on the trim).

    Another autopilot of the same problem (the same design built again, in this process) reuses them: they are
    found by the digest of the problem's expressions, so they are the functions its own would be, and differentiating
    the horizon (seconds) is not done twice.
    """
    if "kkt" not in ap.cache:
        ap.cache["kkt"] = _BUILT.get(_problem_digest(ap), lambda: _differentiated(ap))
    return ap.cache["kkt"]


def _differentiated(ap) -> tuple[ca.Function, ca.Function]:
    """:func:`kkt_function`'s two functions, made from ``ap``'s expressions."""
    nu, N, nd = ap.nu, ap.N, ap.n_dyn
    w_full = ap.w_sym
    keep = w_full[: nd + nu * N]  # the slacks sit at their active bound 0; the other bounds are inactive
    slack0 = ca.DM.zeros(N)
    J = ca.substitute(ap.cost, w_full[nd + nu * N :], slack0)
    g_eq = ca.substitute(ap.constraints, w_full[nd + nu * N :], slack0)[ap.eq_rows]
    grad = ca.gradient(J, keep)
    jac = ca.jacobian
    H, G = ca.hessian(J, keep)[0], jac(g_eq, keep)
    dw, lam = ca.SX.sym("dw", keep.numel()), ca.SX.sym("lam", g_eq.numel())
    r1, r2 = ca.mtimes(H, dw) + grad + ca.mtimes(G.T, lam), ca.mtimes(G, dw) + g_eq
    return (
        ca.Function("kkt", [keep, ap.par_sym], [H, G, grad, g_eq]),
        ca.Function("kkt_par", [keep, ap.par_sym, dw, lam], [jac(r1, ap.par_sym), jac(r2, ap.par_sym)]),
    )


def _sample_jacobians(ap, x_pred, fins, thrust):
    """Jacobians of one sample's prediction (the disturbance estimate's) at the trim: state, fins, thrust, d."""
    if "sample_jac" not in ap.cache:
        xp, u = ca.SX.sym("xp", len(PREDICTED)), ca.SX.sym("u", ap.nu)
        X, d = ca.SX.sym("X_prop"), ca.SX.sym("d", len(DISTURBED))
        f = ap.sample_model(xp, u, X, d)
        jac = [ca.jacobian(f, v) for v in (xp, u, X, d)]
        ap.cache["sample_jac"] = ca.Function("nmpc_sample_jacobians", [xp, u, X, d], jac)
    return [np.array(m) for m in ap.cache["sample_jac"](x_pred, fins, thrust, np.zeros(len(DISTURBED)))]


def linear_law(ap) -> control.StateSpace:
    """The first-iteration law linearised at its trim, constraints inactive (module docstring).

    At the design trim, or at another speed's (:meth:`frozen`): the guess is that trim's
    state and fins at every node, the parameters that trim's state, fins, depth, heading
    and thrust; the equality-constrained QP's sensitivity does not depend on the integrals.
    Its states: the two integrals, the last command and, for each disturbed rate whose
    estimate is on (``disturbance_gain`` > 0), the estimate and the prediction of that rate
    (the running law, after its first sample).
    """
    import control

    nx, nu, N, nd = ap.nx, ap.nu, ap.N, ap.n_dyn
    qp, residual_par = kkt_function(ap)
    fins = np.array([ap.trim.u[INPUT_INDEX[f]] for f in FIN_NAMES])
    x_pred = np.array([ap.trim.x[STATE_INDEX[n]] for n in PREDICTED])
    xt = np.concatenate([x_pred, np.zeros(len(INTEGRALS))])
    w0 = np.concatenate([np.tile(xt, N + 1), np.tile(fins, N)])
    thrust = ap.thrust(ap.trim.x[STATE_INDEX["u"]])
    refs0 = [ap.trim.x[STATE_INDEX["z"]], ap.trim.x[STATE_INDEX["psi"]]]
    par0 = ap.par_layout.pack(x0=w0[:nx], last=fins, refs=refs0, thrust=thrust, d=np.zeros(len(DISTURBED)))
    H, G, grad, g_eq = (np.array(m) for m in qp(w0, par0))
    m = G.shape[0]
    K = np.block([[H, G.T], [G, np.zeros((m, m))]])
    step = -np.linalg.solve(K, np.concatenate([grad.ravel(), g_eq.ravel()]))  # the QP's step and multipliers there
    R1p, R2p = (np.array(m) for m in residual_par(w0, par0, step[: len(w0)], step[len(w0) :]))
    sens = -np.linalg.solve(K, np.vstack([R1p, R2p]))[: len(w0)]  # dw / dpar
    Ku = sens[nd : nd + nu]  # the first move, (2, npar)
    dX_du = piecewise_linear_slope(float(ap.trim.x[STATE_INDEX["u"]]), ap.table_u, ap.table_X)
    nref, ny, ni = len(REFERENCE_NAMES), len(STATE_NAMES), len(INTEGRALS)
    npred = len(PREDICTED)
    P = np.zeros((npred, nref + ny))  # the predicted states from the input vector [refs; y]
    for k, name in enumerate(PREDICTED):
        P[k, nref + STATE_INDEX[name]] = 1.0 if name in ap.fed_back else 0.0  # the others start at their trim
    Tu = np.zeros((1, nref + ny))  # the thrust of the measured speed
    Tu[0, nref + STATE_INDEX["u"]] = dX_du
    # the disturbance channels that are on: estimate d_k = d_k-1 + M (y_n - predicted_n)
    gain = {n: ap.s.estimate_gain(n) for n in DISTURBED}
    on = [k for k, n in enumerate(DISTURBED) if gain[n] > 0]
    na = len(on)
    M = np.diag([gain[DISTURBED[k]] / ap.dt for k in on]).reshape(na, na)
    Sy = np.zeros((na, nref + ny))
    Sp = np.zeros((na, npred))
    for j, k in enumerate(on):
        Sy[j, nref + STATE_INDEX[DISTURBED[k]]] = 1.0
        Sp[j, PREDICTED.index(DISTURBED[k])] = 1.0
    col = {name: ap.par_layout.slice(name) for name in ap.par_layout.names}  # Ku's columns by parameter
    Kd = Ku[:, col["d"]][:, on]
    # states: [integrals (ni), last command (nu), estimates (na), predicted disturbed rates (na)]
    n = ni + nu + 2 * na
    si, sl, sd, sp = slice(0, ni), slice(ni, ni + nu), slice(ni + nu, ni + nu + na), slice(ni + nu + na, n)
    Kx0 = Ku[:, col["x0"]]  # the predicted states, then the integrals
    D = Kx0[:, :npred] @ P + Ku[:, col["thrust"]] @ Tu + Kd @ M @ Sy
    D[:, :nref] += Ku[:, col["refs"]]
    C = np.zeros((nu, n))
    C[:, si], C[:, sl], C[:, sd], C[:, sp] = Kx0[:, npred:], Ku[:, col["last"]], Kd, -Kd @ M
    A, B = np.zeros((n, n)), np.zeros((n, nref + ny))
    A[si, si] = np.eye(ni)
    B[0, nref + STATE_INDEX["z"]], B[0, 0] = ap.dt, -ap.dt
    B[1, nref + STATE_INDEX["psi"]], B[1, 1] = ap.dt, -ap.dt
    A[sl], B[sl] = C, D  # the last command is the command
    A[sd, sd], A[sd, sp], B[sd] = np.eye(na), -M, M @ Sy  # the estimate after this sample's update
    if na:
        As, Bs, Ts, Es = _sample_jacobians(ap, x_pred, fins, thrust)
        As, Bs, Ts, Es = Sp @ As, Sp @ Bs, Sp @ Ts, Sp @ Es[:, on]
        # the next prediction: the sample model from the measured state, the command and the updated estimate
        A[sp] = Bs @ C + Es @ A[sd]
        B[sp] = As @ P + Ts @ Tu + Bs @ D + Es @ B[sd]
    return control.ss(A, B, C, D, ap.dt, inputs=list(REFERENCE_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name="nmpc")
