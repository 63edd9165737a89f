"""Trim, exact linearisation, decoupling, sweep, linear vs nonlinear."""

import json
import math

import control
import numpy as np
import pytest
from helpers import random_states

import remus_control as rc
from remus_control.cli import main
from remus_control.linear_quality import complex_list, coupling_report, validate_linear
from remus_control.linearize import decouple, jacobians, linearize
from remus_control.sweep import sweep
from remus_control.trim import trim


@pytest.fixture(scope="module")
def tp15(vehicle):
    return trim(vehicle, 1.5)


@pytest.mark.parametrize("speed", [1.25, 1.5, 2.0])
def test_trim_residual(vehicle, speed):
    """Level trim at each speed: every derivative that must vanish is below 1e-9."""
    tp = trim(vehicle, speed)
    assert tp.residual < 1e-9
    d = rc.state_derivative(vehicle, tp.x, tp.u)
    assert np.max(np.abs(d[[0, 1, 2, 3, 4, 5, 8, 9, 10, 11]])) < 1e-9
    assert tp.speed == pytest.approx(speed)


def test_trims_from_threads_are_the_trims_made_alone(vehicle):
    """casadi's Newton solver keeps one memory: four threads trimming at once crashed the process before the trim
    held it one solve at a time; now they give the bits of the same trims made one after another."""
    from concurrent.futures import ThreadPoolExecutor

    speeds = [1.3 + k % 100 / 100 for k in range(400)]

    def trims(part):
        return [trim(vehicle, s).x.tobytes() for s in speeds[part::4]]

    with ThreadPoolExecutor(4) as threads:
        together = list(threads.map(trims, range(4)))
    assert together == [trims(part) for part in range(4)]


def test_trim_finds_buoyancy_angle_of_attack(vehicle, tp15):
    """7 N positive buoyancy: level flight needs nose-down attitude, negative w and stern plane."""
    assert vehicle.B - vehicle.W == pytest.approx(7.0)
    assert tp15.x[2] < -0.01 and tp15.u[0] < -math.radians(1)
    neutral = trim(vehicle.replace(B=vehicle.W), 1.5)
    assert abs(neutral.x[2]) < 1e-3 and abs(neutral.u[0]) < math.radians(0.2)


def test_trim_roll_offset_is_propeller_torque(vehicle):
    """Seed section 7 / thesis: the roll offset at 1500 rpm thrust and torque is about -5.3 deg."""
    tp = trim(vehicle)  # thrust given: the 1500 rpm X_prop
    assert tp.thrust == pytest.approx(3.86)
    assert math.degrees(tp.x[9]) == pytest.approx(-5.3, abs=0.1)


def test_trim_at_thrust_gives_3_knots(vehicle):
    """Model reference: X_prop = -Xuu u|u| gives about 1.54 m/s at neutral buoyancy."""
    tp = trim(vehicle.replace(B=vehicle.W))
    assert tp.speed == pytest.approx(1.54, abs=0.01)


def test_trim_turn_and_dive(vehicle):
    turn = trim(vehicle, 1.5, yaw_rate=math.radians(5))
    assert turn.residual < 1e-9
    d = rc.state_derivative(vehicle, turn.x, turn.u)
    assert d[11] == pytest.approx(math.radians(5), abs=1e-9)
    dive = trim(vehicle, 1.5, depth_rate=0.3)
    assert dive.residual < 1e-9 and rc.state_derivative(vehicle, dive.x, dive.u)[8] == pytest.approx(0.3)


@pytest.mark.parametrize(
    "kwargs, condition",
    [
        (dict(speed=5.0), "thrust beyond the propeller"),
        (dict(speed=1.5, yaw_rate=math.radians(20)), "delta_r beyond fin limit"),
        (dict(speed=1.0), "delta_s beyond fin limit"),
    ],
)
def test_infeasible_trims_raise(vehicle, kwargs, condition):
    with pytest.raises(rc.TrimError) as err:
        trim(vehicle, **kwargs)
    assert condition in err.value.condition
    closest = err.value.closest
    assert closest is not None and abs(closest.u[0]) <= vehicle.delta_max + 1e-9
    assert closest.residual > 1e-6  # the closest admissible point is not a trim
    with pytest.raises(rc.TrimError) as quick:  # a campaign keeps only the detail: no closest-point search
        trim(vehicle, **kwargs, closest=False)
    assert quick.value.closest is None
    assert (quick.value.condition, quick.value.detail) == (err.value.condition, err.value.detail)
    assert "closest admissible point" in str(err.value) and "closest admissible point" not in str(quick.value)


def test_simulation_from_trim_stays_at_trim(vehicle, tp15):
    """10 s from the trim with trim inputs: depth drift < 1 cm, attitude < 0.01 deg.

    What limits it: the open-loop model is unstable (pitch poles +0.38 +-0.39j, yaw
    +0.87 1/s), so the 1e-16 trim residual and rounding grow by about e^(0.9 * 10)
    = 8e3: still far inside the bounds.
    """
    t = np.arange(0, 10 + 1e-9, 0.01)
    traj = rc.simulate(vehicle, tp15.x, t, tp15.u)
    assert np.max(np.abs(traj.z - tp15.x[8])) < 0.01
    for k in (9, 10):
        assert np.max(np.abs(np.degrees(traj.x[:, k] - tp15.x[k]))) < 0.01


def _fd_jacobian(v, x, u, h):
    cols = []
    for e in np.eye(12):
        cols.append((rc.state_derivative(v, x + h * e, u) - rc.state_derivative(v, x - h * e, u)) / (2 * h))
    return np.column_stack(cols)


def test_jacobian_equals_finite_differences_at_trim(vehicle, tp15):
    """At the trim p = q = r = 0: the q|q| kinks make a central difference err by ~ Mqq h / Iyy,
    so the test shrinks h and checks the error shrinks with it (exact Jacobian: slope 0 at 0)."""
    A, _ = jacobians(vehicle, tp15.x, tp15.u)
    e1 = np.max(np.abs(_fd_jacobian(vehicle, tp15.x, tp15.u, 1e-4) - A))
    e2 = np.max(np.abs(_fd_jacobian(vehicle, tp15.x, tp15.u, 1e-5) - A))
    assert e2 < 0.2 * e1 and e2 < 1e-2


def test_jacobian_equals_finite_differences_at_random_states(vehicle):
    rng = np.random.default_rng(7)
    u = np.array([0.05, -0.02, 3.86, -0.543])
    for x in random_states(rng, 5):
        A, B = jacobians(vehicle, x, u)
        np.testing.assert_allclose(A, _fd_jacobian(vehicle, x, u, 1e-6), rtol=1e-6, atol=1e-6)
        fdB = np.column_stack(
            [
                (rc.state_derivative(vehicle, x, u + 1e-6 * e) - rc.state_derivative(vehicle, x, u - 1e-6 * e)) / 2e-6
                for e in np.eye(4)
            ]
        )
        np.testing.assert_allclose(B, fdB, rtol=1e-6, atol=1e-8)


def test_linearize_named_signals_and_trim(vehicle, tp15):
    sys = linearize(vehicle, tp15)
    assert list(sys.state_labels) == list(rc.STATE_NAMES)
    assert list(sys.input_labels) == list(rc.INPUT_NAMES)
    assert sys.trim is tp15 and isinstance(sys.sys, control.StateSpace)
    assert sys.A.shape == (12, 12) and sys.B.shape == (12, 4)
    pitch, _ = decouple(sys)
    assert pitch.trim is tp15  # the trim travels with every model derived from it


def test_decoupled_blocks_equal_full_blocks(vehicle, tp15):
    sys = linearize(vehicle, tp15)
    pitch, yaw = decouple(sys)
    ip = [2, 4, 8, 10]
    iy = [1, 5, 11]
    np.testing.assert_array_equal(pitch.A, sys.A[np.ix_(ip, ip)])
    np.testing.assert_array_equal(pitch.B[:, 0], sys.B[ip, 0])
    np.testing.assert_array_equal(yaw.A, sys.A[np.ix_(iy, iy)])
    np.testing.assert_array_equal(yaw.B[:, 0], sys.B[iy, 1])
    assert list(pitch.state_labels) == ["w", "q", "z", "theta"] and list(yaw.input_labels) == ["delta_r"]
    wide_pitch, wide_yaw = decouple(sys, pitch_states=("u", "w", "q", "z", "theta"), yaw_states=("v", "p", "r", "phi", "psi"))
    assert wide_pitch.nstates == 5 and wide_yaw.nstates == 5


def test_coupling_report_is_computed(vehicle, tp15):
    sys = linearize(vehicle, tp15)
    rep = coupling_report(sys)
    ip = [2, 4, 8, 10]
    other = [i for i in range(12) if i not in ip]
    expected = np.linalg.norm(sys.A[np.ix_(ip, other)]) / np.linalg.norm(sys.A[np.ix_(ip, ip)])
    assert rep.cross_block_ratio["pitch"]["A"] == pytest.approx(expected)
    assert 0 < rep.cross_block_ratio["yaw"]["A"]
    # at a neutral, unrolled trim the pitch plane decouples from the yaw plane much better
    flat = vehicle.replace(B=vehicle.W, K_prop=0.0)
    rep_flat = coupling_report(linearize(flat, trim(flat, 1.5)))
    assert rep_flat.cross_block_ratio["pitch"]["A"] < 0.5 * rep.cross_block_ratio["pitch"]["A"]
    assert len(rep.eigenvalues["full"]) == 12 and rep.to_dict()["eigenvalues"] == rep.eigenvalues


def test_sweep_table(vehicle, tmp_path):
    table = sweep(vehicle, [1.25, 1.5, 2.0, 5.0])
    assert [r["speed_m_s"] for r in table.rows] == [1.25, 1.5, 2.0, 5.0]
    assert "error" in table.rows[-1]
    ok = table.rows[:3]
    assert all(r["pitch_unstable_poles"] >= 1 and r["yaw_unstable_poles"] >= 1 for r in ok)  # seed section 9
    assert ok[0]["delta_s_deg"] < ok[1]["delta_s_deg"] < ok[2]["delta_s_deg"] < 0  # faster: less stern plane
    path = table.to_csv(tmp_path / "s.csv")
    assert path.read_text().count("\n") == 5


@pytest.mark.parametrize("speed", [0.5, 1.25, 1.5, 2.0, 2.5])
def test_sweep_poles_are_the_decoupled_models_bit_for_bit(vehicle, speed):
    """The sweep reads its poles from the Jacobians without python-control (so it does not pay its
    import); they must be the poles of the python-control models ``decouple`` makes, to the bit."""
    (row,) = sweep(vehicle, [speed]).rows
    pitch, yaw = decouple(linearize(vehicle, trim(vehicle, speed)))
    for key, model in (("pitch_poles", pitch), ("yaw_poles", yaw)):
        expected = complex_list(model.poles())
        assert row[key] == expected, (key, speed)
    assert row["max_pitch_pole_real"] == max(p[0] for p in complex_list(pitch.poles()))
    assert row["yaw_unstable_poles"] == int(np.sum(yaw.poles().real > 1e-9))


def test_linear_and_nonlinear_agree_for_small_steps(vehicle, tp15):
    """0.5 deg fin steps: over the first second the linear model is within 15 % of the nonlinear one.

    Why not closer or longer: the quadratic drag (Mqq q|q|, Yvv v|v|) has zero slope at
    the trim's zero rates, so the error grows in proportion to the step, and the
    open-loop instability makes both runs part exponentially. Halving the step must
    halve the error: that proves the difference is those quadratic terms, not a
    wrong Jacobian (which would leave a step-independent error).
    """
    rep = validate_linear(vehicle, tp15, steps_deg=(0.25, 0.5, 4.0), duration=10.0)
    for fin in ("delta_s", "delta_r"):
        rows = {r["step_deg"]: r for r in rep[fin]["steps"]}
        e_half, e_full = rows[0.25]["rel_error"]["1.0"], rows[0.5]["rel_error"]["1.0"]
        assert e_full < 0.15
        assert 1.7 < e_full / e_half < 2.3
        assert rows[4.0]["rel_error"]["1.0"] > e_full  # larger steps depart further
        assert rep[fin]["breakdown_deg"]["10.0"] is not None  # over 10 s open loop, agreement breaks down


def test_cli_trim_json_and_linearize(capsys, tmp_path):
    assert main(["trim", "--speed", "1.5", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["residual"] < 1e-9 and d["phi_deg"] == pytest.approx(-5.32, abs=0.02)
    assert main(["linearize", "--speed", "1.5", "--subsystem", "pitch", "--format", "json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["states"] == ["w", "q", "z", "theta"] and len(d["A"]) == 4
    out = tmp_path / "m.npz"
    assert main(["linearize", "--subsystem", "yaw", "--format", "npz", "--out", str(out)]) == 0
    assert np.load(out)["A"].shape == (3, 3)
    assert main(["linearize", "--speed", "1.5"]) == 0
    assert "poles:" in capsys.readouterr().out
    assert main(["trim", "--speed", "5"]) == 2  # no trim: an expected failure, one line
    err = capsys.readouterr().err
    assert "thrust beyond the propeller" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("subsystem", ["full", "pitch", "yaw"])
def test_cli_linearize_prints_the_python_control_models_to_the_bit(capsys, vehicle, subsystem):
    """The command builds its matrices without python-control (start-up); they, the poles and the zeros
    must be those of ``linearize``/``decouple``'s StateSpace and of the reports' ``transmission_zeros``."""
    from remus_control.analysis import transmission_zeros

    assert main(["linearize", "--speed", "1.5", "--subsystem", subsystem, "--format", "json"]) == 0
    d = json.loads(capsys.readouterr().out)
    model = linearize(vehicle, trim(vehicle, 1.5))
    if subsystem != "full":
        model = dict(zip(("pitch", "yaw"), decouple(model)))[subsystem]
    sys = model.sys
    assert d["states"] == list(sys.state_labels) and d["inputs"] == list(sys.input_labels)
    for key in "ABCD":
        assert d[key] == getattr(sys, key).tolist(), key
    poles = sorted(np.linalg.eigvals(sys.A), key=lambda p: (p.real, p.imag))
    assert d["poles"] == [[float(p.real), float(p.imag)] for p in poles]
    expected = {
        f"{i}->{o}": [[float(z.real), float(z.imag)] for z in transmission_zeros(sys[k, j])]
        for j, i in enumerate(sys.input_labels)
        for k, o in enumerate(sys.output_labels)
        if o in ("z", "theta", "psi", "r")
    }
    assert d["zeros"] == expected and expected


def test_cli_sweep(capsys, tmp_path):
    assert main(["sweep", "--speeds", "1.25:2.0:0.25", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "sweep.csv").exists() and (tmp_path / "sweep.png").exists()


def test_pitch_is_open_loop_unstable_as_chapter_9_says(vehicle, tp15):
    """Thesis chapter 9's linear depth model is inconsistent with Appendix B in its numbers
    (docs/model.md), but agrees that the pitch dynamics are open-loop unstable at 1.5 m/s:
    ours has an unstable complex pair (+0.38 +- 0.39j 1/s)."""
    pitch, _ = decouple(linearize(vehicle, tp15))
    unstable = [p for p in pitch.poles() if p.real > 1e-6]
    assert len(unstable) == 2 and all(abs(p.imag) > 0.1 for p in unstable)
    assert max(p.real for p in unstable) == pytest.approx(0.381, abs=0.01)


def test_sweep_plot_breaks_its_lines_where_there_is_no_trim():
    import matplotlib

    matplotlib.use("Agg")
    from remus_control.sweep import sweep
    from remus_control.vehicle import load_vehicle

    table = sweep(load_vehicle(), [0.75, 1.0, 1.25, 1.5])
    assert [("error" in r) for r in table.rows] == [True, True, False, False]
    fig = table.plot()
    line = fig.axes[0].lines[0]  # delta_s
    x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
    assert list(x) == [0.75, 1.0, 1.25, 1.5]
    assert np.isnan(y[:2]).all() and np.isfinite(y[2:]).all()  # no segment drawn across 0.75-1.0
