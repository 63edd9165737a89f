"""Depth and heading autopilots: one interface, and the registry of design methods.

Every autopilot is a discrete-time controller with a sample time ``dt``, an
internal state, ``reset()`` and ``step(y, ref) -> [delta_s, delta_r]`` (absolute
fin commands, rad) where ``y`` is the measured 12-state vector and ``ref`` is
``[z_ref, psi_ref]`` (m, rad). Linear autopilots carry a casadi function of the
same step, which runs inside the compiled closed loop, and all give a python-control
representation (``linear()``) for loop transfers and margins.

:data:`METHODS` maps a design file's ``method`` to its :class:`Method` class. A new
method is one module, one line here and one design file (``docs/adding-a-method.md``).
"""

from .base import Autopilot, Combined
from .hinf import HinfMethod
from .lqr import LQRAutopilot, LQRMethod
from .lti import LTIAutopilot
from .method import DesignSetup, Method, Param
from .mpc import LinearMPC, MPCAutopilot, MPCMethod, MPCSettings
from .nmpc import NMPCAutopilot, NMPCMethod, NMPCSettings
from .pid import PIDDepth, PIDHeading, PIDMethod, PresteroPD, PresteroPDMethod

#: Design method name -> its class (the registry; ``designs`` reads its schema from here).
METHODS: dict[str, type[Method]] = {
    "pid": PIDMethod,
    "lqr": LQRMethod,
    "mpc": MPCMethod,
    "prestero-pd": PresteroPDMethod,
    "hinf": HinfMethod,
    "nmpc": NMPCMethod,
}

__all__ = [
    "METHODS",
    "Method",
    "Param",
    "DesignSetup",
    "Autopilot",
    "Combined",
    "PIDDepth",
    "PIDHeading",
    "PresteroPD",
    "LQRAutopilot",
    "MPCAutopilot",
    "MPCSettings",
    "LinearMPC",
    "LTIAutopilot",
    "NMPCAutopilot",
    "NMPCSettings",
]
