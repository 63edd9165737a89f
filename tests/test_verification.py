"""Verification a reviewer would sign: the checks that used to hide failures, each shown to catch one.

Every test here flies or analyses a shipped design (or a copy changed in one key) and
checks that the verdict follows from the figures: an overshoot allowed in % or in
metres, off-axis motion with and without the companion, the delay margin against the
sample time, a fin limit cycle the depth trace does not show, INFEASIBLE apart from
FAIL, Monte Carlo draws that replay, and a worst-case search that finds what random
sampling of the same budget misses.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from remus_control.campaign import fly, margin_rows
from remus_control.cli import main
from remus_control.designs import load_design
from remus_control.errors import DesignError
from remus_control.fileio import json_ready
from remus_control.loops import LOOPS
from remus_control.metrics import limit_cycle
from remus_control.requirements import check_requirements, slack
from remus_control.scenarios import MonteCarlo, Scenario, sample_scenario, scenario_at, scenario_set
from remus_control.worst_case import worst_case

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"


def _copy(tmp_path, name: str, *changes, append: str = "") -> Path:
    """A copy of a shipped design with text replacements (each must match) and extra lines appended."""
    text = (DESIGNS / f"{name}.toml").read_text()
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new, 1)
    p = tmp_path / f"{name}_copy.toml"
    p.write_text(text + append)
    return p


# --- an overshoot in % or in the loop's unit --------------------------------------------------


def _overshoot_rows(pct: float, metres: float) -> dict:
    req = {"depth_overshoot_pct_max": 10.0, "depth_overshoot_m_max": 0.05}
    rows = check_requirements(req, {"depth_overshoot_pct": pct, "depth_overshoot_m": metres})
    return {r["requirement"]: r for r in rows}


def test_either_overshoot_passes_a_small_step_on_the_absolute_bound():
    # 0.1 m step, 3 cm over: 30 % fails the % bound, 3 cm meets the 5 cm one -> both rows pass
    rows = _overshoot_rows(30.0, 0.03)
    assert all(r["passed"] for r in rows.values())
    assert rows["depth_overshoot_pct_max"]["either"] == "depth_overshoot_m_max"
    # the margin is the better of the two: (0.05 - 0.03) / 0.05
    assert rows["depth_overshoot_pct_max"]["margin"] == pytest.approx(0.4)


def test_either_overshoot_fails_when_both_bounds_are_exceeded():
    # the 0.5 m step of depth_lqr: 49.6 % and 0.248 m
    rows = _overshoot_rows(49.6, 0.248)
    assert not any(r["passed"] for r in rows.values())
    assert rows["depth_overshoot_m_max"]["margin"] == pytest.approx(max((10 - 49.6) / 10, (0.05 - 0.248) / 0.05))


def test_an_overshoot_bound_alone_is_not_paired():
    rows = check_requirements({"depth_overshoot_pct_max": 10.0}, {"depth_overshoot_pct": 30.0, "depth_overshoot_m": 0.03})
    assert len(rows) == 1 and not rows[0]["passed"] and "either" not in rows[0]


def test_half_metre_step_overshoot_of_depth_lqr_now_fails():
    """The 50 % overshoot on 0.5 m steps that used to PASS: measured, and failed."""
    d = load_design(DESIGNS / "depth_lqr.toml")
    r = fly(d, d.build_flown(), Scenario("depth step +0.5 m", "steps", depth_step=0.5))
    assert r["metrics"]["depth_overshoot_pct"] > 40
    assert r["status"] == "FAIL"
    failed = {x["requirement"] for x in r["rows"] if not x["passed"]}
    assert {"depth_overshoot_pct_max", "depth_overshoot_m_max"} <= failed


# --- settling within 2 % and 5 % -----------------------------------------------------------------


def test_settling_times_within_2_and_5_percent_are_reported_and_ordered():
    d = load_design(DESIGNS / "depth_lqr.toml")
    r = fly(d, d.build_flown(), Scenario("nominal"))
    m = r["metrics"]
    assert m["depth_settling_time_2pct_s"] >= m["depth_settling_time_5pct_s"] > 0
    # the design's band is 5 % of the 5 m step but at least 5 cm: 25 cm, the 5 % band
    assert m["depth_settling_time_5pct_s"] == pytest.approx(m["depth_settling_time_s"])


# --- off-axis motion, the companion ------------------------------------------------------------


def test_depth_design_flown_without_companion_circles_and_fails(tmp_path):
    """A depth change with the rudder free circles the vehicle: ~300 deg. Caught, and held by the companion."""
    free = load_design(_copy(tmp_path, "depth_pid", ("plant_dt = 0.01", 'plant_dt = 0.01\ncompanion = "none"')))
    held = load_design(DESIGNS / "depth_pid.toml")
    assert "heading_excursion_deg_max" in held.default_requirements
    r_free = fly(free, free.build_flown(), Scenario("nominal"))
    r_held = fly(held, held.build_flown(), Scenario("nominal"))
    assert r_free["metrics"]["heading_excursion_deg"] > 180
    assert [x["requirement"] for x in r_free["rows"] if not x["passed"]] == ["heading_excursion_deg_max"]
    assert r_held["metrics"]["heading_excursion_deg"] < 5.0
    assert r_held["status"] == "PASS"


def test_a_design_can_name_its_own_companion(tmp_path):
    comp = tmp_path / "my_heading.toml"
    comp.write_text((DESIGNS / "heading_pid.toml").read_text())
    d = load_design(_copy(tmp_path, "depth_lqr", ("plant_dt = 0.01", f'plant_dt = 0.01\ncompanion = "{comp}"')))
    flown = d.build_flown()
    assert flown.companion_of == "depth"
    r = fly(d, flown, Scenario("nominal"))
    assert r["metrics"]["heading_excursion_deg"] < 5.0


# --- delay margin and computation delay --------------------------------------------------------


def test_depth_pid_delay_margin_is_below_one_sample_and_fails():
    d = load_design(DESIGNS / "depth_pid.toml")
    assert d.requirements["delay_margin_s_min"] == pytest.approx(d.sample_time)
    rows = {r["requirement"]: r for r in margin_rows(d, d.build())}
    dm = rows["delay_margin_s_min"]
    assert dm["value"] < d.sample_time and not dm["passed"]


def test_an_unstable_loop_fails_its_margins_whatever_its_crossings_read():
    """depth_pid (one trim, 1.5 m/s) at 2.5 m/s: its linear closed loop is unstable, yet the figures read off the
    loop's crossings say 18.7 dB of gain margin. The margin rows must fail it (-inf), not pass the figure."""
    from remus_control.manoeuvre import design_margins
    from remus_control.trim import trim

    d = load_design(DESIGNS / "depth_pid.toml")
    flown = d.build_flown()
    m = design_margins(d, flown, plant_trim=trim(d.vehicle(), 2.5, depth=flown.trim.x[LOOPS["depth"].tracked_index]))
    assert not m.stable and m.loops["depth"].gain_margin_db > d.requirements["gain_margin_db_min"]
    assert all(v == -math.inf for v in m.worst.values())
    rows = margin_rows(d, d.build(), speeds=[2.5])
    assert rows and all(r["value"] == -math.inf and not r["passed"] and r["status"] == "FAIL" for r in rows)


def test_one_sample_of_delay_destabilises_depth_pid_into_a_fin_limit_cycle():
    """The linear delay margin (0.067 s) is below the sample time: with 0.1 s of delay the fins chatter.

    The depth trace still settles, so a check of depth alone passes the run; the fin
    limit cycle (peak-to-peak over the last quarter) catches it. Half the margin does not.
    """
    d = load_design(DESIGNS / "depth_pid.toml")
    ap = d.build_flown()
    dm = {r["requirement"]: r for r in margin_rows(d, d.build())}["delay_margin_s_min"]["value"]
    # noise off (sensor_scale 0): the limit cycle is the loop's, not the sensors'
    below = fly(d, ap, Scenario("delay", delay=round(dm / 2 / d.plant_dt) * d.plant_dt, sensor_scale=0.0))
    above = fly(d, ap, Scenario("delay", delay=d.sample_time, sensor_scale=0.0))
    assert below["status"] == "PASS" and below["metrics"]["fin_limit_cycle_deg"] < 1.0
    assert above["metrics"]["depth_settling_time_s"] < d.requirements["depth_settling_time_s_max"]
    assert above["metrics"]["fin_limit_cycle_deg"] > 5.0
    assert [x["requirement"] for x in above["rows"] if not x["passed"]] == ["fin_limit_cycle_deg_max"]


@pytest.mark.parametrize("n", [1501, 2003, 2251])  # the 60 s tail, and two prime numbers of samples
def test_limit_cycle_reads_a_tone_at_its_amplitude_and_noise_far_below(n):
    """The padded transform finds a tone between bins within 1.2 %, whatever the tail's length; white noise of
    the same standard deviation reads at under a quarter of it (the trend and the offset are removed first)."""
    t = np.arange(n) * 0.01
    for f in (0.37, 0.8, 1.93):  # Hz: 5.5 to 43 periods in the tail
        tone = np.column_stack([0.02 * np.sin(2 * np.pi * f * t + 0.4) + 0.001 * t + 0.3, 0.005 * np.sin(2 * np.pi * f * t)])
        assert limit_cycle(tone) == pytest.approx(0.04, rel=0.012)
    noise = np.random.default_rng(n).standard_normal((n, 2)) * 0.02 / np.sqrt(2)
    assert limit_cycle(noise) < 0.25 * 0.04


def test_computation_delay_zero_flies_exactly_as_before():
    d = load_design(DESIGNS / "heading_lqr.toml")
    ap = d.build_flown()
    a = fly(d, ap, Scenario("nominal"))
    b = fly(d, ap, Scenario("nominal", delay=0.0))
    assert a["metrics"] == b["metrics"]


def test_a_delay_margin_requirement_below_the_sample_time_is_refused(tmp_path):
    p = _copy(tmp_path, "heading_lqr", append="")
    text = p.read_text().replace("[requirements]", "[requirements]\ndelay_margin_s_min = 0.05", 1)
    p.write_text(text)
    with pytest.raises(DesignError, match=r"delay_margin_s_min.*sample_time \+ computation_delay_s = 0.1 s"):
        load_design(p)


# --- envelope, INFEASIBLE, --strict ------------------------------------------------------------


def test_envelope_margins_at_each_speed_and_infeasible_trim_apart(tmp_path, capsys):
    """heading_lqr at 1.0 m/s: no trim within the fins (the stern plane would need -16.9 deg)."""
    design = str(DESIGNS / "heading_lqr.toml")
    out = tmp_path / "v.json"
    args = ["verify", design, "--scenarios", "envelope", "--speeds", "1.0,1.5", "--quiet", "--json", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    status = {r["scenario"]: r["status"] for r in data["results"]}
    assert status == {"speed 1 m/s": "INFEASIBLE", "speed 1.5 m/s": "PASS"}
    assert data["summary"]["infeasible"] == 1
    assert {r["status"] for r in data["margins"] if r["speed"] == 1.0} == {"INFEASIBLE"}
    assert {r["status"] for r in data["margins"] if r["speed"] == 1.5} == {"PASS"}
    assert "INFEASIBLE" in printed and "delta_s" in printed
    # strict: no admissible trim is a failure
    assert main([*args, "--strict"]) == 1


def test_envelope_grid_and_defaults(tmp_path):
    d = load_design(DESIGNS / "depth_lqr.toml")
    assert d.envelope_speeds() == pytest.approx([1.25, 1.5, 1.75])
    wide = load_design(_copy(tmp_path, "depth_lqr", append="\n[envelope]\nspeed_min_m_s = 1.0\nspeed_max_m_s = 2.0\n"))
    assert wide.envelope_speeds() == pytest.approx([1.0, 1.25, 1.5, 1.75, 2.0])
    assert wide.uncertainty["speed_m_s"] == [1.0, 2.0]
    # an end not given stays at its default, the design speed + 0.25 m/s
    low = load_design(_copy(tmp_path, "depth_lqr", append="\n[envelope]\nspeed_min_m_s = 1.0\n"))
    assert low.envelope_speeds() == pytest.approx([1.0, 1.25, 1.5, 1.75])


@pytest.mark.parametrize(
    ("append", "message"),
    [
        ("\n[envelope]\nspeed_min_m_s = 1.6\nspeed_max_m_s = 2.0\n", r"must contain the design speed 1.5"),
        ("\n[envelope]\nspeed_min_m_s = 2.0\n", r"envelope"),
        ("\n[envelope]\nspeed_min_m_s = 1.0\nspeed_max_m_s = 2.0\nspeed_step_m_s = 0\n", r"speed_step_m_s"),
        ("\n[uncertainty]\ncurrent_m_s = [0.5, 0.1]\n", r"uncertainty.current_m_s"),
        ("\n[uncertainty]\ncurrent_m_s = [0.0, 5.0]\n", r"uncertainty.current_m_s"),
        ("\n[uncertainty]\nwaves = [0.0, 1.0]\n", r"unknown key 'uncertainty.waves'"),
        ("\n[uncertainty]\ncomputation_delay_s = [0.0, 0.5]\n", r"uncertainty.computation_delay_s"),
    ],
)
def test_envelope_and_uncertainty_errors_name_the_key(tmp_path, append, message):
    with pytest.raises(DesignError, match=message) as e:
        load_design(_copy(tmp_path, "depth_lqr", append=append))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("computation_delay_s = 0.015", r"multiple of plant_dt"),
        ("computation_delay_s = 0.2", r"computation_delay_s"),
        (f'companion = "{DESIGNS / "depth_pid.toml"}"', r"closes depth; it must close the other loop only"),
        ('companion = "no_such_file.toml"', r"no_such_file.toml"),
    ],
)
def test_delay_and_companion_errors_name_the_key(tmp_path, monkeypatch, line, message):
    monkeypatch.chdir(ROOT)
    p = _copy(tmp_path, "depth_lqr", ("plant_dt = 0.01", f"plant_dt = 0.01\n{line}"))
    with pytest.raises(DesignError, match=message):
        load_design(p).build_flown()


def test_companion_on_a_two_loop_design_is_refused(tmp_path):
    p = _copy(tmp_path, "depth_heading_lqr", ("plant_dt = 0.01", 'plant_dt = 0.01\ncompanion = "x.toml"'))
    with pytest.raises(DesignError, match="single-loop design"):
        load_design(p)


def test_infeasible_misalignment_is_infeasible_not_a_controller_failure():
    """+5 deg of stern-plane misalignment at 1.5 m/s needs more than the 13.6 deg fin: no admissible trim."""
    d = load_design(DESIGNS / "depth_lqr.toml")
    sc = next(s for s in scenario_set(d, "seed") if s.name == "stern plane misaligned +5 deg")
    r = fly(d, d.build_flown(), sc)
    assert r["status"] == "INFEASIBLE"
    assert "misalignment" in r["error"] and "limit +-13.6 deg" in r["error"]


# --- Monte Carlo draws replay, worst case ------------------------------------------------------


def test_monte_carlo_json_draws_fly_the_same_run_again(tmp_path):
    design = str(DESIGNS / "heading_pid.toml")
    out = tmp_path / "mc.json"
    main(["verify", design, "--monte-carlo", "4", "--seed", "7", "--quiet", "--json", str(out)])
    data = json.loads(out.read_text())
    assert data["uncertainty"]["current_m_s"] == [0.0, 0.25]
    d = load_design(design)
    ap = d.build_flown()
    for r in data["results"]:
        draws = r["draws"]
        assert set(draws) >= {"speed_m_s", "net_buoyancy_N", "fin_offset_delta_r_deg", "computation_delay_s"}
        noise_seed = r["noise_seed"]
        again = fly(d, ap, scenario_at(d, draws, "again", r["index"], noise_seed))
        assert again["status"] == r["status"]
        # the JSON rounds figures to 12 digits; the draws are kept whole, so the run is the same to the last bit
        assert json.loads(json.dumps(json_ready(again["metrics"]))) == r["metrics"]
        assert again["metrics"] == fly(d, ap, sample_scenario(d, 7, r["index"]))["metrics"]


def test_monte_carlo_is_lazy_and_draws_in_the_box():
    d = load_design(DESIGNS / "depth_lqr.toml")
    mc = MonteCarlo(10**6, seed=3)
    assert len(mc) == 10**6
    scs = mc.draw(d, 999_990, 10**6)
    assert [s.index for s in scs] == list(range(999_990, 10**6))
    for s in scs:
        pt = dict(s.draws)
        assert 1.25 <= pt["speed_m_s"] <= 1.75
        assert 0.0 <= pt["computation_delay_s"] <= d.sample_time
        assert abs(pt["fin_offset_delta_s_deg"]) <= 2.5
        assert s.delay <= d.sample_time + 1e-12


def _depth_excursion_only(tmp_path, bound: float) -> Path:
    """heading_lqr judged on the depth its companion holds alone: every other bound so far out of reach
    that its normalised margin stays near 1, above the depth row's, so the depth row always binds."""
    text = (DESIGNS / "heading_lqr.toml").read_text()
    head, rest = text.split("[requirements]")
    tail = rest[rest.index("[tune]") :]
    req = (
        f"[requirements]\ndepth_excursion_m_max = {bound!r}\nroll_excursion_deg_max = 1e6\nfin_limit_cycle_deg_max = 1e6\n"
        "heading_settling_time_s_max = 1e6\nfin_angle_deg_max = 1e6\n\n"
    )
    p = tmp_path / f"depth_excursion_{bound:.4f}.toml"
    p.write_text(head + req + tail)
    return p


def test_worst_case_finds_a_failure_a_monte_carlo_of_the_same_budget_misses(tmp_path):
    """Falsification beats sampling: on heading_lqr with its depth companion the search drives the
    depth excursion far beyond anything the same number of random draws reaches.

    With the bound put between the two (their geometric mean) the search must FAIL while
    the Monte Carlo of the same budget and seed passes every run. Differential evolution
    only compares objective values, and rescaling the one binding bound is monotone, so
    the search takes the same path at either bound.
    """
    # budget 100: at 60 the search (8.9 m) had not yet passed the best random draw (9.0 m) since the
    # filter stopped trusting the DVL; at 100 it reaches 16.3 m
    first = worst_case(_depth_excursion_only(tmp_path, 0.5), budget=100, seed=0)
    assert first.binding == "depth_excursion_m_max" and first.monte_carlo["binding"] == "depth_excursion_m_max"
    searched = first.run["metrics"]["depth_excursion_m"]
    sampled = 0.5 * (1 - first.monte_carlo["margin"])
    assert searched > sampled  # the search got further than sampling
    mid = math.sqrt(searched * sampled)
    w = worst_case(_depth_excursion_only(tmp_path, mid), budget=100, seed=0)
    assert w.found_failure and w.binding == "depth_excursion_m_max"
    assert w.run["metrics"]["depth_excursion_m"] == pytest.approx(searched)
    assert w.monte_carlo["failed"] == 0 and w.monte_carlo["margin"] > 0
    # the worst point comes back with its draws and flies again to the same figure
    run = fly(w.design, w.design.build_flown(), scenario_at(w.design, w.point, "again", noise_seed=w.noise_seed))
    assert run["metrics"] == w.run["metrics"]


def test_worst_case_is_reproducible_and_budgeted():
    a = worst_case(DESIGNS / "heading_pid.toml", budget=20, seed=4, compare_monte_carlo=False)
    b = worst_case(DESIGNS / "heading_pid.toml", budget=20, seed=4, compare_monte_carlo=False)
    assert a.evaluations <= 20
    assert a.point == b.point and a.margin == b.margin
    assert a.margin == slack(a.run)  # the reported margin is that of the run it returns


def test_a_search_that_judged_no_point_does_not_pass():
    """At 0.3-0.35 m/s no point has an admissible trim: the worst point is INFEASIBLE (margin +inf). That verified
    nothing, so the search does not pass (it read "no violating point found", exit 0, before)."""
    from remus_control.cli import main

    slow = DESIGNS / "heading_pid.toml"
    w = worst_case(slow, budget=10, seed=0, ranges={"speed_m_s": [0.3, 0.35]}, compare_monte_carlo=False)
    assert w.run["status"] == "INFEASIBLE" and w.margin == math.inf
    assert not w.judged and not w.found_failure and not w.passed
    assert "FAIL: nothing judged" in w.table()
    assert main(["verify", str(slow), "--worst-case", "--budget", "10", "--range", "speed_m_s=0.3:0.35", "--quiet"]) == 1
    assert worst_case(DESIGNS / "heading_pid.toml", budget=10, seed=4, compare_monte_carlo=False).judged


def test_the_readme_figures_about_the_verdicts_come_from_the_code():
    """The numbers the README quotes under its verdict table, measured again."""
    import re

    text = (ROOT / "README.md").read_text()
    said = re.search(
        r"overshoots (\d+) % with\s+`depth_lqr` and (\d+) % with\s+`depth_pid`.*?delay margin, ([\d.]+) s,.*?"
        r"at about (\d+) deg peak-to-peak",
        text,
        re.S,
    )
    assert said, "the README's verdict discussion changed: update this test with it"
    lqr_pct, pid_pct, pid_dm, pid_cycle = (float(g) for g in said.groups())
    measured = {}
    for name in ("depth_lqr", "depth_pid"):
        d = load_design(DESIGNS / f"{name}.toml")
        measured[name] = fly(d, d.build_flown(), Scenario("step", depth_step=0.5))["metrics"]["depth_overshoot_pct"]
    assert round(measured["depth_lqr"] / 10) * 10 == lqr_pct
    assert round(measured["depth_pid"] / 10) * 10 == pid_pct
    d = load_design(DESIGNS / "depth_pid.toml")
    dm = {r["requirement"]: r for r in margin_rows(d, d.build())}["delay_margin_s_min"]["value"]
    assert f"{dm:.3f}" == f"{pid_dm:.3f}"
    cycle = fly(d, d.build_flown(), Scenario("delay", delay=d.sample_time, sensor_scale=0.0))["metrics"]["fin_limit_cycle_deg"]
    assert round(cycle) == pid_cycle


def test_point_flies_the_stored_worst_case_again(tmp_path, capsys):
    design = str(DESIGNS / "heading_pid.toml")
    wc = tmp_path / "wc.json"
    assert main(["verify", design, "--worst-case", "--budget", "20", "--quiet", "--json", str(wc), "--out", str(tmp_path)]) in (
        0,
        1,
    )
    assert main(["verify", design, "--point", str(wc), "--quiet", "--out", str(tmp_path)]) in (0, 1)
    assert (tmp_path / "heading_pid_point.csv").read_bytes() == (tmp_path / "heading_pid_worst_case.csv").read_bytes()
    capsys.readouterr()
    # a worst case of another design, or a file that is not one, is one line and exit 2
    assert main(["verify", str(DESIGNS / "heading_lqr.toml"), "--point", str(wc)]) == 2
    assert "not of 'heading_lqr'" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("[1, 2]")
    assert main(["verify", design, "--point", str(tmp_path / "bad.json")]) == 2
    assert "not a worst-case JSON file" in capsys.readouterr().err


def test_campaign_page_lists_what_was_drawn_for_the_worst_runs(tmp_path):
    design = str(DESIGNS / "heading_pid.toml")
    main(
        [
            "verify",
            design,
            "--monte-carlo",
            "6",
            "--seed",
            "3",
            "--quiet",
            "--out",
            str(tmp_path),
            "--json",
            str(tmp_path / "mc.json"),
        ]
    )
    html = (tmp_path / "heading_pid_verify.html").read_text()
    data = json.loads((tmp_path / "mc.json").read_text())
    assert 'id="draws"' in html
    worst = data["summary"]["worst"]
    assert worst and all(f"<th>run {w['index']}</th>" in html for w in worst)
    for axis in worst[0]["draws"]:
        assert f'<td class="l">{axis}</td>' in html
    # a replay is titled with its run and its draws
    k = worst[0]["index"]
    main(["verify", design, "--seed", "3", "--replay", str(k), "--quiet", "--out", str(tmp_path)])
    from remus_control.report.campaign_page import replay_title

    title = replay_title("heading_pid", f"Monte Carlo run {k}, seed 3", worst[0]["draws"])
    assert f"Monte Carlo run {k}, seed 3" in title and "speed_m_s = " in title
    assert (tmp_path / f"heading_pid_run{k}.png").stat().st_size > 1000


def test_coefficients_only_leaves_only_the_coefficients_uncertain():
    """``--coefficients-only``: the Monte Carlo and the worst-case search vary the six coefficient factors within +-20 %
    and fly everything else as the nominal run does (design speed, the vehicle's buoyancy, no misalignment, ...)."""
    from remus_control.scenarios import coefficients_only

    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    ranges = coefficients_only(d)
    v = d.vehicle()
    assert ranges["coefficients_pct"] == [-20.0, 20.0] and ranges["speed_m_s"] == [1.5, 1.5]
    assert ranges["net_buoyancy_N"] == [v.B - v.W] * 2 and ranges["sensor_noise_scale"] == [1.0, 1.0]
    draws = [dict(sc.draws) for sc in MonteCarlo(20, 0, tuple((k, tuple(r)) for k, r in ranges.items())).draw(d, 0, 20)]
    for key in draws[0]:
        values = {dr[key] for dr in draws}
        if key.startswith("coefficients_"):
            assert len(values) == 20 and all(-20.0 <= x <= 20.0 for x in values), key
        elif key != "current_bearing_deg":  # no current: its bearing does not matter
            assert len(values) == 1, key


def test_a_fin_angle_bound_at_the_fin_limit_does_not_pin_the_worst_case_margin():
    """The servo never passes the fin limit, so a fin-angle bound there cannot fail; a run that saturates would read a
    margin of exactly 0 on it and hide the requirement that comes closest. It is left out of the margin."""
    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    assert d.requirements["fin_angle_deg_max"] == d.actuator["fin_limit_deg"]
    run = fly(d, d.build_flown(), Scenario("speed 1.25 m/s", "envelope", speed=1.25))  # the fin at its limit in the dive
    row = next(r for r in run["rows"] if r["requirement"] == "fin_angle_deg_max")
    assert run["metrics"]["fin_angle_deg"] == pytest.approx(d.actuator["fin_limit_deg"]) and row["passed"]
    assert row["enforced_by_actuator"] and 0.0 < slack(run) < math.inf


def test_the_cli_coefficients_only_flag_pins_the_box_and_a_range_still_wins(tmp_path):
    design = str(DESIGNS / "heading_pid.toml")
    out = tmp_path / "mc.json"
    args = ["verify", design, "--monte-carlo", "3", "--quiet", "--json", str(out), "--coefficients-only"]
    main([*args, "--range", "servo_lag_s=0.1:0.1"])
    data = json.loads(out.read_text())
    d = load_design(design)
    assert data["uncertainty"]["speed_m_s"] == [d.speed, d.speed] and data["uncertainty"]["current_m_s"] == [0.0, 0.0]
    assert data["uncertainty"]["coefficients_pct"] == [-20.0, 20.0] and data["uncertainty"]["servo_lag_s"] == [0.1, 0.1]
    assert {r["draws"]["servo_lag_s"] for r in data["results"]} == {0.1}


def test_the_steps_set_at_other_speeds_is_named_scaled_and_margined_there(tmp_path, capsys):
    """``--scenarios steps --speeds``: every step at each speed, from that speed's trim, its settling bound scaled
    (40 s x 1.5 / 1.25 = 48 s at 1.25 m/s), the margins at each speed; with another set or a campaign: one line."""
    design = str(DESIGNS / "depth_lqr.toml")
    out = tmp_path / "v.json"
    main(["verify", design, "--scenarios", "steps", "--speeds", "1.25,1.5", "--quiet", "--json", str(out)])
    data = json.loads(out.read_text())
    d = load_design(design)
    n = len(scenario_set(d, "steps"))
    names = [r["scenario"] for r in data["results"]]
    assert len(names) == 2 * n and sum(x.endswith(" at 1.25 m/s") for x in names) == n
    settle = {
        r["scenario"]: x["bound"] for r in data["results"] for x in r["rows"] if x["requirement"] == "depth_settling_time_s_max"
    }
    assert settle["depth step +5 m at 1.25 m/s"] == pytest.approx(48.0) and settle["depth step +5 m at 1.5 m/s"] == pytest.approx(
        40.0
    )
    assert {r["speed"] for r in data["margins"]} == {1.25, 1.5}
    capsys.readouterr()
    for bad in (["--scenarios", "nominal"], ["--monte-carlo", "4"]):
        assert main(["verify", design, "--speeds", "1.25", *bad, "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--speeds" in err[0]
