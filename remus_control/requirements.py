"""Requirements: the table of what a design file may require, checking, scaling with the step, margins, scores.

One place for every rule about requirements: their names and units
(:data:`REQUIREMENTS`), which are linear margins (:data:`MARGIN_METRICS`), how time
bounds scale with a larger step and a lower speed (:func:`scale_requirements`), how a set of metrics is
checked (:func:`check_requirements`), how far a run is from failing (:func:`slack`),
the Wilson interval of a pass rate, and the penalty a tuner adds for each violation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .errors import DesignError

__all__ = [
    "REQUIREMENTS",
    "MARGIN_METRICS",
    "Margins",
    "check_requirements",
    "margin_requirements",
    "time_requirements",
    "scale_requirements",
    "scales_with_run",
    "bound_label",
    "slack",
    "binding_row",
    "row_margin",
    "wilson",
    "violation",
    "EITHER",
]

#: Requirement name -> (metric, "max" | "min", unit). A design file writes ``<metric>_max`` or ``<metric>_min``.
REQUIREMENTS: dict[str, tuple[str, str, str]] = {}
for _metric, _unit in [
    ("depth_overshoot_pct", "%"),
    ("depth_overshoot_m", "m"),
    ("depth_settling_time_s", "s"),
    ("depth_settling_time_2pct_s", "s"),
    ("depth_settling_time_5pct_s", "s"),
    ("depth_rise_time_s", "s"),
    ("depth_error_m", "m"),
    ("heading_overshoot_pct", "%"),
    ("heading_overshoot_deg", "deg"),
    ("heading_settling_time_s", "s"),
    ("heading_settling_time_2pct_s", "s"),
    ("heading_settling_time_5pct_s", "s"),
    ("heading_rise_time_s", "s"),
    ("heading_error_deg", "deg"),
    ("fin_angle_deg", "deg"),
    ("fin_saturated_time_s", "s"),
    ("fin_rate_deg_s", "deg/s"),
    ("fin_limit_cycle_deg", "deg"),
    ("fin_activity_deg", "deg"),
    ("heading_excursion_deg", "deg"),
    ("depth_excursion_m", "m"),
    ("roll_excursion_deg", "deg"),
    ("pitch_deg", "deg"),
]:
    REQUIREMENTS[f"{_metric}_max"] = (_metric, "max", _unit)
#: The linear-margin metrics (checked on the linear loops, not on a run).
MARGIN_METRICS = ("gain_margin_db", "phase_margin_deg", "disk_margin", "delay_margin_s")
for _metric, _unit in zip(MARGIN_METRICS, ("dB", "deg", "", "s")):
    REQUIREMENTS[f"{_metric}_min"] = (_metric, "min", _unit)
del _metric, _unit
#: Requirements a step meets when it meets either: overshoot in % of the step or in the loop's unit.
#: ``depth_overshoot_pct_max = 10`` with ``depth_overshoot_m_max = 0.05`` asks for max(10 %, 5 cm).
EITHER = {
    "depth_overshoot_pct_max": "depth_overshoot_m_max",
    "depth_overshoot_m_max": "depth_overshoot_pct_max",
    "heading_overshoot_pct_max": "heading_overshoot_deg_max",
    "heading_overshoot_deg_max": "heading_overshoot_pct_max",
}


@dataclass
class Margins:
    """The linear margins of a design's loops.

    Attributes
    ----------
    loops : dict
        Loop name -> :class:`~remus_control.analysis.LoopAnalysis`.
    worst : dict
        Each of :data:`MARGIN_METRICS` at its worst over the loops (``-inf`` when a
        loop's linear closed loop is unstable).
    """

    loops: dict
    worst: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.worst:
            worst = {k: math.inf for k in MARGIN_METRICS}
            for a in self.loops.values():
                for k in MARGIN_METRICS:
                    worst[k] = min(worst[k], getattr(a, k))
                if not a.closed_loop_stable:
                    worst = {k: -math.inf for k in MARGIN_METRICS}
                    break
            self.worst = worst

    @property
    def stable(self) -> bool:
        """Every loop's linear closed loop is internally stable."""
        return all(a.closed_loop_stable for a in self.loops.values())


def _is_margin(name: str) -> bool:
    return REQUIREMENTS[name][0] in MARGIN_METRICS


def margin_requirements(requirements: dict) -> dict:
    """The linear-margin requirements of a requirement table."""
    return {k: b for k, b in requirements.items() if _is_margin(k)}


def time_requirements(requirements: dict) -> dict:
    """The requirements a run's metrics are checked against (everything but the linear margins)."""
    return {k: b for k, b in requirements.items() if not _is_margin(k)}


def check_requirements(
    requirements: dict, metrics: dict, where: str = "design", fin_limit_deg: float | None = None
) -> list[dict]:
    """One row per requirement: name, metric, kind, bound, measured value, unit, passed.

    A margin requirement whose margin is not among ``metrics`` (a run's time-domain
    figures) is skipped, not an error; any other requirement missing from ``metrics``
    does not apply to what was flown, which is a :class:`DesignError` naming ``where``.
    A value that was never reached (NaN: e.g. never settled) fails. Of a pair in
    :data:`EITHER` given together, each row passes when either is met (its ``either``
    names the other) and its ``margin`` is the better of the two. Given the fin limit (deg), a
    fin-angle bound at or past it is marked ``enforced_by_actuator``: the servo never passes it.
    """
    rows = []
    for name, bound in requirements.items():
        metric, kind, unit = REQUIREMENTS[name]
        if metric not in metrics:
            if metric in MARGIN_METRICS:
                continue
            raise DesignError(f"requirement {name!r} does not apply to this manoeuvre", where=where)
        value = metrics[metric]
        if isinstance(value, float) and math.isnan(value):
            passed = False
        else:
            passed = value <= bound if kind == "max" else value >= bound
        rows.append(
            {
                "requirement": name,
                "metric": metric,
                "kind": kind,
                "bound": bound,
                "value": value,
                "unit": unit,
                "passed": bool(passed),
            }
        )
        if name == "fin_angle_deg_max" and fin_limit_deg is not None and bound >= fin_limit_deg:
            rows[-1]["enforced_by_actuator"] = True
    own = {r["requirement"]: (r["passed"], row_margin(r)) for r in rows}
    for r in rows:
        other = EITHER.get(r["requirement"])
        if other in own:
            r["either"] = other
            r["passed"] = bool(own[r["requirement"]][0] or own[other][0])
            r["margin"] = max(own[r["requirement"]][1], own[other][1])
    return rows


def scales_with_run(metric: str) -> bool:
    """True for a metric whose bound :func:`scale_requirements` lengthens for a larger step or a slower run: a
    time (``*_time_s``) but the fins' saturated time."""
    return metric.endswith("_time_s") and metric != "fin_saturated_time_s"


def bound_label(requirements: dict, metric: str, design_speed: float, sep: str = ", ") -> str | None:
    """A figure's legend for the design's bound on ``metric`` (None: it has none), with what else lets a run pass:
    an overshoot's other bound (:data:`EITHER`), and for a time (:func:`scales_with_run`), that it is the bound at
    ``design_speed`` (m/s), longer for slower runs; ``sep`` joins the parts. A run beyond the line may so have passed."""
    key = f"{metric}_max"
    if key not in requirements:
        return None
    parts = [f"requirement {requirements[key]:g}"]
    other = EITHER.get(key)
    if other in requirements:
        parts.append(f"or {requirements[other]:g} {REQUIREMENTS[other][2]}")
    if scales_with_run(metric):
        parts = [f"{parts[0]} at {design_speed:g} m/s", "longer when slower"]
    return sep.join(parts)


def scale_requirements(
    requirements: dict, design_steps: dict, steps: dict, design_speed: float | None = None, speed: float | None = None
) -> tuple[dict, float]:
    """The time-domain requirements of a run whose steps or speed differ from the design's, and the duration factor.

    A time bound (``*_time_s`` but the saturated time) of a loop scales with
    ``max(1, |step| / |design step|)``: pitch and fin rate limits make a larger step take
    proportionally longer; and with ``max(1, design_speed / speed)``: at the same pitch a
    slower vehicle changes depth proportionally slower (``z' = u sin(theta)``), at the same
    rudder it turns proportionally slower (``r = u / R``), and the fin moments that pitch
    and turn it fall with ``u^2``. A faster run keeps the design's bounds (its reference
    model's depth rate, not its speed, sets how fast it dives). ``design_steps`` and
    ``steps`` map loop name -> step (SI; None in ``steps`` keeps the design's); speeds in
    m/s (None: no speed scaling). Returns the scaled requirements (margins left out) and
    the largest factor (the run's duration scales with it).
    """
    slow = max(1.0, design_speed / speed) if design_speed and speed else 1.0
    factors = {}
    for loop, design_step in design_steps.items():
        step = steps.get(loop)
        factors[loop] = slow * (max(1.0, abs(step) / abs(design_step)) if step is not None and design_step else 1.0)
    out = {}
    for key, bound in time_requirements(requirements).items():
        metric = REQUIREMENTS[key][0]
        if scales_with_run(metric):
            loop = metric.split("_")[0]
            bound *= factors.get(loop, 1.0)
        out[key] = bound
    return out, max(factors.values(), default=1.0)


def row_margin(row: dict) -> float:
    """How far a requirement row is from its bound, normalised by the bound (negative: violated).

    A row of an :data:`EITHER` pair carries its combined ``margin`` (the better of the two). A row
    the actuator enforces (``enforced_by_actuator``: a fin-angle bound at the fin limit, which the
    servo never passes) is infinitely far from its bound: it would pin every saturating run's
    margin at 0 and blind the worst-case search to the requirements that can fail.
    """
    if row.get("enforced_by_actuator"):
        return math.inf
    if "margin" in row:
        return row["margin"]
    v, b = row["value"], row["bound"]
    if isinstance(v, float) and math.isnan(v):
        return -math.inf
    scale = abs(b) if b else 1.0
    return (b - v) / scale if row["kind"] == "max" else (v - b) / scale


def slack(result: dict) -> float:
    """Worst normalised distance of a run to a requirement bound (negative: violated); -inf for a failed run."""
    if result["error"]:
        return -math.inf
    return min((row_margin(r) for r in result["rows"]), default=math.inf)


def binding_row(result: dict) -> dict | None:
    """The requirement row of a run closest to (or furthest past) its bound, with the bound the run was judged by
    (scaled to its step and speed); None for a run that did not fly through or has no rows."""
    if result["error"] or not result["rows"]:
        return None
    return min(result["rows"], key=row_margin)


def violation(rows) -> float:
    """A tuner's penalty for requirement rows: 1 + 10 x the normalised excess of each violated one (10 for NaN)."""
    total = 0.0
    for row in rows:
        v = row["value"]
        if isinstance(v, float) and math.isnan(v):
            total += 10.0
        elif not row["passed"]:
            total += 1.0 + 10.0 * (-row_margin(row))
    return total


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a pass rate ``k / n``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))
