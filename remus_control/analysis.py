"""Linear analysis of an autopilot on the decoupled plant: loop transfers, margins, closed loop.

The plant is the decoupled model of the design's trim discretised by zero-order
hold at the autopilot's sample time; the controller is the autopilot's own
``linear()`` model (the Jacobian of the step that runs, or the unconstrained
equivalent of an MPC). Loops are broken at the plant input (the fin): with
``u = K_r r + K_y y``, the loop transfer is ``L = -K_y P``.
"""

from __future__ import annotations

import math
import warnings

import control
import numpy as np

from .linearize import decouple, linearize

__all__ = ["LoopAnalysis", "analyse_loop", "closed_loop_linear", "closed_loop_linear_full"]

LOOP_FIN = {
    "depth": ("delta_s", ("w", "q", "z", "theta"), "z_ref", "z"),
    "heading": ("delta_r", ("v", "r", "psi"), "psi_ref", "psi"),
}


class LoopAnalysis(dict):
    """Margins and transfer functions of one loop (a dict of numbers plus ``.L``, ``.S``, ``.T``, ``.P``, ``.K``)."""


def _plant(vehicle, autopilot, loop):
    sys = linearize(vehicle, autopilot.trim)
    pitch, yaw = decouple(sys)
    return pitch if loop == "depth" else yaw


def loop_transfer(vehicle, autopilot, loop: str):
    """``(L, P, Ky)``: the loop broken at the plant input, the ZOH plant, the feedback part of the autopilot.

    With ``u = K_r r + K_y y`` (``y``: the decoupled model's states), ``L = -K_y P``.
    """
    fin, states, ref, out = LOOP_FIN[loop]
    h = autopilot.dt
    P = control.c2d(_plant(vehicle, autopilot, loop), h, method="zoh")
    K = autopilot.linear()
    row = 0 if fin == "delta_s" else 1
    cols = [list(K.input_labels).index(s) for s in states]
    Ky = control.ss(K.A, K.B[:, cols], K.C[row : row + 1], K.D[row : row + 1, cols], h)
    return control.ss(-Ky * P), P, Ky


def analyse_loop(vehicle, autopilot, loop: str) -> LoopAnalysis:
    """Margins at the plant input of ``loop`` (python-control ``stability_margins``, ``disk_margins``).

    Returns
    -------
    LoopAnalysis
        ``gain_margin_db``, ``phase_margin_deg``, ``gain_crossover_rad_s``,
        ``phase_crossover_rad_s``, ``delay_margin_s``, ``disk_margin`` (alpha),
        ``disk_gain_margin_db``, ``disk_phase_margin_deg``, ``Ms``, ``Mt``,
        ``bandwidth_rad_s`` (where |T| falls below -3 dB), ``closed_loop_stable``.
    """
    h = autopilot.dt
    L, P, Ky = loop_transfer(vehicle, autopilot, loop)
    # python-control's polynomial margin method returns spurious crossings on these
    # high-order discrete loops (it warns and falls back to a coarse grid), so the loop
    # is evaluated exactly on a dense grid up to the Nyquist frequency and handed to
    # stability_margins as frequency-response data, which it interpolates.
    w = frequency_grid(h)
    Lw = frequency_response(L, w, h)
    mg = margins_from_response(Lw, w, h)
    S = control.feedback(control.ss([], [], [], [[1.0]], h), L)
    T = control.ss([], [], [], [[1.0]], h) - S
    Sm = np.abs(1 / (1 + Lw))
    Tm = np.abs(Lw / (1 + Lw))
    dm = control.disk_margins(L, w)
    alpha = float(np.min(dm[0]))
    dgm = float(np.min(dm[1]))
    dpm = float(np.min(dm[2]))
    stable = internally_stable(closed_loop_linear(vehicle, autopilot, loop))
    below = np.flatnonzero(Tm < Tm[0] / math.sqrt(2))
    res = LoopAnalysis(
        **mg,
        disk_margin=alpha,
        disk_gain_margin_db=dgm,
        disk_phase_margin_deg=dpm,
        Ms=float(np.max(Sm)),
        Mt=float(np.max(Tm)),
        bandwidth_rad_s=float(w[below[0]]) if len(below) else math.nan,
        closed_loop_stable=stable,
    )
    res.L, res.S, res.T, res.P, res.K, res.w, res.Lw = L, S, T, P, Ky, w, Lw
    return res


def margins_from_response(Lw: np.ndarray, w: np.ndarray, h: float) -> dict:
    """Gain, phase and delay margins of a loop from its frequency response (python-control ``stability_margins``).

    An open-loop unstable plant has gain crossings on both sides of 1 and several gain
    crossovers: the gain margin is the smallest change, up or down, that destabilises
    (``upper_``/``lower_gain_margin_db`` give both); the phase margin is the smallest
    distance of the phase from -180 deg at any crossover; the delay margin the smallest
    phase margin over its crossover frequency.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control notes when it interpolates response data
        gms, pms, _, wpcs, wgcs, _ = (
            np.atleast_1d(np.asarray(v, float)) for v in control.stability_margins(control.frd(Lw, w, dt=h), returnall=True)
        )
    ok = (gms > 0) & np.isfinite(gms)
    gm_db = np.abs(20 * np.log10(gms[ok]))
    pm_abs = np.abs((pms + 180) % 360 - 180)
    k_gm = int(np.argmin(gm_db)) if len(gm_db) else None
    k_pm = int(np.argmin(pm_abs)) if len(pm_abs) else None
    delays = [math.radians(pa) / wc for pa, wc in zip(pm_abs, wgcs) if wc > 0]
    upper, lower = gms[gms > 1], gms[ok & (gms < 1)]
    return {
        "gain_margin_db": float(gm_db[k_gm]) if k_gm is not None else math.inf,
        "upper_gain_margin_db": float(20 * np.log10(upper.min())) if len(upper) else math.inf,
        "lower_gain_margin_db": float(20 * np.log10(lower.max())) if len(lower) else -math.inf,
        "phase_margin_deg": float(pm_abs[k_pm]) if k_pm is not None else math.inf,
        "gain_crossover_rad_s": float(wgcs[k_pm]) if k_pm is not None else math.nan,
        "phase_crossover_rad_s": float(wpcs[ok][k_gm]) if k_gm is not None else math.nan,
        "delay_margin_s": float(min(delays)) if delays else math.inf,
    }


def frequency_grid(h: float, n: int = 2000) -> np.ndarray:
    """Log-spaced frequencies (rad/s) from 1e-4 to the Nyquist frequency pi/h, which is included."""
    nyquist = math.pi / h * (1 - 1e-9)
    return np.unique(np.concatenate([np.logspace(-4, math.log10(nyquist), n), [nyquist]]))


def frequency_response(sys: control.StateSpace, w: np.ndarray, h: float) -> np.ndarray:
    """Exact SISO response ``C (zI - A)^-1 B + D`` at ``z = exp(j w h)``, through an eigendecomposition."""
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    if A.shape[0] == 0:
        return np.full(len(w), complex(D[0, 0]))
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e10:
        Bt = np.linalg.solve(V, B)[:, 0]
        Ct = (C @ V)[0]
        z = np.exp(1j * w * h)
        return (Ct * Bt / (z[:, None] - lam[None, :])).sum(axis=1) + D[0, 0]
    I = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zz * I - A, B) + D)[0, 0] for zz in np.exp(1j * w * h)])


def _unobservable(sys, lam: complex) -> bool:
    """PBH test: does no output see the mode ``lam``?"""
    n = sys.nstates
    return np.linalg.matrix_rank(np.vstack([lam * np.eye(n) - sys.A, sys.C]), tol=1e-8) < n


def minimal_poles(sys) -> tuple[np.ndarray, int]:
    """Poles of the closed loop that its outputs see, and how many unseen modes were dropped.

    With all plant states and the fin as outputs, a dropped mode is a controller
    state that acts on nothing (e.g. the integrator of a zero integral gain).
    """
    lam = np.linalg.eigvals(sys.A)
    keep = np.array([not _unobservable(sys, p) for p in lam], bool)
    return lam[keep], int(np.sum(~keep))


def internally_stable(sys) -> bool:
    """Every closed-loop mode that the plant states or the fin see lies inside the unit circle.

    Internal stability: an unstable plant mode counts even when the reference does
    not reach it; only controller states that act on nothing are left out.
    """
    return all(abs(lam) < 1 - 1e-9 or _unobservable(sys, lam) for lam in np.linalg.eigvals(sys.A))


def closed_loop_linear(vehicle, autopilot, loop: str) -> control.StateSpace:
    """Discrete linear closed loop from the reference of ``loop`` to the plant states and the fin."""
    fin, states, ref, out = LOOP_FIN[loop]
    h = autopilot.dt
    P = control.c2d(_plant(vehicle, autopilot, loop), h, method="zoh")
    P = control.ss(P.A, P.B, P.C, P.D, h, inputs=[fin], outputs=list(states), states=[f"p_{s}" for s in states], name="plant")
    K = autopilot.linear()
    row = 0 if fin == "delta_s" else 1
    cols = [list(K.input_labels).index(ref)] + [list(K.input_labels).index(s) for s in states]
    Kc = control.ss(
        K.A,
        K.B[:, cols],
        K.C[row : row + 1],
        K.D[row : row + 1, cols],
        h,
        inputs=[ref] + list(states),
        outputs=[fin],
        name="autopilot",
    )
    return control.interconnect([P, Kc], inputs=[ref], outputs=list(states) + [fin], name="closed_loop")


def closed_loop_linear_full(vehicle, autopilot) -> control.StateSpace:
    """Discrete closed loop of a depth + heading autopilot on the full 12-state linear model.

    Inputs ``z_ref psi_ref``; outputs the 12 states and both fins. Only meaningful
    with both loops closed: the open-loop plant is unstable in pitch and yaw.
    """
    h = autopilot.dt
    full = linearize(vehicle, autopilot.trim)
    P = control.c2d(full, h, method="zoh")
    P = control.ss(
        P.A,
        P.B[:, :2],
        P.C,
        P.D[:, :2],
        h,
        inputs=["delta_s", "delta_r"],
        outputs=list(full.output_labels),
        states=[f"p_{s}" for s in full.state_labels],
        name="plant",
    )
    K = autopilot.linear()
    K = control.ss(K.A, K.B, K.C, K.D, h, inputs=list(K.input_labels), outputs=["delta_s", "delta_r"], name="autopilot")
    return control.interconnect(
        [P, K], inputs=["z_ref", "psi_ref"], outputs=list(full.output_labels) + ["delta_s", "delta_r"], name="closed_loop_full"
    )
