"""Verification campaigns on the nonlinear 6-DOF model: flying scenarios, the margins, the typed result.

A campaign flies a design, as it flies (with its companion holding the axis it leaves
free), against :class:`~remus_control.scenarios.Scenario` s and checks the design's
requirements in every one. Time requirements scale with the step when a scenario's step
is larger than the design's (pitch and fin rate limits make a larger step take
proportionally longer); the linear-margin requirements are checked on the linear
loops: at the design trim, and for the ``default`` and ``envelope`` sets at every
speed of the design's envelope, each at its own trim with the design's gains.

A run ends in one of four states: ``PASS``, ``FAIL`` (a requirement is not met),
``INFEASIBLE`` (the run's start has no admissible trim: no steady condition exists
within the actuator limits; the fin it would need is in the message) or ``ERROR`` (it
diverged or a solver failed, which is a failure). INFEASIBLE is listed apart from FAIL
and counts as a failure only when the campaign is ``strict``. Running the scenarios,
in this process or on workers, is :mod:`remus_control.executors`.
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field

from .actuators import Actuator, Environment
from .designs import Design
from .errors import ArgumentError, RemusControlError, TrimError
from .fileio import json_ready
from .flights import drive, drive_many
from .formatting import format_value
from .loops import LOOPS
from .manoeuvre import FLOWN_SPEED_METRIC, RESERVE_METRIC, design_margins, flies_both_loops, manoeuvre_flight
from .requirements import binding_row, check_requirements, margin_requirements, scale_requirements, slack, wilson
from .scenarios import Scenario
from .vehicle import load_vehicle

__all__ = [
    "CampaignResult",
    "reserve_bins",
    "scenario_requirements",
    "fly_run",
    "fly_many",
    "fly",
    "margin_rows",
    "failed_requirements",
    "STATUSES",
    "MARGIN_SETS",
]

#: What a run can end in.
STATUSES = ("PASS", "FAIL", "INFEASIBLE", "ERROR")
#: Scenario sets whose margins are checked across the design's speed envelope (the others: at the design trim).
MARGIN_SETS = ("default", "envelope", "seed")


def scenario_requirements(design: Design, sc: Scenario, flown_speed: float | None = None) -> tuple[dict, float]:
    """The design's time-domain requirements scaled to the scenario's steps and speed, and the duration factor.

    The speed is the scenario's (the slowest of a speed profile; the design's when it has none),
    or ``flown_speed`` (m/s) where the run flew faster than that (``flown_speed_m_s``): a run
    is judged at the speed it flew, whose bounds are never looser.
    """
    design_steps = {loop: LOOPS[loop].step(design.manoeuvre) for loop in LOOPS}
    steps = {"depth": sc.depth_step, "heading": sc.heading_step}
    speeds = [s for _, s in sc.speed_profile] or [sc.speed if sc.speed is not None else design.speed]
    speed = max(min(speeds), flown_speed) if flown_speed is not None else min(speeds)
    return scale_requirements(design.requirements, design_steps, steps, design.speed, speed)


def fly_run(design: Design, autopilot, sc: Scenario, closest_trim: bool = True):
    """Build the scenario's plant, actuator, sensors and current and fly it (a :class:`RunResult`).

    ``closest_trim=False``: a plant with no admissible trim raises its TrimError without the
    search for the closest admissible point (:func:`fly` keeps only the error's detail).
    """
    return drive(run_flight(design, autopilot, sc, closest_trim))


def run_flight(design: Design, autopilot, sc: Scenario, closest_trim: bool = True):
    """:func:`fly_run` as a flight generator (:func:`~remus_control.manoeuvre.manoeuvre_flight`)."""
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
    return (
        yield from manoeuvre_flight(
            design,
            autopilot=autopilot,
            vehicle=plant,
            depth_step=sc.depth_step,
            heading_step=sc.heading_step,
            initial_heading=sc.initial_heading,
            speed=sc.speed,
            x0_offset=sc.x0_offset,
            actuator=act,
            sensors=design.sensors.with_seed(sc.noise_seed, sc.sensor_scale),
            environment=Environment(tuple(sc.current)),
            duration=design.manoeuvre["duration_s"] * factor,
            delay=sc.delay,
            speed_profile=sc.speed_profile or None,
            closest_trim=closest_trim,
        )
    )


def fly(design: Design, autopilot, sc: Scenario) -> dict:
    """Fly one scenario: its status, figures and requirement rows (``error`` says why it did not run through)."""
    return drive(fly_flight(design, autopilot, sc))


def fly_many(design: Design, autopilot, scenarios) -> list[dict]:
    """:func:`fly` of each scenario, in order, their compiled loops run side by side (:func:`~remus_control.flights.drive_many`).

    The same results, bit for bit, as flying them one after another.
    """
    return drive_many(fly_flight(design, autopilot, sc) for sc in scenarios)


def fly_flight(design: Design, autopilot, sc: Scenario):
    """:func:`fly` as a flight generator (:func:`run_flight`)."""
    out = {
        "scenario": sc.name,
        "group": sc.group,
        "index": sc.index,
        "status": "ERROR",
        "error": "",
        "metrics": {},
        "rows": [],
        "passed": False,
        "draws": dict(sc.draws),
        "noise_seed": sc.noise_seed,
    }
    try:
        res = yield from run_flight(design, autopilot, sc, closest_trim=False)
        req, _ = scenario_requirements(design, sc, res.metrics.get(FLOWN_SPEED_METRIC))
        out["metrics"] = res.metrics
        out["rows"] = check_requirements(req, res.metrics, where=design.path, fin_limit_deg=design.actuator["fin_limit_deg"])
        out["passed"] = all(r["passed"] for r in out["rows"])
        out["status"] = "PASS" if out["passed"] else "FAIL"
    except TrimError as exc:  # no steady condition within the actuator limits: INFEASIBLE, not FAIL
        out["status"] = "INFEASIBLE"
        out["error"] = f"no admissible trim: {exc.detail}"
    except RemusControlError as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out


def margin_rows(design: Design, autopilot, speeds=None) -> list[dict]:
    """The margin requirements, checked on the linear loops: at the design trim, or at each of ``speeds``.

    The loops of the autopilot as it flies (a single-loop design's with its companion; see
    :func:`~remus_control.manoeuvre.design_margins`). At another speed the plant is
    linearised at that speed's own trim and the design's gains are kept. A speed with no
    admissible trim gives one ``INFEASIBLE`` row that names the fin it would need.
    """
    from .trim import trim

    req = margin_requirements(design.requirements)
    if not req:
        return []
    own = autopilot if flies_both_loops(design, autopilot) else design.build_flown()  # a single loop as it flies
    if speeds is None:
        rows = check_requirements(req, design_margins(design, own).worst, where=design.path)
        return [{**r, "speed": design.speed, "status": "PASS" if r["passed"] else "FAIL"} for r in rows]
    out = []
    vehicle = design.vehicle()
    for s in speeds:
        try:
            tp = trim(vehicle, s, depth=own.trim.x[LOOPS["depth"].tracked_index])
        except TrimError as exc:
            error = f"no admissible trim: {exc.detail}"
            out.append({"requirement": "trim", "speed": s, "status": "INFEASIBLE", "passed": False, "error": error})
            continue
        rows = check_requirements(req, design_margins(design, own, plant_trim=tp).worst, where=design.path)
        out += [{**r, "speed": s, "status": "PASS" if r["passed"] else "FAIL"} for r in rows]
    return out


#: Edges (deg) of the bins :func:`reserve_bins` counts runs in.
RESERVE_EDGES = (1.0, 2.0)


def reserve_bins(runs: list[dict]) -> dict[str, dict[str, int]]:
    """``runs`` by the fin left at their trim (``< 1``, ``1-2``, ``>= 2`` deg): how many, and how many FAILed.

    Runs without the figure (an ERROR before the flight) are left out.
    """
    lo, hi = RESERVE_EDGES
    out = {
        f"< {lo:g}": {"runs": 0, "failed": 0},
        f"{lo:g}-{hi:g}": {"runs": 0, "failed": 0},
        f">= {hi:g}": {"runs": 0, "failed": 0},
    }
    for r in runs:
        if RESERVE_METRIC in r.get("metrics", {}):
            v = r["metrics"][RESERVE_METRIC]
            b = out[f"< {lo:g}" if v < lo else f"{lo:g}-{hi:g}" if v < hi else f">= {hi:g}"]
            b["runs"] += 1
            b["failed"] += r["status"] == "FAIL"
    return out


def flown_faster(runs: list[dict]) -> int:
    """How many of the Monte Carlo ``runs`` flew faster than drawn (``[reference] fin_reserve_deg``: propulsion.py)."""
    return sum(
        r.get("metrics", {}).get(FLOWN_SPEED_METRIC, 0.0) > r.get("draws", {}).get("speed_m_s", math.inf) + 1e-12 for r in runs
    )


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
        Per scenario, in order: ``scenario``, ``group``, ``index``, ``status``, ``error``,
        ``metrics``, ``rows`` (requirement checks), ``passed``, ``draws``.
    margins : list of dict
        The linear-margin requirement rows (with the ``speed`` they were checked at).
    monte_carlo : bool
    strict : bool
        INFEASIBLE counts as a failure.
    """

    design: Design
    label: str
    runs: list
    margins: list = field(default_factory=list)
    monte_carlo: bool = False
    seed: int | None = None
    scenario_set: str | None = None
    replay: int | None = None
    strict: bool = False
    extra: dict = field(default_factory=dict)

    def counts(self) -> dict:
        """How many runs ended in each status."""
        return {s: sum(r["status"] == s for r in self.runs) for s in STATUSES}

    def judged(self) -> tuple[int, bool]:
        """The runs judged (all when strict, else those with an admissible trim), and whether a margin speed was
        (True without margin rows). Nothing judged is nothing verified: such a campaign does not pass."""
        infeasible = sum(r["status"] == "INFEASIBLE" for r in self.runs)
        checked = not self.margins or any(r["status"] != "INFEASIBLE" for r in self.margins)
        return len(self.runs) - (0 if self.strict else infeasible), checked

    def listed(self, most: int | None = None) -> list:
        """The runs :meth:`table` lists: every run of a scenario set; a Monte Carlo's failed ones, the first ``most``."""
        return self.runs if not self.monte_carlo else [r for r in self.runs if not r["passed"]][:most]

    def summary(self) -> dict:
        """Counts by status, pass rate (of the feasible runs; of all when strict) with its 95 % Wilson
        interval, the margin verdict and the ten worst runs."""
        c = self.counts()
        n = len(self.runs)
        k = c["PASS"]
        judged, checked = self.judged()
        lo, hi = wilson(k, judged)
        feasible = [r for r in self.runs if r["status"] != "INFEASIBLE"]
        worst = sorted(feasible, key=slack)[:10]
        margins_ok = checked and all(r["passed"] or (r["status"] == "INFEASIBLE" and not self.strict) for r in self.margins)
        return {
            "runs": n,
            "passed": k,
            "failed": c["FAIL"] + c["ERROR"],
            "infeasible": c["INFEASIBLE"],
            "pass_rate": k / judged if judged else 0.0,
            "pass_rate_ci95": [lo, hi],
            "margins_passed": margins_ok,
            "all_passed": judged > 0 and k == judged and margins_ok,
            "fin_reserve_bins": reserve_bins(feasible),
            "flown_faster": flown_faster(feasible),
            "worst": [
                {
                    "scenario": r["scenario"],
                    "index": r["index"],
                    "slack": slack(r),
                    "error": r["error"],
                    "failed": failed_requirements(r),
                    "draws": r.get("draws", {}),
                }
                for r in worst
            ],
        }

    @property
    def passed(self) -> bool:
        """Every judged run and every margin requirement passed."""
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
            "strict": self.strict,
            "uncertainty": self.design.uncertainty,
            "results": [{**r, "passed": bool(r["passed"])} for r in self.runs],
            "margins": self.margins,
            "summary": self.summary(),
            **self.extra,
        }

    def to_json(self) -> str:
        return json.dumps(json_ready(self.to_dict()), indent=2, sort_keys=True) + "\n"

    def table(self, max_failed: int = 20) -> str:
        """The lines ``remus-control verify`` prints: one per scenario (failures only for Monte Carlo), margins, totals."""
        d = self.design
        s = self.summary()
        lines = [f"verify {d.name} ({d.method} {d.loop}) on the nonlinear 6-DOF model: {self.label}"]
        for r in self.listed(max_failed):
            why = r["error"] or ", ".join(failed_requirements(r))
            lines.append(f"  {r['status']:<10} {r['scenario']:<44} {_figures_line(r, d.loops)}{'  <- ' + why if why else ''}")
        for r in self.margins:
            at = f" at {r['speed']:g} m/s" if r.get("speed") is not None else ""
            if r["status"] == "INFEASIBLE":
                lines.append(f"  {'INFEASIBLE':<10} linear margins{at}: {r['error']}")
                continue
            op = ">=" if r["kind"] == "min" else "<="
            value = f"{format_value(r['value'])} {op} {r['bound']:g} {r['unit']}"
            lines.append(f"  {r['status']:<10} linear margin {r['metric']}{at} = {value}")
        lo, hi = s["pass_rate_ci95"]
        infeasible = f", {s['infeasible']} infeasible{' (counted as failures: --strict)' if self.strict else ''}"
        judged, checked = self.judged()
        lines.append(
            f"{s['passed']}/{s['runs']} runs passed{infeasible if s['infeasible'] else ''} (pass rate {s['pass_rate']:.3f}, "
            f"95 % CI {lo:.3f}-{hi:.3f}){'; no run judged, nothing verified' if not judged else ''}; "
            f"margins {'PASS' if s['margins_passed'] else 'FAIL'}{'' if checked else ' (none checked: no admissible trim)'}"
        )
        if self.monte_carlo and s["failed"]:
            bins = ", ".join(f"{label} deg {b['failed']} of {b['runs']}" for label, b in s["fin_reserve_bins"].items())
            lines.append(f"failed by the fin left at the run's trim ({RESERVE_METRIC}): {bins}")
        if self.monte_carlo and s["flown_faster"]:
            lines.append(
                f"flown faster than drawn, short of fin at the start ([reference] fin_reserve_deg): {s['flown_faster']} runs"
            )
        if self.monte_carlo:
            lines.append("worst runs (replay with --replay K --seed S):")
            by_index = {r["index"]: r for r in self.runs}
            for w in s["worst"][:5]:
                row = binding_row(by_index[w["index"]])
                closest = (
                    f"; closest {row['requirement']} {format_value(row['value'])} / {format_value(row['bound'])} {row['unit']}"
                    if row is not None and not w["error"]
                    else ""
                )
                lines.append(
                    f"  K={w['index']}  slack {w['slack']:.3g}  {w['error'] or ', '.join(w['failed']) or 'all met'}{closest}"
                )
        return "\n".join(lines)

    def replay_run(self, k: int):
        """Fly Monte Carlo run ``k`` of this campaign again, alone: its :class:`~remus_control.manoeuvre.RunResult`.

        The trajectory behind a run's figures (``.trajectory``, ``.plot()``), as ``verify --replay K
        --seed S`` flies it: the same draws, noise and metrics. A draw with no admissible trim
        raises its :class:`~remus_control.errors.TrimError`.
        """
        from .scenarios import sample_scenario

        if not self.monte_carlo or self.seed is None:
            raise ArgumentError("replays a Monte Carlo campaign's run (this one flew scenarios)", where="replay_run")
        if not (isinstance(k, int) and 0 <= k < len(self.runs)):
            raise ArgumentError(f"must be a run of this campaign, 0 to {len(self.runs) - 1}, got {k!r}", where="replay_run")
        return fly_run(self.design, self.design.build_flown(), sample_scenario(self.design, self.seed, k))

    def plot(self):
        """Histograms of the key figures over the runs, with the requirement bounds (a matplotlib figure).

        What ``verify --out`` writes as ``<design>_histograms.png``
        (:func:`~remus_control.campaign_figures.histograms`).
        """
        from .campaign_figures import histograms

        return histograms(self.design, self.runs)

    def _repr_html_(self) -> str:
        """A notebook's view: the verdict, the counts, and the runs as :meth:`table` lists them (a Monte Carlo's failures)."""
        s = self.summary()
        shown = self.listed()
        rows = "".join(
            f"<tr><td>{html.escape(r['scenario'])}</td><td>{r['status']}</td>"
            f"<td>{html.escape(r['error'] or ', '.join(failed_requirements(r)))}</td></tr>"
            for r in shown[:50]
        )
        return (
            f"<p><b>{html.escape(self.design.name)} {'PASS' if s['all_passed'] else 'FAIL'}</b>: {html.escape(self.label)}: "
            f"{s['passed']}/{s['runs']} passed, {s['infeasible']} infeasible, margins {'PASS' if s['margins_passed'] else 'FAIL'}"
            f"{'' if len(shown) <= 50 else f' (the first 50 of {len(shown)} listed)'}</p>"
            f"<table><tr><th>scenario</th><th>result</th><th>failed</th></tr>{rows}</table>"
        )


def _figures_line(result: dict, loops) -> str:
    m = result["metrics"]
    parts = []
    for loop in loops:
        unit = LOOPS[loop].unit
        if f"{loop}_settling_time_s" in m:
            settle = m[f"{loop}_settling_time_s"]  # NaN (or JSON's "nan"): never settles
            settle = "never settles" if format_value(settle, symbols=True) == "never" else f"settle {format_value(settle)} s"
            parts.append(
                f"{loop}: {settle}, "
                f"overshoot {format_value(m[f'{loop}_overshoot_pct'])} % ({format_value(m[f'{loop}_overshoot_{unit}'])} {unit}), "
                f"error {format_value(m[f'{loop}_error_{unit}'])} {unit}"
            )
    if m:
        reserve = f" ({format_value(m[RESERVE_METRIC])} deg left at trim)" if RESERVE_METRIC in m else ""
        parts.append(f"fin {format_value(m['fin_angle_deg'])} deg{reserve}")
    return "; ".join(parts)
