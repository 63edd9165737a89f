"""How good the linear models are: the decoupling (coupling report) and the agreement with the nonlinear model.

Both are computed, never assumed: :func:`coupling_report` compares the decoupled
models with the full 12-state linear model, :func:`validate_linear` the linear model
with the nonlinear simulation, step by step.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .arguments import instance
from .errors import RemusControlError
from .linearize import LinearModel, decouple, linearize
from .loops import FIN_NAMES, LOOPS
from .model import INPUT_NAMES
from .trim import TrimPoint
from .vehicle import Vehicle

__all__ = ["CouplingReport", "coupling_report", "validate_linear", "complex_list"]


@dataclass(frozen=True)
class CouplingReport:
    """How much the decoupled pitch and yaw models leave out of the full model.

    Attributes
    ----------
    cross_block_ratio : dict
        Per model (``pitch``, ``yaw``): Frobenius norm of the neglected rows of A
        (influence of the other states) and B (the other fin) over the kept blocks.
    eigenvalues : dict
        Full model and each decoupled model (``[re, im]`` pairs), with each decoupled
        pole's distance to the nearest full pole.
    step_difference : dict
        For a fin step held for a while, the largest difference between the full linear
        model and the decoupled model in each kept state, absolute and relative to the
        state's peak.
    """

    cross_block_ratio: dict
    eigenvalues: dict
    step_difference: dict

    def to_dict(self) -> dict:
        return asdict(self)


def coupling_report(
    model: LinearModel, pitch_states=None, yaw_states=None, step_deg: float = 0.5, duration: float = 20.0
) -> CouplingReport:
    """How good is the decoupling? All numbers computed from the full model.

    Parameters
    ----------
    model : LinearModel
        The full model of :func:`~remus_control.linearize.linearize`.
    pitch_states, yaw_states : sequence of str, optional
        The decoupled models' states (default the loops' own).
    step_deg : float
        Fin step of the step comparison (deg).
    duration : float
        Its length (s).

    Returns
    -------
    CouplingReport
    """
    instance(model, LinearModel, "model", "rc.linearize(vehicle, trim_point)")
    import control

    pitch, yaw = decouple(model, pitch_states, yaw_states)
    sys = model.sys
    names = list(sys.state_labels)
    inputs = list(sys.input_labels)
    full_eig = np.linalg.eigvals(sys.A)
    out = {"cross_block_ratio": {}, "eigenvalues": {"full": complex_list(full_eig)}, "step_difference": {}}
    t = np.linspace(0, duration, int(duration / 0.02) + 1)
    for label, sub, fin in (("pitch", pitch.sys, LOOPS["depth"].fin), ("yaw", yaw.sys, LOOPS["heading"].fin)):
        idx = [names.index(s) for s in sub.state_labels]
        other = [i for i in range(len(names)) if i not in idx]
        j = inputs.index(fin)
        other_in = [k for k in range(len(inputs)) if k != j and inputs[k] in FIN_NAMES]
        kept_a = np.linalg.norm(sys.A[np.ix_(idx, idx)])
        kept_b = np.linalg.norm(sys.B[idx, j])
        out["cross_block_ratio"][label] = {
            "A": float(np.linalg.norm(sys.A[np.ix_(idx, other)]) / kept_a),
            "B": float(np.linalg.norm(sys.B[np.ix_(idx, other_in)]) / kept_b) if other_in else 0.0,
        }
        sub_eig = np.linalg.eigvals(sub.A)
        out["eigenvalues"][label] = complex_list(sub_eig)
        out["eigenvalues"][f"{label}_distance_to_full"] = [float(np.min(np.abs(full_eig - e))) for e in sub_eig]
        U = np.zeros((len(inputs), len(t)))
        U[j] = math.radians(step_deg)
        yf = np.asarray(control.forced_response(sys, t, U).states)[idx]
        ys = np.asarray(control.forced_response(sub, t, U[j]).states)
        diff = {}
        for k, s in enumerate(sub.state_labels):
            peak = float(np.max(np.abs(yf[k])))
            d = float(np.max(np.abs(yf[k] - ys[k])))
            diff[s] = {"abs": d, "rel": d / peak if peak > 0 else 0.0}
        out["step_difference"][label] = {"fin": fin, "step_deg": step_deg, "duration_s": duration, "states": diff}
    return CouplingReport(**out)


def complex_list(eigs) -> list:
    eigs = sorted(np.asarray(eigs), key=lambda e: (round(e.real, 12), e.imag))
    return [[float(e.real), float(e.imag)] for e in eigs]


def _step_pair(vehicle, tp, sys, fin: str, step: float, duration: float, dt: float):
    import control

    from .simulate import simulate

    t = np.arange(int(round(duration / dt)) + 1) * dt
    j = INPUT_NAMES.index(fin)
    u = np.tile(tp.u, (len(t), 1))
    u[1:, j] += step  # eq. (11) ramps the step over the first interval; the linear run sees the same samples
    nl = simulate(vehicle, tp.x, t, u)
    U = (u - tp.u).T
    lin = np.asarray(control.forced_response(sys, t, U, X0=np.zeros(12)).states).T + tp.x
    # trim drifts along its path (x, y at a turn): compare deviations from the unforced trim run
    free = simulate(vehicle, tp.x, t, np.tile(tp.u, (len(t), 1)))
    return t, nl.x - free.x + tp.x, lin


def validate_linear(
    vehicle: Vehicle,
    trim_point: TrimPoint,
    steps_deg=(0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0),
    duration: float = 10.0,
    dt: float = 0.01,
    tolerance: float = 0.1,
    horizons=(1.0, 2.0, 5.0, 10.0),
) -> dict:
    """Linear vs nonlinear responses to stern-plane and rudder steps at a trim point.

    For each fin and step size both models start at the trim and the fin steps at
    t = 0; the deviations from trim of the decoupled states (``w q z theta`` for the
    stern plane, ``v r psi`` for the rudder) are compared. The relative error of a
    state over a horizon is the largest difference over the largest nonlinear
    deviation of that state within it; a fin's error is the worst state's.

    Two effects make them part, and the figures show both: the quadratic drag
    terms (``Mqq q|q|``, ``Yvv v|v|`` ...) have zero slope at the trim's zero rates,
    so the error grows in proportion to the step; and the open-loop model is
    unstable, so over long horizons the linear response grows without the bound
    the nonlinear drag gives it.

    Returns
    -------
    dict
        Per fin: ``steps`` (per step size: ``rel_error`` per horizon,
        ``valid_for_s`` the time at which the error first exceeds ``tolerance``)
        and ``breakdown_deg``: per horizon, the smallest step whose error exceeds
        ``tolerance`` (None if none does).
    """
    sys = linearize(vehicle, trim_point).sys
    horizons = [h for h in horizons if h <= duration + 1e-12]
    out = {"duration_s": duration, "tolerance": tolerance, "horizons_s": list(horizons)}
    for spec in LOOPS.values():
        fin, states = spec.fin, spec.states
        idx = list(spec.state_indices)
        rows = []
        breakdown = {str(h): None for h in horizons}
        for sd in steps_deg:
            try:
                t, nl, lin = _step_pair(vehicle, trim_point, sys, fin, math.radians(sd), duration, dt)
            except RemusControlError as exc:  # a large step may diverge: agreement broke down
                rows.append(
                    {"step_deg": sd, "error": str(exc), "rel_error": {str(h): math.inf for h in horizons}, "valid_for_s": 0.0}
                )
                for h in horizons:
                    breakdown[str(h)] = sd if breakdown[str(h)] is None else breakdown[str(h)]
                continue
            dev_nl = np.abs(nl[:, idx] - trim_point.x[idx])
            err = np.abs(nl[:, idx] - lin[:, idx])
            peak = np.maximum.accumulate(dev_nl, axis=0)
            worst_err = np.maximum.accumulate(err, axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                rel_t = np.nanmax(np.where(peak > 1e-12, worst_err / peak, 0.0), axis=1)
            rel = {str(h): float(rel_t[np.searchsorted(t, h - 1e-9)]) for h in horizons}
            over = np.flatnonzero(rel_t > tolerance)
            rows.append({"step_deg": sd, "rel_error": rel, "valid_for_s": float(t[over[0]]) if len(over) else float(t[-1])})
            for h in horizons:
                if breakdown[str(h)] is None and rel[str(h)] > tolerance:
                    breakdown[str(h)] = sd
        out[fin] = {"states": list(states), "steps": rows, "breakdown_deg": breakdown}
    return out
