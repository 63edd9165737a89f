"""The figures docs/designs.md (the account behind the README's verdict table) and designs/README.md quote.

Run: python scripts/readme_figures.py    (about thirteen minutes on two cores)

Each line is what the code gives now: the 0.5 m step with and without the depth reference
model, the Kalman filter's effect on the fins (docs/sensors.md),
the 1.25 m/s dive with and without the dive thrust, the unadjusted coefficients' turn with and
without the heading reference model,
the heading held through 10 m depth changes with the sensors' noise on and off, the
margins of the scheduled designs at every scheduled speed and midpoint (and at the default
fin-weight exponent), what the LQR's Monte Carlo runs fail on (and where in the uncertainty box
the LQR's, PID's and MPC's 1000 runs fail), and the nonlinear and linear
MPCs with and without what made them offset-free (docs/nmpc.md).
"""

import remus_control  # noqa: F401  before numpy: one BLAS kernel on every machine (remus_control/reproducibility.py)

# isort: split
import collections
import math
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from remus_control.campaign import fly, fly_run, margin_rows, reserve_bins
from remus_control.designs import load_design
from remus_control.errors import RemusControlError
from remus_control.executors import run_campaign
from remus_control.linearize import decouple_loop, linearize
from remus_control.manoeuvre import RESERVE_METRIC, design_margins
from remus_control.model import STATE_INDEX
from remus_control.reproducibility import one_blas_thread
from remus_control.scenarios import MonteCarlo, Scenario, at_speeds, scenario_set
from remus_control.trim import trim

ROOT = Path(__file__).resolve().parents[1]
TMP = Path(tempfile.mkdtemp())


def variant(name: str, edit) -> Path:
    """The shipped design file with ``edit(text)`` applied, under another name."""
    text = (ROOT / "designs" / f"{name}.toml").read_text()
    path = TMP / f"{name}_variant.toml"
    path.write_text(edit(text).replace(f'name = "{name}"', f'name = "{name}_variant"'))
    return path


def without_reference(text: str) -> str:
    return re.sub(r"\[reference\]\n(?:[^\[\n][^\n]*\n)*", "", text)


def half_metre_step() -> None:
    sc = Scenario("depth step +0.5 m", "steps", depth_step=0.5, heading_step=0.0)
    for label, path in (
        ("with its reference model", ROOT / "designs/depth_heading_lqr.toml"),
        ("without", variant("depth_heading_lqr", without_reference)),
    ):
        d = load_design(path)
        m = fly(d, d.build_flown(), sc)["metrics"]
        print(
            f"depth_heading_lqr 0.5 m step, {label}: overshoot {m['depth_overshoot_pct']:.1f} % ({m['depth_overshoot_m']:.3f} m)"
        )


def held_heading() -> None:
    cases = [
        ("depth_heading_lqr", None, (-10.0,)),
        ("depth_heading_lqr", 0.3, (-10.0,)),
        ("depth_heading_mpc", None, (-10.0,)),
        ("depth_heading_nmpc", None, (10.0, -10.0)),
    ]
    for name, omega, steps in cases:
        path = ROOT / "designs" / f"{name}.toml"
        if omega is not None:
            path = variant(
                name, lambda t, w=omega: re.sub(r"^depth_bandwidth_rad_s = .*$", f"depth_bandwidth_rad_s = {w}", t, flags=re.M)
            )
        d = load_design(path)
        ap = d.build_flown()
        for dz in steps:
            t = [
                fly_run(d, ap, Scenario("x", "steps", depth_step=dz, heading_step=0.0, sensor_scale=k)).metrics
                for k in (1.0, 0.0)
            ]
            tag = f" (reference model at {omega} rad/s)" if omega is not None else ""
            print(
                f"{name}{tag} depth step {dz:+g} m: held heading settles at {t[0]['heading_settling_time_s']:.1f} s, "
                f"{t[1]['heading_settling_time_s']:.1f} s with the sensors' noise off"
            )


def margins(path: Path, label: str, midpoints: bool = True) -> None:
    d = load_design(path)
    ap = d.build()
    grid = list(d.schedule)
    speeds = sorted(grid + ([(a + b) / 2 for a, b in zip(grid, grid[1:])] if midpoints else []))
    z = ap.trim.x[STATE_INDEX["z"]]
    low = {"gain_margin_db": math.inf, "phase_margin_deg": math.inf, "delay_margin_s": math.inf}
    for s in speeds:
        m = design_margins(d, ap, plant_trim=trim(d.vehicle(), s, depth=z))
        cells = "  ".join(
            f"{lp}: GM {a.gain_margin_db:.1f} dB PM {a.phase_margin_deg:.1f} deg DM {a.delay_margin_s:.3f} s"
            for lp, a in m.loops.items()
        )
        print(f"  {label} {s:.3g} m/s  {cells}")
        for k in low:
            low[k] = min(low[k], m.worst[k])
    print(
        f"  {label} lowest: GM {low['gain_margin_db']:.1f} dB, PM {low['phase_margin_deg']:.1f} deg, "
        f"DM {low['delay_margin_s']:.3f} s"
    )


def _top(key: str, value) -> callable:
    """An edit setting the top-level ``key = value`` (put before ``vehicle = ``; removed if ``value`` is None)."""

    def edit(text: str) -> str:
        text = re.sub(rf"(?m)^{key} = .*\n", "", text)
        return text if value is None else text.replace("\nvehicle = ", f"\n{key} = {value}\nvehicle = ", 1)

    return edit


def continuous_hinf_depth(text: str) -> str:
    """depth_heading_hinf's depth law before its sampled synthesis: synthesised for the continuous plant, a 0.15 s Pade
    delay in front of the fin, and the weights searched for that synthesis; its filter without the depth-rate bias, its
    depth reference model at 0.3 rad/s."""
    before = {
        "synthesis": None, "synthesis_delay_s": 0.15, "s_peak": 1.5, "s_bandwidth_rad_s": 1.0, "ks_gain": 0.005,
        "ks_bandwidth_rad_s": 3.0, "inner_weight": 0.3, "integral_gain_per_s": 0.1,
    }  # fmt: skip
    edits = [_in_section("depth", k, v) for k, v in before.items()] + [_top("estimator_depth_rate_bias_m_s", None)]
    edits.append(_in_section("reference", "depth_bandwidth_rad_s", 0.3))  # its depth reference model then
    return _chain(*edits)(text)


def hinf_depth_binding() -> None:
    """What bounded depth_heading_hinf's depth gain margin at 2.5 m/s with its continuous synthesis: its upper and lower
    margins, and the integral's part; and the same figures of the shipped (sampled) synthesis."""
    v = load_design(ROOT / "designs/depth_heading_hinf.toml").vehicle()
    for s in (1.5, 2.5):
        poles = np.linalg.eigvals(decouple_loop(linearize(v, trim(v, s)), "depth").sys.A)
        print(f"  the depth plant at {s} m/s: its fastest unstable pole {max(poles.real):.2f} rad/s (real part)")
    cases = [("continuous synthesis", None), ("continuous synthesis", 0.0), ("continuous synthesis", 0.2), ("shipped", None)]
    for label, ki in cases:
        edits = [] if label == "shipped" else [continuous_hinf_depth]
        edits += [] if ki is None else [_in_section("depth", "integral_gain_per_s", ki)]
        d = load_design(variant("depth_heading_hinf", _chain(*edits)))
        ap = d.build()
        for s in (1.5, 2.5):
            a = design_margins(d, ap, plant_trim=trim(d.vehicle(), s, depth=ap.trim.x[STATE_INDEX["z"]])).loops["depth"]
            print(
                f"  depth_heading_hinf ({label}{'' if ki is None else f', depth integral {ki}'}) {s} m/s depth: upper GM "
                f"{a.upper_gain_margin_db:.2f} dB at {a.phase_crossover_rad_s:.1f} rad/s, lower {a.lower_gain_margin_db:.2f} dB, "
                f"PM {a.phase_margin_deg:.1f} deg at {a.gain_crossover_rad_s:.2f} rad/s"
            )


def exponent(name: str, n: float) -> Path:
    return variant(name, lambda t: re.sub(r"^fin_weight_exponent = .*$", f"fin_weight_exponent = {n}", t, flags=re.M))


def filter_figures() -> None:
    """docs/sensors.md: fin activity and final depth error of the nominal manoeuvre behind the filter and on the raw sensors."""
    for name in ("depth_lqr", "depth_mpc", "depth_heading_lqr", "depth_heading_mpc", "depth_hinf"):
        raw = variant(name, lambda t: t.replace("plant_dt = 0.01", 'plant_dt = 0.01\nestimator = "none"', 1))
        m = {
            k: fly(d, d.build_flown(), Scenario("nominal"))["metrics"]
            for k, d in (("kf", load_design(ROOT / f"designs/{name}.toml")), ("raw", load_design(raw)))
        }
        print(
            f"{name} nominal: fin activity {m['raw']['fin_activity_deg']:.2f} deg on the raw sensors, "
            f"{m['kf']['fin_activity_deg']:.2f} behind the filter; "
            f"final depth error {m['raw']['depth_error_m']:.3f} / {m['kf']['depth_error_m']:.3f} m"
        )


def dive_thrust() -> None:
    """The 1.25 m/s dive with and without the dive thrust, and the LQR's 10 m dive at a share of 1 and 0.75."""
    share = lambda s: lambda t: re.sub(r"^dive_thrust = \S+", f"dive_thrust = {s}", t, flags=re.M)  # noqa: E731
    slow = Scenario("speed 1.25 m/s", "envelope", speed=1.25)
    for name in ("depth_heading_lqr", "depth_heading_pid", "depth_heading_mpc"):
        for label, path in (("with its dive thrust", ROOT / f"designs/{name}.toml"), ("without", variant(name, share(0.0)))):
            d = load_design(path)
            res = fly_run(d, d.build_flown(), slow)
            u = res.trajectory.x[:, STATE_INDEX["u"]]
            print(
                f"{name} 5 m dive at 1.25 m/s {label}: settles at {res.metrics['depth_settling_time_s']:.1f} s, "
                f"overshoot {res.metrics['depth_overshoot_pct']:.1f} %, slowest {u.min():.2f} m/s"
            )
    deep = Scenario("depth step +10 m", "steps", depth_step=10.0, heading_step=0.0)
    for s in (1.0, 0.75):
        d = load_design(variant("depth_heading_lqr", share(s)))
        settle = fly_run(d, d.build_flown(), deep).metrics["heading_settling_time_s"]
        print(f"depth_heading_lqr 10 m dive at a dive-thrust share of {s}: held heading settles at {settle:.1f} s")


def heading_reference() -> None:
    """The unadjusted coefficients' 45 deg turn with and without the heading reference model (depth_heading_lqr)."""
    sc = Scenario("parameter set prestero2001-unadjusted", "coefficients", vehicle="prestero2001-unadjusted")
    raw = variant("depth_heading_lqr", lambda t: re.sub(r"^heading_rate_deg_s = .*$", "heading_rate_deg_s = 0.0", t, flags=re.M))
    for label, path in (("turned at 10 deg/s", ROOT / "designs/depth_heading_lqr.toml"), ("the raw step", raw)):
        d = load_design(path)
        res = fly_run(d, d.build_flown(), sc)
        r = math.degrees(abs(res.trajectory.x[:, STATE_INDEX["r"]]).max())
        print(
            f"depth_heading_lqr, unadjusted coefficients, {label}: heading overshoot "
            f"{res.metrics['heading_overshoot_deg']:.0f} deg, largest yaw rate {r:.1f} deg/s"
        )


def _sub(old: str, new: str):
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)

    return edit


def _chain(*edits):
    """The edits applied in turn."""

    def edit(text: str) -> str:
        for e in edits:
            text = e(text)
        return text

    return edit


def _verdict_figures(name: str, label: str, path: Path, runs: int = 0) -> None:
    """Default-set count, the margins at the design speed, neutral buoyancy's end error (and a Monte Carlo count)."""
    d = load_design(path)
    res = run_campaign(path, scenario_set(d, "default"), jobs=2)
    passed = sum(r["status"] == "PASS" for r in res)
    neutral = next(r for r in res if r["scenario"] == "neutral buoyancy")["metrics"]["depth_error_m"]
    m = design_margins(d, d.build())
    cells = ", ".join(f"{lp} PM {a.phase_margin_deg:.1f} deg DM {a.delay_margin_s:.3f} s" for lp, a in m.loops.items())
    line = f"{name} {label}: default set {passed}/{len(res)}, neutral buoyancy ends {neutral:.3f} m off; at 1.5 m/s {cells}"
    if runs:
        mc = run_campaign(path, MonteCarlo(runs, 0).draw(d, 0, runs), jobs=2)
        line += f"; Monte Carlo {runs}: {sum(r['status'] in ('FAIL', 'ERROR') for r in mc)} failed"  # as verify counts them
    print(line)


def _neutral_buoyancy(d):
    """The default set's neutral-buoyancy run of design ``d``, flown (a RunResult)."""
    return fly_run(d, d.build_flown(), next(s for s in scenario_set(d, "default") if s.name == "neutral buoyancy"))


def hinf_error_limit(law=lambda t: t, label: str = "") -> None:
    """depth_heading_hinf's depth error limit: neutral buoyancy's largest pitch and end error, and Monte Carlo 200
    (``law``: an edit of the shipped file, e.g. :func:`continuous_hinf_depth`)."""
    for em in (0.73, 1.5, 2.0, 5.0):
        path = variant("depth_heading_hinf", _chain(law, _in_section("depth", "error_max_m", em)))
        d = load_design(path)
        tr = _neutral_buoyancy(d).trajectory
        mc = run_campaign(path, MonteCarlo(200, 0).draw(d, 0, 200), jobs=2)
        print(
            f"  depth_heading_hinf{label} error_max_m {em}: neutral buoyancy pitch up to "
            f"{np.abs(tr.deg('theta')).max():.1f} deg, "
            f"ends {abs(tr.z[-1] - tr.z_ref[-1]):.3f} m off; Monte Carlo 200: "
            f"{sum(r['status'] in ('FAIL', 'ERROR') for r in mc)} failed"
        )
    for q in (0.005, 0.01, 0.02, 0.05):  # what holds the dive off at neutral buoyancy: the filter's depth-rate model
        edit = lambda t, q=q: re.sub(r"(?m)^estimator_depth_rate_noise_m_s = \S+", f"estimator_depth_rate_noise_m_s = {q}", t)  # noqa: E731
        m = _neutral_buoyancy(load_design(variant("depth_heading_hinf", _chain(law, edit)))).metrics
        print(
            f"  depth_heading_hinf{label} filter depth-rate noise {q} m/s: neutral buoyancy depth error "
            f"{m['depth_error_m']:.3f} m, "
            f"fin limit cycle {m['fin_limit_cycle_deg']:.2f} deg"
        )


def hinf_depth_rate_bias(law=lambda t: t, label: str = "", biases=(0.0, 0.0005, 0.001, 0.005)) -> None:
    """depth_heading_hinf with its filter estimating a constant depth rate (``estimator_depth_rate_bias_m_s``):
    neutral buoyancy's end error and fin limit cycle, and Monte Carlo 1000 (seed 0); ``law`` as in :func:`hinf_error_limit`."""
    for b in biases:
        path = variant("depth_heading_hinf", _chain(law, _top("estimator_depth_rate_bias_m_s", b)))
        d = load_design(path)
        m = _neutral_buoyancy(d).metrics
        mc = run_campaign(path, MonteCarlo(1000, 0), jobs=2)
        judged = [r for r in mc if r["status"] != "INFEASIBLE"]
        passed = sum(r["passed"] for r in judged)
        print(
            f"  depth_heading_hinf{label} depth-rate bias {b} m/s: neutral buoyancy depth error "
            f"{m['depth_error_m']:.3f} m, fin limit cycle {m['fin_limit_cycle_deg']:.2f} deg; "
            f"Monte Carlo 1000 passed {passed} of {len(judged)}"
        )


def worst_normalised_margin(d, ap) -> float:
    """The lowest of GM / 6 dB, PM / 45 deg and DM / 0.2 s over ``d``'s loops at its envelope speeds (1: every margin
    just met); -inf when a loop's closed loop is unstable at any of them (its figures then mean nothing)."""
    low = math.inf
    for s in d.envelope_speeds():
        m = design_margins(d, ap, plant_trim=trim(d.vehicle(), s, depth=ap.trim.x[STATE_INDEX["z"]]))
        if not m.stable:
            return -math.inf
        for a in m.loops.values():
            low = min(low, a.gain_margin_db / 6.0, a.phase_margin_deg / 45.0, a.delay_margin_s / 0.2)
    return low


def nmpc_margin_search(evaluations: int = 120) -> None:
    """docs/nmpc.md: the Nelder-Mead search of depth_heading_nmpc's weights for its largest worst margin over the envelope
    speeds, each normalised by its requirement, from the weights before this release with the roll rate not fed back
    (about 5 s an evaluation; not run by main())."""
    from scipy.optimize import minimize

    start = {"S": 50.0, "Rd": 1.0, "Rh": 1.0, "Qpsi": 10.0, "Qr": 60.0, "Qq": 40.0, "Qth": 5.0, "ed": 4.0, "eh": 2.0}
    keys, seen = list(start), []

    def edit(p):
        subs = [
            (r"(?m)^Q = \[1\.5, 5\.0, [^\]]*\]", f"Q = [1.5, 5.0, {p['Qq']:.4g}, {p['Qth']:.4g}, 0.05]"),
            (r"(?m)^R = \S+\nS = \S+", f"R = {p['Rd']:.4g}\nS = {p['S']:.4g}"),
            (r"(?m)^fin_weight_exponent = \S+(\s+# the stern)", f"fin_weight_exponent = {p['ed']:.3g}\\1"),
            (r"(?m)^Q = \[[^\]]*\](\s+# psi)", f"Q = [{p['Qpsi']:.4g}, 0.1, {p['Qr']:.4g}, 0.3]\\1"),
            (r"(?m)^R = \S+(\nfin_weight_exponent = \S+\s+# the rudder)", f"R = {p['Rh']:.4g}\\1"),
            (r"(?m)^fin_weight_exponent = \S+(\s+# the rudder)", f"fin_weight_exponent = {p['eh']:.3g}\\1"),
        ]

        def apply(text):
            for pattern, new in subs:
                text, n = re.subn(pattern, new, text)
                assert n == 1, pattern
            return text

        return apply

    def worst(z):
        p = {k: start[k] + 4 * v if k in ("ed", "eh") else start[k] * math.exp(v) for k, v in zip(keys, z)}
        p["ed"], p["eh"] = max(p["ed"], 0.0), max(p["eh"], 0.0)
        d = load_design(variant("depth_heading_nmpc", edit(p)))
        low = worst_normalised_margin(d, d.build())
        seen.append((low, p))
        print(f"  nmpc search {len(seen)}: worst normalised margin {low:.3f} {p}")
        return -low

    simplex = np.vstack([np.zeros(len(keys)), -0.5 * np.eye(len(keys))])
    minimize(worst, np.zeros(len(keys)), method="Nelder-Mead", options={"maxfev": evaluations, "initial_simplex": simplex})
    print(f"  nmpc search best: {max(seen, key=lambda r: r[0])}")


def flight_search(base, keys: dict, evaluations: int, label: str, exponents: tuple = (), sets: tuple = ("steps",)) -> list:
    """Nelder-Mead over ``base``'s parameters ``keys`` (Design.with_params key -> digits kept: significant ones,
    decimals for a list entry) scoring the margins and the flights together: the worst normalised margin over the
    envelope speeds (-1 for an unstable loop) less 1, or the worst normalised distance of a run of the scenario
    ``sets`` to a requirement, whichever is lower, plus a twentieth of the runs' mean shortfall. A key in
    ``exponents`` moves by steps of 2 from its start, the others by factors of e. Returns the evaluations as (score,
    margin, runs passed, parameters)."""

    from scipy.optimize import minimize

    from remus_control.requirements import slack

    x0 = {k: base.param(k) for k in keys}
    seen = []

    def score(z):
        p = {}
        for (k, digits), v in zip(keys.items(), z):
            value = max(x0[k] + 2 * v, 0.0) if k in exponents else x0[k] * math.exp(v)
            p[k] = round(value, digits) if k.endswith("]") and k not in exponents else float(f"{value:.{digits}g}")
        try:
            d = base.with_params(p)
            ap = d.build()
        except RemusControlError as exc:  # the weights leave the method's range or have no solution
            print(f"  {label} {len(seen) + 1}: {exc}")
            seen.append((-10.0, -math.inf, 0, p))
            return 10.0
        low = max(worst_normalised_margin(d, ap), -1.0)
        flown = [sc for name in sets for sc in scenario_set(d, name)]
        runs = [max(slack(fly(d, ap, sc)), -3.0) for sc in flown] if low > 0 else [-3.0]
        val = min(low - 1.0, min(runs)) + 0.05 * float(np.mean(np.minimum(runs, 0.0)))
        seen.append((val, low, sum(r >= 0 for r in runs), p))
        print(f"  {label} {len(seen)}: score {val:.4f}, margin {low:.3f}, runs {seen[-1][2]}/{len(runs)} {p}", flush=True)
        return -val

    simplex = np.vstack([np.zeros(len(keys)), -0.25 * np.eye(len(keys))])
    minimize(score, np.zeros(len(keys)), method="Nelder-Mead", options={"maxfev": evaluations, "initial_simplex": simplex})
    print(f"  {label} best: {max(seen, key=lambda r: r[0])}")
    return seen


def nmpc_flight_search(evaluations: int = 70, start: Path | None = None) -> None:
    """docs/nmpc.md: :func:`flight_search` over depth_heading_nmpc's weights (about 15 s an evaluation; not run by
    main()), from the design as it was when docs/nmpc.md's search ran (depth reference rate 0.4 m/s; shipped since: 0.25)."""
    keys = {  # Design.with_params key -> digits kept (the exponents: 3 significant)
        "depth.Q[2]": 4, "depth.Q[3]": 4, "depth.R": 4, "depth.S": 4, "depth.disturbance_gain": 4,
        "depth.fin_weight_exponent": 3, "heading.Q[0]": 4, "heading.Q[2]": 4, "heading.Q[3]": 4, "heading.R": 4,
        "heading.fin_weight_exponent": 3,
    }  # fmt: skip
    base = load_design(start or ROOT / "designs/depth_heading_nmpc.toml").with_params({"reference.depth_rate_m_s": 0.4})
    flight_search(base, keys, evaluations, "nmpc flight search", ("depth.fin_weight_exponent", "heading.fin_weight_exponent"))


#: The point docs/designs.md's margin-only search of depth_heading_hinf's sampled depth law reached (worst margin 1.077).
HINF_MARGIN_POINT = {
    "depth.synthesis_delay_s": 0.0216, "depth.s_peak": 1.06, "depth.s_bandwidth_rad_s": 0.271, "depth.ks_gain": 0.00694,
    "depth.ks_bandwidth_rad_s": 13.3, "depth.inner_weight": 0.182, "depth.integral_gain_per_s": 0.1,
}  # fmt: skip


def hinf_sampled_search(
    evaluations: int = 70,
    start: dict | None = None,
    sets: tuple = ("steps", "envelope"),
    loop: str = "depth",
    bias: float | None = None,
    depth_bandwidth: float | None = None,
) -> list:
    """docs/designs.md: :func:`flight_search` over depth_heading_hinf's weights of ``loop`` from the shipped file with
    ``start`` (Design.with_params changes) applied, its filter's depth-rate bias at ``bias`` and its depth reference
    model's bandwidth at ``depth_bandwidth`` (None: the file's) (about 4 s an evaluation; not run by main()). The
    docs/designs.md's two stages, made before the bias and the 0.2 rad/s reference:
    ``hinf_sampled_search(70, HINF_MARGIN_POINT, ("steps",), bias=0.0, depth_bandwidth=0.3)``, then from its best with
    both sets."""
    names = ("synthesis_delay_s", "s_peak", "s_bandwidth_rad_s", "ks_gain", "ks_bandwidth_rad_s", "inner_weight")
    keys = {f"{loop}.{k}": 3 for k in (*names, "integral_gain_per_s")}
    path = ROOT / "designs/depth_heading_hinf.toml"
    edits = [] if bias is None else [_top("estimator_depth_rate_bias_m_s", bias)]
    edits += [] if depth_bandwidth is None else [_in_section("reference", "depth_bandwidth_rad_s", depth_bandwidth)]
    if edits:
        path = variant("depth_heading_hinf", _chain(*edits))
    base = load_design(path).with_params(start or {})
    return flight_search(base, keys, evaluations, "hinf sampled search", sets=sets)


def offset_free() -> None:
    """docs/nmpc.md and docs/designs.md: the nonlinear MPC with and without its disturbance estimate and the filter's
    default depth-rate noise, on the DVL's sway or the filter's, at heading integral 0.2 or 0.3; the linear MPC's
    filter at 0 or the default depth-rate noise."""
    name = "depth_heading_nmpc"
    # the figures below were measured with its weights before the roll rate stopped being fed back (docs/nmpc.md)
    before = [
        ("Q = [1.5, 5.0, 42.5, 3.34, 0.05]", "Q = [1.5, 5.0, 40.0, 5.0, 0.05]"),
        ("R = 1.18\nS = 45.3", "R = 1.0\nS = 50.0"),
        ("fin_weight_exponent = 5.0 ", "fin_weight_exponent = 0.0 "),
        ("Q = [7.86, 0.1, 40.9, 0.8]", "Q = [10.0, 0.1, 60.0, 0.3]"),
        ("R = 0.856", "R = 1.0"),
        ("fin_weight_exponent = 1.36", "fin_weight_exponent = 0.0"),
        ("roll_rate_feedback = false", "roll_rate_feedback = true"),
    ]
    earlier = _chain(*(_sub(a, b) for a, b in before))
    no_gain = _sub("disturbance_gain = 0.05 ", "disturbance_gain = 0.0 ")
    trusting = _sub("vehicle = ", "estimator_depth_rate_noise_m_s = 0.0\nvehicle = ")  # the previous release's filter
    dvl = _sub("estimator_uses_dvl = false", "estimator_uses_dvl = true")
    sway = _sub("Q = [10.0, 0.1, 60.0, 0.3]", "Q = [10.0, 1.0, 60.0, 0.3]")
    slow = _sub("Q = [10.0, 0.1, 60.0, 0.3]", "Q = [10.0, 0.1, 60.0, 0.2]")
    level = _chain(earlier, _sub("dive_thrust = 1.0", "dive_thrust = 0.0"))  # made before the dive thrust
    cases = [  # (label, edit of the shipped file or None, Monte Carlo runs): variant() reuses one file, so made in turn
        ("(shipped)", None, 200),
        ("without the dive thrust", level, 200),
        ("without the dive thrust, without the estimate", lambda t: no_gain(level(t)), 0),
        (
            "without the dive thrust, without the estimate, the filter trusting its depth",
            lambda t: trusting(no_gain(level(t))),
            0,
        ),
        ("without the dive thrust, with the estimate, the filter trusting its depth", lambda t: trusting(level(t)), 0),
        ("without the dive thrust, on the DVL's sway, sway weight 1", lambda t: sway(dvl(level(t))), 0),
        ("without the dive thrust, heading integral 0.2", lambda t: slow(level(t)), 200),
    ]
    for label, edit, runs in cases:
        _verdict_figures(name, label, ROOT / f"designs/{name}.toml" if edit is None else variant(name, edit), runs)
    name = "depth_heading_mpc"
    _verdict_figures(name, "(shipped)", ROOT / f"designs/{name}.toml", 200)
    _verdict_figures(name, "the filter trusting its depth", variant(name, trusting), 200)


def mpc_pitch_limit() -> None:
    """designs/depth_heading_mpc.toml's comments and docs/designs.md: the LQR's law inside the fin limits, and with a soft
    pitch limit or the dive rate by the square root of the fin left instead."""
    name = "depth_heading_mpc"
    variants = (
        ("(shipped)", None),
        ("soft pitch limit 15 deg", _sub("theta_max_deg = 45.0", "theta_max_deg = 15.0")),
        ("soft pitch limit 25 deg", _sub("theta_max_deg = 45.0", "theta_max_deg = 25.0")),
        ("dive rate by the square root of the fin left", _sub("authority_exponent = 1.0 ", "authority_exponent = 0.5 ")),
    )
    for label, edit in variants:
        path = ROOT / f"designs/{name}.toml" if edit is None else variant(name, edit)
        d = load_design(path)
        default = run_campaign(path, scenario_set(d, "default"), jobs=2)
        slow = run_campaign(path, at_speeds(scenario_set(d, "steps"), [1.25]), jobs=2)
        print(
            f"{name} {label}: default set {sum(r['passed'] for r in default)}/{len(default)}, the steps set at 1.25 m/s "
            f"{sum(r['passed'] for r in slow)}/{len(slow)}"
        )


def monte_carlo() -> None:
    path = ROOT / "designs/depth_heading_lqr.toml"
    d = load_design(path)
    runs = run_campaign(path, MonteCarlo(200, 0).draw(d, 0, 200), jobs=2)
    failed = [r for r in runs if r["status"] == "FAIL"]
    count = collections.Counter(req for r in failed for req in {x["requirement"] for x in r["rows"] if not x["passed"]})
    top = ", ".join(f"{k} {v}" for k, v in count.most_common(3))
    print(f"depth_heading_lqr Monte Carlo 200 (seed 0): {len(failed)} failed; failing each requirement: {top}")
    for name in ("depth_heading_lqr", "depth_heading_pid", "depth_heading_mpc", "depth_heading_hinf"):
        binding(name)  # with the fin kept in hand (shipped)
        binding(name, path=variant(name, no_fin_reserve), label="without the fin kept in hand")


def no_fin_reserve(text: str) -> str:
    """A combined design as it was before it kept fin in hand (``[reference] fin_reserve_deg`` removed)."""
    return _in_section("reference", "fin_reserve_deg", None)(text)


def fin_reserve() -> None:
    """What keeping fin in hand does: Monte Carlo run 122 of depth_heading_lqr flown with and without it, which runs of
    the 1000 fly faster and by how much, and which runs of the default set do."""
    from remus_control.campaign import fly, fly_run
    from remus_control.manoeuvre import FLOWN_SPEED_METRIC
    from remus_control.scenarios import sample_scenario

    name = "depth_heading_lqr"
    for label, path in (("shipped", ROOT / f"designs/{name}.toml"), ("without", variant(name, no_fin_reserve))):
        d = load_design(path)
        ap = d.build_flown()
        sc = sample_scenario(d, 0, 122)
        r, run = fly(d, ap, sc), fly_run(d, ap, sc)
        x, t = run.trajectory.signals, run.trajectory.t
        z_cmd = run.info["trim"].x[STATE_INDEX["z"]] + run.depth_step
        print(
            f"{name} Monte Carlo run 122 {label}: {r['status']}, {r['metrics'][RESERVE_METRIC]:.2f} deg of fin at trim, "
            f"flown at {r['metrics'][FLOWN_SPEED_METRIC]:.3f} m/s (scenario {sc.speed:.3f}), pitch down to "
            f"{np.degrees(x['theta'].min()):.1f} deg, speed down to {x['u'].min():.2f} m/s, ends {x['z'][-1] - z_cmd:+.2f} m "
            f"off, settled {r['metrics']['depth_settling_time_s']:.1f} s (run {t[-1]:.1f} s)"
        )
    for name in ("depth_heading_lqr", "depth_heading_pid", "depth_heading_mpc", "depth_heading_hinf"):
        path = ROOT / f"designs/{name}.toml"
        d = load_design(path)
        scs = MonteCarlo(1000, 0).draw(d, 0, 1000)
        runs = run_campaign(path, scs, jobs=2)
        up = [r["metrics"][FLOWN_SPEED_METRIC] - sc.speed for sc, r in zip(scs, runs) if r["status"] != "INFEASIBLE"]
        up = [u for u in up if u > 1e-12]
        judged = [r for r in runs if r["status"] != "INFEASIBLE"]
        print(
            f"  {name} Monte Carlo 1000: {sum(r['status'] == 'PASS' for r in judged)} of {len(judged)} passed; "
            f"{len(up)} runs flown faster, by {min(up):.3f}-{max(up):.3f} m/s"
        )
        sset = scenario_set(d, "default")
        flown = run_campaign(path, sset, jobs=2)
        for sc, r in zip(sset, flown):
            base = min([v for _, v in sc.speed_profile] or [sc.speed if sc.speed is not None else d.speed])
            if r["metrics"].get(FLOWN_SPEED_METRIC, base) > base + 1e-12:
                print(f"    default set: {sc.name} flown at {r['metrics'][FLOWN_SPEED_METRIC]:.3f} m/s ({r['status']})")


#: The draws docs/designs.md names for the runs whose trim leaves the fin under a degree.
DRAWN_AT_THE_LIMIT = ("speed_m_s", "net_buoyancy_N", "fin_offset_delta_s_deg")


def binding(name: str, n: int = 1000, path: Path | None = None, label: str = "") -> None:
    """What binds a design's Monte Carlo: failures by the fin its trim leaves and by the lag past the delay margin."""
    path = path or ROOT / f"designs/{name}.toml"
    d = load_design(path)
    runs = [r for r in run_campaign(path, MonteCarlo(n, 0), jobs=2) if r["status"] != "INFEASIBLE"]
    lag = next(r["bound"] for r in margin_rows(d, d.build()) if r["metric"] == "delay_margin_s")

    def rate(sel):
        k = sum(r["status"] == "PASS" for r in sel)
        return f"{k} of {len(sel)} passed ({k / len(sel):.4f})"

    def lagged(r):  # computation delay + servo lag within 0.01 s of the required delay margin, or past it
        return r["draws"]["computation_delay_s"] + r["draws"]["servo_lag_s"] >= lag - 0.01

    print(
        f"{name}{' ' + label if label else ''} Monte Carlo {n} (seed 0), judged {rate(runs)}; failed by the fin left at trim: "
        + ", ".join(f"{k} deg {b['failed']} of {b['runs']}" for k, b in reserve_bins(runs).items())
    )
    short = [r["draws"] for r in runs if r["metrics"][RESERVE_METRIC] < 1.0]
    print(
        "  the runs with < 1 deg of fin at trim: "
        + ", ".join(f"{k} {min(x[k] for x in short):.3g} to {max(x[k] for x in short):.3g}" for k in DRAWN_AT_THE_LIMIT)
    )
    cycles = [r for r in runs if any(x["requirement"] == "fin_limit_cycle_deg_max" and not x["passed"] for x in r["rows"])]
    print(
        f"  fin limit cycles {len(cycles)}, of them with delay + servo lag >= {lag - 0.01:g} s: {sum(map(lagged, cycles))} "
        f"(such runs: {sum(map(lagged, runs))})"
    )
    inside = [r for r in runs if r["metrics"][RESERVE_METRIC] >= 2.0 and not lagged(r)]
    print(f"  with >= 2 deg of fin at trim and delay + servo lag < {lag - 0.01:g} s: {rate(inside)}")


def own_shaping(text: str) -> str:
    """depth_heading_hinf before this release's depth shaping: the law's own depth reference model, no dive thrust."""
    depth, heading = text.split("[heading]\n")
    depth = re.sub(r"(?m)^\[reference\]\n(?:[^\[\n][^\n]*\n)*", "", depth)
    depth = depth.replace("[depth]\n", "[depth]\nreference_rate_m_s = 0.2\nreference_time_constant_s = 6.0\n", 1)
    return depth + "[heading]\n" + heading


def _in_section(section: str, key: str, value) -> callable:
    """An edit setting ``key = value`` in ``[section]`` (added there if absent; removed if ``value`` is None)."""

    def edit(text: str) -> str:
        head, sep, rest = text.partition(f"[{section}]\n")
        body, sep2, tail = rest.partition("\n[")
        body = re.sub(rf"(?m)^{key} = .*\n", "", body)
        if value is not None:
            body = f"{key} = {value}\n" + body
        return head + sep + body + sep2 + tail

    return edit


def this_release() -> None:
    """docs/designs.md's and the design files' figures for this release's PID depth integral band, H-infinity heading and depth
    shaping and the nonlinear MPC's dive thrust (each variant as it was measured: the H-infinity ones with the depth
    law of its continuous synthesis)."""
    pid = "depth_heading_pid"
    named = ("neutral buoyancy", "speed 1.25 m/s (envelope 1.25-2.5)")
    before = lambda t: _in_section("depth", "ki_z_deg_per_m_s", 0.05)(  # noqa: E731
        _in_section("depth", "integral_band_m", None)(_in_section("depth", "speed_exponents_above", "[4.0, 3.0, 1.6]")(t))
    )
    for label, edit in (
        ("(shipped)", None),
        ("without the band", _in_section("depth", "integral_band_m", None)),
        ("ki_z 0.5 with the band", _in_section("depth", "ki_z_deg_per_m_s", 0.5)),
        ("before (ki_z 0.05, no band)", before),
    ):
        d = load_design(ROOT / f"designs/{pid}.toml" if edit is None else variant(pid, edit))
        ap = d.build_flown()
        err = {s.name: fly_run(d, ap, s).metrics["depth_error_m"] for s in scenario_set(d, "default") if s.name in named}
        print(
            f"{pid} {label}: neutral buoyancy / 1.25 m/s dive end " + " / ".join(f"{err[n] * 100:.1f}" for n in named) + " cm off"
        )
    hinf = "depth_heading_hinf"
    turns = ("rudder misaligned -2.5 deg", "current 0.25 m/s towards 270 deg", "parameter set prestero2001-unadjusted")
    for tc in (3.0, 6.0):
        edit = _chain(continuous_hinf_depth, own_shaping, _in_section("heading", "reference_time_constant_s", tc))
        d = load_design(variant(hinf, edit))
        ap = d.build_flown()
        past = [fly(d, ap, s)["metrics"]["heading_overshoot_deg"] for s in scenario_set(d, "default") if s.name in turns]
        print(
            f"{hinf}, its own depth shaping, heading reference {tc:g} s: the turns go "
            + " / ".join(f"{x:.2f}" for x in past)
            + " deg past"
        )
    for tc in (4.0, 5.0, 8.0):
        edit = _chain(continuous_hinf_depth, own_shaping, _in_section("heading", "reference_time_constant_s", tc))
        _verdict_figures(hinf, f"its own depth shaping, heading reference {tc:g} s", variant(hinf, edit), 200)
    for bw, rate, share in (
        (0.2, 0.3, 1.0),
        (0.167, 0.2, 1.0),
        (0.167, 0.2, 0.0),
        (0.25, 0.4, 0.75),
        (0.3, 0.4, 0.75),
        (0.25, 0.4, 1.0),
    ):

        def edit(t, bw=bw, rate=rate, share=share):
            t = continuous_hinf_depth(t)  # measured with that depth law
            for key, value in (("depth_rate_m_s", rate), ("depth_bandwidth_rad_s", bw), ("dive_thrust", share)):
                t = _in_section("reference", key, value)(t)
            return t

        _verdict_figures(hinf, f"depth shaper {rate:g} m/s, {bw:g} rad/s, dive thrust {share:g}", variant(hinf, edit), 200)
    for share in (0.75, 0.5):
        edit = _in_section("reference", "dive_thrust", share)
        _verdict_figures("depth_heading_nmpc", f"dive thrust {share:g}", variant("depth_heading_nmpc", edit), 200)


def full_model_margins() -> None:
    """Each combined design's lowest margins over its envelope speeds and midpoints on the full 12-state model (the
    verification's) against the decoupled models (the design view), the roll mode, and the LQR's rudder weight."""
    v = load_design(ROOT / "designs/depth_heading_lqr.toml").vehicle()
    for s in (1.25, 1.75, 2.5):
        ev = np.linalg.eigvals(np.asarray(linearize(v, trim(v, s)).sys.A))
        roll = max((e for e in ev if e.imag > 1.0), key=lambda e: e.imag)
        print(f"  roll mode at {s} m/s: {abs(roll):.2f} rad/s, damping ratio {-roll.real / abs(roll):.4f}")
    from remus_control.analysis import frequency_response

    nmpc = load_design(ROOT / "designs/depth_heading_nmpc.toml")
    ap = nmpc.build()
    for s in (1.5, 1.75, 2.5):
        a = design_margins(nmpc, ap, plant_trim=trim(v, s, depth=ap.trim.x[STATE_INDEX["z"]])).loops["heading"]
        w = np.linspace(4.6, 5.3, 141)
        peak = np.abs(frequency_response(a.L, w, nmpc.sample_time))
        at4 = abs(frequency_response(a.L, np.array([4.0]), nmpc.sample_time)[0])
        print(
            f"  depth_heading_nmpc {s} m/s heading loop gain: {at4:.2f} at 4 rad/s, peak {peak.max():.2f} at "
            f"{w[peak.argmax()]:.2f} rad/s; crossover {a.gain_crossover_rad_s:.2f} rad/s, DM {a.delay_margin_s:.3f} s"
        )
    r65 = _in_section("heading", "R", 6.5)
    same = lambda t: t  # noqa: E731
    cases = [(n, n, same) for n in ("depth_heading_lqr", "depth_heading_mpc", "depth_heading_pid", "depth_heading_hinf")]
    cases += [("depth_heading_lqr with R 6.5", "depth_heading_lqr", r65)]
    for n in (6.0, 7.0):  # the heading's fin-weight exponent instead of its rudder weight
        edit = _sub(
            "fin_weight_exponent = { depth = 7.0, heading = 5.0 }", f"fin_weight_exponent = {{ depth = 7.0, heading = {n} }}"
        )
        cases += [(f"depth_heading_lqr with R 6.5, heading exponent {n}", "depth_heading_lqr", lambda t, e=edit: e(r65(t)))]
    for label, name, edit in cases:  # each variant written just before it is read: variant() reuses one path per name
        d = load_design(ROOT / f"designs/{name}.toml" if edit is same else variant(name, edit))
        ap = d.build()
        grid = d.envelope_speeds()
        speeds = sorted(set(grid + [(a + b) / 2 for a, b in zip(grid, grid[1:])]))
        z = ap.trim.x[STATE_INDEX["z"]]
        for full in (False, True):
            low = {}
            for s in speeds:
                m = design_margins(d, ap, plant_trim=trim(d.vehicle(), s, depth=z), full_model=full)
                for lp, a in m.loops.items():
                    for k in ("gain_margin_db", "phase_margin_deg", "delay_margin_s"):
                        val = getattr(a, k)
                        if val < low.get((lp, k), (math.inf,))[0]:
                            low[(lp, k)] = (val, s)
            cells = "; ".join(
                f"{lp} GM {low[(lp, 'gain_margin_db')][0]:.2f} dB ({low[(lp, 'gain_margin_db')][1]:g}) "
                f"PM {low[(lp, 'phase_margin_deg')][0]:.1f} ({low[(lp, 'phase_margin_deg')][1]:g}) "
                f"DM {low[(lp, 'delay_margin_s')][0]:.3f} s ({low[(lp, 'delay_margin_s')][1]:g})"
                for lp in ("depth", "heading")
            )
            print(f"  {label}, {'full 12-state model' if full else 'decoupled models'}: lowest {cells}")


def main() -> int:
    one_blas_thread()  # the command line's BLAS thread count, so its figures are the command line's
    half_metre_step()
    dive_thrust()
    heading_reference()
    held_heading()
    print("margins at the scheduled speeds and midpoints:")
    margins(ROOT / "designs/depth_heading_lqr.toml", "depth_heading_lqr")
    margins(exponent("depth_heading_lqr", 4.0), "depth_heading_lqr at exponent 4", midpoints=False)
    margins(ROOT / "designs/depth_heading_pid.toml", "depth_heading_pid")
    one_scaling = lambda t: re.sub(r"(?m)^speed_exponents_above = .*$", "", t)  # noqa: E731 - kp_theta, ki_theta, kq alike
    margins(variant("depth_heading_pid", one_scaling), "depth_heading_pid, one scaling for the pitch gains", midpoints=False)
    margins(exponent("depth_heading_pid", 4.0), "depth_heading_pid at exponent 4", midpoints=False)
    margins(ROOT / "designs/depth_heading_mpc.toml", "depth_heading_mpc")
    margins(ROOT / "designs/depth_heading_hinf.toml", "depth_heading_hinf", midpoints=False)
    no_delay = _sub("synthesis_delay_s = 0.197", "synthesis_delay_s = 0.0")  # the heading law synthesised without it
    margins(variant("depth_heading_hinf", no_delay), "depth_heading_hinf, heading without the synthesis delay", midpoints=False)
    hinf_depth_binding()
    before = " (continuous synthesis)"  # docs/designs.md's figures of the error limit and the bias are of that depth law
    hinf_error_limit(continuous_hinf_depth, before)
    hinf_depth_rate_bias(continuous_hinf_depth, before)
    at_03 = _in_section("reference", "depth_bandwidth_rad_s", 0.3)  # the sampled law as it was when its bias was chosen
    hinf_depth_rate_bias(at_03, " (sampled, 0.3 rad/s reference)", biases=(0.0, 0.0001, 0.0002, 0.0003, 0.0005, 0.001))
    _verdict_figures("depth_heading_hinf", "(shipped)", ROOT / "designs/depth_heading_hinf.toml", 200)  # its neutral buoyancy

    previous = variant("depth_heading_hinf", _chain(continuous_hinf_depth, own_shaping))
    _verdict_figures("depth_heading_hinf", "with its own depth reference model (continuous synthesis)", previous, 200)
    nmpc = load_design(ROOT / "designs/depth_heading_nmpc.toml")
    for estimated in (True, False):  # behind its Kalman filter (as flown), and on the true state
        ap = nmpc.build(estimated=estimated)
        for s in (1.25, 1.5, 1.75, 2.0, 2.25, 2.5):
            m = design_margins(nmpc, ap, plant_trim=trim(nmpc.vehicle(), s, depth=ap.trim.x[STATE_INDEX["z"]]))
            cells = "  ".join(
                f"{lp}: PM {a.phase_margin_deg:.1f} deg DM {a.delay_margin_s:.3f} s crossover {a.gain_crossover_rad_s:.2f} rad/s"
                for lp, a in m.loops.items()
            )
            print(f"  depth_heading_nmpc{'' if estimated else ' (true state)'} {s:.3g} m/s  {cells}")
    filter_figures()
    monte_carlo()
    fin_reserve()
    offset_free()
    mpc_pitch_limit()
    this_release()
    full_model_margins()
    return 0


if __name__ == "__main__":
    sys.exit(main())
