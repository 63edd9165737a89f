"""Verification campaigns on the nonlinear 6-DOF model: the scenarios, flying them, and the typed result.

A campaign flies a design against a set of :class:`Scenario` s (step sizes,
off-design speed, fin misalignment, initial conditions, coefficient uncertainty and
the other published parameter sets, current, buoyancy, servo and sensor models)
and checks the design file's requirements in every one. Time requirements scale
with the step when a scenario's step is larger than the design's (pitch and fin
rate limits make a larger step take proportionally longer); the linear-margin
requirements are checked once, on the design trim.

Monte Carlo scenarios are drawn from :class:`Ranges` with ``numpy``'s generator
seeded by ``(seed, k)`` for run ``k``: a run is the same whatever the number of
jobs, the executor or the order, and ``--replay k`` flies it again. Running the
scenarios, in this process or on workers, is :mod:`remus_control.executors`.
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .actuators import Actuator, Environment, Sensors
from .designs import Design
from .errors import ArgumentError, RemusControlError, UsageError
from .fileio import json_ready
from .formatting import format_value
from .loops import LOOPS
from .manoeuvre import design_margins, run_manoeuvre
from .model import STATE_INDEX, STATE_NAMES
from .parameters import HYDRODYNAMIC
from .requirements import check_requirements, margin_requirements, scale_requirements, slack, wilson
from .vehicle import load_vehicle

__all__ = [
    "Scenario",
    "Ranges",
    "MonteCarlo",
    "CampaignResult",
    "scenario_set",
    "sample_scenario",
    "scenario_requirements",
    "fly_run",
    "fly",
    "margin_rows",
    "SCENARIO_SETS",
    "MAX_MONTE_CARLO",
]

#: Largest Monte Carlo campaign one command runs (10 million runs: hours on a workstation, minutes on a cluster).
MAX_MONTE_CARLO = 10_000_000
#: The states an initial-condition disturbance perturbs.
DISTURBED = [STATE_INDEX[s] for s in ("v", "w", "q", "r", "phi")]


DEG = math.pi / 180
SCENARIO_SETS = ("nominal", "steps", "default", "seed")


@dataclass(frozen=True)
class Scenario:
    """One variation of a design's manoeuvre (SI units, radians). ``None`` keeps the design's value."""

    name: str
    group: str = "nominal"
    depth_step: float | None = None
    heading_step: float | None = None
    initial_heading: float | None = None
    speed: float | None = None
    fin_offset: tuple = (0.0, 0.0)
    x0_offset: tuple | None = None
    vehicle: str | None = None
    overrides: tuple = ()  # ((name, value), ...), SI
    scales: tuple = ()  # ((coefficient, factor), ...)
    current: tuple = (0.0, 0.0, 0.0)
    rate_limit: float | None = None  # rad/s
    servo_lag: float | None = None  # s
    noise: tuple = (0.0, 0.0, 0.0)  # depth (m), pitch (rad), heading (rad) standard deviations
    noise_seed: int = 0
    index: int | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["overrides"] = dict(self.overrides)
        d["scales"] = dict(self.scales)
        return d


@dataclass(frozen=True)
class Ranges:
    """Uncertainty ranges of Monte Carlo draws (uniform unless said otherwise; SI units, rad)."""

    coefficient_spread: float = 0.20  # each hydrodynamic coefficient x U(1 - s, 1 + s)
    speeds: tuple = (1.25, 2.0)  # flight speed, m/s
    fin_offset: float = 2.5 * DEG  # each fin
    v: float = 0.1
    w: float = 0.1
    q: float = 5 * DEG
    r: float = 5 * DEG
    roll: float = 10 * DEG
    current: float = 0.25  # speed, m/s, from a uniform direction in the horizontal plane
    net_buoyancy: tuple = (0.0, 6.67)  # B - W, N (neutral to +1.5 lbf)
    servo_lag: tuple = (0.0, 0.15)  # s
    noise: tuple = (0.02, 0.2 * DEG, 0.5 * DEG)  # depth, pitch, heading std


def scenario_set(design: Design, name: str = "default") -> list[Scenario]:
    """The named deterministic scenario set.

    ``nominal``: the design's manoeuvre. ``steps``: plus step sizes (depth 1, 5, 10 m up
    and down; heading 10, 45, 90, 180 deg and across the 0/360 wrap). ``default``: plus
    off-design speed (1.25, 2.0 m/s), fin misalignment +-2.5 deg on each fin, initial
    conditions (v, w, q, r, roll), the other published parameter sets, coefficients
    +-20 %, current 0.25 m/s from four directions, neutral and +1.5 lbf buoyancy, a
    20 deg/s fin rate limit with 0.1 s servo lag, sensor noise. ``seed``: ``default``
    plus the seed paper's worst misalignment, +-5 deg on each fin.
    """
    if name not in SCENARIO_SETS:
        raise UsageError(f"unknown scenario set {name!r} (sets: {', '.join(SCENARIO_SETS)})", where="--scenarios")
    loops = design.loops
    out = [Scenario("nominal")]
    if name == "nominal":
        return out
    if "depth" in loops:
        for dz in (1.0, -1.0, 5.0, -5.0, 10.0, -10.0):
            out.append(Scenario(f"depth step {dz:+g} m", "steps", depth_step=dz))
    if "heading" in loops:
        for dpsi in (10, 45, 90, 180):
            out.append(Scenario(f"heading step {dpsi:+d} deg", "steps", heading_step=dpsi * DEG))
        out.append(Scenario("heading 350 -> 10 deg (wrap)", "steps", initial_heading=350 * DEG, heading_step=20 * DEG))
    if name == "steps":
        return out
    for s in (1.25, 2.0):
        out.append(Scenario(f"speed {s} m/s (designed at {design.speed})", "speed", speed=s))
    offsets = [2.5] + ([5.0] if name == "seed" else [])
    for a in offsets:
        for sgn in (1, -1):
            out.append(Scenario(f"stern plane misaligned {sgn * a:+g} deg", "fins", fin_offset=(sgn * a * DEG, 0.0)))
            out.append(Scenario(f"rudder misaligned {sgn * a:+g} deg", "fins", fin_offset=(0.0, sgn * a * DEG)))
    ic = np.zeros(len(STATE_NAMES))
    ic[DISTURBED] = [0.1, 0.1, 5 * DEG, 5 * DEG, 10 * DEG]
    out.append(Scenario("initial v w q r roll disturbed", "initial", x0_offset=tuple(ic)))
    out.append(Scenario("initial disturbance, opposite sign", "initial", x0_offset=tuple(-ic)))
    for vname in ("prestero2001-unadjusted", "prestero2001-table8.2"):
        if vname != design.vehicle().name:
            out.append(Scenario(f"parameter set {vname}", "coefficients", vehicle=vname))
    for sgn in (1, -1):
        out.append(
            Scenario(
                f"all hydrodynamic coefficients x{1 + sgn * 0.2:g}",
                "coefficients",
                scales=tuple((k, 1 + sgn * 0.2) for k in HYDRODYNAMIC),
            )
        )
    for bearing in (0, 90, 180, 270):
        c = (0.25 * math.cos(bearing * DEG), 0.25 * math.sin(bearing * DEG), 0.0)
        out.append(Scenario(f"current 0.25 m/s towards {bearing} deg", "environment", current=c))
    W = design.vehicle().W
    out.append(Scenario("neutral buoyancy", "environment", overrides=(("B", W),)))
    out.append(Scenario("buoyancy +1.5 lbf", "environment", overrides=(("B", W + 6.67),)))
    out.append(Scenario("fin rate 20 deg/s, servo lag 0.1 s", "actuators", rate_limit=20 * DEG, servo_lag=0.1))
    out.append(Scenario("sensor noise", "sensors", noise=Ranges().noise, noise_seed=1))
    return out


def sample_scenario(design: Design, seed: int, k: int, ranges: Ranges = Ranges()) -> Scenario:
    """Monte Carlo run ``k`` of seed ``seed``: every uncertainty drawn at once (reproducible)."""
    rng = np.random.default_rng([int(seed), int(k)])
    s = ranges.coefficient_spread
    scales = tuple((c, float(rng.uniform(1 - s, 1 + s))) for c in HYDRODYNAMIC)
    speed = float(rng.uniform(*ranges.speeds))
    fin = tuple(float(x) for x in rng.uniform(-ranges.fin_offset, ranges.fin_offset, 2))
    x0 = np.zeros(len(STATE_NAMES))
    x0[DISTURBED] = rng.uniform(-1, 1, 5) * [ranges.v, ranges.w, ranges.q, ranges.r, ranges.roll]
    bearing = rng.uniform(0, 2 * math.pi)
    cs = rng.uniform(0, ranges.current)
    buoy = float(rng.uniform(*ranges.net_buoyancy))
    lag = float(rng.uniform(*ranges.servo_lag))
    noise_seed = int(rng.integers(0, 2**31 - 1))
    W = design.vehicle().W
    return Scenario(
        f"monte carlo {k}",
        "monte-carlo",
        speed=speed,
        fin_offset=fin,
        x0_offset=tuple(float(v) for v in x0),
        overrides=(("B", W + buoy),),
        scales=scales,
        current=(cs * math.cos(bearing), cs * math.sin(bearing), 0.0),
        servo_lag=lag,
        noise=ranges.noise,
        noise_seed=noise_seed,
        index=k,
    )


def scenario_requirements(design: Design, sc: Scenario) -> tuple[dict, float]:
    """The design's time-domain requirements scaled to the scenario's steps, and the duration factor."""
    design_steps = {loop: LOOPS[loop].step(design.manoeuvre) for loop in LOOPS}
    steps = {"depth": sc.depth_step, "heading": sc.heading_step}
    return scale_requirements(design.requirements, design_steps, steps)


def fly_run(design: Design, autopilot, sc: Scenario):
    """Build the scenario's plant, actuator, sensors and current and fly it (a :class:`RunResult`)."""
    base = load_vehicle(sc.vehicle) if sc.vehicle else design.vehicle()
    changes = dict(sc.overrides)
    for c, f in sc.scales:
        changes[c] = base.params[c] * f
    plant = base.replace(**changes) if changes else base
    act = design.actuator_model()
    act = Actuator(
        act.limit,
        sc.rate_limit if sc.rate_limit is not None else act.rate_limit,
        sc.servo_lag if sc.servo_lag is not None else act.time_constant,
        tuple(sc.fin_offset),
    )
    _, factor = scenario_requirements(design, sc)
    return run_manoeuvre(
        design,
        autopilot=autopilot,
        vehicle=plant,
        depth_step=sc.depth_step,
        heading_step=sc.heading_step,
        initial_heading=sc.initial_heading,
        speed=sc.speed,
        x0_offset=sc.x0_offset,
        actuator=act,
        sensors=Sensors(*sc.noise, seed=sc.noise_seed),
        environment=Environment(tuple(sc.current)),
        duration=design.manoeuvre["duration_s"] * factor,
    )


def fly(design: Design, autopilot, sc: Scenario) -> dict:
    """Fly one scenario; returns its figures and requirement rows (``error`` when the run failed)."""
    out = {"scenario": sc.name, "group": sc.group, "index": sc.index, "error": "", "metrics": {}, "rows": [], "passed": False}
    try:
        req, _ = scenario_requirements(design, sc)
        res = fly_run(design, autopilot, sc)
        out["metrics"] = res.metrics
        out["rows"] = check_requirements(req, res.metrics, where=design.path)
        out["passed"] = all(r["passed"] for r in out["rows"])
    except RemusControlError as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out


@dataclass(frozen=True)
class MonteCarlo:
    """``n`` Monte Carlo runs of seed ``seed``: run ``k`` is ``sample_scenario(design, seed, k, ranges)``.

    Nothing per run exists until a worker draws it, so a campaign of any size starts
    at once and holds only the chunks in flight.
    """

    n: int
    seed: int = 0
    ranges: Ranges = Ranges()

    def __post_init__(self):
        if not (isinstance(self.n, int) and 1 <= self.n <= MAX_MONTE_CARLO):
            raise ArgumentError(f"needs 1 to {MAX_MONTE_CARLO:,} runs, got {self.n!r}", where="monte carlo runs")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise ArgumentError(f"must be an integer in [0, 2^63), got {self.seed!r}", where="seed")

    def __len__(self) -> int:
        return self.n

    def draw(self, design: Design, start: int, stop: int) -> list[Scenario]:
        """Scenarios ``start`` to ``stop - 1``."""
        return [sample_scenario(design, self.seed, k, self.ranges) for k in range(start, stop)]


def margin_rows(design: Design, autopilot) -> list[dict]:
    """The margin requirements, checked once on the linear loops at the design trim."""
    req = margin_requirements(design.requirements)
    if not req:
        return []
    return check_requirements(req, design_margins(design, autopilot).worst, where=design.path)


def failed_requirements(result: dict) -> list[str]:
    """Names of the requirements a run failed."""
    return [r["requirement"] for r in result["rows"] if not r["passed"]]


@dataclass
class CampaignResult:
    """The outcome of a verification campaign.

    Attributes
    ----------
    design : Design
    label : str
        What was flown (``scenario set steps``, ``monte carlo, 1000 runs, seed 0`` ...).
    runs : list of dict
        Per scenario, in order: ``scenario``, ``group``, ``index``, ``error``,
        ``metrics``, ``rows`` (requirement checks) and ``passed``.
    margins : list of dict
        The linear-margin requirement rows (checked once on the design trim).
    monte_carlo : bool
    """

    design: Design
    label: str
    runs: list
    margins: list = field(default_factory=list)
    monte_carlo: bool = False
    seed: int | None = None
    scenario_set: str | None = None
    replay: int | None = None

    def summary(self) -> dict:
        """Counts, pass rate with its 95 % Wilson interval, the margin verdict and the ten worst runs."""
        n = len(self.runs)
        k = sum(r["passed"] for r in self.runs)
        lo, hi = wilson(k, n)
        worst = sorted(self.runs, key=slack)[:10]
        return {
            "runs": n,
            "passed": k,
            "failed": n - k,
            "pass_rate": k / n if n else 0.0,
            "pass_rate_ci95": [lo, hi],
            "margins_passed": all(r["passed"] for r in self.margins),
            "all_passed": k == n and all(r["passed"] for r in self.margins),
            "worst": [
                {
                    "scenario": r["scenario"],
                    "index": r["index"],
                    "slack": slack(r),
                    "error": r["error"],
                    "failed": failed_requirements(r),
                }
                for r in worst
            ],
        }

    @property
    def passed(self) -> bool:
        """Every run and every margin requirement passed."""
        return self.summary()["all_passed"]

    def to_dict(self) -> dict:
        """What ``verify --json`` writes."""
        return {
            "design": self.design.name,
            "design_sha256": self.design.digest,
            "scenario_set": self.scenario_set,
            "seed": self.seed,
            "monte_carlo": len(self.runs) if self.monte_carlo else 0,
            "replay": self.replay,
            "results": [{**r, "passed": bool(r["passed"])} for r in self.runs],
            "margins": self.margins,
            "summary": self.summary(),
        }

    def to_json(self) -> str:
        return json.dumps(json_ready(self.to_dict()), indent=2, sort_keys=True) + "\n"

    def table(self, max_failed: int = 20) -> str:
        """The lines ``remus-control verify`` prints: one per scenario (failures only for Monte Carlo), margins, totals."""
        d = self.design
        s = self.summary()
        lines = [f"verify {d.name} ({d.method} {d.loop}) on the nonlinear 6-DOF model: {self.label}"]
        show = self.runs if not self.monte_carlo else [r for r in self.runs if not r["passed"]][:max_failed]
        for r in show:
            status = "PASS" if r["passed"] else "FAIL"
            why = r["error"] or ", ".join(failed_requirements(r))
            lines.append(f"  {status}  {r['scenario']:<44} {_figures_line(r, d.loops)}{'  <- ' + why if why else ''}")
        for r in self.margins:
            op = ">=" if r["kind"] == "min" else "<="
            verdict = "PASS" if r["passed"] else "FAIL"
            lines.append(f"  {verdict}  linear margin {r['metric']} = {format_value(r['value'])} {op} {r['bound']:g} {r['unit']}")
        lo, hi = s["pass_rate_ci95"]
        lines.append(
            f"{s['passed']}/{s['runs']} runs passed (pass rate {s['pass_rate']:.3f}, 95 % CI {lo:.3f}-{hi:.3f}); "
            f"margins {'PASS' if s['margins_passed'] else 'FAIL'}"
        )
        if self.monte_carlo:
            lines.append("worst runs (replay with --replay K --seed S):")
            for w in s["worst"][:5]:
                lines.append(f"  K={w['index']}  slack {w['slack']:.3g}  {w['error'] or ', '.join(w['failed']) or 'all met'}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        s = self.summary()
        rows = "".join(
            f"<tr><td>{html.escape(r['scenario'])}</td><td>{'PASS' if r['passed'] else 'FAIL'}</td>"
            f"<td>{html.escape(r['error'] or ', '.join(failed_requirements(r)))}</td></tr>"
            for r in self.runs[:50]
        )
        return (
            f"<p><b>{html.escape(self.design.name)}</b>: {html.escape(self.label)}: {s['passed']}/{s['runs']} passed, "
            f"margins {'PASS' if s['margins_passed'] else 'FAIL'}</p>"
            f"<table><tr><th>scenario</th><th>result</th><th>failed</th></tr>{rows}</table>"
        )


def _figures_line(result: dict, loops) -> str:
    m = result["metrics"]
    parts = []
    for loop in loops:
        unit = LOOPS[loop].unit
        if f"{loop}_settling_time_s" in m:
            parts.append(
                f"{loop}: settle {format_value(m[f'{loop}_settling_time_s'])} s, "
                f"overshoot {format_value(m[f'{loop}_overshoot_pct'])} %, "
                f"error {format_value(m[f'{loop}_error_{unit}'])} {unit}"
            )
    if m:
        parts.append(f"fin {format_value(m['fin_angle_deg'])} deg")
    return "; ".join(parts)
