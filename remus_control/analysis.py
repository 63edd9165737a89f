"""Linear analysis of an autopilot: loop transfers, margins, closed loop.

The plant is the decoupled model of the design's trim discretised by zero-order
hold at the autopilot's sample time, or (``full_model``, and for a joint law) the
full 12-state model with the other loop closed; the controller is the autopilot's own
``linear()`` model (the Jacobian of the step that runs, or the unconstrained
equivalent of an MPC). Loops are broken at the plant input (the fin): with
``u = K_r r + K_y y``, the loop transfer is ``L = -K_y P``. Which fin, states and
reference a loop has comes from its :class:`~remus_control.loops.LoopSpec`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np

from .frd_margins import disk_margins_frd, stability_margins_frd
from .linearize import decouple_loop, linearize
from .loops import FIN_NAMES, LoopSpec, loop_spec
from .model import STATE_NAMES
from .zeros import transmission_zeros

__all__ = [
    "LoopAnalysis",
    "analyse_loop",
    "loop_transfer",
    "closed_loop_linear",
    "closed_loop_linear_full",
    "margins_from_response",
    "frequency_grid",
    "loop_grid",
    "frequency_response",
    "internally_stable",
    "minimal_poles",
    "transmission_zeros",
    "MARGIN_KEYS",
]

#: The scalar figures of a :class:`LoopAnalysis`, in the order reports list them.
MARGIN_KEYS = (
    "gain_margin_db",
    "upper_gain_margin_db",
    "lower_gain_margin_db",
    "phase_margin_deg",
    "gain_crossover_rad_s",
    "phase_crossover_rad_s",
    "delay_margin_s",
    "disk_margin",
    "disk_gain_margin_db",
    "disk_phase_margin_deg",
    "Ms",
    "Mt",
    "input_T_bandwidth_rad_s",
    "tracking_bandwidth_rad_s",
    "closed_loop_stable",
)


@dataclass
class LoopAnalysis:
    """Margins and transfer functions of one loop broken at the plant input.

    The margin figures are read off the loop's frequency response (python-control's
    crossings) and are computed whether or not the loop is stable; when
    ``closed_loop_stable`` is False they describe nothing (the loop is already unstable
    at nominal gain). Compare designs by :attr:`~remus_control.requirements.Margins.worst`,
    which is ``-inf`` then.

    Attributes
    ----------
    gain_margin_db, upper_gain_margin_db, lower_gain_margin_db : float
        Smallest gain change either way that destabilises (dB), and each side.
    phase_margin_deg, gain_crossover_rad_s, phase_crossover_rad_s, delay_margin_s : float
    disk_margin, disk_gain_margin_db, disk_phase_margin_deg : float
        Symmetric disk margin alpha and the gain (dB) and phase (deg) it guarantees.
    Ms, Mt : float
        Peaks of |S| and |T| at the plant input.
    input_T_bandwidth_rad_s : float
        Where |T| at the plant input (the fin loop) falls 3 dB below its low-frequency
        value: how fast the loop answers a disturbance at the fin, not how fast it tracks.
    tracking_bandwidth_rad_s : float
        Where the linear closed loop from the reference to the tracked output
        (z_ref -> z, psi_ref -> psi) falls 3 dB below its low-frequency gain.
    closed_loop_stable : bool
        Internal stability of the linear closed loop.
    L, S, T, P, K : control.StateSpace
        Loop transfer, sensitivities, ZOH plant, feedback part of the autopilot.
    w : numpy.ndarray
        Frequency grid (rad/s) and ``Lw`` the loop's response on it.
    """

    gain_margin_db: float
    upper_gain_margin_db: float
    lower_gain_margin_db: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    delay_margin_s: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    Ms: float
    Mt: float
    input_T_bandwidth_rad_s: float
    tracking_bandwidth_rad_s: float
    closed_loop_stable: bool
    L: object = field(default=None, repr=False)
    S: object = field(default=None, repr=False)
    T: object = field(default=None, repr=False)
    P: object = field(default=None, repr=False)
    K: object = field(default=None, repr=False)
    w: np.ndarray = field(default=None, repr=False)
    Lw: np.ndarray = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """The scalar figures by name (what metrics.json records)."""
        return {k: getattr(self, k) for k in MARGIN_KEYS}


def _plant(vehicle, autopilot, spec: LoopSpec, plant_trim=None):
    return decouple_loop(linearize(vehicle, plant_trim or autopilot.trim), spec)


def _controller_part(K: control.StateSpace, spec: LoopSpec, signals, h: float, **names) -> control.StateSpace:
    """The row of the autopilot's linear model that drives this loop's fin, from the named signals."""
    row = FIN_NAMES.index(spec.fin)
    cols = [list(K.input_labels).index(s) for s in signals]
    return control.ss(K.A, K.B[:, cols], K.C[row : row + 1], K.D[row : row + 1, cols], h, **names)


def loop_transfer(vehicle, autopilot, loop: str | LoopSpec, plant_trim=None, full_model: bool = False):
    """``(L, P, Ky)``: the loop broken at the plant input, the ZOH plant, the feedback part of the autopilot.

    With ``u = K_r r + K_y y`` (``y``: the decoupled model's states), ``L = -K_y P``. The
    plant is linearised at the autopilot's trim, or at ``plant_trim`` (another speed).
    ``full_model`` (a depth + heading autopilot whose linear model reads all 12 states):
    the loop broken at this fin on the full 12-state model with the other loop closed,
    as for a joint law (the roll mode and the coupling between the axes are in it).
    """
    spec = loop_spec(loop)
    h = autopilot.dt
    if full_model or getattr(autopilot, "joint", False):
        return _joint_loop_transfer(vehicle, autopilot, spec, plant_trim)
    P = control.c2d(_plant(vehicle, autopilot, spec, plant_trim).sys, h, method="zoh")
    Ky = _controller_part(autopilot.linear(), spec, spec.states, h)
    return control.ss(-Ky * P), P, Ky


def _full_plant(vehicle, autopilot, plant_trim=None) -> control.StateSpace:
    """The full 12-state model, ZOH at the sample time, fins as inputs, the states as outputs (named)."""
    h = autopilot.dt
    full = linearize(vehicle, plant_trim or autopilot.trim).sys
    P = control.c2d(full, h, method="zoh")
    fins = [list(full.input_labels).index(f) for f in FIN_NAMES]
    return control.ss(
        P.A,
        P.B[:, fins],
        P.C,
        P.D[:, fins],
        h,
        inputs=list(FIN_NAMES),
        outputs=list(full.output_labels),
        states=[f"p_{s}" for s in full.state_labels],
        name="plant",
    )


def _joint_loop_transfer(vehicle, autopilot, spec: LoopSpec, plant_trim=None):
    """A controller of both loops at once (nonlinear MPC): the loop broken at this fin, the other loop closed,
    on the full 12-state model (loop-at-a-time margins of a MIMO law)."""
    h = autopilot.dt
    P = _full_plant(vehicle, autopilot, plant_trim)
    K = autopilot.linear()
    cols = [list(K.input_labels).index(s) for s in STATE_NAMES]
    cmd = [f"{f}_cmd" if f == spec.fin else f for f in FIN_NAMES]
    Ky = control.ss(K.A, K.B[:, cols], K.C, K.D[:, cols], h, inputs=list(STATE_NAMES), outputs=cmd, name="autopilot")
    fin_in = [f"{f}_in" if f == spec.fin else f for f in FIN_NAMES]
    Pn = control.ss(P.A, P.B, P.C, P.D, h, inputs=fin_in, outputs=list(P.output_labels), name="plant")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control lists the signals left open (the references)
        L = control.interconnect([Pn, Ky], inputs=[f"{spec.fin}_in"], outputs=[f"{spec.fin}_cmd"], name="loop")
        Pi = control.interconnect([Pn, Ky], inputs=[f"{spec.fin}_in"], outputs=list(spec.states), name="plant_other_closed")
    Ki = _controller_part(K, spec, spec.states, h)
    return control.ss(L.A, L.B, -L.C, -L.D, h), Pi, Ki  # L = -(fin in -> fin command)


def analyse_loop(vehicle, autopilot, loop: str | LoopSpec, plant_trim=None, full_model: bool = False) -> LoopAnalysis:
    """Margins at the plant input of ``loop`` (python-control ``stability_margins``, ``disk_margins``).

    ``plant_trim``: analyse the autopilot's gains on the plant linearised at another trim
    (e.g. another speed of the envelope); default its own. ``full_model``: on the full
    12-state model with the other loop closed (:func:`loop_transfer`).
    """
    spec = loop_spec(loop)
    h = autopilot.dt
    L, P, Ky = loop_transfer(vehicle, autopilot, spec, plant_trim, full_model)
    # python-control's polynomial margin method returns spurious crossings on these
    # high-order discrete loops (it warns and falls back to a coarse grid), so the loop
    # is evaluated exactly on a dense grid up to the Nyquist frequency and handed to
    # stability_margins as frequency-response data, which it interpolates.
    w = loop_grid(L, h)
    Lw = frequency_response(L, w, h)
    mg = margins_from_response(Lw, w)
    S = control.feedback(control.ss([], [], [], [[1.0]], h), L)
    T = control.ss([], [], [], [[1.0]], h) - S
    Sm = np.abs(1 / (1 + Lw))
    Tm = np.abs(Lw / (1 + Lw))
    dm = disk_margins_frd(Lw)
    cl = closed_loop_linear(vehicle, autopilot, spec, plant_trim, full_model)
    stable = internally_stable(cl)
    below = np.flatnonzero(Tm < Tm[0] / math.sqrt(2))
    tracking = np.abs(frequency_response(cl[list(cl.output_labels).index(spec.tracked), 0], w, h))
    tracking_below = np.flatnonzero(tracking < tracking[0] / math.sqrt(2))
    return LoopAnalysis(
        **mg,
        disk_margin=float(np.min(dm[0])),
        disk_gain_margin_db=float(np.min(dm[1])),
        disk_phase_margin_deg=float(np.min(dm[2])),
        Ms=float(np.max(Sm)),
        Mt=float(np.max(Tm)),
        input_T_bandwidth_rad_s=float(w[below[0]]) if len(below) else math.nan,
        tracking_bandwidth_rad_s=float(w[tracking_below[0]]) if len(tracking_below) and stable else math.nan,
        closed_loop_stable=stable,
        L=L,
        S=S,
        T=T,
        P=P,
        K=Ky,
        w=w,
        Lw=Lw,
    )


def margins_from_response(Lw: np.ndarray, w: np.ndarray) -> dict:
    """Gain, phase and delay margins of a loop from its frequency response (python-control ``stability_margins``'
    algorithm for frequency response data, vectorised: :mod:`~remus_control.frd_margins`, the same figures).

    An open-loop unstable plant has gain crossings on both sides of 1 and several gain
    crossovers: the gain margin is the smallest change, up or down, that destabilises
    (``upper_``/``lower_gain_margin_db`` give both); the phase margin is the smallest
    distance of the phase from -180 deg at any crossover; the delay margin the smallest
    phase margin over its crossover frequency.
    """
    gms, pms, _, wpcs, wgcs, _ = (np.atleast_1d(np.asarray(v, float)) for v in stability_margins_frd(Lw, w))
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


def loop_grid(L: control.StateSpace, h: float, n: int = 2000, damping: float = 0.05, points: int = 201) -> np.ndarray:
    """:func:`frequency_grid` with every lightly damped mode of ``L`` resolved.

    A mode of damping ratio ``zeta < damping`` at ``w_n`` (from the discrete pole ``p = exp(s h)``)
    has a resonance about ``2 zeta w_n`` wide: the roll mode of the full model (4.9 rad/s,
    zeta ~0.005) is 0.05 rad/s wide, under two points of the log grid, and a crossover on
    its flank would be read off by interpolation. ``points`` frequencies are added across
    ``w_n +- 20 zeta w_n`` (at least +-1 %).
    """
    w = frequency_grid(h, n)
    nyquist = w[-1]
    extra = []
    for p in np.linalg.eigvals(L.A) if L.A.size else []:
        if abs(p) < 1e-12:
            continue
        sc = np.log(complex(p)) / h
        wn = abs(sc)
        if wn <= 0 or abs(sc.imag) < 1e-9 or wn >= nyquist:
            continue
        zeta = -sc.real / wn
        if zeta < damping:
            half = max(20 * abs(zeta) * wn, 0.01 * wn)
            extra.append(np.linspace(max(wn - half, w[0]), min(wn + half, nyquist), points))
    return np.unique(np.concatenate([w, *extra])) if extra else w


def frequency_response(sys: control.StateSpace, w: np.ndarray, h: float) -> np.ndarray:
    """SISO response ``C (zI - A)^-1 B + D`` at ``z = exp(j w h)``.

    Through an eigendecomposition of ``A`` when that is accurate: it is checked against a
    direct solve at :data:`_CHECKS` frequencies of the grid, and where they differ by more
    than ``1e-10 max(|L|, 1)`` (an H-infinity depth loop's eigenvectors, condition number
    2e9, gave 3e-4 somewhere on its grid and 1.5e-7 at its disk margin's frequency) every
    frequency is solved directly, stacked (LAPACK solves each alike: the same figures as one
    call per frequency).
    """
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    if A.shape[0] == 0:
        return np.full(len(w), complex(D[0, 0]))
    z = np.exp(1j * np.asarray(w, float) * h)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e10:
        Bt = np.linalg.solve(V, B)[:, 0]
        Ct = (C @ V)[0]
        out = (Ct * Bt / (z[:, None] - lam[None, :])).sum(axis=1) + D[0, 0]
        k = np.unique(np.linspace(0, len(z) - 1, _CHECKS).astype(int))
        direct = _solved(A, B, C, D, z[k])
        if np.all(np.abs(out[k] - direct) <= 1e-10 * np.maximum(np.abs(direct), 1.0)):
            return out
    return _solved(A, B, C, D, z)


def _solved(A, B, C, D, z: np.ndarray) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` by one LU solve per ``z``, stacked in blocks that keep the stack small."""
    I = np.eye(A.shape[0])
    out = np.empty(len(z), complex)
    for k in range(0, len(z), _BLOCK):
        zz = z[k : k + _BLOCK]
        x = np.linalg.solve(zz[:, None, None] * I - A, np.broadcast_to(B, (len(zz), *B.shape)))
        out[k : k + _BLOCK] = (C @ x + D)[:, 0, 0]
    return out


#: Frequencies at which :func:`frequency_response` checks its eigendecomposition against a direct solve.
_CHECKS = 24


#: Frequencies per stacked solve in :func:`frequency_response` (a 60-state loop: 256 x 60 x 60 complex, 15 MB).
_BLOCK = 256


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


def closed_loop_linear(vehicle, autopilot, loop: str | LoopSpec, plant_trim=None, full_model: bool = False) -> control.StateSpace:
    """Discrete linear closed loop from the reference of ``loop`` to the plant states and the fin.

    On the decoupled model of the loop; on the full 12-state model with both loops closed for a
    joint law or with ``full_model`` (a depth + heading autopilot).
    """
    spec = loop_spec(loop)
    h = autopilot.dt
    if full_model or getattr(autopilot, "joint", False):  # both loops closed, on the full model
        full = closed_loop_linear_full(vehicle, autopilot, plant_trim)
        j = list(full.input_labels).index(spec.reference)  # the other loop's reference is left at zero
        rows = [list(full.output_labels).index(o) for o in (*spec.states, spec.fin)]
        return control.ss(
            full.A,
            full.B[:, [j]],
            full.C[rows],
            full.D[rows][:, [j]],
            h,
            inputs=[spec.reference],
            outputs=[*spec.states, spec.fin],
            name="closed_loop",
        )
    P = control.c2d(_plant(vehicle, autopilot, spec, plant_trim).sys, h, method="zoh")
    P = control.ss(
        P.A, P.B, P.C, P.D, h, inputs=[spec.fin], outputs=list(spec.states), states=[f"p_{s}" for s in spec.states], name="plant"
    )
    inputs = [spec.reference, *spec.states]
    Kc = _controller_part(autopilot.linear(), spec, inputs, h, inputs=inputs, outputs=[spec.fin], name="autopilot")
    return control.interconnect([P, Kc], inputs=[spec.reference], outputs=list(spec.states) + [spec.fin], name="closed_loop")


def closed_loop_linear_full(vehicle, autopilot, plant_trim=None) -> control.StateSpace:
    """Discrete closed loop of a depth + heading autopilot on the full 12-state linear model.

    Inputs ``z_ref psi_ref``; outputs the 12 states and both fins. Only meaningful
    with both loops closed: the open-loop plant is unstable in pitch and yaw. The plant
    is linearised at the autopilot's trim, or at ``plant_trim``.
    """
    h = autopilot.dt
    P = _full_plant(vehicle, autopilot, plant_trim)
    full_outputs = list(P.output_labels)
    K = autopilot.linear()
    K = control.ss(K.A, K.B, K.C, K.D, h, inputs=list(K.input_labels), outputs=list(FIN_NAMES), name="autopilot")
    return control.interconnect(
        [P, K], inputs=["z_ref", "psi_ref"], outputs=full_outputs + list(FIN_NAMES), name="closed_loop_full"
    )
