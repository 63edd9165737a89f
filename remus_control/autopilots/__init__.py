"""Depth and heading autopilots: one interface for PID, LQR and MPC.

Every autopilot is a discrete-time controller with a sample time ``dt``, an
internal state, ``reset()`` and ``step(y, ref) -> [delta_s, delta_r]`` (absolute
fin commands, rad) where ``y`` is the measured 12-state vector and ``ref`` is
``[z_ref, psi_ref]`` (m, rad). Linear autopilots carry a casadi function of the
same step, which runs inside the compiled closed loop, and all give a python-control
representation (``linear()``) for loop transfers and margins.
"""

from .base import Autopilot, Combined
from .lqr import LQRDepth, LQRHeading
from .mpc import MPCDepth, MPCHeading
from .pid import PIDDepth, PIDHeading, PresteroPD

__all__ = [
    "Autopilot",
    "Combined",
    "PIDDepth",
    "PIDHeading",
    "PresteroPD",
    "LQRDepth",
    "LQRHeading",
    "MPCDepth",
    "MPCHeading",
]
