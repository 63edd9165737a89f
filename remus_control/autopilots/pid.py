"""PID autopilots: depth cascade, heading, and Prestero's chapter 9 PD baseline.

Discretised at the sample time h: integrators by forward Euler with conditional
integration (anti-windup: an integrator holds while its output saturates),
derivatives on the measurement through a first-order filter (backward Euler).
All angles inside are radians; gains in the design file are in degrees per unit.
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import numpy as np

from ..actuators import NO_LIMIT
from ..layout import Layout
from ..loops import FIN_NAMES, LOOPS
from ..model import STATE
from ..trim import TrimPoint
from .base import SAT_TOL, Autopilot, sat, step_function, step_symbols, wrap
from .method import DEG, Method, Param

__all__ = ["PIDDepth", "PIDHeading", "PresteroPD", "PIDMethod", "PresteroPDMethod", "command"]

DEPTH, HEADING = LOOPS["depth"], LOOPS["heading"]


def command(loop_fin: str, value, gains: dict):
    """The command vector: this loop's fin at ``value``, every other fin at its trim gain ``trim_<fin>``."""
    return ca.vertcat(*[value if f == loop_fin else gains[f"trim_{f}"] for f in FIN_NAMES])


TRIM_FINS = tuple(f"trim_{f}" for f in FIN_NAMES)

PID_DEPTH_GAINS = Layout(
    "h", "kp_z", "ki_z", "kd_z", "tf", "theta_max", "kp_theta", "ki_theta", "kq", *TRIM_FINS, "theta0", "fin_limit", "band_z"
)
PID_DEPTH_STATE = Layout("int_z", "derivative", "z_prev", "int_theta", "started")


@cache
def _pid_depth() -> ca.Function:
    xc, y, ref, g = step_symbols(PID_DEPTH_STATE.size, PID_DEPTH_GAINS)
    k = PID_DEPTH_GAINS.split(g)
    s = PID_DEPTH_STATE.split(xc)
    m = STATE.split(y)
    h, z = k["h"], m["z"]
    zprev = ca.if_else(s["started"] > 0.5, s["z_prev"], z)
    e = ref[DEPTH.reference_index] - z
    D_next = k["tf"] / (k["tf"] + h) * s["derivative"] - k["kd_z"] / (k["tf"] + h) * (z - zprev)
    th_u = -(k["kp_z"] * e + k["ki_z"] * s["int_z"] + D_next)
    th_c = sat(th_u, k["theta_max"])
    e_th = (m["theta"] - k["theta0"]) - th_c
    ds_u = k[f"trim_{DEPTH.fin}"] + k["kp_theta"] * e_th + k["ki_theta"] * s["int_theta"] + k["kq"] * m["q"]
    ds = sat(ds_u, k["fin_limit"])
    fin_free = ca.fabs(ds_u - ds) < SAT_TOL
    outer_free = ca.logic_and(ca.logic_and(ca.fabs(th_u - th_c) < SAT_TOL, fin_free), ca.fabs(e) <= k["band_z"])
    Iz_next = ca.if_else(outer_free, s["int_z"] + h * e, s["int_z"])
    Ith_next = ca.if_else(fin_free, s["int_theta"] + h * e_th, s["int_theta"])
    xn = ca.vertcat(Iz_next, D_next, z, Ith_next, 1)
    return step_function("ap_pid_depth", xc, y, ref, g, xn, command(DEPTH.fin, ds, k))


PID_HEADING_GAINS = Layout("h", "kp", "ki", "kr", *TRIM_FINS, "fin_limit", "error_max")


@cache
def _pid_heading() -> ca.Function:
    xc, y, ref, g = step_symbols(1, PID_HEADING_GAINS)
    k = PID_HEADING_GAINS.split(g)
    m = STATE.split(y)
    e = sat(wrap(ref[HEADING.reference_index] - m["psi"]), k["error_max"])
    dr_u = k[f"trim_{HEADING.fin}"] - (k["kp"] * e + k["ki"] * xc[0]) + k["kr"] * m["r"]
    dr = sat(dr_u, k["fin_limit"])
    I_next = ca.if_else(ca.fabs(dr_u - dr) < SAT_TOL, xc[0] + k["h"] * e, xc[0])
    return step_function("ap_pid_heading", xc, y, ref, g, I_next, command(HEADING.fin, dr, k))


PRESTERO_GAINS = Layout("kp", "td", "gamma", *TRIM_FINS, "theta0", "fin_limit", "feedforward")


@cache
def _prestero_pd() -> ca.Function:
    xc, y, ref, g = step_symbols(0, PRESTERO_GAINS)
    k = PRESTERO_GAINS.split(g)
    m = STATE.split(y)
    uu, v, w, q, rr, z, phi, theta = (m[n] for n in ("u", "v", "w", "q", "r", "z", "phi", "theta"))
    zdot = -uu * ca.sin(theta) + v * ca.cos(theta) * ca.sin(phi) + w * ca.cos(theta) * ca.cos(phi)
    thdot = q * ca.cos(phi) - rr * ca.sin(phi)
    gamma, ff = k["gamma"], k["feedforward"]
    e_z = ref[DEPTH.reference_index] - z
    theta_d = ff * k["theta0"] + gamma * e_z
    e_th = theta_d - theta
    e_th_dot = -gamma * zdot - thdot
    ds = sat(ff * k[f"trim_{DEPTH.fin}"] - k["kp"] * (k["td"] * e_th_dot + e_th), k["fin_limit"])
    held = {f"trim_{f}": ff * k[f"trim_{f}"] for f in FIN_NAMES}  # the thesis's law holds no trim fin
    return step_function("ap_prestero_pd", xc, y, ref, g, ca.SX(0, 1), command(DEPTH.fin, ds, held))


def _trim_fins(trim: TrimPoint) -> dict:
    return {f"trim_{f}": trim.u[LOOPS[name].fin_index] for name, f in zip(LOOPS, FIN_NAMES)}


PID_DEPTH_PARAMS = (
    Param("kp_z_deg_per_m", "float", 0.0, 90.0, None, DEG, "kp_z", "outer loop: deg of pitch command per m of depth error"),
    Param("ki_z_deg_per_m_s", "float", 0.0, 20.0, 0.0, DEG, "ki_z", "deg of pitch command per m s"),
    Param(
        "integral_band_m",
        "float>",
        0.0,
        math.inf,
        math.inf,
        1.0,
        "band_z",
        "the depth integral runs only while |depth error| is within this (m; inf: always)",
    ),
    Param("kd_z_deg_per_m_per_s", "float", 0.0, 200.0, 0.0, DEG, "kd_z", "deg of pitch command per m/s"),
    Param("derivative_filter_s", "float", 0.01, 10.0, 0.5, 1.0, "tf", "time constant of the derivative filter"),
    Param("theta_max_deg", "float", 1.0, 45.0, 20.0, DEG, "theta_max", "pitch command limit about trim"),
    Param("kp_theta", "float", 0.0, 50.0, None, 1.0, "kp_theta", "inner loop: deg of stern plane per deg of pitch error"),
    Param("ki_theta_per_s", "float", 0.0, 20.0, 0.0, 1.0, "ki_theta", "inner integral gain"),
    Param("kq_s", "float", 0.0, 50.0, 0.0, 1.0, "kq", "pitch-rate damping, deg of stern plane per deg/s"),
    Param(
        "speed_exponents_above",
        "list:3",
        0.0,
        10.0,
        (),
        1.0,
        "speed_exponents_above",
        "a schedule's members above the design speed divide kp_theta, ki_theta, kq by (u/speed)^these "
        "(default: the fin-weight scaling, like every fin gain)",
    ),
)
PID_HEADING_PARAMS = (
    Param("kp", "float", 0.0, 50.0, None, 1.0, "kp", "deg of rudder per deg of heading error"),
    Param("ki_per_s", "float", 0.0, 10.0, 0.0, 1.0, "ki", "integral gain"),
    Param("kr_s", "float", 0.0, 50.0, 0.0, 1.0, "kr", "yaw-rate damping, deg of rudder per deg/s"),
    Param("error_max_deg", "float", 1.0, 180.0, 180.0, DEG, "error_max", "heading error used at most"),
)
PRESTERO_PARAMS = (
    Param("Kp", "float", 0.0, 100.0, 10.345, 1.0, "kp", "inner PD gain (thesis: 10.345)"),
    Param("Td_s", "float", 0.0, 10.0, 0.210, 1.0, "td", "derivative time (thesis: 0.210 s)"),
    Param("gamma_rad_per_m", "float", -10.0, 0.0, -0.772, 1.0, "gamma", "outer depth gain (thesis: -0.772 rad/m)"),
    Param("feedforward_trim", "bool", None, None, False, 1.0, "feedforward_trim", "add the trim fin and pitch (not the thesis)"),
)


class PIDDepth(Autopilot):
    """Depth cascade: outer PID on depth -> pitch command, inner PI on pitch with pitch-rate damping.

    Parameters
    ----------
    trim : TrimPoint
    dt : float
        Sample time (s).
    fin_limit : float
        Stern-plane limit (rad).
    kp_z, ki_z, kd_z : float
        Outer loop: rad of pitch command per m, per m s, per m/s.
    tf : float
        Time constant of the derivative filter (s).
    theta_max : float
        Pitch command limit about trim (rad).
    kp_theta, ki_theta : float
        Inner loop: rad of stern plane per rad of pitch error, per rad s.
    kq : float
        Pitch-rate damping: rad of stern plane per rad/s.
    band_z : float
        The depth integral runs only while the depth error is within this (m; inf: always): a faster
        integral that does not wind up through the last metres of a large step.
    """

    method = "pid"
    loops = ("depth",)
    gain_layout = PID_DEPTH_GAINS
    limits = ("theta_max", "fin_limit")
    declared = PID_DEPTH_PARAMS

    def __init__(
        self,
        trim: TrimPoint,
        dt: float,
        fin_limit: float,
        *,
        kp_z,
        ki_z,
        kd_z=0.0,
        tf=0.5,
        theta_max=math.radians(20),
        kp_theta,
        ki_theta=0.0,
        kq=0.0,
        band_z=math.inf,
    ):
        super().__init__(trim, dt, fin_limit)
        self.settings = dict(
            kp_z=kp_z,
            ki_z=ki_z,
            kd_z=kd_z,
            tf=tf,
            theta_max=theta_max,
            kp_theta=kp_theta,
            ki_theta=ki_theta,
            kq=kq,
            band_z=band_z,
        )
        self.casadi_step = _pid_depth()
        finite = dict(self.settings, band_z=min(band_z, NO_LIMIT))  # compiled and exported code holds no inf
        self.gains = PID_DEPTH_GAINS.pack(
            finite, h=dt, theta0=trim.x[STATE.index("theta")], fin_limit=fin_limit, **_trim_fins(trim)
        )
        self.xc0 = np.zeros(PID_DEPTH_STATE.size)

    @property
    def linearisation_state(self) -> np.ndarray:
        """Past the first sample: the depth filter has a previous depth (the trim's)."""
        return PID_DEPTH_STATE.pack(
            int_z=0.0, derivative=0.0, z_prev=self.trim.x[DEPTH.tracked_index], int_theta=0.0, started=1.0
        )


class PIDHeading(Autopilot):
    """Heading PI with yaw-rate damping; the heading error is wrapped to (-180, 180] deg.

    Parameters
    ----------
    kp : float
        rad of rudder per rad of heading error.
    ki : float
        per second.
    kr : float
        Yaw-rate damping, rad of rudder per rad/s.
    error_max : float
        Heading error used at most (rad); limits the turn rate demanded by large steps.
    """

    method = "pid"
    loops = ("heading",)
    gain_layout = PID_HEADING_GAINS
    limits = ("fin_limit", "error_max")
    declared = PID_HEADING_PARAMS

    def __init__(self, trim: TrimPoint, dt: float, fin_limit: float, *, kp, ki=0.0, kr=0.0, error_max=math.pi):
        super().__init__(trim, dt, fin_limit)
        self.settings = dict(kp=kp, ki=ki, kr=kr, error_max=error_max)
        self.casadi_step = _pid_heading()
        self.gains = PID_HEADING_GAINS.pack(self.settings, h=dt, fin_limit=fin_limit, **_trim_fins(trim))
        self.xc0 = np.zeros(1)


class PresteroPD(Autopilot):
    """Prestero's thesis chapter 9 depth autopilot, with the published gains.

    Inner PD on pitch ``delta_s = -Kp (Td s + 1) e_theta`` and outer proportional
    depth loop ``theta_d = gamma e_z``; the derivative is taken from the measured
    rates (``e_theta' = -gamma z' - theta'``), the continuous law evaluated at each
    sample. With ``feedforward_trim=False`` (the thesis's law) no trim fin or
    pitch is added, so net buoyancy leaves a steady depth error.
    """

    method = "prestero-pd"
    loops = ("depth",)
    gain_layout = PRESTERO_GAINS
    limits = ("fin_limit",)
    declared = PRESTERO_PARAMS

    def __init__(
        self, trim: TrimPoint, dt: float, fin_limit: float, *, kp=10.345, td=0.210, gamma=-0.772, feedforward_trim=False
    ):
        super().__init__(trim, dt, fin_limit)
        self.settings = dict(kp=kp, td=td, gamma=gamma, feedforward_trim=feedforward_trim)
        self.casadi_step = _prestero_pd()
        self.gains = PRESTERO_GAINS.pack(
            kp=kp,
            td=td,
            gamma=gamma,
            theta0=trim.x[STATE.index("theta")],
            fin_limit=fin_limit,
            feedforward=float(feedforward_trim),
            **_trim_fins(trim),
        )
        self.xc0 = np.zeros(0)


class PIDMethod(Method):
    """Cascaded PID depth autopilot and PI(D) heading autopilot."""

    estimator = "none"  # reads depth, pitch, pitch rate (heading, yaw rate) from the sensors
    authority_keys = {"depth": "theta_max_deg"}
    name = "pid"
    description = "depth cascade PID (depth -> pitch -> stern plane) and heading PI with yaw-rate damping"
    parameters = {"depth": PID_DEPTH_PARAMS, "heading": PID_HEADING_PARAMS}

    @classmethod
    def build(cls, loop, setup, settings):
        klass = PIDDepth if loop == "depth" else PIDHeading
        q = setup.pressure_ratio  # 1 at the design speed; a schedule's members keep the loop's bandwidth
        s = dict(settings)
        above = s.pop("speed_exponents_above", ())
        ratio = float(setup.trim.x[0]) / setup.design_speed if setup.design_speed is not None else 1.0
        fin_gains = ("kp_theta", "ki_theta", "kq") if loop == "depth" else ("kp", "ki", "kr")
        for k, exponent in zip(fin_gains, above if (above and ratio > 1.0) else (None,) * 3):
            # by the fin's force at the default exponent (sqrt of the fin-weight ratio), or above the design
            # speed by a gain's own exponent: both are 1 at the design speed, so the schedule stays continuous
            s[k] = s[k] / (ratio**exponent if exponent is not None else math.sqrt(setup.fin_weight_ratio(loop)))
        if loop == "depth":  # depth rate per pitch grows with speed
            for k in ("kp_z", "ki_z", "kd_z"):
                s[k] = s[k] / math.sqrt(q)
        return klass(setup.trim, setup.dt, setup.fin_limit, **s)


class PresteroPDMethod(Method):
    """Prestero's chapter 9 PD depth autopilot (the published baseline)."""

    estimator = "none"  # reads depth, pitch, pitch rate (heading, yaw rate) from the sensors
    name = "prestero-pd"
    description = "the thesis's chapter 9 depth PD with its published gains"
    parameters = {"depth": PRESTERO_PARAMS}

    @classmethod
    def build(cls, loop, setup, settings):
        return PresteroPD(setup.trim, setup.dt, setup.fin_limit, **settings)
