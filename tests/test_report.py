"""Design reports: sections, numbers equal to metrics.json, margins equal python-control's,
self-contained HTML, failures listed, atomic and deterministic output."""

import json
import math
import re
import shutil
import warnings
from html.parser import HTMLParser
from pathlib import Path

import control
import numpy as np
import pytest

from remus_control.cli import main
from remus_control.designs import load_design
from remus_control.fileio import MANIFEST
from remus_control.report import build_report

ROOT = Path(__file__).resolve().parents[1]
#: the tests share a module fixture (one report build): one worker runs them all, the build made once
pytestmark = pytest.mark.xdist_group("report-fixture")
SECTIONS = [
    "1. Design summary",
    "2. Plant",
    "3. Frequency domain",
    "4. Time domain",
    "5. Pole-zero map",
    "6. Requirements",
    "7. Speed envelope",
    "8. Every step size",
]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("reports")
    r = build_report(ROOT / "designs/depth_heading_lqr.toml", out)
    return r


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.links, self.scripts, self.tables, self._row, self._cell, self._in_req = [], [], [], [], None, None, False
        self.req_rows = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag in ("link", "iframe", "object", "embed"):
            self.links.append(a)
        if tag == "script":
            self.scripts.append(a)
        if tag == "table" and a.get("id") == "requirements-table":
            self._in_req = True
        if self._in_req and tag == "tr":
            self._row = []
        if self._in_req and tag in ("td", "th"):
            self._cell = ""

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data

    def handle_endtag(self, tag):
        if self._in_req and tag in ("td", "th") and self._row is not None:
            self._row.append(self._cell.strip())
            self._cell = None
        if self._in_req and tag == "tr":
            self.req_rows.append(self._row)
            self._row = None
        if tag == "table":
            self._in_req = False


def _parse(path):
    p = _Page()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    return p


def test_every_section_present(report):
    html = (report.path / "index.html").read_text()
    md = (report.path / "report.md").read_text()
    for s in SECTIONS:
        assert s in html and s in md, s
    for f in re.findall(r"\]\(([^)]+\.png)\)", md):
        assert (report.path / f).stat().st_size > 1000  # the Markdown's figures lie beside it


def test_html_is_self_contained(report):
    page = _parse(report.path / "index.html")
    assert not page.links and not page.scripts
    assert page.imgs and all(src.startswith("data:image/png;base64,") for src in page.imgs)
    text = (report.path / "index.html").read_text()
    assert "http://" not in text and "https://" not in text
    pngs = list(report.path.glob("*.png"))
    assert len(page.imgs) == len(pngs)  # every figure is embedded


def test_requirements_table_equals_metrics_json(report):
    m = json.loads((report.path / "metrics.json").read_text())
    page = _parse(report.path / "index.html")
    rows = [r for r in page.req_rows if r and r[0] != "requirement"]
    assert len(rows) == len(m["requirements"]) > 0
    for row, req in zip(rows, m["requirements"]):
        assert row[0] == req["requirement"]
        assert float(row[1]) == pytest.approx(req["bound"], rel=1e-5)
        assert float(row[2]) == pytest.approx(req["value"], rel=1e-5, abs=1e-12)
        assert row[4].startswith("default" if req["default"] else "design file")
        assert row[5] == ("PASS" if req["passed"] else "FAIL")


def test_metrics_json_provenance(report):
    m = json.loads((report.path / "metrics.json").read_text())
    assert set(m["versions"]) == {"remus_control", "numpy", "scipy", "control", "casadi"}
    assert m["versions"]["control"] == control.__version__
    d = load_design(ROOT / "designs/depth_heading_lqr.toml")
    assert m["design"]["file_sha256"] == d.digest
    assert m["vehicle"]["name"] == "prestero2001" and m["vehicle"]["parameters_sha256"] == d.vehicle().digest()


def test_margins_equal_python_control(report):
    """Build each loop transfer independently and ask python-control's stability_margins; the report must say the
    same. A depth + heading design's loops are broken one at a time on the full 12-state ZOH model with the other
    loop closed: here by frequency-response algebra on the 2 x 2 map from fin inputs to fin commands,
    ``L_i = -(M_ii + M_ij M_ji / (1 - M_jj))``, not by the interconnection the package uses."""
    from remus_control.linearize import linearize
    from remus_control.model import STATE_NAMES

    warnings.simplefilter("ignore")
    m = json.loads((report.path / "metrics.json").read_text())
    d = load_design(ROOT / "designs/depth_heading_lqr.toml")
    ap = d.build()
    h = d.sample_time
    full = linearize(d.vehicle(), ap.trim).sys
    fins = [list(full.input_labels).index(f) for f in ("delta_s", "delta_r")]
    P = control.c2d(control.ss(full.A, full.B[:, fins], full.C, full.D[:, fins]), h)
    K = ap.linear()
    cols = [list(K.input_labels).index(s) for s in STATE_NAMES]
    Ky = control.ss(K.A, K.B[:, cols], K.C, K.D[:, cols], h)
    w = np.logspace(-4, np.log10(np.pi / h * 0.999999), 4000)
    Pw = control.frequency_response(P, w).complex  # (12, 2, n)
    Kw = control.frequency_response(Ky, w).complex  # (2, 12, n)
    M = np.einsum("ikn,kjn->ijn", Kw, Pw)  # fin inputs -> fin commands
    for loop, i in (("depth", 0), ("heading", 1)):
        j = 1 - i
        L = -(M[i, i] + M[i, j] * M[j, i] / (1 - M[j, j]))
        gm, pm, _, _, _, _ = control.stability_margins(control.frd(L, w), returnall=True)
        gm_db = np.min(np.abs(20 * np.log10(np.asarray(gm)[np.asarray(gm) > 0])))
        pm_deg = np.min(np.abs((np.asarray(pm) + 180) % 360 - 180))
        f = m["frequency"][loop]
        assert f["gain_margin_db"] == pytest.approx(gm_db, rel=1e-3)
        assert f["phase_margin_deg"] == pytest.approx(pm_deg, rel=1e-3)
        # the balanced disk margin (skew 0): 1 / max |S - 1/2| (Seiler, Packard, Gahinet 2020)
        assert f["disk_margin"] == pytest.approx(1.0 / np.max(np.abs(1.0 / (1.0 + L) - 0.5)), rel=1e-3)


def test_rerun_gives_identical_metrics_json(report, tmp_path):
    again = build_report(ROOT / "designs/depth_heading_lqr.toml", tmp_path)
    assert (again.path / "metrics.json").read_bytes() == (report.path / "metrics.json").read_bytes()
    for png in report.path.glob("*.png"):
        assert (again.path / png.name).read_bytes() == png.read_bytes()


def test_failing_design_listed_no_half_written_folder(tmp_path, capsys):
    designs = tmp_path / "designs"
    designs.mkdir()
    shutil.copy(ROOT / "designs/heading_pid.toml", designs)
    text = (ROOT / "designs/depth_pid.toml").read_text()
    # no pitch-rate damping: the inner loop around the open-loop-unstable pitch is unstable
    bad, n = re.subn(r"\nkq_s = [0-9.]+", "\nkq_s = 0.0", text.replace('name = "depth_pid"', 'name = "unstable_pid"'))
    assert n == 1
    (designs / "unstable_pid.toml").write_text(bad)
    out = tmp_path / "reports"
    assert main(["report", str(designs), "--out", str(out)]) == 1
    index = (out / "index.html").read_text()
    assert "unstable_pid" in index and "FAILED" in index and "closed loop of the depth loop is unstable" in index
    assert (out / "heading_pid" / "index.html").exists()
    assert not (out / "unstable_pid").exists()
    # no temporary folders left; the one hidden entry is the manifest of what remus-control wrote there
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == [MANIFEST]
    assert "FAILED" in capsys.readouterr().out


def test_existing_report_survives_a_failed_rebuild(tmp_path, monkeypatch):
    """Atomic: a failure while writing leaves the previous report as it was."""
    from remus_control import report as rep

    r = build_report(ROOT / "designs/heading_pid.toml", tmp_path)
    before = (r.path / "metrics.json").read_bytes()

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rep.figures, "png_bytes", broken)
    open_before = rep.figures.open_figures()
    with pytest.raises(RuntimeError):
        build_report(ROOT / "designs/heading_pid.toml", tmp_path, rebuild=True)
    assert rep.figures.open_figures() == open_before  # the figures the failed build drew are closed, not leaked
    assert (r.path / "metrics.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST, "heading_pid"]
    assert math.isfinite(json.loads(before)["frequency"]["heading"]["gain_margin_db"])


def test_tracking_bandwidth_equals_an_independent_closed_loop(report):
    """z_ref -> z and psi_ref -> psi: the closed loop assembled by hand from the full 12-state ZOH plant and the
    autopilot's linear model (both loops closed, the other reference at zero), its -3 dB point found by root finding
    on |T(e^jwh)|."""
    from scipy.linalg import expm
    from scipy.optimize import brentq

    from remus_control.linearize import linearize

    m = json.loads((report.path / "metrics.json").read_text())
    d = load_design(ROOT / "designs/depth_heading_lqr.toml")
    ap = d.build()
    h = d.sample_time
    # a depth + heading design's loops are judged on the full 12-state model with both loops closed
    full = linearize(d.vehicle(), ap.trim).sys
    fins = [list(full.input_labels).index(f) for f in ("delta_s", "delta_r")]
    A, B = full.A, full.B[:, fins]
    n = A.shape[0]
    E = expm(np.block([[A, B], [np.zeros((2, n + 2))]]) * h)  # zero-order hold by the matrix exponential
    Ad, Bd = E[:n, :n], E[:n, n:]
    K = ap.linear()
    labels = list(K.input_labels)
    states = list(full.state_labels)
    cy = [labels.index(s) for s in states]
    for loop, ref, out in (("depth", "z_ref", "z"), ("heading", "psi_ref", "psi")):
        cr = labels.index(ref)
        Ak, Bk, Ck, Dk = K.A, K.B, K.C, K.D
        Acl = np.block([[Ad + Bd @ Dk[:, cy], Bd @ Ck], [Bk[:, cy], Ak]])
        Bcl = np.vstack([Bd @ Dk[:, cr : cr + 1], Bk[:, cr : cr + 1]])
        Ccl = np.zeros((1, Acl.shape[0]))
        Ccl[0, states.index(out)] = 1.0

        def gain(w, Acl=Acl, Bcl=Bcl, Ccl=Ccl):
            z = np.exp(1j * w * h)
            return abs((Ccl @ np.linalg.solve(z * np.eye(len(Acl)) - Acl, Bcl))[0, 0])

        dc = gain(1e-6)
        wb = brentq(lambda w, dc=dc: gain(w) - dc / np.sqrt(2), 1e-4, m["frequency"][loop]["tracking_bandwidth_rad_s"] * 1.5)
        # the report reads it on its frequency grid (2000 log-spaced points: a step of 0.5 %)
        assert m["frequency"][loop]["tracking_bandwidth_rad_s"] == pytest.approx(wb, rel=0.01)
        assert m["frequency"][loop]["input_T_bandwidth_rad_s"] > 2 * wb  # not the same figure at all


def test_small_step_stays_linear_and_the_large_step_departs_from_it(report):
    """Inside the linear region nonlinear and linear agree; on the large step the linear loop
    asks for far more fin than exists, which the report says instead of blaming the model."""
    m = json.loads((report.path / "metrics.json").read_text())
    for loop, e in m["time"].items():
        small, design = e["small_step"], e["design_step"]
        assert 0 < abs(small["step"]) <= abs(design["step"])
        assert small["max_difference_pct_of_step"] < 10, loop
        # the largest step asks the linear loop for more fin than exists (the design step may not: a
        # depth reference model smooths it), and the page says which
        assert e["large_step"]["linear_peak_fin_deg"] > small["fin_limit_deg"]
        assert small["linear_peak_fin_deg"] < small["fin_limit_deg"]
        # past the linear region the nonlinear loop departs from the linear one (a reference model can keep the design
        # step inside it: depth_heading_lqr's 45 deg turn, shaped to 10 deg/s, asks the linear loop for 5.5 deg of rudder)
        assert e["large_step"]["max_difference_pct_of_step"] > 5 * small["max_difference_pct_of_step"], loop
        if design["linear_peak_fin_deg"] > small["fin_limit_deg"]:
            assert design["max_difference_pct_of_step"] > 5 * small["max_difference_pct_of_step"], loop
    page = (report.path / "report.md").read_text()
    beyond = sum(e["design_step"]["linear_peak_fin_deg"] > e["small_step"]["fin_limit_deg"] for e in m["time"].values())
    assert page.count("On the design step the linear fin demand passes") == beyond
    assert page.count("On the design step the linear fin demand stays within") == len(m["time"]) - beyond


def test_envelope_and_steps_sections_agree_with_verify(report):
    """The report's envelope and every-step tables are what `verify` says for the same sets."""
    from remus_control.campaign import margin_rows
    from remus_control.executors import run_campaign
    from remus_control.scenarios import scenario_set

    m = json.loads((report.path / "metrics.json").read_text())
    path = ROOT / "designs/depth_heading_lqr.toml"
    d = load_design(path)
    runs = run_campaign(path, scenario_set(d, "steps"))
    assert [r["status"] for r in runs] == [r["status"] for r in m["verification"]["rows"]]
    env = run_campaign(path, scenario_set(d, "envelope"))
    margins = margin_rows(d, d.build(), d.envelope_speeds())
    failed_at = {r["speed"] for r in margins if r["status"] == "FAIL"}
    expect = ["FAIL" if s in failed_at and r["status"] == "PASS" else r["status"] for s, r in zip(d.envelope_speeds(), env)]
    assert [r["status"] for r in m["envelope"]] == expect  # the run's verdict, and FAIL where a margin fails there
    assert [r["speed_m_s"] for r in m["envelope"]] == d.envelope_speeds()
    assert m["summary"]["companion"].startswith("none needed")


def test_the_envelopes_dashed_line_is_the_bound_each_speed_was_judged_by(report):
    """Below the design speed a time bound is longer (the run is judged by it): the envelope's rows carry the bounds
    their runs were judged by, and its figure's dashed line follows them; an overshoot's legend names its other bound."""
    import matplotlib

    matplotlib.use("Agg")
    from remus_control.report import figures

    m = json.loads((report.path / "metrics.json").read_text())
    d = load_design(ROOT / "designs/depth_heading_lqr.toml")
    bound = d.requirements["depth_settling_time_s_max"]
    judged = {r["speed_m_s"]: r["bounds"]["depth_settling_time_s_max"] for r in m["envelope"] if r["status"] != "INFEASIBLE"}
    assert judged[1.25] == pytest.approx(bound * 1.5 / 1.25) and judged[2.0] == bound  # slower: longer; faster: the design's
    fig = figures.envelope(d.name, m["envelope"], d.requirements, d.speed)
    panel = next(ax for ax in fig.axes if ax.get_ylabel() == "depth settling time (s)")
    line = next(ln for ln in panel.get_lines() if ln.get_label().startswith("requirement"))
    assert dict(zip(line.get_xdata(), line.get_ydata())) == pytest.approx(judged)
    assert line.get_label() == f"requirement {bound:g} at 1.5 m/s,\nlonger when slower"
    over = next(ax for ax in fig.axes if ax.get_ylabel() == "depth overshoot (m)")
    assert [t.get_text() for t in over.get_legend().get_texts()] == ["requirement 0.05,\nor 10 %"]
    figures.plt.close(fig)


def test_single_loop_report_is_flown_with_its_companion(tmp_path):
    r = build_report(ROOT / "designs/depth_lqr.toml", tmp_path)
    m = r.metrics
    assert m["summary"]["companion"].startswith("hold_heading (lqr, heading)")
    assert m["off_axis"]["heading_excursion_deg"] < 5.0  # the heading is held, not circling
    defaults = {x["requirement"] for x in m["requirements"] if x["default"]}
    assert defaults == {"heading_excursion_deg_max", "roll_excursion_deg_max", "fin_limit_cycle_deg_max", "delay_margin_s_min"}
    html = (r.path / "index.html").read_text()
    assert "hold_heading" in html and 'id="envelope-table"' in html and 'id="steps-table"' in html


def test_gain_margin_label_says_which_way():
    """The LQR loops have an infinite upward margin: their margin is a gain reduction (the plant is
    open-loop unstable); a loop limited upward says increase."""
    from types import SimpleNamespace

    from remus_control.manoeuvre import design_margins
    from remus_control.report.figures import gain_margin_words

    d = load_design(ROOT / "designs/depth_lqr.toml")
    a = design_margins(d, d.build()).loops["depth"]
    assert math.isinf(a.upper_gain_margin_db)
    assert gain_margin_words(a) == f"GM = -{a.gain_margin_db:.1f} dB (gain reduction)"
    assert (
        gain_margin_words(SimpleNamespace(upper_gain_margin_db=4.0, lower_gain_margin_db=-9.0)) == "GM = +4.0 dB (gain increase)"
    )
    assert (
        gain_margin_words(SimpleNamespace(upper_gain_margin_db=8.0, lower_gain_margin_db=-6.0)) == "GM = -6.0 dB (gain reduction)"
    )


def test_histogram_range_keeps_the_bulk_readable():
    from remus_control.campaign_figures import robust_range

    rng = np.random.default_rng(0)
    vals = np.concatenate([rng.normal(20.0, 1.0, 500), [900.0, 1200.0]])  # two runs that never came back
    lo, hi, outside = robust_range(vals, 30.0)
    assert outside == 2
    assert lo < 17 and 30.0 < hi < 35  # the bound is on the axis; the outliers are not


def test_a_batch_built_by_two_workers_is_the_batch_built_by_one(tmp_path):
    """report --jobs 2 computes each report whole in one worker: every metrics.json and PNG is the same bytes
    as a one-worker build, and the comparison page lists the same designs."""
    designs = tmp_path / "designs"
    designs.mkdir()
    for name in ("heading_pid", "depth_pid"):
        shutil.copy(ROOT / f"designs/{name}.toml", designs / f"{name}.toml")
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["report", str(designs), "--out", str(one), "--jobs", "1"]) == 0
    assert main(["report", str(designs), "--out", str(two), "--jobs", "2"]) == 0
    # metrics.json and the figures (build.json lists the digests of the pages too, and they carry a time stamp)
    files = sorted(
        p.relative_to(one) for p in one.rglob("*") if (p.suffix == ".png" or p.name == "metrics.json") and p.parent != one
    )
    assert len(files) > 10
    for f in files:
        assert (two / f).read_bytes() == (one / f).read_bytes(), f
    rows = lambda p: re.findall(r'href="(\w+)/index\.html"', (p / "index.html").read_text())  # noqa: E731
    assert sorted(rows(one)) == sorted(rows(two)) == ["depth_pid", "heading_pid"]


def test_the_headline_passes_only_when_every_check_does(report):
    """A report's verdict is its three checks together; failing any one makes it FAIL, named with its detail."""
    import copy

    from remus_control.report.checks import report_verdict

    m = json.loads((report.path / "metrics.json").read_text())
    assert report_verdict(m) == (True, "PASS")  # depth_heading_lqr passes all three
    html, md = (report.path / "index.html").read_text(), (report.path / "report.md").read_text()
    assert re.search(r'<h1>depth_heading_lqr <span class="pass">PASS</span></h1>', html)
    assert md.splitlines()[0].endswith("— PASS")
    manoeuvre, steps, envelope = copy.deepcopy(m), copy.deepcopy(m), copy.deepcopy(m)
    manoeuvre["passed"], manoeuvre["requirements"][0]["passed"] = False, False
    steps["verification"]["passed"] -= 1
    envelope["envelope"][0]["status"] = "INFEASIBLE"
    n, runs, speed = len(m["requirements"]), m["verification"]["runs"], m["envelope"][0]["speed_m_s"]
    assert report_verdict(manoeuvre) == (False, f"FAIL: design manoeuvre {n - 1}/{n} requirements met")
    assert report_verdict(steps) == (False, f"FAIL: every step size {runs - 1}/{runs} runs pass")
    k = len(m["envelope"])
    assert report_verdict(envelope) == (False, f"FAIL: speed envelope {k - 1}/{k} speeds pass ({speed:g} m/s INFEASIBLE)")


def test_a_design_that_passes_its_manoeuvre_but_not_every_step_size_is_headlined_fail(tmp_path, monkeypatch):
    """The headline follows all three checks, not the design manoeuvre alone (which read PASS for depth_lqr,
    whose 0.5 m steps overshoot): one step-size run made to fail turns a passing report's headline to FAIL."""
    from remus_control.report import compute

    real = compute.compute_report

    def one_step_run_fails(design, jobs=1):
        result = real(design, jobs)
        result["metrics"]["verification"]["passed"] -= 1
        return result

    monkeypatch.setattr(compute, "compute_report", one_step_run_fails)
    r = build_report(ROOT / "designs/depth_heading_lqr.toml", tmp_path)
    assert r.metrics["passed"]  # the design manoeuvre still passes
    html, md = (r.path / "index.html").read_text(), (r.path / "report.md").read_text()
    assert re.search(r'<h1>depth_heading_lqr <span class="fail">FAIL</span></h1>', html)
    assert 'Design manoeuvre: <span class="pass">PASS</span>' in html
    runs = r.metrics["verification"]["runs"]
    assert md.splitlines()[0] == f"# depth\\_heading\\_lqr — FAIL: every step size {runs - 1}/{runs} runs pass"


def test_a_speed_that_never_settles_is_marked_across_the_axes_not_under_a_requirement_line():
    """An envelope speed with no point to draw says what it is at mid-height, with a red line at its speed."""
    from remus_control.report import figures

    rows = [
        {
            "speed_m_s": s,
            "status": "FAIL" if s == 1.25 else "PASS",
            "margins": {"gain_margin_db": 10.0, "phase_margin_deg": 45.0, "delay_margin_s": "inf" if s == 1.75 else 0.2},
            "metrics": {"depth_settling_time_s": "nan" if s == 1.25 else 19.0, "depth_overshoot_m": 0.01},
        }
        for s in (1.25, 1.5, 1.75)
    ]
    fig = figures.envelope("depth_x", rows, {"depth_settling_time_s_max": 40.0, "delay_margin_s_min": 0.1}, 1.5)
    marks = {t.get_text(): t for ax in fig.axes for t in ax.texts}
    assert set(marks) == {"never settles", "infinite"}
    for text, speed in (("never settles", 1.25), ("infinite", 1.75)):
        assert marks[text].xy == (speed, 0.5) and marks[text].get_rotation() == 90
        ax = marks[text].axes
        assert any(line.get_xdata()[0] == speed and line.get_linestyle() == ":" for line in ax.get_lines())
    figures.png_bytes(fig)
