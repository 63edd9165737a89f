"""Verification campaigns, Monte Carlo reproducibility, executors, tuning."""

import json
import math
import re
import shutil
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shipped import scenario_campaign, shares_campaigns

from remus_control.cli import main
from remus_control.designs import load_design
from remus_control.executors import run_campaign
from remus_control.scenarios import Scenario, sample_scenario, scenario_set

ROOT = Path(__file__).resolve().parents[1]
HEADING_LQR = str(ROOT / "designs/heading_lqr.toml")


def test_verify_exit_0_for_a_design_that_meets_its_requirements(capsys, tmp_path):
    out = tmp_path / "v.json"
    assert main(["verify", HEADING_LQR, "--scenarios", "steps", "--json", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    # the JSON matches the printed table: one line per scenario with the same verdict
    lines = [ln for ln in printed.splitlines() if re.match(r"\s+(PASS|FAIL)\s{2}", ln) and "linear margin" not in ln]
    assert len(lines) == len(data["results"]) == len(scenario_set(load_design(HEADING_LQR), "steps"))
    for ln, r in zip(lines, data["results"]):
        assert ln.split()[0] == ("PASS" if r["passed"] else "FAIL")
        assert r["scenario"] in ln
    margin_lines = [ln for ln in printed.splitlines() if "linear margin" in ln]
    # GM and PM from the file, and the delay margin every design gets: at least one sample time
    assert len(margin_lines) == len(data["margins"]) == 3
    assert {r["metric"] for r in data["margins"]} == {"gain_margin_db", "phase_margin_deg", "delay_margin_s"}
    assert f"{data['summary']['passed']}/{data['summary']['runs']} runs passed" in printed


def test_verify_exit_1_for_a_detuned_copy(tmp_path, capsys):
    text = Path(HEADING_LQR).read_text().replace("R = 3.0", "R = 3000.0")
    p = tmp_path / "detuned.toml"
    p.write_text(text)
    assert main(["verify", str(p), "--scenarios", "nominal", "--quiet"]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_verify_exit_2_for_a_malformed_file(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(Path(HEADING_LQR).read_text().replace("sample_time = 0.1", "sample_time = -1"))
    assert main(["verify", str(p)]) == 2
    err = capsys.readouterr().err
    assert "sample_time" in err and "Traceback" not in err


def _mc(n, seed, jobs=1, executor="process", scheduler=None, **kw):
    d = load_design(HEADING_LQR)
    return run_campaign(
        HEADING_LQR, [sample_scenario(d, seed, k) for k in range(n)], jobs=jobs, executor=executor, scheduler=scheduler, **kw
    )


def _key(results):
    return json.dumps([(r["scenario"], r["passed"], r["error"], r["metrics"]) for r in results], sort_keys=True)


def test_monte_carlo_same_seed_same_results_and_jobs_agree():
    a = _mc(6, seed=3, jobs=1)
    b = _mc(6, seed=3, jobs=2)
    assert _key(a) == _key(b)  # bit for bit: the same floats, whatever the number of workers
    c = _mc(6, seed=4, jobs=1)
    assert _key(c) != _key(a)


def test_campaign_results_stream_without_flying_ahead(monkeypatch):
    """iter_campaign yields runs as they finish: taking 3 results of a 100,000-run campaign flies one chunk,
    not the campaign (what keeps a million-run campaign's memory flat)."""
    import remus_control.campaign as campaign
    import remus_control.executors as ex
    from remus_control.scenarios import MonteCarlo

    flown = []
    real = campaign.fly_flight

    def counted(d, ap, sc):
        flown.append(1)
        return (yield from real(d, ap, sc))

    monkeypatch.setattr(campaign, "fly_flight", counted)
    it = ex.iter_campaign(HEADING_LQR, MonteCarlo(100_000, 0), jobs=1)
    first = [next(it) for _ in range(3)]
    it.close()
    assert len(first) == 3 and all("passed" in r for r in first)
    assert 3 <= len(flown) <= 64  # one chunk at most


def test_a_campaign_of_one_chunk_flies_in_this_process(monkeypatch):
    """Workers beyond the campaign's chunks would only be forked to idle: a run or two flies here."""
    import remus_control.executors as ex

    def no_pool(workers):
        raise AssertionError(f"a pool of {workers} was made for one chunk")

    monkeypatch.setattr(ex, "process_pool", no_pool)
    d = load_design(HEADING_LQR)
    (only,) = run_campaign(HEADING_LQR, [sample_scenario(d, 5, 0)], jobs=4)
    assert only == _mc(1, seed=5)[0]
    with pytest.raises(AssertionError, match="a pool of 2"):
        _mc(4, seed=5, jobs=4, chunk=2)  # two chunks: two workers, no more


def test_verify_campaigns_default_to_one_worker_per_core_and_the_worst_case_to_one(monkeypatch, tmp_path):
    """The command line's default: a campaign's results are the same with any number of workers, so it uses the
    cores; the worst-case search's are not (its updating depends on it), so it keeps one unless asked."""
    import remus_control.executors as ex
    import remus_control.verification as verification
    import remus_control.worst_case as wc

    asked = []
    real = ex.iter_campaign
    monkeypatch.setattr(ex, "available_cores", lambda: 3)
    monkeypatch.setattr(verification, "iter_campaign", lambda *a, **kw: asked.append(kw["jobs"]) or real(*a, **{**kw, "jobs": 1}))
    assert main(["verify", HEADING_LQR, "--scenarios", "nominal", "--quiet"]) == 0
    assert main(["verify", HEADING_LQR, "--scenarios", "nominal", "--quiet", "--jobs", "2"]) == 0
    assert asked == [3, 2]

    searched = []

    def search(*a, **kw):  # the jobs it was asked for; then stop, as a Ctrl-C would (exit 130)
        searched.append(kw["jobs"])
        raise KeyboardInterrupt

    monkeypatch.setattr(wc, "worst_case", search)
    for extra in ([], ["--jobs", "2"]):
        assert main(["verify", HEADING_LQR, "--worst-case", "--quiet", *extra]) == 130
    assert searched == [1, 2]


def test_verify_computes_the_margins_while_the_campaign_flies(monkeypatch):
    """The linear margins are computed once the first chunk is under way, not after the last run: with workers
    they overlap the flights (the results and the table are unchanged, other tests hold those)."""
    import remus_control.campaign as campaign
    import remus_control.executors as ex
    import remus_control.verification as verification

    flown, seen = [], []
    real_fly, real_margins = campaign.fly_flight, campaign.margin_rows

    def counted(d, ap, sc):
        flown.append(1)
        return (yield from real_fly(d, ap, sc))

    def margins(*a, **kw):
        seen.append(len(flown))
        return real_margins(*a, **kw)

    monkeypatch.setattr(ex, "available_cores", lambda: 1)  # in this process, so the flights are counted here
    monkeypatch.setattr(campaign, "fly_flight", counted)
    monkeypatch.setattr(verification, "margin_rows", margins)
    assert main(["verify", HEADING_LQR, "--scenarios", "steps", "--quiet"]) == 0
    total = len(scenario_set(load_design(HEADING_LQR), "steps"))
    assert len(flown) == total and len(seen) == 1 and 0 < seen[0] < total, (seen, total)


def test_a_reports_costly_flights_go_to_workers_with_the_same_results(monkeypatch):
    """fly_many_across: an autopilot with a QP in its step flies on forked workers, bit for bit what it flies here;
    one without a solver (its runs in SIMD lanes, cheap) stays in this process."""
    import remus_control.executors as ex
    from remus_control.campaign import fly_many

    mpc = load_design(ROOT / "designs/depth_mpc.toml")
    ap = ex.flown_autopilot(mpc)
    scenarios = scenario_set(mpc, "steps")[:5]
    made = []
    real_pool = ex.process_pool
    monkeypatch.setattr(ex, "process_pool", lambda workers: made.append(workers) or real_pool(workers))
    across = ex.fly_many_across(mpc, ap, scenarios, jobs=2)
    assert made == [2]
    assert _key(across) == _key(fly_many(mpc, ap, scenarios))

    lqr = load_design(HEADING_LQR)
    lqr_ap = ex.flown_autopilot(lqr)
    lqr_runs = scenario_set(lqr, "steps")[:5]
    assert _key(ex.fly_many_across(lqr, lqr_ap, lqr_runs, jobs=2)) == _key(fly_many(lqr, lqr_ap, lqr_runs))
    assert made == [2]  # no pool for the lanes' cheap runs


def test_sample_is_reproducible_and_covers_the_uncertainty_box():
    """Monte Carlo draws fill the design's [uncertainty] box, which contains the nominal point,
    and every run carries its draws."""
    d = load_design(HEADING_LQR)
    s1, s2 = sample_scenario(d, 7, 5), sample_scenario(d, 7, 5)
    assert s1 == s2 and s1 != sample_scenario(d, 7, 6)
    draws = [sample_scenario(d, 0, k) for k in range(300)]
    speeds = [s.speed for s in draws]
    lo, hi = d.uncertainty["speed_m_s"]
    assert (lo, hi) == (1.25, 1.75)  # the design's envelope: trim speed +- 0.25 m/s
    assert lo <= min(speeds) < lo + 0.05 and hi - 0.05 < max(speeds) <= hi
    net = [dict(s.overrides)["B"] - d.vehicle().W for s in draws]
    assert 5.0 <= min(net) < 5.3 and 8.7 < max(net) <= 9.0  # around the nominal 7 N, which the old 0-6.67 N missed
    factors = [f for s in draws for _, f in s.scales]
    assert 0.8 <= min(factors) < 0.81 and 1.19 < max(factors) <= 1.2
    delays = [s.delay for s in draws]
    assert 0.0 <= min(delays) and max(delays) <= d.sample_time + 1e-12
    assert all(abs(x / d.plant_dt - round(x / d.plant_dt)) < 1e-9 for x in delays)
    assert set(dict(draws[0].draws)) >= {"speed_m_s", "net_buoyancy_N", "coefficients_M_pct", "computation_delay_s"}
    assert dict(draws[0].draws)["speed_m_s"] == draws[0].speed
    narrow = d.with_uncertainty({"speed_m_s": [1.5, 1.6]})
    assert all(1.5 <= sample_scenario(narrow, 0, k).speed <= 1.6 for k in range(50))


def test_replay_flies_the_same_run(tmp_path, capsys):
    res = _mc(3, seed=5)
    k = 2
    assert main(
        [
            "verify",
            HEADING_LQR,
            "--replay",
            str(k),
            "--seed",
            "5",
            "--json",
            str(tmp_path / "r.json"),
            "--quiet",
            "--out",
            str(tmp_path),
        ]
    ) in (0, 1)
    replay = json.loads((tmp_path / "r.json").read_text())["results"][0]
    assert replay["scenario"] == res[k]["scenario"]
    assert replay["metrics"]["heading_error_deg"] == pytest.approx(res[k]["metrics"]["heading_error_deg"], rel=1e-12)
    assert (tmp_path / f"heading_lqr_run{k}.csv").exists()


def test_dask_local_cluster_equals_process_pool():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        dask_res = _mc(4, seed=11, executor="dask", scheduler=cluster.scheduler_address)
    pool_res = _mc(4, seed=11, jobs=2, chunk=2)  # two chunks: the pool's two workers (one chunk flies in process)
    assert _key(dask_res) == _key(pool_res)


def test_dask_workers_with_threads_give_the_same_runs_and_say_to_start_them_with_one():
    """A worker process flies one chunk at a time: two threads a worker give the process pool's runs, and a warning
    names the fix (a worker with three threads crashed and was restarted before the lock)."""
    distributed = pytest.importorskip("dask.distributed")
    from remus_control.errors import ThreadedWorkersWarning

    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=":0") as cluster:
        with pytest.warns(ThreadedWorkersWarning, match="threads_per_worker=1"):
            dask_res = _mc(8, seed=11, executor="dask", scheduler=cluster.scheduler_address, chunk=2)
    assert _key(dask_res) == _key(_mc(8, seed=11))


def test_a_thread_pool_flies_the_campaign_one_chunk_at_a_time():
    """``iter_campaign`` takes any ``concurrent.futures`` executor: threads share casadi's solvers and the compiled
    loops' work arrays, so a process flies one chunk at a time (before, four threads crashed the process in the
    trim's Newton method) and gives the bytes of one process."""
    from concurrent.futures import ThreadPoolExecutor

    from remus_control.scenarios import MonteCarlo

    alone = run_campaign(HEADING_LQR, MonteCarlo(32, 3))
    with ThreadPoolExecutor(4) as threads:
        assert _key(run_campaign(HEADING_LQR, MonteCarlo(32, 3), executor=threads, chunk=4)) == _key(alone)


def test_c_generation_never_moves_the_process(monkeypatch, tmp_path):
    """casadi's code generator writes under a prefix: a ``chdir`` would move every thread (and a crash once left
    ``remus_loop.c`` in the caller's folder)."""
    import casadi as ca

    from remus_control import codegen

    def refuse(where):
        raise AssertionError(f"chdir({where!r})")

    monkeypatch.chdir(tmp_path)  # first: the patch below is undone before it, at the end
    monkeypatch.setattr(codegen.os, "chdir", refuse)
    x = ca.SX.sym("x", 2)
    source = codegen.generate_c([ca.Function("remus_probe", [x], [ca.sin(x) * x])])
    assert "remus_probe" in source and list(tmp_path.iterdir()) == []


def test_a_campaign_that_judged_nothing_does_not_pass(capsys):
    """Below the envelope every step and both margin speeds have no admissible trim: nothing was judged, so
    nothing was verified, and the command exits 1 (it passed, vacuously, before)."""
    assert main(["verify", HEADING_LQR, "--scenarios", "steps", "--speeds", "0.1:0.2:0.1"]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert "no run judged, nothing verified" in last and "margins FAIL (none checked: no admissible trim)" in last
    from remus_control.campaign import CampaignResult

    d = load_design(HEADING_LQR)
    infeasible = {"status": "INFEASIBLE", "passed": False, "scenario": "x", "error": "no trim", "metrics": {}, "rows": []}
    assert not CampaignResult(d, "two infeasible", [infeasible, infeasible]).passed
    assert CampaignResult(d, "strict", [infeasible], strict=True).summary()["pass_rate"] == 0.0
    flown = run_campaign(HEADING_LQR, [Scenario("nominal")])
    assert CampaignResult(d, "one flown", [*flown, infeasible]).passed  # an infeasible run beside a judged one: not judged


def test_diverging_scenario_is_reported_and_campaign_continues():
    d = load_design(HEADING_LQR)
    absurd = Scenario("absurd Muw x40", "coefficients", scales=(("Muw", 40.0),))
    results = run_campaign(HEADING_LQR, [absurd, Scenario("nominal")])
    assert not results[0]["passed"] and results[0]["error"]
    assert "diverged" in results[0]["error"] or "trim" in results[0]["error"]
    assert results[1]["passed"]
    assert d.name == "heading_lqr"


def test_monte_carlo_cli_summary_and_histograms(tmp_path, capsys):
    assert main(
        [
            "verify",
            HEADING_LQR,
            "--monte-carlo",
            "8",
            "--seed",
            "2",
            "--jobs",
            "2",
            "--out",
            str(tmp_path),
            "--json",
            str(tmp_path / "mc.json"),
            "--quiet",
        ]
    ) in (0, 1)
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "mc.json").read_text())
    s = data["summary"]
    assert s["runs"] == 8 and 0 <= s["pass_rate_ci95"][0] <= s["pass_rate"] <= s["pass_rate_ci95"][1] <= 1
    assert "95 % CI" in out and "--replay K" in out
    assert (tmp_path / "heading_lqr_histograms.png").stat().st_size > 5000
    page = (tmp_path / "heading_lqr_verify.html").read_text()
    assert "data:image/png;base64," in page and "Worst runs" in page and "http" not in page


def test_tune_improves_a_poor_design_and_it_passes_verify(tmp_path, capsys):
    poor = tmp_path / "heading_pid_poor.toml"
    shutil.copy(ROOT / "tests/data/heading_pid_poor.toml", poor)
    assert main(["verify", str(poor), "--scenarios", "nominal", "--quiet"]) == 1  # poor indeed
    out = tmp_path / "tuned.toml"
    assert main(["tune", str(poor), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    m = re.search(r"objective (\S+) -> (\S+)", printed)
    before = math.inf if m.group(1) in ("never", "inf") else float(m.group(1))
    assert float(m.group(2)) < before
    assert out.read_text().startswith("# Tuned by `remus-control tune`")
    assert main(["verify", str(out), "--scenarios", "steps", "--quiet"]) == 0
    # never overwrites silently
    assert main(["tune", str(poor), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


def test_tune_on_workers_finds_what_it_finds_alone(tmp_path):
    """A candidate's campaign of at least ``POOLED_RUNS`` runs flies on worker processes, its margins computed here
    meanwhile (``verify``): the search, its figures and its verdict are those of one process."""
    from remus_control.tune import POOLED_RUNS, tune

    poor = tmp_path / "poor.toml"
    shutil.copy(ROOT / "tests/data/heading_pid_poor.toml", poor)
    kw = {"max_evaluations": 5, "monte_carlo": POOLED_RUNS, "confirm": 2, "refine": 2, "force": True}
    alone, pooled = (tune(poor, tmp_path / f"j{j}.toml", jobs=j, **kw) for j in (1, 2))
    for field in ("values", "before", "after", "passed", "binding", "start_failed", "nonlinear_evaluations"):
        assert repr(getattr(pooled, field)) == repr(getattr(alone, field)), field


def test_tune_says_which_requirement_binds(tmp_path, capsys):
    text = (ROOT / "tests/data/heading_pid_poor.toml").read_text()
    text = text.replace("heading_settling_time_s_max = 30.0", "heading_settling_time_s_max = 0.5")
    p = tmp_path / "impossible.toml"
    p.write_text(text.replace("max_evaluations = 40", "max_evaluations = 12"))
    assert main(["tune", str(p), "--out", str(tmp_path / "x.toml")]) == 1
    assert "binding: heading_settling_time_s_max" in capsys.readouterr().out


def _readme_verdicts() -> dict:
    text = (ROOT / "README.md").read_text()
    table = text.split("<!-- verdicts:start -->")[1].split("<!-- verdicts:end -->")[0]
    rows = [ln.split("|")[1:-1] for ln in table.strip().splitlines()[2:]]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}


def test_readme_verdict_table_lists_every_shipped_design():
    assert sorted(_readme_verdicts()) == sorted(p.stem for p in (ROOT / "designs").glob("*.toml"))


@shares_campaigns
@pytest.mark.parametrize("name", [p.stem for p in sorted((ROOT / "designs").glob("*.toml"))])
def test_shipped_design_verdicts_are_the_readme_table(name, monkeypatch):
    """The README's steps, default and envelope verdicts of each shipped design are what the code gives now."""
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import verdicts

    steps, default, envelope = (scenario_campaign(name, s) for s in ("steps", "default", "envelope"))
    readme = _readme_verdicts()[name]
    assert [verdicts.cell(steps), verdicts.cell(default), verdicts.cell(envelope), verdicts.binding(default)] == readme[:4]


def test_tune_honours_its_budget_rounds_and_says_the_start_fails(tmp_path, capsys):
    poor = tmp_path / "heading_pid_poor.toml"
    shutil.copy(ROOT / "tests/data/heading_pid_poor.toml", poor)
    out = tmp_path / "tuned.toml"
    assert main(["tune", str(poor), "--out", str(out), "--max-evaluations", "21"]) in (0, 1)
    printed = capsys.readouterr().out
    n_linear = int(re.search(r"(\d+) linear and", printed).group(1))
    assert 0 < n_linear <= 21
    assert "the starting design fails its requirements there: " in printed
    if out.exists():
        d = load_design(out)
        for key in d.tune["free"]:
            v = d.param(key)
            assert float(f"{v:.4g}") == v, (key, v)  # written to 4 significant digits


def test_tune_never_writes_a_design_no_better_than_the_start(tmp_path, capsys):
    """A start that meets everything, with ranges too narrow to change it after rounding: nothing is written."""
    tuned = tmp_path / "start.toml"
    text = (ROOT / "tests/data/heading_pid_poor.toml").read_text()
    head = text.split("[heading]")[0]
    rest = text.split("[heading]")[1].split("[manoeuvre]")[1].split("[tune]")[0]
    tuned.write_text(
        head
        + "[heading]\nkp = 1.394\nki_per_s = 0.004977\nkr_s = 2.095\nerror_max_deg = 90.0\n\n[manoeuvre]"
        + rest
        + '[tune]\nobjective = "settling_time"\nmax_evaluations = 10\n'
        + 'free = { "heading.kp" = [1.394, 1.39401], "heading.kr_s" = [2.095, 2.09501] }\n'
    )
    out = tmp_path / "x.toml"
    assert main(["tune", str(tuned), "--out", str(out), "--scenarios", "nominal"]) == 0
    printed = capsys.readouterr().out
    assert "no candidate beat its objective" in printed and "nothing written" in printed
    assert not out.exists()


def test_each_run_reports_the_fin_its_trim_leaves_and_a_misalignment_takes_it_away():
    """``trim_fin_reserve_deg`` is limit - |trim fin - misalignment| of the run's own plant, the smaller over both fins:
    computed here from ``trim`` alone, and a stern plane misaligned by a degree toward its trim's side takes exactly
    that degree away (the nominal stern plane trims nose up, so -1 deg of offset asks the servo for 1 deg more)."""
    from remus_control.campaign import fly
    from remus_control.manoeuvre import RESERVE_METRIC
    from remus_control.model import INPUT_INDEX
    from remus_control.trim import trim

    d = load_design(ROOT / "designs/depth_heading_lqr.toml")
    ap = d.build_flown()
    start = trim(d.vehicle(), d.speed, depth=ap.trim.x[8])
    limit = math.radians(d.actuator["fin_limit_deg"])
    ds, dr = (start.u[INPUT_INDEX[f]] for f in ("delta_s", "delta_r"))
    expected = math.degrees(min(limit - abs(ds), limit - abs(dr)))
    nominal = fly(d, ap, Scenario("nominal"))["metrics"][RESERVE_METRIC]
    assert nominal == pytest.approx(expected, abs=1e-9) and 3.0 < nominal < 6.0  # about 4.5 deg at 1.5 m/s
    side = math.copysign(1.0, ds)
    offset = fly(d, ap, Scenario("misaligned", fin_offset=(-side * math.radians(1.0), 0.0)))["metrics"][RESERVE_METRIC]
    assert offset == pytest.approx(nominal - 1.0, abs=1e-9)


def test_monte_carlo_summary_counts_failures_by_the_fin_left_at_trim(tmp_path):
    """The bins count judged runs and their failures; INFEASIBLE and ERROR runs are not in them; the table and the
    campaign page say it."""
    from remus_control.campaign import CampaignResult

    def run(status, reserve=None):
        metrics = {} if reserve is None else {"trim_fin_reserve_deg": reserve, "fin_angle_deg": 13.6}
        rows = (
            []
            if status != "FAIL"
            else [{"requirement": "depth_error_m_max", "passed": False, "margin": -1.0, "value": 0.1, "bound": 0.05, "unit": "m"}]
        )
        return {
            "scenario": "mc",
            "group": "mc",
            "index": 0,
            "status": status,
            "error": "",
            "metrics": metrics,
            "rows": rows,
            "passed": status == "PASS",
            "draws": {},
        }

    runs = [
        run("FAIL", 0.3),
        run("FAIL", 0.9),
        run("PASS", 0.5),
        run("FAIL", 1.5),
        run("PASS", 1.99),
        run("PASS", 4.5),
        run("FAIL", 2.0),
        run("INFEASIBLE"),
        run("ERROR"),
    ]
    r = CampaignResult(design=load_design(HEADING_LQR), label="mc", runs=runs, monte_carlo=True)
    bins = r.summary()["fin_reserve_bins"]
    assert bins == {"< 1": {"runs": 3, "failed": 2}, "1-2": {"runs": 2, "failed": 1}, ">= 2": {"runs": 2, "failed": 1}}
    assert "< 1 deg 2 of 3, 1-2 deg 1 of 2, >= 2 deg 1 of 2" in r.table()
    from remus_control.fileio import OutputFolder
    from remus_control.report.campaign_page import campaign_page

    page = campaign_page(r, OutputFolder(tmp_path), None).read_text()
    assert "fin authority their trim left" in page and "&lt; 1 deg: 2 of 3; 1-2 deg: 1 of 2; &gt;= 2 deg: 1 of 2." in page


def test_a_campaigns_margins_are_read_from_the_autopilot_its_runs_flew(tmp_path):
    """``flown_autopilot`` is the one build a campaign's runs in this process flew (no second synthesis), still
    after its file is edited; a design read before an edit and never built is refused in one line rather than
    analysed as the edited file's design."""
    from remus_control.errors import DesignError
    from remus_control.executors import flown_autopilot

    path = tmp_path / "heading_lqr.toml"
    shutil.copy(HEADING_LQR, path)
    d = load_design(path)
    run_campaign(path, scenario_set(d, "nominal"), jobs=1)
    ap = flown_autopilot(d)
    assert flown_autopilot(load_design(path)) is ap
    assert ap.companion_of == "heading"  # as it flies: with the companion holding depth
    path.write_text(path.read_text() + "\n# edited after the campaign\n")
    assert flown_autopilot(d) is ap  # the runs flew this one
    other = tmp_path / "other.toml"
    shutil.copy(HEADING_LQR, other)
    unbuilt = load_design(other)
    other.write_text(other.read_text().replace("[heading]", "# edited\n[heading]", 1))
    with pytest.raises(DesignError, match="changed during the campaign"):
        flown_autopilot(unbuilt)


def test_a_run_that_never_settles_says_so_in_the_table():
    """A NaN settling time (in process, or read back from JSON as "nan") reads 'never settles', not 'settle never s'."""
    from remus_control.campaign import CampaignResult

    def run(settle):
        metrics = {"depth_settling_time_s": settle, "depth_overshoot_pct": 12.0, "depth_overshoot_m": 0.6, "depth_error_m": 0.5}
        metrics["fin_angle_deg"] = 13.6
        row = {"requirement": "depth_settling_time_s_max", "passed": False, "margin": -math.inf}
        return {"scenario": "mc", "group": "mc", "index": 0, "status": "FAIL", "error": "", "metrics": metrics,
                "rows": [row], "passed": False, "draws": {}}  # fmt: skip

    r = CampaignResult(
        design=load_design(ROOT / "designs/depth_lqr.toml"), label="mc", runs=[run(math.nan), run("nan"), run(55.4)]
    )
    lines = [ln for ln in r.table().splitlines() if ln.startswith("  FAIL")]
    assert ["depth: never settles, overshoot 12 %" in ln for ln in lines] == [True, True, False]
    assert "depth: settle 55.4 s, overshoot 12 %" in lines[2] and not any("settle never" in ln for ln in lines)


def test_histogram_axes_name_each_figure_with_its_unit():
    """The campaign page's axes read 'depth settling time (s)', with the unit the requirement table gives the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from remus_control.campaign_figures import KEY_FIGURES, axis_label, histograms
    from remus_control.requirements import REQUIREMENTS

    for key in KEY_FIGURES:
        label = axis_label(key)
        assert label.endswith(")") and "_" not in label, label
        if f"{key}_max" in REQUIREMENTS:
            assert label.endswith(f" ({REQUIREMENTS[f'{key}_max'][2]})"), label
    assert axis_label("depth_settling_time_2pct_s") == "depth settling time to 2 % (s)"
    assert axis_label("fin_rate_deg_s") == "fin rate (deg/s)"
    runs = [{"metrics": {"depth_settling_time_s": 20.0 + k, "depth_overshoot_pct": 2.0 * k}} for k in range(5)]
    fig = histograms(load_design(ROOT / "designs/depth_lqr.toml"), runs)
    shown = [ax.get_xlabel() for ax in fig.axes if ax.get_visible()]
    plt.close(fig)
    assert shown == ["depth settling time (s)", "depth overshoot (%)"]


def test_a_pools_last_chunks_shrink_and_the_runs_are_the_same(monkeypatch):
    """On workers the chunks shrink as the campaign ends, so the workers finish together (``bench_monte_carlo.py
    --tail``: depth_heading_mpc's 120 runs left a worker idle 0.45 s at the end, 0.15 s since; depth_lqr's 1000 runs
    0.19 and 0.02 s); the runs are those flown in one process."""
    from remus_control.executors import chunk_bounds
    from remus_control.scenarios import MonteCarlo

    assert [b - a for a, b in chunk_bounds(40, 8, 2, 4)] == [8, 8, 8, 4, 4, 4, 4]
    assert [b - a for a, b in chunk_bounds(40, 8, 1, 4)] == [8] * 5  # in one process: whole lane-width chunks
    import remus_control.executors as ex

    real, sizes = ex._tasks, {}

    def recorded(path, digest, source, bounds, table):  # the chunks the campaign submits, by its number of workers
        bounds = list(bounds)
        sizes[len(sizes)] = [b - a for a, b in bounds]
        return real(path, digest, source, bounds, table)

    monkeypatch.setattr(ex, "_tasks", recorded)
    here, there = (run_campaign(HEADING_LQR, MonteCarlo(40, 1), jobs=j) for j in (1, 2))
    assert sizes == {0: [12, 12, 12, 4], 1: [8, 8, 8, 4, 4, 4, 4]}
    assert _key(here) == _key(there)


@settings(max_examples=300, deadline=None)
@given(n=st.integers(0, 5000), size=st.integers(1, 64), workers=st.integers(1, 8), step=st.sampled_from([1, 2, 4, 8]))
def test_chunk_bounds_cover_every_run_once(n, size, workers, step):
    from remus_control.executors import chunk_bounds

    bounds = list(chunk_bounds(n, size, workers, step))
    assert [a for a, _ in bounds] == [0, *(b for _, b in bounds[:-1])][: len(bounds)] and (bounds[-1][1] if bounds else 0) == n
    sizes = [b - a for a, b in bounds]
    assert all(0 < k <= max(size, step) for k in sizes)
    if workers > 1:  # no chunk is more than the runs left over twice the workers, in whole steps
        for a, b in bounds:
            assert b - a <= max(step, math.ceil(math.ceil((n - a) / (2 * workers)) / step) * step)
    else:
        assert all(k == size for k in sizes[:-1])
