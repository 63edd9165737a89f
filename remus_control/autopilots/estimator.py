"""State estimation: a steady-state Kalman filter on the decoupled loop models, in front of any autopilot.

The autopilots are designed for the state; the vehicle has sensors
(:mod:`remus_control.sensors`): a 0.5 deg-noisy compass, a DVL at 5 Hz with 0.1 s of
latency. :class:`Estimated` puts a discrete Kalman filter between the two. For every
loop the autopilot closes, it runs on the loop's decoupled model at the trim (depth:
``w q z theta``; heading: ``v r psi``), zero-order held at the sample time, in the
*current-estimator* form, once per sample::

    x_pred = Phi x_hat + Gamma (u_prev - u_trim)            # predict with the last command
    x_hat  = x_pred + M (y - x_pred)                          # correct (heading innovation wrapped)
    u      = autopilot(x_hat in place of the measured loop states)

``M = P C' (C P C' + R)^-1 C`` with ``P`` the a-priori covariance of the discrete Riccati
equation (scipy ``solve_discrete_are``); its columns of the states no sensor measures
through the water are zero.

``C`` picks the measurements that measure the decoupled model's states: depth, attitude
and rates (pressure sensor, AHRS). The DVL's bottom track measures u, v, w *over the
ground*; the model's v and w are *through the water*, and in a current they differ by
the current's body components, which the filter would take for sway and heave (with
them, a 0.25 m/s current left the heading 1 deg off at the end of every manoeuvre). So v
and w (:data:`GROUND_REFERENCED`) are estimated from the model and the AHRS.

``R``: each sensor's noise variance, times its update period over the sample time (a
held measurement brings less news than a fresh one). ``Q``: a fin-equivalent disturbance
``Gamma Gamma' sigma_fin^2`` (everything the decoupled model leaves out enters through
the fin's column), the depth rate the model cannot know (:data:`DEPTH_RATE_NOISE`: its
``z' = w - u0 theta`` holds the surge speed at trim, and in a dive at constant thrust the
vehicle slows by 0.2-0.3 m/s at 10-15 deg of pitch; without it the filter trusted its
model's depth over the pressure sensor and held the vehicle 0.25 m off its command with
neutral buoyancy), plus a small diagonal. With an LQR this is LQG.

Biases (depth loop, off unless a design asks): the decoupled model's depth rate assumes the
design's buoyancy; with another, its prediction is biased and the filter holds the vehicle
off its command (``depth_heading_hinf``, which trusts its model's depth rate, ended a neutral-
buoyancy dive 0.13 m off). ``depth_rate_bias`` adds a constant depth rate to the model's
``z' = w - u0 theta``, a random walk of that standard deviation per sample (m/s), estimated
with the states (an offset-free estimator in the sense of Pannocchia and Rawlings, 2003); the
autopilot sees the estimated states only. Measured on ``depth_heading_hinf`` (README): it takes
the neutral-buoyancy dive from 0.13 to 0.02 m off; with its earlier (continuous) depth law it cost
Monte Carlo runs (a constant bias is not what a dive's slowing does to the depth rate), with its
sampled one it gains them, and the design turns it on (0.0003 m/s).

Speed (``speeds``, a design's ``estimator_follows_speed``): the filter designed at the trim of
every envelope speed too, its numbers (matrices, trim state and fins) read at the measured surge
speed, interpolated piecewise-linearly, for a law that is not scheduled but flies the envelope
(the nonlinear MPC): its decoupled model at 1.5 m/s cost that law 4 deg of phase at 2.5 m/s.

The filter is a casadi Function like the autopilots' steps, so a linear autopilot with
its filter still runs inside the compiled closed loop; ``linear()`` is the filter and
the autopilot interconnected (python-control), so margins are those of the loop with
the estimator.
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..actuators import NO_LIMIT
from ..layout import Layout
from ..loops import FIN_NAMES, LOOPS, REFERENCE_NAMES
from ..model import STATE_INDEX, STATE_NAMES
from ..sensors import GROUND_REFERENCED
from .base import Autopilot, Wrapper, on_measured_speed, sat, step_function, step_symbols, symbol_kind, trim_fins
from .kalman import DEPTH_RATE_NOISE, FIN_NOISE_DEG, filter_function, kalman_gains

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = ["Estimated", "kalman_gains", "ESTIMATORS", "FIN_NOISE_DEG", "DEPTH_RATE_NOISE", "GROUND_REFERENCED"]

#: What a design file's ``estimator`` may say.
ESTIMATORS = ("kalman", "none")


class Estimated(Wrapper):
    """An autopilot behind Kalman filters of the loops it closes.

    Parameters
    ----------
    inner : Autopilot
        Designed for the state (any method; combined or single-loop).
    vehicle : Vehicle
        The model the filter is designed on (the inner autopilot's trim is used).
    sensors : SensorSuite
        Noise and update periods the filter's ``R`` comes from.
    fin_noise : float
        Fin-equivalent process disturbance (rad per sample).
    loops : tuple of str, optional
        The loops whose states are estimated (default: every loop ``inner`` closes); the
        others' states reach ``inner`` as measured.
    filters : dict, optional
        Loop -> filter matrices (as :func:`kalman_gains` returns) to use instead of designing them.
    speeds : sequence of float, optional
        Speeds (m/s) to design the filter at as well, at each one's trim (same depth): its numbers
        (matrices, trim state and fins) then follow the measured surge speed, interpolated piecewise-linearly
        (clamped), in front of one law that is not scheduled (the nonlinear MPC's prediction follows the
        speed; a filter designed at one speed lost it 4 deg of phase margin at 2.5 m/s). The design speed
        is added to the grid. A scheduled law's members have their own filters already.
    **options
        ``depth_rate_noise``, ``ground_referenced`` and ``depth_rate_bias`` of :func:`kalman_gains`.
    """

    def __init__(
        self,
        inner: Autopilot,
        vehicle,
        sensors,
        fin_noise: float = math.radians(FIN_NOISE_DEG),
        loops=None,
        filters=None,
        speeds=None,
        **options,
    ):
        super().__init__(inner.trim, inner.dt, inner.fin_limit)
        self.inner = inner
        self.vehicle, self.fin_noise, self.options = vehicle, fin_noise, options
        self.loops = inner.loops
        self.estimated = tuple(loops) if loops is not None else tuple(inner.loops)
        self.method = inner.method
        self.settings = inner.settings
        self.declared = inner.declared
        self.limits = inner.limits
        self.joint = getattr(inner, "joint", False)  # one law of both loops (analysis breaks it on the full model)
        self.sensors = sensors
        filters = filters or {}
        self.filters = {
            lp: filters[lp] if lp in filters else kalman_gains(vehicle, inner.trim, lp, inner.dt, sensors, fin_noise, **options)
            for lp in self.estimated
        }
        self.states = tuple(s for lp in self.estimated for s in LOOPS[lp].states)
        ne = len(self.states)
        # the filter's state: every loop's states, then every loop's biases (kalman_gains: appended to its own)
        index, k, kb = {}, 0, ne
        for lp in self.estimated:
            n, nb = len(LOOPS[lp].states), len(self.filters[lp]["biases"])
            index[lp] = list(range(k, k + n)) + list(range(kb, kb + nb))
            k, kb = k + n, kb + nb
        nx = kb
        self.filter_index, self.n_filter = index, nx  # each loop's rows of the filter state, and their number
        self.filter_layout = Layout(
            ("Phi", nx * nx),
            ("Gamma", nx * len(FIN_NAMES)),
            ("M", nx * ne),
            ("x_trim", ne),
            ("u_trim", len(FIN_NAMES)),
            "fin_limit",
        )
        u_trim = inner.trim_command()
        self.filter_gains = self.pack_filter(self.filters, inner.trim.x, u_trim)
        self.filter = filter_function(self.states, nx - ne)
        self.filter_x0 = np.concatenate([np.zeros(nx), u_trim])  # x_hat at trim, no bias, last command the trim fins
        self.filter_speeds, self.filter_table = (), None
        if speeds:
            self._follow_speed(speeds, sensors, fin_noise, options)
        if inner.casadi_step is not None:
            self._compose()
        else:
            self.stepped_from_python()

    def pack_filter(self, filters: dict, x_trim, u_trim) -> np.ndarray:
        """The filter's numbers as one vector (:attr:`filter_layout`): the loops' matrices, trim state and fins."""
        ne = len(self.states)
        nx = self.n_filter
        Phi, Gamma, M = np.zeros((nx, nx)), np.zeros((nx, len(FIN_NAMES))), np.zeros((nx, ne))
        for lp in self.estimated:
            f, rows = filters[lp], self.filter_index[lp]
            Phi[np.ix_(rows, rows)] = f["Phi"]
            M[np.ix_(rows, rows[: len(LOOPS[lp].states)])] = f["M"]
            Gamma[rows, LOOPS[lp].fin_index] = f["Gamma"][:, 0]
        return self.filter_layout.pack(
            Phi=Phi.ravel(order="F"),
            Gamma=Gamma.ravel(order="F"),
            M=M.ravel(order="F"),
            x_trim=np.array([x_trim[STATE_INDEX[s]] for s in self.states]),
            u_trim=u_trim,
            fin_limit=self.inner.fin_limit,
        )

    def _follow_speed(self, speeds, sensors, fin_noise, options) -> None:
        """The filter designed at every speed's trim as well (``speeds``): a table its numbers are read from."""
        from ..trim import trim

        design = float(self.inner.trim.x[STATE_INDEX["u"]])
        grid = sorted({float(v) for v in speeds} | {design})
        depth = float(self.inner.trim.x[STATE_INDEX["z"]])
        rows = []
        for v in grid:
            tp = self.inner.trim if v == design else trim(self.vehicle, v, depth=depth)
            filters = (
                self.filters
                if v == design
                else {
                    lp: kalman_gains(self.vehicle, tp, lp, self.inner.dt, sensors, fin_noise, **options) for lp in self.estimated
                }
            )
            rows.append(self.pack_filter(filters, tp.x, trim_fins(tp)))
        self.filter_speeds, self.filter_table = tuple(grid), np.array(rows)

    def filter_gains_at(self, speed: float) -> np.ndarray:
        """The filter's numbers at ``speed`` (m/s): its own, or its table's interpolated there (clamped)."""
        if not self.filter_speeds:
            return self.filter_gains
        from .schedule import interpolation_weights

        return interpolation_weights(self.filter_speeds, speed) @ self.filter_table

    def frozen(self, speed: float | None) -> Autopilot:
        """The law frozen at ``speed`` (:meth:`Autopilot.frozen`) behind the filter as it stands there."""
        out = super().frozen(speed)
        if speed is None or not self.filter_speeds:
            return out
        out = copy.copy(out) if out is self else out
        out.filter_gains = self.filter_gains_at(speed)
        return out

    def _compose(self) -> None:
        inner, nf = self.inner, len(self.filter_x0)
        table = self.filter_table
        size = self.filter_layout.size * (len(table) if table is not None else 1) + len(self.filter_speeds)
        self.gain_layout = Layout(("inner", len(inner.gains)), ("filter", size))
        xc, y, ref, g = step_symbols(nf + inner.n_state, self.gain_layout, symbol_kind(inner.casadi_step))
        gs = self.gain_layout.split(g)
        numbers = gs["filter"]
        if table is not None:  # the table's rows, then its speeds: read at the measured speed
            n = len(self.filter_speeds)
            rows = ca.reshape(numbers[: table.size], self.filter_layout.size, n)
            numbers = on_measured_speed(y, numbers[table.size :], rows)
        x_hat, y_hat = self.filter(xc[:nf], y, numbers)
        xi, cmd = inner.casadi_step(xc[nf:], y_hat, ref, gs["inner"])
        u_used = sat(cmd, self.filter_layout.split(gs["filter"])["fin_limit"])
        name = f"kf_{inner.casadi_step.name()}"
        self.casadi_step = step_function(name, xc, y, ref, g, ca.vertcat(x_hat, u_used, xi), cmd)
        numbers = self.filter_gains if table is None else np.concatenate([table.ravel(), self.filter_speeds])
        self.gains = self.gain_layout.pack(inner=inner.gains, filter=numbers)
        self.xc0 = np.concatenate([self.filter_x0, inner.xc0])

    def reset(self) -> None:
        super().reset()
        self.inner.reset()
        self.fx = np.array(self.filter_x0, float)

    def step(self, y, ref) -> np.ndarray:
        if self.casadi_step is not None:
            return super().step(y, ref)
        if self.xc is None:
            self.reset()
        y = np.asarray(y, float)
        x_hat, y_hat = self.filter(self.fx, y, self.filter_gains_at(float(y[STATE_INDEX["u"]])))
        cmd = self.inner.step(np.array(y_hat).ravel(), ref)
        self.fx = np.concatenate([np.array(x_hat).ravel(), np.clip(cmd, -self.fin_limit, self.fin_limit)])
        return cmd

    def parameters(self) -> dict:
        out = dict(self.inner.parameters())
        out["estimator"] = {
            lp: {"M_diagonal": np.diag(f["M"]).tolist(), "states": list(f["states"]), "measured": list(f["measured"])}
            for lp, f in self.filters.items()
        }
        return out

    @property
    def linearisation_state(self) -> np.ndarray:
        """The filter at trim, then the law's own linearisation state (the layout of ``xc``)."""
        return np.concatenate([self.filter_x0, self.inner.linearisation_state])

    def trim_command(self) -> np.ndarray:
        return self.inner.trim_command()

    def part(self, loop: str) -> Autopilot:
        """The autopilot of one loop of a combined ``inner``, behind its own filter when that loop is estimated."""
        sub = getattr(self.inner, loop)
        if loop not in self.estimated:
            return sub
        return Estimated(
            sub,
            self.vehicle,
            self.sensors,
            self.fin_noise,
            loops=(loop,),
            filters={loop: self.filters[loop]},
            speeds=self.filter_speeds or None,
            **self.options,
        )

    def __getattr__(self, name):
        # ``depth`` / ``heading`` of a combined autopilot, each with its filter (hasattr is False otherwise)
        if name in LOOPS and "inner" in self.__dict__ and hasattr(self.__dict__["inner"], name):
            return self.part(name)
        raise AttributeError(name)

    def filter_linear(self) -> control.StateSpace:
        """The filter as a discrete python-control model: inputs the 12 measurements and the fins, outputs the 12 estimates."""
        import control

        nf = len(self.filter_x0)
        gains = np.array(self.filter_gains, float)
        gains[self.filter_layout.index("fin_limit")] = NO_LIMIT
        xf, y, u = ca.SX.sym("xf", nf), ca.SX.sym("y", len(STATE_NAMES)), ca.SX.sym("u", len(FIN_NAMES))
        x_hat, y_hat = self.filter(xf, y, gains)
        x_next = ca.vertcat(x_hat, u)  # the command of this sample is the filter's next prediction input
        J = ca.Function(
            "J",
            [xf, y, u],
            [
                ca.jacobian(x_next, xf),
                ca.jacobian(x_next, ca.vertcat(y, u)),
                ca.jacobian(y_hat, xf),
                ca.jacobian(y_hat, ca.vertcat(y, u)),
            ],
        )
        A, B, C, D = (np.array(m) for m in J(self.filter_x0, self.trim.x, self.filter_x0[-len(FIN_NAMES) :]))
        return control.ss(
            A,
            B,
            C,
            D,
            self.dt,
            inputs=[f"y_{s}" for s in STATE_NAMES] + [f"u_{f}" for f in FIN_NAMES],
            outputs=list(STATE_NAMES),
            name="kalman",
        )

    def linear(self) -> control.StateSpace:
        """Filter and autopilot interconnected: inputs the references and the 12 measurements, outputs the fins.

        The filter's output (estimates) feeds the autopilot; the autopilot's fins feed
        the filter's prediction of the next sample (through its state: no algebraic loop).
        """
        import control

        K = self.inner.linear()
        K = control.ss(
            K.A,
            K.B,
            K.C,
            K.D,
            self.dt,
            inputs=list(REFERENCE_NAMES) + [f"e_{s}" for s in STATE_NAMES],
            outputs=[f"k_{f}" for f in FIN_NAMES],
            name="inner",
        )
        E = self.filter_linear()
        E = control.ss(E.A, E.B, E.C, E.D, self.dt, inputs=E.input_labels, outputs=[f"e_{s}" for s in STATE_NAMES], name="kalman")
        connections = [[f"kalman.u_{f}", f"inner.k_{f}"] for f in FIN_NAMES]
        connections += [[f"inner.e_{s}", f"kalman.e_{s}"] for s in STATE_NAMES]
        inplist = [[f"inner.{r}"] for r in REFERENCE_NAMES] + [[f"kalman.y_{s}"] for s in STATE_NAMES]
        sys = control.interconnect(
            [K, E],
            connections=connections,
            inplist=inplist,
            outlist=[f"inner.k_{f}" for f in FIN_NAMES],
            inputs=list(REFERENCE_NAMES + STATE_NAMES),
            outputs=list(FIN_NAMES),
            name=f"{self.method}+kalman",
        )
        return control.ss(
            sys.A,
            sys.B,
            sys.C,
            sys.D,
            self.dt,
            inputs=list(REFERENCE_NAMES + STATE_NAMES),
            outputs=list(FIN_NAMES),
            name=sys.name,
        )
