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

from ..trim import TrimPoint
from .base import Autopilot, sat, wrap

__all__ = ["PIDDepth", "PIDHeading", "PresteroPD"]


@cache
def _pid_depth() -> ca.Function:
    xc, y, r, g = ca.SX.sym("xc", 5), ca.SX.sym("y", 12), ca.SX.sym("r", 2), ca.SX.sym("g", 13)
    h, kp, ki, kd, tf, theta_max, kth, kith, kq, ds0, dr0, theta0, lim = (g[i] for i in range(13))
    Iz, D, zprev, Ith, init = (xc[i] for i in range(5))
    z, theta, q = y[8], y[10], y[4]
    zprev = ca.if_else(init > 0.5, zprev, z)
    e = r[0] - z
    D_next = tf / (tf + h) * D - kd / (tf + h) * (z - zprev)
    th_u = -(kp * e + ki * Iz + D_next)
    th_c = sat(th_u, theta_max)
    e_th = (theta - theta0) - th_c
    ds_u = ds0 + kth * e_th + kith * Ith + kq * q
    ds = sat(ds_u, lim)
    fin_free = ca.fabs(ds_u - ds) < 1e-12
    outer_free = ca.logic_and(ca.fabs(th_u - th_c) < 1e-12, fin_free)
    Iz_next = ca.if_else(outer_free, Iz + h * e, Iz)
    Ith_next = ca.if_else(fin_free, Ith + h * e_th, Ith)
    return ca.Function("ap_pid_depth", [xc, y, r, g], [ca.vertcat(Iz_next, D_next, z, Ith_next, 1), ca.vertcat(ds, dr0)])


@cache
def _pid_heading() -> ca.Function:
    xc, y, r, g = ca.SX.sym("xc", 1), ca.SX.sym("y", 12), ca.SX.sym("r", 2), ca.SX.sym("g", 8)
    h, kp, ki, kr, ds0, dr0, lim, emax = (g[i] for i in range(8))
    e = sat(wrap(r[1] - y[11]), emax)
    dr_u = dr0 - (kp * e + ki * xc[0]) + kr * y[5]
    dr = sat(dr_u, lim)
    I_next = ca.if_else(ca.fabs(dr_u - dr) < 1e-12, xc[0] + h * e, xc[0])
    return ca.Function("ap_pid_heading", [xc, y, r, g], [I_next, ca.vertcat(ds0, dr)])


@cache
def _prestero_pd() -> ca.Function:
    xc, y, r, g = ca.SX.sym("xc", 0), ca.SX.sym("y", 12), ca.SX.sym("r", 2), ca.SX.sym("g", 8)
    kp, td, gamma, ds0, dr0, theta0, lim, ff = (g[i] for i in range(8))
    uu, v, w, q, rr, z, phi, theta = y[0], y[1], y[2], y[4], y[5], y[8], y[9], y[10]
    zdot = -uu * ca.sin(theta) + v * ca.cos(theta) * ca.sin(phi) + w * ca.cos(theta) * ca.cos(phi)
    thdot = q * ca.cos(phi) - rr * ca.sin(phi)
    e_z = r[0] - z
    theta_d = ff * theta0 + gamma * e_z
    e_th = theta_d - theta
    e_th_dot = -gamma * zdot - thdot
    ds = sat(ff * ds0 - kp * (td * e_th_dot + e_th), lim)
    return ca.Function("ap_prestero_pd", [xc, y, r, g], [ca.SX(0, 1), ca.vertcat(ds, ff * dr0)])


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
    """

    method = "pid"
    loops = ("depth",)
    limit_gains = (5, 12)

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
    ):
        super().__init__(trim, dt, fin_limit)
        self.settings = dict(
            kp_z=kp_z, ki_z=ki_z, kd_z=kd_z, tf=tf, theta_max=theta_max, kp_theta=kp_theta, ki_theta=ki_theta, kq=kq
        )
        self.casadi_step = _pid_depth()
        self.gains = np.array(
            [dt, kp_z, ki_z, kd_z, tf, theta_max, kp_theta, ki_theta, kq, trim.u[0], trim.u[1], trim.x[10], fin_limit], float
        )
        self.xc0 = np.zeros(5)
        self.xc_lin = np.array([0.0, 0.0, trim.x[8], 0.0, 1.0])  # linearise past the first sample

    def parameters(self) -> dict:
        s = self.settings
        return {
            "kp_z_deg_per_m": math.degrees(s["kp_z"]),
            "ki_z_deg_per_m_s": math.degrees(s["ki_z"]),
            "kd_z_deg_per_m_per_s": math.degrees(s["kd_z"]),
            "derivative_filter_s": s["tf"],
            "theta_max_deg": math.degrees(s["theta_max"]),
            "kp_theta": s["kp_theta"],
            "ki_theta_per_s": s["ki_theta"],
            "kq_s": s["kq"],
        }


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
    limit_gains = (6, 7)

    def __init__(self, trim: TrimPoint, dt: float, fin_limit: float, *, kp, ki=0.0, kr=0.0, error_max=math.pi):
        super().__init__(trim, dt, fin_limit)
        self.settings = dict(kp=kp, ki=ki, kr=kr, error_max=error_max)
        self.casadi_step = _pid_heading()
        self.gains = np.array([dt, kp, ki, kr, trim.u[0], trim.u[1], fin_limit, error_max], float)
        self.xc0 = np.zeros(1)

    def parameters(self) -> dict:
        s = self.settings
        return {"kp": s["kp"], "ki_per_s": s["ki"], "kr_s": s["kr"], "error_max_deg": math.degrees(s["error_max"])}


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
    limit_gains = (6,)

    def __init__(
        self, trim: TrimPoint, dt: float, fin_limit: float, *, kp=10.345, td=0.210, gamma=-0.772, feedforward_trim=False
    ):
        super().__init__(trim, dt, fin_limit)
        self.settings = dict(kp=kp, td=td, gamma=gamma, feedforward_trim=feedforward_trim)
        self.casadi_step = _prestero_pd()
        self.gains = np.array([kp, td, gamma, trim.u[0], trim.u[1], trim.x[10], fin_limit, float(feedforward_trim)])
        self.xc0 = np.zeros(0)

    def parameters(self) -> dict:
        s = self.settings
        return {"Kp": s["kp"], "Td_s": s["td"], "gamma_rad_per_m": s["gamma"], "feedforward_trim": s["feedforward_trim"]}
