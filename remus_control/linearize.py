"""Exact linearisation at a trim point, decoupling, coupling report, speed sweep.

The Jacobians come from casadi's algorithmic differentiation of the one model
(:mod:`remus_control.model`), not from finite differences.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import casadi as ca
import control
import numpy as np

from .arguments import vector
from .errors import ArgumentError, NotEquilibriumWarning, RemusControlError, TrimError
from .model import INPUT_NAMES, STATE_INDEX, STATE_NAMES, model_parameters, state_derivative, symbolic
from .trim import TrimPoint, trim
from .vehicle import Vehicle

__all__ = [
    "PITCH_STATES",
    "YAW_STATES",
    "linearize",
    "decouple",
    "coupling_report",
    "sweep",
    "SweepTable",
    "validate_linear",
]

PITCH_STATES = ("w", "q", "z", "theta")
YAW_STATES = ("v", "r", "psi")


@cache
def _jacobians() -> ca.Function:
    S = symbolic()
    return ca.Function(
        "remus_jac",
        [S["x"], S["u"], S["p"], S["vc"]],
        [ca.jacobian(S["xdot"], S["x"]), ca.jacobian(S["xdot"], S["u"])],
    )


#: Largest residual (SI) of the trim derivatives at which a point counts as an equilibrium.
EQUILIBRIUM_TOL = 1e-6
#: Most speeds one sweep may trim.
MAX_SWEEP_POINTS = 1000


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


def jacobians(vehicle: Vehicle, x, u, current=None) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``(df/dx, df/du)`` of the model at any state and input."""
    vc = np.zeros(3) if current is None else np.asarray(current, float)
    A, B = _jacobians()(np.asarray(x, float), np.asarray(u, float), model_parameters(vehicle), vc)
    return np.array(A), np.array(B)


def linearize(vehicle: Vehicle, trim_point: TrimPoint) -> control.StateSpace:
    """Full 12-state, 4-input linear model about a trim point.

    Deviation variables: ``dx' = A dx + B du`` with ``x = trim.x + dx`` and
    ``u = trim.u + du``; the outputs are the 12 states (C = I, D = 0). Signals are
    named ``u v w p q r x y z phi theta psi`` and ``delta_s delta_r X_prop K_prop``.
    The trim point travels with the system as ``sys.trim_point``.

    At a turning or diving trim the positions and heading advance along the trim
    path; the deviation model describes motion relative to that path.

    Warns
    -----
    NotEquilibriumWarning
        When the point is not an equilibrium of this vehicle (residual of the
        derivatives that must vanish above :data:`EQUILIBRIUM_TOL`), e.g. a trim of
        another parameter set: the linear model is then not a deviation model.
    """
    res = equilibrium_residual(vehicle, trim_point)
    if res > EQUILIBRIUM_TOL:
        warnings.warn(
            f"linearising {vehicle.name} about a point that is not its equilibrium (residual {res:.3g} > "
            f"{EQUILIBRIUM_TOL:g}); trim this vehicle first",
            NotEquilibriumWarning,
            stacklevel=2,
        )
    A, B = jacobians(vehicle, trim_point.x, trim_point.u)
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
    sys.trim_point = trim_point
    return sys


def _subsystem(sys: control.StateSpace, states, inputs, name) -> control.StateSpace:
    names = list(sys.state_labels)
    inames = list(sys.input_labels)
    idx = [names.index(s) for s in states]
    jdx = [inames.index(i) for i in inputs]
    A = sys.A[np.ix_(idx, idx)]
    B = sys.B[np.ix_(idx, jdx)]
    sub = control.ss(
        A,
        B,
        np.eye(len(idx)),
        np.zeros((len(idx), len(jdx))),
        states=list(states),
        inputs=list(inputs),
        outputs=list(states),
        name=name,
    )
    sub.trim_point = getattr(sys, "trim_point", None)
    return sub


def decouple(
    sys: control.StateSpace,
    pitch_states=PITCH_STATES,
    yaw_states=YAW_STATES,
) -> tuple[control.StateSpace, control.StateSpace]:
    """Split the full linear model into the pitch/depth and yaw models.

    Parameters
    ----------
    sys : control.StateSpace
        The full model of :func:`linearize`.
    pitch_states : sequence of str
        Default ``w q z theta`` (add ``u`` for a wider model).
    yaw_states : sequence of str
        Default ``v r psi`` (add ``p phi`` for a wider model).

    Returns
    -------
    pitch, yaw : control.StateSpace
        Inputs ``delta_s`` and ``delta_r``; outputs equal the states. Each
        carries ``trim_point``.
    """
    pitch = _subsystem(sys, pitch_states, ["delta_s"], "pitch")
    yaw = _subsystem(sys, yaw_states, ["delta_r"], "yaw")
    return pitch, yaw


def coupling_report(
    sys: control.StateSpace, pitch_states=PITCH_STATES, yaw_states=YAW_STATES, step_deg: float = 0.5, duration: float = 20.0
) -> dict:
    """How good is the decoupling? All numbers computed from the full model.

    Returns
    -------
    dict
        ``cross_block_ratio``: for each subsystem, Frobenius norm of the
        neglected rows of A (influence of the other states) and B (other fins)
        over the norm of the kept blocks; ``eigenvalues``: full model vs each
        subsystem, with the distance from each subsystem pole to the nearest full
        pole; ``step_difference``: for a ``step_deg`` fin step held ``duration``
        s, the largest difference between the full linear model and the
        decoupled model in each kept state, absolute and relative to that
        state's peak response.
    """
    pitch, yaw = decouple(sys, pitch_states, yaw_states)
    names = list(sys.state_labels)
    inputs = list(sys.input_labels)
    full_eig = np.linalg.eigvals(sys.A)
    out = {"cross_block_ratio": {}, "eigenvalues": {"full": _clist(full_eig)}, "step_difference": {}}
    t = np.linspace(0, duration, int(duration / 0.02) + 1)
    for label, sub, fin in (("pitch", pitch, "delta_s"), ("yaw", yaw, "delta_r")):
        idx = [names.index(s) for s in sub.state_labels]
        other = [i for i in range(len(names)) if i not in idx]
        j = inputs.index(fin)
        other_in = [k for k in range(len(inputs)) if k != j and inputs[k] in ("delta_s", "delta_r")]
        kept_a = np.linalg.norm(sys.A[np.ix_(idx, idx)])
        kept_b = np.linalg.norm(sys.B[idx, j])
        out["cross_block_ratio"][label] = {
            "A": float(np.linalg.norm(sys.A[np.ix_(idx, other)]) / kept_a),
            "B": float(np.linalg.norm(sys.B[np.ix_(idx, other_in)]) / kept_b) if other_in else 0.0,
        }
        sub_eig = np.linalg.eigvals(sub.A)
        out["eigenvalues"][label] = _clist(sub_eig)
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
    return out


def _clist(eigs) -> list:
    eigs = sorted(np.asarray(eigs), key=lambda e: (round(e.real, 12), e.imag))
    return [[float(e.real), float(e.imag)] for e in eigs]


@dataclass
class SweepTable:
    """Trim and linear-model figures over a range of speeds (one row per speed)."""

    rows: list

    def columns(self) -> list[str]:
        cols = []
        for r in self.rows:
            for k in r:
                if k not in cols and not isinstance(r[k], list):
                    cols.append(k)
        return cols

    def csv_text(self) -> str:
        """The table as CSV text (one row per speed)."""
        cols = self.columns()
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        w.writerow(cols)
        for r in self.rows:
            w.writerow([_fmt(r.get(c, "")) for c in cols])
        return buf.getvalue()

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`csv_text` to ``path``, atomically."""
        from .fileio import atomic_write

        text = self.csv_text()
        return atomic_write(Path(path), lambda fh: fh.write(text))

    def text(self) -> str:
        cols = [
            "speed_m_s",
            "thrust_N",
            "theta_deg",
            "phi_deg",
            "delta_s_deg",
            "delta_r_deg",
            "pitch_unstable_poles",
            "yaw_unstable_poles",
            "max_pitch_pole_real",
            "max_yaw_pole_real",
        ]
        lines = ["  ".join(f"{c:>20}" for c in cols)]
        for r in self.rows:
            if "error" in r:
                lines.append(f"{r['speed_m_s']:>20.3f}  no trim: {r['error']}")
            else:
                lines.append("  ".join(f"{_fmt(r[c]):>20}" for c in cols))
        return "\n".join(lines)

    def plot(self):
        import matplotlib.pyplot as plt

        ok = [r for r in self.rows if "error" not in r]
        fig, axs = plt.subplots(1, 2, figsize=(11, 4))
        s = [r["speed_m_s"] for r in ok]
        for key, lab in (("delta_s_deg", "delta_s"), ("delta_r_deg", "delta_r"), ("theta_deg", "theta"), ("phi_deg", "phi")):
            axs[0].plot(s, [r[key] for r in ok], "o-", label=lab)
        axs[0].set_xlabel("speed u (m/s)")
        axs[0].set_ylabel("trim angle (deg)")
        axs[0].set_title("trim fin angles and attitude")
        for r in ok:
            for label, marker in (("pitch_poles", "o"), ("yaw_poles", "x")):
                pts = np.array(r[label])
                axs[1].scatter(pts[:, 0], pts[:, 1], marker=marker, c=[[r["speed_m_s"] / max(s) * 0.8] * 3], label=None)
        axs[1].scatter([], [], marker="o", c="k", label="pitch model")
        axs[1].scatter([], [], marker="x", c="k", label="yaw model")
        axs[1].axvline(0, color="r", lw=0.8)
        axs[1].set_xlabel("real (1/s)")
        axs[1].set_ylabel("imaginary (rad/s)")
        axs[1].set_title("poles vs speed (darker: slower)")
        for ax in axs:
            ax.grid(True)
            ax.legend(fontsize="small")
        fig.tight_layout()
        return fig


def _fmt(v):
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def sweep(vehicle: Vehicle, speeds, **trim_kwargs) -> SweepTable:
    """Trim and linearise over ``speeds`` (m/s); a speed with no trim gets a row with ``error``.

    Raises
    ------
    ArgumentError
        No speeds, more than :data:`MAX_SWEEP_POINTS`, or a speed that is not a finite number > 0.
    """
    speeds = vector(speeds, "speeds", (-1,))
    if not 1 <= len(speeds) <= MAX_SWEEP_POINTS:
        raise ArgumentError(f"needs 1 to {MAX_SWEEP_POINTS} speeds, got {len(speeds)}", where="speeds")
    if np.any(speeds <= 0):
        raise ArgumentError(f"speeds must be > 0 m/s, got {float(np.min(speeds)):g}", where="speeds")
    rows = []
    for s in speeds:
        s = float(s)
        try:
            tp = trim(vehicle, s, **trim_kwargs)
        except TrimError as exc:
            rows.append({"speed_m_s": s, "error": exc.condition or str(exc)})
            continue
        pitch, yaw = decouple(linearize(vehicle, tp))
        pp, yp = np.linalg.eigvals(pitch.A), np.linalg.eigvals(yaw.A)
        d = tp.to_dict()
        rows.append(
            {
                "speed_m_s": s,
                "thrust_N": tp.thrust,
                "theta_deg": d["theta_deg"],
                "phi_deg": d["phi_deg"],
                "alpha_deg": d["alpha_deg"],
                "delta_s_deg": d["delta_s_deg"],
                "delta_r_deg": d["delta_r_deg"],
                "residual": tp.residual,
                "pitch_poles": _clist(pp),
                "yaw_poles": _clist(yp),
                "max_pitch_pole_real": float(max(pp.real)),
                "max_yaw_pole_real": float(max(yp.real)),
                "pitch_unstable_poles": int(np.sum(pp.real > 1e-9)),
                "yaw_unstable_poles": int(np.sum(yp.real > 1e-9)),
            }
        )
    return SweepTable(rows)


def _step_pair(vehicle, tp, sys, fin: str, step: float, duration: float, dt: float):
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
    sys = linearize(vehicle, trim_point)
    horizons = [h for h in horizons if h <= duration + 1e-12]
    out = {"duration_s": duration, "tolerance": tolerance, "horizons_s": list(horizons)}
    for fin, states in (("delta_s", PITCH_STATES), ("delta_r", YAW_STATES)):
        idx = [STATE_INDEX[s] for s in states]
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
