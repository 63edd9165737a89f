"""The package's exception hierarchy.

Every error the package raises on purpose derives from :class:`RemusControlError`,
so a user can catch them all with one ``except`` clause; the CLI maps them to one
line, ``remus-control: <what> (<where>): <why>``, and exit code 2.

Each error may carry ``where`` (the file, key, flag or argument at fault) apart from
``why`` (what is wrong and what is allowed); ``str(error)`` joins them as
``"<where>: <why>"``.
"""

from __future__ import annotations

__all__ = [
    "RemusControlError",
    "ParameterError",
    "ScenarioError",
    "DesignError",
    "ArgumentError",
    "UsageError",
    "OutputError",
    "SimulationError",
    "ExportError",
    "TrimError",
    "SolverError",
    "WorkerError",
    "RemusControlWarning",
    "NotEquilibriumWarning",
    "SlowFallbackWarning",
]


class RemusControlError(Exception):
    """Base class of every error raised by remus_control.

    Parameters
    ----------
    why : str
        What is wrong, and what would be allowed.
    where : str, optional
        The file (and key), command-line flag or argument at fault.
    """

    #: What kind of failure this is, as the CLI names it.
    what = "error"

    def __init__(self, why: str, *args, where: str | None = None):
        super().__init__(why, *args)
        self.why = str(why)
        self.where = where

    def __str__(self) -> str:
        return f"{self.where}: {self.why}" if self.where else self.why


class ParameterError(RemusControlError, ValueError):
    """A vehicle parameter file or override is invalid (names file and key)."""

    what = "bad vehicle parameters"


class ScenarioError(RemusControlError, ValueError):
    """An open-loop scenario file is invalid (names file and key)."""

    what = "bad scenario file"


class DesignError(RemusControlError, ValueError):
    """An autopilot design file is invalid, or the design cannot be built."""

    what = "bad design"


class ArgumentError(RemusControlError, ValueError):
    """A Python API argument has the wrong shape, type or value (names the argument)."""

    what = "bad argument"


class UsageError(RemusControlError, ValueError):
    """A command-line flag or argument is invalid (names the flag)."""

    what = "bad command line"


class OutputError(RemusControlError, OSError):
    """An output cannot be written, or writing it would replace or escape what it must not."""

    what = "cannot write output"


class ExportError(RemusControlError, RuntimeError):
    """A design cannot be exported as C, or its export does not match the Python autopilot."""

    what = "cannot export"


class SimulationError(RemusControlError, RuntimeError):
    """A simulation diverged (NaN/Inf) or approached the Euler singularity.

    Attributes
    ----------
    time : float
        Simulation time (s) of the first bad sample.
    state : numpy.ndarray
        The last finite state before the failure (12,).
    """

    what = "simulation failed"

    def __init__(self, message: str, time: float | None = None, state=None, *, where: str | None = None):
        super().__init__(message, where=where)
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
    detail : str
        What the trim would need, in a few words (``needs delta_s = -16.94 deg, limit +-13.6 deg``).
    """

    what = "no trim"

    def __init__(self, message: str, condition: str = "", closest=None, *, where: str | None = None, detail: str = ""):
        super().__init__(message, where=where)
        self.condition = condition
        self.closest = closest
        self.detail = detail or condition


class SolverError(RemusControlError, RuntimeError):
    """An optimisation solver (e.g. the MPC's QP) failed or was infeasible."""

    what = "solver failed"


class WorkerError(RemusControlError, RuntimeError):
    """A worker process ended while it had work (killed, or a crash): the pool was stopped, and what needed it failed.

    Attributes
    ----------
    exitcode : int or None
        The worker's exit status (``-N``: ended by signal ``N``), where known.
    """

    what = "a worker process was lost"

    def __init__(self, message: str, exitcode: int | None = None, *, where: str | None = None):
        super().__init__(message, where=where)
        self.exitcode = exitcode


class RemusControlWarning(UserWarning):
    """Base class of the package's warnings (the CLI prints each as one line)."""


class NotEquilibriumWarning(RemusControlWarning):
    """A model was linearised about a point that is not an equilibrium (the residual is given)."""


class SlowFallbackWarning(RemusControlWarning):
    """Compiled code is unavailable (no compiler, unusable cache): casadi's virtual machine runs instead."""


class ThreadedWorkersWarning(RemusControlWarning):
    """A cluster's workers run several threads, which fly one campaign chunk at a time: their other threads idle."""
