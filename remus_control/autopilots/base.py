"""The autopilot interface and the combined (depth + heading) autopilot.

Every autopilot is a discrete-time controller with a sample time ``dt``, an internal
state, ``reset()`` and ``step(y, ref) -> cmd``: ``y`` the measured 12-state vector,
``ref`` the references ``[z_ref, psi_ref]`` (m, rad), ``cmd`` the absolute fin
commands ``[delta_s, delta_r]`` (rad). A linear autopilot carries a casadi Function
of the same step, ``(xc, y, ref, gains) -> (xc_next, cmd)`` with named ports, which
runs inside the compiled closed loop; its numbers are laid out by name in a
:class:`~remus_control.layout.Layout`. ``linear()`` gives the python-control model of
the controller that runs.
"""

from __future__ import annotations

import contextlib
import copy
import ctypes
import io
import os
import sys
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..actuators import NO_LIMIT
from ..errors import SolverError
from ..layout import Layout
from ..loops import FIN_NAMES, LOOPS, REFERENCE_NAMES
from ..model import STATE_INDEX, STATE_NAMES
from ..trim import TrimPoint

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = [
    "Autopilot",
    "Combined",
    "Wrapper",
    "wrap",
    "sat",
    "step_function",
    "on_measured_speed",
    "trim_fins",
    "quiet_c_stdout",
    "SAT_TOL",
    "NO_LIMIT",
]

#: A command counts as unsaturated when within this of its saturated value (rad, or the command's unit).
SAT_TOL = 1e-12


def _flush_c_stdio() -> None:
    """Flush the C library's stdio buffers (``fflush(NULL)``); nothing where there is no C library to ask."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):
        pass


@contextlib.contextmanager
def quiet_c_stdout(active: bool):
    """Silence what C code writes to file descriptor 1 inside the block, and what casadi passes on to ``sys.stdout``."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        with contextlib.redirect_stdout(io.StringIO()):  # casadi may route a plugin's printing through sys.stdout
            yield
    finally:
        _flush_c_stdio()  # what C buffered in the block goes to /dev/null, not to whatever fd 1 is when it is flushed
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


def wrap(angle):
    """Angle wrapped to (-pi, pi] (casadi or numpy): a 350 -> 10 deg change is +20 deg."""
    if isinstance(angle, (ca.SX, ca.MX, ca.DM)):
        return ca.atan2(ca.sin(angle), ca.cos(angle))
    return np.arctan2(np.sin(angle), np.cos(angle))


def sat(x, lim):
    """``x`` clipped to ``[-lim, lim]`` (casadi)."""
    return ca.fmin(ca.fmax(x, -lim), lim)


def step_function(name: str, xc, y, ref, gains, xc_next, cmd) -> ca.Function:
    """An autopilot step as a casadi Function with named ports ``(xc, y, ref, gains) -> (xc_next, cmd)``."""
    return ca.Function(name, [xc, y, ref, gains], [xc_next, cmd], ["xc", "y", "ref", "gains"], ["xc_next", "cmd"])


def trim_fins(trim) -> np.ndarray:
    """A trim's fins ``[delta_s, delta_r]`` (rad), in the loops' order."""
    return np.array([trim.u[LOOPS[name].fin_index] for name in LOOPS], float)


def on_measured_speed(y, grid, rows):
    """``rows`` (column i: the numbers at ``grid[i]``, m/s) interpolated piecewise-linearly on the measured surge
    speed ``y[u]``, clamped to the grid: what a gain schedule and a speed-following filter read at run time."""
    n = grid.numel() if hasattr(grid, "numel") else len(grid)
    u = ca.fmin(ca.fmax(y[STATE_INDEX["u"]], grid[0]), grid[n - 1])
    mixed = rows[:, 0]
    for i in range(n - 1):
        a = ca.fmin(ca.fmax((u - grid[i]) / (grid[i + 1] - grid[i]), 0), 1)
        mixed = mixed + a * (rows[:, i + 1] - rows[:, i])
    return mixed


def symbol_kind(*steps) -> type:
    """``ca.SX`` when every given step is a scalar-expression function, else ``ca.MX``.

    A step that calls a solver (the linear MPC's QP) is an MX function, and a wrapper
    around it must build its own step from MX symbols to call it.
    """
    return ca.MX if any(f is not None and not f.is_a("SXFunction") for f in steps) else ca.SX


def step_symbols(n_state: int, gains: Layout, kind: type = ca.SX):
    """Symbols of a step: controller state, measurement (by state name), references (by name), gains (by name)."""
    xc = kind.sym("xc", n_state)
    y = kind.sym("y", len(STATE_NAMES))
    ref = kind.sym("ref", len(REFERENCE_NAMES))
    g = kind.sym("gains", gains.size)
    return xc, y, ref, g


class Autopilot:
    """Base class: a sampled controller ``(xc, y, ref) -> (xc', cmd)``.

    Subclasses set ``loops``, ``dt`` (s), ``trim`` (the design's
    :class:`~remus_control.trim.TrimPoint`), ``gain_layout`` and ``gains`` (the
    numbers of the casadi step, packed by that layout), ``xc0`` (initial internal
    state) and ``casadi_step``, or override :meth:`step` (the nonlinear MPC).

    Attributes
    ----------
    method : str
        Name of the design method (``pid``, ``lqr``, ...; ``combined`` for both loops).
    loops : tuple of str
        ``("depth",)``, ``("heading",)`` or both.
    limits : tuple of str
        Names of the gains that are saturation limits (relaxed by :meth:`linear`).
    settings : dict
        The method's SI settings (parameters) it was built from.
    """

    method = "base"
    loops: tuple = ()
    limits: tuple = ()
    gain_layout: Layout = Layout()
    casadi_step: ca.Function | None = None
    #: The method's parameter declarations (set by the method's builder; reports read them).
    declared: tuple = ()

    def __init__(self, trim: TrimPoint, dt: float, fin_limit: float):
        self.trim = trim
        self.dt = float(dt)
        self.fin_limit = float(fin_limit)
        self.xc = None
        self.settings: dict = {}

    def stepped_from_python(self) -> None:
        """No compiled step (a part is the nonlinear MPC): ``step`` runs from Python, the closed loop calls it each sample."""
        self.casadi_step = None
        self.xc0 = np.zeros(0)
        self.gains = np.zeros(0)

    @property
    def n_state(self) -> int:
        return len(self.xc0)

    def reset(self) -> None:
        """Back to the initial internal state (integrators, filters, warm starts)."""
        self.xc = np.array(self.xc0, float)

    def step(self, y, ref) -> np.ndarray:
        """One sample: measured state ``y`` (12,), references ``[z_ref, psi_ref]`` -> fin commands (rad)."""
        if self.xc is None:
            self.reset()
        try:
            xc, cmd = self.casadi_step(self.xc, np.asarray(y, float), np.asarray(ref, float), self.gains)
        except RuntimeError as exc:  # a solver inside the step (linear MPC's QP) failed
            lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
            raise SolverError(f"{self.method} step failed: {lines[-1] if lines else exc}") from None
        self.xc = np.array(xc).ravel()
        return np.array(cmd).ravel()

    def parameters(self) -> dict:
        """Gains and settings in the units of the design file (for reports): the declared parameters and any extras."""
        out = {p.key: p.from_si(self.settings[p.name]) for p in self.declared if p.name in self.settings}
        out.update(self.extra_parameters())
        return out

    def extra_parameters(self) -> dict:
        """What a method computes beyond its file parameters (e.g. the LQR gain), for reports."""
        return {}

    def frozen(self, speed: float | None) -> Autopilot:
        """The law as it stands at ``speed`` (m/s; None: the design speed), for analysis on that speed's plant.

        Itself, unless a part adapts to the speed it flies at: a gain schedule
        (:class:`~remus_control.autopilots.schedule.Scheduled`), or the nonlinear MPC, whose
        prediction is the nonlinear model (its law linearised at that speed's trim). A wrapper
        (Kalman filter, reference model) keeps its own numbers around the adapted part.
        """
        inner = self.__dict__.get("inner")
        if speed is None or not isinstance(inner, Autopilot):
            return self
        adapted = inner.frozen(speed)
        if adapted is inner:
            return self
        out = copy.copy(self)
        out.inner = adapted
        return out

    @property
    def linearisation_state(self) -> np.ndarray:
        """The controller state the small-signal law is taken at (default: the initial state)."""
        return self.xc0

    def linear(self) -> control.StateSpace:
        """Discrete python-control model of the controller about the trim (unsaturated).

        Inputs ``z_ref psi_ref`` and the 12 measured states; outputs the fin
        deviations ``delta_s delta_r``. Computed as the exact Jacobian of the
        nonlinear step (saturations inactive), so it is the controller that runs.
        """
        import control

        f = self.casadi_step
        xc, y, r = ca.SX.sym("xc", self.n_state), ca.SX.sym("y", len(STATE_NAMES)), ca.SX.sym("ref", len(REFERENCE_NAMES))
        gains = np.array(self.gains, float)
        gains[self.gain_layout.indices(self.limits)] = NO_LIMIT  # the small-signal law: every saturation inactive
        xn, u = f(xc, y, r, gains)
        J = ca.Function(
            "J",
            [xc, y, r],
            [ca.jacobian(xn, xc), ca.jacobian(xn, ca.vertcat(r, y)), ca.jacobian(u, xc), ca.jacobian(u, ca.vertcat(r, y))],
        )
        y0 = self.trim.x.copy()
        r0 = np.array([y0[LOOPS[name].tracked_index] for name in LOOPS])  # references equal to the trim's outputs
        A, B, C, D = (np.array(m) for m in J(self.linearisation_state, y0, r0))
        if self.n_state == 0:
            n_in = len(REFERENCE_NAMES) + len(STATE_NAMES)
            A, B, C = np.zeros((0, 0)), np.zeros((0, n_in)), np.zeros((len(FIN_NAMES), 0))
        return control.ss(
            A, B, C, D, self.dt, inputs=list(REFERENCE_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name=f"{self.method}"
        )

    def trim_command(self) -> np.ndarray:
        """The trim fins ``[delta_s, delta_r]`` (rad): what a loop that is not commanded holds."""
        return trim_fins(self.trim)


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
        k_h = LOOPS["heading"].fin_index
        if depth.casadi_step is not None and heading.casadi_step is not None:
            nd, nh = depth.n_state, heading.n_state
            self.gain_layout = Layout(("depth", len(depth.gains)), ("heading", len(heading.gains)))
            xc, y, ref, g = step_symbols(nd + nh, self.gain_layout, symbol_kind(depth.casadi_step, heading.casadi_step))
            gs = self.gain_layout.split(g)
            xd, ud = depth.casadi_step(xc[:nd], y, ref, gs["depth"])
            xh, uh = heading.casadi_step(xc[nd:], y, ref, gs["heading"])
            cmd = ca.vertcat(*[uh[k] if k == k_h else ud[k] for k in range(len(FIN_NAMES))])
            name = f"ap_{depth.casadi_step.name()}_{heading.casadi_step.name()}"
            self.casadi_step = step_function(name, xc, y, ref, g, ca.vertcat(xd, xh), cmd)
            self.gains = self.gain_layout.pack(depth=depth.gains, heading=heading.gains)
            self.xc0 = np.concatenate([depth.xc0, heading.xc0])
        else:
            self.stepped_from_python()

    def reset(self) -> None:
        super().reset()
        self.depth.reset()
        self.heading.reset()

    def step(self, y, ref) -> np.ndarray:
        if self.casadi_step is not None:
            return super().step(y, ref)
        cmd = self.depth.step(y, ref)
        cmd[LOOPS["heading"].fin_index] = self.heading.step(y, ref)[LOOPS["heading"].fin_index]
        return cmd

    def parameters(self) -> dict:
        return {"depth": self.depth.parameters(), "heading": self.heading.parameters()}

    def linear(self) -> control.StateSpace:
        import control

        d, h = self.depth.linear(), self.heading.linear()
        k_d, k_h = LOOPS["depth"].fin_index, LOOPS["heading"].fin_index
        A = np.block([[d.A, np.zeros((d.nstates, h.nstates))], [np.zeros((h.nstates, d.nstates)), h.A]])
        B = np.vstack([d.B, h.B])
        C = np.zeros((len(FIN_NAMES), d.nstates + h.nstates))
        D = np.zeros((len(FIN_NAMES), d.ninputs))
        C[k_d, : d.nstates], D[k_d] = d.C[k_d], d.D[k_d]
        C[k_h, d.nstates :], D[k_h] = h.C[k_h], h.D[k_h]
        return control.ss(
            A, B, C, D, self.dt, inputs=list(REFERENCE_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name="combined"
        )


class Wrapper(Autopilot):
    """An autopilot in front of another, ``inner`` (a Kalman filter, a reference model): its own numbers, and a
    ``_compose()`` that builds its step around ``inner``'s."""

    inner: Autopilot

    def _compose(self) -> None:
        raise NotImplementedError

    def rewrap(self, inner: Autopilot) -> Wrapper:
        """This wrapper (its own numbers and trim) in front of another ``inner`` (a gain schedule's: one law shared)."""
        out = copy.copy(self)
        out.inner, out.limits = inner, inner.limits
        out._compose()
        return out
