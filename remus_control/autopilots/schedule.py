"""Gain scheduling on the measured surge speed: one design method, designed at the trim of every scheduled speed.

A :class:`Scheduled` autopilot holds one member per speed of the schedule, each the
design's method (with its Kalman filter, and its companion for a single-loop design)
built at that speed's own trim: trim -> linearise -> design, as at the design speed.
The members share one structure, so their gains (feedback gains, trim fins, trim pitch,
the filter's matrices, limits) are vectors of one layout. At run time the gains are
interpolated piecewise-linearly on the *measured* surge speed ``u`` (clamped to the
grid), inside the compiled step: the command is a continuous function of ``u``, so
crossing a grid point moves the fins by nothing more than the speed change itself
would (bumpless; ``tests/test_schedule.py`` shows it). Members whose structure differs (an
H-infinity controller's order changes with the plant) cannot be interpolated (nor can
two realisations of different controllers): every member runs, each with its own state,
and their commands are blended with the same weights, compiled (the linear MPC's
members too: each has its own QP). The wrappers in front of such laws (the Kalman
filter, the reference models: ``rewrap``) have one structure, so they stay interpolated
and are shared: one filter and one shaped reference around *one* blend of the laws, whose
integrators then integrate the same error (:func:`_shared_wrappers`). An autopilot stepped
from Python (the nonlinear MPC) does the same from Python.

For analysis the schedule is *frozen* (:meth:`Scheduled.frozen`): at a speed, the
member-structured autopilot with the interpolated gains (or, for a blended member, the
weighted sum of the two neighbours' linear laws) and that speed's trim. Margins at the
scheduled speeds and at the midpoints between them are those frozen loops on the plant
at the same speed, the standard frozen-gain check of a gain schedule.
"""

from __future__ import annotations

import copy
import math

import casadi as ca
import numpy as np

from ..errors import DesignError, TrimError
from ..loops import REFERENCE_NAMES
from ..model import INPUT_INDEX, STATE_INDEX, STATE_NAMES
from ..trim import trim
from .base import Autopilot, Wrapper, on_measured_speed, step_function, symbol_kind

__all__ = ["Scheduled", "interpolation_weights", "blend", "REACHABLE_TOL"]

#: Rank tolerance (a lower bound on the reciprocal condition number) of the blend's reachable part. 1e-10 kept the
#: integrators' difference of depth_heading_hinf's sampled laws at some midpoints (their weight's slow pole, near 1, is
#: nearly but not exactly shared by the neighbours, and the staircase could not tell the two apart); at 1e-7 it goes at
#: every midpoint, the blend's response unchanged to 4e-9 relative, the MPC's blends bit for bit as at 1e-10.
REACHABLE_TOL = 1e-7


def interpolation_weights(grid, speed: float) -> np.ndarray:
    """Weights of the grid's members at ``speed`` (piecewise linear, clamped to the grid; they sum to 1)."""
    grid = np.asarray(grid, float)
    s = float(np.clip(speed, grid[0], grid[-1]))
    w = np.zeros(len(grid))
    k = int(np.clip(np.searchsorted(grid, s, side="right") - 1, 0, len(grid) - 2)) if len(grid) > 1 else 0
    if len(grid) == 1:
        w[0] = 1.0
        return w
    a = (s - grid[k]) / (grid[k + 1] - grid[k])
    w[k], w[k + 1] = 1.0 - a, a
    return w


class Scheduled(Autopilot):
    """Members designed at the trims of ``speeds`` (m/s), interpolated on the measured surge speed.

    Parameters
    ----------
    speeds : sequence of float
        Increasing scheduled speeds.
    members : sequence of Autopilot
        One per speed, of one structure (same method, loops, filter, companion).
    design_speed : float
        The speed whose member stands for the design where one trim is needed (its trim, its sample time).
    trim_at : callable
        ``trim_at(speed) -> TrimPoint``: the trim a frozen copy at another speed is analysed at.
    """

    def __init__(self, speeds, members, design_speed: float, trim_at):
        speeds = [float(s) for s in speeds]
        if sorted(speeds) != speeds or len(set(speeds)) != len(speeds):
            raise ValueError("scheduled speeds must increase")
        members = _shared_wrappers(speeds, list(members), design_speed, trim_at)
        base = members[int(np.argmin(np.abs(np.asarray(speeds) - design_speed)))]
        super().__init__(base.trim, base.dt, base.fin_limit)
        self.speeds, self.members, self.base, self.trim_at = speeds, list(members), base, trim_at
        self.loops, self.method, self.settings, self.declared = base.loops, base.method, base.settings, base.declared
        self.limits = base.limits
        self.companion_of = getattr(base, "companion_of", None)
        same = _same_structure(members)
        self.interpolated = same
        if base.casadi_step is not None and not same and all(m.casadi_step is not None for m in members):
            self._compose_blend()
        elif base.casadi_step is not None and same:
            table = np.array([m.gains for m in members], float)
            n, ng = table.shape
            # entries every member has alike (the one blend of laws that wrappers share) are kept once and read,
            # not interpolated; the others are interpolated, member after member
            spread = np.ptp(table, axis=0)
            vary, const = [int(k) for k in np.flatnonzero(spread > 0)], [int(k) for k in np.flatnonzero(spread == 0)]
            nv, nc = len(vary), len(const)
            kind = symbol_kind(base.casadi_step)
            xc, y = kind.sym("xc", base.n_state), kind.sym("y", len(STATE_NAMES))
            ref, g = kind.sym("ref", len(REFERENCE_NAMES)), kind.sym("gains", n + nc + n * nv)
            grid, rows = g[:n], ca.reshape(g[n + nc :], nv, n)  # column i: member i's varying gains
            mixed = on_measured_speed(y, grid, rows)
            gains = kind.zeros(ng)
            if nc:
                gains[const] = g[n : n + nc]
            if nv:
                gains[vary] = mixed
            xn, cmd = base.casadi_step(xc, y, ref, gains)
            self.casadi_step = step_function(f"sched{n}_{base.casadi_step.name()}", xc, y, ref, g, xn, cmd)
            self.gains = np.concatenate([speeds, table[0, const], table[:, vary].ravel()])
            self.xc0 = np.array(base.xc0, float)
            self.shared_index, self.varying_index = const, vary  # where the gains vector's entries come from
        else:
            self.stepped_from_python()

    def _compose_blend(self) -> None:
        """Members of different structure (H-infinity controllers of different order): every member runs,
        each with its own state, and their commands are blended with the interpolation weights (compiled)."""
        members, n = self.members, len(self.members)
        nx = [m.n_state for m in members]
        ng = [len(m.gains) for m in members]
        kind = symbol_kind(*(m.casadi_step for m in members))
        xc, y = kind.sym("xc", sum(nx)), kind.sym("y", len(STATE_NAMES))
        ref, g = kind.sym("ref", len(REFERENCE_NAMES)), kind.sym("gains", n + sum(ng))
        grid = g[:n]
        u = ca.fmin(ca.fmax(y[STATE_INDEX["u"]], grid[0]), grid[n - 1])
        w = [1 - ca.fmin(ca.fmax((u - grid[0]) / (grid[1] - grid[0]), 0), 1)]
        for i in range(1, n):
            up = ca.fmin(ca.fmax((u - grid[i - 1]) / (grid[i] - grid[i - 1]), 0), 1)  # rising edge from i-1
            down = ca.fmin(ca.fmax((grid[i + 1] - u) / (grid[i + 1] - grid[i]), 0), 1) if i < n - 1 else 1
            w.append(up * down if i < n - 1 else up)
        xs, cmd, ox, og = [], 0, 0, n
        for m, k, j, wi in zip(members, nx, ng, w):
            xn, c = m.casadi_step(xc[ox : ox + k], y, ref, g[og : og + j])
            xs.append(xn)
            cmd = cmd + wi * c
            ox, og = ox + k, og + j
        self.casadi_step = step_function(f"blend{n}_{self.base.casadi_step.name()}", xc, y, ref, g, ca.vertcat(*xs), cmd)
        self.gains = np.concatenate([self.speeds, *[m.gains for m in members]])
        self.xc0 = np.concatenate([m.xc0 for m in members])
        self.limits = ()

    def reset(self) -> None:
        super().reset()
        for m in self.members:
            m.reset()

    def step(self, y, ref) -> np.ndarray:
        if self.casadi_step is not None:
            return super().step(y, ref)
        w = interpolation_weights(self.speeds, float(y[STATE_INDEX["u"]]))
        cmds = [m.step(y, ref) for m in self.members]  # every member keeps its own state
        return sum(wi * c for wi, c in zip(w, cmds))

    def linear(self):
        """The frozen law at the design speed (see :meth:`frozen`)."""
        return self.frozen(None).linear()

    def frozen(self, speed: float | None) -> Autopilot:
        """The schedule frozen at ``speed`` (None: the design speed's member as it is): gains interpolated there, its trim.

        For a compiled member the copy carries the interpolated gains vector; for a blended
        (MPC) member, ``linear()`` is the weighted sum of the two neighbours' laws.
        """
        if speed is None:
            return self.base
        w = interpolation_weights(self.speeds, speed)
        members, weights = [m for m, wi in zip(self.members, w) if wi > 0], [wi for wi in w if wi > 0]
        if self.casadi_step is not None and self.interpolated:
            return blend(members, weights, self.trim_at(speed))
        return _Blend(members, weights, self.trim_at(speed))

    def parameters(self) -> dict:
        out = dict(self.base.parameters())
        out["schedule_speeds_m_s"] = list(self.speeds)
        return out

    def __getattr__(self, name):
        # a combined schedule's loops (``depth``/``heading``): the base member's, for code that
        # asks; analysis freezes the schedule first
        if name in ("depth", "heading") and "base" in self.__dict__ and hasattr(self.__dict__["base"], name):
            return getattr(self.__dict__["base"], name)
        raise AttributeError(name)


def _same_structure(members) -> bool:
    """One compiled step (by name) with gains and states of one size: the gains can be interpolated."""
    base = members[0]
    if base.casadi_step is None or any(m.casadi_step is None for m in members):
        return False
    return (
        all(m.casadi_step.name() == base.casadi_step.name() for m in members)
        and len({len(m.gains) for m in members}) == 1
        and len({m.n_state for m in members}) == 1
    )


def _shared_wrappers(speeds, members, design_speed, trim_at) -> list:
    """Members whose law cannot be interpolated (H-infinity orders, the linear MPC's QPs) but that sit behind
    wrappers that can (the Kalman filter, the reference models): the wrappers stay one per member, their numbers
    interpolated on the measured speed, around *one* schedule of the laws, blended. So the blended laws see one
    filtered state and one shaped reference, and their integrators integrate the same error: the difference of two
    members' integrators is constant (zero) instead of a mode of its own that two filters' estimates drift."""
    if _same_structure(members) or not all(isinstance(m, Wrapper) and m.casadi_step is not None for m in members):
        return members
    if len({type(m) for m in members}) != 1 or not all(m.inner.casadi_step is not None for m in members):
        return members
    inner = Scheduled(speeds, [m.inner for m in members], design_speed, trim_at)
    return [m.rewrap(inner) for m in members]


def blend(members, weights, trim) -> Autopilot:
    """A copy of the first member whose every number is the weighted sum of the members' (gains, sub-loops, filter).

    The members share one structure, so this is the autopilot the compiled schedule runs
    at these weights: its ``linear()`` (and each loop's part) is the frozen law.
    """
    out = copy.copy(members[0])
    out.trim = trim
    mix = lambda values: sum(w * np.asarray(v, float) for w, v in zip(weights, values))  # noqa: E731
    if len(getattr(out, "gains", ())):
        out.gains = mix([m.gains for m in members])
    for attr in ("depth", "heading", "inner"):
        if isinstance(out.__dict__.get(attr), Scheduled):  # the one schedule the wrappers share: frozen at this speed
            out.__dict__[attr] = out.__dict__[attr].frozen(float(trim.x[STATE_INDEX["u"]]))
        elif isinstance(out.__dict__.get(attr), Autopilot):
            out.__dict__[attr] = blend([m.__dict__[attr] for m in members], weights, trim)
    if "filter_gains" in out.__dict__:
        out.filter_gains = mix([m.filter_gains for m in members])
        out.filters = {
            lp: {k: mix([m.filters[lp][k] for m in members]) if isinstance(v, np.ndarray) else v for k, v in f.items()}
            for lp, f in out.filters.items()
        }
    return out


class _Blend(Autopilot):
    """A weighted sum of autopilots (the frozen schedule of members stepped from Python)."""

    def __init__(self, members, weights, trim):
        base = members[0]
        super().__init__(trim, base.dt, base.fin_limit)
        self.members, self.weights = members, weights
        self.loops, self.method, self.settings, self.declared = base.loops, base.method, base.settings, base.declared
        self.stepped_from_python()

    def reset(self) -> None:
        for m in self.members:
            m.reset()

    def step(self, y, ref) -> np.ndarray:
        return sum(w * m.step(y, ref) for w, m in zip(self.weights, self.members))

    def linear(self):
        """The weighted sum of the members' laws, without its part no input reaches (``slycot.tb01pd``, job C).

        Members behind one filter and one reference model integrate the same error, so the difference of their
        integrators is unreachable: constant, zero from the start, in the compiled blend too. Left in, it is an
        eigenvalue at 1 of every closed loop, which reads as a loop on the edge of stability when it is not.
        """
        import control
        import slycot

        lins = [m.linear() for m in self.members]
        out = self.weights[0] * lins[0]
        for w, lin in zip(self.weights[1:], lins[1:]):
            out = out + w * lin
        first = lins[0]
        n, m, p = out.nstates, out.ninputs, out.noutputs
        A, B, C = out.A, out.B, out.C
        if n:
            Bw, Cw = np.zeros((n, max(m, p))), np.zeros((max(1, m, p), n))
            Bw[:, :m], Cw[:p] = B, C
            Ar, Br, Cr, nr = slycot.tb01pd(n, m, p, A.copy(), Bw, Cw, job="C", equil="N", tol=REACHABLE_TOL)
            A, B, C = Ar[:nr, :nr], Br[:nr, :m], Cr[:p, :nr]
        return control.ss(A, B, C, out.D, first.dt, inputs=first.input_labels, outputs=first.output_labels)


def schedule_of(design, method, vehicle, make) -> Scheduled:
    """A design's gain schedule: ``make(member design, trim)`` at the trim of every ``[schedule]`` speed, interpolated on
    the measured speed.

    With ``[schedule] authority_aware = true`` each member's depth command limit (the
    method's ``authority_keys``: the depth error or pitch command a dive is flown at)
    (and the ``[reference]`` depth rate) is scaled by the stern-plane authority left at its trim, ``fin limit - |trim
    delta_s|``, over the design speed's, at most 1, to the power ``[schedule] authority_exponent``
    (default 1): where less fin is left, the vehicle dives more gently and can still level off.

    Parameters
    ----------
    design : Design
    method : Method
        Its method (the registry's class: its ``authority_keys`` and parameter defaults).
    vehicle : Vehicle
        The design vehicle.
    make : callable
        ``make(design, trim_point)``: a member autopilot.
    """
    design_trim = design.trim_point(vehicle)
    depth = design_trim.x[STATE_INDEX["z"]]
    members = []
    for s in design.schedule:
        try:
            tp = trim(vehicle, s, depth=depth)
        except TrimError as exc:
            why = exc.detail or str(exc)
            raise DesignError(f"key 'schedule.speeds_m_s': no trim at {s} m/s: {why}", where=design.path) from None
        members.append(make(_authority_scaled(design, method, tp, design_trim), tp))
    return Scheduled(design.schedule, members, design.speed, lambda s: trim(vehicle, s, depth=depth))


def _authority_scaled(design, method, tp, design_trim):
    """The member design at trim ``tp``: its depth command limit (and reference depth rate) scaled by the stern-plane
    authority left there against the design trim's (the design itself when not authority-aware)."""
    key = method.authority_keys.get("depth")
    if not design.authority_exponent or "depth" not in design.loops:
        return design
    limit = math.radians(design.actuator["fin_limit_deg"])
    ds = INPUT_INDEX["delta_s"]
    ratio = min(1.0, max(0.05, (limit - abs(tp.u[ds])) / (limit - abs(design_trim.u[ds])))) ** design.authority_exponent
    changes = {}
    if key is not None:
        base = design.param(f"depth.{key}")
        if base is None:
            base = next(p.default for p in method.parameters["depth"] if p.key == key)
        changes[f"depth.{key}"] = base * ratio
    if design.reference:  # the depth command's rate limit too
        changes["reference.depth_rate_m_s"] = design.reference["depth_rate_m_s"] * ratio
    return design.with_params(changes) if changes else design
