"""What the nonlinear MPC is asked to do: its settings (SI, rad) and the design-file keys they come from."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .method import DEG, Param

__all__ = ["NMPCSettings", "NMPC_PARAMS"]


@dataclass(frozen=True)
class NMPCSettings:
    """What the nonlinear MPC is asked to do (SI, rad)."""

    horizon: int
    #: depth weights: z, w, q, theta, int_z
    Q_depth: tuple
    #: heading weights: psi, v, r, int_psi
    Q_heading: tuple
    #: fin weights (stern plane, rudder), rad^-2
    R: tuple
    #: fin-move weight, rad^-2
    S: float
    #: soft pitch limit about the trim pitch (rad) and the penalty of its slack
    theta_max: float
    soft_weight: float
    #: largest depth / heading error the prediction is given (m, rad): a long step flies at the limit
    error_max_z: float
    error_max_psi: float
    #: integrate only within these errors (m, rad)
    band_z: float
    band_psi: float
    fin_rate: float = math.inf
    #: samples per prediction interval (the horizon spans ``horizon * steps_per_interval`` samples)
    steps_per_interval: int = 1
    #: the state cost of the last node, times this (the tail beyond the horizon)
    terminal_weight: float = 1.0
    #: the last node's cost beyond its stage cost: "none", or "riccati" (the cost-to-go at the trim: nmpc_terminal)
    terminal_cost: str = "none"
    #: the QP solver of the real-time iteration: osqp or qrqp (sparse, from Python) or daqp (condensed, compiled)
    qp_solver: str = "osqp"
    #: fraction of the prediction's one-sample error in (w, q) and (v, r) taken into the disturbance estimate per
    #: sample (0: no estimate)
    disturbance_gain: tuple = (0.0, 0.0)
    #: the fin weights times (u / u_trim)^these (stern plane, rudder; u the measured surge speed): the fin's force
    #: grows with u^2, so fixed weights make the loop's crossover climb with speed (0: fixed weights)
    fin_weight_exponent: tuple = (0.0, 0.0)
    #: the prediction starts from the measured roll rate (False: from the trim's): fed back, it put the heading
    #: loop's crossover on the barely damped roll mode (4.9 rad/s; docs/nmpc.md)
    roll_rate_feedback: bool = True

    def estimate_gain(self, rate: str) -> float:
        """The ``disturbance_gain`` of the loop a disturbed rate belongs to (w, q: depth; v, r: heading)."""
        return self.disturbance_gain[0 if rate in ("w", "q") else 1]


NMPC_PARAMS = {
    "depth": (
        Param("horizon", "int", 2, 100, 20, doc="prediction horizon (steps of the sample time), both loops"),
        Param("Q", "list:5", 0.0, None, None, attr="Q_depth", doc="weights of z, w, q, theta, int_z"),
        Param("R", "float>", 0.0, None, None, attr="R_depth", doc="stern-plane weight (rad^-2)"),
        Param("S", "float", 0.0, None, 10.0, doc="fin-move weight, both fins (rad^-2)"),
        Param("theta_max_deg", "float", 1.0, 45.0, 20.0, DEG, "theta_max", "soft pitch limit about trim"),
        Param("soft_weight", "float", 0.0, None, 1e4, doc="penalty of the pitch slack"),
        Param("error_max_m", "float", 0.1, 1000.0, 2.0, attr="error_max_z", doc="depth error the prediction is given at most"),
        Param("integral_band_m", "float", 0.0, 100.0, 1.0, attr="band_z", doc="integrate only within this depth error"),
        Param("disturbance_gain", "float", 0.0, 1.0, 0.0, doc="share of the prediction's w, q error estimated per sample"),
        Param("fin_weight_exponent", "float", 0.0, 20.0, 0.0, doc="stern-plane weight times (u / trim speed)^this, u measured"),
        Param("terminal_weight", "float", 1.0, 1e4, 1.0, doc="state cost of the last node, times this"),
        Param(
            "terminal_cost",
            "str:none|riccati",
            None,
            None,
            "none",
            doc="the last node's cost-to-go: none, or riccati (the DARE of the prediction at the trim)",
        ),
        Param("steps_per_interval", "int", 1, 10, 1, doc="samples per prediction interval (a longer horizon, same size)"),
        Param(
            "qp_solver",
            "str:osqp|qrqp|daqp",
            None,
            None,
            "osqp",
            doc="QP of the real-time iteration: osqp/qrqp sparse, stepped from Python; daqp condensed, compiled",
        ),
    ),
    "heading": (
        Param("Q", "list:4", 0.0, None, None, attr="Q_heading", doc="weights of psi, v, r, int_psi"),
        Param("R", "float>", 0.0, None, None, attr="R_heading", doc="rudder weight (rad^-2)"),
        Param("error_max_deg", "float", 1.0, 180.0, 30.0, DEG, "error_max_psi", "heading error the prediction is given at most"),
        Param("integral_band_deg", "float", 0.0, 180.0, 5.0, DEG, "band_psi", "integrate only within this heading error"),
        Param("disturbance_gain", "float", 0.0, 1.0, 0.0, doc="share of the prediction's v, r error estimated per sample"),
        Param("fin_weight_exponent", "float", 0.0, 20.0, 0.0, doc="rudder weight times (u / trim speed)^this, u measured"),
        Param("roll_rate_feedback", "bool", None, None, True, doc="the prediction starts from the measured roll rate"),
    ),
}
