"""Exact linearisation at a trim point and decoupling into the loops' models.

The Jacobians come from casadi's algorithmic differentiation of the one model
(:mod:`remus_control.model`), not from finite differences. A linear model travels
with the trim point it was taken at, as a :class:`LinearModel`. python-control (about
1.5 s to import, with the ``scipy.signal`` and ``matplotlib.pyplot`` it pulls) is imported
where a model is made; :func:`linear_matrices`, :func:`loop_matrices` and :func:`submatrices` need only casadi
and numpy (``remus-control sweep`` and ``linearize`` stay light).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .arguments import instance
from .errors import NotEquilibriumWarning
from .loops import LOOPS, LoopSpec, loop_spec
from .model import INPUT_NAMES, STATE_INDEX, STATE_NAMES, model_parameters, state_derivative, symbolic
from .trim import TrimPoint
from .vehicle import Vehicle

if TYPE_CHECKING:
    import control

__all__ = [
    "LinearModel",
    "MODEL_NAMES",
    "linearize",
    "linear_matrices",
    "loop_matrices",
    "submatrices",
    "decouple",
    "decouple_loop",
    "subsystem",
    "jacobians",
    "equilibrium_residual",
]

#: The name of each loop's decoupled model (the pitch/depth model, the yaw model).
MODEL_NAMES = {"depth": "pitch", "heading": "yaw"}

#: Largest residual (SI) of the trim derivatives at which a point counts as an equilibrium.
EQUILIBRIUM_TOL = 1e-6


@dataclass(frozen=True)
class LinearModel:
    """A linear model and the trim point it describes deviations from.

    Attributes
    ----------
    sys : control.StateSpace
        The python-control system (named states, inputs, outputs).
    trim : TrimPoint
        The operating point: ``x = trim.x + dx``, ``u = trim.u + du`` (for the states
        and inputs the system has).

    Attributes of the system (``A``, ``B``, ``state_labels`` ...) read through; pass
    ``.sys`` to python-control functions.
    """

    sys: control.StateSpace
    trim: TrimPoint

    def __getattr__(self, name: str):
        if name.startswith("__") or name in ("sys", "trim"):
            raise AttributeError(name)
        return getattr(self.sys, name)

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (1/s)."""
        return np.linalg.eigvals(self.sys.A)


@cache
def _jacobians() -> ca.Function:
    S = symbolic()
    return ca.Function(
        "remus_jac",
        [S["x"], S["u"], S["p"], S["vc"]],
        [ca.jacobian(S["xdot"], S["x"]), ca.jacobian(S["xdot"], S["u"])],
        ["x", "u", "p", "vc"],
        ["A", "B"],
    )


def jacobians(vehicle: Vehicle, x, u, current=None) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``(df/dx, df/du)`` of the model at any state and input."""
    vc = np.zeros(3) if current is None else np.asarray(current, float)
    A, B = _jacobians()(np.asarray(x, float), np.asarray(u, float), model_parameters(vehicle), vc)
    return np.array(A), np.array(B)


def equilibrium_residual(vehicle: Vehicle, trim_point: TrimPoint) -> float:
    """Norm of the derivatives that must take their trim values.

    The body accelerations, z' - depth rate, phi', theta' and psi' - yaw rate (SI).
    """
    xd = state_derivative(vehicle, trim_point.x, trim_point.u)
    i = STATE_INDEX
    r = np.concatenate(
        [xd[:6], [xd[i["z"]] - trim_point.depth_rate, xd[i["phi"]], xd[i["theta"]], xd[i["psi"]] - trim_point.yaw_rate]]
    )
    return float(np.linalg.norm(r))


def linear_matrices(vehicle: Vehicle, trim_point: TrimPoint, stacklevel: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of :func:`linearize`'s model as arrays: 12 x 12 and 12 x 4, SI units and radians.

    The same numbers as ``linearize(vehicle, trim_point).sys.A`` and ``.B``, without
    python-control. Warns as :func:`linearize` does; ``stacklevel`` 1 points the warning at the
    line that called this function, 2 at that line's caller (what :func:`linearize` passes).
    """
    res = equilibrium_residual(vehicle, trim_point)
    if res > EQUILIBRIUM_TOL:
        warnings.warn(
            f"linearising {vehicle.name} about a point that is not its equilibrium (residual {res:.3g} > "
            f"{EQUILIBRIUM_TOL:g}); trim this vehicle first",
            NotEquilibriumWarning,
            stacklevel=stacklevel + 1,
        )
    return jacobians(vehicle, trim_point.x, trim_point.u)


def submatrices(A, B, state_names, input_names, states, inputs, name: str = "model") -> tuple[np.ndarray, np.ndarray]:
    """``A`` and ``B`` restricted to ``states`` and ``inputs``, picked by name from ``state_names`` and ``input_names``.

    Raises
    ------
    KeyError
        A state or input that is not among the names (the message starts with ``name``).
    """
    names, ins = list(state_names), list(input_names)
    if any(s not in names for s in states) or any(i not in ins for i in inputs):
        raise KeyError(f"{name}: unknown state or input among {list(states)} / {list(inputs)}")
    idx = [names.index(s) for s in states]
    jdx = [ins.index(i) for i in inputs]
    return np.asarray(A, float)[np.ix_(idx, idx)], np.asarray(B, float)[np.ix_(idx, jdx)]


def loop_matrices(A: np.ndarray, B: np.ndarray, loop: str | LoopSpec) -> tuple[np.ndarray, np.ndarray]:
    """One loop's decoupled ``(A, B)`` (its states, in its order, and its fin) from the full 12-state model's.

    The matrices of ``decouple_loop(model, loop)``, bit for bit, without python-control.
    """
    spec = loop_spec(loop)
    return submatrices(A, B, STATE_NAMES, INPUT_NAMES, spec.states, [spec.fin], MODEL_NAMES[spec.name])


def linearize(vehicle: Vehicle, trim_point: TrimPoint) -> LinearModel:
    """Full 12-state, 4-input linear model about a trim point.

    Deviation variables: ``dx' = A dx + B du`` with ``x = trim.x + dx`` and
    ``u = trim.u + du``; the outputs are the 12 states (C = I, D = 0). Signals are
    named ``u v w p q r x y z phi theta psi`` and ``delta_s delta_r X_prop K_prop``.

    At a turning or diving trim the positions and heading advance along the trim
    path; the deviation model describes motion relative to that path.

    Returns
    -------
    LinearModel
        ``.sys`` the python-control system, ``.trim`` the point.

    Warns
    -----
    NotEquilibriumWarning
        When the point is not an equilibrium of this vehicle (residual of the
        derivatives that must vanish above :data:`EQUILIBRIUM_TOL`), e.g. a trim of
        another parameter set: the linear model is then not a deviation model.
    """
    instance(vehicle, Vehicle, "vehicle", "rc.load_vehicle()")
    instance(trim_point, TrimPoint, "trim_point", "rc.trim(vehicle, speed)")
    import control

    A, B = linear_matrices(vehicle, trim_point, stacklevel=2)
    sys = control.ss(
        A,
        B,
        np.eye(12),
        np.zeros((12, 4)),
        states=list(STATE_NAMES),
        inputs=list(INPUT_NAMES),
        outputs=list(STATE_NAMES),
        name="remus",
    )
    return LinearModel(sys, trim_point)


def subsystem(model: LinearModel, states, inputs, name: str) -> LinearModel:
    """The rows and columns of ``states`` and ``inputs`` (by name) of a linear model; outputs equal the states."""
    import control

    sys = model.sys
    a, b = submatrices(sys.A, sys.B, sys.state_labels, sys.input_labels, states, inputs, name)
    sub = control.ss(
        a,
        b,
        np.eye(len(states)),
        np.zeros((len(states), len(inputs))),
        states=list(states),
        inputs=list(inputs),
        outputs=list(states),
        name=name,
    )
    return LinearModel(sub, model.trim)


def decouple_loop(model: LinearModel, loop: str | LoopSpec, states=None) -> LinearModel:
    """The decoupled model of one loop: its states (default the loop's) and its fin."""
    spec = loop_spec(loop)
    return subsystem(model, states or spec.states, [spec.fin], MODEL_NAMES[spec.name])


def decouple(model: LinearModel, pitch_states=None, yaw_states=None) -> tuple[LinearModel, LinearModel]:
    """Split the full linear model into the pitch/depth and yaw models.

    Parameters
    ----------
    model : LinearModel
        The full model of :func:`linearize`.
    pitch_states : sequence of str, optional
        Default the depth loop's ``w q z theta`` (add ``u`` for a wider model).
    yaw_states : sequence of str, optional
        Default the heading loop's ``v r psi`` (add ``p phi`` for a wider model).

    Returns
    -------
    pitch, yaw : LinearModel
        Inputs ``delta_s`` and ``delta_r``; outputs equal the states; the trim point of ``model``.
    """
    instance(model, LinearModel, "model", "rc.linearize(vehicle, trim_point)")
    return decouple_loop(model, LOOPS["depth"], pitch_states), decouple_loop(model, LOOPS["heading"], yaw_states)
