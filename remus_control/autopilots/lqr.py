"""LQR autopilots with integral action, designed on the decoupled models (python-control ``dlqr``).

Depth: state ``[w - w0, q, z - z_ref, theta - theta0, integral of (z - z_ref)]``;
heading: ``[v - v0, r - r0, psi - psi_ref (wrapped), integral]``. The tracked error
is limited to ``error_max`` (a large step flies at the limit's rate instead of
commanding a dive the linear model never saw), and the integrator holds while the
fin saturates or the error is beyond ``error_max`` (anti-windup). The integrator makes the loop offset-free under the
vehicle's net buoyancy and any trim error.
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import control
import numpy as np

from ..errors import DesignError
from ..trim import TrimPoint
from .base import Autopilot, sat, wrap

__all__ = ["LQRDepth", "LQRHeading", "augmented_model"]


def augmented_model(sys: control.StateSpace, dt: float, tracked: str) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of a decoupled model plus a forward-Euler integrator of ``tracked``."""
    d = control.c2d(sys, dt, method="zoh")
    n = d.nstates
    k = list(sys.state_labels).index(tracked)
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = d.A
    A[n, k] = dt
    A[n, n] = 1.0
    B = np.vstack([d.B, [[0.0]]])
    return A, B


def _dlqr(A, B, Q, R, where):
    try:
        K, _, _ = control.dlqr(A, B, np.diag(Q), np.atleast_2d(R))
    except Exception as exc:  # python-control raises ValueError/LinAlgError on bad weights
        raise DesignError(f"LQR design failed: {exc}", where=where) from None
    return np.asarray(K).ravel()


@cache
def _lqr_depth() -> ca.Function:
    xc, y, r, g = ca.SX.sym("xc", 1), ca.SX.sym("y", 12), ca.SX.sym("r", 2), ca.SX.sym("g", 13)
    h = g[0]
    K = g[1:6]
    w0, theta0, ds0, dr0, lim, emax, _ = (g[6 + i] for i in range(7))
    e = y[8] - r[0]
    ez = sat(e, emax)
    xa = ca.vertcat(y[2] - w0, y[4], ez, y[10] - theta0, xc[0])
    ds_u = ds0 - ca.dot(K, xa)
    ds = sat(ds_u, lim)
    free = ca.logic_and(ca.fabs(ds_u - ds) < 1e-12, ca.fabs(e) < emax)
    I_next = ca.if_else(free, xc[0] + h * ez, xc[0])
    return ca.Function("ap_lqr_depth", [xc, y, r, g], [I_next, ca.vertcat(ds, dr0)])


@cache
def _lqr_heading() -> ca.Function:
    xc, y, r, g = ca.SX.sym("xc", 1), ca.SX.sym("y", 12), ca.SX.sym("r", 2), ca.SX.sym("g", 11)
    h = g[0]
    K = g[1:5]
    v0, r0, ds0, dr0, lim, emax = (g[5 + i] for i in range(6))
    e_raw = wrap(y[11] - r[1])
    e = sat(e_raw, emax)
    xa = ca.vertcat(y[1] - v0, y[5] - r0, e, xc[0])
    dr_u = dr0 - ca.dot(K, xa)
    dr = sat(dr_u, lim)
    free = ca.logic_and(ca.fabs(dr_u - dr) < 1e-12, ca.fabs(e_raw) < emax)
    I_next = ca.if_else(free, xc[0] + h * e, xc[0])
    return ca.Function("ap_lqr_heading", [xc, y, r, g], [I_next, ca.vertcat(ds0, dr)])


class LQRDepth(Autopilot):
    """Discrete LQR on the pitch/depth model ``w q z theta`` plus the depth integral.

    Parameters
    ----------
    pitch : control.StateSpace
        Decoupled pitch model (``decouple``) at the trim.
    Q : sequence of 5 float
        State weights (SI: (m/s)^-2, (rad/s)^-2, m^-2, rad^-2, (m s)^-2).
    R : float
        Stern-plane weight (rad^-2).
    error_max : float
        Depth error used at most (m).
    """

    method = "lqr"
    loops = ("depth",)
    limit_gains = (10, 11)

    def __init__(self, trim: TrimPoint, dt: float, fin_limit: float, *, pitch, Q, R, error_max=2.0, where="LQR"):
        super().__init__(trim, dt, fin_limit)
        A, B = augmented_model(pitch, dt, "z")
        self.K = _dlqr(A, B, Q, R, where)
        self.settings = dict(Q=list(Q), R=float(R), error_max=error_max)
        self.casadi_step = _lqr_depth()
        self.gains = np.concatenate([[dt], self.K, [trim.x[2], trim.x[10], trim.u[0], trim.u[1], fin_limit, error_max, 0.0]])
        self.xc0 = np.zeros(1)

    def parameters(self) -> dict:
        return {
            "Q": self.settings["Q"],
            "R": self.settings["R"],
            "error_max_m": self.settings["error_max"],
            "K": [float(k) for k in self.K],
            "K_states": ["w", "q", "z", "theta", "int_z"],
        }


class LQRHeading(Autopilot):
    """Discrete LQR on the yaw model ``v r psi`` plus the heading integral.

    Parameters
    ----------
    yaw : control.StateSpace
        Decoupled yaw model at the trim.
    Q : sequence of 4 float
        Weights of ``v, r, psi, integral`` (SI).
    R : float
        Rudder weight (rad^-2).
    error_max : float
        Heading error used at most (rad).
    """

    method = "lqr"
    loops = ("heading",)
    limit_gains = (9, 10)

    def __init__(self, trim: TrimPoint, dt: float, fin_limit: float, *, yaw, Q, R, error_max=math.radians(30), where="LQR"):
        super().__init__(trim, dt, fin_limit)
        A, B = augmented_model(yaw, dt, "psi")
        self.K = _dlqr(A, B, Q, R, where)
        self.settings = dict(Q=list(Q), R=float(R), error_max=error_max)
        self.casadi_step = _lqr_heading()
        self.gains = np.concatenate([[dt], self.K, [trim.x[1], trim.x[5], trim.u[0], trim.u[1], fin_limit, error_max]])
        self.xc0 = np.zeros(1)

    def parameters(self) -> dict:
        return {
            "Q": self.settings["Q"],
            "R": self.settings["R"],
            "error_max_deg": math.degrees(self.settings["error_max"]),
            "K": [float(k) for k in self.K],
            "K_states": ["v", "r", "psi", "int_psi"],
        }
