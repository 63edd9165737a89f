"""Independent checks of the equations of motion (not re-statements of them)."""

import math

import numpy as np
import pytest
from helpers import random_states

import remus_control as rc
from remus_control.model import STATE_INDEX, model_parameters, symbolic


# Pure added-mass values of the cross terms, from the added-mass derivatives by
# Kirchhoff's relations (Prestero's thesis, section 4.5; Fossen's C_A(nu)). With
# these, the added-mass forces do no work, so energy is conserved.
def _kirchhoff(v):
    c = v.params
    return dict(
        Xwq=c["Zwdot"],
        Xqq=c["Zqdot"],
        Xvr=-c["Yvdot"],
        Xrr=-c["Yrdot"],
        Yur=c["Xudot"],
        Ywp=-c["Zwdot"],
        Ypq=-c["Zqdot"],
        Zuq=-c["Xudot"],
        Zvp=c["Yvdot"],
        Zrp=c["Yrdot"],
        Muw=-(c["Zwdot"] - c["Xudot"]),
        Mvp=-c["Yrdot"],
        Mrp=c["Kpdot"] - c["Nrdot"],
        Muq=-c["Zqdot"],
        Nuv=-(c["Xudot"] - c["Yvdot"]),
        Nwp=c["Zqdot"],
        Npq=-c["Kpdot"] + c["Mqdot"],
        Nur=c["Yrdot"],
    )


DAMPING = ("Xuu", "Yvv", "Yrr", "Yuv", "Zww", "Zqq", "Zuw", "Kpp", "Mww", "Mqq", "Nvv", "Nrr")


@pytest.fixture(scope="module")
def conservative(vehicle):
    """No damping, no lift, no control; W = B; added-mass cross terms by Kirchhoff."""
    return vehicle.replace(B=vehicle.W, **{k: 0.0 for k in DAMPING}, **_kirchhoff(vehicle))


def _energy(v, x):
    """Kinetic energy 1/2 nu^T M nu plus the potential energy of the CG about the CB (W = B)."""
    nu = x[:6]
    M = v.mass_matrix()
    phi, theta = x[9], x[10]
    # height of the CG above the CB: -(R r_g)_down = xg sin(theta) - yg cos(theta) sin(phi) - zg cos(theta) cos(phi)
    height = v.xg * math.sin(theta) - v.yg * math.cos(theta) * math.sin(phi) - v.zg * math.cos(theta) * math.cos(phi)
    return 0.5 * nu @ M @ nu + v.W * height


def test_energy_is_conserved_without_dissipation(conservative):
    """Rigid-body + added-mass terms do no work: dE/dt = 0 at random tumbling states.

    Catches sign errors in the Coriolis/centripetal and added-mass cross terms.
    """
    rng = np.random.default_rng(1)
    u0 = np.zeros(4)
    for x in random_states(rng, 20):
        xdot = rc.state_derivative(conservative, x, u0)
        h = 1e-6
        dE = (_energy(conservative, x + h * xdot) - _energy(conservative, x - h * xdot)) / (2 * h)
        scale = abs(_energy(conservative, x)) + 1.0
        assert abs(dE) < 1e-6 * scale, dE


def _energy_rate(v, x, extra_yaw_moment=0.0):
    xdot = rc.state_derivative(v, x, np.zeros(4))
    if extra_yaw_moment:
        xdot[:6] += np.linalg.solve(v.mass_matrix(), np.array([0, 0, 0, 0, 0, extra_yaw_moment]))
    h = 1e-6
    return (_energy(v, x + h * xdot) - _energy(v, x - h * xdot)) / (2 * h), abs(_energy(v, x)) + 1.0


def test_energy_is_conserved_with_the_cg_off_the_cb(conservative):
    """With the CG 5 cm ahead of the CB (x_g != 0, W = B, no hydrodynamics) energy is still conserved.

    Mutation check: reverse the sign of the m x_g coupling terms of the yaw equation
    (the kind of sign error an independent port found in the thesis's Appendix E code)
    and it is not: the test can see that error.
    """
    v = conservative.replace(xg=0.05)
    m = v.mass
    rng = np.random.default_rng(7)
    for x in random_states(rng, 20):
        dE, scale = _energy_rate(v, x)
        assert abs(dE) < 1e-8 * scale, dE  # measured: below 5e-10 relative
        u, w, p, r = x[0], x[2], x[3], x[5]
        # the rigid body's yaw moment holds m x_g (w p - u r); the same terms with the opposite sign:
        dE_bad, scale = _energy_rate(v, x, -2.0 * m * v.xg * (w * p - u * r))
        assert abs(dE_bad) > 1e-5 * scale, dE_bad  # measured: at least 5e-5 relative


def test_hydrostatic_moments_are_the_moments_of_weight_and_buoyancy(vehicle):
    """Independent derivation: the restoring moments equal r_g x (W g_b) - r_b x (B g_b) for any CG and CB,
    g_b the body-frame down vector (the model reference prints the y_g term of K and both terms of N
    with the opposite sign)."""
    v = vehicle.replace(xg=0.05, yg=-0.03, xb=0.01, yb=0.02, zb=-0.005)
    rng = np.random.default_rng(3)
    for x in random_states(rng, 10):
        phi, theta = x[9], x[10]
        g_b = np.array([-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)])
        r_g, r_b = np.array([v.xg, v.yg, v.zg]), np.array([v.xb, v.yb, v.zb])
        expected = np.cross(r_g, v.W * g_b) - np.cross(r_b, v.B * g_b)
        f = rc.forces(v, x, np.zeros(4))["hydrostatic"]
        np.testing.assert_allclose(f[3:], expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f[:3], (v.W - v.B) * g_b, rtol=1e-12, atol=1e-12)


def test_energy_along_tumbling_trajectory(conservative):
    """Along a 20 s tumbling RK4 run the total energy drifts by less than 1e-6 relative."""
    x0 = np.array([1.5, 0.2, -0.1, 0.5, 0.3, -0.4, 0, 0, 0, 0.2, 0.1, 0.0])
    t = np.arange(0, 20.0 + 1e-9, 0.005)
    traj = rc.simulate(conservative, x0, t, np.zeros(4))
    E = np.array([_energy(conservative, x) for x in traj.x[::100]])
    assert np.ptp(E) / abs(E[0]) < 1e-6
    assert np.ptp(traj.x[:, 3]) > 0.5  # it really tumbles


def test_energy_breaks_with_a_wrong_coriolis_sign(conservative):
    """The energy check is sharp: flipping one cross term (Xvr) breaks conservation."""
    wrong = conservative.replace(Xvr=-conservative.Xvr)
    x = random_states(np.random.default_rng(2), 1)[0]
    xdot = rc.state_derivative(wrong, x, np.zeros(4))
    h = 1e-6
    dE = (_energy(wrong, x + h * xdot) - _energy(wrong, x - h * xdot)) / (2 * h)
    assert abs(dE) > 1e-3


MIRROR = np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1], float)  # v p r y phi psi flip
MIRROR_U = np.array([1, -1, 1, -1], float)  # delta_r, K_prop flip


def test_port_starboard_mirror_symmetry(vehicle):
    """Reflecting in the x-z plane (v, p, r, y, phi, psi, delta_r, K_prop) mirrors the derivative."""
    rng = np.random.default_rng(3)
    for x in random_states(rng, 10):
        u = np.array([0.1, 0.15, 3.86, -0.543])
        d = rc.state_derivative(vehicle, x, u)
        dm = rc.state_derivative(vehicle, MIRROR * x, MIRROR_U * u)
        np.testing.assert_allclose(dm, MIRROR * d, rtol=1e-12, atol=1e-12)


def test_hydrostatic_restoring_moments(vehicle):
    """CG below CB: nose-up pitch gives a nose-down moment, starboard roll a port moment."""
    x = np.zeros(12)
    x[10] = math.radians(10)
    f = rc.forces(vehicle, x, np.zeros(4))["hydrostatic"]
    assert f[4] < 0  # M_HS restores pitch
    expected = -vehicle.zg * vehicle.W * math.sin(x[10])
    assert f[4] == pytest.approx(expected)
    x = np.zeros(12)
    x[9] = math.radians(10)
    f = rc.forces(vehicle, x, np.zeros(4))["hydrostatic"]
    assert f[3] < 0  # K_HS restores roll
    # positive net buoyancy pushes up (negative z is up)
    assert rc.forces(vehicle, np.zeros(12), np.zeros(4))["hydrostatic"][2] == pytest.approx(vehicle.W - vehicle.B)


def test_fin_signs(vehicle):
    """Positive stern plane pitches nose down; positive rudder yaws to port (model reference)."""
    x = np.zeros(12)
    x[0] = 1.5
    f = rc.forces(vehicle, x, np.array([0.1, 0.1, 0, 0]))["control"]
    assert f[4] < 0 and f[5] < 0


def test_jacobian_matches_central_differences(vehicle):
    """The exact casadi Jacobian equals central finite differences away from the |x| kinks."""
    S = symbolic()
    J = __import__("casadi").Function("J", [S["x"], S["u"], S["p"], S["vc"]], [__import__("casadi").jacobian(S["xdot"], S["x"])])
    p = model_parameters(vehicle)
    rng = np.random.default_rng(4)
    u = np.array([0.05, -0.05, 3.86, -0.543])
    for x in random_states(rng, 5):
        Jx = np.array(J(x, u, p, np.zeros(3)))
        h = 1e-6
        fd = np.column_stack(
            [
                (rc.state_derivative(vehicle, x + h * e, u) - rc.state_derivative(vehicle, x - h * e, u)) / (2 * h)
                for e in np.eye(12)
            ]
        )
        np.testing.assert_allclose(Jx, fd, rtol=1e-6, atol=1e-6)


def test_roll_offset_from_propeller_torque(vehicle):
    """At phi = asin(K_prop / (zg W)) the roll moment of the propeller is balanced (-5.3 deg)."""
    phi = math.asin(vehicle.K_prop / (vehicle.zg * vehicle.W))
    assert math.degrees(phi) == pytest.approx(-5.3, abs=0.1)
    x = np.zeros(12)
    x[0] = 1.5
    x[STATE_INDEX["phi"]] = phi
    f = rc.forces(vehicle, x, np.array([0, 0, vehicle.X_prop, vehicle.K_prop]))
    assert f["total"][3] == pytest.approx(0.0, abs=1e-12)


def test_current_only_changes_relative_flow(vehicle):
    """Riding with the current: a vehicle drifting with the water feels no hydrodynamic force."""
    x = np.zeros(12)
    x[0] = 0.3  # drifting at the current's speed, heading north
    neutral = vehicle.replace(B=vehicle.W)
    d = rc.state_derivative(neutral, x, np.zeros(4), current=[0.3, 0, 0])
    np.testing.assert_allclose(d[:6], 0, atol=1e-12)
    d0 = rc.state_derivative(neutral, x, np.zeros(4))
    assert d0[0] < 0  # without current, drag slows it
