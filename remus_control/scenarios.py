"""What a verification campaign flies: the scenario sets, the uncertainty box, Monte Carlo draws.

A :class:`Scenario` is one variation of a design's manoeuvre (SI units, radians;
``None`` keeps the design's value). The named sets (:func:`scenario_set`) are
deterministic; a Monte Carlo run or a worst-case candidate is a point of the design's
uncertainty box (:func:`uncertainty_box`, from its ``[uncertainty]`` section), turned
into a scenario by :func:`scenario_at`. Run ``k`` of seed ``s`` draws its point from
``numpy.random.default_rng([s, k])``: the same whatever the number of jobs, the
executor or the order, and ``--replay k`` flies it again. Every drawn value is kept
on the scenario (``draws``, file units) for the JSON and the reports.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from .designs import Design
from .errors import ArgumentError, UsageError
from .fileio import Exact
from .model import STATE_INDEX, STATE_NAMES
from .parameters import HYDRODYNAMIC

__all__ = [
    "at_speeds",
    "coefficients_only",
    "Scenario",
    "Axis",
    "MonteCarlo",
    "scenario_set",
    "uncertainty_box",
    "scenario_at",
    "sample_scenario",
    "SCENARIO_SETS",
    "check_set_name",
    "MAX_MONTE_CARLO",
    "DEPTH_STEPS_M",
    "HEADING_STEPS_DEG",
]

DEG = math.pi / 180
SCENARIO_SETS = ("nominal", "steps", "envelope", "default", "seed")
#: Largest Monte Carlo campaign one command runs (10 million runs: hours on a workstation, minutes on a cluster).
MAX_MONTE_CARLO = 10_000_000
#: Step sizes of the ``steps`` set, each up and down (small ones too: fin authority runs out there).
DEPTH_STEPS_M = (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0)
HEADING_STEPS_DEG = (2.0, 5.0, 10.0, 45.0, 90.0, 180.0)
#: The states an initial-condition disturbance perturbs, and the [uncertainty] keys that set them.
DISTURBED = {
    "v": "initial_v_m_s",
    "w": "initial_w_m_s",
    "q": "initial_q_deg_s",
    "r": "initial_r_deg_s",
    "phi": "initial_roll_deg",
}
#: The coefficient groups scaled together by coefficient uncertainty: one factor per equation.
GROUPS = ("X", "Y", "Z", "K", "M", "N")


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
    sensor_scale: float = 1.0  # the design's sensor noise times this (0: noise off)
    noise_seed: int = 0
    index: int | None = None
    delay: float | None = None  # computation delay, s
    speed_profile: tuple = ()  # ((t, commanded speed), ...): thrust steps to each speed's trim thrust
    draws: tuple = ()  # ((uncertainty axis, value in file units), ...) of a drawn scenario

    def to_dict(self) -> dict:
        d = asdict(self)
        d["overrides"] = dict(self.overrides)
        d["scales"] = dict(self.scales)
        d["draws"] = dict(self.draws)
        return d


def _step_scenarios(design: Design) -> list[Scenario]:
    """Every step size of each loop the design closes; a combined design holds the other axis (its step 0)
    in these, so each figure is that loop's (the nominal scenario flies both at once)."""
    out = []
    hold = {"depth_step": 0.0, "heading_step": 0.0} if len(design.loops) > 1 else {}
    if "depth" in design.loops:
        for dz in DEPTH_STEPS_M:
            for sgn in (1, -1):
                out.append(Scenario(f"depth step {sgn * dz:+g} m", "steps", **{**hold, "depth_step": sgn * dz}))
    if "heading" in design.loops:
        for dpsi in HEADING_STEPS_DEG:
            for sgn in (1, -1):
                out.append(Scenario(f"heading step {sgn * dpsi:+g} deg", "steps", **{**hold, "heading_step": sgn * dpsi * DEG}))
        for a, b in ((350, 20), (10, -20)):
            name = f"heading {a} -> {(a + b) % 360} deg (across north)"
            out.append(Scenario(name, "steps", **{**hold, "initial_heading": a * DEG, "heading_step": b * DEG}))
    return out


def _envelope_scenarios(design: Design, include_design_speed: bool) -> list[Scenario]:
    e = design.envelope
    label = f"envelope {e['speed_min_m_s']:g}-{e['speed_max_m_s']:g}"
    return [
        Scenario(f"speed {s:g} m/s ({label})", "envelope", speed=s)
        for s in design.envelope_speeds()
        if include_design_speed or abs(s - design.speed) > 1e-9
    ]


def at_speeds(scenarios: list[Scenario], speeds) -> list[Scenario]:
    """Each scenario flown at each of ``speeds`` (m/s; from that speed's own trim, named ``... at S m/s``).

    The time-domain requirements scale with the speed as the envelope's do
    (:func:`~remus_control.requirements.scale_requirements`): the steps set at the envelope's
    slowest speed is where the stern plane has least to manoeuvre with.
    """
    return [replace(sc, name=f"{sc.name} at {s:g} m/s", speed=float(s)) for s in speeds for sc in scenarios]


def check_set_name(name: str, error: type[Exception] = UsageError, where: str = "--scenarios") -> None:
    """Raise ``error`` naming the scenario sets unless ``name`` is one (the command line's flag by default)."""
    if name not in SCENARIO_SETS:
        raise error(f"unknown scenario set {name!r} (sets: {', '.join(SCENARIO_SETS)})", where=where)


def scenario_set(design: Design, name: str = "default") -> list[Scenario]:
    """The named deterministic scenario set.

    ``nominal``: the design's manoeuvre. ``steps``: plus every step size (depth 0.1, 0.25,
    0.5, 1, 2, 5, 10 m up and down; heading 2, 5, 10, 45, 90, 180 deg both ways and
    across north). ``envelope``: the manoeuvre at every speed of the design's envelope
    (flown from that speed's own trim). ``default``: the steps, the envelope, one sample of
    computation delay, a speed change (thrust stepped to 2 m/s at 15 s and to 1.25 m/s at 30 s,
    depth and heading held), fin misalignment +-2.5 deg on each fin, initial conditions (v, w,
    q, r, roll), the other published parameter sets, coefficients +-20 %, current 0.25 m/s
    from four directions, neutral and +1.5 lbf buoyancy, a 20 deg/s fin rate limit with
    0.1 s servo lag, sensor noise. ``seed``: ``default`` plus the seed paper's worst
    misalignment, +-5 deg on each fin.
    """
    check_set_name(name)
    if name == "envelope":
        return _envelope_scenarios(design, include_design_speed=True)
    out = [Scenario("nominal")]
    if name == "nominal":
        return out
    out += _step_scenarios(design)
    if name == "steps":
        return out
    out += _envelope_scenarios(design, include_design_speed=False)
    out.append(Scenario(f"computation delay one sample ({design.sample_time:g} s)", "delay", delay=design.sample_time))
    out.append(
        Scenario(
            f"speed {design.speed:g} -> 2 -> 1.25 m/s, depth and heading held",
            "speed",
            depth_step=0.0,
            heading_step=0.0,
            speed_profile=((0.0, design.speed), (15.0, 2.0), (30.0, 1.25)),
        )
    )
    offsets = [2.5] + ([5.0] if name == "seed" else [])
    for a in offsets:
        for sgn in (1, -1):
            out.append(Scenario(f"stern plane misaligned {sgn * a:+g} deg", "fins", fin_offset=(sgn * a * DEG, 0.0)))
            out.append(Scenario(f"rudder misaligned {sgn * a:+g} deg", "fins", fin_offset=(0.0, sgn * a * DEG)))
    ic = np.zeros(len(STATE_NAMES))
    ic[[STATE_INDEX[s] for s in DISTURBED]] = [0.1, 0.1, 5 * DEG, 5 * DEG, 10 * DEG]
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
    out.append(Scenario("sensor noise x2", "sensors", sensor_scale=2.0, noise_seed=1))
    return out


@dataclass(frozen=True)
class Axis:
    """One dimension of the uncertainty box: its name, range (file units) and the ``[uncertainty]`` key it comes from."""

    name: str
    low: float
    high: float
    key: str

    def value(self, unit: float) -> float:
        """The value at ``unit`` in [0, 1] along the axis."""
        return self.low + unit * (self.high - self.low)


def uncertainty_box(design: Design) -> list[Axis]:
    """The axes Monte Carlo draws along and the worst-case search explores (from ``design.uncertainty``).

    Speed, net buoyancy, one coefficient factor per equation (X, Y, Z, K, M, N: every
    hydrodynamic coefficient of that equation scaled by it), the two fins'
    misalignment, the current's speed and bearing, the servo lag, the computation delay,
    the sensor noise (a factor on the design's sensors), and the initial v, w, q, r and roll.
    """
    u = design.uncertainty
    axes = [Axis("speed_m_s", *u["speed_m_s"], "speed_m_s"), Axis("net_buoyancy_N", *u["net_buoyancy_N"], "net_buoyancy_N")]
    axes += [Axis(f"coefficients_{g}_pct", *u["coefficients_pct"], "coefficients_pct") for g in GROUPS]
    axes += [Axis(f"fin_offset_{f}_deg", *u["fin_offset_deg"], "fin_offset_deg") for f in ("delta_s", "delta_r")]
    axes += [Axis("current_m_s", *u["current_m_s"], "current_m_s"), Axis("current_bearing_deg", 0.0, 360.0, "current_m_s")]
    axes += [Axis("servo_lag_s", *u["servo_lag_s"], "servo_lag_s")]
    axes += [Axis("computation_delay_s", *u["computation_delay_s"], "computation_delay_s")]
    axes += [Axis("sensor_noise_scale", *u["sensor_noise_scale"], "sensor_noise_scale")]
    axes += [Axis(key, *u[key], key) for key in DISTURBED.values()]
    return axes


def coefficients_only(design: Design) -> dict:
    """``[uncertainty]`` ranges that leave only the hydrodynamic coefficients uncertain (``--coefficients-only``).

    Every other axis is pinned at the nominal run: the design speed, the design vehicle's
    net buoyancy (N), no misalignment, current, servo lag or initial disturbance, the
    design's computation delay and the sensors' own noise (scale 1). The envelope issue's
    worst-case target ("no failing point within +-20 % coefficients") is this box.
    """
    v = design.vehicle()
    pinned = {
        "speed_m_s": design.speed,
        "net_buoyancy_N": v.B - v.W,
        "computation_delay_s": design.computation_delay,
        "sensor_noise_scale": 1.0,
    }
    out = {key: [float(pinned.get(key, 0.0))] * 2 for key in design.uncertainty if key != "coefficients_pct"}
    out["coefficients_pct"] = list(design.uncertainty["coefficients_pct"])
    return out


def scenario_at(design: Design, point: dict, name: str, index: int | None = None, noise_seed: int = 0) -> Scenario:
    """The scenario at a point of the uncertainty box (axis name -> value in file units)."""
    W = design.vehicle().W
    scales = tuple((c, 1.0 + point[f"coefficients_{c[0]}_pct"] / 100.0) for c in HYDRODYNAMIC)
    x0 = np.zeros(len(STATE_NAMES))
    for state, key in DISTURBED.items():
        x0[STATE_INDEX[state]] = point[key] * (DEG if key.endswith(("deg_s", "deg")) else 1.0)
    cs, bearing = point["current_m_s"], point["current_bearing_deg"] * DEG
    delay = round(point["computation_delay_s"] / design.plant_dt) * design.plant_dt  # whole plant steps
    return Scenario(
        name,
        "monte-carlo",
        speed=point["speed_m_s"],
        fin_offset=(point["fin_offset_delta_s_deg"] * DEG, point["fin_offset_delta_r_deg"] * DEG),
        x0_offset=tuple(float(v) for v in x0),
        overrides=(("B", W + point["net_buoyancy_N"]),),
        scales=scales,
        current=(cs * math.cos(bearing), cs * math.sin(bearing), 0.0),
        servo_lag=point["servo_lag_s"],
        sensor_scale=point["sensor_noise_scale"],
        noise_seed=noise_seed,
        index=index,
        delay=min(delay, design.sample_time),
        draws=tuple((k, Exact(v)) for k, v in point.items()),
    )


def sample_scenario(design: Design, seed: int, k: int) -> Scenario:
    """Monte Carlo run ``k`` of seed ``seed``: a uniform point of the uncertainty box (reproducible)."""
    rng = np.random.default_rng([int(seed), int(k)])
    axes = uncertainty_box(design)
    units = rng.uniform(0.0, 1.0, len(axes))
    noise_seed = int(rng.integers(0, 2**31 - 1))
    return scenario_at(design, {a.name: a.value(v) for a, v in zip(axes, units)}, f"monte carlo {k}", k, noise_seed)


@dataclass(frozen=True)
class MonteCarlo:
    """``n`` Monte Carlo runs of seed ``seed``: run ``k`` is ``sample_scenario(design, seed, k)``.

    ``ranges`` overrides entries of the design's ``[uncertainty]`` (``--range KEY=LO:HI``).
    Nothing per run exists until a worker draws it, so a campaign of any size starts at
    once and holds only the chunks in flight.
    """

    n: int
    seed: int = 0
    ranges: tuple = ()  # ((uncertainty key, (low, high)), ...)

    def __post_init__(self):
        if not (isinstance(self.n, int) and 1 <= self.n <= MAX_MONTE_CARLO):
            raise ArgumentError(f"needs 1 to {MAX_MONTE_CARLO:,} runs, got {self.n!r}", where="monte carlo runs")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise ArgumentError(f"must be an integer in [0, 2^63), got {self.seed!r}", where="seed")

    def __len__(self) -> int:
        return self.n

    def draw(self, design: Design, start: int, stop: int) -> list[Scenario]:
        """Scenarios ``start`` to ``stop - 1``."""
        d = design.with_uncertainty(dict(self.ranges)) if self.ranges else design
        return [sample_scenario(d, self.seed, k) for k in range(start, stop)]
