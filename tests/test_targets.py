"""The envelope issue's targets for the shipped combined designs, in a form CI can afford.

Where a design meets a target the test asserts it; where none does yet the test is a strict
xfail that states what binds (docs/designs.md, behind the README's "What the table says"): it fails the day the target is
met, so the README and this file are updated with it, and it can never pass by accident.
"""

import re
from pathlib import Path

import pytest
from helpers import edited_copy
from shipped import monte_carlo, scenario_campaign, shares_campaigns

from remus_control.campaign import margin_rows
from remus_control.designs import load_design
from remus_control.executors import run_campaign
from remus_control.scenarios import at_speeds, scenario_set

ROOT = Path(__file__).resolve().parents[1]


@shares_campaigns
@pytest.mark.parametrize("name", ["depth_heading_pid", "depth_heading_lqr", "depth_heading_mpc"])
def test_the_scheduled_pid_lqr_and_mpc_pass_every_step_size_with_every_margin(name):
    """Depth steps 0.1-10 m and heading steps 2-180 deg both ways, behind the REMUS sensors (and the LQR's Kalman
    filters): overshoot within max(10 %, 5 cm) / max(10 %, 1 deg), GM >= 6 dB, PM >= 45 deg, DM >= 0.2 s at 1.5 m/s."""
    r = scenario_campaign(name, "steps")
    s = r.summary()
    assert s["runs"] == 29 and s["passed"] == 29 and s["margins_passed"], [x["scenario"] for x in r.runs if not x["passed"]]


@shares_campaigns
@pytest.mark.parametrize("name", ["depth_heading_lqr", "depth_heading_pid", "depth_heading_hinf"])
def test_monte_carlo_1000_reaches_99_percent(name):
    """The issue's target, as ``verify --monte-carlo 1000`` flies it (seed 0, the default uncertainty): >= 99 % of the
    judged runs pass. Reached since the designs keep fin in hand (``[reference] fin_reserve_deg = 3``: a start whose
    fin command leaves less than the design vehicle's trim flies faster, propulsion.py): LQR 0.972 -> 0.990, PID
    0.967 -> 0.991, H-infinity 0.973 -> 0.994, the 66 draws of no admissible trim not judged, as before."""
    s = monte_carlo(name, 1000).summary()
    assert s["infeasible"] == 66 and s["flown_faster"] == 93, s  # the same 93 plants short of fin for every design
    assert s["pass_rate"] >= 0.99, f"pass rate {s['pass_rate']:.3f}, 95 % CI {s['pass_rate_ci95']}"


@shares_campaigns
def test_the_scheduled_mpc_monte_carlo_holds_what_this_release_reached():
    """A guard, not the target: 100 runs, seed 0: 0.979 (92 of 94 judged), with the LQR's law inside its fin limits
    as with its own tuned weights before (0.894 before those had their integral band and dive rate; 0.66 of 200 before
    its Kalman filter stopped trusting its own depth). What is left fails like the LQR's: dives with high buoyancy and
    the stern plane near its limit."""
    s = monte_carlo("depth_heading_mpc", 100).summary()
    assert s["pass_rate"] >= 0.95, f"pass rate {s['pass_rate']:.3f}, 95 % CI {s['pass_rate_ci95']}"


@shares_campaigns
def test_the_nonlinear_mpc_monte_carlo_holds_what_this_release_reached():
    """A guard, not the target: 100 runs, seed 0: 1.000 (94 of 94 judged) since its last node costs the tail's
    cost-to-go, its weights are the LQR's, its filter follows the speed and its heading is shaped (of 1000: 0.996, 930 of
    934; 0.989 of 100 and 0.983 of 1000 before the heading reference model; before, 0.851
    of 100 and 0.870 of 1000, with the weights of docs/nmpc.md's searches; 0.03 of 200 before its disturbance
    estimate, its dive thrust and its roll rate left out)."""
    s = monte_carlo("depth_heading_nmpc", 100).summary()
    assert s["pass_rate"] >= 0.97, f"pass rate {s['pass_rate']:.3f}, 95 % CI {s['pass_rate_ci95']}"


def test_the_scheduled_pid_meets_every_margin_across_the_envelope(tmp_path):
    """GM >= 6 dB, PM >= 45 deg, DM >= 0.2 s at every envelope speed and at the frozen gains between them, since the
    members above 1.5 m/s scale kp_theta, ki_theta and kq by exponents of their own (``speed_exponents_above``).
    Without them (one fin-weight scaling for all three) the depth loop has GM 5.85 dB and DM 0.182 s at 2.5 m/s."""
    from remus_control.manoeuvre import design_margins
    from remus_control.trim import trim

    path = ROOT / "designs" / "depth_heading_pid.toml"
    d = load_design(path)
    rows = margin_rows(d, d.build(), d.envelope_speeds())
    assert rows and all(r["passed"] for r in rows), [r for r in rows if not r["passed"]]
    ap, v = d.build_flown(), d.vehicle()
    for s in (1.375, 1.625, 1.875, 2.125, 2.375):  # between the scheduled speeds: the interpolated gains
        worst = design_margins(d, ap, v, plant_trim=trim(v, s, depth=ap.trim.x[8])).worst
        assert worst["gain_margin_db"] >= 6.0 and worst["phase_margin_deg"] >= 45.0 and worst["delay_margin_s"] >= 0.2, (s, worst)
    text, n = re.subn(r"(?m)^speed_exponents_above = .*$", "", path.read_text())
    assert n == 1
    (tmp_path / "one.toml").write_text(text)
    one = load_design(tmp_path / "one.toml")
    failed = {(r["requirement"], r["speed"]) for r in margin_rows(one, one.build(), [2.5]) if not r["passed"]}
    assert failed == {("gain_margin_db_min", 2.5), ("delay_margin_s_min", 2.5)}, failed


@shares_campaigns
@pytest.mark.parametrize("name", ["depth_heading_lqr", "depth_heading_mpc"])
def test_the_scheduled_lqr_and_mpc_pass_the_default_set(name):
    """Steps, envelope, delay, misalignment, initial conditions, the other coefficient sets, current, buoyancy, servo
    lag and rate, sensor noise: all 54 scenarios with every margin at every envelope speed (the issue's first target).
    The MPC since its unconstrained law is the LQR's (before, with its own weights and fin-move weight: 53 of 54 and
    depth PM 36 deg at 1.5 m/s)."""
    r = scenario_campaign(name, "default")
    assert len(r.runs) == 54 and r.summary()["passed"] == 54, [x["scenario"] for x in r.runs if not x["passed"]]
    assert r.summary()["margins_passed"]


def test_the_scheduled_pid_holds_its_depth_with_neutral_buoyancy_and_in_the_slow_dive(tmp_path):
    """The depth integral (1.0 deg per m s) runs only within 0.3 m of the target (``integral_band_m``): neutral
    buoyancy and the 1.25 m/s 5 m dive end within the 5 cm allowed (with the integral of 0.05 before: 7.6 / 5.8 cm).
    Without the band the same integral winds up through the dive's last metre and they end outside it."""
    from remus_control.campaign import fly_run

    path = ROOT / "designs" / "depth_heading_pid.toml"
    unbanded = edited_copy(path, tmp_path, r"(?m)^integral_band_m = .*$", "")
    errors = {}
    for label, p in (("band", path), ("none", unbanded)):
        d = load_design(p)
        ap = d.build_flown()
        scenarios = [s for s in scenario_set(d, "default") if s.name == "neutral buoyancy" or s.name.startswith("speed 1.25 ")]
        assert len(scenarios) == 2
        errors[label] = [fly_run(d, ap, s).metrics["depth_error_m"] for s in scenarios]
    bound = load_design(path).requirements["depth_error_m_max"]
    assert max(errors["band"]) <= bound < max(errors["none"]), errors


@shares_campaigns
@pytest.mark.parametrize("name", ["depth_heading_lqr", "depth_heading_mpc", "depth_heading_pid"])
def test_the_scheduled_lqr_mpc_and_pid_pass_the_whole_envelope(name):
    """Every speed of 1.25-2.5 m/s with every margin: the 1.25 m/s dive settles since the thrust makes up the buoyancy's
    pull along the dive (``[reference] dive_thrust``; without it the vehicle slows to 1.04 m/s and never settles)."""
    r = scenario_campaign(name, "envelope")
    assert r.summary()["passed"] == len(r.runs), [x["scenario"] for x in r.runs if not x["passed"]]
    assert r.summary()["margins_passed"]


def test_the_scheduled_mpc_holds_its_depth_with_neutral_buoyancy(tmp_path):
    """The Kalman filter's depth-rate noise at its default: with 0 (the previous release of `depth_heading_mpc`) the
    filter trusted its model's depth over the pressure sensor and held the vehicle 0.26 m off; at the default the depth
    ends within its 5 cm."""
    from remus_control.campaign import fly_run

    path = ROOT / "designs" / "depth_heading_mpc.toml"
    errors = {}
    for label, text in (("default", path.read_text()), ("zero", "estimator_depth_rate_noise_m_s = 0.0\n" + path.read_text())):
        p = tmp_path / f"{label}.toml"
        p.write_text(text)
        d = load_design(p)
        (sc,) = [s for s in scenario_set(d, "default") if s.name == "neutral buoyancy"]
        errors[label] = fly_run(d, d.build_flown(), sc).metrics["depth_error_m"]
    assert errors["default"] <= load_design(path).requirements["depth_error_m_max"] < 0.2 <= errors["zero"], errors


@pytest.mark.parametrize("name", ["depth_heading_lqr", "depth_heading_pid", "depth_heading_mpc"])
def test_the_scheduled_designs_fly_every_depth_step_at_the_slowest_speed(name):
    """Every depth step (0.1-10 m both ways) at 1.25 m/s, where the stern plane has 1.3 deg to manoeuvre with: each
    depth requirement met (overshoot within max(10 %, 5 cm), settling within 48 s). The MPC with the LQR's law and a
    soft pitch limit of 15 deg overshot these dives by 40-70 % (the QP gave the depth away to hold the pitch), hence no
    pitch limit; with its earlier tuned weights, before its dive rate went with the square root of the fin left and
    its integral band to 0.3 m, the 2 m steps overshot 22-24 %. The held heading of a 10 m change and the PID's +10 m
    dive settle late there (not depth rows: ``verify --scenarios steps --speeds 1.25``)."""
    d = load_design(ROOT / "designs" / f"{name}.toml")
    steps = at_speeds([s for s in scenario_set(d, "steps") if s.heading_step == 0.0], [1.25])
    runs = run_campaign(d.path, steps, jobs=2)
    failed = {
        r["scenario"]: [x["requirement"] for x in r["rows"] if not x["passed"] and x["requirement"].startswith("depth")]
        for r in runs
    }
    assert len(runs) == 14 and not any(failed.values()), failed


def test_the_scheduled_hinf_has_no_failing_point_within_20_percent_coefficients(tmp_path):
    """The worst-case target for H-infinity (``verify --worst-case --coefficients-only``, budget 200): closest +0.24,
    its heading settling (+0.21 with the depth error limited to 0.73 m), since its depth command goes through the
    LQR's reference model with the dive thrust; with the law's own depth reference model and the level-flight thrust
    (before, its depth error limited to 0.73 m as it was then) the search finds a violating point (-1.5, the depth
    error; with the 2 m limit that design has none either, +0.15). (Its Monte Carlo: the 1000-run target above.)"""
    from remus_control.scenarios import coefficients_only
    from remus_control.worst_case import worst_case

    path = ROOT / "designs" / "depth_heading_hinf.toml"
    d = load_design(path)
    shipped = worst_case(path, budget=200, jobs=2, ranges=coefficients_only(d), compare_monte_carlo=False)
    assert shipped.margin > 0.0, shipped.table()
    depth, heading = path.read_text().split("[heading]\n")
    depth, n = re.subn(r"(?m)^\[reference\]\n(?:[^\[\n][^\n]*\n)*", "", depth)
    assert n == 1
    depth = depth.replace("[depth]\n", "[depth]\nreference_rate_m_s = 0.2\nreference_time_constant_s = 6.0\n", 1)
    depth, n = re.subn(r"(?m)^error_max_m = 2.0$", "error_max_m = 0.73", depth)  # as it was then (with 2 m: +0.15)
    assert n == 1
    (tmp_path / "depth_heading_hinf.toml").write_text(depth + "[heading]\n" + heading)
    before = worst_case(
        tmp_path / "depth_heading_hinf.toml", budget=200, jobs=2, ranges=coefficients_only(d), compare_monte_carlo=False
    )
    assert before.margin < 0.0, before.table()
