"""Autopilots on the nonlinear 6-DOF model: convergence, trim holding, linear agreement, MPC constraints."""

import math
import re
import warnings
from pathlib import Path

import control
import numpy as np
import pytest
from helpers import edited_copy

import remus_control as rc
from remus_control.analysis import closed_loop_linear
from remus_control.closedloop import Reference, simulate_closed_loop
from remus_control.designs import load_design
from remus_control.manoeuvre import run_manoeuvre
from remus_control.sensors import IDEAL

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = sorted(p.stem for p in (ROOT / "designs").glob("*.toml"))
OURS = [d for d in DESIGNS if d != "prestero_ch9_pd"]


def fly_ideal(design, **kw):
    """The design's manoeuvre with ideal sensors: these tests check the law on the model, not the sensors."""
    kw.setdefault("sensors", IDEAL)
    return run_manoeuvre(design, **kw)


def test_shipped_designs_cover_the_issue():
    need = {"depth_pid", "heading_pid", "depth_lqr", "heading_lqr", "depth_mpc", "heading_mpc", "prestero_ch9_pd"}
    assert need <= set(DESIGNS)
    assert any(load_design(ROOT / f"designs/{d}.toml").loop == "both" for d in DESIGNS)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name in DESIGNS:
        d = load_design(ROOT / f"designs/{name}.toml")
        out[name] = fly_ideal(d)
    return out


#: Shipped designs known to miss this check, and why (the README's verdict table says the same).
#: (depth_heading_hinf ended its 5 m dive 5 cm short until the filter followed the pressure sensor.)
KNOWN_MISSES: dict = {}


@pytest.mark.xdist_group("autopilots-runs")
@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN_MISSES[n])) if n in KNOWN_MISSES else n for n in OURS],
)
def test_design_manoeuvre_converges_on_nonlinear_model(runs, name):
    """At 1.5 m/s the design's step ends within 5 cm / 0.5 deg of the reference, fins within the limit."""
    r = runs[name]
    tr = r.trajectory
    d = r.design
    if "depth" in d.loops:
        assert abs(tr.z[-1] - tr.z_ref[-1]) < 0.05, (name, tr.z[-1] - tr.z_ref[-1])
    if "heading" in d.loops:
        err = math.degrees(abs(math.remainder(tr.psi[-1] - tr.psi_ref[-1], 2 * math.pi)))
        assert err < 0.5, (name, err)
    limit = d.actuator["fin_limit_deg"]
    assert np.max(np.abs(tr.deg("delta_s_servo"))) <= limit + 1e-9
    assert np.max(np.abs(tr.deg("delta_r_servo"))) <= limit + 1e-9


@pytest.mark.parametrize("name", OURS)
def test_design_holds_trim_with_zero_error(name):
    """No step, the default 7 N buoyant vehicle: the autopilot holds the trim depth and heading."""
    d = load_design(ROOT / f"designs/{name}.toml")
    r = fly_ideal(d, depth_step=0.0, heading_step=0.0, duration=30.0)
    tr = r.trajectory
    if "depth" in d.loops:
        assert np.max(np.abs(tr.z - tr.z[0])) < 1e-3
    if "heading" in d.loops:
        assert np.max(np.abs(tr.psi - tr.psi[0])) < math.radians(0.01)


@pytest.mark.xdist_group("autopilots-runs")
def test_prestero_baseline_is_reproduced_and_beaten(runs):
    """On the 5 m step the published PD never settles (see the limit-cycle test below);
    our designs beat it on final error and on pitch."""
    base = runs["prestero_ch9_pd"].metrics
    assert base["depth_error_m"] > 0.1
    for name in ("depth_pid", "depth_lqr", "depth_mpc"):
        m = runs[name].metrics
        assert m["depth_error_m"] < 0.1 * base["depth_error_m"]
        assert m["pitch_deg"] < base["pitch_deg"]


@pytest.mark.xdist_group("autopilots-runs")
def test_prestero_baseline_small_step_offset_and_large_step_limit_cycle(runs):
    """Reproduce the published law. A 0.1 m step: at neutral buoyancy it settles without
    error; with 7 N of buoyancy it keeps the steady offset the law itself predicts (no
    integral, no trim): delta_s = -Kp (gamma e_z - theta) at the trim gives
    e_z = (theta_trim - delta_s_trim / Kp) / gamma. A 5 m step saturates the fins into a
    bang-bang limit cycle on the nonlinear model (its linear loop is stable)."""
    d = load_design(ROOT / "designs/prestero_ch9_pd.toml")
    neutral = d.vehicle().replace(B=299.0)
    r0 = fly_ideal(d, autopilot=d.build(vehicle=neutral), vehicle=neutral, depth_step=0.1, duration=60.0)
    assert abs(r0.trajectory.z_ref[-1] - r0.trajectory.z[-1]) < 0.005
    ap = d.build()
    r7 = fly_ideal(d, autopilot=ap, depth_step=0.1, duration=60.0)
    tp = ap.trim
    predicted = (tp.x[10] - tp.u[0] / 10.345) / -0.772
    assert predicted > 0.02
    assert r7.trajectory.z_ref[-1] - r7.trajectory.z[-1] == pytest.approx(predicted, rel=0.25)
    big = runs["prestero_ch9_pd"].trajectory
    assert np.ptp(big.z[big.t > big.t[-1] - 10]) > 0.5  # still oscillating after 50 s
    from remus_control.manoeuvre import design_margins

    assert design_margins(d, ap).loops["depth"].closed_loop_stable


def _with_other_axis_held(name):
    """The design's state-feedback law (no filter: these tests check the law and the model); a single-loop
    one gets the other axis from the combined LQR design."""
    from remus_control.autopilots import Combined

    d = load_design(ROOT / f"designs/{name}.toml")
    ap = d.build(estimated=False)
    if len(d.loops) == 1:
        other = load_design(ROOT / "designs/depth_heading_lqr.toml").build(estimated=False)
        ap = Combined(ap, other.heading) if d.loops == ("depth",) else Combined(other.depth, ap)
    return d, ap


def _step_pair(d, ap, loop, step, full: bool):
    from remus_control.analysis import closed_loop_linear_full

    r = fly_ideal(
        d,
        autopilot=ap,
        duration=30.0,
        depth_step=step if loop == "depth" else 0.0,
        heading_step=step if loop == "heading" else 0.0,
    )
    n = int(round(30.0 / ap.dt)) + 1
    t = np.arange(n) * ap.dt
    out = "z" if loop == "depth" else "psi"
    if full:
        cl = closed_loop_linear_full(d.vehicle(), ap)
        U = np.zeros((2, n))
        U[0 if loop == "depth" else 1] = step
    else:
        cl = closed_loop_linear(d.vehicle(), getattr(ap, loop), loop)
        U = np.full(n, step)
    y_lin = np.asarray(control.forced_response(cl, t, U).outputs[list(cl.output_labels).index(out)])
    k = 8 if loop == "depth" else 11
    y_nl = r.trajectory.x[:: int(round(ap.dt / d.plant_dt)), k][:n] - r.trajectory.x[0, k]
    return float(np.max(np.abs(y_nl - y_lin)) / step)


@pytest.mark.parametrize("name", ["depth_heading_lqr", "depth_pid", "heading_pid", "depth_mpc", "heading_mpc"])
def test_linear_closed_loop_agrees_with_nonlinear(name):
    """Tiny steps (2 cm, 0.2 deg), 30 s: the python-control closed loop on the full 12-state
    linear model and the nonlinear closed loop agree within 2 % of the step, and the
    error grows with the step (x4): it is the nonlinearity (the quadratic drag Mqq q|q|,
    Yvv v|v| that the linearisation at zero rates drops; fin saturation), not a wrong
    model. On the decoupled design model the floor is higher and does not shrink with
    the step: the coupling at the -5.3 deg rolled trim (cross blocks 4-7 % of the kept
    ones, see the coupling report), so it gets 8 %. A single-loop design flies with the
    other axis held by the combined LQR: left free, that open-loop-unstable axis drifts. A depth loop
    behind a reference model (``[reference]``) is smoothed so far that both steps sit at the floor."""
    warnings.simplefilter("ignore")
    d, ap = _with_other_axis_held(name)
    for loop in d.loops:
        small = 0.02 if loop == "depth" else math.radians(0.2)
        e_full = _step_pair(d, ap, loop, small, full=True)
        e_full_big = _step_pair(d, ap, loop, 4 * small, full=True)
        e_dec = _step_pair(d, ap, loop, small, full=False)
        assert e_full < 0.02, (loop, e_full)
        if loop == "depth" and d.reference:  # the reference model keeps both steps linear: the floor, within 1 %
            assert max(e_full, e_full_big) < 0.01, (loop, e_full, e_full_big)
        else:
            assert e_full_big > e_full, (loop, e_full, e_full_big)
        assert e_dec < 0.08, (loop, e_dec)


def test_heading_wraps_the_short_way():
    """350 deg -> 10 deg is a 20 deg turn to starboard, not 340 deg to port."""
    d = load_design(ROOT / "designs/heading_pid.toml")
    r = fly_ideal(d, initial_heading=math.radians(350), heading_step=math.radians(20), duration=40.0)
    psi = np.degrees(np.unwrap(r.trajectory.psi))
    assert psi.min() > 349.0 and psi.max() < 350 + 20 * 1.15
    assert abs(math.remainder(math.radians(psi[-1] - 10.0), 2 * math.pi)) < math.radians(0.5)


@pytest.mark.parametrize("name", ["depth_pid", "depth_lqr", "depth_mpc"])
def test_anti_windup_large_depth_step(name):
    """A 20 m step keeps a large error for tens of seconds (fins or pitch command at their limits):
    an integrator left running would wind up; it must not overshoot wildly (< 10 %)."""
    d = load_design(ROOT / f"designs/{name}.toml")
    r = fly_ideal(d, depth_step=20.0, duration=240.0)
    tr = r.trajectory
    assert np.sum(np.abs(tr.z - tr.z_ref) > 2.0) * d.plant_dt > 20.0
    assert r.metrics["depth_overshoot_pct"] < 10.0
    assert abs(r.trajectory.z[-1] - r.trajectory.z_ref[-1]) < 0.1


def test_pid_without_conditional_integration_would_wind_up():
    """The anti-windup test can fail: disable it (integrate always) and the same step overshoots more."""
    import casadi as ca

    from remus_control.autopilots import pid

    d = load_design(ROOT / "designs/depth_pid.toml")
    ap = d.build()
    f = ap.casadi_step
    xc, y, r_, g = ca.SX.sym("xc", 5), ca.SX.sym("y", 12), ca.SX.sym("r", 2), ca.SX.sym("g", len(ap.gains))
    xn, u = f(xc, y, r_, g)
    e = r_[0] - y[8]
    xn_windup = ca.vertcat(xc[0] + g[0] * e, xn[1:])
    ap.casadi_step = ca.Function("ap_pid_depth_windup", [xc, y, r_, g], [xn_windup, u])
    bad = fly_ideal(d, autopilot=ap, depth_step=20.0, duration=120.0).metrics["depth_overshoot_pct"]
    good = fly_ideal(d, depth_step=20.0, duration=120.0).metrics["depth_overshoot_pct"]
    assert bad > good + 5.0
    assert pid  # the module whose law is replaced here


@pytest.mark.parametrize("band", [None, 0.02])
def test_pid_depth_integral_runs_only_within_its_band(tmp_path, band):
    """``[depth] integral_band_m``: the depth integral moves for an error inside the band and holds outside it
    (with no band, both move); the pitch command and the fin are inside their limits for both errors."""
    text = (ROOT / "designs/depth_pid.toml").read_text()
    if band is not None:
        text = text.replace("[depth]\n", f"[depth]\nintegral_band_m = {band}\n", 1)
    (tmp_path / "d.toml").write_text(text)
    ap = load_design(tmp_path / "d.toml").build()
    y = ap.trim.x.copy()
    moved = {}
    for e in (0.01, 0.03):
        xn, u = ap.casadi_step(ap.linearisation_state, y, [y[8] + e, y[11]], ap.gains)
        assert abs(float(u[0])) < ap.fin_limit - 0.01
        moved[e] = float(xn[0]) != 0.0
    assert moved == {0.01: True, 0.03: band is None}


@pytest.mark.parametrize("name", ["depth_pid", "depth_lqr", "depth_mpc", "heading_pid", "heading_lqr", "heading_mpc"])
def test_reset_really_resets(name):
    d = load_design(ROOT / f"designs/{name}.toml")
    ap = d.build()
    y = ap.trim.x.copy()
    ref = np.array([y[8] + 0.05, y[11] + 0.01])  # small: integrators move, nothing saturates
    first = [ap.step(y, ref) for _ in range(20)]
    ap.reset()
    again = [ap.step(y, ref) for _ in range(20)]
    np.testing.assert_array_equal(np.array(first), np.array(again))
    assert not np.allclose(first[0], first[-1])  # the internal state did change


def test_casadi_step_and_compiled_loop_agree():
    """The Python step() and the compiled closed loop run the same law: same trajectory."""
    d = load_design(ROOT / "designs/depth_lqr.toml")
    ap = d.build()
    v = d.vehicle()
    x0 = ap.trim.x
    ref = Reference(x0[8] + 2.0, 0.0)
    fast = simulate_closed_loop(v, ap, x0, 10.0, ref)

    class PythonOnly:
        """The same autopilot seen through its Python step() only."""

        def __init__(self, inner):
            self.inner, self.dt, self.trim, self.casadi_step = inner, inner.dt, inner.trim, None

        def reset(self):
            self.inner.reset()

        def step(self, y, r):
            return self.inner.step(y, r)

    slow = simulate_closed_loop(v, PythonOnly(ap), x0, 10.0, ref)
    np.testing.assert_allclose(fast.x, slow.x, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("solver", ["daqp", "qpoases"])
@pytest.mark.parametrize("name", ["depth_mpc", "heading_mpc"])
def test_mpc_respects_fin_angle_and_rate(name, solver):
    """At every sample of a large step the commanded fin is within its angle limit and moves
    at most rate x sample time from the previous command (hard QP constraints)."""
    loop = "depth" if "depth" in name else "heading"
    d = load_design(ROOT / f"designs/{name}.toml").with_params({"actuator.fin_limit_deg": 10.0, f"{loop}.solver": solver})
    kw = {"depth_step": 15.0} if "depth" in name else {"heading_step": math.radians(120)}
    r = fly_ideal(d, duration=40.0, **kw)
    tr = r.trajectory
    fin = "delta_s_cmd" if "depth" in name else "delta_r_cmd"
    cmd = tr[fin][:: int(round(d.sample_time / d.plant_dt))]
    lim = math.radians(d.actuator["fin_limit_deg"])
    du = math.radians(d.actuator["fin_rate_limit_deg_s"]) * d.sample_time
    assert np.max(np.abs(cmd)) <= lim + 1e-7
    assert np.max(np.abs(np.diff(cmd))) <= du + 1e-6
    assert np.max(np.abs(np.diff(cmd))) > 0.9 * du  # the rate limit is really active in this step
    assert np.max(np.abs(cmd)) > lim - 1e-3  # and so is the angle limit


def test_a_qpoases_mpc_prints_no_licence_banner(capfd):
    """qpOASES prints its licence banner on file descriptor 1 when its first QP object is made (at the first solve,
    past the quiet block around the solver's creation): a run's output showed it once per QP."""
    d = load_design(ROOT / "designs/depth_mpc.toml").with_params({"depth.solver": "qpoases"})
    capfd.readouterr()
    fly_ideal(d, duration=2.0)
    out = capfd.readouterr().out
    assert "qpOASES" not in out and "Lesser General Public License" not in out


def test_mpc_infeasible_problem_is_reported():
    """A hard pitch limit violated at the start makes the QP infeasible: SolverError, not a silent command."""
    d = load_design(ROOT / "designs/depth_mpc.toml").with_params({"depth.pitch_limit": "hard", "depth.theta_max_deg": 2.0})
    x0 = np.zeros(12)
    x0[10] = math.radians(25)
    with pytest.raises(rc.SolverError, match="infeasible|failed"):
        fly_ideal(d, x0_offset=x0, duration=5.0)


def test_mpc_matches_python_control_unconstrained():
    """Cross-check: with no active constraint, the MPC's first move equals the unconstrained
    finite-horizon LQ solution computed independently with python-control's dlqr-style recursion."""
    import scipy.linalg

    d = load_design(ROOT / "designs/depth_mpc.toml")
    ap = d.build(estimated=False)
    mpc = ap.mpc
    x = np.array([0.001, 0.0005, 0.02, 0.001, 0.0])
    u = mpc.solve(x, 0.0)
    Kx, Ku = mpc.gain()
    assert u == pytest.approx(-(Kx @ x), rel=1e-6, abs=1e-9)
    # the DARE terminal weight makes the infinite-horizon LQR (with move weight S = 0) the limit
    d0 = d.with_params({"depth.S": 0.0})
    mpc0 = d0.build(estimated=False).mpc
    A, B = __import__("remus_control.autopilots.lqr", fromlist=["x"]).augmented_model(
        __import__("remus_control.linearize", fromlist=["x"]).decouple(rc_lin(d0))[0], d0.sample_time, "z"
    )
    K, _, _ = control.dlqr(A, B, np.diag(d0.params["depth"]["Q"]), d0.params["depth"]["R"])
    np.testing.assert_allclose(mpc0.gain()[0], np.asarray(K).ravel(), rtol=1e-6)
    assert scipy.linalg  # noqa


def rc_lin(d):
    from remus_control.linearize import linearize

    return linearize(d.vehicle(), d.trim_point())


BAD = [
    ("sample_time = 0.1", "sample_time = -0.1", "'sample_time' = -0.1 is out of range"),
    ("fin_limit_deg = 13.6", "fin_limit_deg = 20.0", "'actuator.fin_limit_deg' = 20.0 is out of range"),
    ("R = 7.0", "R = 0.0", "'depth.R' = 0.0 is out of range"),
    ("Q = [2.0, 60.0, 5.0, 2.0, 0.03]", "Q = [2.0, -60.0, 5.0, 2.0, 0.03]", "weights must be positive"),
    ("Q = [2.0, 60.0, 5.0, 2.0, 0.03]", "Q = [2.0, 60.0]", "must be a list of 5 numbers"),
    ('method = "lqr"', 'method = "fuzzy"', "'method' = 'fuzzy'; allowed"),
    ("error_max_m = 1.4", "error_max_m = 1.4\ncolour = 3", "unknown key 'depth.colour'"),
    ("speed = 1.5", 'speed = "fast"', "'speed' must be a number"),
    ("speed = 1.5", "speed = 1.0", "'speed' = 1.0 m/s: no trim"),
    ("depth_error_m_max = 0.05", "depth_error_m_max = 0.05\nbeauty_max = 1", "unknown key 'requirements.beauty_max'"),
]


@pytest.mark.parametrize(
    "new, match",
    [
        ("speed_exponents_above = [4.0, 3.0]", "'depth.speed_exponents_above' must be a list of 3 numbers"),
        ("speed_exponents_above = [4.0, 3.0, 11.0]", "'depth.speed_exponents_above': each entry must be <= 10.0"),
        ("speed_exponents_above = [4.0, 0.0, 1.6]", "'depth.speed_exponents_above': weights must be positive"),
    ],
)
def test_bad_pid_speed_exponents(tmp_path, new, match):
    text = (ROOT / "designs/depth_heading_pid.toml").read_text()
    p = tmp_path / "bad.toml"
    p.write_text(re.sub(r"(?m)^speed_exponents_above = \[[^]]*\]", new, text))
    with pytest.raises(rc.DesignError) as err:
        load_design(p).build()
    assert match in str(err.value) and str(p) in str(err.value)


@pytest.mark.parametrize(
    "value, match",
    [
        ("0.0", r"'depth.integral_band_m' = 0.0 is out of range \(0.0, inf\]"),
        ('"wide"', "'depth.integral_band_m' must be a number"),
    ],
)
def test_bad_pid_integral_band(tmp_path, value, match):
    text, n = re.subn(
        r"(?m)^integral_band_m = 0\.3", f"integral_band_m = {value}", (ROOT / "designs/depth_heading_pid.toml").read_text()
    )
    assert n == 1
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(rc.DesignError, match=match) as err:
        load_design(p).build()
    assert str(p) in str(err.value)


@pytest.mark.parametrize("old, new, match", BAD)
def test_bad_design_files(tmp_path, old, new, match):
    text = (ROOT / "tests/data/depth_lqr_fixture.toml").read_text()  # frozen: tuning the shipped design moves its numbers
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new))
    with pytest.raises(rc.DesignError) as err:
        load_design(p).build()
    assert match in str(err.value) and str(p) in str(err.value)


def test_run_cli(tmp_path, capsys):
    from remus_control.cli import main

    assert main(["run", str(ROOT / "designs/heading_lqr.toml"), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "FAIL" not in out
    assert (tmp_path / "heading_lqr" / "heading_lqr.csv").exists()
    assert main(["run", str(ROOT / "designs/prestero_ch9_pd.toml"), "--out", str(tmp_path)]) == 1


def test_hinf_synthesis_delay_buys_the_heading_margins_at_every_envelope_speed(tmp_path):
    """``synthesis_delay_s``: the synthesis model sees the sample and hold and the computation. The shipped heading
    law meets GM 6 dB, PM 45 deg and DM 0.2 s at every envelope speed, on the full 12-state model with the depth loop
    closed (the verification's; lowest 6.04 dB, 52.5 deg, 0.211 s) and on the decoupled yaw model; the same weights
    synthesised without the delay lose them at 2.5 m/s (on the decoupled model PM < 30 deg, delay margin < 0.1 s, under
    a sample time). The previous weights, searched on the decoupled model, missed the delay margin on the full one
    from 2.25 m/s (0.186 s at 2.5 m/s): the roll mode is in that loop (README)."""
    from remus_control.manoeuvre import design_margins
    from remus_control.trim import trim

    text = (ROOT / "designs/depth_heading_hinf.toml").read_text()
    head, _, rest = text.partition("[heading]\n")
    assert "synthesis_delay_s = " in rest.split("[manoeuvre]")[0]
    plain = tmp_path / "hinf_plain.toml"
    plain.write_text(
        head + "[heading]\n" + re.sub(r"^synthesis_delay_s = [^\n]*", "synthesis_delay_s = 0.0", rest, count=1, flags=re.M)
    )

    def heading(path, speeds, full_models=(False,)):
        """The heading loop's margins at those speeds, for each model asked (full 12-state: True), from one build."""
        d = load_design(path)
        ap = d.build()
        return {
            full: [
                design_margins(d, ap, plant_trim=trim(d.vehicle(), s, depth=ap.trim.x[8]), full_model=full).loops["heading"]
                for s in speeds
            ]
            for full in full_models
        }

    speeds = (1.25, 1.5, 1.75, 2.0, 2.25, 2.5)
    for full, loops in heading(ROOT / "designs/depth_heading_hinf.toml", speeds, full_models=(True, False)).items():
        assert len(loops) == len(speeds)
        for a in loops:
            assert a.gain_margin_db >= 6.0 and a.phase_margin_deg >= 45.0 and a.delay_margin_s >= 0.2, (full, a)
    ((a,),) = heading(plain, (2.5,)).values()
    assert a.phase_margin_deg < 30.0 and a.delay_margin_s < 0.1, a
    previous = tmp_path / "hinf_previous.toml"
    old = {"synthesis_delay_s": 0.156, "s_peak": 1.54, "s_bandwidth_rad_s": 0.352, "ks_gain": 0.0402, "inner_weight": 0.142}
    for key, value in old.items():
        rest, n = re.subn(rf"(?m)^{key} = [^\n]*", f"{key} = {value}", rest, count=1)
        assert n == 1, key
    previous.write_text(head + "[heading]\n" + rest)
    ((a,),) = heading(previous, (2.5,), full_models=(True,)).values()
    assert a.delay_margin_s < 0.2, a


def test_inverse_tustin_is_undone_by_tustin_and_maps_the_unit_circle_to_the_imaginary_axis():
    """``inverse_tustin``: Tustin's transform of its result is the sampled system it was given, and its response at
    ``w = (2 / dt) tan(omega dt / 2)`` is the sampled one at ``z = exp(j omega dt)`` (so the H-infinity norms agree)."""
    import control

    from remus_control.autopilots.hinf import inverse_tustin, shift_origin_poles
    from remus_control.linearize import decouple_loop, linearize
    from remus_control.trim import trim

    v = load_design(ROOT / "designs/depth_heading_hinf.toml").vehicle()
    G = shift_origin_poles(decouple_loop(linearize(v, trim(v, 2.5)), "depth").sys, 1e-3)  # its unstable pitch mode too
    dt = 0.1
    Gd = control.c2d(G, dt, method="zoh")
    Gw = inverse_tustin(Gd)
    back = control.c2d(Gw, dt, method="tustin")
    omega = np.array([0.01, 0.3, 1.0, 5.0, 20.0, 31.0])
    ref = Gd(np.exp(1j * omega * dt))
    np.testing.assert_allclose(back(np.exp(1j * omega * dt)), ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Gw(1j * (2 / dt) * np.tan(omega * dt / 2)), ref, rtol=1e-9, atol=1e-12)
    unstable_w = np.linalg.eigvals(Gw.A).real > 0
    unstable_z = np.abs(np.linalg.eigvals(Gd.A)) > 1
    assert Gw.isctime() and unstable_w.sum() == unstable_z.sum() >= 2  # the pitch modes and the shifted depth integral


def test_hinf_synthesis_is_made_once_per_process_for_the_same_inputs(monkeypatch):
    """The same design built again reads the controller its first build synthesised: slycot is not called again and
    the matrices are the same bits; a weight one part in 1e12 off is another synthesis."""
    calls = []
    real = control.mixsyn
    monkeypatch.setattr(control, "mixsyn", lambda *a: calls.append(1) or real(*a))
    d = load_design(ROOT / "designs/depth_hinf.toml")
    k = d.param("depth.ks_gain") * (1 + 2**-41)  # a value no other test synthesises
    first = d.with_params({"depth.ks_gain": k}).build(estimated=False)
    n = len(calls)
    again = d.with_params({"depth.ks_gain": k}).build(estimated=False)
    assert n >= 1 and len(calls) == n and again.controller is not first.controller
    for m in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(again.controller, m), getattr(first.controller, m))
    assert again.gamma == first.gamma and again.controller.input_labels == first.controller.input_labels
    other = d.with_params({"depth.ks_gain": k * (1 + 1e-12)}).build(estimated=False)
    assert len(calls) > n and not np.array_equal(other.controller.C, first.controller.C)


def test_hinf_sampled_synthesis_buys_the_depth_margins_at_every_envelope_speed(tmp_path):
    """``synthesis = "sampled"``: ``depth_heading_hinf``'s depth law is synthesised for the plant sampled with its hold
    (w-plane). It meets GM 6 dB, PM 45 deg and DM 0.2 s at every envelope speed on the full 12-state model (lowest
    6.60 dB, 48.0 deg, 0.216 s at 2.5 m/s); the same weights synthesised for the continuous plant lose the gain and
    delay margins at 2.5 m/s (5.30 dB, 0.165 s), as every continuous synthesis tried did (docs/designs.md)."""
    from remus_control.manoeuvre import design_margins
    from remus_control.trim import trim

    path = ROOT / "designs/depth_heading_hinf.toml"
    text = path.read_text()
    continuous = tmp_path / "hinf_continuous.toml"
    text, n = re.subn(r'(?m)^synthesis = "sampled"$', 'synthesis = "continuous"', text)
    assert n == 1
    continuous.write_text(text)

    def depth(p, speeds):
        d = load_design(p)
        ap = d.build()
        out = []
        for s in speeds:
            m = design_margins(d, ap, plant_trim=trim(d.vehicle(), s, depth=ap.trim.x[8]))
            assert m.stable, (p, s)
            out.append(m.loops["depth"])
        return out

    for a in depth(path, (1.25, 1.5, 1.75, 2.0, 2.25, 2.5)):
        assert a.gain_margin_db >= 6.0 and a.phase_margin_deg >= 45.0 and a.delay_margin_s >= 0.2, a
    (a,) = depth(continuous, (2.5,))
    assert a.gain_margin_db < 6.0 and a.delay_margin_s < 0.2, a


def test_hinf_slow_states_hold_only_while_the_fin_saturates():
    """The H-infinity law's integrators go on with the limited error while the error is beyond ``error_max`` and the
    fin is free, and hold while the fin saturates. Held also while the error was limited, a disturbance that needs more
    fin than the trim's drove the vehicle past ``error_max`` before the integral took it up, and it never came back:
    ``depth_heading_hinf`` with neutral buoyancy ended 22 m off its 5 m dive (it now ends within 2 m)."""
    from remus_control.autopilots.lti import SHAPING
    from remus_control.campaign import fly_run
    from remus_control.scenarios import scenario_set

    d = load_design(ROOT / "designs/depth_hinf.toml")
    ap = d.build(estimated=False)
    tp, ns = ap.trim, ap.n_slow
    k = ap.gain_layout.split(np.asarray(ap.gains, float))
    n = len(k["C"])
    assert ns >= 1 and n > ns
    z_ref = tp.x[8] + 1.5 * ap.settings["error_max"]  # the error limited, the shaped reference already there
    xc = np.array(ap.linearisation_state, float)
    xc[SHAPING.slice("reference")] = z_ref
    slow = slice(SHAPING.size, SHAPING.size + ns)
    xc[slow] = 1e-3

    def step(fin_dev):
        """One sample with the fast states set so that the law asks for ``fin_dev`` (rad) about the trim fin."""
        x = xc.copy()
        e = ap.settings["error_max"]
        c_fast = k["C"][ns:]
        x[SHAPING.size + ns :] = c_fast * (fin_dev - k["D"][0] * e - k["C"][:ns] @ xc[slow]) / (c_fast @ c_fast)
        xn, u = ap.casadi_step(x, tp.x, [z_ref, tp.x[11]], ap.gains)
        return np.array(xn).ravel(), float(np.array(u).ravel()[0])

    xn, u = step(0.0)
    assert abs(u - k["trim_delta_s"]) < 1e-9  # the fin is free: the slow states integrate the limited error
    assert np.all(np.abs(xn[slow] - xc[slow]) > 1e-9)
    xn, u = step(1.0)  # the law asks for more stern plane than there is
    assert abs(abs(u) - ap.fin_limit) < 1e-12
    np.testing.assert_array_equal(xn[slow], xc[slow])  # saturated: held

    d = load_design(ROOT / "designs/depth_heading_hinf.toml")
    (sc,) = [s for s in scenario_set(d, "default") if s.name == "neutral buoyancy"]
    assert fly_run(d, d.build_flown(), sc).metrics["depth_error_m"] < 2.0


def test_hinf_depth_error_limit_leaves_its_conditionally_stable_loop_stable_in_the_large(tmp_path):
    """``depth_heading_hinf``'s depth loop is only conditionally stable (the pitch mode is unstable: less loop gain
    destabilises it), and limiting the depth error is less gain: with the error limited to 0.73 m (the LQR's figure,
    before) neutral buoyancy's 5 m dive swings the pitch past 45 deg; limited to 2 m it stays within 15 deg. It then
    ends within the 5 cm its requirement allows because its filter estimates a constant depth rate
    (``estimator_depth_rate_bias_m_s``): without that the filter's depth-rate model, which assumes the design's
    buoyancy, holds it more than 10 cm off (docs/designs.md)."""
    from remus_control.campaign import fly_run
    from remus_control.scenarios import scenario_set

    path = ROOT / "designs/depth_heading_hinf.toml"
    variants = {"shipped": path}
    for label, pattern, new in (
        ("0.73 m", r"(?m)^error_max_m = 2.0$", "error_max_m = 0.73"),
        ("no bias", r"(?m)^estimator_depth_rate_bias_m_s = \S+$", "estimator_depth_rate_bias_m_s = 0.0"),
    ):
        text, n = re.subn(pattern, new, path.read_text())
        assert n == 1, label
        variants[label] = tmp_path / label.replace(" ", "_") / "depth_heading_hinf.toml"
        variants[label].parent.mkdir()
        variants[label].write_text(text)
    flown = {}
    for label, p in variants.items():
        d = load_design(p)
        (sc,) = [s for s in scenario_set(d, "default") if s.name == "neutral buoyancy"]
        tr = fly_run(d, d.build_flown(), sc).trajectory
        flown[label] = (float(np.abs(tr.deg("theta")).max()), float(abs(tr.z[-1] - tr.z_ref[-1])))
    assert flown["shipped"][0] < 15.0 and flown["shipped"][1] < 0.05, flown
    assert flown["0.73 m"][0] > 45.0 and flown["0.73 m"][1] > 1.0, flown
    assert flown["no bias"][1] > 0.1, flown  # the filter, not the law, held it off


def test_hinf_gentler_depth_reference_keeps_its_conditionally_stable_loop_on_the_unadjusted_coefficients(tmp_path):
    """``depth_heading_hinf``'s depth loop is conditionally stable: on Prestero's unadjusted coefficients the 5 m dive
    behind a 0.3 rad/s depth reference model saturates the stern plane and the loop runs away (pitch past 60 deg, metres
    off at the end); behind the shipped 0.2 rad/s the dive starts gentler and the run ends within its 5 cm (docs/designs.md)."""
    from remus_control.campaign import fly
    from remus_control.scenarios import scenario_set

    path = ROOT / "designs/depth_heading_hinf.toml"
    gentler = edited_copy(path, tmp_path, r"(?m)^depth_bandwidth_rad_s = 0\.2$", "depth_bandwidth_rad_s = 0.3")
    flown = {}
    for label, p in (("0.2", path), ("0.3", gentler)):
        d = load_design(p)
        (sc,) = [s for s in scenario_set(d, "default") if s.name == "parameter set prestero2001-unadjusted"]
        r = fly(d, d.build_flown(), sc)
        flown[label] = (r["metrics"]["pitch_deg"], r["metrics"]["depth_error_m"], r["passed"])
    assert flown["0.2"][0] < 30.0 and flown["0.2"][1] < 0.05 and flown["0.2"][2], flown
    assert flown["0.3"][0] > 60.0 and flown["0.3"][1] > 1.0 and not flown["0.3"][2], flown


def test_hinf_heading_reference_model_keeps_the_misaligned_turn_within_its_overshoot(tmp_path):
    """``depth_heading_hinf``'s heading command goes through its reference model with a 6 s time constant: with a
    2.5 deg rudder misalignment the 45 deg turn does not overshoot; with the 3 s it had, 5.2 deg (4.5 allowed)."""
    path = ROOT / "designs/depth_heading_hinf.toml"
    depth, heading = path.read_text().split("[heading]\n")
    heading, n = re.subn(r"(?m)^reference_time_constant_s = 6\.0$", "reference_time_constant_s = 3.0", heading)
    assert n == 1
    (tmp_path / "depth_heading_hinf.toml").write_text(depth + "[heading]\n" + heading)
    from remus_control.campaign import fly_run
    from remus_control.scenarios import scenario_set

    overshoot = {}
    for label, p in (("6 s", path), ("3 s", tmp_path / "depth_heading_hinf.toml")):
        d = load_design(p)
        (sc,) = [s for s in scenario_set(d, "default") if s.name == "rudder misaligned -2.5 deg"]
        overshoot[label] = fly_run(d, d.build_flown(), sc).metrics["heading_overshoot_deg"]
    bound = max(0.1 * 45.0, load_design(path).requirements["heading_overshoot_deg_max"])
    assert overshoot["6 s"] < 1.0 and bound < overshoot["3 s"], overshoot
