"""The depth command's reference model: what it does to the command, what it leaves alone, and what it buys."""

import re
from pathlib import Path

import numpy as np
import pytest

from remus_control.autopilots.shaper import SHAPER_STATE, SHAPER_STATES, Shaped, shaper_function
from remus_control.campaign import fly
from remus_control.designs import load_design
from remus_control.errors import DesignError
from remus_control.manoeuvre import design_margins
from remus_control.model import STATE_INDEX
from remus_control.scenarios import Scenario

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"
Z = STATE_INDEX["z"]


def _without_reference(tmp_path, name: str) -> Path:
    """The shipped design with its [reference] table taken out (the step goes to the law as it is)."""
    text = (DESIGNS / f"{name}.toml").read_text()
    assert "[reference]" in text
    text = re.sub(r"\[reference\]\n(?:[^\[\n][^\n]*\n)*", "", text)
    text = text.replace(f'name = "{name}"', f'name = "{name}_unshaped"')
    path = tmp_path / f"{name}_unshaped.toml"
    path.write_text(text)
    return path


def test_the_shaped_reference_starts_at_the_measured_depth_and_respects_its_rate():
    f = shaper_function()
    h, omega, rate = 0.1, 0.3, 0.4
    gains = [h, omega, rate]
    y = np.zeros(12)
    y[Z] = 20.0
    xs, zs, ws = np.zeros(SHAPER_STATE.size), [], []
    for _ in range(600):
        xs, out = f(xs, y, [30.0, 0.7], gains)
        xs = np.array(xs).ravel()
        out = np.array(out).ravel()
        assert out[1] == 0.7  # the heading reference passes unchanged
        zs.append(out[0])
        ws.append(xs[SHAPER_STATE.index("w_r")])
    zs = np.array(zs)
    assert zs[0] == pytest.approx(20.0 + h * h * omega**2 * 10.0)  # from the measured 20 m, not from 0 or 30 m
    assert np.max(np.abs(ws)) == pytest.approx(rate)  # a 10 m step reaches the rate limit, and stays within it
    assert np.max(np.abs(np.diff(zs))) <= rate * h + 1e-12
    assert np.all(zs <= 30.0 + 1e-9) and zs[-1] == pytest.approx(30.0, abs=1e-3)  # critically damped: no overshoot


def test_the_reference_model_leaves_the_loop_and_its_margins_alone_and_is_in_the_linear_law(tmp_path):
    shipped = load_design(DESIGNS / "depth_heading_lqr.toml")
    plain = load_design(_without_reference(tmp_path, "depth_heading_lqr"))
    a, b = shipped.build(), plain.build()
    ma, mb = design_margins(shipped, a), design_margins(plain, b)
    for loop in ("depth", "heading"):
        for key in ("gain_margin_db", "phase_margin_deg", "delay_margin_s"):
            assert getattr(ma.loops[loop], key) == pytest.approx(getattr(mb.loops[loop], key), rel=1e-9)
    la, lb = a.linear(), b.linear()
    assert la.nstates == lb.nstates + 4  # z_r and w_r, psi_r and r_r
    # the measurement path is the same law; the reference paths are filtered (same DC gain, less at 1 rad/s)
    for k in range(2, la.ninputs):
        assert np.allclose(la(np.exp(1j * 0.5 * a.dt))[:, k], lb(np.exp(1j * 0.5 * b.dt))[:, k], atol=1e-9)
    # (the DC gains are ~1900 and ~36 through integrators: the cross terms are zero to rounding, ~1e-9)
    assert np.allclose(la.dcgain()[:, :2], lb.dcgain()[:, :2], rtol=1e-6, atol=1e-6)
    w = np.exp(1j * 1.0 * a.dt)
    assert abs(la(w)[0, 0]) < 0.2 * abs(lb(w)[0, 0])
    assert abs(la(w)[1, 1]) < 0.5 * abs(lb(w)[1, 1])


def test_compiled_and_python_steps_of_a_shaped_autopilot_agree():
    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    inner = d.build(trim_point=d.trim_point(), estimated=False).inner  # the depth shaper, inside the heading's
    assert isinstance(inner, Shaped) and inner.loop == "depth" and inner.casadi_step is not None
    twin = Shaped(inner.inner, inner.rate, inner.omega)
    twin.casadi_step = None  # the path an MPC inner takes: the shaper from Python, then the law's own step
    inner.reset()
    twin.reset()
    rng = np.random.default_rng(3)
    y = inner.trim.x.copy()
    ref = np.array([y[Z] + 2.0, 0.3])
    for _ in range(200):
        y = y + rng.normal(0, 1e-3, 12)
        assert np.allclose(inner.step(y, ref), twin.step(y, ref), rtol=0, atol=1e-12)


def test_without_it_the_lqr_overshoots_a_half_metre_step_and_with_it_it_does_not(tmp_path):
    """The part can fail: the same gains, schedule and filter without the reference model overshoot a 0.5 m dive
    by about 25 % (the fin's nose-up side saturates pulling out); with it the step stays within max(10 %, 5 cm)."""
    sc = Scenario("depth step +0.5 m", "steps", depth_step=0.5, heading_step=0.0)
    shipped = load_design(DESIGNS / "depth_heading_lqr.toml")
    plain = load_design(_without_reference(tmp_path, "depth_heading_lqr"))
    with_it, without = fly(shipped, shipped.build_flown(), sc), fly(plain, plain.build_flown(), sc)
    assert without["metrics"]["depth_overshoot_pct"] > 20.0 and without["status"] == "FAIL"
    assert with_it["metrics"]["depth_overshoot_m"] < 0.05 and with_it["status"] == "PASS"


@pytest.mark.parametrize(
    "table, message",
    [
        ("[reference]\ndepth_rate_m_s = 0.0\n", "reference.depth_rate_m_s"),
        ("[reference]\ndepth_rate_m_s = 0.4\nrate = 1\n", "unknown key 'reference.rate'"),
        ("[reference]\ndepth_bandwidth_rad_s = 0.3\n", "missing key reference.'depth_rate_m_s'"),
        ("[reference]\ndepth_rate_m_s = 0.4\nheading_rate_deg_s = 200.0\n", "reference.heading_rate_deg_s"),
        ("[reference]\ndepth_rate_m_s = 0.4\nheading_bandwidth_rad_s = 0.0\n", "reference.heading_bandwidth_rad_s"),
    ],
)
def test_a_bad_reference_table_names_its_key(tmp_path, table, message):
    path = tmp_path / "d.toml"
    path.write_text((DESIGNS / "depth_lqr.toml").read_text() + "\n" + table)
    with pytest.raises(DesignError, match=re.escape(message)):
        load_design(path)


def test_a_heading_design_cannot_shape_a_depth_command(tmp_path):
    path = tmp_path / "h.toml"
    path.write_text((DESIGNS / "heading_pid.toml").read_text() + "\n[reference]\ndepth_rate_m_s = 0.4\n")
    with pytest.raises(DesignError, match="no depth loop"):
        load_design(path)


def test_the_shaped_heading_starts_at_the_measured_heading_turns_the_short_way_and_respects_its_rate():
    """From 170 deg to -170 deg the shaped heading goes up through 180 (20 deg, not 340), at most 10 deg/s, and ends there."""
    f = shaper_function("heading")
    h, omega, rate = 0.1, 0.5, np.radians(10.0)
    y = np.zeros(12)
    y[STATE_INDEX["psi"]] = np.radians(170.0)
    ref = np.array([20.0, np.radians(-170.0)])
    layout = SHAPER_STATES["heading"]
    xs, psis = np.zeros(layout.size), []
    for _ in range(300):
        xs, shaped = (np.array(v).ravel() for v in f(xs, y, ref, [h, omega, rate]))
        psis.append(shaped[1])
        assert shaped[0] == ref[0]  # the depth command passes unchanged
        assert abs(xs[layout.index("r_r")]) <= rate + 1e-12
    psis = np.degrees(psis)
    assert psis[0] == pytest.approx(170.0, abs=0.1)  # started at the measured heading
    assert np.all(np.diff(psis) >= -1e-9)  # up, through 180
    assert psis[-1] == pytest.approx(190.0, abs=1e-3)  # = -170 deg, the short way


@pytest.mark.parametrize("name", ["depth_heading_lqr", "depth_heading_nmpc"])
def test_without_the_heading_reference_model_the_law_spins_up_on_the_unadjusted_coefficients(tmp_path, name):
    """The part can fail: with Prestero's unadjusted coefficients (Nrr, Yvv a tenth, Mqq a twentieth) the raw 45 deg step
    saturates the rudder and the vehicle spins up and circles (the nonlinear MPC: 86 deg in 3 s, down to 0.3 m/s, its
    prediction the adjusted model); turned at 10 deg/s the same law holds depth and heading."""
    sc = Scenario("parameter set prestero2001-unadjusted", "coefficients", vehicle="prestero2001-unadjusted")
    shipped = load_design(DESIGNS / f"{name}.toml")
    text = (DESIGNS / f"{name}.toml").read_text()
    line = re.search(r"^heading_rate_deg_s = .*$", text, flags=re.M).group(0)
    path = tmp_path / "raw_heading.toml"
    path.write_text(text.replace(line, "heading_rate_deg_s = 0.0", 1))
    raw = load_design(path)
    with_it, without = fly(shipped, shipped.build_flown(), sc), fly(raw, raw.build_flown(), sc)
    assert without["status"] == "FAIL" and without["metrics"]["heading_overshoot_deg"] > 180.0
    assert with_it["status"] == "PASS", [r for r in with_it["rows"] if not r["passed"]]


def test_a_heading_shaped_autopilot_steps_the_same_compiled_and_from_python():
    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    outer = d.build(trim_point=d.trim_point(), estimated=False)
    assert isinstance(outer, Shaped) and outer.loop == "heading" and outer.inner.loop == "depth"
    twin = Shaped(outer.inner, outer.rate, outer.omega, "heading")
    twin.casadi_step = None  # the shaper from Python, then the compiled depth-shaped law
    outer.reset()
    twin.reset()
    y = outer.trim.x.copy()
    ref = np.array([y[Z] + 2.0, y[STATE_INDEX["psi"]] + 1.0])
    for _ in range(100):
        assert np.allclose(outer.step(y, ref), twin.step(y, ref), rtol=0, atol=1e-12)
    assert outer.linear().nstates == outer.inner.linear().nstates + 2  # psi_r and r_r
