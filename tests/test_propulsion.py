"""Dive thrust: the buoyancy's pull along a commanded dive made up by thrust, and what it buys at 1.25 m/s."""

import re
from pathlib import Path

import numpy as np
import pytest

from remus_control.campaign import fly, scenario_requirements
from remus_control.designs import load_design
from remus_control.errors import DesignError
from remus_control.manoeuvre import run_manoeuvre
from remus_control.model import INPUT_INDEX, STATE_INDEX
from remus_control.scenarios import Scenario
from remus_control.trim import trim

ROOT = Path(__file__).resolve().parents[1]
LQR = ROOT / "designs" / "depth_heading_lqr.toml"
SHARE = "dive_thrust = 0.75"


def _variant(tmp_path, line: str):
    text = LQR.read_text()
    assert SHARE in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(SHARE, line, 1))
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
