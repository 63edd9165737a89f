"""Fixed-step RK4 simulation (seed eqs. 10-12) and the :class:`Trajectory` it returns.

The scheme, with the typo of the printed eq. (10) corrected::

    k1 = f(x_n, u_n)
    k2 = f(x_n + dt/2 k1, u_{n+1/2})      u_{n+1/2} = (u_n + u_{n+1}) / 2   (eq. 11)
    k3 = f(x_n + dt/2 k2, u_{n+1/2})
    k4 = f(x_n + dt k3,   u_{n+1})
    x_{n+1} = x_n + dt/6 (k1 + 2 k2 + 2 k3 + k4)                            (eq. 12)

The whole trajectory runs in compiled code: the step is generated as C by casadi,
compiled once (see :mod:`remus_control.codegen`) and iterated by casadi's
``mapaccum``; no Python runs per step.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import casadi as ca
import numpy as np

from .arguments import file_path, instance, vector
from .codegen import Loop
from .errors import ArgumentError, SimulationError
from .layout import Layout
from .model import INPUT_NAMES, NPARAM, STATE_INDEX, STATE_NAMES, model_parameters, symbolic
from .vehicle import Vehicle

__all__ = ["rk4_step", "rk4_step_function", "open_loop", "simulate", "Trajectory", "check_trajectory", "THETA_LIMIT"]

#: Pitch beyond which a run is stopped (rad): the zyx Euler angles are singular at 90 deg.
THETA_LIMIT = math.radians(85.0)
_ANGLES = ("p", "q", "r", "phi", "theta", "psi")


def rk4_step(f, x, u0, u1, dt, *args):
    """One RK4 step of seed eqs. (10)-(12) for any (symbolic or numeric) ``f(x, u, *args)``."""
    uh = 0.5 * (u0 + u1)
    k1 = f(x, u0, *args)
    k2 = f(x + 0.5 * dt * k1, uh, *args)
    k3 = f(x + 0.5 * dt * k2, uh, *args)
    k4 = f(x + dt * k3, u1, *args)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@cache
def rk4_step_function() -> ca.Function:
    """The RK4 step of the one model: ``(x, u0, u1, p, vc, dt) -> x_next`` (named ports)."""
    f = symbolic()["f"]
    nx, nu = len(STATE_NAMES), len(INPUT_NAMES)
    x, u0, u1 = ca.SX.sym("x", nx), ca.SX.sym("u0", nu), ca.SX.sym("u1", nu)
    p, vc, dt = ca.SX.sym("p", NPARAM), ca.SX.sym("vc", 3), ca.SX.sym("dt")
    xn = ca.cse(rk4_step(f, x, u0, u1, dt, p, vc))
    return ca.Function("remus_rk4_step", [x, u0, u1, p, vc, dt], [xn], ["x", "u0", "u1", "p", "vc", "dt"], ["x_next"])


#: Per-step inputs of an open-loop run, and what stays fixed.
OPEN_SEQ = Layout(("u0", len(INPUT_NAMES)), ("u1", len(INPUT_NAMES)))
OPEN_FIXED = Layout(("p", NPARAM), ("current", 3), "dt")


@cache
def open_loop() -> Loop:
    """The compiled open-loop run (a :class:`~remus_control.codegen.Loop`).

    State x, per-step inputs ``[u_n; u_{n+1}]``, fixed ``[p; vc; dt]``.
    """
    x, seq, fixed = ca.SX.sym("x", len(STATE_NAMES)), ca.SX.sym("seq", OPEN_SEQ.size), ca.SX.sym("fixed", OPEN_FIXED.size)
    q, f = OPEN_SEQ.split(seq), OPEN_FIXED.split(fixed)
    xn = rk4_step_function()(x, q["u0"], q["u1"], f["p"], f["current"], f["dt"])
    return Loop(ca.Function("remus_open_loop", [x, seq, fixed], [xn, ca.SX(0, 1)], ["x", "seq", "fixed"], ["x_next", "y"]))


def check_trajectory(t: np.ndarray, x: np.ndarray, theta_limit: float = THETA_LIMIT) -> None:
    """Raise :class:`SimulationError` at the first non-finite sample or |theta| > limit.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
    x : numpy.ndarray, shape (n, 12)
    """
    if np.isfinite(x).all() and np.abs(x[:, STATE_INDEX["theta"]]).max(initial=0.0) <= theta_limit:
        return  # the common case in one pass each; the search below only when something is wrong
    bad_nan = ~np.all(np.isfinite(x), axis=1)
    bad_theta = np.zeros(len(t), bool)
    finite = ~bad_nan
    bad_theta[finite] = np.abs(x[finite, STATE_INDEX["theta"]]) > theta_limit
    bad = bad_nan | bad_theta
    if not bad.any():
        return
    k = int(np.argmax(bad))
    last = x[max(k - 1, 0)]
    state = ", ".join(f"{n}={v:.4g}" for n, v in zip(STATE_NAMES, last))
    if bad_nan[k]:
        why = "the state became NaN/Inf"
    else:
        why = (
            f"pitch reached {math.degrees(x[k, STATE_INDEX['theta']]):.1f} deg, beyond "
            f"{math.degrees(theta_limit):.0f} deg (Euler-angle singularity at 90 deg)"
        )
    raise SimulationError(
        f"simulation diverged at t = {t[k]:.3f} s: {why}; last good state (t = {t[max(k - 1, 0)]:.3f} s): {state}",
        time=float(t[k]),
        state=last.copy(),
    )


def _time_step(t: np.ndarray) -> float:
    t = vector(t, "t", (-1,))
    if len(t) < 2:
        raise ArgumentError("must hold at least two times", where="t")
    d = np.diff(t)
    dt = float(d.mean())
    if dt <= 0 or np.max(np.abs(d - dt)) > 1e-9 * max(1.0, abs(t[-1])):
        raise ArgumentError("must be equally spaced and increasing", where="t")
    return dt


def simulate(vehicle: Vehicle, x0, t, u, current=None, theta_limit: float = THETA_LIMIT) -> Trajectory:
    """Simulate the nonlinear model open loop with fixed-step RK4.

    Parameters
    ----------
    vehicle : Vehicle
    x0 : array_like, shape (12,)
        Initial state ``[u v w p q r x y z phi theta psi]`` (SI, rad).
    t : array_like, shape (n,)
        Equally spaced times (s); the RK4 step is their spacing.
    u : array_like, shape (n, 4) or (4,)
        Inputs ``[delta_s delta_r X_prop K_prop]`` at those times (rad, N, N m);
        a single row is held constant.
    current : array_like, shape (3,), optional
        Constant current, earth frame (m/s).
    theta_limit : float
        Pitch (rad) at which the run stops with :class:`SimulationError`.

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        NaN/Inf or |theta| beyond ``theta_limit``; the message gives time and state.
    ArgumentError
        An argument of the wrong shape, or not finite.
    """
    instance(vehicle, Vehicle, "vehicle", "rc.load_vehicle()")
    dt = _time_step(t)
    t = np.asarray(t, dtype=float)
    n = len(t)
    u = np.asarray(u, dtype=float) if not isinstance(u, (str, bytes)) else u
    u = vector(u, "u", (4,)) if np.ndim(u) == 1 else vector(u, "u", (n, 4))
    if u.ndim == 1:
        u = np.tile(u, (n, 1))
    x0 = vector(x0, "x0", (12,))
    vc = np.zeros(3) if current is None else vector(current, "current", (3,))
    fixed = OPEN_FIXED.pack(p=model_parameters(vehicle), current=vc, dt=dt)
    X, _, done = open_loop().run(x0, np.hstack([u[:-1], u[1:]]), fixed)
    x = np.vstack([x0, X])
    if done < n - 1:
        x[done + 2 :] = np.nan  # the loop stopped at the first non-finite state
    check_trajectory(t, x, theta_limit)
    return Trajectory(t=t, x=x, u=u, vehicle=vehicle.name)


@dataclass
class Trajectory:
    """A simulated run: times, states and inputs, with named access.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Time (s).
    x : numpy.ndarray, shape (n, 12)
        States ``u v w p q r x y z phi theta psi`` (SI, rad).
    u : numpy.ndarray, shape (n, 4)
        Inputs applied to the plant ``delta_s delta_r X_prop K_prop``.
    vehicle : str
        Name of the parameter set.
    extra : dict[str, numpy.ndarray]
        Further signals of a closed-loop run (``delta_s_cmd``, ``delta_r_cmd``,
        ``z_ref``, ``psi_ref``, ...), each shape (n,).

    Examples
    --------
    >>> traj.theta            # rad          # doctest: +SKIP
    >>> traj.deg("theta")     # degrees      # doctest: +SKIP
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    vehicle: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """All signals by name: states, inputs, extras."""
        out = {n: self.x[:, i] for i, n in enumerate(STATE_NAMES)}
        out.update({n: self.u[:, i] for i, n in enumerate(INPUT_NAMES)})
        out.update(self.extra)
        return out

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_") or name in ("t", "x", "u", "vehicle", "extra"):
            raise AttributeError(name)
        sig = self.signals
        if name in sig:
            return sig[name]
        raise AttributeError(f"Trajectory has no signal {name!r}")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def deg(self, name: str) -> np.ndarray:
        """A signal in degrees (or deg/s for rates)."""
        signals = self.signals
        if name not in signals:
            raise ArgumentError(f"no signal {name!r} (signals: {', '.join(signals)})", where="name")
        return np.degrees(signals[name])

    def __len__(self) -> int:
        return len(self.t)

    def csv_text(self) -> str:
        """Every signal as CSV text (SI units and radians; the header names them)."""
        names = list(self.signals)
        cols = [self.t] + [self.signals[n] for n in names]
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        w.writerow(["t"] + names)
        for row in np.column_stack(cols):
            w.writerow([f"{v:.10g}" for v in row])
        return buf.getvalue()

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`csv_text` to ``path``, atomically."""
        from .fileio import atomic_write

        text = self.csv_text()
        return atomic_write(file_path(path, "path"), lambda fh: fh.write(text), mode="w")

    def plot(self, fig=None):
        """Matplotlib figure of depth, attitude, rates and fins (degrees)."""
        import matplotlib.pyplot as plt

        fig = fig or plt.figure(figsize=(10, 8))
        axs = fig.subplots(2, 2, sharex=True)
        sig = self.signals
        axs[0, 0].plot(self.t, sig["z"], label="z")
        if "z_ref" in sig:
            axs[0, 0].plot(self.t, sig["z_ref"], "--", label="z_ref")
        axs[0, 0].invert_yaxis()
        axs[0, 0].set_ylabel("depth z (m, down)")
        for n in ("phi", "theta", "psi"):
            axs[0, 1].plot(self.t, self.deg(n), label=n)
        if "psi_ref" in sig:
            axs[0, 1].plot(self.t, self.deg("psi_ref"), "--", label="psi_ref")
        axs[0, 1].set_ylabel("attitude (deg)")
        for n in ("p", "q", "r"):
            axs[1, 0].plot(self.t, self.deg(n), label=n)
        axs[1, 0].set_ylabel("body rates (deg/s)")
        for n in ("delta_s", "delta_r"):
            axs[1, 1].plot(self.t, self.deg(n), label=n)
            if f"{n}_cmd" in sig:
                axs[1, 1].plot(self.t, self.deg(f"{n}_cmd"), ":", label=f"{n} command")
        axs[1, 1].set_ylabel("fin angle (deg)")
        for ax in axs.flat:
            ax.grid(True)
            ax.legend(loc="best", fontsize="small")
        for ax in axs[1]:
            ax.set_xlabel("time (s)")
        fig.suptitle(f"REMUS {self.vehicle}")
        fig.tight_layout()
        return fig
