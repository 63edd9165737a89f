"""``remus_control.verify``: the campaign ``remus-control verify`` runs, in one call from Python."""

import dataclasses
import json
from pathlib import Path

import pytest

import remus_control as rc
from remus_control.cli import main
from remus_control.errors import ArgumentError
from remus_control.scenarios import MonteCarlo, Scenario, scenario_set

ROOT = Path(__file__).resolve().parents[1]
DEPTH_LQR = str(ROOT / "designs" / "depth_lqr.toml")
HEADING_PID = str(ROOT / "designs" / "heading_pid.toml")


def test_the_command_is_verify_and_its_record(tmp_path, capsys):
    """``verify --json`` writes what ``rc.verify`` returns: the command adds only the seed it was given."""
    out = tmp_path / "v.json"
    assert main(["verify", HEADING_PID, "--scenarios", "envelope", "--speeds", "1.25:2:0.75", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    r = rc.verify(HEADING_PID, "envelope", speeds=[1.25, 2.0])
    assert isinstance(r, rc.CampaignResult) and r.scenario_set == "envelope" and r.seed is None
    assert out.read_text() == dataclasses.replace(r, seed=0).to_json()
    assert r.table() in printed
    assert sorted({m["speed"] for m in r.margins}) == [1.25, 2.0]  # the margins are checked there
    flown = [x["scenario"] for x in r.runs]
    assert "speed 1.25 m/s" in flown and "speed 2 m/s" in flown
    assert len(flown) == len([s for s in scenario_set(r.design, "envelope") if s.group != "envelope"]) + 2


def test_a_monte_carlo_draws_from_the_changed_box_and_records_it():
    ranges = {"speed_m_s": (1.3, 1.4)}
    r = rc.verify(DEPTH_LQR, MonteCarlo(6, seed=4), ranges=ranges)
    assert r.monte_carlo and r.seed == 4 and r.label == "monte carlo, 6 runs, seed 4"
    assert r.design.uncertainty["speed_m_s"] == [1.3, 1.4]
    assert all(1.3 <= x["draws"]["speed_m_s"] <= 1.4 for x in r.runs)
    same = rc.verify(DEPTH_LQR, MonteCarlo(6, seed=4, ranges=tuple(ranges.items())))
    assert same.to_json() == r.to_json()  # the box in the campaign or beside it: one campaign
    assert {m["speed"] for m in r.margins} == {r.design.speed}  # a campaign's margins: at the design trim
    wider = rc.verify(DEPTH_LQR, MonteCarlo(6, seed=4))
    assert [x["draws"]["speed_m_s"] for x in wider.runs] != [x["draws"]["speed_m_s"] for x in r.runs]


def test_scenarios_of_your_own_are_flown_as_given():
    one = rc.verify(DEPTH_LQR, Scenario("half metre", depth_step=0.5), strict=True)
    assert one.label == "1 scenario" and [x["scenario"] for x in one.runs] == ["half metre"] and one.strict
    assert not one.passed  # depth_lqr overshoots a 0.5 m step (the README's teaching example)
    assert "depth_overshoot_pct_max" in [r["requirement"] for r in one.runs[0]["rows"] if not r["passed"]]
    two = rc.verify(DEPTH_LQR, [Scenario("a", depth_step=1.0), Scenario("b", depth_step=-1.0)], label="my pair")
    assert two.label == "my pair" and [x["scenario"] for x in two.runs] == ["a", "b"]


@pytest.mark.parametrize(
    "scenarios, kw, where",
    [
        ("nominal", {"speeds": [1.5]}, "speeds"),
        (MonteCarlo(2), {"speeds": [1.5]}, "speeds"),
        (["not a scenario"], {}, "scenarios"),
        ("no such set", {}, "scenarios"),
        ("steps", {"speeds": []}, "speeds"),  # nothing to fly
        (MonteCarlo(2), {"ranges": {"speed_m_s": (5.0, 9.0)}}, "ranges"),  # beyond the schema: the argument's fault
        (MonteCarlo(2, ranges=(("current_m_s", (0.0, 3.0)),)), {}, "ranges"),
        (123, {}, "scenarios"),  # neither a set's name, a MonteCarlo nor scenarios
        ([], {}, "scenarios"),  # nothing to fly
        ("envelope", {"speeds": "fast"}, "speeds"),
        ("envelope", {"speeds": [float("nan")]}, "speeds"),
        (MonteCarlo(2), {"ranges": 3}, "ranges"),
    ],
)
def test_bad_arguments_name_the_argument(scenarios, kw, where):
    with pytest.raises(ArgumentError) as info:
        rc.verify(DEPTH_LQR, scenarios, **kw)
    assert info.value.where == where


def test_the_json_of_a_replay_names_the_run(tmp_path, capsys):
    """The command's replay record is verify's of that one scenario, with the seed and run it replayed."""
    out = tmp_path / "r.json"
    assert main(["verify", DEPTH_LQR, "--replay", "3", "--seed", "2", "--json", str(out)]) in (0, 1)
    capsys.readouterr()
    data = json.loads(out.read_text())
    assert data["replay"] == 3 and data["seed"] == 2 and data["monte_carlo"] == 0
    assert [r["scenario"] for r in data["results"]] == ["monte carlo 3"]


def test_a_campaigns_plot_is_the_histograms_verify_writes(tmp_path, capsys):
    """``CampaignResult.plot()``: the figure ``verify --out`` writes as ``<design>_histograms.png``, the same PNG."""
    from remus_control.report.figures import png_bytes

    assert main(["verify", HEADING_PID, "--monte-carlo", "8", "--seed", "1", "--out", str(tmp_path), "--quiet"]) in (0, 1)
    capsys.readouterr()
    fig = rc.verify(HEADING_PID, MonteCarlo(8, seed=1)).plot()
    titles = [ax.get_xlabel() for ax in fig.axes if ax.get_visible()]
    assert "heading settling time (s)" in titles and "fin angle (deg)" in titles
    assert png_bytes(fig) == (tmp_path / "heading_pid_histograms.png").read_bytes()


def test_a_histograms_line_says_what_else_lets_a_run_pass(tmp_path, capsys):
    """The dashed line is the design's bound; its legend names an overshoot's other bound and that a time bound is
    longer for slower runs, and the page says a run beyond a line may have passed. In this campaign some runs
    overshoot the heading past 1 deg and pass, by the 10 % bound."""
    r = rc.verify(HEADING_PID, MonteCarlo(12, seed=1))
    fig = r.plot()
    legends = {ax.get_xlabel(): [t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes if ax.get_legend()}
    assert legends["heading overshoot (deg)"] == ["requirement 1, or 10 %"]
    assert legends["heading overshoot (%)"] == ["requirement 10, or 1 deg"]
    assert legends["heading settling time (s)"] == ["requirement 30 at 1.5 m/s, longer when slower"]
    assert legends["fin angle (deg)"] == ["requirement 13.6"]
    past = [x for x in r.runs if x["passed"] and x["metrics"]["heading_overshoot_deg"] > 1.0]
    assert past and all(x["metrics"]["heading_overshoot_pct"] <= 10.0 for x in past)
    assert main(["verify", HEADING_PID, "--monte-carlo", "12", "--seed", "1", "--out", str(tmp_path), "--quiet"]) in (0, 1)
    capsys.readouterr()
    page = (tmp_path / "heading_pid_verify.html").read_text()
    assert "a run beyond a line may have passed" in page
    # the worst runs' table gives each its closest requirement with the bound it was judged by
    from remus_control.formatting import format_value
    from remus_control.requirements import binding_row, slack

    worst = min((x for x in r.runs if x["status"] != "INFEASIBLE"), key=slack)
    row = binding_row(worst)
    assert (
        f"{row['requirement']}: {format_value(row['value'], symbols=True)} / {format_value(row['bound'], symbols=True)}" in page
    )
    closest = f"closest {row['requirement']} {format_value(row['value'])} / {format_value(row['bound'])} {row['unit']}"
    assert f"K={worst['index']}  slack" in r.table() and closest in r.table()  # and the command's worst-runs lines


def test_a_notebook_shows_the_verdict_and_a_monte_carlos_failures():
    """``_repr_html_``: the verdict first; a Monte Carlo lists its failed runs (as the command does), not its first 50."""
    mc = rc.verify(HEADING_PID, MonteCarlo(30, seed=1))
    page = mc._repr_html_()
    assert f"heading_pid {'PASS' if mc.passed else 'FAIL'}</b>" in page
    failed = [x["scenario"] for x in mc.runs if not x["passed"]]
    assert failed and page.count("<tr><td>") == len(failed) and all(f"<td>{name}</td>" in page for name in failed)
    steps = rc.verify(DEPTH_LQR, "nominal", label="<b>mine</b>")._repr_html_()
    assert "&lt;b&gt;mine&lt;/b&gt;" in steps and "<b>mine</b>" not in steps  # user text escaped


def test_python_dash_m_is_the_command():
    """``python -m remus_control`` runs the ``remus-control`` command: its output, and its exit code on bad input."""
    import subprocess
    import sys

    ran = subprocess.run([sys.executable, "-m", "remus_control", "trim", "--speed", "1.5", "--json"], capture_output=True)
    assert ran.returncode == 0 and json.loads(ran.stdout)["x"]["u"] == pytest.approx(1.5)
    main_ran = subprocess.run(["remus-control", "trim", "--speed", "1.5", "--json"], capture_output=True)
    assert ran.stdout == main_ran.stdout
    bad = subprocess.run([sys.executable, "-m", "remus_control", "verify", "no_such.toml"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "remus-control: bad design (no_such.toml): no such design file"
    ]


def test_a_design_you_hold_is_verified_as_its_file_would_be(tmp_path):
    """A Design as its file is: the file's campaign, the same bytes. One changed in Python (``with_params``) flies
    with its own autopilot, on forked workers as in this process, and gives what a file of that design gives."""
    from remus_control.designs import load_design

    held = load_design(HEADING_PID)
    assert rc.verify(held, "envelope").to_json() == rc.verify(HEADING_PID, "envelope").to_json()

    changed = held.with_params({"heading.kp": 1.5})
    copy = tmp_path / "heading_pid.toml"  # the same design as a file
    copy.write_text((ROOT / "designs" / "heading_pid.toml").read_text().replace("kp = 2.04", "kp = 1.5"))
    campaign = MonteCarlo(10, seed=2)
    here, there = (rc.verify(changed, campaign, jobs=j) for j in (1, 2))
    assert here.to_json() == there.to_json()  # forked workers inherit the design and its autopilot
    assert here.to_dict()["design_changed_in_python"] is True
    filed = rc.verify(str(copy), campaign)
    assert "design_changed_in_python" not in filed.to_dict()
    assert [r["metrics"] for r in here.runs] == [r["metrics"] for r in filed.runs]
    assert here.margins == filed.margins
    shipped = rc.verify(HEADING_PID, campaign)
    assert [r["metrics"] for r in shipped.runs] != [r["metrics"] for r in here.runs]  # the gain did change the runs


def test_a_design_changed_in_python_flies_on_workers_that_inherit_nothing(tmp_path):
    """Its table goes to the workers: spawned processes (a ``concurrent.futures`` executor) and a Dask cluster's
    build it themselves and give the forked pool's bytes, with the record saying so."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from remus_control.designs import load_design

    changed = load_design(HEADING_PID).with_params({"heading.kp": 1.5})
    campaign = MonteCarlo(6, seed=4)
    forked = rc.verify(changed, campaign, jobs=2)
    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as spawned:
        assert rc.verify(changed, campaign, executor=spawned).to_json() == forked.to_json()
    assert forked.to_dict()["design_changed_in_python"] is True
    assert [r["metrics"] for r in forked.runs] != [r["metrics"] for r in rc.verify(HEADING_PID, campaign).runs]
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        on_dask = rc.verify(changed, campaign, executor="dask", scheduler=cluster.scheduler_address)
    assert on_dask.to_json() == forked.to_json()


def test_a_monte_carlo_run_replays_alone_to_its_figures():
    """``CampaignResult.replay_run(k)``: the run flown again alone (its trajectory), the figures the campaign recorded."""
    r = rc.verify(HEADING_PID, MonteCarlo(9, seed=5), jobs=2)
    flown = [k for k, x in enumerate(r.runs) if x["status"] != "INFEASIBLE"]
    for k in flown[-2:]:
        run = r.replay_run(k)
        assert repr(run.metrics) == repr(r.runs[k]["metrics"])  # bit for bit (repr: NaN figures too): a lane run is the run alone
        assert len(run.trajectory.t) > 1000
    with pytest.raises(ArgumentError):
        r.replay_run(9)
    with pytest.raises(ArgumentError):
        rc.verify(HEADING_PID, "nominal").replay_run(0)
