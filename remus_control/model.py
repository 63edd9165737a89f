"""The REMUS equations of motion, written once, symbolically in casadi.

Everything numeric in the package (simulation, trim, linearisation, MPC prediction
models) evaluates or differentiates the functions built here; there is no second
copy of the equations.

Structure (seed section 5, corrected as in docs/model.md):

* rigid-body dynamics from the vector form of Newton-Euler about the body origin
  (the CB) with the CG at ``r_g`` (Fossen 1994, eq. 2.96)::

      m [nu1' + w x nu1 + w' x r_g + w x (w x r_g)] = tau1
      I w' + w x (I w) + m r_g x (nu1' + w x nu1)  = tau2

* added-mass acceleration terms moved to the left, giving the constant mass matrix
  ``M`` (model reference) that is inverted once per parameter set;
* external forces: hydrostatics, hydrodynamic damping and lift, added-mass cross
  terms and the fin/propeller control forces, in Prestero's coefficient form;
* zyx Euler kinematics.

An optional constant ocean current ``vc`` (earth frame, m/s) is supported: all
hydrodynamic terms use the velocity relative to the water, the rigid-body terms the
absolute velocity, and the added mass sees the relative acceleration.

State ``x = [u v w p q r x y z phi theta psi]`` (m/s, rad/s, m, rad) and input
``u = [delta_s delta_r X_prop K_prop]`` (rad, rad, N, N m): seed eqs. (8) and (9).
"""

from __future__ import annotations

from functools import cache, lru_cache

import casadi as ca
import numpy as np

from .arguments import vector
from .layout import Layout
from .parameters import PARAMETERS, ParameterSet

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "STATE",
    "INPUT",
    "FORCE_GROUPS",
    "symbolic",
    "model_parameters",
    "state_derivative",
    "forces",
    "mass_matrix_numeric",
    "mass_matrix_from_params",
]

STATE_NAMES = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
INPUT_NAMES = ("delta_s", "delta_r", "X_prop", "K_prop")
#: Names of the force/moment groups returned by :func:`forces`.
FORCE_GROUPS = ("hydrostatic", "damping_lift", "added_mass", "rigid_body", "control")
STATE_INDEX = {n: i for i, n in enumerate(STATE_NAMES)}
INPUT_INDEX = {n: i for i, n in enumerate(INPUT_NAMES)}
#: The state and input vectors by name (split a casadi or numpy vector into its signals).
STATE = Layout(*STATE_NAMES)
INPUT = Layout(*INPUT_NAMES)
NP = len(PARAMETERS)
#: Length of the numeric parameter vector of the compiled functions: the vehicle
#: parameters followed by the 36 entries of the inverse mass matrix (row major).
NPARAM = NP + 36


def _rigid_body_mass(c) -> ca.SX:
    """Rigid-body mass matrix M_RB about the CB, CG at (xg, yg, zg)."""
    m = c["W"] / c["g"]
    xg, yg, zg = c["xg"], c["yg"], c["zg"]
    rows = [
        [m, 0, 0, 0, m * zg, -m * yg],
        [0, m, 0, -m * zg, 0, m * xg],
        [0, 0, m, m * yg, -m * xg, 0],
        [0, -m * zg, m * yg, c["Ixx"], 0, 0],
        [m * zg, 0, -m * xg, 0, c["Iyy"], 0],
        [-m * yg, m * xg, 0, 0, 0, c["Izz"]],
    ]
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def _added_mass(c) -> ca.SX:
    """Added-mass matrix M_A (the acceleration coefficients moved to the left)."""
    rows = [
        [c["Xudot"], 0, 0, 0, 0, 0],
        [0, c["Yvdot"], 0, 0, 0, c["Yrdot"]],
        [0, 0, c["Zwdot"], 0, c["Zqdot"], 0],
        [0, 0, 0, c["Kpdot"], 0, 0],
        [0, 0, c["Mwdot"], 0, c["Mqdot"], 0],
        [0, c["Nvdot"], 0, 0, 0, c["Nrdot"]],
    ]
    return -ca.vertcat(*[ca.horzcat(*row) for row in rows])


def _mass_matrix(c) -> ca.SX:
    """M = M_RB + M_A, the constant mass matrix of the model reference."""
    return _rigid_body_mass(c) + _added_mass(c)


def rotation(phi, theta, psi):
    """Body-to-earth rotation matrix R = Rz(psi) Ry(theta) Rx(phi) (zyx Euler)."""
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st),
        ca.horzcat(sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf),
        ca.horzcat(-st, ct * sf, ct * cf),
    )


@cache
def symbolic() -> dict:
    """Build the symbolic model once.

    Returns
    -------
    dict
        ``x, u, p, vc`` (SX symbols; ``p`` has :data:`NPARAM` entries), ``xdot``
        (12), ``groups`` (dict name -> 6-vector of body forces/moments), ``f`` (the
        casadi Function ``f(x, u, p, vc) -> xdot``), ``forces`` (casadi Function
        returning each group), ``mass`` (Function ``p -> M``).
    """
    x = ca.SX.sym("x", 12)
    u = ca.SX.sym("u", 4)
    p = ca.SX.sym("p", NPARAM)
    vc = ca.SX.sym("vc", 3)
    c = {name: p[i] for i, name in enumerate(PARAMETERS)}
    Minv = ca.reshape(p[NP:], 6, 6).T  # row-major storage

    uu, vv, ww, pp, qq, rr = (x[i] for i in range(6))
    phi, theta, psi = x[9], x[10], x[11]
    ds, dr, Xprop, Kprop = u[0], u[1], u[2], u[3]
    m = c["W"] / c["g"]
    W, B = c["W"], c["B"]
    xg, yg, zg = c["xg"], c["yg"], c["zg"]
    xb, yb, zb = c["xb"], c["yb"], c["zb"]

    R = rotation(phi, theta, psi)
    nu1 = x[0:3]
    omega = x[3:6]
    vcb = R.T @ vc  # current in body axes
    nur = nu1 - vcb  # velocity relative to the water
    ur, vr, wr = nur[0], nur[1], nur[2]

    # hydrostatics (origin at the CB): weight W at r_g and buoyancy B at r_b along the body-frame
    # down vector g_b = R' e_z = [-sin(theta), cos(theta) sin(phi), cos(theta) cos(phi)]; the moments
    # are r_g x (W g_b) - r_b x (B g_b). The model reference prints the y_g term of K and both terms
    # of N with the opposite sign; they vanish for the shipped sets (x_g = y_g = 0) but not in general
    # (docs/model.md; the energy test with x_g != 0 fails with the printed signs).
    ct, st, cf, sf = ca.cos(theta), ca.sin(theta), ca.cos(phi), ca.sin(phi)
    f_hs = ca.vertcat(
        -(W - B) * st,
        (W - B) * ct * sf,
        (W - B) * ct * cf,
        (yg * W - yb * B) * ct * cf - (zg * W - zb * B) * ct * sf,
        -(zg * W - zb * B) * st - (xg * W - xb * B) * ct * cf,
        (xg * W - xb * B) * ct * sf + (yg * W - yb * B) * st,
    )
    # damping and lift (cross-flow drag, body and fin lift, Munk moment)
    f_dl = ca.vertcat(
        c["Xuu"] * ur * ca.fabs(ur),
        c["Yvv"] * vr * ca.fabs(vr) + c["Yrr"] * rr * ca.fabs(rr) + c["Yuv"] * ur * vr + c["Yur"] * ur * rr,
        c["Zww"] * wr * ca.fabs(wr) + c["Zqq"] * qq * ca.fabs(qq) + c["Zuw"] * ur * wr + c["Zuq"] * ur * qq,
        c["Kpp"] * pp * ca.fabs(pp),
        c["Mww"] * wr * ca.fabs(wr) + c["Mqq"] * qq * ca.fabs(qq) + c["Muw"] * ur * wr + c["Muq"] * ur * qq,
        c["Nvv"] * vr * ca.fabs(vr) + c["Nrr"] * rr * ca.fabs(rr) + c["Nuv"] * ur * vr + c["Nur"] * ur * rr,
    )
    # added-mass cross terms (Prestero's coefficient form), and the added mass
    # seeing the relative acceleration when there is a current: nu_r' = nu' + w x vcb
    MA = _added_mass(c)
    f_am = ca.vertcat(
        c["Xwq"] * wr * qq + c["Xqq"] * qq * qq + c["Xvr"] * vr * rr + c["Xrr"] * rr * rr,
        c["Ywp"] * wr * pp + c["Ypq"] * pp * qq,
        c["Zvp"] * vr * pp + c["Zrp"] * rr * pp,
        0,
        c["Mvp"] * vr * pp + c["Mrp"] * rr * pp,
        c["Nwp"] * wr * pp + c["Npq"] * pp * qq,
    ) - MA @ ca.vertcat(ca.cross(omega, vcb), 0, 0, 0)
    # rigid-body Coriolis and centripetal terms (everything but the accelerations)
    rg = ca.vertcat(xg, yg, zg)
    I = ca.diag(ca.vertcat(c["Ixx"], c["Iyy"], c["Izz"]))
    a_lin = ca.cross(omega, nu1)
    f_rb = -ca.vertcat(
        m * (a_lin + ca.cross(omega, ca.cross(omega, rg))),
        ca.cross(omega, I @ omega) + m * ca.cross(rg, a_lin),
    )
    # control: fins and propeller
    f_ct = ca.vertcat(
        Xprop,
        c["Yuudr"] * ur * ur * dr,
        c["Zuuds"] * ur * ur * ds,
        Kprop,
        c["Muuds"] * ur * ur * ds,
        c["Nuudr"] * ur * ur * dr,
    )
    groups = {"hydrostatic": f_hs, "damping_lift": f_dl, "added_mass": f_am, "rigid_body": f_rb, "control": f_ct}
    nudot = Minv @ (f_hs + f_dl + f_am + f_rb + f_ct)

    # kinematics
    pos_dot = R @ nu1
    tt = ca.tan(theta)
    euler_dot = ca.vertcat(
        pp + sf * tt * qq + cf * tt * rr,
        cf * qq - sf * rr,
        (sf * qq + cf * rr) / ct,
    )
    xdot = ca.vertcat(nudot, pos_dot, euler_dot)

    f = ca.Function("remus_f", [x, u, p, vc], [xdot], ["x", "u", "p", "vc"], ["xdot"])
    fgroups = ca.Function("remus_forces", [x, u, p, vc], list(groups.values()), ["x", "u", "p", "vc"], list(groups))
    psym = ca.SX.sym("p", NP)
    mass = ca.Function("remus_mass", [psym], [_mass_matrix({n: psym[i] for i, n in enumerate(PARAMETERS)})])
    return {"x": x, "u": u, "p": p, "vc": vc, "xdot": xdot, "groups": groups, "f": f, "forces": fgroups, "mass": mass}


def mass_matrix_from_params(params) -> np.ndarray:
    """Numeric mass matrix from a mapping of parameter values (SI)."""
    vec = np.array([params[k] for k in PARAMETERS], dtype=float)
    return _mass_matrix_of(vec.tobytes()).copy()


@lru_cache(maxsize=256)
def _mass_matrix_of(values: bytes) -> np.ndarray:
    """The mass matrix of a parameter vector (its bytes), made once: a vehicle's validation and its model parameters need it."""
    M = np.array(symbolic()["mass"](np.frombuffer(values)))
    M.setflags(write=False)
    return M


def mass_matrix_numeric(vehicle: ParameterSet) -> np.ndarray:
    """Numeric 6x6 mass matrix of a vehicle (kg, kg m, kg m^2)."""
    return mass_matrix_from_params(vehicle.params)


@lru_cache(maxsize=256)
def _model_parameters(vehicle: ParameterSet) -> np.ndarray:
    Minv = np.linalg.inv(mass_matrix_numeric(vehicle))
    out = np.concatenate([vehicle.vector(), Minv.reshape(-1)])
    out.setflags(write=False)
    return out


def model_parameters(vehicle: ParameterSet) -> np.ndarray:
    """The numeric parameter vector ``p`` of the model functions for a vehicle.

    The inverse mass matrix is computed here, once per parameter set (cached).
    """
    return _model_parameters(vehicle)


def _current(current) -> np.ndarray:
    return np.zeros(3) if current is None else vector(current, "current", (3,))


def state_derivative(vehicle: ParameterSet, x, u, current=None) -> np.ndarray:
    """Time derivative of the state, seed eqs. (1)-(6) plus kinematics.

    Parameters
    ----------
    vehicle : Vehicle
    x : array_like, shape (12,)
        ``[u v w p q r x y z phi theta psi]`` in m/s, rad/s, m, rad.
    u : array_like, shape (4,)
        ``[delta_s delta_r X_prop K_prop]`` in rad, rad, N, N m.
    current : array_like, shape (3,), optional
        Constant ocean current, earth frame (north, east, down), m/s.

    Returns
    -------
    numpy.ndarray, shape (12,)
    """
    f = symbolic()["f"]
    return np.array(f(vector(x, "x", (12,)), vector(u, "u", (4,)), model_parameters(vehicle), _current(current))).ravel()


def forces(vehicle: ParameterSet, x, u, current=None) -> dict[str, np.ndarray]:
    """Body-frame forces and moments ``[X Y Z K M N]`` (N, N m) by origin.

    Groups: ``hydrostatic``; ``damping_lift`` (cross-flow drag, body and fin lift,
    Munk moment; the coefficients Yur, Zuq, Muq, Nur that combine added mass and
    fin lift are counted here); ``added_mass`` (the other added-mass cross terms);
    ``rigid_body`` (rigid-body Coriolis/centripetal terms moved to the right-hand
    side); ``control`` (fins and propeller). Also ``total`` and ``acceleration``
    (``M^-1 total``, the body accelerations).
    """
    fg = symbolic()["forces"]
    p = model_parameters(vehicle)
    out = fg(vector(x, "x", (12,)), vector(u, "u", (4,)), p, _current(current))
    result = {name: np.array(v).ravel() for name, v in zip(FORCE_GROUPS, out)}
    result["total"] = sum(result[n] for n in FORCE_GROUPS)
    result["acceleration"] = np.asarray(p[NP:]).reshape(6, 6) @ result["total"]
    return result
