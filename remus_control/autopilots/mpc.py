"""Linear MPC autopilots: the QP declared (condensed) once, solved each sample through casadi's conic interface.

Prediction model: the ZOH-discretised decoupled model of the loop plus the integral
of the tracked error (offset-free, as the LQR). Decision variables: the N fin
deviations from trim and one slack of the soft state limit (pitch for depth, yaw
rate for heading: the loop's ``soft_state``). Hard limits: fin angle (bounds) and fin
rate (linear constraints on successive moves, the first against the last command).
Cost: state weights Q, fin weight R, fin-move weight S, terminal weight from the
DARE, and a quadratic plus linear penalty on the slack.

The problem is declared as data (:class:`MPCSettings`, the bounds) and condensed once
(:func:`condense` -> :class:`CondensedQP`: the Hessian and constraint matrix are
constant); :class:`LinearMPC` then only fills in the linear term and the bounds each
sample, as one casadi function that calls the QP (DAQP starts every solve cold), so the
step runs in the compiled closed loop and exports to C.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import scipy.linalg

from ..errors import DesignError, SolverError
from ..loops import FIN_NAMES, LOOPS, REFERENCE_NAMES, LoopSpec
from ..model import STATE_NAMES
from ..trim import TrimPoint
from .base import Autopilot, quiet_c_stdout, step_function, wrap
from .lqr import augmented_model
from .method import DEG, Method, Param

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = ["MPCSettings", "CondensedQP", "condense", "LinearMPC", "MPCAutopilot", "MPCMethod"]


#: Options that keep each casadi QP plugin quiet (the design files name daqp or qpoases; benchmarks try others).
QUIET = {
    "qpoases": {"printLevel": "none"},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "ipqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {"osqp": {"verbose": False}},
}


@dataclass(frozen=True)
class MPCSettings:
    """What a linear MPC is asked to do (SI units, rad)."""

    #: prediction horizon, steps
    horizon: int
    #: diagonal weights of the design model's states (the loop's states and the integral)
    Q: tuple
    #: weight of the fin deviation (rad^-2)
    R: float
    #: weight of the fin move between samples (rad^-2)
    S: float = 0.0
    #: soft (or hard) limit of the loop's soft state about trim (rad or rad/s)
    soft_max: float = math.inf
    #: penalty rho of the slack of the soft limit (rho s^2 + rho s)
    soft_weight: float = 1e4
    #: the state limit is hard (no slack): the QP may then be infeasible
    hard: bool = False
    #: casadi conic plugin: daqp (no failures and the best tails measured here) or qpoases
    solver: str = "daqp"
    #: the integrator runs only while |tracking error| is within this (m or rad)
    integral_band: float = math.inf
    #: tracking error used at most in the prediction (m or rad)
    error_max: float = math.inf
    #: fin rate limit (rad/s; inf: none)
    fin_rate: float = math.inf


@dataclass(frozen=True)
class CondensedQP:
    """The condensed QP in ``z = [U; slack]``: ``min 1/2 z' H z + g' z`` with ``g_U = Gx x0 + Gu u_prev``.

    ``Acon`` stacks the rate rows (``D U``) and the soft-limit rows; ``soft_Phi``
    gives the free response of the soft state; ``lbx``/``ubx`` bound ``z``.
    """

    H: np.ndarray
    Gx: np.ndarray
    Gu: np.ndarray
    Acon: np.ndarray
    soft_Phi: np.ndarray | None
    lbx: np.ndarray
    ubx: np.ndarray
    horizon: int
    du_max: float
    soft_index: int | None


def condense(A, B, settings: MPCSettings, *, u_min: float, u_max: float, du_max: float, soft_index: int | None) -> CondensedQP:
    """Transcribe the MPC problem for ``x+ = A x + B u`` into its condensed QP (done once)."""
    N, n = int(settings.horizon), A.shape[0]
    Qm = np.diag(settings.Q)
    R, S = settings.R, settings.S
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
    H[N, N] = settings.soft_weight
    rows = []
    if math.isfinite(du_max):
        rows.append(np.hstack([D, np.zeros((N, 1))]))
    soft_Phi = None
    if soft_index is not None:
        sel = np.zeros((N, N * n))
        for k in range(N):
            sel[k, k * n + soft_index] = 1.0
        soft_Gam, soft_Phi = sel @ Gam, sel @ Phi
        slack = np.zeros((N, 1)) if settings.hard else np.ones((N, 1))
        rows.append(np.hstack([soft_Gam, -slack]))  # x_i - s <= max
        rows.append(np.hstack([soft_Gam, slack]))  # x_i + s >= -max
    return CondensedQP(
        H=2 * 0.5 * (H + H.T),
        Gx=2 * Gam.T @ Qbar @ Phi,
        Gu=-2 * S * D.T @ e1,
        Acon=np.vstack(rows) if rows else np.zeros((0, nv)),
        soft_Phi=soft_Phi,
        lbx=np.concatenate([np.full(N, u_min), [0.0]]),
        ubx=np.concatenate([np.full(N, u_max), [0.0 if settings.hard or soft_index is None else np.inf]]),
        horizon=N,
        du_max=du_max,
        soft_index=soft_index,
    )


class LinearMPC:
    """A condensed linear MPC for ``x+ = A x + B u``: the QP of :func:`condense`, solved each sample.

    Parameters
    ----------
    A, B : numpy.ndarray
        Discrete design model (n x n, n x 1).
    settings : MPCSettings
    u_min, u_max : float
        Hard input bounds (deviation coordinates).
    du_max : float
        Hard bound on |u_k - u_{k-1}| (inf: none).
    soft_index : int or None
        State with the soft limit ``|x_i| <= settings.soft_max`` (None: none).
    """

    def __init__(self, A, B, settings: MPCSettings, *, u_min: float, u_max: float, du_max: float = math.inf, soft_index=None):
        self.settings, self.A, self.B = settings, np.asarray(A, float), np.asarray(B, float)
        self.qp = condense(A, B, settings, u_min=u_min, u_max=u_max, du_max=du_max, soft_index=soft_index)
        self.N, self.solver_name = self.qp.horizon, settings.solver
        opts = QUIET.get(settings.solver, {})
        with quiet_c_stdout(settings.solver == "qpoases"):  # qpOASES prints its licence banner when it is created
            self.solver = ca.conic(
                "mpc", settings.solver, {"h": ca.DM(self.qp.H).sparsity(), "a": ca.DM(self.qp.Acon).sparsity()}, opts
            )
            # and when its QP object is made, at the first solve: made here (a memory checked out and put back, so
            # the first solve still starts cold) while its banner goes nowhere
            self.solver.release(self.solver.checkout())
        self.first_move = self._first_move()
        self.solve_times: list[float] = []

    def _first_move(self) -> ca.Function:
        """The QP of one sample as a casadi Function ``(x0, u_prev) -> u0`` (MX: the conic is a call node).

        The constant Hessian and constraint matrix are embedded; the linear term and the
        bounds are affine in ``x0`` and ``u_prev``. A failed QP is an error of the call (a
        Python exception, a non-zero return in generated C). DAQP starts every solve cold
        (casadi's interface sets the problem up each call), so there is no warm start to carry.
        """
        N, qp, s = self.N, self.qp, self.settings
        x0, u_prev = ca.MX.sym("x0", qp.Gx.shape[1]), ca.MX.sym("u_prev")
        g = ca.vertcat(ca.mtimes(ca.DM(qp.Gx), x0) + ca.DM(qp.Gu) * u_prev, s.soft_weight)
        lba, uba = [], []
        if math.isfinite(qp.du_max):
            first = ca.DM.zeros(N)
            first[0] = 1.0
            lba.append(-qp.du_max + first * u_prev)
            uba.append(qp.du_max + first * u_prev)
        if qp.soft_index is not None:
            free = ca.mtimes(ca.DM(qp.soft_Phi), x0)
            lba += [ca.DM.ones(N) * -ca.inf, -s.soft_max - free]
            uba += [s.soft_max - free, ca.DM.ones(N) * ca.inf]
        lba = ca.vertcat(*lba) if lba else ca.DM.zeros(0)
        uba = ca.vertcat(*uba) if uba else ca.DM.zeros(0)
        sol = self.solver(h=ca.DM(qp.H), g=g, a=ca.DM(qp.Acon), lba=lba, uba=uba, lbx=ca.DM(qp.lbx), ubx=ca.DM(qp.ubx))
        return ca.Function("mpc_first_move", [x0, u_prev], [sol["x"][0]], ["x0", "u_prev"], ["u0"])

    def gain(self) -> tuple[np.ndarray, float]:
        """Unconstrained first move ``u0 = -Kx x0 - Ku u_prev``."""
        Hinv = np.linalg.inv(self.qp.H[: self.N, : self.N])
        Kx = (Hinv @ self.qp.Gx)[0]
        Ku = float((Hinv @ self.qp.Gu)[0])
        return Kx, Ku

    def solve(self, x0: np.ndarray, u_prev: float) -> float:
        """First fin deviation of the optimal plan; raises SolverError when the QP fails."""
        t0 = time.perf_counter()
        try:
            u0 = self.first_move(x0, u_prev)
        except RuntimeError as exc:
            raise SolverError(f"MPC QP ({self.solver_name}) failed: {_status(exc)}") from None
        finally:
            self.solve_times.append(time.perf_counter() - t0)
        return float(u0)


def _status(exc: RuntimeError) -> str:
    """The solver's return status from casadi's error text (its last line), or the text's last line."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[-1] if lines else "unknown status"


class MPCAutopilot(Autopilot):
    """A linear MPC on one loop (:class:`LoopSpec`): its plant states, tracked error and soft limit come from the spec."""

    method = "mpc"

    def __init__(
        self, trim: TrimPoint, dt: float, fin_limit: float, *, spec: LoopSpec, model, settings: MPCSettings, where="MPC"
    ):
        super().__init__(trim, dt, fin_limit)
        self.spec, self.loops, self.mpc_settings = spec, (spec.name,), settings
        self.declared = MPCMethod.parameters[spec.name]
        A, B = augmented_model(model, dt, spec.tracked)
        if len(settings.Q) != A.shape[0]:
            raise DesignError(f"Q needs {A.shape[0]} weights, got {len(settings.Q)}", where=where)
        self.fin_trim = trim.u[spec.fin_index]
        du = settings.fin_rate * dt if math.isfinite(settings.fin_rate) else math.inf
        self.mpc = LinearMPC(
            A,
            B,
            settings,
            u_min=-fin_limit - self.fin_trim,
            u_max=fin_limit - self.fin_trim,
            du_max=du,
            soft_index=spec.states.index(spec.soft_state),
        )
        self.xc0 = np.zeros(2)  # integrator, last command deviation
        self.gains = np.zeros(0)  # the QP's numbers are constants of the step (each member its own)
        self.casadi_step = self._compose_step()

    def _compose_step(self) -> ca.Function:
        """The sample as a casadi Function ``(xc, y, ref, gains) -> (xc_next, cmd)`` (MX: the QP is a call node).

        The prediction state is the plant's deviations from trim with the tracked error
        limited to ``error_max`` (a large step flies at the limit, as the LQR), and the
        integral; the integrator runs while ``|error| <= integral_band``; the command is
        saturated at the fin limit and becomes the next sample's last move. The name
        carries a digest of the QP's numbers: members of a schedule are different
        functions (their commands are blended, never their matrices interpolated).
        """
        spec, s, t = self.spec, self.mpc_settings, self.trim.x
        xc, y, ref = ca.MX.sym("xc", 2), ca.MX.sym("y", len(STATE_NAMES)), ca.MX.sym("ref", len(REFERENCE_NAMES))
        gains = ca.MX.sym("gains", 0)
        e = y[spec.tracked_index] - ref[spec.reference_index]
        if spec.wraps:
            e = wrap(e)
        ez = ca.fmin(ca.fmax(e, -s.error_max), s.error_max)
        dev = [ez if i == spec.tracked_index else y[i] - t[i] for i in spec.state_indices]
        du = self.mpc.first_move(ca.vertcat(*dev, xc[0]), xc[1])
        u = ca.fmin(ca.fmax(du + self.fin_trim, -self.fin_limit), self.fin_limit)
        integral = ca.if_else(ca.fabs(e) <= s.integral_band, xc[0] + self.dt * e, xc[0])
        trim_cmd = self.trim_command()
        cmd = ca.vertcat(*[u if k == spec.fin_index else float(trim_cmd[k]) for k in range(len(FIN_NAMES))])
        qp = self.mpc.qp
        digest = hashlib.sha256(
            b"".join(np.ascontiguousarray(a, float).tobytes() for a in (qp.H, qp.Gx, qp.Gu, qp.Acon, qp.lbx, qp.ubx, t))
            + repr((s, self.fin_trim, self.fin_limit, self.dt, spec.name)).encode()
        ).hexdigest()[:12]
        return step_function(f"mpc_{spec.name}_{digest}", xc, y, ref, gains, ca.vertcat(integral, u - self.fin_trim), cmd)

    def _selector(self) -> np.ndarray:
        """Linear map from ``[references, 12 states]`` to the plant deviation states and the tracked error."""
        spec = self.spec
        nref = len(REFERENCE_NAMES)
        rows = list(spec.state_indices) + [spec.tracked_index]
        M = np.zeros((len(rows), nref + len(STATE_NAMES)))
        for k, i in enumerate(rows):
            M[k, nref + i] = 1.0
            if i == spec.tracked_index:
                M[k, spec.reference_index] = -1.0
        return M

    def linear(self) -> control.StateSpace:
        """The unconstrained linear equivalent (integrator and last move as controller states)."""
        import control

        Kx, Ku = self.mpc.gain()
        n = len(Kx) - 1  # plant states (the last entry is the integrator)
        sel = self._selector()  # maps [refs, 12 states] -> plant deviation states (n) and error
        E = sel[-1]
        Xs = sel[:-1]
        # u = -Kx[:n] Xs y - Kx[n] I - Ku u_prev ; I+ = I + h e ; u_prev+ = u
        Du = -(Kx[:n] @ Xs)
        A = np.array([[1.0, 0.0], [-Kx[n], -Ku]])
        B = np.vstack([self.dt * E, Du])
        Cu = np.array([[-Kx[n], -Ku]])
        k = FIN_NAMES.index(self.spec.fin)
        C = np.zeros((len(FIN_NAMES), 2))
        D = np.zeros((len(FIN_NAMES), sel.shape[1]))
        C[k] = Cu
        D[k] = Du
        return control.ss(A, B, C, D, self.dt, inputs=list(REFERENCE_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name="mpc")

    def parameters(self) -> dict:
        """The MPC's settings as its reports have always shown them (SI, and the fin rate in deg/s)."""
        s = self.mpc_settings
        return {
            "Q": list(s.Q),
            "R": s.R,
            "S": s.S,
            "N": s.horizon,
            "soft_max": s.soft_max,
            "soft_weight": s.soft_weight,
            "hard": s.hard,
            "solver": s.solver,
            "fin_rate_deg_s": math.degrees(s.fin_rate) if math.isfinite(s.fin_rate) else None,
        }


MPC_COMMON = (
    Param("horizon", "int", 2, 200, 30, doc="prediction horizon (steps)"),
    Param("R", "float>", 0.0, None, None, doc="fin weight (rad^-2)"),
    Param("S", "float", 0.0, None, 0.0, doc="fin-move weight (rad^-2)"),
    Param("soft_weight", "float", 0.0, None, 1e4, doc="penalty of the soft limit's slack"),
    Param("solver", "str:daqp|qpoases", None, None, "daqp", doc="QP solver"),
)
MPC_PARAMS = {
    "depth": (
        MPC_COMMON[0],
        Param("Q", "list:5", 0.0, None, None, doc="weights of w q z theta int_z"),
        *MPC_COMMON[1:3],
        Param("theta_max_deg", "float", 1.0, 45.0, 20.0, DEG, "soft_max", "soft pitch limit about trim"),
        Param("pitch_limit", "str:soft|hard", None, None, "soft", doc="soft (slack) or hard pitch limit"),
        *MPC_COMMON[3:],
        Param("integral_band_m", "float", 0.0, 100.0, 1.0, attr="integral_band", doc="integrate only within this depth error"),
        Param("error_max_m", "float", 0.1, 1000.0, 1000.0, attr="error_max", doc="depth error used at most"),
    ),
    "heading": (
        MPC_COMMON[0],
        Param("Q", "list:4", 0.0, None, None, doc="weights of v r psi int_psi"),
        *MPC_COMMON[1:3],
        Param("r_max_deg_s", "float", 0.5, 45.0, 10.0, DEG, "soft_max", "soft yaw-rate limit"),
        *MPC_COMMON[3:],
        Param("integral_band_deg", "float", 0.0, 180.0, 5.0, DEG, "integral_band", "integrate only within this heading error"),
        Param("error_max_deg", "float", 1.0, 180.0, 180.0, DEG, "error_max", "heading error used at most"),
    ),
}


class MPCMethod(Method):
    """Linear MPC (condensed QP, DAQP or qpOASES) on each loop's decoupled model."""

    authority_keys = {"depth": "theta_max_deg"}
    name = "mpc"
    description = "linear MPC: condensed QP, hard fin angle and rate limits, soft pitch or yaw-rate limit, integral action"
    parameters = MPC_PARAMS

    @classmethod
    def build(cls, loop, setup, settings):
        s = dict(settings)
        s["R"], s["S"] = (
            s["R"] * setup.fin_weight_ratio(loop),
            s["S"] * setup.fin_weight_ratio(loop),
        )  # default: the fin's force is weighed
        hard = s.pop("pitch_limit", "soft") == "hard"
        mpc = MPCSettings(Q=tuple(s.pop("Q")), hard=hard, fin_rate=setup.fin_rate, **s)
        return MPCAutopilot(
            setup.trim, setup.dt, setup.fin_limit, spec=LOOPS[loop], model=setup.models[loop], settings=mpc, where=setup.where
        )
