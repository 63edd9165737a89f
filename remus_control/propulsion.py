"""The thrust a run's propulsion commands: the speed's trim thrust, and in a dive the buoyancy's pull.

The autopilots command the fins; the thrust is set beside them, from the mission's plan
(the commanded speed and depth), not fed back:

- the trim thrust of the speed commanded from each time on (a speed profile steps it);
- with ``[reference] dive_thrust = s`` (a share in [0, 1]), also that share of the net
  buoyancy's pull along the commanded path while the depth reference moves against it,
  ``s max(0, (B - W) w_r / u)`` (N), with ``w_r`` the depth reference model's rate (m/s,
  down positive: :mod:`remus_control.autopilots.shaper`, the same function the autopilot
  runs, at the gains it has at the commanded speed) and ``u`` the commanded speed (m/s).

Why the second term: Prestero's REMUS is 7 N buoyant. At constant thrust it slows in a dive
(the buoyancy's component along the path pulls back) and its stern plane, already near
its limit to hold the nose up, loses force with the square of the speed: at the 1.25 m/s
trim thrust a steady 0.05 m/s dive slows to 1.14 m/s and needs -12.9 deg of the
13.6 available, a 0.1 m/s dive has no trim within the fins at all. Held at 1.25 m/s by
0.6 N more, the 0.1 m/s dive needs -10.5 deg (``remus-control trim`` with and without
``--thrust``). Climbing, the same pull speeds the vehicle up and gives it authority, so
no thrust is taken away. The design's own vehicle gives ``B - W`` (a plant that differs,
as in Monte Carlo, gets the nominal law). A share below 1 lets a fast dive slow a little:
``depth_heading_lqr`` flies 0.75, as at 1 the quicker 10 m dive's levelling-off disturbs the
held heading past its 30 s bound (the roll the propeller torque holds turns pitch rate into
heading rate).

With ``[reference] fin_reserve_deg = T`` the propulsion also keeps fin in hand: a run whose
level-flight fin command at the start leaves less than ``min(T, r_n)`` deg (``r_n``: what the
design vehicle's trim leaves at the commanded speed; the command is the one the autopilot
holds level flight with, the trim fin less any misalignment) is flown faster, at
``u sqrt(|c| / (limit - min(T, r_n)))`` with ``|c|`` its largest fin command (deg): the speed at
which that command, if it falls with the square of the speed as the fin moments grow, would
leave as much as the design vehicle has (:func:`reserve_speed`), at most the envelope's top
speed. Why: a plant heavier on the fins than the design's (more buoyancy, a misaligned stern
plane) slows in the dive, its stern plane saturates holding the nose up and the dive runs
away (``depth_heading_lqr``'s Monte Carlo: 15 of the 18 runs with under 1 deg to spare
failed). The design vehicle itself is never flown faster.
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import numpy as np

from .autopilots.schedule import Scheduled, interpolation_weights
from .autopilots.shaper import SHAPER_LAYOUT, SHAPER_STATE, Shaped, shaper_function
from .codegen import Loop
from .errors import DesignError, TrimError
from .loops import FIN_NAMES, LOOPS, REFERENCE_NAMES
from .model import INPUT_INDEX, STATE_NAMES
from .trim import trim

__all__ = ["thrust_profile", "reference_rate", "dive_thrust", "dive_share", "reserve_speed", "nominal_reserve"]


def _speed_thrusts(plant, profile, depth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (s), commanded speeds (m/s) and their trim thrusts (N) of a speed profile."""
    times = np.array([float(t) for t, _ in profile])
    speeds = np.array([float(s) for _, s in profile])
    thrusts = []
    for s in speeds:
        try:
            thrusts.append(trim(plant, float(s), depth=depth).u[INPUT_INDEX["X_prop"]])
        except TrimError as exc:
            raise TrimError(f"no trim at the commanded {s} m/s: {exc}", exc.condition, exc.closest, detail=exc.detail) from None
    return times, speeds, np.array(thrusts)


def _held(times: np.ndarray, values: np.ndarray, t) -> np.ndarray:
    """``values[k]`` from ``times[k]`` on (the first before it)."""
    return values[np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)]


def _reference_part(ap):
    """The depth :class:`Shaped` wrapper or the gain schedule inside ``ap`` (through filters, combinations, a
    heading shaper; a stand-in such as a recorder or a compiled export names what it stands for as ``source``), or None."""
    ap = ap.__dict__.get("source", ap)
    if isinstance(ap, Scheduled) or (isinstance(ap, Shaped) and ap.loop == "depth"):
        return ap
    parts = (ap.__dict__.get(name) for name in ("inner", "depth"))
    return next((found for part in parts if part is not None and (found := _reference_part(part)) is not None), None)


def reference_rate(ap, speed: float) -> tuple[float, float] | None:
    """Rate limit (m/s) and bandwidth (rad/s) of ``ap``'s depth reference model at ``speed`` (m/s), or None.

    A gain schedule's members each have their own rate (scaled with the fin authority at
    their trim); they are interpolated at ``speed`` as the autopilot interpolates them.
    """
    part = _reference_part(ap)
    if isinstance(part, Scheduled):
        shapers = [_reference_part(m) for m in part.members]
        if any(s is None for s in shapers):
            return None
        if not all(isinstance(s, Shaped) for s in shapers):  # members behind one schedule of reference models
            return reference_rate(shapers[0], speed)
        w = interpolation_weights(part.speeds, speed)
        return float(sum(wi * s.rate for wi, s in zip(w, shapers))), shapers[0].omega
    return None if part is None else (part.rate, part.omega)


def dive_share(design) -> float:
    """``[reference] dive_thrust``: the share of the buoyancy's pull along a dive made up by thrust (0: none)."""
    return float(design.reference.get("dive_thrust") or 0.0) if design.reference else 0.0


def nominal_reserve(design, speed: float, depth: float) -> float:
    """The fin (deg) the design vehicle's trim at ``speed`` (m/s) and ``depth`` (m) leaves: the smaller over both fins
    of limit - |trim fin|; 0 where it has no admissible trim (then there is no reserve of its to restore)."""
    try:
        start = trim(design.vehicle(), float(speed), depth=float(depth))
    except TrimError:
        return 0.0
    limit = float(design.actuator["fin_limit_deg"])
    return min(limit - abs(float(np.degrees(start.u[INPUT_INDEX[f]]))) for f in FIN_NAMES)


def reserve_speed(design, speed: float, reserve_deg: float, depth: float) -> float:
    """The speed (m/s) the propulsion flies a run commanded at ``speed`` whose start leaves ``reserve_deg`` of fin.

    ``speed`` itself unless ``[reference] fin_reserve_deg = T`` is set and ``reserve_deg`` is below
    ``min(T, r_n)`` (``r_n``: :func:`nominal_reserve` at ``speed``); then
    ``speed sqrt((limit - reserve_deg) / (limit - min(T, r_n)))``, at most the envelope's top speed
    (and never below ``speed``). See the module.
    """
    wanted = float(design.reference.get("fin_reserve_deg") or 0.0) if design.reference else 0.0
    if wanted <= 0.0 or reserve_deg >= wanted:
        return float(speed)
    target = min(wanted, nominal_reserve(design, speed, depth))
    if reserve_deg >= target:
        return float(speed)
    limit = float(design.actuator["fin_limit_deg"])
    faster = float(speed) * math.sqrt((limit - reserve_deg) / (limit - target))
    return max(float(speed), min(faster, float(design.envelope["speed_max_m_s"])))


@cache
def _reference_loop() -> Loop:
    """The depth reference model as a compiled loop: state the model's, per sample its rate limit, fixed the rest.

    ``fixed`` = (sample time s, bandwidth rad/s, start depth m, commanded depth m); the
    output of each sample is the reference's new rate ``w_r`` (m/s).
    """
    f = shaper_function()
    xs, rate, fixed = ca.SX.sym("xs", SHAPER_STATE.size), ca.SX.sym("rate"), ca.SX.sym("fixed", 4)
    y = ca.SX.zeros(len(STATE_NAMES))
    y[STATE_NAMES.index("z")] = fixed[2]
    ref = ca.SX.zeros(len(REFERENCE_NAMES))
    ref[REFERENCE_NAMES.index(LOOPS["depth"].reference)] = fixed[3]
    gains = ca.vertcat(*[{"h": fixed[0], "omega": fixed[1], "rate": rate}[k] for k in SHAPER_LAYOUT.names])
    xn = f(xs, y, ref, gains)[0]
    body = ca.Function("remus_reference_run", [xs, rate, fixed], [xn, xn[SHAPER_STATE.index("w_r")]])
    return Loop(body)


def dive_thrust(share: float, net_buoyancy: float, z0: float, z_cmd: float, dt: float, rates, omega: float, speeds):
    """The added thrust (N) of each sample of ``dt`` s: ``share x max(0, (B - W) w_r / u)``.

    The reference model starts at depth ``z0`` and goes to ``z_cmd`` (m); ``rates`` is its
    rate limit (m/s) and ``speeds`` the commanded speed (m/s) of each sample.
    """
    rates = np.asarray(rates, float)
    _, w_r, _ = _reference_loop().run(np.zeros(SHAPER_STATE.size), rates, [dt, omega, z0, z_cmd])
    return np.maximum(0.0, share * net_buoyancy * w_r[:, 0] / np.asarray(speeds, float))


def thrust_profile(design, ap, plant, x0, ref, duration: float, *, speed_profile=None, speed=None, thrust=None):
    """Thrust (N): a number, or a function of time held over each plant step (see the module).

    Parameters
    ----------
    design : Design
        Its ``[reference] dive_thrust`` (the share of the pull made up) and vehicle (the net buoyancy the law assumes).
    ap : Autopilot
        The autopilot flown (its depth reference model's rate and bandwidth).
    plant : Vehicle
        The vehicle flown (the trim thrusts).
    x0, ref : array_like
        Start state (12) and references (depth m, heading rad).
    duration : float
        Length of the run (s).
    speed_profile : sequence of (t, speed), optional
        Commanded speed from each time on (each one's trim thrust is found here); default
        ``speed`` (m/s) throughout, at its trim thrust ``thrust`` (N).
    """
    z = float(np.asarray(x0)[STATE_NAMES.index("z")])
    if speed_profile:
        times, speeds, thrusts = _speed_thrusts(plant, speed_profile, z)
    else:
        times, speeds, thrusts = np.zeros(1), np.array([float(speed)]), np.array([float(thrust)])
    share = dive_share(design)
    if not share:
        return float(thrusts[0]) if len(times) == 1 else (lambda t: _held(times, thrusts, t))
    models = [reference_rate(ap, float(s)) for s in speeds]
    if any(m is None for m in models):
        raise DesignError("key 'reference.dive_thrust' needs the autopilot's depth reference model", where=design.path)
    v = design.vehicle()
    n = int(np.ceil(duration / ap.dt)) + 1
    sample_t = np.arange(n) * ap.dt
    segment = _held(times, np.arange(len(times)), sample_t)  # which commanded speed each sample flies at
    rates = np.array([m[0] for m in models])[segment]
    z_cmd = float(ref[REFERENCE_NAMES.index(LOOPS["depth"].reference)])
    added = dive_thrust(share, v.B - v.W, z, z_cmd, ap.dt, rates, models[0][1], speeds[segment])

    def profile_at(t):
        t = np.asarray(t, float)
        k = np.clip(np.floor(t / ap.dt + 1e-9).astype(int), 0, n - 1)
        return _held(times, thrusts, t) + added[k]

    return profile_at
