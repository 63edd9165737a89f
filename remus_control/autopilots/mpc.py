"""Linear MPC autopilots: condensed QP built once, solved each sample through casadi's conic interface.

Prediction model: the ZOH-discretised decoupled model plus the integral of the
tracked error (offset-free, as the LQR). Decision variables: the N fin deviations
from trim and one slack of the soft state limit (pitch for depth, yaw rate for
heading). Hard limits: fin angle (bounds) and fin rate (linear constraints on
successive moves, the first against the last command). Cost: state weights Q, fin
weight R, fin-move weight S, terminal weight from the DARE, and a quadratic plus
linear penalty on the slack. The Hessian and constraint matrix are constant; each
sample only the linear term and the bounds change, and the solver starts warm.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time

import casadi as ca
import control
import numpy as np
import scipy.linalg

from ..errors import DesignError, SolverError
from ..model import STATE_NAMES
from ..trim import TrimPoint
from .base import FIN_NAMES, REF_NAMES, Autopilot, wrap
from .lqr import augmented_model

__all__ = ["LinearMPC", "MPCDepth", "MPCHeading"]


@contextlib.contextmanager
def _quiet_c_stdout(active: bool):
    """Silence what C code writes to file descriptor 1 (not Python's sys.stdout) inside the block."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


class LinearMPC:
    """A condensed linear MPC: ``min`` over U of the cost above, for ``x+ = A x + B u``.

    Parameters
    ----------
    A, B : numpy.ndarray
        Discrete model (n x n, n x 1).
    Q : sequence of float
        Diagonal state weights (n).
    R, S : float
        Input and input-move weights.
    N : int
        Horizon (steps).
    u_min, u_max : float
        Hard input bounds (deviation coordinates).
    du_max : float
        Hard bound on |u_k - u_{k-1}| (inf: none).
    soft_index : int or None
        State with the soft limit ``|x_i| <= soft_max`` (None: none).
    soft_weight : float
        Penalty rho of the slack (rho s^2 + rho s).
    hard : bool
        Make the state limit hard (no slack): then the QP may be infeasible.
    solver : str
        casadi conic plugin: ``daqp`` (default: no failures and the best tails measured here) or ``qpoases``.
    """

    def __init__(
        self,
        A,
        B,
        Q,
        R,
        S,
        N,
        u_min,
        u_max,
        du_max=math.inf,
        soft_index=None,
        soft_max=math.inf,
        soft_weight=1e4,
        hard=False,
        solver="daqp",
    ):
        n = A.shape[0]
        self.n, self.N, self.solver_name = n, int(N), solver
        Qm = np.diag(Q)
        P = scipy.linalg.solve_discrete_are(A, B, Qm, np.atleast_2d(R))
        # predictions X = Phi x0 + Gamma U, X = [x_1 .. x_N]
        Phi = np.vstack([np.linalg.matrix_power(A, k + 1) for k in range(N)])
        Gam = np.zeros((N * n, N))
        for k in range(N):
            for j in range(k + 1):
                Gam[k * n : (k + 1) * n, j] = (np.linalg.matrix_power(A, k - j) @ B).ravel()
        Qbar = scipy.linalg.block_diag(*([Qm] * (N - 1) + [P]))
        D = np.eye(N) - np.eye(N, k=-1)  # moves: D U - e1 u_prev
        e1 = np.zeros(N)
        e1[0] = 1.0
        H_u = Gam.T @ Qbar @ Gam + R * np.eye(N) + S * D.T @ D
        nv = N + 1  # U and the slack
        H = np.zeros((nv, nv))
        H[:N, :N] = H_u
        H[N, N] = soft_weight
        self.H = 2 * 0.5 * (H + H.T)
        self.Gx = 2 * Gam.T @ Qbar @ Phi  # g_U = Gx x0 + Gu u_prev
        self.Gu = -2 * S * D.T @ e1
        self.soft_weight = soft_weight
        rows = []
        self.has_rate = math.isfinite(du_max)
        if self.has_rate:
            rows.append(np.hstack([D, np.zeros((N, 1))]))
        self.soft_index = soft_index
        if soft_index is not None:
            sel = np.zeros((N, N * n))
            for k in range(N):
                sel[k, k * n + soft_index] = 1.0
            self.soft_Gam, self.soft_Phi = sel @ Gam, sel @ Phi
            slack = np.zeros((N, 1)) if hard else np.ones((N, 1))
            rows.append(np.hstack([self.soft_Gam, -slack]))  # x_i - s <= max
            rows.append(np.hstack([self.soft_Gam, slack]))  # x_i + s >= -max
        self.Acon = np.vstack(rows) if rows else np.zeros((0, nv))
        self.du_max, self.soft_max, self.hard = du_max, soft_max, hard
        self.lbx = np.concatenate([np.full(N, u_min), [0.0]])
        self.ubx = np.concatenate([np.full(N, u_max), [0.0 if hard or soft_index is None else np.inf]])
        opts = {"printLevel": "none", "error_on_fail": False} if solver == "qpoases" else {"error_on_fail": False}
        with _quiet_c_stdout(solver == "qpoases"):  # qpOASES prints its licence banner when it is created
            self.solver = ca.conic("mpc", solver, {"h": ca.DM(self.H).sparsity(), "a": ca.DM(self.Acon).sparsity()}, opts)
        self._H, self._A = ca.DM(self.H), ca.DM(self.Acon)
        self.warm = np.zeros(nv)
        self.solve_times: list[float] = []

    def gain(self) -> tuple[np.ndarray, float]:
        """Unconstrained first move ``u0 = -Kx x0 - Ku u_prev``."""
        Hinv = np.linalg.inv(self.H[: self.N, : self.N])
        Kx = (Hinv @ self.Gx)[0]
        Ku = float((Hinv @ self.Gu)[0])
        return Kx, Ku

    def solve(self, x0: np.ndarray, u_prev: float) -> float:
        """First fin deviation of the optimal plan; raises SolverError when the QP fails."""
        N = self.N
        g = np.concatenate([self.Gx @ x0 + self.Gu * u_prev, [self.soft_weight]])
        lba, uba = [], []
        if self.has_rate:
            lo = np.full(N, -self.du_max)
            hi = np.full(N, self.du_max)
            lo[0] += u_prev
            hi[0] += u_prev
            lba.append(lo)
            uba.append(hi)
        if self.soft_index is not None:
            free = self.soft_Phi @ x0
            lba += [np.full(N, -np.inf), -self.soft_max - free]
            uba += [self.soft_max - free, np.full(N, np.inf)]
        lba = np.concatenate(lba) if lba else np.zeros(0)
        uba = np.concatenate(uba) if uba else np.zeros(0)
        t0 = time.perf_counter()
        sol = self.solver(h=self._H, g=g, a=self._A, lba=lba, uba=uba, lbx=self.lbx, ubx=self.ubx, x0=self.warm)
        self.solve_times.append(time.perf_counter() - t0)
        stats = self.solver.stats()
        if not stats.get("success", False):
            raise SolverError(f"MPC QP ({self.solver_name}) failed: {stats.get('return_status', 'unknown status')}")
        z = np.array(sol["x"]).ravel()
        self.warm = np.concatenate([z[1:N], [z[N - 1]], [z[N]]])
        return float(z[0])


class _MPCBase(Autopilot):
    """An MPC loop described by data: which measured states its prediction model uses.

    Subclasses set ``plant_states`` (indices into the 12-state measurement, in the
    decoupled model's order), ``tracked`` (index of the tracked state), ``ref_index``
    (0: z_ref, 1: psi_ref), ``fin`` (0: stern plane, 1: rudder), ``soft_state`` (the
    state with the soft limit) and ``wraps`` (the tracked error is an angle).
    """

    method = "mpc"
    casadi_step = None
    plant_states: tuple = ()
    tracked: int = 0
    ref_index: int = 0
    fin: int = 0
    soft_state: int = 0
    wraps: bool = False

    def __init__(
        self,
        trim: TrimPoint,
        dt: float,
        fin_limit: float,
        *,
        model,
        Q,
        R,
        S,
        N,
        fin_rate,
        soft_max,
        soft_weight,
        hard,
        solver,
        integral_band,
        error_max,
        where,
    ):
        super().__init__(trim, dt, fin_limit)
        self.integral_band = integral_band
        self.error_max = error_max
        A, B = augmented_model(model, dt, STATE_NAMES[self.tracked])
        if len(Q) != A.shape[0]:
            raise DesignError(f"Q needs {A.shape[0]} weights, got {len(Q)}", where=where)
        fin_trim = trim.u[self.fin]
        du = fin_rate * dt if math.isfinite(fin_rate) else math.inf
        self.mpc = LinearMPC(
            A,
            B,
            Q,
            R,
            S,
            N,
            -fin_limit - fin_trim,
            fin_limit - fin_trim,
            du,
            self.plant_states.index(self.soft_state),
            soft_max,
            soft_weight,
            hard,
            solver,
        )
        self.fin_trim = fin_trim
        self.settings = dict(
            Q=list(Q), R=R, S=S, N=N, fin_rate=fin_rate, soft_max=soft_max, soft_weight=soft_weight, hard=hard, solver=solver
        )
        self.xc0 = np.zeros(2)  # integrator, last command deviation

    def _state(self, y, ref):
        """Prediction-model state (deviations from trim, tracked error limited) and the raw tracked error."""
        e = y[self.tracked] - ref[self.ref_index]
        if self.wraps:
            e = float(wrap(e))
        ez = min(max(e, -self.error_max), self.error_max)  # as the LQR: a large step flies at the limit
        t = self.trim.x
        dev = [ez if i == self.tracked else y[i] - t[i] for i in self.plant_states]
        return np.array(dev + [self.xc[0]]), e

    def _selector(self) -> np.ndarray:
        """Linear map from ``[z_ref, psi_ref, 12 states]`` to the plant deviation states and the tracked error."""
        rows = list(self.plant_states) + [self.tracked]
        M = np.zeros((len(rows), 14))
        for k, i in enumerate(rows):
            M[k, 2 + i] = 1.0
            if i == self.tracked:
                M[k, self.ref_index] = -1.0
        return M

    def _cmd(self, u):
        cmd = np.array(self.trim.u[:2], float)
        cmd[self.fin] = u
        return cmd

    def reset(self) -> None:
        super().reset()
        self.mpc.warm[:] = 0.0

    def step(self, y, ref) -> np.ndarray:
        if self.xc is None:
            self.reset()
        y = np.asarray(y, float)
        xa, e = self._state(y, ref)
        du = self.mpc.solve(xa, self.xc[1])
        lim = self.fin_limit
        u = min(max(du + self.fin_trim, -lim), lim)
        if abs(e) <= self.integral_band:
            self.xc[0] += self.dt * e
        self.xc[1] = u - self.fin_trim
        return self._cmd(u)

    def linear(self) -> control.StateSpace:
        """The unconstrained linear equivalent (integrator and last move as controller states)."""
        Kx, Ku = self.mpc.gain()
        n = len(Kx) - 1  # plant states (the last entry is the integrator)
        sel = self._selector()  # maps [refs, 12 states] -> plant deviation states (n) and error
        E = np.zeros(14)
        E[:] = sel[-1]
        Xs = sel[:-1]
        # u = -Kx[:n] Xs y - Kx[n] I - Ku u_prev ; I+ = I + h e ; u_prev+ = u
        Du = -(Kx[:n] @ Xs)
        A = np.array([[1.0, 0.0], [-Kx[n], -Ku]])
        B = np.vstack([self.dt * E, Du])
        Cu = np.array([[-Kx[n], -Ku]])
        C = np.zeros((2, 2))
        D = np.zeros((2, 14))
        C[self.fin] = Cu
        D[self.fin] = Du
        return control.ss(A, B, C, D, self.dt, inputs=list(REF_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name="mpc")

    def parameters(self) -> dict:
        s = dict(self.settings)
        s["fin_rate_deg_s"] = math.degrees(s.pop("fin_rate")) if math.isfinite(s["fin_rate"]) else None
        return s


class MPCDepth(_MPCBase):
    """Depth MPC on ``w q z theta`` + depth integral; soft pitch limit ``theta_max`` about trim."""

    loops = ("depth",)
    plant_states = (2, 4, 8, 10)  # w q z theta
    tracked, ref_index, fin, soft_state = 8, 0, 0, 10

    def __init__(
        self,
        trim: TrimPoint,
        dt: float,
        fin_limit: float,
        *,
        pitch,
        Q,
        R,
        S=0.0,
        N=30,
        fin_rate=math.inf,
        theta_max=math.radians(20),
        soft_weight=1e4,
        hard=False,
        solver="daqp",
        integral_band=1.0,
        error_max=math.inf,
        where="MPC",
    ):
        super().__init__(
            trim,
            dt,
            fin_limit,
            model=pitch,
            Q=Q,
            R=R,
            S=S,
            N=N,
            fin_rate=fin_rate,
            soft_max=theta_max,
            soft_weight=soft_weight,
            hard=hard,
            solver=solver,
            integral_band=integral_band,
            error_max=error_max,
            where=where,
        )


class MPCHeading(_MPCBase):
    """Heading MPC on ``v r psi`` + heading integral; soft yaw-rate limit ``r_max``."""

    loops = ("heading",)
    plant_states = (1, 5, 11)  # v r psi
    tracked, ref_index, fin, soft_state, wraps = 11, 1, 1, 5, True

    def __init__(
        self,
        trim: TrimPoint,
        dt: float,
        fin_limit: float,
        *,
        yaw,
        Q,
        R,
        S=0.0,
        N=30,
        fin_rate=math.inf,
        r_max=math.radians(10),
        soft_weight=1e4,
        hard=False,
        solver="daqp",
        integral_band=math.radians(5),
        error_max=math.inf,
        where="MPC",
    ):
        super().__init__(
            trim,
            dt,
            fin_limit,
            model=yaw,
            Q=Q,
            R=R,
            S=S,
            N=N,
            fin_rate=fin_rate,
            soft_max=r_max,
            soft_weight=soft_weight,
            hard=hard,
            solver=solver,
            integral_band=integral_band,
            error_max=error_max,
            where=where,
        )
