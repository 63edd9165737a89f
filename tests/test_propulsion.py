"""Dive thrust: the buoyancy's pull along a commanded dive made up by thrust, and what it buys at 1.25 m/s; the fin kept in
hand: a start short of fin flies faster."""

import re
from pathlib import Path

import numpy as np
import pytest

from remus_control.campaign import fly, scenario_requirements
from remus_control.designs import load_design
from remus_control.errors import DesignError
from remus_control.manoeuvre import FLOWN_SPEED_METRIC, RESERVE_METRIC, run_manoeuvre
from remus_control.model import INPUT_INDEX, STATE_INDEX
from remus_control.propulsion import nominal_reserve, reserve_speed
from remus_control.scenarios import Scenario, sample_scenario
from remus_control.trim import trim

ROOT = Path(__file__).resolve().parents[1]
LQR = ROOT / "designs" / "depth_heading_lqr.toml"
SHARE = "dive_thrust = 0.75"


def _variant(tmp_path, line: str, old: str = SHARE):
    """depth_heading_lqr with its line ``old`` (default the dive thrust's) replaced by ``line``."""
    text = LQR.read_text()
    assert old in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, line, 1))
    return load_design(path)


def _added(run, design):
    """The thrust added over each plant step (N), against the trim thrust of the speed flown."""
    tp = trim(run.vehicle, float(run.trajectory.x[0, STATE_INDEX["u"]]), depth=float(run.trajectory.x[0, STATE_INDEX["z"]]))
    return run.trajectory.u[:-1, INPUT_INDEX["X_prop"]] - tp.u[INPUT_INDEX["X_prop"]]


@pytest.mark.parametrize("dz", [5.0, -5.0])
def test_the_added_impulse_is_the_share_of_the_buoyancy_over_the_commanded_depth_change(dz):
    """The reference model's rate integrates to the commanded change, so over a whole dive the added thrust's impulse is
    share x (B - W) x dz / u (N s), and a climb (against which the buoyant vehicle speeds up) gets none."""
    d = load_design(LQR)
    v = d.vehicle()
    run = run_manoeuvre(d, depth_step=dz, speed=1.5)
    added = _added(run, d)
    impulse = float(np.sum(added) * d.plant_dt)
    if dz > 0:
        assert impulse == pytest.approx(0.75 * (v.B - v.W) * dz / 1.5, rel=2e-3)
        assert added.max() > 0.5  # N: the 0.4 m/s dive at 1.5 m/s
    else:
        assert np.all(added == 0.0)


def test_dive_thrust_settles_the_1_25_m_s_dive_that_constant_thrust_cannot(tmp_path):
    """At 1.25 m/s and its level-flight thrust the 5 m dive slows the vehicle to ~1.04 m/s, the stern plane saturates and the
    dive never settles; with the buoyancy's pull made up the same autopilot settles it within the bound, speed held."""
    sc = Scenario("speed 1.25 m/s", "envelope", speed=1.25)
    results = {}
    for label, d in (("off", _variant(tmp_path, "dive_thrust = 0.0")), ("on", load_design(LQR))):
        res = fly(d, d.build_flown(), sc)
        results[label] = res
    bound = scenario_requirements(load_design(LQR), sc)[0]["depth_settling_time_s_max"]
    off, on = results["off"]["metrics"], results["on"]["metrics"]
    assert not results["off"]["passed"] and not off["depth_settling_time_s"] <= bound  # nan: never settles
    assert results["on"]["passed"], [r for r in results["on"]["rows"] if not r["passed"]]
    assert on["depth_settling_time_s"] <= bound and on["depth_overshoot_pct"] < 2.0


@pytest.mark.parametrize(
    ("line", "message"), [("dive_thrust = 1.5", r"reference\.dive_thrust"), ('dive_thrust = "yes"', "dive_thrust")]
)
def test_a_bad_dive_thrust_names_its_key(tmp_path, line, message):
    with pytest.raises(DesignError, match=message):
        _variant(tmp_path, line)


def test_dive_thrust_with_an_autopilot_that_has_no_reference_model_is_refused(tmp_path):
    """The thrust follows the flown autopilot's depth reference model; one without it gets a clear error, not a guess."""
    d = load_design(LQR)
    text = re.sub(r"(?m)^\[reference\]\n(?:[^\[\n][^\n]*\n)*", "", (ROOT / "designs" / "depth_heading_hinf.toml").read_text())
    assert "[reference]" not in text
    (tmp_path / "bare.toml").write_text(text)
    bare = load_design(tmp_path / "bare.toml").build_flown()  # no [reference]
    with pytest.raises(DesignError, match=r"reference\.dive_thrust' needs the autopilot's depth reference model"):
        run_manoeuvre(d, autopilot=bare)


def test_the_design_vehicle_is_never_flown_faster():
    """``[reference] fin_reserve_deg`` restores at most the fin the design vehicle has: on that vehicle, at every envelope
    speed (1.25 m/s leaves it 1.3 deg, under the 3 deg asked), the run flies the speed it was given."""
    d = load_design(LQR)
    assert d.reference["fin_reserve_deg"] == 3.0
    depth = float(d.build().trim.x[STATE_INDEX["z"]])
    for u in d.envelope_speeds():
        assert reserve_speed(d, u, nominal_reserve(d, u, depth), depth) == u
    assert nominal_reserve(d, 1.25, depth) < 3.0 < nominal_reserve(d, 1.5, depth)
    run = fly(d, d.build_flown(), Scenario("speed 1.25 m/s", "envelope", speed=1.25))
    assert run["metrics"][FLOWN_SPEED_METRIC] == 1.25


def test_the_rule_is_the_speed_at_which_the_fin_command_would_leave_the_design_vehicles_reserve():
    d = load_design(LQR)
    depth, limit = 20.0, d.actuator["fin_limit_deg"]
    target = min(3.0, nominal_reserve(d, 1.4, depth))  # 3.39 deg at 1.4 m/s: the 3 deg asked bind
    assert target == 3.0
    assert reserve_speed(d, 1.4, 0.5, depth) == pytest.approx(1.4 * np.sqrt((limit - 0.5) / (limit - 3.0)), rel=1e-12)
    assert reserve_speed(d, 2.45, 0.0, depth) == d.envelope["speed_max_m_s"] == 2.5  # never past the envelope's top speed
    assert reserve_speed(d, 1.4, 3.0, depth) == 1.4
    # at 1.0 m/s the design vehicle has no admissible trim (it needs -16.9 deg): a plant that trims there is flown as given
    assert nominal_reserve(d, 1.0, depth) == 0.0 and reserve_speed(d, 1.0, 0.5, depth) == 1.0
    off = d.with_params({"reference.fin_reserve_deg": 0.0})
    assert reserve_speed(off, 1.4, 0.0, depth) == 1.4


def test_a_start_short_of_fin_flies_faster_holds_its_dive_and_is_judged_at_the_speed_it_flew():
    """Monte Carlo run 122 (seed 0) of depth_heading_lqr: 7.4 N buoyant, +0.93 deg of stern-plane misalignment, 1.43 m/s,
    0.02 deg of fin left. At its speed the dive pitches past -20 deg, slows to 0.6 m/s with the stern plane at its limit and
    runs away (7 m past the commanded depth); flown at the speed where its command would leave the 3 deg asked, it settles.
    Its bounds are those of the faster speed (never looser)."""
    d = load_design(LQR)
    sc = sample_scenario(d, 0, 122)
    runs = {T: fly(x, x.build_flown(), sc) for T, x in ((0.0, d.with_params({"reference.fin_reserve_deg": 0.0})), (3.0, d))}
    short, kept = runs[0.0], runs[3.0]
    assert short["metrics"][RESERVE_METRIC] < 0.1 and short["metrics"][FLOWN_SPEED_METRIC] == sc.speed
    assert short["status"] == "FAIL" and short["metrics"]["depth_error_m"] > 1.0
    limit = d.actuator["fin_limit_deg"]
    faster = sc.speed * np.sqrt((limit - kept["metrics"][RESERVE_METRIC]) / (limit - 3.0))
    assert kept["metrics"][FLOWN_SPEED_METRIC] == pytest.approx(faster, rel=1e-12) and faster > sc.speed + 0.15
    assert kept["status"] == "PASS", [r for r in kept["rows"] if not r["passed"]]
    bound = {r["requirement"]: r["bound"] for r in kept["rows"]}["depth_settling_time_s_max"]
    assert bound == scenario_requirements(d, sc, faster)[0]["depth_settling_time_s_max"]
    assert bound < scenario_requirements(d, sc)[0]["depth_settling_time_s_max"]


def test_a_bad_fin_reserve_names_its_key(tmp_path):
    with pytest.raises(DesignError, match=r"reference\.fin_reserve_deg"):
        _variant(tmp_path, "fin_reserve_deg = 20.0", old="fin_reserve_deg = 3.0")
