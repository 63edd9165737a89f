"""The steady-state Kalman filter of a loop: its design (:func:`kalman_gains`) and its update (:func:`filter_function`).

Designed on the loop's decoupled model at a trim, zero-order held at the sample time
(:mod:`remus_control.autopilots.estimator` says what it estimates from which sensor and
puts it in front of an autopilot); the update is one casadi function whose numbers (the
matrices, the trim state and fins, the fin limit) are its inputs, so one compiled step serves
a filter at any speed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from ..layout import Layout
from ..linearize import decouple_loop, linearize
from ..loops import FIN_NAMES, LOOPS
from ..model import STATE_INDEX, STATE_NAMES
from ..sensors import GROUND_REFERENCED
from .base import wrap

__all__ = ["kalman_gains", "filter_function", "FIN_NOISE_DEG", "DEPTH_RATE_NOISE", "R_FLOOR"]

#: Default standard deviation of the fin-equivalent process disturbance (deg per sample).
FIN_NOISE_DEG = 1.0
#: Standard deviation of the depth rate the decoupled model leaves out (m/s): 0.25 m/s of speed x sin(12 deg).
DEPTH_RATE_NOISE = 0.05
#: Variance floor of a measurement nobody made noisy (an ideal sensor), rad^2 or m^2.
R_FLOOR = 1e-10


def kalman_gains(
    vehicle,
    trim,
    loop: str,
    dt: float,
    sensors,
    fin_noise: float,
    depth_rate_noise: float = DEPTH_RATE_NOISE,
    ground_referenced: tuple = GROUND_REFERENCED,
    depth_rate_bias: float = 0.0,
) -> dict:
    """One loop's filter (SI).

    Parameters
    ----------
    depth_rate_noise : float
        Standard deviation of the depth rate the model leaves out (m/s; depth loop).
    ground_referenced : tuple of str
        States whose sensor measures them over the ground: not measurements of the model's.
    depth_rate_bias : float
        Depth loop: standard deviation per sample of the random walk of a constant depth rate (m/s)
        estimated with the states; 0: not estimated.

    Returns
    -------
    dict
        ``Phi``, ``Gamma`` (the ZOH loop model, biases appended to its state), ``C`` (the measured
        rows of the loop states), the correction gain ``M`` (n + biases, n: zero columns for the
        states not measured), the a-priori covariance ``P``, ``R`` (of the measured rows), ``Q``,
        ``states``, ``measured`` and ``biases`` (their names).
    """
    import control

    spec = LOOPS[loop]
    model = decouple_loop(linearize(vehicle, trim), spec)
    d = control.c2d(model.sys, dt, method="zoh")
    Phi, Gamma = np.asarray(d.A), np.asarray(d.B)
    n = Phi.shape[0]
    measured = tuple(s for s in spec.states if s not in ground_referenced)
    C = np.eye(n)[[spec.states.index(s) for s in measured]]
    R = np.diag([max(sensors.std(s) ** 2 * max(1.0, sensors.period(s, dt) / dt), R_FLOOR) for s in measured])
    Q = Gamma @ Gamma.T * fin_noise**2 + 1e-9 * np.eye(n)
    if "z" in spec.states:
        Q[spec.states.index("z"), spec.states.index("z")] += (depth_rate_noise * dt) ** 2
    biases = ("depth_rate_bias",) if "z" in spec.states and depth_rate_bias > 0 else ()
    nb = len(biases)
    if nb:  # b' = b, a random walk; z' += b
        rate = dt * np.eye(n)[:, [spec.states.index("z")]]
        Phi = np.block([[Phi, rate], [np.zeros((1, n)), np.eye(1)]])
        Gamma = np.vstack([Gamma, np.zeros((1, Gamma.shape[1]))])
        Q = np.block([[Q, np.zeros((n, 1))], [np.zeros((1, n)), np.eye(1) * (depth_rate_bias * dt) ** 2]])
    Ca = np.hstack([C, np.zeros((C.shape[0], nb))])
    P = solve_discrete_are(Phi.T, Ca.T, Q, R)
    M = P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + R) @ C
    return {
        "Phi": Phi,
        "Gamma": Gamma,
        "C": C,
        "M": M,
        "P": P,
        "R": R,
        "Q": Q,
        "states": spec.states,
        "measured": measured,
        "biases": biases,
    }


def filter_function(states: tuple, n_bias: int = 0) -> ca.Function:
    """``(xf, y, gains) -> (xf_next_estimate, y_hat)``: one current-estimator update; ``xf = [x_hat, biases, u_prev]``."""
    ne, nu = len(states), len(FIN_NAMES)
    nx = ne + n_bias
    layout = Layout(("Phi", nx * nx), ("Gamma", nx * nu), ("M", nx * ne), ("x_trim", ne), ("u_trim", nu), "fin_limit")
    xf, y, g = ca.SX.sym("xf", nx + nu), ca.SX.sym("y", len(STATE_NAMES)), ca.SX.sym("gains", layout.size)
    k = layout.split(g)
    Phi, Gamma, M = ca.reshape(k["Phi"], nx, nx), ca.reshape(k["Gamma"], nx, nu), ca.reshape(k["M"], nx, ne)
    x_hat, u_prev = xf[:nx], xf[nx:]
    x_pred = Phi @ x_hat + Gamma @ (u_prev - k["u_trim"])
    meas = ca.vertcat(*[y[STATE_INDEX[s]] for s in states]) - k["x_trim"]
    innovation = meas - x_pred[:ne]
    innovation = ca.vertcat(*[wrap(innovation[i]) if s == "psi" else innovation[i] for i, s in enumerate(states)])
    x_new = x_pred + M @ innovation
    est = {s: x_new[i] + k["x_trim"][i] for i, s in enumerate(states)}
    y_hat = ca.vertcat(*[est.get(s, y[STATE_INDEX[s]]) for s in STATE_NAMES])
    return ca.Function(f"kalman_{'_'.join(states)}", [xf, y, g], [x_new, y_hat], ["xf", "y", "gains"], ["x_hat", "y_hat"])
