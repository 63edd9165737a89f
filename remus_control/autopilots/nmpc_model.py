"""The nonlinear MPC's prediction model: the one casadi model reduced to the states it needs, and the thrust table.

Nothing in the dynamics depends on the north and east positions, so the prediction keeps
the ten states :data:`PREDICTED`; the propeller thrust is the trim thrust at the measured
speed, from :func:`thrust_table` (the surge loop is the thrust's).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import TrimError
from ..loops import FIN_NAMES
from ..model import INPUT_INDEX, STATE_INDEX, STATE_NAMES, model_parameters, symbolic

__all__ = [
    "PREDICTED",
    "INTEGRALS",
    "DISTURBED",
    "HELD",
    "disturbance_map",
    "REGULARISATION",
    "reduced_dynamics",
    "thrust_table",
    "piecewise_linear",
    "piecewise_linear_slope",
]

#: Levenberg-Marquardt weight added to the QP Hessian of the real-time iteration (per variable).
REGULARISATION = 1e-6

#: The prediction model's plant states (x and y do not enter the dynamics), then the two integrals.
PREDICTED = ("u", "v", "w", "p", "q", "r", "z", "phi", "theta", "psi")
INTEGRALS = ("int_z", "int_psi")
#: Constant accelerations the prediction adds to these rates (m/s^2, rad/s^2): the disturbance estimate
#: (offset-free action from the prediction's own one-sample error, not from the tracking error).
DISTURBED = ("w", "q", "v", "r")
#: What the controller carries between samples, in this order (the condensed iteration's guess follows it).
HELD = (
    INTEGRALS
    + ("last_delta_s", "last_delta_r")
    + tuple(f"d_{n}" for n in DISTURBED)
    + tuple(f"predicted_{n}" for n in PREDICTED)
    + ("started",)
)


def reduced_dynamics(vehicle) -> ca.Function:
    """``(x, fins, X_prop) -> xdot`` of the one model on the :data:`PREDICTED` states (x and y enter nothing:
    they are zero here), the propeller torque the vehicle's, no current."""
    f, p = symbolic()["f"], model_parameters(vehicle)
    x, u, thrust = ca.SX.sym("x", len(PREDICTED)), ca.SX.sym("fins", len(FIN_NAMES)), ca.SX.sym("X_prop")
    full = [0] * len(STATE_NAMES)
    for k, name in enumerate(PREDICTED):
        full[STATE_INDEX[name]] = x[k]
    d = f(ca.vertcat(*full), ca.vertcat(u[0], u[1], thrust, vehicle.K_prop), p, ca.DM.zeros(3))
    return ca.Function("reduced", [x, u, thrust], [ca.vertcat(*[d[STATE_INDEX[n]] for n in PREDICTED])])


def disturbance_map() -> np.ndarray:
    """``E`` (len(PREDICTED) x len(DISTURBED)): where the disturbance accelerations enter the predicted rates."""
    E = np.zeros((len(PREDICTED), len(DISTURBED)))
    for k, name in enumerate(DISTURBED):
        E[PREDICTED.index(name), k] = 1.0
    return E


def thrust_table(vehicle, trim_fn, speeds) -> tuple[np.ndarray, np.ndarray]:
    """Trim thrust (N) at each speed that trims (m/s): what the thrust loop holds at that speed."""
    us, xs = [], []
    for s in speeds:
        try:
            tp = trim_fn(vehicle, float(s))
        except TrimError:
            continue
        us.append(float(s))
        xs.append(float(tp.u[INPUT_INDEX["X_prop"]]))
    return np.array(us), np.array(xs)


def piecewise_linear(x, grid, values):
    """``numpy.interp(x, grid, values)`` as a casadi expression (clamped to the ends)."""
    grid, values = np.asarray(grid, float), np.asarray(values, float)
    out = float(values[0])
    for k in range(len(grid) - 1):
        width = float(grid[k + 1] - grid[k])
        slope = float(values[k + 1] - values[k]) / width
        out = out + slope * ca.fmin(ca.fmax(x - float(grid[k]), 0.0), width)
    return out


def piecewise_linear_slope(x: float, grid, values) -> float:
    """The slope of :func:`piecewise_linear` at ``x``: its segment's; at an inner grid point the mean of the two
    segments (what a central difference sees); at or beyond an end, the end segment's (the side the table covers)."""
    grid, values = np.asarray(grid, float), np.asarray(values, float)
    slopes = np.diff(values) / np.diff(grid)
    k = int(np.searchsorted(grid, x, side="right")) - 1
    k = min(max(k, 0), len(slopes) - 1)
    if 0 < k and abs(x - grid[k]) < 1e-12:
        return float(0.5 * (slopes[k - 1] + slopes[k]))
    return float(slopes[k])
