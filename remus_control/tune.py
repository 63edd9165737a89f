"""Automatic gain tuning against a design's requirements (scipy.optimize.differential_evolution).

Stage 1 searches the free parameters on the linear model (python-control): the
decoupled closed loop's step response and the loop margins at the plant input,
with each requirement a penalty. Stage 2 flies the best distinct candidates on the
nonlinear 6-DOF model over verification scenarios, refines the best of them there
(Nelder-Mead, requirements as penalties), and keeps the best candidate that meets
every requirement in every scenario. The result is a new design file (never written
over an existing one) whose header says how it was found.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np
from scipy.optimize import differential_evolution, minimize

from .analysis import (
    closed_loop_linear,
    frequency_response,
    internally_stable,
    loop_grid,
    loop_transfer,
    margins_from_response,
)
from .arguments import file_path
from .designs import Design, load_design
from .errors import ArgumentError, DesignError, OutputError, RemusControlError
from .fileio import output_file
from .frd_margins import disk_margins_frd
from .loops import LOOPS
from .metrics import step_figures
from .requirements import REQUIREMENTS, check_requirements, violation

__all__ = ["tune", "TuneResult", "linear_figures"]

#: The margins the linear stage computes (the disk margin only when a requirement asks for it: it is costly).
MARGINS = ("gain_margin_db", "phase_margin_deg", "delay_margin_s", "disk_margin")
#: Significant digits of the values ``tune`` writes (and judges: the rounded design is the one verified).
SIGNIFICANT = 4


@dataclass
class TuneResult:
    """Outcome of a tuning run.

    ``evaluations`` (linear) never exceeds the budget; ``start_failed`` lists what the
    starting design fails on the nonlinear stage; ``kept_start``: the start met every
    requirement and no candidate beat its objective, so nothing was written.
    """

    design: Design
    values: dict
    before: dict
    after: dict
    objective_before: float
    objective_after: float
    evaluations: int
    passed: bool
    binding: list = field(default_factory=list)
    path: Path | None = None
    nonlinear_evaluations: int = 0
    start_failed: list = field(default_factory=list)
    judged_on: str = ""
    kept_start: bool = False


def linear_figures(design: Design, autopilot=None) -> dict:
    """Step figures of the decoupled linear closed loop and margins at the plant input, per loop, flat.

    The margins as verification takes them: on the full 12-state model with the other loop closed (by the design's
    own law, or by a single-loop design's companion, the autopilot as it flies)."""
    ap = autopilot or design.build()
    flown = ap if len(design.loops) == 2 or autopilot is not None else design.build_flown()
    from .manoeuvre import flies_both_loops

    full = flies_both_loops(design, flown)
    v = design.vehicle()
    out: dict = {}
    for loop in design.loops:
        sub = ap if len(design.loops) == 1 else getattr(ap, loop)
        cl = closed_loop_linear(v, sub, loop)
        if not internally_stable(cl):
            out[f"{loop}_unstable"] = True
            continue
        spec = LOOPS[loop]
        step = spec.step(design.manoeuvre)
        n = int(round(design.manoeuvre["duration_s"] / ap.dt)) + 1
        t = np.arange(n) * ap.dt
        resp = control.forced_response(cl, t, np.full(n, step))
        y = np.asarray(resp.outputs[cl.find_output(spec.tracked)])
        u = np.asarray(resp.outputs[cl.find_output(spec.fin)])
        f = step_figures(t, y * spec.scale, 0.0, step * spec.scale, design.manoeuvre["settling_band_pct"], spec.band)
        out[f"{loop}_settling_time_s"] = f["settling_time_s"]
        out[f"{loop}_rise_time_s"] = f["rise_time_s"]
        out[f"{loop}_overshoot_pct"] = f["overshoot_pct"]
        trim_fin = sub.trim.u[spec.fin_index]
        out["fin_angle_deg"] = max(out.get("fin_angle_deg", 0.0), float(np.degrees(np.max(np.abs(u + trim_fin)))))
        # margins from frequency-response data (as analysis.analyse_loop, coarser grid; the disk margin only when required)
        L, _, _ = loop_transfer(v, flown, loop, full_model=True) if full else loop_transfer(v, sub, loop)
        w = loop_grid(L, ap.dt, 800)
        Lw = frequency_response(L, w, ap.dt)
        mg = margins_from_response(Lw, w)
        if "disk_margin_min" in design.requirements:
            mg["disk_margin"] = float(np.min(disk_margins_frd(Lw)[0]))
        for key in MARGINS:
            if key in mg:
                out[key] = min(out.get(key, math.inf), mg[key])
    return out


def _objective_value(design: Design, m: dict) -> float:
    obj = design.tune.get("objective", "settling_time")
    if obj == "settling_time":
        vals = [m.get(f"{lp}_settling_time_s", math.nan) for lp in design.loops]
        return sum(design.manoeuvre["duration_s"] * 2 if (v is None or math.isnan(v)) else v for v in vals)
    if obj == "overshoot":
        return sum(m.get(f"{lp}_overshoot_pct", 100.0) for lp in design.loops)
    return m.get("fin_angle_deg", 90.0) + m.get("fin_saturated_time_s", 0.0)


#: What the linear stage judges: the unsaturated loop's step shape and margins. Fin usage is
#: left to the nonlinear stage: a linear response to the design step ignores the saturation
#: and anti-windup that the real loop relies on.
LINEAR_JUDGES = ("overshoot_pct", "settling_time_s", "rise_time_s") + MARGINS


def _penalty(design: Design, m: dict) -> tuple[float, list]:
    """Sum of normalised requirement violations that the linear figures can judge, and which."""
    judged = {
        k: b for k, b in design.requirements.items() if REQUIREMENTS[k][0] in m and REQUIREMENTS[k][0].endswith(LINEAR_JUDGES)
    }
    rows = check_requirements(judged, m, where=design.path)
    return violation(rows), [r["requirement"] for r in rows if not r["passed"]]


def _space(free: dict):
    keys = list(free)
    logs = [lo > 0 for lo, hi in free.values()]
    bounds = [(math.log(lo), math.log(hi)) if lg else (lo, hi) for (lo, hi), lg in zip(free.values(), logs)]
    to_values = lambda z: {k: float(math.exp(x) if lg else x) for k, x, lg in zip(keys, z, logs)}  # noqa: E731
    return keys, bounds, to_values


#: The fewest runs a candidate's campaign flies on worker processes (a pool is forked for each candidate). Measured
#: with 2 workers against 1 (``farm-bench``, ``tune tests/data/heading_pid_poor.toml``, 2026-12-25): its 15-run
#: steps set 1.11x the wall time (1.63x the CPU); its 37-run default set 0.85x (1.33x); 41 Monte Carlo runs 0.93x
#: (1.44x); 121 runs 0.69x (1.19x).
POOLED_RUNS = 32


def tune(
    design_file: str | Path,
    out: str | Path | None = None,
    *,
    max_evaluations: int | None = None,
    seed: int = 0,
    scenarios: str = "steps",
    monte_carlo: int = 0,
    confirm: int = 6,
    refine: int = 30,
    force: bool = False,
    jobs: int = 1,
) -> TuneResult:
    """Tune the free parameters of a design (``[tune]`` section of its file).

    Parameters
    ----------
    design_file : path
    out : path, optional
        New design file (default ``<design>_tuned.toml`` beside it). An existing
        file is an error unless ``force``.
    max_evaluations : int, optional
        Linear-model evaluations (default the file's ``tune.max_evaluations``).
    seed : int
        Seed of the evolutionary search (results are reproducible).
    scenarios : str
        Verification scenario set of the nonlinear confirmation (``steps``, ``default``, ...).
    monte_carlo : int
        Judge the nonlinear stage on this many Monte Carlo runs (seed ``seed``) instead of
        ``scenarios``: a candidate passes when every run passes.
    confirm : int
        Best distinct linear candidates flown on the nonlinear model.
    refine : int
        Nonlinear evaluations of the Nelder-Mead refinement from the best of them.
    jobs : int
        Worker processes for each candidate's runs (:func:`~remus_control.verification.verify`: its margins
        are computed here meanwhile) when it flies at least :data:`POOLED_RUNS`; the result is the same for any number.
    """
    from .scenarios import MonteCarlo, scenario_set
    from .verification import verify

    design = load_design(file_path(design_file, "design_file", "a design file's path"))
    if not design.tune:
        raise DesignError("no [tune] section: say which parameters are free and their ranges", where=design.path)
    path_out = Path(out) if out else Path(design.path).with_name(f"{Path(design.path).stem}_tuned.toml")
    if path_out.exists() and not force:
        raise OutputError("exists; choose another --out or pass --force to replace it", where=str(path_out))
    output_file(path_out, "--out")  # checked before the search, not after it
    if max_evaluations is not None and not (isinstance(max_evaluations, int) and 5 <= max_evaluations <= 5000):
        raise ArgumentError(f"must be an integer in [5, 5000], got {max_evaluations!r}", where="max_evaluations")
    free = design.tune["free"]
    keys, bounds, to_values = _space(free)
    budget = max_evaluations or design.tune["max_evaluations"]
    history: list[tuple[float, dict]] = []

    class Spent(Exception):
        """The evaluation budget is used up (stops the search where it is)."""

    def linear_cost(z):
        if len(history) + failures[0] >= budget:
            raise Spent
        values = to_values(z)
        try:
            d = design.with_params(values)
            m = linear_figures(d)
        except RemusControlError:
            failures[0] += 1
            return 1e6
        if any(k.endswith("_unstable") for k in m):
            failures[0] += 1
            return 1e5
        pen, _ = _penalty(d, m)
        cost = _objective_value(d, m) + 100.0 * pen
        history.append((cost, values))
        return cost

    failures = [0]  # evaluations that gave no figures (an invalid or unstable candidate) count too
    # The population is popsize x dim (Latin hypercube: no rounding to a power of two, as Sobol
    # would); the generations are sized to the budget, and the count stops the search exactly at it.
    popsize = max(1, min(8, budget // (4 * len(keys))))
    maxiter = max(1, budget // (popsize * len(keys)) - 1)
    try:
        differential_evolution(
            linear_cost,
            bounds,
            seed=seed,
            popsize=popsize,
            maxiter=maxiter,
            polish=False,
            tol=0,
            init="latinhypercube",
            updating="immediate",
        )
    except Spent:
        pass
    n_linear = len(history) + failures[0]
    history.sort(key=lambda h: h[0])
    candidates, seen = [], set()
    for _cost, values in history:
        sig = tuple(round(values[k], 3) for k in keys)
        if sig not in seen:
            seen.add(sig)
            candidates.append(values)
        if len(candidates) >= confirm:
            break

    def nonlinear(d: Design):
        """Nominal figures, failed requirements, and a cost: objective + weighted violations."""
        # judged as it flies (with its companion holding the other axis), as `verify` judges it: a set's margins at
        # its speeds, a Monte Carlo's (after the nominal run) at the design trim
        if monte_carlo:
            flown = [*scenario_set(d, "nominal"), *MonteCarlo(monte_carlo, seed).draw(d, 0, monte_carlo)]
        else:
            flown = scenarios
        runs = len(flown) if monte_carlo else len(scenario_set(d, scenarios))
        campaign = verify(d, flown, jobs=jobs if runs >= POOLED_RUNS else 1)
        results, margins = campaign.runs, campaign.margins
        nominal = results[0]["metrics"]
        failed = [r["requirement"] for res in results for r in res["rows"] if not r["passed"]]
        failed += [f"{res['scenario']}: {res['error']}" for res in results if res["error"] and res["status"] != "INFEASIBLE"]
        failed += [r["requirement"] for r in margins if not r["passed"]]
        errors = sum(10.0 for res in results if res["status"] == "ERROR")
        penalty = errors + violation([r for res in results for r in res["rows"]] + margins)
        return nominal, failed, _objective_value(d, nominal) + 100.0 * penalty

    before_m, before_failed, _ = nonlinear(design)
    obj_before = _objective_value(design, before_m)
    best = None  # (objective, values, metrics) of the best candidate meeting every requirement
    binding_count: dict[str, int] = {}
    evaluated: list[tuple[float, dict]] = []

    def consider(values: dict) -> float:
        nonlocal best
        values = rounded(values)  # what would be written is what is judged
        try:
            d = design.with_params(values)
            m, failed, cost = nonlinear(d)
        except RemusControlError:
            return 1e6
        for f in failed:
            binding_count[f] = binding_count.get(f, 0) + 1
        score = _objective_value(d, m)
        if not failed and (best is None or score < best[0]):
            best = (score, values, m)
        evaluated.append((cost, values))
        return cost

    start = {k: design.param(k) for k in keys}
    if all(v is not None for v in start.values()):
        candidates.insert(0, start)  # the start competes: a tuned file is never worse than it
    for values in candidates:
        consider(values)
    # refine the best nonlinear candidate on the nonlinear scenarios themselves (Nelder-Mead)
    if evaluated and refine > 0:
        start = min(evaluated, key=lambda e: e[0])[1]
        lo = np.array([b[0] for b in bounds])
        hi = np.array([b[1] for b in bounds])
        z0 = np.array([math.log(start[k]) if free[k][0] > 0 else start[k] for k in keys])
        minimize(
            lambda z: consider(to_values(np.clip(z, lo, hi))),
            z0,
            method="Nelder-Mead",
            options={"maxfev": refine, "xatol": 1e-3, "fatol": 1e-3, "initial_simplex": None},
        )
    n_nonlinear = len(evaluated)
    judged_on = f"{monte_carlo} Monte Carlo runs (seed {seed})" if monte_carlo else f"the '{scenarios}' scenarios"
    common = {"start_failed": sorted(set(before_failed)), "judged_on": judged_on, "nonlinear_evaluations": n_nonlinear}
    if best is None:
        binding = sorted(binding_count, key=lambda k: -binding_count[k])
        return TuneResult(design, {}, before_m, {}, obj_before, math.nan, n_linear, False, binding, **common)
    score, values, m = best
    if not before_failed and score >= obj_before:  # the start meets everything and nothing beat it: keep it
        return TuneResult(design, {}, before_m, before_m, obj_before, obj_before, n_linear, True, [], kept_start=True, **common)
    tuned = design.with_params(values)
    _write(design, tuned, values, path_out, n_linear, n_nonlinear, seed, judged_on, obj_before, score)
    return TuneResult(tuned, values, before_m, m, obj_before, score, n_linear, True, [], path_out, **common)


def rounded(values: dict, digits: int = SIGNIFICANT) -> dict:
    """Parameter values rounded to ``digits`` significant digits (what a person reads and writes)."""
    return {k: float(f"{v:.{digits}g}") for k, v in values.items()}


def _write(
    design: Design,
    tuned: Design,
    values: dict,
    path: Path,
    n: int,
    n_nl: int,
    seed: int,
    judged_on: str,
    before: float,
    after: float,
) -> None:
    import tomli_w

    from .fileio import atomic_write

    raw = dict(tuned.raw)
    raw["name"] = f"{design.name}_tuned"
    stamp = datetime.date.today().isoformat()
    lines = [
        f"# Tuned by `remus-control tune` from {Path(design.path).name} on {stamp}.",
        f"# Stage 1: scipy differential_evolution (seed {seed}) over {', '.join(values)} on the linear",
        f"# decoupled model, {n} evaluations, requirements as penalties; stage 2: the best candidates flown",
        f"# on the nonlinear 6-DOF model over {judged_on} and refined there by Nelder-Mead",
        f"# ({n_nl} nonlinear evaluations); rounded to {SIGNIFICANT} significant digits, this one meets every",
        "# requirement in every run.",
        f"# Objective ({design.tune['objective']}): {before:.4g} before, {after:.4g} after (nonlinear, nominal manoeuvre).",
        "# Tuned values: " + ", ".join(f"{k} = {v:.6g}" for k, v in values.items()),
        "",
    ]
    text = "\n".join(lines) + tomli_w.dumps(raw)
    atomic_write(path, lambda fh: fh.write(text))
    load_design(path)  # the file must load back as a valid design
