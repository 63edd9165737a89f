"""Depth command shaping: the depth reference an autopilot tracks, rate-limited and smoothed.

A REMUS at 1.5 m/s has about 4.5 deg of nose-up stern plane left beyond its trim (1.3 deg
at 1.25 m/s). A depth loop that sees a 0.5 m step at once pitches the nose down hard
with the strong side of the fin and then cannot pull out again with the weak side: the
step overshoots by 25 % (`depth_heading_lqr`) while a 5 m step, flown at the loop's command limit, does not.
:class:`Shaped` puts a reference model in front of any depth autopilot (every method):
a critically damped second-order filter of bandwidth ``omega`` whose rate is limited to
``rate`` (m/s), started at the measured depth,

    a   = omega^2 (z_cmd - z_r) - 2 omega w_r
    w_r <- sat(w_r + h a, rate)          (h: the sample time)
    z_r <- z_r + h w_r

and the autopilot tracks ``z_r``. It is outside the feedback loop, so loop margins do
not change; ``linear()`` is the filter (rate limit inactive) in series with the law.
With ``[schedule] authority_aware = true`` the rate of each scheduled member is scaled
with the stern-plane authority left at its trim, like the method's own command limit.
The heading reference passes unchanged, unless ``[reference] heading_rate_deg_s`` is set:
then a second model of the same form shapes it (``loop="heading"``, started at the
measured heading, the error to the command wrapped to +-180 deg, rate limited to
``heading_rate_deg_s``), so a large heading step is flown as a turn at a bounded rate.
Why: a law that sees a 45 deg error at once saturates the rudder, and a vehicle whose yaw
damping is weaker than its design model's (Prestero's unadjusted coefficients: Nrr and Yvv
a tenth) spins up past 40 deg/s, loses its speed and circles for good.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..actuators import NO_LIMIT
from ..layout import Layout
from ..loops import FIN_NAMES, LOOPS, REFERENCE_NAMES
from ..model import STATE_NAMES
from .base import Autopilot, Wrapper, sat, step_function, step_symbols, symbol_kind

if TYPE_CHECKING:  # python-control costs ~1 s to import: it is imported where a model is built, not to read a design
    import control

__all__ = ["Shaped", "SHAPER_LAYOUT", "SHAPER_STATES", "shaper_function"]

#: The shaper's numbers: sample time (s), bandwidth (rad/s), rate limit (m/s; heading: rad/s).
SHAPER_LAYOUT = Layout("h", "omega", "rate")
#: Each loop's shaper state: started (0 before the first sample, then 1), the shaped reference
#: (z_r m, psi_r rad) and its rate (w_r m/s, r_r rad/s).
SHAPER_STATES = {"depth": Layout("started", "z_r", "w_r"), "heading": Layout("started", "psi_r", "r_r")}
#: The depth shaper's state (the one every ``[reference]`` has).
SHAPER_STATE = SHAPER_STATES["depth"]


@cache
def _shaper_jacobians(loop: str = "depth") -> ca.Function:
    """``(xs, y, ref, gains) -> (A, B, C, D)`` of the loop's reference model about ``xs`` (``started`` held at 1)."""
    layout = SHAPER_STATES[loop]
    xs, y = ca.SX.sym("xs", layout.size), ca.SX.sym("y", len(STATE_NAMES))
    r, g = ca.SX.sym("ref", len(REFERENCE_NAMES)), ca.SX.sym("gains", SHAPER_LAYOUT.size)
    xn, out = shaper_function(loop)(xs, y, r, g)
    keep = [layout.index(n) for n in layout.names if n != "started"]  # ``started`` stays 1
    xn = xn[keep]
    dx, dout = ca.jacobian(xn, xs)[:, keep], ca.jacobian(out, xs)[:, keep]
    return ca.Function("shaper_jacobians", [xs, y, r, g], [dx, ca.jacobian(xn, r), dout, ca.jacobian(out, r)])


@cache
def shaper_function(loop: str = "depth") -> ca.Function:
    """``(xs, y, ref, gains) -> (xs_next, ref_shaped)``: one sample of the loop's reference model.

    The heading's error to its command is wrapped to +-pi, so the shaped heading turns the short way.
    """
    layout = SHAPER_STATES[loop]
    _, value, rate = layout.names
    xs, y = ca.SX.sym("xs", layout.size), ca.SX.sym("y", len(STATE_NAMES))
    ref, g = ca.SX.sym("ref", len(REFERENCE_NAMES)), ca.SX.sym("gains", SHAPER_LAYOUT.size)
    s, k = layout.split(xs), SHAPER_LAYOUT.split(g)
    k_ref = REFERENCE_NAMES.index(LOOPS[loop].reference)
    started = s["started"] > 0.5
    x_r = ca.if_else(started, s[value], y[LOOPS[loop].tracked_index])  # the first sample starts at the measured value
    v_r = ca.if_else(started, s[rate], 0)
    error = ref[k_ref] - x_r
    if loop == "heading":
        error = ca.atan2(ca.sin(error), ca.cos(error))
    a = k["omega"] ** 2 * error - 2 * k["omega"] * v_r
    v_next = sat(v_r + k["h"] * a, k["rate"])
    x_next = x_r + k["h"] * v_next
    shaped = ca.vertcat(*[x_next if i == k_ref else ref[i] for i in range(len(REFERENCE_NAMES))])
    return ca.Function(
        f"{loop}_shaper",
        [xs, y, ref, g],
        [ca.vertcat(1, x_next, v_next), shaped],
        ["xs", "y", "ref", "gains"],
        ["xs_next", "ref_shaped"],
    )


class Shaped(Wrapper):
    """An autopilot whose depth (or heading) reference passes a rate-limited second-order reference model first.

    Parameters
    ----------
    inner : Autopilot
        Any autopilot closing the loop (compiled or stepped from Python).
    rate : float
        Largest rate of the shaped reference (m/s; heading rad/s).
    omega : float
        Bandwidth of the reference model (rad/s; critically damped).
    loop : str
        ``"depth"`` (default) or ``"heading"``: the reference it shapes.
    """

    def __init__(self, inner: Autopilot, rate: float, omega: float, loop: str = "depth"):
        super().__init__(inner.trim, inner.dt, inner.fin_limit)
        self.inner, self.rate, self.omega, self.loop = inner, float(rate), float(omega), loop
        self.loops, self.method, self.settings, self.declared = inner.loops, inner.method, inner.settings, inner.declared
        self.limits = inner.limits
        self.joint = getattr(inner, "joint", False)
        self.shaper_gains = SHAPER_LAYOUT.pack(h=inner.dt, omega=omega, rate=rate)
        self.shaper_x0 = np.zeros(SHAPER_STATES[loop].size)
        self._compose()

    def _compose(self) -> None:
        inner, loop = self.inner, self.loop
        if inner.casadi_step is None:
            self.stepped_from_python()
            return
        ns = SHAPER_STATES[loop].size
        self.gain_layout = Layout(("inner", len(inner.gains)), ("shaper", SHAPER_LAYOUT.size))
        xc, y, ref, g = step_symbols(ns + inner.n_state, self.gain_layout, symbol_kind(inner.casadi_step))
        gs = self.gain_layout.split(g)
        xs, shaped = shaper_function(loop)(xc[:ns], y, ref, gs["shaper"])
        xi, cmd = inner.casadi_step(xc[ns:], y, shaped, gs["inner"])
        self.casadi_step = step_function(f"ref_{inner.casadi_step.name()}", xc, y, ref, g, ca.vertcat(xs, xi), cmd)
        self.gains = self.gain_layout.pack(inner=inner.gains, shaper=self.shaper_gains)
        self.xc0 = np.concatenate([self.shaper_x0, inner.xc0])

    def reset(self) -> None:
        super().reset()
        self.inner.reset()
        self.xs = np.array(self.shaper_x0, float)

    def step(self, y, ref) -> np.ndarray:
        if self.casadi_step is not None:
            return super().step(y, ref)
        if self.xc is None:
            self.reset()
        xs, shaped = shaper_function(self.loop)(self.xs, np.asarray(y, float), np.asarray(ref, float), self.shaper_gains)
        self.xs = np.array(xs).ravel()
        return self.inner.step(y, np.array(shaped).ravel())

    def parameters(self) -> dict:
        out = dict(self.inner.parameters())
        if self.loop == "depth":
            out["reference"] = dict(out.get("reference", {}), depth_rate_m_s=self.rate, depth_bandwidth_rad_s=self.omega)
        else:
            mine = {"heading_rate_deg_s": float(np.degrees(self.rate)), "heading_bandwidth_rad_s": self.omega}
            out["reference"] = dict(out.get("reference", {}), **mine)
        return out

    @property
    def linearisation_state(self) -> np.ndarray:
        layout = SHAPER_STATES[self.loop]
        _, value, rate = layout.names
        started = layout.pack(started=1.0, **{value: self.trim.x[LOOPS[self.loop].tracked_index], rate: 0.0})
        return np.concatenate([started, self.inner.linearisation_state]) if self.casadi_step is not None else started

    def trim_command(self) -> np.ndarray:
        return self.inner.trim_command()

    def __getattr__(self, name):
        # the loops of a combined ``inner``: the shaped loop keeps the shaper, the other has none
        inner = self.__dict__.get("inner")
        if name in LOOPS and inner is not None and hasattr(inner, name):
            part = getattr(inner, name)
            return Shaped(part, self.rate, self.omega, self.loop) if name == self.__dict__.get("loop") else part
        raise AttributeError(name)

    def shaper_linear(self) -> control.StateSpace:
        """The reference model with its rate limit inactive: inputs the references, outputs the shaped references."""
        import control

        gains = np.array(self.shaper_gains, float)
        gains[SHAPER_LAYOUT.index("rate")] = NO_LIMIT
        y0 = self.trim.x
        r0 = np.array([y0[LOOPS[name].tracked_index] for name in LOOPS])
        xs = self.linearisation_state[: SHAPER_STATES[self.loop].size]
        A, B, C, D = (np.array(m) for m in _shaper_jacobians(self.loop)(xs, y0, r0, gains))
        return control.ss(A, B, C, D, self.dt, inputs=list(REFERENCE_NAMES), outputs=list(REFERENCE_NAMES), name="shaper")

    def linear(self) -> control.StateSpace:
        """The reference model in series with the law: inputs the references and the 12 measurements, outputs the fins."""
        import control

        K, S = self.inner.linear(), self.shaper_linear()
        nr, nk = len(REFERENCE_NAMES), K.nstates
        Br, By = K.B[:, :nr], K.B[:, nr:]
        Dr, Dy = K.D[:, :nr], K.D[:, nr:]
        A = np.block([[S.A, np.zeros((S.nstates, nk))], [Br @ S.C, K.A]])
        B = np.block([[S.B, np.zeros((S.nstates, By.shape[1]))], [Br @ S.D, By]])
        C = np.hstack([Dr @ S.C, K.C])
        D = np.hstack([Dr @ S.D, Dy])
        return control.ss(
            A, B, C, D, self.dt, inputs=list(REFERENCE_NAMES + STATE_NAMES), outputs=list(FIN_NAMES), name=f"{K.name}+shaper"
        )
