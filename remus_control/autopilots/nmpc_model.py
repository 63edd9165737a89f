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

__all__ = ["PREDICTED", "INTEGRALS", "REGULARISATION", "reduced_dynamics", "thrust_table"]

#: Levenberg-Marquardt weight added to the QP Hessian of the real-time iteration (per variable).
REGULARISATION = 1e-6

#: The prediction model's plant states (x and y do not enter the dynamics), then the two integrals.
PREDICTED = ("u", "v", "w", "p", "q", "r", "z", "phi", "theta", "psi")
INTEGRALS = ("int_z", "int_psi")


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
