"""Trim: steady straight, climbing/diving and turning flight of the nonlinear model.

Unknowns: the speed ``u`` (or the thrust ``X_prop``), ``v, w, phi, theta, delta_s,
delta_r``; given: the speed (or thrust), the depth rate, the yaw rate, and the
propeller torque ``K_prop`` of the vehicle. The body rates follow from the attitude
and the yaw rate (``[p q r] = T(phi, theta)^-1 [0 0 psi_dot]``), so seven equations
remain: the six body accelerations vanish and ``z' = depth_rate``. The residual
reported covers every derivative that must take its trim value: the six body
accelerations, ``z' - depth_rate``, ``phi'``, ``theta'`` and ``psi' - yaw_rate``.

Solved by Newton's method (casadi ``rootfinder``) on the one model; when Newton
fails or the solution breaks a limit (fin deflection, available thrust), a bounded
least-squares problem (casadi ``nlpsol``/ipopt) finds the closest admissible point
and a :class:`~remus_control.errors.TrimError` names the condition that failed.
"""

from __future__ import annotations

import html
import json
import math
import threading
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from .arguments import instance, number
from .errors import ArgumentError, TrimError
from .model import INPUT_NAMES, NPARAM, STATE_NAMES, model_parameters, symbolic
from .parameters import PARAMETER_INDEX
from .vehicle import Vehicle

__all__ = ["TrimPoint", "trim"]

#: Unknowns of the trim problem, in order (the first is u or X_prop by mode).
UNKNOWNS = ("u_or_X_prop", "v", "w", "phi", "theta", "delta_s", "delta_r")
TOL = 1e-9
#: Largest speed (and depth rate) a trim is asked for, m/s: beyond any AUV (REMUS 100: 2.6 m/s).
MAX_SPEED = 10.0


@dataclass(frozen=True)
class TrimPoint:
    """A trimmed operating point of the nonlinear model.

    Attributes
    ----------
    x : numpy.ndarray, shape (12,)
        Trim state (SI, rad); ``x, y, psi`` are 0 and ``z`` is the requested depth.
    u : numpy.ndarray, shape (4,)
        Trim inputs ``delta_s delta_r X_prop K_prop``.
    residual : float
        Euclidean norm of the derivatives that must vanish (see module docstring).
    fin_margins : dict
        ``{"delta_s": rad, "delta_r": rad}``: distance of each fin from its limit.
    depth_rate, yaw_rate : float
        Requested z' (m/s, positive down) and psi' (rad/s).
    vehicle : str
        Name of the parameter set.
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    fin_margins: dict
    depth_rate: float = 0.0
    yaw_rate: float = 0.0
    vehicle: str = ""

    @property
    def speed(self) -> float:
        """Surge speed u (m/s)."""
        return float(self.x[0])

    @property
    def thrust(self) -> float:
        """Propeller thrust X_prop (N)."""
        return float(self.u[2])

    @property
    def alpha(self) -> float:
        """Angle of attack atan2(w, u) (rad)."""
        return math.atan2(self.x[2], self.x[0])

    def to_dict(self) -> dict:
        """Plain numbers: SI/rad vectors and the readable figures in degrees."""
        d = {
            "vehicle": self.vehicle,
            "x": dict(zip(STATE_NAMES, map(float, self.x))),
            "u": dict(zip(INPUT_NAMES, map(float, self.u))),
            "residual": float(self.residual),
            "depth_rate_m_s": float(self.depth_rate),
            "yaw_rate_deg_s": math.degrees(self.yaw_rate),
            "speed_m_s": self.speed,
            "thrust_N": self.thrust,
            "K_prop_Nm": float(self.u[3]),
            "phi_deg": math.degrees(self.x[9]),
            "theta_deg": math.degrees(self.x[10]),
            "alpha_deg": math.degrees(self.alpha),
            "delta_s_deg": math.degrees(self.u[0]),
            "delta_r_deg": math.degrees(self.u[1]),
            "fin_margin_deg": {k: math.degrees(v) for k, v in self.fin_margins.items()},
        }
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    def _repr_html_(self) -> str:
        """A table for notebooks: the trim in the units a person reads."""
        d = self.to_dict()
        rows = [
            ("speed u", f"{self.speed:.4g} m/s"),
            ("depth rate / yaw rate", f"{self.depth_rate:+.3g} m/s / {d['yaw_rate_deg_s']:+.3g} deg/s"),
            ("alpha", f"{d['alpha_deg']:+.3f} deg"),
            ("roll phi / pitch theta", f"{d['phi_deg']:+.3f} / {d['theta_deg']:+.3f} deg"),
            ("stern plane delta_s", f"{d['delta_s_deg']:+.3f} deg (margin {d['fin_margin_deg']['delta_s']:.2f} deg)"),
            ("rudder delta_r", f"{d['delta_r_deg']:+.3f} deg (margin {d['fin_margin_deg']['delta_r']:.2f} deg)"),
            ("thrust X_prop", f"{self.thrust:.4g} N"),
            ("residual", f"{self.residual:.2e}"),
        ]
        body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
        return f"<table><caption>trim of {html.escape(self.vehicle)}</caption>{body}</table>"

    def summary(self) -> str:
        """Readable summary (degrees where a person reads angles)."""
        d = self.to_dict()
        lines = [
            f"trim of {self.vehicle}: u = {self.speed:.4f} m/s, z' = {self.depth_rate:+.3f} m/s, "
            f"psi' = {d['yaw_rate_deg_s']:+.3f} deg/s",
            f"  v = {self.x[1]:+.5f} m/s, w = {self.x[2]:+.5f} m/s, alpha = {d['alpha_deg']:+.3f} deg",
            f"  p q r = {self.x[3]:+.5f} {self.x[4]:+.5f} {self.x[5]:+.5f} rad/s",
            f"  phi = {d['phi_deg']:+.3f} deg, theta = {d['theta_deg']:+.3f} deg",
            f"  delta_s = {d['delta_s_deg']:+.3f} deg (margin {d['fin_margin_deg']['delta_s']:.2f} deg), "
            f"delta_r = {d['delta_r_deg']:+.3f} deg (margin {d['fin_margin_deg']['delta_r']:.2f} deg)",
            f"  X_prop = {self.thrust:.4f} N, K_prop = {self.u[3]:+.4f} N m",
            f"  residual = {self.residual:.2e}",
        ]
        return "\n".join(lines)


@cache
def _problem(mode: str) -> dict:
    """Residual function of the trim problem; ``mode`` is 'speed' or 'thrust'."""
    S = symbolic()
    z = ca.SX.sym("z", 7)
    par = ca.SX.sym("par", NPARAM + 4)  # p, given (speed or thrust), depth_rate, yaw_rate, depth
    p, given, zdot_d, psidot_d, depth = par[:NPARAM], par[NPARAM], par[NPARAM + 1], par[NPARAM + 2], par[NPARAM + 3]
    uu = given if mode == "speed" else z[0]
    Xprop = z[0] if mode == "speed" else given
    v, w, phi, theta, ds, dr = z[1], z[2], z[3], z[4], z[5], z[6]
    pp = -ca.sin(theta) * psidot_d
    qq = ca.sin(phi) * ca.cos(theta) * psidot_d
    rr = ca.cos(phi) * ca.cos(theta) * psidot_d
    Kprop = p[PARAMETER_INDEX["K_prop"]]
    x = ca.vertcat(uu, v, w, pp, qq, rr, 0, 0, depth, phi, theta, 0)
    u = ca.vertcat(ds, dr, Xprop, Kprop)
    xdot = S["f"](x, u, p, ca.DM.zeros(3))
    g = ca.vertcat(xdot[0:6], xdot[8] - zdot_d)
    full = ca.vertcat(xdot[0:6], xdot[8] - zdot_d, xdot[9], xdot[10], xdot[11] - psidot_d)
    gfun = ca.Function(f"trim_g_{mode}", [z, par], [g])
    return {
        "g": gfun,
        "state": ca.Function(f"trim_state_{mode}", [z, par], [x, u, full]),
        "newton": ca.rootfinder(f"trim_newton_{mode}", "newton", gfun, {"abstol": 1e-13, "max_iter": 50, "error_on_fail": False}),
        "nlp": {"x": z, "p": par, "f": ca.sumsqr(g)},
    }


#: casadi's Newton and IPOPT solvers keep one memory each: a second thread calling one mid-solve crashed the process.
_SOLVING = threading.Lock()


@cache
def _ipopt(mode: str):
    return ca.nlpsol(
        f"trim_ls_{mode}",
        "ipopt",
        _problem(mode)["nlp"],
        {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-14,
            "ipopt.max_iter": 500,
            "ipopt.bound_relax_factor": 0.0,
        },
    )


def trim(
    vehicle: Vehicle,
    speed: float | None = None,
    *,
    thrust: float | None = None,
    depth_rate: float = 0.0,
    yaw_rate: float = 0.0,
    depth: float = 20.0,
    closest: bool = True,
) -> TrimPoint:
    """Trim the nonlinear model.

    Parameters
    ----------
    vehicle : Vehicle
    speed : float, optional
        Surge speed u (m/s); the thrust is then an unknown (bounded by
        ``vehicle.X_prop_max``).
    thrust : float, optional
        Propeller thrust (N); the speed is then an unknown. With neither given,
        the vehicle's 1500 rpm thrust ``vehicle.X_prop`` is used.
    depth_rate : float
        Steady z' (m/s, positive down: a dive).
    yaw_rate : float
        Steady psi' (rad/s) of a turn.
    depth : float
        Depth of the trim state (m); the model has no depth dependence.
    closest : bool
        Search the closest admissible point when there is no trim (an IPOPT solve: the
        error's ``.closest``); False leaves it None, for a caller that keeps only ``.detail``
        (a campaign's INFEASIBLE run).

    Returns
    -------
    TrimPoint

    Raises
    ------
    ArgumentError
        Both speed and thrust given, or a value that is not finite or out of range
        (speed in (0, 10] m/s, thrust in (0, X_prop_max], |depth_rate| <= 10 m/s,
        |yaw_rate| <= pi rad/s).
    TrimError
        No admissible trim: fins beyond their limit, thrust beyond what the
        propeller gives, or no solution at all; ``.condition`` says which and
        ``.closest`` holds the closest admissible point found.
    """
    instance(vehicle, Vehicle, "vehicle", "rc.load_vehicle()")
    if speed is not None and thrust is not None:
        raise ArgumentError("give speed or thrust, not both", where="speed, thrust")
    mode = "speed" if speed is not None else "thrust"
    if mode == "speed":
        given = number(speed, "speed", 0.0, MAX_SPEED, open_low=True)
    else:
        given = vehicle.X_prop if thrust is None else number(thrust, "thrust", 0.0, vehicle.X_prop_max, open_low=True)
    depth_rate = number(depth_rate, "depth_rate", -MAX_SPEED, MAX_SPEED)
    yaw_rate = number(yaw_rate, "yaw_rate", -math.pi, math.pi)
    depth = number(depth, "depth", -1e4, 1e4)
    p = model_parameters(vehicle)
    par = np.concatenate([p, [given, depth_rate, yaw_rate, depth]])
    prob = _problem(mode)
    zg_w = vehicle.zg * vehicle.W
    phi0 = math.asin(max(-0.9, min(0.9, vehicle.K_prop / zg_w))) if zg_w > 0 else 0.0
    u_guess = given if mode == "speed" else math.sqrt(max(given, 1e-3) / max(-vehicle.Xuu, 1e-6))
    first = -vehicle.Xuu * given**2 if mode == "speed" else u_guess
    z0 = np.array([first, 0.0, 0.0, phi0, 0.0, 0.0, 0.0])
    with _SOLVING:
        z = np.array(prob["newton"](z0, par)).ravel()
    res = _residual(prob, z, par)
    ok_newton = np.all(np.isfinite(z)) and res < TOL
    limit = vehicle.delta_max
    problems = []
    if ok_newton:
        for name, val in (("delta_s", z[5]), ("delta_r", z[6])):
            if abs(val) > limit:
                problems.append(
                    (
                        f"{name} beyond fin limit",
                        f"needs {name} = {math.degrees(val):+.2f} deg, limit +-{math.degrees(limit):.1f} deg",
                    )
                )
        Xp = z[0] if mode == "speed" else given
        if mode == "speed" and not (0 <= Xp <= vehicle.X_prop_max):
            problems.append(
                ("thrust beyond the propeller", f"needs X_prop = {Xp:.2f} N, available 0..{vehicle.X_prop_max:.2f} N")
            )
        if abs(z[4]) > math.radians(60):
            problems.append(("pitch beyond 60 deg", f"needs theta = {math.degrees(z[4]):.1f} deg"))
        if mode == "thrust" and z[0] <= 0:
            problems.append(("no forward speed", f"u = {z[0]:.3f} m/s"))
        if not problems:
            return _point(vehicle, prob, z, par, depth_rate, yaw_rate, res)
    else:
        problems.append(("no steady solution", f"Newton's method did not converge (residual {res:.2e})"))
    condition = "; ".join(c for c, _ in problems)
    detail = "; ".join(d for _, d in problems)
    what = f"speed {given} m/s" if mode == "speed" else f"thrust {given} N"
    message = (
        f"no trim for {what}, depth rate {depth_rate} m/s, yaw rate {math.degrees(yaw_rate):.2f} deg/s: {condition} ({detail})"
    )
    point = _closest(vehicle, mode, z if ok_newton else z0, par, prob, depth_rate, yaw_rate) if closest else None
    if point is not None:
        message += (
            f"; closest admissible point has residual {point.residual:.2e}: "
            f"u = {point.speed:.3f} m/s, delta_s = {math.degrees(point.u[0]):+.2f} deg, "
            f"delta_r = {math.degrees(point.u[1]):+.2f} deg, X_prop = {point.thrust:.2f} N"
        )
    raise TrimError(message, condition=condition, closest=point, detail=detail)


def _residual(prob, z, par) -> float:
    if not np.all(np.isfinite(z)):
        return math.inf
    _, _, full = prob["state"](z, par)
    return float(np.linalg.norm(np.array(full)))


def _point(vehicle, prob, z, par, depth_rate, yaw_rate, res) -> TrimPoint:
    x, u, _ = prob["state"](z, par)
    x, u = np.array(x).ravel(), np.array(u).ravel()
    margins = {"delta_s": vehicle.delta_max - abs(u[0]), "delta_r": vehicle.delta_max - abs(u[1])}
    return TrimPoint(x=x, u=u, residual=res, fin_margins=margins, depth_rate=depth_rate, yaw_rate=yaw_rate, vehicle=vehicle.name)


def _closest(vehicle, mode, z0, par, prob, depth_rate, yaw_rate) -> TrimPoint:
    lim = vehicle.delta_max
    lb = [-np.inf, -np.inf, -np.inf, -math.pi / 2, -math.radians(60), -lim, -lim]
    ub = [np.inf, np.inf, np.inf, math.pi / 2, math.radians(60), lim, lim]
    if mode == "speed":
        lb[0], ub[0] = 0.0, vehicle.X_prop_max
    else:
        lb[0] = 0.0
    z0 = np.clip(np.nan_to_num(z0), lb, ub)
    with _SOLVING:
        sol = _ipopt(mode)(x0=z0, p=par, lbx=lb, ubx=ub)
    z = np.array(sol["x"]).ravel()
    return _point(vehicle, prob, z, par, depth_rate, yaw_rate, _residual(prob, z, par))
