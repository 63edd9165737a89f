"""Fin actuator and environment models of the closed-loop simulation (sensors: :mod:`remus_control.sensors`).

The actuator is written symbolically (casadi) so that it runs inside the compiled
closed loop; :class:`Actuator` and :class:`Environment` hold the
numbers (SI units and radians).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .layout import Layout

__all__ = ["Actuator", "Environment", "fin_servo", "ACTUATOR", "NO_LIMIT"]

#: A limit that never acts (a rate limit of "none" inside compiled code; a relaxed saturation).
NO_LIMIT = 1e9
#: The numbers of the servo model inside the compiled loop (:meth:`Actuator.vector`).
ACTUATOR = Layout("limit", "rate", "lag", ("offset", 2))


@dataclass(frozen=True)
class Actuator:
    """Stern-plane and rudder servos.

    Attributes
    ----------
    limit : float
        Deflection limit (rad), applied to the command and to the fin.
    rate_limit : float
        Largest fin rate (rad/s); ``inf`` for none.
    time_constant : float
        First-order servo lag (s); 0 for an instantaneous servo.
    offset : tuple of float
        Constant misalignment of (stern plane, rudder) (rad): the water sees
        ``fin + offset`` (seed section 8: up to 5 deg).
    """

    limit: float = math.radians(13.6)
    rate_limit: float = math.inf
    time_constant: float = 0.0
    offset: tuple = (0.0, 0.0)

    def vector(self, dt: float) -> np.ndarray:
        """Numbers for the compiled loop at plant step ``dt``, laid out by :data:`ACTUATOR`.

        ``limit``, ``rate`` (:data:`NO_LIMIT` for none), ``lag`` (the factor
        ``1 - exp(-dt / tau)``, 1 without lag: the exact discretisation of the first-order
        servo over one plant step) and the two fins' ``offset``.
        """
        rate = self.rate_limit if math.isfinite(self.rate_limit) else NO_LIMIT
        alpha = 1.0 - math.exp(-dt / self.time_constant) if self.time_constant > 0 else 1.0
        return ACTUATOR.pack(limit=self.limit, rate=rate, lag=alpha, offset=self.offset)


@dataclass(frozen=True)
class Environment:
    """Constant ocean current, earth frame (north, east, down), m/s."""

    current: tuple = (0.0, 0.0, 0.0)

    def vector(self) -> np.ndarray:
        return np.asarray(self.current, float).reshape(3)


def fin_servo(fins, cmd, act, dt):
    """One plant step of the servo (symbolic): saturate, first-order lag, rate limit, saturate.

    ``act`` is :meth:`Actuator.vector` (laid out by :data:`ACTUATOR`); returns the fin angles after ``dt``.
    """
    a = ACTUATOR.split(act)
    limit, rate, alpha = a["limit"], a["rate"], a["lag"]
    target = ca.fmin(ca.fmax(cmd, -limit), limit)
    move = ca.fmin(ca.fmax(alpha * (target - fins), -rate * dt), rate * dt)
    return ca.fmin(ca.fmax(fins + move, -limit), limit)
