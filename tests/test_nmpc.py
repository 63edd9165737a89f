"""Nonlinear MPC: its linear equivalent is the law that runs, its margins break a MIMO law correctly, its limits hold."""

import math
from pathlib import Path

import control
import numpy as np
import pytest

from remus_control.analysis import closed_loop_linear, frequency_response, internally_stable, loop_transfer
from remus_control.autopilots import METHODS
from remus_control.autopilots.nmpc_model import HELD
from remus_control.autopilots.shaper import Shaped
from remus_control.cli import main
from remus_control.designs import load_design
from remus_control.errors import DesignError
from remus_control.loops import FIN_NAMES, REFERENCE_NAMES
from remus_control.manoeuvre import check_design, design_margins, run_manoeuvre
from remus_control.model import STATE_INDEX, STATE_NAMES
from remus_control.trim import trim

ROOT = Path(__file__).resolve().parents[1]
NMPC = ROOT / "designs/depth_heading_nmpc.toml"


def _variant(tmp_path, old: str, new: str) -> Path:
    text = NMPC.read_text()
    assert old in text
    p = tmp_path / "nmpc.toml"
    p.write_text(text.replace(old, new))
    return p


def test_nmpc_is_a_registered_joint_method_of_both_loops(tmp_path):
    assert METHODS["nmpc"].joint and set(METHODS["nmpc"].loops()) == {"depth", "heading"}
    bad = _variant(tmp_path, 'loop = "both"', 'loop = "depth"')
    with pytest.raises(DesignError, match="controls depth and heading together"):
        load_design(bad)


def _law(d):
    """The law behind the design's reference models (depth and heading: their own linear parts are test_shaper.py's)."""
    ap = d.build(estimated=False)
    assert isinstance(ap, Shaped)
    while isinstance(ap, Shaped):
        ap = ap.inner
    return ap


def _first_move_law(d):
    ap = _law(d)  # the law: its first move after a reset is the one linear() stands for

    def first_move(y, r):  # a sample of the running law: the disturbance estimate compares with its prediction
        ap.reset()
        ap.xc[HELD.index("started")] = 1.0
        return ap.step(y, r)

    return ap, first_move


@pytest.mark.parametrize("qp_solver", ["daqp", "qrqp"])
def test_linear_equivalent_is_the_first_iteration_law(tmp_path, qp_solver):
    """Central differences of the real-time iteration at the trim (an exact active-set QP: the condensed one on
    DAQP the design flies, the sparse one on qrqp) equal linear(): the KKT sensitivity of the first move."""
    d = load_design(_variant(tmp_path, 'qp_solver = "daqp"', f'qp_solver = "{qp_solver}"'))
    ap, first_move = _first_move_law(d)
    assert (ap.casadi_step is not None) == (qp_solver == "daqp")  # condensed: one casadi function
    L = ap.linear()
    y0 = ap.trim.x.copy()
    r0 = np.array([y0[STATE_NAMES.index("z")], y0[STATE_NAMES.index("psi")]])
    h = 1e-5
    for name in ("z", "w", "q", "theta", "psi", "v", "r", "u", "phi", "p"):
        i = STATE_NAMES.index(name)
        e = np.zeros(12)
        e[i] = h
        fd = (first_move(y0 + e, r0) - first_move(y0 - e, r0)) / (2 * h)
        np.testing.assert_allclose(fd, L.D[:, len(REFERENCE_NAMES) + i], rtol=1e-3, atol=1e-5, err_msg=name)
    for k, name in enumerate(REFERENCE_NAMES):
        e = np.zeros(2)
        e[k] = h
        fd = (first_move(y0, r0 + e) - first_move(y0, r0 - e)) / (2 * h)
        np.testing.assert_allclose(fd, L.D[:, k], rtol=1e-3, atol=1e-5, err_msg=name)


def test_condensed_iteration_solves_the_sparse_qp(tmp_path, monkeypatch):
    """Away from the trim, with the fin-rate and pitch rows active: the condensed QP on DAQP and the sparse QP on
    OSQP (the same linearisation) give the same commands along a run, to OSQP's tolerance (tightened to 1e-10 here:
    at its shipped 1e-6 the Riccati terminal cost's scaling leaves 1e-3 rad), and the condensed iteration called
    from Python is the compiled loop's, to the bit."""
    from remus_control.autopilots import nmpc
    from remus_control.closedloop import SteppedFromPython

    monkeypatch.setattr(nmpc, "OSQP_EPS", 1e-10)
    monkeypatch.setattr(nmpc, "OSQP_MAX_ITER", 100000)

    # the heading unshaped (heading_rate_deg_s = 0): the raw 90 deg step takes the fins to their rate limit
    raw = _variant(tmp_path, "heading_rate_deg_s = 10.0", "heading_rate_deg_s = 0.0")
    sparse_file = tmp_path / "sparse.toml"
    sparse_file.write_text(raw.read_text().replace('qp_solver = "daqp"', 'qp_solver = "osqp"'))
    sparse, condensed = load_design(sparse_file), load_design(raw)
    kw = {"depth_step": 5.0, "heading_step": math.radians(90), "duration": 20.0}
    a = SteppedFromPython(sparse.build_flown())
    run_manoeuvre(sparse, autopilot=a, **kw)
    ap = condensed.build_flown()
    ap.reset()
    worst = max(float(np.max(np.abs(ap.step(y, r) - c))) for y, r, c in zip(a.y, a.ref, a.cmd))
    rate = math.radians(condensed.actuator["fin_rate_limit_deg_s"]) * condensed.sample_time
    moves = np.abs(np.diff(np.array(a.cmd), axis=0))
    assert moves.max() >= rate * (1 - 1e-3)  # the fin-rate limit is active on this manoeuvre
    assert worst <= 1e-6, worst  # rad: OSQP stops at eps 1e-10 of a QP whose fin entries are ~0.1 rad
    b = SteppedFromPython(condensed.build_flown())
    python = run_manoeuvre(condensed, autopilot=b, **kw).trajectory.x
    compiled = run_manoeuvre(condensed, autopilot=condensed.build_flown(), **kw).trajectory.x
    assert np.array_equal(python, compiled)


def test_joint_loop_at_a_time_break_equals_the_mimo_formula():
    """With G = K P (fin commands from plant fin inputs, full model), the loop broken at fin i with fin j closed is
    L_i = -(G_ii + G_ij G_ji / (1 - G_jj)); by hand from the frequency responses, it equals the interconnected
    loop the margins are computed on."""
    d = load_design(NMPC)
    ap = d.build(estimated=False)
    v = d.vehicle()
    h = ap.dt
    from remus_control.linearize import linearize

    full = linearize(v, ap.trim).sys
    P = control.c2d(full, h, method="zoh")
    fins = [list(full.input_labels).index(f) for f in FIN_NAMES]
    K = ap.linear()
    cols = [list(K.input_labels).index(s) for s in STATE_NAMES]
    w = np.array([0.05, 0.3, 1.0, 3.0])
    for i, loop in enumerate(("depth", "heading")):
        L, _, _ = loop_transfer(v, ap, loop)
        Lw = frequency_response(L, w, h)
        j = 1 - i
        for k, wk in enumerate(w):
            z = np.exp(1j * wk * h)
            Pz = P.C @ np.linalg.solve(z * np.eye(P.nstates) - P.A, P.B[:, fins]) + P.D[:, fins]
            nk = K.nstates
            Kz = K.C @ np.linalg.solve(z * np.eye(nk) - K.A, K.B[:, cols]) + K.D[:, cols]
            G = Kz @ Pz  # fins <- fins, through the plant and the law (u = G u_plant)
            by_hand = -(G[i, i] + G[i, j] * G[j, i] / (1 - G[j, j]))
            assert Lw[k] == pytest.approx(by_hand, rel=1e-6, abs=1e-9)
    cl = closed_loop_linear(v, ap, "depth")  # both loops closed on the full model
    assert internally_stable(cl)
    lam = np.linalg.eigvals(cl.A)
    assert sum(abs(lam) >= 1 - 1e-9) == 2  # only x and y, which nothing sees


def test_design_manoeuvre_holds_the_hard_limits_and_its_requirements():
    d = load_design(NMPC)
    res = run_manoeuvre(d)
    tr = res.trajectory
    limit = math.radians(d.actuator["fin_limit_deg"])
    rate = math.radians(d.actuator["fin_rate_limit_deg_s"])
    n = int(round(d.sample_time / d.plant_dt))
    for f in FIN_NAMES:
        cmd = tr.extra[f"{f}_cmd"][::n]
        assert np.max(np.abs(cmd)) <= limit + 1e-12
        assert np.max(np.abs(np.diff(cmd))) <= rate * d.sample_time * (1 + 1e-3)  # hard move limit (QP tolerance)
    failed = [r["metric"] for r in check_design(d, res.metrics) if not r["passed"]]
    assert not failed, failed
    m = design_margins(d, res.autopilot)
    assert m.stable and m.worst["gain_margin_db"] >= 6
    import re

    said = re.search(
        r"\(depth: GM ([\d.]+) dB, PM (\d+) deg, delay margin ([\d.]+) s; heading: ([\d.]+) dB, (\d+) deg, ([\d.]+) s",
        (ROOT / "docs" / "designs.md").read_text(),
    )
    assert said, "docs/designs.md's NMPC margins changed: update this test with it"
    figures = [float(g) for g in said.groups()]
    for loop, (gm, pm, dm), places in (("depth", figures[:3], 2), ("heading", figures[3:], 3)):
        a = m.loops[loop]
        assert round(a.gain_margin_db, 1) == gm and round(a.phase_margin_deg) == pm, loop
        assert round(a.delay_margin_s, places) == dm, loop


def test_nmpc_meets_every_margin_at_every_envelope_speed_behind_its_speed_following_filter(tmp_path):
    """GM >= 6 dB, PM >= 45 deg and a delay margin of two sample times on both loops at every envelope speed, the law
    not scheduled (its prediction, thrust and terminal cost follow the measured speed). The same law behind a filter
    designed at 1.5 m/s alone loses its phase margin at 2.5 m/s (the filter's decoupled model is the 1.5 m/s one)."""
    d = load_design(NMPC)
    one = load_design(_variant(tmp_path, "estimator_follows_speed = true", "estimator_follows_speed = false"))
    req = d.requirements
    for design, follows in ((d, True), (one, False)):
        ap = design.build()
        assert bool(getattr(ap, "filter_speeds", ())) is follows
        speeds = design.envelope_speeds() if follows else [2.5]
        for s in speeds:
            m = design_margins(design, ap, plant_trim=trim(design.vehicle(), s, depth=ap.trim.x[STATE_INDEX["z"]]))
            for loop, a in m.loops.items():
                met = (
                    a.gain_margin_db >= req["gain_margin_db_min"]
                    and a.phase_margin_deg >= req["phase_margin_deg_min"]
                    and a.delay_margin_s >= req["delay_margin_s_min"]
                )
                if follows:
                    assert m.stable and met, (s, loop, a)
            if not follows:
                assert m.loops["depth"].phase_margin_deg < req["phase_margin_deg_min"] - 2, m.loops["depth"]


def test_riccati_terminal_cost_makes_the_law_the_same_for_any_horizon(tmp_path):
    """``terminal_cost = "riccati"``: the last node costs the tail's cost-to-go, so at the trim (constraints
    inactive) the first move is the infinite-horizon law whatever the horizon: N = 10 and N = 20 give the same
    linear law to 1 %, but for its answer to the measured surge speed (the cost-to-go leaves the surge out: the
    thrust holds it). With the last node's stage cost alone (``none``) the horizon shapes it: its depth gain
    (the stern plane's answer to the depth reference) is 0.21 at N = 10 and 0.85 at N = 20, 1.43-1.44 with the cost-to-go."""
    laws = {}
    for cost in ("riccati", "none"):
        for n in (10, 20):
            p = _variant(tmp_path, 'terminal_cost = "riccati"', f'terminal_cost = "{cost}"')
            text = p.read_text().replace("horizon = 20", f"horizon = {n}", 1)
            p.write_text(text)
            laws[cost, n] = _law(load_design(p)).linear()
    cols = [k for k in range(len(REFERENCE_NAMES) + len(STATE_NAMES)) if k != len(REFERENCE_NAMES) + STATE_NAMES.index("u")]
    a, b = laws["riccati", 10].D[:, cols], laws["riccati", 20].D[:, cols]
    np.testing.assert_allclose(a, b, rtol=1e-2, atol=1e-2 * np.max(np.abs(b)))
    z_ref = REFERENCE_NAMES.index("z_ref")
    short, long = laws["none", 10].D[0, z_ref], laws["none", 20].D[0, z_ref]
    assert abs(short - long) > 0.5 * abs(long) and abs(b[0, z_ref] - long) > 0.3 * abs(long)


def test_without_roll_rate_feedback_the_heading_crossover_leaves_the_roll_mode(tmp_path):
    """Started from the AHRS's roll rate, the prediction turns roll into yaw and the heading loop crosses 1 on the barely
    damped roll mode (4.99 rad/s), its delay margin 0.149 s, below the two sample times required; from the trim's roll
    rate (as shipped) it crosses at 3.05 rad/s with 0.215 s, the depth loop untouched."""
    fed = load_design(_variant(tmp_path, "roll_rate_feedback = false", "roll_rate_feedback = true"))
    shipped = load_design(NMPC)
    a, b = (design_margins(d, d.build()).loops for d in (shipped, fed))
    assert a["heading"].gain_crossover_rad_s < 3.5 and a["heading"].delay_margin_s > 0.2, a["heading"]
    assert 4.8 < b["heading"].gain_crossover_rad_s < 5.1 and b["heading"].delay_margin_s < 0.16, b["heading"]
    assert a["depth"].delay_margin_s == pytest.approx(b["depth"].delay_margin_s, rel=0.02)


def test_fin_weights_that_follow_the_measured_speed_hold_the_depth_crossover_down_at_speed(tmp_path):
    """The stern-plane weight times (u / 1.5)^7 on the measured speed (shipped): at 2.5 m/s the law's depth crossover is
    lower and its delay margin larger than with the fixed weight (3.95 against 6.74 rad/s, 0.207 against 0.119 s);
    at the design speed the law is the same."""
    fixed = load_design(_variant(tmp_path, "fin_weight_exponent = 7.0", "fin_weight_exponent = 0.0"))
    shipped = load_design(NMPC)
    out = {}
    for label, d in (("shipped", shipped), ("fixed", fixed)):
        ap = d.build()
        fast = trim(d.vehicle(), 2.5, depth=ap.trim.x[STATE_INDEX["z"]])
        out[label] = (design_margins(d, ap).loops["depth"], design_margins(d, ap, plant_trim=fast).loops["depth"])
    assert out["shipped"][0].delay_margin_s == pytest.approx(out["fixed"][0].delay_margin_s, rel=1e-9)
    assert out["shipped"][1].gain_crossover_rad_s < out["fixed"][1].gain_crossover_rad_s - 0.1, out
    assert out["shipped"][1].delay_margin_s > out["fixed"][1].delay_margin_s + 0.01, out


def test_the_sparse_iteration_does_not_export_and_says_why(tmp_path, capsys):
    """OSQP's generated C needs OSQP's library: the sparse iteration stays in Python and says so in one line."""
    bad = _variant(tmp_path, 'qp_solver = "daqp"', 'qp_solver = "osqp"')
    assert main(["export", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "OSQP" in err and len(err.strip().splitlines()) == 1


def test_law_at_another_speed_is_the_iteration_linearised_at_that_trim():
    """Margins at 2.1 m/s are those of the law the NMPC runs there: central differences of the condensed
    iteration about the 2.1 m/s trim (its guess that trim's trajectory) equal frozen(2.1).linear(), and differ
    from the design trim's law (the prediction is the nonlinear model: the law adapts to the speed)."""
    from remus_control.autopilots.nmpc_model import INTEGRALS, PREDICTED
    from remus_control.model import INPUT_INDEX, STATE_INDEX

    d = load_design(NMPC)
    ap = _law(d)  # the law behind the reference models
    at = ap.frozen(2.1)  # between the thrust table's points (its kinks)
    assert at is not ap and abs(at.trim.x[STATE_INDEX["u"]] - 2.1) < 1e-9
    assert ap.frozen(None) is ap
    L, L0 = at.linear(), ap.linear()
    assert ap.frozen(2.1).linear() is L  # made once per trim: another copy at that speed reads it
    fins = np.array([at.trim.u[INPUT_INDEX[f]] for f in FIN_NAMES])
    node = np.concatenate([[at.trim.x[STATE_INDEX[n]] for n in PREDICTED], np.zeros(len(INTEGRALS))])
    xc = np.concatenate([ap.held_at(at.trim, started=1.0), np.tile(node, ap.N + 1), np.tile(fins, ap.N), np.zeros(ap.N)])
    y0 = at.trim.x.copy()
    r0 = np.array([y0[STATE_INDEX["z"]], y0[STATE_INDEX["psi"]]])

    def move(y):
        return np.array(ap.casadi_step(xc, y, r0, np.zeros(0))[1]).ravel()

    h = 1e-5
    for name in ("z", "w", "q", "theta", "psi", "r", "u"):
        e = np.zeros(12)
        e[STATE_INDEX[name]] = h
        fd = (move(y0 + e) - move(y0 - e)) / (2 * h)
        np.testing.assert_allclose(fd, L.D[:, len(REFERENCE_NAMES) + STATE_INDEX[name]], rtol=1e-3, atol=1e-5, err_msg=name)
    assert not np.allclose(L.D, L0.D, rtol=1e-2)  # not the 1.5 m/s law


def test_the_same_problem_built_again_reuses_its_kkt_functions_and_a_changed_weight_does_not():
    """The KKT functions of the linear law (seconds of differentiation) are found again by the digest of the
    problem's expressions: the design built a second time reads the first build's, the same law to the bit; a stern-plane
    weight one part in 1e15 off is another problem and gets its own."""
    from remus_control.autopilots.nmpc_linear import kkt_function

    d = load_design(NMPC)
    first, again = _law(d), _law(d)
    assert again is not first and kkt_function(again) is kkt_function(first)
    np.testing.assert_array_equal(again.linear().D, first.linear().D)
    R = d.param("depth.R")
    other = _law(d.with_params({"depth.R": R * (1 + 1e-15)}))
    assert R * (1 + 1e-15) != R and kkt_function(other)[1] is not kkt_function(first)[1]


def test_thrust_slope_is_the_piecewise_law_s():
    from remus_control.autopilots.nmpc_model import piecewise_linear_slope

    grid, vals = [1.0, 2.0, 3.0], [0.0, 1.0, 4.0]
    assert piecewise_linear_slope(1.5, grid, vals) == 1.0 and piecewise_linear_slope(2.5, grid, vals) == 3.0
    assert piecewise_linear_slope(2.0, grid, vals) == 2.0  # an inner point: the central difference's mean
    assert piecewise_linear_slope(3.0, grid, vals) == 3.0 and piecewise_linear_slope(0.5, grid, vals) == 1.0


def test_linear_law_carries_the_disturbance_estimate_over_samples(tmp_path):
    """Over several samples (the disturbance estimate and the prediction it compares with at work), the linear law
    and the running condensed iteration answer a small measurement sequence alike: linear() holds the estimate's
    states, not only the first move."""
    d = load_design(
        _variant(tmp_path, "disturbance_gain = 0.0              # no estimate", "disturbance_gain = 0.05 # no estimate")
    )  # the depth's (shipped: 0)
    ap = _law(d)
    assert ap.s.disturbance_gain[0] > 0 and ap.s.disturbance_gain[1] == 0
    L = ap.linear()
    assert L.nstates == 2 + 2 + 2 * 2  # integrals, last command, the estimate and the prediction of w and q
    y0 = ap.trim.x.copy()
    r0 = np.array([y0[STATE_NAMES.index("z")], y0[STATE_NAMES.index("psi")]])
    n, h = 12, 1e-5
    dy = h * np.random.default_rng(3).standard_normal((n, len(STATE_NAMES)))

    def run(seq):
        ap.reset()
        ap.xc[HELD.index("started")] = 1.0
        return np.array([ap.step(y0 + e, r0) for e in seq])

    moved = run(dy) - run(np.zeros_like(dy))
    x = np.zeros(L.nstates)
    lin = []
    for e in dy:
        u = np.concatenate([np.zeros(len(REFERENCE_NAMES)), e])
        lin.append(L.C @ x + L.D @ u)
        x = L.A @ x + L.B @ u
    lin = np.array(lin)
    np.testing.assert_allclose(moved, lin, rtol=0, atol=2e-3 * np.max(np.abs(lin)))
    # the estimate's path matters: without it (gain 0) the law is the integrals and the last command, and its
    # feedthrough from the measured w and q differs
    plain = _law(load_design(NMPC)).linear()
    cols = [len(REFERENCE_NAMES) + STATE_NAMES.index(n) for n in ("w", "q")]
    assert plain.nstates == 4 and not np.allclose(plain.D[:, cols], L.D[:, cols], rtol=1e-2)


def test_disturbance_estimate_removes_the_offset_of_a_misaligned_stern_plane(tmp_path):
    """The offset-free action the method promises: a stern plane 2.5 deg off, the REMUS sensors and the filter. As
    shipped (no disturbance estimate, the integral alone: 0.005 m) and with the estimate (0.05: 0.004 m) the depth
    ends within its requirement. (With the weights before the Riccati terminal cost the integral alone left 0.2 m.)"""
    from remus_control.campaign import fly_run
    from remus_control.scenarios import scenario_set

    errors = {}
    for gain in (0.0, 0.05):
        d = load_design(_variant(tmp_path, "disturbance_gain = 0.0              # no", f"disturbance_gain = {gain} # no"))
        (sc,) = [s for s in scenario_set(d, "default") if s.name == "stern plane misaligned +2.5 deg"]
        errors[gain] = fly_run(d, d.build_flown(), sc).metrics["depth_error_m"]
    limit = load_design(NMPC).requirements["depth_error_m_max"]
    assert max(errors.values()) <= limit, errors


def test_the_dive_thrust_lets_the_slowest_dive_settle(tmp_path):
    """``[reference] dive_thrust = 1.0``: at 1.25 m/s the 5 m dive settles within its 48 s (23.5 s); at the
    level-flight thrust the vehicle slows in the dive and it does not settle."""
    from remus_control.campaign import fly
    from remus_control.scenarios import scenario_set

    level = _variant(tmp_path, "dive_thrust = 1.0", "dive_thrust = 0.0")
    settled = {}
    for label, p in (("dive thrust", NMPC), ("level", level)):
        d = load_design(p)
        (sc,) = [s for s in scenario_set(d, "envelope") if s.name.startswith("speed 1.25 ")]
        (row,) = [x for x in fly(d, d.build_flown(), sc)["rows"] if x["requirement"] == "depth_settling_time_s_max"]
        settled[label] = (row["passed"], row["value"], row["bound"])
    assert settled["dive thrust"][0] and not settled["level"][0], settled
