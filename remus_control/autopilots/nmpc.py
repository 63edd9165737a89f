"""Nonlinear MPC of depth and heading together, on the package's one casadi model.

Prediction model: :func:`remus_control.model.symbolic`'s dynamics, reduced to the ten
states they depend on (``u v w p q r z phi theta psi``: nothing depends on x and y),
plus the integrals of the depth and heading errors, one RK4 step per shooting interval of
the sample time. Offset-free action from a disturbance estimate as well (``disturbance_gain``):
constant accelerations added to the predicted w, q (and v, r) rates, updated every sample
by a share of what the last sample's prediction of those rates missed (the prediction made
from the measured state, the command sent and the estimate, one RK4 step of the sample
time): a stern-plane misalignment or a buoyancy the model does not know is learnt from the
motion, not from a depth error the integral would wind up on in a long dive. The propeller thrust is a parameter: the trim
thrust at the *measured* surge speed (from a trim table made at design time; the surge
loop is the thrust's, as the issue allows), so the prediction flies at the speed the
vehicle flies. Multiple shooting over ``horizon`` intervals; decision variables the
states, both fin angles and one slack of the soft pitch limit per node. Hard: fin
angle (bounds) and fin rate (first move against the last command). Soft: pitch within
``theta_max`` of the trim pitch. Cost: depth, wrapped heading, w/q/theta and v/r
deviations from trim, the integrals, fin deviations and fin moves.

Scheme (chosen by measurement, ``docs/nmpc.md``): a Gauss-Newton real-time iteration —
casadi's ``sqpmethod`` with one iteration and OSQP, warm-started from the shifted
previous solution, its multipliers started at zero so the QP's Hessian is the cost's
(the Gauss-Newton Hessian: the exact Hessian with warm-started multipliers let sensor
noise make the QP indefinite and the vehicle diverge, measured). It flies behind the
design's Kalman filter (the DVL is 5 Hz and 0.1 s late; raw, it breaks the prediction).
No gain schedule: the model is the nonlinear one.

``linear()`` is the linearisation of the first-iteration control law at the trim, with
the constraints inactive: the sensitivity of the first fin move to the measured state,
the references, the integrals and the last command, from the KKT system of the
equality-constrained problem at the trim (exact; at the trim the cost gradient and the
multipliers are zero). That is the loop the margins are computed on.
"""

from __future__ import annotations

import copy
import math
import time
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..errors import DesignError, SolverError
from ..layout import Layout
from ..loops import FIN_NAMES, REFERENCE_NAMES
from ..model import INPUT_INDEX, STATE_INDEX, STATE_NAMES
from ..simulate import rk4_step
from .base import Autopilot, quiet_c_stdout, wrap
from .method import Method
from .nmpc_condensed import condensed_step
from .nmpc_linear import linear_law
from .nmpc_model import (
    DISTURBED,
    HELD,
    INTEGRALS,
    PREDICTED,
    REGULARISATION,
    disturbance_map,
    piecewise_linear,
    reduced_dynamics,
    thrust_table,
)
from .nmpc_settings import NMPC_PARAMS, NMPCSettings
from .nmpc_terminal import riccati_cost

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = ["NMPCSettings", "NMPCAutopilot", "NMPCMethod", "PREDICTED", "reduced_dynamics"]

#: Largest violation of the linearised constraints (rad, m, ...) of an iterate OSQP did not finish, for it to be used.
QP_TOLERANCE = 1e-4
#: OSQP's absolute and relative tolerance and iteration limit in the sparse iteration (its defaults: 1e-3, 4000).
OSQP_EPS, OSQP_MAX_ITER = 1e-6, 4000


class NMPCAutopilot(Autopilot):
    """Depth and heading by one nonlinear MPC (real-time iteration, OSQP); see the module docstring."""

    method = "nmpc"
    loops = ("depth", "heading")
    casadi_step = None
    #: one law of both loops: margins break each loop on the full model with the other closed
    joint = True

    def __init__(self, trim, dt: float, fin_limit: float, *, vehicle, settings: NMPCSettings, thrust, where="NMPC"):
        super().__init__(trim, dt, fin_limit)
        self.s, self.vehicle, self.where = settings, vehicle, where
        #: the predicted states the law starts from as measured (the others from their trim value)
        self.fed_back = tuple(n for n in PREDICTED if n != "p" or settings.roll_rate_feedback)
        self.declared = NMPCMethod.parameters["depth"] + NMPCMethod.parameters["heading"]
        self.table_u, self.table_X = thrust
        if len(self.table_u) < 2:
            raise DesignError("the thrust table needs at least two speeds that trim", where=where)
        self.u_trim = np.array([trim.u[INPUT_INDEX[f]] for f in FIN_NAMES])
        self.nx, self.nu, self.N = len(PREDICTED) + len(INTEGRALS), len(FIN_NAMES), settings.horizon
        self.interval = dt * settings.steps_per_interval  # prediction interval (s): a whole number of samples
        self._build()
        self.cache: dict = {}  # functions built on first use, shared with frozen copies
        self.xc0 = self.held_at(trim)  # integrals, last command, disturbance estimate, prediction, started
        if settings.qp_solver == "daqp":  # the condensed iteration: one casadi function, compiled (nmpc_condensed)
            self.casadi_step = condensed_step(self)
            self.xc0 = np.concatenate([self.xc0, self.trim_guess()])
            self.gains = np.zeros(0)

    def held_at(self, trim, started: float = 0.0) -> np.ndarray:
        """The controller's :data:`HELD` values at rest at ``trim``: no integral, its fins, no disturbance, the
        prediction at its state (``started`` 0 after a reset: the first sample has no prediction to compare)."""
        fins = [trim.u[INPUT_INDEX[f]] for f in FIN_NAMES]
        predicted = [trim.x[STATE_INDEX[n]] for n in PREDICTED]
        return np.concatenate([np.zeros(len(INTEGRALS)), fins, np.zeros(len(DISTURBED)), predicted, [started]])

    # -- the problem ------------------------------------------------------------
    def _model(self):
        x, u, thrust = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu), ca.SX.sym("X_prop")
        refs, dist = ca.SX.sym("ref", 2), ca.SX.sym("d", len(DISTURBED))
        plant, E = reduced_dynamics(self.vehicle), ca.DM(disturbance_map())

        def rates(xp, uu):
            return plant(xp, uu, thrust) + ca.mtimes(E, dist)

        def xdot(xr, uu):
            e_z = xr[PREDICTED.index("z")] - refs[0]
            e_psi = wrap(xr[PREDICTED.index("psi")] - refs[1])
            return ca.vertcat(rates(xr[: len(PREDICTED)], uu), e_z, e_psi)

        xp = ca.SX.sym("xp", len(PREDICTED))  # one sample of the plant alone: what the next measurement should be
        self.sample_model = ca.Function("nmpc_sample", [xp, u, thrust, dist], [rk4_step(rates, xp, u, u, self.dt)])
        return ca.Function("F", [x, u, thrust, refs, dist], [rk4_step(xdot, x, u, u, self.interval)])

    def _build(self) -> None:
        s, N, nx, nu = self.s, self.N, self.nx, self.nu
        F = self.interval_model = self._model()
        X, U, slack = ca.SX.sym("X", nx, N + 1), ca.SX.sym("U", nu, N), ca.SX.sym("s", N)
        # the QP's parameters: the measured state and integrals, the last command, z_ref and psi_ref, the thrust of
        # the measured speed, the disturbance estimate
        self.par_layout = Layout(("x0", nx), ("last", nu), ("refs", 2), "thrust", ("d", len(DISTURBED)))
        par = ca.SX.sym("par", self.par_layout.size)
        pv = self.par_layout.split(par)
        x0, u_last, refs, thrust, dist = pv["x0"], pv["last"], pv["refs"], pv["thrust"], pv["d"]
        t = self.trim.x
        i = {n: k for k, n in enumerate(PREDICTED + INTEGRALS)}
        Qd, Qh, R = s.Q_depth, s.Q_heading, s.R
        ratio = x0[i["u"]] / t[STATE_INDEX["u"]]  # the fin weights scale with the measured speed over the trim's
        Rw = [r * ratio**e if e else r for r, e in zip(R, s.fin_weight_exponent)]
        J, g, lbg, ubg = 0, [X[:, 0] - x0], [0.0] * nx, [0.0] * nx
        self.eq_rows = list(range(nx))  # the equality rows (initial state, shooting gaps): linear() keeps these
        for k in range(N):
            xk, uk = X[:, k + 1], U[:, k]
            self.eq_rows += list(range(len(lbg), len(lbg) + nx))
            g.append(X[:, k + 1] - F(X[:, k], uk, thrust, refs, dist))
            lbg += [0.0] * nx
            ubg += [0.0] * nx
            du = uk - (u_last if k == 0 else U[:, k - 1])
            if math.isfinite(s.fin_rate):
                g.append(du)
                move = s.fin_rate * (self.dt if k == 0 else self.interval)  # the first move is one sample's
                lbg += [-move] * nu
                ubg += [move] * nu
            dtheta = xk[i["theta"]] - t[STATE_INDEX["theta"]]  # soft on both sides: nose up and nose down
            g.append(ca.vertcat(dtheta - slack[k], dtheta + slack[k]))
            lbg += [-math.inf, -s.theta_max]
            ubg += [s.theta_max, math.inf]
            e_psi = wrap(xk[i["psi"]] - refs[1])
            Jk = Qd[0] * (xk[i["z"]] - refs[0]) ** 2 + Qd[1] * (xk[i["w"]] - t[STATE_INDEX["w"]]) ** 2
            Jk += Qd[2] * xk[i["q"]] ** 2 + Qd[3] * (xk[i["theta"]] - t[STATE_INDEX["theta"]]) ** 2 + Qd[4] * xk[i["int_z"]] ** 2
            Jk += Qh[0] * e_psi**2 + Qh[1] * (xk[i["v"]] - t[STATE_INDEX["v"]]) ** 2 + Qh[2] * xk[i["r"]] ** 2
            Jk += Qh[3] * xk[i["int_psi"]] ** 2
            J += Jk * (s.terminal_weight if k == N - 1 else 1.0)  # the last node stands for the tail beyond the horizon
            J += Rw[0] * (uk[0] - self.u_trim[0]) ** 2 + Rw[1] * (uk[1] - self.u_trim[1]) ** 2 + s.S * ca.sumsqr(du)
            J += s.soft_weight * (slack[k] ** 2 + slack[k])
        if s.terminal_cost == "riccati":  # the tail's cost-to-go at the measured speed (nmpc_terminal)
            J += riccati_cost(F, self.vehicle, self.trim, s, self.table_u, X[:, N], U[:, N - 1], refs, x0[i["u"]])
        self.w_sym = ca.vertcat(ca.vec(X), ca.vec(U), slack)
        self.par_sym, self.cost, self.constraints = par, J, ca.vertcat(*g)
        self.n_dyn = nx * (N + 1)
        lim = self.fin_limit
        self.lbw = np.concatenate([np.full(nx * (N + 1), -np.inf), np.full(nu * N, -lim), np.zeros(N)])
        self.ubw = np.concatenate([np.full(nx * (N + 1), np.inf), np.full(nu * N, lim), np.full(N, np.inf)])
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        # Gauss-Newton real-time iteration, built by hand: one function gives the constraints, their
        # Jacobian, the cost gradient and the cost's Hessian at the guess; one QP in the step.
        w = self.w_sym
        # a small Levenberg-Marquardt term keeps the QP strictly convex in the variables the cost does not
        # weigh (the initial node): OSQP's factorisation otherwise reports a matrix that is not quasidefinite
        self.cost_hessian = H_reg = ca.hessian(J, w)[0] + REGULARISATION * ca.DM.eye(w.numel())
        self.cost_gradient = ca.gradient(J, w)
        G = ca.jacobian(self.constraints, w)  # once: the function's output and the QP's sparsity
        self.linearised = ca.Function(
            "nmpc_qp_data", [w, par], [self.constraints, G, self.cost_gradient, H_reg], ["w", "par"], ["g", "G", "grad", "H"]
        )
        H_sp, G_sp = H_reg.sparsity(), G.sparsity()
        self._sample_functions()
        qp_options = {
            "osqp": {
                "osqp": {"verbose": False, "eps_abs": OSQP_EPS, "eps_rel": OSQP_EPS, "polish": False, "max_iter": OSQP_MAX_ITER},
                "error_on_fail": False,
            },
            "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
        }.get(s.qp_solver)
        if qp_options is not None:  # the iteration stepped from Python (daqp: condensed, nmpc_condensed)
            self.solver = ca.conic("nmpc_qp", s.qp_solver, {"h": H_sp, "a": G_sp}, qp_options)

    def _sample_functions(self) -> None:
        """What a sample does around its QP, once for both iterations (the sparse one from Python, the condensed
        one in :mod:`.nmpc_condensed`): ``parameters_of(y, ref, held) -> (par, e_z, e_psi)`` (the errors limited,
        the thrust of the trim at the measured speed, the disturbance estimate updated by the prediction's error)
        and ``advance(w, held, par, e_z, e_psi) -> (held_next, guess_next)`` (the first move saturated, the guess
        shifted one sample, the integrators, the next sample's prediction); ``held`` is :data:`HELD`."""
        s, N, nx, nu, nd = self.s, self.N, self.nx, self.nu, self.n_dyn
        ni, nw, npred = len(INTEGRALS), len(DISTURBED), len(PREDICTED)
        y, ref = ca.SX.sym("y", len(STATE_NAMES)), ca.SX.sym("ref", len(REFERENCE_NAMES))
        held = ca.SX.sym("held", len(HELD))
        h = {n: held[k] for k, n in enumerate(HELD)}
        z, psi = y[STATE_INDEX["z"]], y[STATE_INDEX["psi"]]
        e_z, e_psi = z - ref[0], wrap(psi - ref[1])
        z_ref = z - ca.fmin(ca.fmax(e_z, -s.error_max_z), s.error_max_z)
        psi_ref = psi - ca.fmin(ca.fmax(e_psi, -s.error_max_psi), s.error_max_psi)
        fed = [y[STATE_INDEX[n]] if n in self.fed_back else self.trim.x[STATE_INDEX[n]] for n in PREDICTED]
        x0 = ca.vertcat(*fed, held[:ni])
        thrust = piecewise_linear(y[STATE_INDEX["u"]], self.table_u, self.table_X)
        # the disturbance estimate: the rates the last sample's prediction missed, a fraction per sample
        dist = ca.vertcat(
            *[
                h[f"d_{n}"] + h["started"] * s.estimate_gain(n) * (y[STATE_INDEX[n]] - h[f"predicted_{n}"]) / self.dt
                for n in DISTURBED
            ]
        )
        par = ca.vertcat(x0, h["last_delta_s"], h["last_delta_r"], z_ref, psi_ref, thrust, dist)
        self.parameters_of = ca.Function("nmpc_parameters", [y, ref, held], [par, e_z, e_psi])
        w, ez, epsi = ca.SX.sym("w", len(self.lbw)), ca.SX.sym("e_z"), ca.SX.sym("e_psi")
        p = ca.SX.sym("par", par.numel())
        cmd = ca.fmin(ca.fmax(w[nd : nd + nu], -self.fin_limit), self.fin_limit)
        a = self.dt / self.interval  # a sample is this fraction of an interval: shift linearly
        nodes = [w[k * nx : (k + 1) * nx] for k in range(N + 1)]
        fins = [w[nd + k * nu : nd + (k + 1) * nu] for k in range(N)]
        X_next = [(1 - a) * nodes[k] + a * nodes[min(k + 1, N)] for k in range(N + 1)]
        U_next = [(1 - a) * fins[k] + a * fins[min(k + 1, N - 1)] for k in range(N)]
        int_z = ca.if_else(ca.fabs(ez) <= s.band_z, held[0] + self.dt * ez, held[0])
        int_psi = ca.if_else(ca.fabs(epsi) <= s.band_psi, held[1] + self.dt * epsi, held[1])
        pv = self.par_layout.split(p)
        d_now = pv["d"]
        predicted = self.sample_model(pv["x0"][:npred], cmd, pv["thrust"], d_now)
        held_next = ca.vertcat(int_z, int_psi, cmd, d_now, predicted, 1.0)
        assert held_next.numel() == len(HELD) and nw == d_now.numel()
        guess_next = ca.vertcat(*X_next, *U_next, ca.SX.zeros(N))
        self.advance = ca.Function("nmpc_advance", [w, held, p, ez, epsi], [held_next, guess_next])

    def trim_guess(self) -> np.ndarray:
        xt = np.concatenate([[self.trim.x[STATE_INDEX[n]] for n in PREDICTED], np.zeros(len(INTEGRALS))])
        return np.concatenate([np.tile(xt, self.N + 1), np.tile(self.u_trim, self.N), np.zeros(self.N)])

    def _qp(self, par):
        """One Gauss-Newton QP about the guess; raises FloatingPointError on a non-finite linearisation."""
        g, G, grad, H = self.linearised(self.guess, par)
        g = np.array(g).ravel()
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(G.nonzeros())) and np.all(np.isfinite(grad.nonzeros()))):
            raise FloatingPointError("non-finite linearisation")
        with quiet_c_stdout(True):  # OSQP prints a line when it rejects a QP; the restart below says it instead
            sol = self.solver(
                h=H,
                g=grad,
                a=G,
                lba=self.lbg - g,
                uba=self.ubg - g,
                lbx=self.lbw - self.guess,
                ubx=self.ubw - self.guess,
                x0=np.zeros(len(self.guess)),
            )
        stats = self.solver.stats()
        if not stats.get("success", False):
            # OSQP stops at its iteration limit (or "solved inaccurate") on hard samples; such an iterate is used
            # only if it meets the linearised constraints to QP_TOLERANCE, else the sample restarts
            dw = np.array(sol["x"]).ravel()
            Gdw = np.array(G @ ca.DM(dw)).ravel()
            lba, uba = self.lbg - g, self.ubg - g
            viol = max(
                float(np.max(np.maximum(lba - Gdw, 0), initial=0)),
                float(np.max(np.maximum(Gdw - uba, 0), initial=0)),
                float(np.max(np.maximum(self.lbw - self.guess - dw, 0), initial=0)),
                float(np.max(np.maximum(dw - (self.ubw - self.guess), 0), initial=0)),
            )
            if not (np.all(np.isfinite(dw)) and viol <= QP_TOLERANCE):
                raise RuntimeError(f"QP not solved: {stats.get('return_status', 'unknown status')} (violation {viol:.2g})")
            self.inexact += 1
        return sol

    def _held_guess(self, par) -> np.ndarray:
        x0 = np.asarray(par[self.par_layout.slice("x0")], float)
        return np.concatenate([np.tile(x0, self.N + 1), np.tile(self.u_trim, self.N), np.zeros(self.N)])

    def thrust(self, u: float) -> float:
        """Trim thrust at surge speed ``u`` (N), from the design's trim table (clamped to its ends)."""
        return float(piecewise_linear(float(u), self.table_u, self.table_X))

    # -- running ----------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        self.guess = self.trim_guess()
        self.solve_times: list[float] = []
        #: samples whose iteration had to restart from the measured state (see ``step``)
        self.restarts = 0
        #: samples flown on an iterate OSQP stopped early (within ``QP_TOLERANCE`` of the constraints)
        self.inexact = 0

    def step(self, y, ref) -> np.ndarray:
        if self.casadi_step is not None:  # the condensed iteration on DAQP
            t0 = time.perf_counter()
            cmd = super().step(y, ref)
            self.solve_times.append(time.perf_counter() - t0)
            return cmd
        if self.xc is None:
            self.reset()
        y = np.asarray(y, float)
        par, e_z, e_psi = self.parameters_of(y, np.asarray(ref, float), self.xc)
        par = np.array(par).ravel()
        t0 = time.perf_counter()
        try:
            sol = self._qp(par)
        except (RuntimeError, FloatingPointError):
            # a guess the prediction ran away from (non-finite Jacobian, or a QP its solver rejects): restart
            # the iteration from the measured state held constant at the trim fins, once
            self.guess = self._held_guess(par)
            self.restarts += 1
            try:
                sol = self._qp(par)
            except (RuntimeError, FloatingPointError) as exc:
                why = str(exc).splitlines()[-1] if str(exc) else type(exc).__name__
                raise SolverError(f"NMPC QP ({self.s.qp_solver}) failed: {why}", where=self.where) from None
        self.solve_times.append(time.perf_counter() - t0)
        w = self.guess + np.array(sol["x"]).ravel()
        if not np.all(np.isfinite(w)):
            raise SolverError("NMPC real-time iteration returned a non-finite solution", where=self.where)
        held, guess = self.advance(w, self.xc, par, e_z, e_psi)
        self.xc, self.guess = np.array(held).ravel(), np.array(guess).ravel()
        return self.command_of(self.xc)

    @staticmethod
    def command_of(held):
        """The fin command (the last command) in the controller state ``held``."""
        k = HELD.index("last_delta_s")
        return held[k : k + len(FIN_NAMES)].copy() if isinstance(held, np.ndarray) else held[k : k + len(FIN_NAMES)]

    # -- the linear equivalent ----------------------------------------------------
    def frozen(self, speed: float | None) -> Autopilot:
        """The law at ``speed``: the same iteration linearised at that speed's trim (same depth), for analysis.

        The prediction is the nonlinear model and the thrust follows the measured speed, so at
        another speed the iteration linearises about another trajectory; its cost (weights,
        references about the design trim) is the same. Only :meth:`linear` reads the copy's trim.
        """
        if speed is None or abs(speed - float(self.trim.x[STATE_INDEX["u"]])) < 1e-12:
            return self
        from ..trim import trim

        out = copy.copy(self)
        out.trim = trim(self.vehicle, float(speed), depth=float(self.trim.x[STATE_INDEX["z"]]))
        return out

    def linear(self) -> control.StateSpace:
        """The first-iteration law linearised at its trim, constraints inactive (:mod:`.nmpc_linear`).

        At the design trim, or at another speed's (:meth:`frozen`); made once per trim (in ``cache``, shared by the
        frozen copies, which differ only in their trim): a report asks for each speed's law once per loop and figure.
        """
        key = ("linear", self.trim.x.tobytes(), self.trim.u.tobytes())
        if key not in self.cache:
            self.cache[key] = linear_law(self)
        return self.cache[key]

    def parameters(self) -> dict:
        s = self.s
        return {
            "N": s.horizon,
            "Q_depth": list(s.Q_depth),
            "Q_heading": list(s.Q_heading),
            "R": list(s.R),
            "S": s.S,
            "theta_max_deg": math.degrees(s.theta_max),
            "soft_weight": s.soft_weight,
            "disturbance_gain": {"depth (w, q)": s.disturbance_gain[0], "heading (v, r)": s.disturbance_gain[1]},
            "scheme": "Gauss-Newton real-time iteration, "
            + ("condensed QP on DAQP, compiled" if s.qp_solver == "daqp" else f"sparse QP on {s.qp_solver}, from Python"),
        }


class NMPCMethod(Method):
    """Nonlinear MPC of both loops on the casadi model (one controller; ``loop = "both"``)."""

    name = "nmpc"
    description = "nonlinear MPC of depth and heading on the 6-DOF casadi model: real-time iteration, hard fin limits"
    parameters = NMPC_PARAMS
    estimator = "none"
    joint = True

    @classmethod
    def build_joint(cls, setup, settings: dict):
        from ..trim import trim

        d, h = settings["depth"], settings["heading"]
        s = NMPCSettings(
            horizon=d["horizon"],
            Q_depth=tuple(d["Q_depth"]),
            Q_heading=tuple(h["Q_heading"]),
            R=(d["R_depth"], h["R_heading"]),
            S=d["S"],
            theta_max=d["theta_max"],
            soft_weight=d["soft_weight"],
            error_max_z=d["error_max_z"],
            error_max_psi=h["error_max_psi"],
            band_z=d["band_z"],
            band_psi=h["band_psi"],
            fin_rate=setup.fin_rate,
            qp_solver=d["qp_solver"],
            terminal_weight=d["terminal_weight"],
            terminal_cost=d["terminal_cost"],
            steps_per_interval=d["steps_per_interval"],
            disturbance_gain=(d["disturbance_gain"], h["disturbance_gain"]),
            fin_weight_exponent=(d["fin_weight_exponent"], h["fin_weight_exponent"]),
            roll_rate_feedback=h["roll_rate_feedback"],
        )
        table = thrust_table(setup.vehicle, trim, np.arange(0.75, 3.01, 0.25))
        return NMPCAutopilot(
            setup.trim, setup.dt, setup.fin_limit, vehicle=setup.vehicle, settings=s, thrust=table, where=setup.where
        )
