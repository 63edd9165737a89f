"""The nonlinear MPC's real-time iteration as one casadi function: condensed onto the fin moves, solved by DAQP.

With ``qp_solver = "daqp"`` the Gauss-Newton QP of :mod:`remus_control.autopilots.nmpc`
(the same problem: its cost's gradient and Hessian and its inequality rows from the same
symbolic cost and constraints) is condensed each sample: the shooting equations give the
state steps as an affine function of the fin and slack steps, ``dX = T dV + t``, by the
forward recursion ``dX_0 = x0 - X_0``, ``dX_k+1 = A_k dX_k + B_k dU_k + (F_k - X_k+1)``
with ``A_k, B_k`` from one interval's RK4 linearisation mapped over the horizon (its C is
generated once), ``T`` kept structurally block lower triangular so the products are
sparse; the QP in ``dV`` (2 fins x N plus N slacks: 60 variables for N = 20) is dense
and small, the kind DAQP solves exactly. The
whole sample — parameters from the measurement, linearisation along the shifted guess,
condensing, the QP, the shift, the integrators — is one MX function, so it runs inside
the compiled closed loop and exports to C like the linear MPC (DAQP inlined).

The controller state carries the integrals, the last command, the disturbance estimate
and this sample's prediction, and the guess (every node's states, fins and slacks).
Unlike the Python iteration on OSQP there is no restart from the measured state: the
condensed QP is strictly convex (fin weights) and always feasible (holding the last
command meets every hard row; the pitch rows are soft), so DAQP does not reject it; a
non-finite linearisation ends the run as diverged.
"""

from __future__ import annotations

import casadi as ca

from ..loops import REFERENCE_NAMES
from ..model import STATE_NAMES
from .base import step_function
from .nmpc_model import DISTURBED, HELD

__all__ = ["condensed_step"]


def _parts(ap):
    """The problem's pieces as small functions: one interval's linearisation (mapped over the horizon, so its
    code is generated once), the cost's gradient and Hessian, the inequality rows and their Jacobian."""
    x, u = ca.SX.sym("x", ap.nx), ca.SX.sym("u", ap.nu)
    thrust, refs, dist = ca.SX.sym("X_prop"), ca.SX.sym("refs", 2), ca.SX.sym("d", len(DISTURBED))
    F = ap.interval_model(x, u, thrust, refs, dist)
    interval = ca.Function("nmpc_interval", [x, u, thrust, refs, dist], [F, ca.jacobian(F, x), ca.jacobian(F, u)])
    w, par = ap.w_sym, ap.par_sym
    cost = ca.Function("nmpc_cost", [w, par], [ap.cost_gradient, ap.cost_hessian])
    eq = set(ap.eq_rows)
    ineq = [k for k in range(ap.constraints.numel()) if k not in eq]
    g_I = ap.constraints[ineq]
    rows = ca.Function("nmpc_rows", [w, par], [g_I, ca.jacobian(g_I, w)])
    return interval.map(ap.N), cost, rows, ineq


def condensed_step(ap) -> ca.Function:
    """The step ``(xc, y, ref, gains) -> (xc_next, cmd)`` of an :class:`~remus_control.autopilots.nmpc.NMPCAutopilot`.

    ``xc`` is :data:`~remus_control.autopilots.nmpc_model.HELD` (integrals, last command,
    disturbance estimate, the prediction of this sample, started) then the guess (the
    decision vector of the multiple-shooting problem, ``ap.trim_guess()`` at the start).
    """
    N, nx, nu, nd = ap.N, ap.nx, ap.nu, ap.n_dyn
    n_held = len(HELD)
    nw = len(ap.trim_guess())
    nv = nw - nd  # fins and slacks
    xc = ca.MX.sym("xc", n_held + nw)
    y, ref, gains = ca.MX.sym("y", len(STATE_NAMES)), ca.MX.sym("ref", len(REFERENCE_NAMES)), ca.MX.sym("gains", 0)
    held, guess = xc[:n_held], xc[n_held:]
    par, e_z, e_psi = ap.parameters_of(y, ref, held)  # the sparse iteration's own parameters
    pv = ap.par_layout.split(par)
    x0, thrust, dist = pv["x0"], pv["thrust"], pv["d"]
    z_ref, psi_ref = pv["refs"][0], pv["refs"][1]
    intervals, cost, rows, ineq = _parts(ap)
    Xg = ca.reshape(guess[:nd], nx, N + 1)
    Ug = ca.reshape(guess[nd : nd + nu * N], nu, N)
    F, A, B = intervals(Xg[:, :N], Ug, thrust, ca.vertcat(z_ref, psi_ref), dist)
    # the shooting gaps eliminated: dX_0 = x0 - X_0, dX_k+1 = A_k dX_k + B_k dU_k + (F_k - X_k+1) = T_k+1 dV + t_k+1
    T, t = [ca.MX(nx, nv)], [x0 - Xg[:, 0]]  # structurally zero: T stays block lower triangular (sparse products)
    for k in range(N):
        Ak, Bk = A[:, k * nx : (k + 1) * nx], B[:, k * nu : (k + 1) * nu]
        Tk = ca.mtimes(Ak, T[k])
        Tk = ca.horzcat(Tk[:, : k * nu], Tk[:, k * nu : (k + 1) * nu] + Bk, Tk[:, (k + 1) * nu :])
        T.append(Tk)
        t.append(ca.mtimes(Ak, t[k]) + F[:, k] - Xg[:, k + 1])
    Z = ca.vertcat(*T, ca.MX.eye(nv))
    z0 = ca.vertcat(*t, ca.MX.zeros(nv))
    grad, H = cost(guess, par)
    Hc = ca.mtimes([Z.T, H, Z])
    Hc = 0.5 * (Hc + Hc.T)
    gc = ca.mtimes(Z.T, ca.mtimes(H, z0) + grad)
    g_I, G_I = rows(guess, par)
    Ac = ca.mtimes(G_I, Z)
    free = g_I + ca.mtimes(G_I, z0)
    lba, uba = ca.DM(ap.lbg[ineq]) - free, ca.DM(ap.ubg[ineq]) - free
    lbx, ubx = ca.DM(ap.lbw[nd:]) - guess[nd:], ca.DM(ap.ubw[nd:]) - guess[nd:]
    qp = ca.conic("nmpc_condensed_qp", "daqp", {"h": ca.Sparsity.dense(nv, nv), "a": ca.Sparsity.dense(len(ineq), nv)})
    sol = qp(h=ca.densify(Hc), g=gc, a=ca.densify(Ac), lba=lba, uba=uba, lbx=lbx, ubx=ubx)
    w = guess + ca.mtimes(Z, sol["x"]) + z0
    held_next, new_guess = ap.advance(w, held, par, e_z, e_psi)  # the first move, the shift, the integrators
    return step_function("nmpc_rti_daqp", xc, y, ref, gains, ca.vertcat(held_next, new_guess), ap.command_of(held_next))
