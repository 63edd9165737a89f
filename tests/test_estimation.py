"""Sensors and the Kalman filter: what the autopilot sees, and what the filter buys."""

from pathlib import Path

import casadi as ca
import control
import numpy as np
import pytest

from remus_control.autopilots.estimator import Estimated, kalman_gains
from remus_control.campaign import fly
from remus_control.closedloop import Reference, measure_function, simulate_closed_loop
from remus_control.designs import load_design
from remus_control.errors import DesignError
from remus_control.manoeuvre import design_margins
from remus_control.model import STATE_INDEX
from remus_control.scenarios import Scenario
from remus_control.sensors import IDEAL, REMUS_SUITE, Channel, SensorSuite

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"


def _without_filter(tmp_path, name):
    text = (DESIGNS / f"{name}.toml").read_text().replace("plant_dt = 0.01", 'plant_dt = 0.01\nestimator = "none"', 1)
    p = tmp_path / f"{name}_raw.toml"
    p.write_text(text)
    return load_design(p)


def test_sensor_plan_holds_a_slow_channel_and_delays_it():
    """DVL: captured every 0.2 s (20 plant steps), visible 0.1 s (10 steps) later, held in between."""
    plan = REMUS_SUITE.plan(100, 10, 0.01)
    u = STATE_INDEX["u"]
    assert list(np.flatnonzero(plan.capture[:, u])) == [0, 20, 40, 60, 80]
    assert list(np.flatnonzero(plan.release[:, u])) == [10, 30, 50, 70, 90]
    assert np.all(plan.capture[:, STATE_INDEX["x"]] == 1)  # not measured: passed through
    # run the sensor function along a ramp of the true u: the autopilot sees the capture 10 steps late
    f = measure_function()
    captured = visible = np.zeros(12)
    seen = []
    for k in range(100):
        x = np.zeros(12)
        x[u] = float(k)
        captured, visible = (
            np.array(v).ravel() for v in f(captured, visible, x, plan.capture[k], plan.release[k], 0 * plan.noise[k])
        )
        seen.append(visible[u])
    assert seen[9] == 0.0 and seen[10] == 0.0 and seen[29] == 0.0 and seen[30] == 20.0 and seen[49] == 20.0 and seen[50] == 40.0


def test_noise_is_seeded_and_scaled():
    a, b = REMUS_SUITE.with_seed(3).plan(200, 10, 0.01), REMUS_SUITE.with_seed(3).plan(200, 10, 0.01)
    c = REMUS_SUITE.with_seed(4).plan(200, 10, 0.01)
    assert np.array_equal(a.noise, b.noise) and not np.array_equal(a.noise, c.noise)
    half = REMUS_SUITE.with_seed(3, 0.5).plan(200, 10, 0.01)
    np.testing.assert_allclose(half.noise, 0.5 * a.noise, rtol=1e-12, atol=0)
    z = STATE_INDEX["z"]
    assert np.std(REMUS_SUITE.plan(100_000, 10, 0.01).noise[::10, z]) == pytest.approx(0.01, rel=0.03)


def test_a_perfect_sampled_sensor_flies_exactly_as_the_state():
    """A noise-free channel captured at every sample, no latency: the autopilot sees what the ideal suite shows."""
    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    ap = d.build(estimated=False)
    states = ("u", "v", "w", "p", "q", "r", "z", "phi", "theta", "psi")
    perfect = SensorSuite((Channel("all", states, (0.0,) * len(states), (0.0,) * len(states), None, 0.0),))
    runs = [
        simulate_closed_loop(
            d.vehicle(), ap, ap.trim.x, 20.0, Reference(ap.trim.x[8] + 1.0, 0.2), sensors=s, actuator=d.actuator_model()
        )
        for s in (IDEAL, perfect)
    ]
    assert np.array_equal(runs[0].x, runs[1].x)


def test_kalman_gain_equals_python_controls_dlqe():
    d = load_design(DESIGNS / "depth_lqr.toml")
    ap = d.build(estimated=False)
    f = kalman_gains(d.vehicle(), ap.trim, "depth", d.sample_time, REMUS_SUITE, np.radians(1.0))
    n, C = f["Phi"].shape[0], f["C"]
    assert f["measured"] == ("q", "z", "theta")  # w: the DVL's is over the ground
    L, P, _ = control.dlqe(f["Phi"], np.eye(n), C, f["Q"], f["R"])
    # python-control's P is the a-priori covariance; the current-estimator gain follows from it
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + f["R"])
    np.testing.assert_allclose(f["M"], K @ C, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(np.asarray(L), f["Phi"] @ K, rtol=1e-6, atol=1e-10)  # predictor gain = Phi K


def test_a_depth_rate_bias_state_tracks_a_depth_rate_the_model_does_not_predict():
    """A vehicle sinking at 5 cm/s at trim attitude (what a buoyancy other than the design's does): the filter that
    trusts its model's depth rate (depth-rate noise 0.005 m/s, as the H-infinity designs have it) lags the pressure
    sensor by centimetres for good; with ``depth_rate_bias`` its depth estimate converges onto the measurement and
    the bias onto the sinking rate. The Riccati gain of the augmented model is python-control's ``dlqe`` too."""
    d = load_design(DESIGNS / "depth_heading_hinf.toml")
    trim = d.build(estimated=False).trim
    dt, rate = d.sample_time, 0.05
    lag = {}
    for bias in (0.0, 0.001):
        f = kalman_gains(d.vehicle(), trim, "depth", dt, REMUS_SUITE, np.radians(1.0), 0.005, depth_rate_bias=bias)
        n, nb = len(f["states"]), len(f["biases"])
        assert f["M"].shape == (n + nb, n) and f["biases"] == (("depth_rate_bias",) if bias else ())
        Ca = np.hstack([f["C"], np.zeros((len(f["measured"]), nb))])
        _, P, _ = control.dlqe(f["Phi"], np.eye(n + nb), Ca, f["Q"], f["R"])
        np.testing.assert_allclose(f["M"], P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + f["R"]) @ f["C"], rtol=1e-6, atol=1e-10)
        x, iz = np.zeros(n + nb), f["states"].index("z")
        for k in range(1, 1201):  # 120 s
            meas = np.zeros(n)
            meas[iz] = rate * k * dt
            x_pred = f["Phi"] @ x
            x = x_pred + f["M"] @ (meas - x_pred[:n])
        lag[bias] = meas[iz] - x[iz]
        if bias:
            assert abs(x[n] - rate) < 0.005 * rate, x[n]  # the bias is the sinking rate
    assert lag[0.0] > 0.02 and abs(lag[0.001]) < 1e-4, lag


def test_estimated_linear_model_is_the_jacobian_of_its_compiled_step():
    """linear() interconnects filter and law with python-control; the casadi step that flies is composed by hand.
    The two must be the same controller."""
    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    ap = d.build().base  # the design speed's member of its schedule
    assert isinstance(ap, Estimated)
    lin = ap.linear()
    xc, y, r = ca.SX.sym("xc", ap.n_state), ca.SX.sym("y", 12), ca.SX.sym("r", 2)
    g = np.array(ap.gains, float)
    inner_limits = ap.inner.gain_layout.indices(ap.inner.limits)
    g[ap.gain_layout.slice("inner")][inner_limits] = 1e9
    g[ap.gain_layout.slice("filter")][ap.filter_layout.index("fin_limit")] = 1e9
    xn, u = ap.casadi_step(xc, y, r, g)
    J = ca.Function(
        "J",
        [xc, y, r],
        [ca.jacobian(u, ca.vertcat(r, y)), ca.jacobian(u, xc), ca.jacobian(xn, xc), ca.jacobian(xn, ca.vertcat(r, y))],
    )
    y0 = ap.trim.x
    r0 = np.array([y0[STATE_INDEX["z"]], y0[STATE_INDEX["psi"]]])
    D, C, A, B = (np.array(m) for m in J(ap.linearisation_state, y0, r0))  # the depth reference model started
    hand = control.ss(A, B, C, D, ap.dt)
    w = np.logspace(-3, np.log10(np.pi / ap.dt) - 1e-3, 60)
    pairs = {}
    for i in range(2):
        for j in range(14):
            h1 = control.ss(hand.A, hand.B[:, j : j + 1], hand.C[i : i + 1], hand.D[i : i + 1, j : j + 1], ap.dt)
            h2 = control.ss(lin.A, lin.B[:, j : j + 1], lin.C[i : i + 1], lin.D[i : i + 1, j : j + 1], ap.dt)
            pairs[i, j] = (h1.frequency_response(w).complex, h2.frequency_response(w).complex)
    # a channel that is zero (the heading reference to the stern plane) is rounding on both sides: the
    # absolute tolerance is relative to the largest response of the controller
    scale = max(np.max(np.abs(b)) for _, b in pairs.values())
    for a, b in pairs.values():
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-10 * scale)


def test_the_filter_quiets_the_fins_and_costs_little_margin(tmp_path):
    """depth_lqr with its Kalman filter vs the same law on the raw sensors: fin activity (std over the
    run's last quarter) more than halves (0.58 vs 1.30 deg: the filter follows the pressure sensor where its
    model's depth rate drifts); the filter's lag costs about 4 deg of phase margin, under 1 dB of gain."""
    d = load_design(DESIGNS / "depth_lqr.toml")
    raw = _without_filter(tmp_path, "depth_lqr")
    with_kf = fly(d, d.build_flown(), Scenario("nominal"))["metrics"]["fin_activity_deg"]
    without = fly(raw, raw.build_flown(), Scenario("nominal"))["metrics"]["fin_activity_deg"]
    assert with_kf < 0.5 * without and without > 1.0
    a, b = design_margins(d, d.build()).worst, design_margins(raw, raw.build()).worst
    assert abs(a["gain_margin_db"] - b["gain_margin_db"]) < 1.0
    assert 0 < b["phase_margin_deg"] - a["phase_margin_deg"] < 5.0


def test_a_state_feedback_design_breaks_on_raw_sensors_and_holds_with_its_filter(tmp_path):
    """depth_hinf on the raw REMUS sensors wanders 0.25 m off its depth; behind its filter it holds 2.5 cm."""
    d = load_design(DESIGNS / "depth_hinf.toml")
    raw = _without_filter(tmp_path, "depth_hinf")
    good = fly(d, d.build_flown(), Scenario("nominal"))
    bad = fly(raw, raw.build_flown(), Scenario("nominal"))
    assert bad["status"] == "FAIL" and bad["metrics"]["depth_error_m"] > 0.1
    assert good["status"] == "PASS" and good["metrics"]["depth_error_m"] < 0.05


def test_the_filter_does_not_take_the_dvls_ground_velocity_for_sway_through_the_water(tmp_path):
    """A 0.25 m/s current abeam: the DVL's bottom-track v carries the current's body component, which a filter
    fed with it takes for sway (heading 1.2 deg off at the end); estimated from r and psi, v stays through the water."""
    d = load_design(DESIGNS / "heading_lqr.toml")
    sc = Scenario("current abeam", "environment", current=(0.0, 0.25, 0.0))
    good = fly(d, d.build_flown(), sc)
    p = tmp_path / "heading_lqr_dvl.toml"
    p.write_text(
        (DESIGNS / "heading_lqr.toml").read_text().replace("plant_dt = 0.01", "plant_dt = 0.01\nestimator_uses_dvl = true", 1)
    )
    with_dvl = load_design(p)
    bad = fly(with_dvl, with_dvl.build_flown(), sc)
    assert good["status"] == "PASS" and good["metrics"]["heading_error_deg"] < 0.3
    assert bad["status"] == "FAIL" and bad["metrics"]["heading_error_deg"] > 1.0


def test_the_filter_follows_the_pressure_sensor_where_its_model_drifts(tmp_path):
    """Neutral buoyancy: the vehicle slows in the dive and the filter's model (speed held at trim) predicts a
    faster descent. Trusting its model (no depth-rate noise) it sits 0.25 m off; with it, the depth holds."""
    d = load_design(DESIGNS / "depth_lqr.toml")
    p = tmp_path / "depth_lqr_model_depth.toml"
    p.write_text(
        (DESIGNS / "depth_lqr.toml")
        .read_text()
        .replace("plant_dt = 0.01", "plant_dt = 0.01\nestimator_depth_rate_noise_m_s = 0.0", 1)
    )
    trusting = load_design(p)
    sc = Scenario("neutral buoyancy", "environment", overrides=(("B", d.vehicle().W),))
    good, bad = fly(d, d.build_flown(), sc), fly(trusting, trusting.build_flown(), sc)
    assert good["status"] == "PASS" and good["metrics"]["depth_error_m"] < 0.05
    assert bad["status"] == "FAIL" and bad["metrics"]["depth_error_m"] > 0.2


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('[sensors]\nsuite = "perfect"\n', r"sensors.suite' = 'perfect'; allowed: remus100, ideal"),
        ("[sensors.sonar]\nnoise = [1.0]\n", r"unknown key 'sensors.sonar'"),
        ("[sensors.dvl]\nnoise = [0.1, 0.1]\n", r"sensors.dvl.noise' needs 3 finite numbers \(u, v, w\)"),
        ("[sensors.dvl]\nnoise = [0.1, -0.1, 0.1]\n", r"must be >= 0"),
        ("[sensors.dvl]\nlatency_s = 0.5\n", r"latency 0.5 s must be in \[0, period 0.2 s\]"),
        ("[sensors.depth]\ncolour = 1\n", r"unknown key 'sensors.depth.colour'"),
    ],
)
def test_sensor_table_errors_name_the_key(tmp_path, table, message):
    p = tmp_path / "d.toml"
    p.write_text((DESIGNS / "depth_lqr.toml").read_text() + "\n" + table)
    with pytest.raises(DesignError, match=message):
        load_design(p)


def test_design_file_sensor_overrides_in_file_units(tmp_path):
    p = tmp_path / "d.toml"
    p.write_text((DESIGNS / "depth_lqr.toml").read_text() + "\n[sensors.ahrs]\nnoise = [0.2, 0.2, 1.0]\nbias = [0.0, 0.5, 0.0]\n")
    d = load_design(p)
    assert d.sensors.std("psi") == pytest.approx(np.radians(1.0))
    ahrs = next(c for c in d.sensors.channels if c.name == "ahrs")
    assert ahrs.bias[1] == pytest.approx(np.radians(0.5)) and ahrs.period_s == 0.02
    ideal = tmp_path / "i.toml"
    ideal.write_text((DESIGNS / "depth_lqr.toml").read_text() + '\n[sensors]\nsuite = "ideal"\n')
    assert load_design(ideal).sensors.channels == ()


def test_a_filter_that_follows_the_speed_reads_the_filter_designed_at_the_measured_speed(tmp_path):
    """``estimator_follows_speed``: the filter is designed at every envelope speed's trim too (the design speed on the
    grid); frozen at a grid speed its numbers are that speed's filter, designed directly; the compiled step reads them
    at the measured surge speed (interpolated between grid speeds) as the filter run with those numbers does; and a
    law that is scheduled already refuses the key, naming it."""
    from remus_control.trim import trim

    text = (
        (DESIGNS / "depth_lqr.toml").read_text().replace("plant_dt = 0.01", "plant_dt = 0.01\nestimator_follows_speed = true", 1)
    )
    text += "\n[envelope]\nspeed_min_m_s = 1.25\nspeed_max_m_s = 2.0\n"
    p = tmp_path / "follows.toml"
    p.write_text(text)
    d = load_design(p)
    ap = d.build()
    assert ap.filter_speeds == (1.25, 1.5, 1.75, 2.0)
    depth = ap.trim.x[STATE_INDEX["z"]]
    at = trim(d.vehicle(), 1.75, depth=depth)
    direct = kalman_gains(
        d.vehicle(), at, "depth", d.sample_time, d.sensors, **{k: v for k, v in d.estimator_options.items() if k != "speeds"}
    )
    frozen = ap.frozen(1.75)
    assert frozen is not ap and np.array_equal(frozen.filter_gains, ap.pack_filter({"depth": direct}, at.x, [at.u[0], at.u[1]]))
    assert not np.allclose(frozen.filter_gains, ap.filter_gains)  # not the 1.5 m/s filter
    nf = len(ap.filter_x0)
    for u in (1.75, 1.6, 2.4):  # a grid speed, between two, beyond the grid (clamped)
        y = at.x.copy()
        y[STATE_INDEX["u"]] = u
        y[STATE_INDEX["z"]] += 0.3
        xc = np.array(ap.xc0, float)
        compiled = np.array(ap.casadi_step(xc, y, [y[STATE_INDEX["z"]], 0.0], ap.gains)[0]).ravel()[:nf]
        by_hand = np.array(ap.filter(ap.filter_x0, y, ap.filter_gains_at(u))[0]).ravel()
        np.testing.assert_allclose(compiled[: len(by_hand)], by_hand, rtol=1e-12, atol=1e-14)
    sched = (
        (DESIGNS / "depth_heading_lqr.toml")
        .read_text()
        .replace("plant_dt = 0.01", "plant_dt = 0.01\nestimator_follows_speed = true", 1)
    )
    q = tmp_path / "sched.toml"
    q.write_text(sched)
    with pytest.raises(DesignError, match="estimator_follows_speed"):
        load_design(q)
