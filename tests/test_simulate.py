"""RK4 against scipy's adaptive DOP853, published facts, divergence handling."""

import math

import numpy as np
import pytest
from helpers import thesis_x0
from scipy.integrate import solve_ivp

import remus_control as rc
from remus_control.scenario import load_scenario

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _reference(vehicle, x0, t, u):
    """DOP853 (rtol 1e-11) with the inputs linearly interpolated between samples, as RK4 sees them.

    Integrated piecewise between the samples where the input changes, so the kinks
    of the interpolated input never fall inside an adaptive step.
    """
    changes = np.flatnonzero(np.any(np.diff(u, axis=0) != 0, axis=1))
    breaks = sorted({0, len(t) - 1, *changes.tolist(), *(changes + 1).tolist()})
    xs = [np.asarray(x0, float)]
    for a, b in zip(breaks[:-1], breaks[1:]):

        def f(tt, x, a=a, b=b):
            ui = np.array([np.interp(tt, t[a : b + 1], u[a : b + 1, j]) for j in range(4)])
            return rc.state_derivative(vehicle, x, ui)

        sol = solve_ivp(f, (t[a], t[b]), xs[-1], method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t[a : b + 1])
        xs.extend(sol.y.T[1:])
    return np.array(xs)


def test_rk4_is_fourth_order(neutral):
    """Halving dt divides the error against DOP853 by about 16 (constant fins, tumbling start)."""
    x0 = thesis_x0()
    x0[[1, 2, 3, 4, 5]] = [0.1, -0.1, 0.2, 0.1, -0.1]
    u = np.array([math.radians(3), math.radians(-3), 3.86, -0.543])
    errs = []
    T = 4.0
    for dt in (0.08, 0.04, 0.02):
        t = np.arange(0, T + 1e-9, dt)
        traj = rc.simulate(neutral, x0, t, u)
        ref = _reference(neutral, x0, t, np.tile(u, (len(t), 1)))
        errs.append(np.max(np.abs(traj.x[-1] - ref[-1])))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    for r in ratios:
        assert 12 < r < 20, (errs, ratios)


def test_pitch_up_agrees_with_dop853():
    """The pitch-up scenario at dt = 0.01 s agrees with DOP853 to 1e-6 in every state."""
    sc = load_scenario(ROOT / "designs/scenarios/pitch_up.toml")
    v = sc.make_vehicle()
    t, u = sc.times(), sc.inputs(v)
    traj = rc.simulate(v, sc.x0, t, u)
    ref = _reference(v, sc.x0, t, u)
    assert np.max(np.abs(traj.x - ref)) < 1e-6


def test_input_interpolation_at_half_step(neutral):
    """Eq. (11): stages 2 and 3 see (u_n + u_{n+1})/2; a one-step input ramp proves it."""
    x0 = thesis_x0()
    t = np.array([0.0, 0.1])
    u = np.array([[0, 0, 3.86, -0.543], [0.2, 0, 3.86, -0.543]])
    got = rc.simulate(neutral, x0, t, u).x[1]
    f = lambda x, uu: rc.state_derivative(neutral, x, uu)  # noqa: E731
    dt, uh = 0.1, 0.5 * (u[0] + u[1])
    k1 = f(x0, u[0])
    k2 = f(x0 + dt / 2 * k1, uh)
    k3 = f(x0 + dt / 2 * k2, uh)
    k4 = f(x0 + dt * k3, u[1])  # noqa: E702
    np.testing.assert_allclose(got, x0 + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-13, atol=1e-14)


def test_horizontal_plane_yaw_rate_matches_thesis():
    """Neutral buoyancy, +-4 deg rudder: steady |r| of 8-11 deg/s, negative for positive rudder."""
    sc = load_scenario(ROOT / "designs/scenarios/horizontal_plane.toml")
    traj = rc.run_scenario(sc)
    r = traj.deg("r")
    late_plus = r[(traj.t > 30) & (traj.t < 35)]
    late_minus = r[(traj.t > 60)]
    assert np.all(late_plus < 0) and 8 <= -late_plus.mean() <= 11
    assert np.all(late_minus > 0) and 8 <= late_minus.mean() <= 11


def test_open_loop_zero_fins_does_not_run_straight(vehicle):
    """Seed section 9: open loop the vehicle is unstable; with zero fins and 7 N buoyancy it pitches away."""
    t = np.arange(0, 30 + 1e-9, 0.01)
    traj = rc.simulate(vehicle, thesis_x0(), t, np.array([0, 0, 3.86, -0.543]))
    assert np.max(np.abs(traj.deg("theta"))) > 5.0


def test_compiled_and_virtual_machine_agree(neutral):
    """The compiled loop gives the same numbers as casadi's virtual machine on the same body."""
    sim = __import__("importlib").import_module("remus_control.simulate")
    codegen = __import__("importlib").import_module("remus_control.codegen")

    t = np.arange(0, 5 + 1e-9, 0.01)
    u = np.array([0.05, 0.05, 3.86, -0.543])
    fast = rc.simulate(neutral, thesis_x0(), t, u).x
    assert sim.open_loop().is_compiled  # the CI machine has gcc: the fast path must really be used
    n = len(t) - 1
    seq = np.tile(np.concatenate([u, u]), (n, 1))
    fixed = np.concatenate([sim.model_parameters(neutral), np.zeros(3), [0.01]])
    S, _ = codegen._vm_loop(sim.open_loop().body, n)(thesis_x0(), seq.T, fixed)
    np.testing.assert_allclose(fast[1:], np.array(S).T, rtol=1e-10, atol=1e-12)


def test_divergence_stops_with_time_and_state(vehicle):
    """A run that pitches through 85 deg stops with SimulationError naming time and state."""
    v = vehicle.replace(Muuds=-200.0)
    t = np.arange(0, 60 + 1e-9, 0.01)
    with pytest.raises(rc.SimulationError) as err:
        rc.simulate(v, thesis_x0(), t, np.array([-0.2, 0, 3.86, -0.543]))
    assert err.value.time is not None and 0 < err.value.time < 60
    assert "t =" in str(err.value) and "theta=" in str(err.value)
    assert np.all(np.isfinite(err.value.state))


def test_nan_stops_the_run(vehicle):
    """A state that overflows to Inf/NaN inside the compiled loop stops the run with SimulationError."""
    x0 = thesis_x0()
    x0[0] = 1e200  # finite, but u^2 overflows in the first step
    with pytest.raises(rc.SimulationError, match="NaN"):
        rc.simulate(vehicle, x0, np.arange(0, 1, 0.01), np.zeros(4))


def test_non_finite_or_misshapen_arguments_are_named(vehicle):
    x0 = thesis_x0()
    x0[0] = np.nan
    with pytest.raises(rc.ArgumentError, match="x0: must be finite, entry 0 is nan"):
        rc.simulate(vehicle, x0, np.arange(0, 1, 0.01), np.zeros(4))
    with pytest.raises(rc.ArgumentError, match=r"x0: must have shape \(12,\), got \(11,\)"):
        rc.simulate(vehicle, x0[:11], np.arange(0, 1, 0.01), np.zeros(4))
    with pytest.raises(rc.ArgumentError, match=r"u: must have shape \(100, 4\), got \(100, 3\)"):
        rc.simulate(vehicle, thesis_x0(), np.arange(0, 1, 0.01), np.zeros((100, 3)))
    with pytest.raises(rc.ArgumentError, match=r"current: must have shape \(3,\)"):
        rc.state_derivative(vehicle, thesis_x0(), np.zeros(4), current=[0.1, 0.2])


def test_trajectory_named_access_and_csv(neutral, tmp_path):
    t = np.arange(0, 1 + 1e-9, 0.01)
    traj = rc.simulate(neutral, thesis_x0(), t, np.array([0, 0, 3.86, -0.543]))
    assert traj.theta is traj["theta"] or np.array_equal(traj.theta, traj["theta"])
    np.testing.assert_allclose(traj.deg("phi")[0], -5.0)
    path = traj.to_csv(tmp_path / "run.csv")
    data = np.genfromtxt(path, delimiter=",", names=True)
    np.testing.assert_allclose(data["z"], traj.z, rtol=1e-9, atol=1e-12)
    fig = traj.plot()
    assert len(fig.axes) == 4


def test_fallback_without_compiler_gives_same_result(neutral, monkeypatch):
    """With no C compiler the same loop body runs in casadi's VM, same numbers."""
    sim = __import__("importlib").import_module("remus_control.simulate")
    codegen = __import__("importlib").import_module("remus_control.codegen")
    monkeypatch.setenv("REMUS_CONTROL_NO_COMPILE", "1")
    vm = codegen.Loop(sim.open_loop().body)
    assert not vm.is_compiled
    n = 300
    u = np.array([0.05, 0.05, 3.86, -0.543])
    seq = np.tile(np.concatenate([u, u]), (n, 1))
    fixed = np.concatenate([sim.model_parameters(neutral), np.zeros(3), [0.01]])
    S_vm, _, done_vm = vm.run(thesis_x0(), seq, fixed)
    S_c, _, done_c = sim.open_loop().run(thesis_x0(), seq, fixed)
    assert done_vm == done_c == n
    np.testing.assert_allclose(S_vm, S_c, rtol=1e-10, atol=1e-12)
