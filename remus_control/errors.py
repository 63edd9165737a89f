"""The package's exception hierarchy.

Every error the package raises on purpose derives from :class:`RemusControlError`,
so a user can catch them all with one ``except`` clause; the CLI maps them to a
one-line message and a non-zero exit code.
"""

from __future__ import annotations

__all__ = [
    "RemusControlError",
    "ParameterError",
    "ScenarioError",
    "DesignError",
    "SimulationError",
    "TrimError",
    "SolverError",
]


class RemusControlError(Exception):
    """Base class of every error raised by remus_control."""


class ParameterError(RemusControlError, ValueError):
    """A vehicle parameter file or override is invalid (names file and key)."""


class ScenarioError(RemusControlError, ValueError):
    """An open-loop scenario file is invalid (names file and key)."""


class DesignError(RemusControlError, ValueError):
    """An autopilot design file is invalid, or the design cannot be built."""


class SimulationError(RemusControlError, RuntimeError):
    """A simulation diverged (NaN/Inf) or approached the Euler singularity.

    Attributes
    ----------
    time : float
        Simulation time (s) of the first bad sample.
    state : numpy.ndarray
        The last finite state before the failure (12,).
    """

    def __init__(self, message: str, time: float | None = None, state=None):
        super().__init__(message)
        self.time = time
        self.state = state


class TrimError(RemusControlError, RuntimeError):
    """No trim exists for the requested condition.

    Attributes
    ----------
    condition : str
        Which condition failed (e.g. ``"delta_s beyond fin limit"``).
    closest : object
        The closest point found (a :class:`~remus_control.trim.TrimPoint`), or None.
    """

    def __init__(self, message: str, condition: str = "", closest=None):
        super().__init__(message)
        self.condition = condition
        self.closest = closest


class SolverError(RemusControlError, RuntimeError):
    """An optimisation solver (e.g. the MPC's QP) failed or was infeasible."""
