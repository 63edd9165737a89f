"""The nonlinear MPC's terminal cost from the discrete Riccati equation of its prediction at the trim.

With ``[depth] terminal_cost = "riccati"`` the last node's cost is the cost-to-go of the
infinite-horizon problem the horizon is cut from: the stage cost (on the state after each
move, the fin deviations and the fin moves) with the prediction linearised at the design
trim. The state of that problem is the predicted state less the surge speed (the thrust's:
held, not steered) plus the last fin command (the move weight needs it); its cost-to-go
``xi' P xi`` is the DARE's solution with the stage cost's cross term. Unconstrained and at the
trim, the first move of the horizon is then the infinite-horizon LQR's (Scokaert and
Rawlings): the horizon's length no longer shapes the law, the constraints do.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..loops import FIN_NAMES
from ..model import INPUT_INDEX, STATE_INDEX
from .base import wrap
from .nmpc_model import DISTURBED, INTEGRALS, PREDICTED, piecewise_linear

__all__ = ["TERMINAL_STATES", "riccati_cost", "riccati_table", "riccati_terminal", "stage_weights"]

#: The terminal cost's states: the predicted ones but the surge speed (held by the thrust), then the integrals.
TERMINAL_STATES = tuple(n for n in PREDICTED + INTEGRALS if n != "u")


def stage_weights(settings) -> dict:
    """The stage cost's state weights by predicted-state name (the others weigh 0)."""
    Qd, Qh = settings.Q_depth, settings.Q_heading
    return {
        "z": Qd[0],
        "w": Qd[1],
        "q": Qd[2],
        "theta": Qd[3],
        "int_z": Qd[4],
        "psi": Qh[0],
        "v": Qh[1],
        "r": Qh[2],
        "int_psi": Qh[3],
    }


def riccati_table(F, vehicle, trim_fn, speeds, design_trim, settings) -> tuple[np.ndarray, list]:
    """The cost-to-go ``P`` at each of ``speeds`` (m/s) that trims (at the design trim's depth), its fin weights
    scaled as the law scales them there: the speeds and the matrices, for interpolation in the measured speed."""
    from ..errors import TrimError

    u0 = float(design_trim.x[STATE_INDEX["u"]])
    grid, table = [], []
    for s in speeds:
        try:
            tp = trim_fn(vehicle, float(s), depth=float(design_trim.x[STATE_INDEX["z"]]))
        except TrimError:
            continue
        grid.append(float(s))
        table.append(riccati_terminal(F, tp, settings, float(s) / u0))
    return np.array(grid), table


def riccati_terminal(F, trim, settings, ratio: float = 1.0) -> np.ndarray:
    """``P`` of the cost-to-go ``xi' P xi``, ``xi = [x - x_ref over TERMINAL_STATES; last fin command - trim fins]``.

    Parameters
    ----------
    F : casadi.Function
        The prediction over one interval, ``F(x, u, thrust, refs, d)`` (x: :data:`PREDICTED` + :data:`INTEGRALS`).
    trim : TrimPoint
        Where it is linearised (references at the trim depth and heading, no disturbance).
    settings : NMPCSettings
        Its weights.
    ratio : float
        The trim's speed over the design trim's: the fin weights are scaled by ``ratio**fin_weight_exponent``.
    """
    from scipy.linalg import solve_discrete_are

    names = PREDICTED + INTEGRALS
    x_t = np.array([trim.x[STATE_INDEX[n]] for n in PREDICTED] + [0.0] * len(INTEGRALS))
    u_t = np.array([trim.u[INPUT_INDEX[f]] for f in FIN_NAMES])
    x, u = ca.SX.sym("x", len(names)), ca.SX.sym("u", len(FIN_NAMES))
    refs = [trim.x[STATE_INDEX["z"]], trim.x[STATE_INDEX["psi"]]]
    nxt = F(x, u, trim.u[INPUT_INDEX["X_prop"]], refs, np.zeros(len(DISTURBED)))
    jac = ca.Function("nmpc_terminal_jac", [x, u], [ca.jacobian(nxt, x), ca.jacobian(nxt, u)])
    Ax, Bx = (np.array(m) for m in jac(x_t, u_t))
    keep = [names.index(n) for n in TERMINAL_STATES]
    A, B = Ax[np.ix_(keep, keep)], Bx[keep]
    weights = stage_weights(settings)
    Q = np.diag([weights.get(n, 0.0) for n in TERMINAL_STATES])
    R = np.diag([r * ratio**e if e else r for r, e in zip(settings.R, settings.fin_weight_exponent)])
    S = settings.S * np.eye(len(FIN_NAMES))
    n, m = A.shape[0], B.shape[1]
    # xi = [dx; du_prev], input du: xi+ = [A dx + B du; du]; stage = (A dx + B du)' Q (..) + du' R du + |du - du_prev|^2_S
    Aa = np.block([[A, np.zeros((n, m))], [np.zeros((m, n)), np.zeros((m, m))]])
    Ba = np.vstack([B, np.eye(m)])
    Qa = np.block([[A.T @ Q @ A, np.zeros((n, m))], [np.zeros((m, n)), S]])
    Na = np.vstack([A.T @ Q @ B, -S])
    Ra = B.T @ Q @ B + R + S
    P = solve_discrete_are(Aa, Ba, Qa, Ra, s=Na)
    return 0.5 * (P + P.T)


def riccati_cost(F, vehicle, trim, settings, speeds, x_last, u_last, refs, u_measured):
    """The horizon's cost-to-go (a casadi expression): ``xi' P(u) xi`` of the last node ``x_last`` and move ``u_last``.

    ``xi`` is the node's deviation over :data:`TERMINAL_STATES` from the references (``refs``: z, psi; the heading
    wrapped), the design trim's other states and zero integrals, and the move's from the trim fins; ``P(u)`` is
    :func:`riccati_table`'s at ``speeds`` (m/s), interpolated linearly on the measured speed ``u_measured`` (clamped).
    """
    from ..trim import trim as trim_fn

    names = PREDICTED + INTEGRALS
    ref_of = {"z": refs[0], "psi": refs[1]}
    dev = [
        wrap(x_last[names.index(n)] - refs[1])
        if n == "psi"
        else x_last[names.index(n)] - ref_of.get(n, trim.x[STATE_INDEX[n]] if n in STATE_INDEX else 0.0)
        for n in TERMINAL_STATES
    ]
    fins = np.array([trim.u[INPUT_INDEX[f]] for f in FIN_NAMES])
    xi = ca.vertcat(*dev, u_last - fins)
    grid, table = riccati_table(F, vehicle, trim_fn, speeds, trim, settings)
    cost = 0
    for j, P in enumerate(table):  # P(u) interpolated linearly between the table's speeds, clamped
        cost = cost + piecewise_linear(u_measured, grid, np.eye(len(grid))[j]) * ca.bilin(ca.DM(P), xi, xi)
    return cost
