"""Closed-loop simulation: the RK4 plant at its own step, a sampled autopilot with
zero-order hold, fin servos, sensor noise and a constant current.

One loop body (compiled once per autopilot structure, see
:mod:`remus_control.codegen`) advances one plant step::

    at a sample instant:  y = x + noise;  (xc, cmd) = autopilot(xc, y, ref, gains)
    every plant step:     fins' = servo(fins, cmd);  x' = RK4(x, fins + offset -> fins' + offset)

Linear autopilots (PID, LQR: casadi functions) run inside the compiled loop; an
autopilot without one (MPC) is stepped from Python once per sample, the plant
between samples still compiled.
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import numpy as np

from .actuators import Actuator, Environment, Sensors, fin_servo
from .arguments import number, vector
from .codegen import Loop
from .errors import SimulationError
from .model import NPARAM, model_parameters
from .simulate import THETA_LIMIT, Trajectory, _step_function, check_trajectory
from .vehicle import Vehicle

__all__ = ["simulate_closed_loop", "Reference"]


class Reference:
    """Depth and heading references as functions of time.

    Parameters
    ----------
    depth : float or callable
        z_ref (m, positive down), constant or ``f(t)``.
    heading : float or callable
        psi_ref (rad), constant or ``f(t)``.
    """

    def __init__(self, depth, heading=0.0):
        self.depth = depth
        self.heading = heading

    @staticmethod
    def _eval(v, t):
        return np.asarray(v(t), float) if callable(v) else np.full_like(t, float(v))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 2) array of [z_ref, psi_ref]."""
        return np.column_stack([self._eval(self.depth, t), self._eval(self.heading, t)])


def _body(ctrl: ca.Function | None, nc: int, ng: int) -> ca.Function:
    """Loop body of one plant step; ``ctrl=None``: the command comes in from outside."""
    nx = 12 + 2 + nc + 2
    s = ca.SX.sym("s", nx)
    seq = ca.SX.sym("seq", 1 + 2 + 12 + 2)  # sample flag, ref, noise, external command
    nfix = NPARAM + 3 + 1 + 2 + 5 + ng
    fixed = ca.SX.sym("fixed", nfix)
    x, fins, xc, cmd = s[:12], s[12:14], s[14 : 14 + nc], s[14 + nc :]
    flag, ref, noise, ext = seq[0], seq[1:3], seq[3:15], seq[15:17]
    p = fixed[:NPARAM]
    vc = fixed[NPARAM : NPARAM + 3]
    dt = fixed[NPARAM + 3]
    prop = fixed[NPARAM + 4 : NPARAM + 6]
    act = fixed[NPARAM + 6 : NPARAM + 11]
    gains = fixed[NPARAM + 11 :]
    if ctrl is not None:
        xc_new, cmd_new = ctrl(xc, x + noise, ref, gains)
        xc_next = ca.if_else(flag > 0.5, xc_new, xc)
        cmd_next = ca.if_else(flag > 0.5, cmd_new, cmd)
    else:
        xc_next, cmd_next = xc, ca.if_else(flag > 0.5, ext, cmd)
    fins_next = fin_servo(fins, cmd_next, act, dt)
    off = act[3:5]
    u0 = ca.vertcat(fins + off, prop)
    u1 = ca.vertcat(fins_next + off, prop)
    x_next = _step_function()(x, u0, u1, p, vc, dt)
    s_next = ca.vertcat(x_next, fins_next, xc_next, cmd_next)
    name = f"remus_cl_{ctrl.name() if ctrl is not None else 'external'}"
    return ca.Function(name, [s, seq, fixed], [s_next, ca.SX(0, 1)])


@cache
def _loop(ctrl: ca.Function | None, nc: int, ng: int) -> Loop:
    return Loop(_body(ctrl, nc, ng))


def prepare(autopilot) -> Loop:
    """Build (or load) the compiled closed loop of an autopilot now; forked workers then inherit it."""
    ctrl = autopilot.casadi_step
    return _loop(ctrl, autopilot.n_state if ctrl is not None else 0, len(autopilot.gains) if ctrl is not None else 0)


def simulate_closed_loop(
    vehicle: Vehicle,
    autopilot,
    x0,
    t_final: float,
    reference: Reference,
    *,
    dt: float = 0.01,
    actuator: Actuator | None = None,
    sensors: Sensors | None = None,
    environment: Environment | None = None,
    thrust: tuple | None = None,
    fins0=None,
    theta_limit: float = THETA_LIMIT,
) -> Trajectory:
    """Fly the nonlinear 6-DOF model under an autopilot.

    Parameters
    ----------
    vehicle : Vehicle
        The plant (may differ from the vehicle the autopilot was designed on).
    autopilot : Autopilot
        Any autopilot of :mod:`remus_control.autopilots` (``reset()`` is called).
    x0 : array_like, shape (12,)
        Initial state.
    t_final : float
        Duration (s).
    reference : Reference
        Depth and heading references.
    dt : float
        RK4 step of the plant (s); the autopilot's sample time must be a
        multiple of it.
    actuator : Actuator, optional
        Fin limits, rate limit, servo lag, misalignment; default: the vehicle's
        fin limit and rate limit.
    sensors : Sensors, optional
        Measurement noise.
    environment : Environment, optional
        Constant current.
    thrust : (X_prop, K_prop), optional
        Propeller; default the autopilot's trim thrust and the vehicle's torque.
    fins0 : array_like, shape (2,), optional
        Initial fin angles; default the autopilot's trim fins.

    Returns
    -------
    Trajectory
        With ``extra`` signals ``delta_s_cmd, delta_r_cmd, z_ref, psi_ref``.
    """
    x0 = vector(x0, "x0", (12,))
    t_final = number(t_final, "t_final", 0.0, 1e6, open_low=True)
    dt = number(dt, "dt", 0.0, 1.0, open_low=True)
    actuator = actuator or Actuator(limit=vehicle.delta_max, rate_limit=vehicle.delta_rate_max)
    sensors = sensors or Sensors()
    environment = environment or Environment()
    ratio = autopilot.dt / dt
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9:
        raise SimulationError(f"sample time {autopilot.dt} s is not a multiple of the plant step {dt} s")
    n_samples = int(math.ceil(t_final / autopilot.dt - 1e-9))
    n = n_samples * n_sub
    t = np.arange(n + 1) * dt
    autopilot.reset()
    trim = autopilot.trim
    X_prop, K_prop = vector(thrust, "thrust", (2,)) if thrust is not None else (trim.u[2], vehicle.K_prop)
    fins = np.asarray(trim.u[:2], float) if fins0 is None else vector(fins0, "fins0", (2,))
    refs = reference(t)
    noise = sensors.noise(n_samples)
    ctrl = autopilot.casadi_step
    loop = prepare(autopilot)
    fixed = np.concatenate(
        [
            model_parameters(vehicle),
            environment.vector(),
            [dt, X_prop, K_prop],
            actuator.vector(dt),
            autopilot.gains if ctrl is not None else [],
        ]
    )
    seq = np.zeros((n, 17))
    seq[::n_sub, 0] = 1.0
    seq[:, 1:3] = refs[:-1]
    seq[::n_sub, 3:15] = noise
    s0 = np.concatenate([x0, fins, autopilot.xc0 if ctrl is not None else [], fins])
    if ctrl is not None:
        S, _, done = loop.run(s0, seq, fixed)
    else:
        S = np.zeros((n, len(s0)))
        s = s0
        done = n
        for k in range(n_samples):
            a, b = k * n_sub, (k + 1) * n_sub
            y = s[:12] + noise[k]
            seq[a, 15:17] = autopilot.step(y, refs[a])
            S[a:b], _, d = loop.run(s, seq[a:b], fixed)
            if d < n_sub:
                done = a + d
                break
            s = S[b - 1]
    x = np.vstack([x0, S[:, :12]])
    fin_hist = np.vstack([fins, S[:, 12:14]])
    cmd_hist = np.vstack([S[0, -2:], S[:, -2:]]) if n else fin_hist
    if done < n:
        x[done + 2 :] = np.nan
    u = np.column_stack([fin_hist + actuator.offset, np.full(n + 1, X_prop), np.full(n + 1, K_prop)])
    extra = {
        "delta_s_cmd": cmd_hist[:, 0],
        "delta_r_cmd": cmd_hist[:, 1],
        "z_ref": refs[:, 0],
        "psi_ref": refs[:, 1],
        "delta_s_servo": fin_hist[:, 0],
        "delta_r_servo": fin_hist[:, 1],
    }
    check_trajectory(t, x, theta_limit)
    return Trajectory(t=t, x=x, u=u, vehicle=vehicle.name, extra=extra)
