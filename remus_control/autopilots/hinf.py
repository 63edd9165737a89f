"""H-infinity mixed-sensitivity autopilots (python-control ``mixsyn``, slycot), run as LTI autopilots.

The synthesis model is the loop's decoupled plant from its fin to two outputs: the
tracked state and one inner measurement (pitch for depth, yaw rate for heading:
what the AHRS gives every real autopilot). ``mixsyn`` minimises
``|| [W1 S; W2 K S] ||_inf`` with

* ``W1 = diag(w1, w_inner)``: ``w1(s) = (s / M + wb) / (s + wb A)`` on the tracking
  error (|S| below ``A`` at low frequency, crossing 1 near ``wb``, peaking below
  ``M``), and a constant small weight on the inner measurement, which is measured,
  not tracked;
* ``W2(s) = k (s / wu + 1) / (s / (100 wu) + 1)`` on the fin: a control-effort
  weight rising above ``wu``, so the controller rolls off.

A continuous synthesis does not see the sample and hold (half a sample of delay), the
computation delay or the servo; ``synthesis_delay_s`` puts a first-order Pade delay in
front of the fin in the synthesis model, so the controller keeps its phase margin where it
will fly (``depth_heading_hinf``'s heading weights at 2.5 m/s: PM 23.5 deg and delay margin 0.077 s
without it, 46.4 deg and 0.203 s with 0.156 s).

``synthesis = "sampled"`` makes the synthesis see the sampling itself: the plant is sampled
with its zero-order hold (exact at the sample times), mapped to the w-plane by the inverse of
the Tustin transform (:func:`inverse_tustin`; the unit circle goes to the imaginary axis, so
the discrete H-infinity norm is the w-plane one), synthesised there and mapped back by Tustin:
the sampled controller is the solution of the discrete problem, not an approximation of a
continuous one, and the hold's delay needs no Pade (``synthesis_delay_s`` is then only what
acts beyond it). The weights' frequencies are w-plane ones, ``w = (2 / dt) tan(omega dt / 2)``:
the same as omega well below the Nyquist frequency.

Three steps make the result a controller that flies:

1. the plant's pole at the origin (depth and heading are integrals) lies on the
   imaginary axis, where ``hinfsyn`` has no solution; it is moved to ``+eps`` for
   the synthesis (to the right, so that the controller must stabilise that mode
   instead of cancelling it, which would leave a mode as slow as ``eps`` in the
   loop); the controller is then judged on the true plant by the analysis;
2. controller modes faster than ``max_pole_rad_s`` (``mixsyn``'s near-improper
   modes, at 10^8 rad/s) are removed by singular perturbation, which keeps the
   DC gain;
3. the continuous (or w-plane) controller is sampled by the Tustin transform.

The result runs as an :class:`~remus_control.autopilots.lti.LTIAutopilot` (saturation,
anti-windup, trim); its inputs are the tracking error and the inner measurement's
deviation from trim.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from ..errors import DesignError
from ..loops import LOOPS
from ..memo import DigestMemo
from .lti import ERROR, LTIAutopilot
from .method import DEG, Method, Param

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = ["HinfMethod", "inverse_tustin", "mixed_sensitivity", "residualize", "weights"]

INF = math.inf
#: The inner measurement of each loop's synthesis model.
INNER = {"depth": "theta", "heading": "r"}
#: Controllers synthesised in this process, by the digest of everything the synthesis reads (slycot's solution is a
#: function of its input: the same plant, weights and sample time give the same controller, so a design built again,
#: or a schedule point another build shares, is not synthesised twice). Each entry is a few matrices.
_SYNTHESISED: DigestMemo[tuple] = DigestMemo(64)


def weights(M: float, wb: float, A: float, k: float, wu: float, w_inner: float):
    """The mixed-sensitivity weights ``(W1, W2)`` of the module docstring."""
    import control

    w1 = control.ss(control.tf([1 / M, wb], [1, wb * A]))
    W1 = control.append(w1, control.ss([], [], [], [[w_inner]]))
    W2 = control.ss(control.tf([k / wu, k], [1 / (100 * wu), 1]))
    return W1, W2


def shift_origin_poles(G: control.StateSpace, eps: float) -> control.StateSpace:
    """``G`` with its poles at the origin moved to ``eps`` (1/s), the other modes unchanged."""
    import control

    lam, V = np.linalg.eig(G.A)
    d = np.where(np.abs(lam) < 1e-9, eps, 0.0)
    A = np.real(G.A + V @ np.diag(d) @ np.linalg.inv(V))
    return control.ss(A, G.B, G.C, G.D)


def inverse_tustin(Gd: control.StateSpace) -> control.StateSpace:
    """The continuous (w-plane) system whose Tustin transform at ``Gd.dt`` is ``Gd``.

    ``z = (1 + w dt / 2) / (1 - w dt / 2)``: with ``a = 2 / dt`` and ``P = I + A``,
    ``A_w = a P^-1 (A - I)``, ``B_w = sqrt(2 a) P^-1 B``, ``C_w = sqrt(2 a) C P^-1``,
    ``D_w = D - C P^-1 B`` (``Gd`` must have no pole at ``z = -1``).
    """
    import control

    a = 2.0 / Gd.dt
    n = Gd.nstates
    P_inv = np.linalg.inv(np.eye(n) + Gd.A)
    root = math.sqrt(2.0 * a)
    return control.ss(a * P_inv @ (Gd.A - np.eye(n)), root * P_inv @ Gd.B, root * Gd.C @ P_inv, Gd.D - Gd.C @ P_inv @ Gd.B)


def residualize(K: control.StateSpace, max_pole: float) -> control.StateSpace:
    """``K`` without its modes faster than ``max_pole`` (rad/s), by singular perturbation (the DC gain is kept)."""
    import control

    n = K.nstates
    T, Z, n_slow = scipy.linalg.schur(K.A, output="real", sort=lambda re, im: abs(complex(re, im)) <= max_pole)
    if n_slow == n:
        return K
    X = scipy.linalg.solve_sylvester(T[:n_slow, :n_slow], -T[n_slow:, n_slow:], -T[:n_slow, n_slow:])
    Tm = np.block([[np.eye(n_slow), X], [np.zeros((n - n_slow, n_slow)), np.eye(n - n_slow)]])
    Ti = np.linalg.inv(Tm)
    A, B, C = Ti @ T @ Tm, Ti @ Z.T @ K.B, K.C @ Z @ Tm
    A11, A22, B1, B2, C1, C2 = A[:n_slow, :n_slow], A[n_slow:, n_slow:], B[:n_slow], B[n_slow:], C[:, :n_slow], C[:, n_slow:]
    return control.ss(A11, B1, C1, K.D - C2 @ np.linalg.solve(A22, B2))


def with_integral_action(Kd: control.StateSpace, ki: float, dt: float) -> control.StateSpace:
    """``Kd`` fed with ``e + ki * integral(e)`` on its first (tracking-error) input; the other inputs as they are.

    The synthesis weight ``W1`` can only ask for ``|S| = A`` at low frequency (an
    integrator on the axis has no H-infinity solution), and the plant's own integrator
    then satisfies it: reference steps are followed without a steady error, input
    disturbances (the stern plane a turn needs, a buoyancy change) are not. The
    integrator of the tracking error alone removes that error; it adds phase lag only
    below ``ki`` (rad/s), well under the crossover. Its pole at ``z = 1`` is a slow mode of
    the LTI autopilot, held while the fin saturates (anti-windup; see :mod:`~remus_control.autopilots.lti`).
    """
    import control

    m = Kd.ninputs
    B = np.zeros((1, m))
    B[0, 0] = dt  # forward-Euler integral of the error
    C = np.zeros((m, 1))
    C[0, 0] = ki
    integral = control.ss([[1.0]], B, C, np.eye(m), dt)
    K = control.series(integral, Kd)
    return control.ss(K.A, K.B, K.C, K.D, dt, inputs=Kd.input_labels, outputs=Kd.output_labels)


def _synthesis_digest(model, loop: str, settings: dict, dt: float) -> str:
    """SHA-256 of what :func:`mixed_sensitivity` reads: the loop, the sample time, the settings, the plant's signal
    names and the bytes of its matrices."""
    sys = model.sys
    h = hashlib.sha256(
        repr((loop, dt, sys.dt, sorted(settings.items()), sys.input_labels, sys.output_labels, sys.A.shape, sys.B.shape)).encode()
    )
    for m in (sys.A, sys.B, sys.C, sys.D):
        h.update(np.ascontiguousarray(m, dtype=float).tobytes())
    return h.hexdigest()


def mixed_sensitivity(model, loop: str, settings: dict, dt: float, where: str = "H-infinity"):
    """The sampled controller of one loop: ``(K discrete with inputs [error, inner], gamma)``.

    ``model`` is the loop's decoupled :class:`~remus_control.linearize.LinearModel`;
    ``settings`` the SI settings of the method's parameters. Synthesised once per process for the same inputs
    (the controller is then rebuilt from the same matrices: the same bits); a failed synthesis is not remembered.
    """
    import control

    key = _synthesis_digest(model, loop, settings, dt)
    (A, B, C, D), (inputs, outputs, name), gamma = _SYNTHESISED.get(key, lambda: _synthesise(model, loop, settings, dt, where))
    return control.ss(A.copy(), B.copy(), C.copy(), D.copy(), dt, inputs=list(inputs), outputs=list(outputs), name=name), gamma


def _synthesise(model, loop: str, settings: dict, dt: float, where: str) -> tuple:
    """:func:`mixed_sensitivity`'s controller as its matrices, its signal names and gamma."""
    import control

    spec = LOOPS[loop]
    inner = INNER[loop]
    sys = model.sys
    rows = [sys.find_output(spec.tracked), sys.find_output(inner)]
    G = control.ss(sys.A, sys.B, sys.C[rows], sys.D[rows])
    if settings["synthesis_delay"] > 0:  # the fin acts this much later: a first-order Pade lag in front of the plant
        num, den = control.pade(settings["synthesis_delay"], 1)
        G = control.series(control.ss(control.tf(num, den)), G)
    W1, W2 = weights(
        settings["s_peak"],
        settings["s_bandwidth"],
        settings["s_low_frequency_gain"],
        settings["ks_gain"],
        settings["ks_bandwidth"],
        settings["inner_weight"],
    )
    G = shift_origin_poles(G, settings["origin_shift"])
    if settings["synthesis"] == "sampled":  # the hold exactly: the w-plane image of the zero-order-hold sampled plant
        G = inverse_tustin(control.c2d(G, dt, method="zoh"))
    try:
        with warnings.catch_warnings():  # python-control's mixsyn calls its own deprecated connect()
            warnings.filterwarnings("ignore", message="connect\\(\\) is deprecated")
            K, _, info = control.mixsyn(G, W1, W2, None)
    except Exception as exc:  # slycot raises ValueError/ArithmeticError when no solution exists
        raise DesignError(f"H-infinity synthesis failed ({type(exc).__name__}: {exc}); relax the weights", where=where) from None
    gamma = float(info[0])
    K = residualize(K, settings["max_pole"])
    Kd = control.c2d(K, dt, method="tustin")
    if settings["integral_gain"] > 0:
        Kd = with_integral_action(Kd, settings["integral_gain"], dt)
    # mixsyn's measurement is w - G u for every output: the error of the tracked state (r - y)
    # and, for the inner one (reference 0), minus its deviation: fold that sign into the controller.
    B, D = Kd.B.copy(), Kd.D.copy()
    B[:, 1] *= -1.0
    D[:, 1] *= -1.0
    return (Kd.A, B, Kd.C, D), ((ERROR, inner), (spec.fin,), f"hinf_{loop}"), gamma


def _params(unit: str, error_max_default: float, factor: float) -> tuple:
    return (
        Param("s_peak", "float", 1.05, 10.0, 1.5, doc="M: bound on the peak of |S| the weight asks for"),
        Param("s_bandwidth_rad_s", "float>", 0.0, 20.0, 0.5, attr="s_bandwidth", doc="wb: where |S| may reach 1 (rad/s)"),
        Param(
            "s_low_frequency_gain", "float>", 0.0, 0.5, 1e-3, doc="A: |S| asked for at low frequency (integral action when small)"
        ),
        Param("ks_gain", "float>", 0.0, 100.0, 0.01, doc="k: weight of the fin (rad) per unit error at low frequency"),
        Param("ks_bandwidth_rad_s", "float>", 0.0, 200.0, 20.0, attr="ks_bandwidth", doc="wu: where the fin weight rises"),
        Param(
            "inner_weight", "float>", 0.0, 100.0, 0.1, doc="weight of the inner measurement's deviation (measured, not tracked)"
        ),
        Param(
            "origin_shift_rad_s",
            "float>",
            0.0,
            0.1,
            1e-3,
            attr="origin_shift",
            doc="eps: the integrator's pole for the synthesis",
        ),
        Param(
            "max_pole_rad_s",
            "float>",
            0.0,
            1000.0,
            20.0,
            attr="max_pole",
            doc="controller modes faster than this are residualised",
        ),
        Param(
            "synthesis_delay_s",
            "float",
            0.0,
            1.0,
            0.0,
            attr="synthesis_delay",
            doc="a delay the synthesis model puts in front of the fin (first-order Pade; the sample and hold's half sample)",
        ),
        Param(
            "synthesis",
            "str:continuous|sampled",
            default="continuous",
            doc="continuous: synthesise for the continuous plant, then sample; sampled: for the sampled plant (w-plane)",
        ),
        Param(f"error_max_{unit}", "float", 0.01, 1000.0, error_max_default, factor, "error_max", "tracking error used at most"),
        Param(
            f"reference_rate_{unit}_s", "float", 0.001, INF, INF, factor, "reference_rate",
            "command shaping: the reference moves toward the target at most this fast (inf: none)",
        ),
        Param(
            "reference_time_constant_s", "float", 0.0, 60.0, 0.0, 1.0, "reference_time_constant",
            "the reference model's time constant under the rate limit (0: the rate limit alone)",
        ),
        Param(
            "integral_gain_per_s", "float", 0.0, 10.0, 0.05, 1.0, "integral_gain",
            "ki: e + ki * integral(e) feeds the controller (0: none)",
        ),
    )  # fmt: skip


class HinfMethod(Method):
    """H-infinity mixed sensitivity (S/KS, python-control mixsyn) on each loop, sampled by Tustin."""

    authority_keys = {"depth": "error_max_m"}
    name = "hinf"
    description = "H-infinity mixed sensitivity (S/KS) on the fin -> (tracked, inner) plant; LTI autopilot with anti-windup"
    parameters = {"depth": _params("m", 2.0, 1.0), "heading": _params("deg", 30.0, DEG)}

    @classmethod
    def build(cls, loop, setup, settings):
        # the fin's force is weighed (at the default exponent the fin-weight ratio's root is the pressure ratio)
        settings = dict(settings, ks_gain=settings["ks_gain"] * math.sqrt(setup.fin_weight_ratio(loop)))
        K, gamma = mixed_sensitivity(setup.models[loop], loop, settings, setup.dt, setup.where)
        ap = LTIAutopilot(
            setup.trim,
            setup.dt,
            setup.fin_limit,
            spec=LOOPS[loop],
            controller=K,
            error_max=settings["error_max"],
            reference_rate=settings["reference_rate"],
            reference_time_constant=settings["reference_time_constant"],
            method="hinf",
            where=setup.where,
        )
        ap.declared = cls.parameters[loop]
        ap.settings = dict(settings)
        ap.gamma = gamma
        return ap
