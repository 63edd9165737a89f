"""The autopilot interface and the combined (depth + heading) autopilot."""

from __future__ import annotations

import casadi as ca
import control
import numpy as np

from ..model import STATE_NAMES
from ..trim import TrimPoint

__all__ = ["Autopilot", "Combined", "wrap"]

REF_NAMES = ("z_ref", "psi_ref")
FIN_NAMES = ("delta_s", "delta_r")


def wrap(angle):
    """Angle wrapped to (-pi, pi] (casadi or numpy): a 350 -> 10 deg change is +20 deg."""
    if isinstance(angle, (ca.SX, ca.MX, ca.DM)):
        return ca.atan2(ca.sin(angle), ca.cos(angle))
    return np.arctan2(np.sin(angle), np.cos(angle))


def sat(x, lim):
    return ca.fmin(ca.fmax(x, -lim), lim)


class Autopilot:
    """Base class: a sampled controller ``(xc, y, ref) -> (xc', [delta_s, delta_r])``.

    Subclasses set ``loops``, ``dt`` (s), ``trim`` (the design's
    :class:`~remus_control.trim.TrimPoint`), ``gains`` (numbers of the casadi step),
    ``xc0`` (initial internal state) and ``casadi_step`` (a casadi Function
    ``(xc, y, ref, gains) -> (xc_next, cmd)``), or override :meth:`step` (MPC).

    Attributes
    ----------
    method : str
        ``pid``, ``lqr``, ``mpc``, ``prestero-pd`` or ``combined``.
    loops : tuple of str
        ``("depth",)``, ``("heading",)`` or both.
    """

    method = "base"
    loops: tuple = ()
    #: indices of ``gains`` that are saturation limits (relaxed by :meth:`linear`)
    limit_gains: tuple = ()
    casadi_step: ca.Function | None = None

    def __init__(self, trim: TrimPoint, dt: float, fin_limit: float):
        self.trim = trim
        self.dt = float(dt)
        self.fin_limit = float(fin_limit)
        self.xc = None

    @property
    def n_state(self) -> int:
        return len(self.xc0)

    def reset(self) -> None:
        """Back to the initial internal state (integrators, filters, warm starts)."""
        self.xc = np.array(self.xc0, float)

    def step(self, y, ref) -> np.ndarray:
        """One sample: measured state ``y`` (12,), reference ``[z_ref, psi_ref]`` -> fin commands (rad)."""
        if self.xc is None:
            self.reset()
        xc, cmd = self.casadi_step(self.xc, np.asarray(y, float), np.asarray(ref, float), self.gains)
        self.xc = np.array(xc).ravel()
        return np.array(cmd).ravel()

    def parameters(self) -> dict:
        """Gains and settings in the units of the design file (for reports)."""
        return {}

    def linear(self) -> control.StateSpace:
        """Discrete python-control model of the controller about the trim (unsaturated).

        Inputs ``z_ref psi_ref`` and the 12 measured states; outputs the fin
        deviations ``delta_s delta_r``. Computed as the exact Jacobian of the
        nonlinear step (saturations inactive), so it is the controller that runs.
        """
        f = self.casadi_step
        xc, y, r = ca.SX.sym("xc", self.n_state), ca.SX.sym("y", 12), ca.SX.sym("r", 2)
        gains = np.array(self.gains, float)
        gains[list(self.limit_gains)] = 1e9  # the small-signal law: every saturation inactive
        xn, u = f(xc, y, r, gains)
        J = ca.Function(
            "J",
            [xc, y, r],
            [ca.jacobian(xn, xc), ca.jacobian(xn, ca.vertcat(r, y)), ca.jacobian(u, xc), ca.jacobian(u, ca.vertcat(r, y))],
        )
        y0 = self.trim.x.copy()
        r0 = np.array([y0[8], y0[11]])
        A, B, C, D = (np.array(m) for m in J(getattr(self, "xc_lin", self.xc0), y0, r0))
        if self.n_state == 0:
            A, B, C = np.zeros((0, 0)), np.zeros((0, 14)), np.zeros((2, 0))
        return control.ss(
            A, B, C, D, self.dt, inputs=list(REF_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name=f"{self.method}"
        )


class Combined(Autopilot):
    """Depth and heading autopilots run together (each commands its own fin)."""

    method = "combined"
    loops = ("depth", "heading")

    def __init__(self, depth: Autopilot, heading: Autopilot):
        if abs(depth.dt - heading.dt) > 1e-12:
            raise ValueError("depth and heading autopilots must share a sample time")
        super().__init__(depth.trim, depth.dt, depth.fin_limit)
        self.depth, self.heading = depth, heading
        self.method = f"{depth.method}+{heading.method}"
        if depth.casadi_step is not None and heading.casadi_step is not None:
            nd, nh = depth.n_state, heading.n_state
            gd, gh = len(depth.gains), len(heading.gains)
            xc, y, r, g = ca.SX.sym("xc", nd + nh), ca.SX.sym("y", 12), ca.SX.sym("r", 2), ca.SX.sym("g", gd + gh)
            xd, ud = depth.casadi_step(xc[:nd], y, r, g[:gd])
            xh, uh = heading.casadi_step(xc[nd:], y, r, g[gd:])
            name = f"ap_{depth.casadi_step.name()}_{heading.casadi_step.name()}"
            self.casadi_step = ca.Function(name, [xc, y, r, g], [ca.vertcat(xd, xh), ca.vertcat(ud[0], uh[1])])
            self.gains = np.concatenate([depth.gains, heading.gains])
            self.xc0 = np.concatenate([depth.xc0, heading.xc0])
        else:
            self.casadi_step = None
            self.xc0 = np.zeros(0)
            self.gains = np.zeros(0)

    def reset(self) -> None:
        super().reset()
        self.depth.reset()
        self.heading.reset()

    def step(self, y, ref) -> np.ndarray:
        if self.casadi_step is not None:
            return super().step(y, ref)
        return np.array([self.depth.step(y, ref)[0], self.heading.step(y, ref)[1]])

    def parameters(self) -> dict:
        return {"depth": self.depth.parameters(), "heading": self.heading.parameters()}

    def linear(self) -> control.StateSpace:
        d, h = self.depth.linear(), self.heading.linear()
        A = np.block([[d.A, np.zeros((d.nstates, h.nstates))], [np.zeros((h.nstates, d.nstates)), h.A]])
        B = np.vstack([d.B, h.B])
        C = np.block([[d.C[:1], np.zeros((1, h.nstates))], [np.zeros((1, d.nstates)), h.C[1:]]])
        D = np.vstack([d.D[:1], h.D[1:]])
        return control.ss(A, B, C, D, self.dt, inputs=list(REF_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name="combined")
