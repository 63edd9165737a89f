"""Worst-case search: the point of the uncertainty box that comes closest to, or furthest past, a requirement.

Falsification in the manner of S-TaLiRo and Breach: the objective of a point of the
design's uncertainty box (:func:`~remus_control.scenarios.uncertainty_box`, the same box
the Monte Carlo draws from) is the signed robustness margin of its run, the smallest
normalised distance of any requirement to its bound (negative: violated;
:func:`~remus_control.requirements.slack`). scipy's ``differential_evolution``
minimises it, seeded (the same seed gives the same search), its population evaluated
on a process pool like a Monte Carlo campaign. A point with no admissible trim is not a
controller failure and scores :data:`INFEASIBLE_SCORE`. The search is compared with a
Monte Carlo campaign of the same budget; its worst point comes back with its draws, so
:func:`~remus_control.scenarios.scenario_at` flies it again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats.qmc import LatinHypercube

from .arguments import file_path
from .campaign import fly
from .designs import Design, load_design
from .errors import ArgumentError, DesignError
from .fileio import Exact
from .requirements import binding_row, slack
from .scenarios import scenario_at, uncertainty_box

__all__ = ["WorstCase", "worst_case", "INFEASIBLE_SCORE", "MAX_BUDGET"]

#: The objective of a point whose start has no admissible trim (worse than no violation, better than none found).
INFEASIBLE_SCORE = 10.0
#: The most runs one search may fly.
MAX_BUDGET = 100_000


@lru_cache(maxsize=4)
def _context(path: str, digest: str, ranges: tuple):
    d = load_design(path)
    if d.digest != digest:
        raise DesignError("the design file changed during the search", where=path)
    if ranges:
        d = d.with_uncertainty(dict(ranges))
    return d, d.build_flown(), uncertainty_box(d)


def _point(box, units) -> dict:
    return {a.name: a.value(float(u)) for a, u in zip(box, units)}


def _objective(units, path: str, digest: str, ranges: tuple, noise_seed: int) -> float:
    """The signed robustness margin of the run at ``units`` (a point of the unit cube), for the optimiser."""
    design, ap, box = _context(path, digest, ranges)
    run = fly(design, ap, scenario_at(design, _point(box, units), "worst-case candidate", noise_seed=noise_seed))
    s = slack(run)
    if run["status"] == "INFEASIBLE" or s == math.inf:  # no trim there, or nothing to judge
        return INFEASIBLE_SCORE
    return float(max(s, -1e6))  # a diverged run (-inf) is the worst a finite optimiser can be told


@dataclass
class WorstCase:
    """The outcome of a worst-case search.

    Attributes
    ----------
    point : dict
        The worst point found (uncertainty axis -> value, file units).
    run : dict
        Its run (as a campaign's: status, metrics, requirement rows, draws).
    margin : float
        Its signed robustness margin (negative: a requirement is violated there).
    binding : str
        The requirement closest to (or furthest past) its bound there.
    evaluations : int
        Runs the search flew.
    noise_seed : int
        Seed of the sensor noise of every run of the search (``scenario_at(..., noise_seed=)`` flies it again).
    monte_carlo : dict
        The worst run of a Monte Carlo campaign of the same budget and seed: ``margin``,
        ``index``, ``binding``, ``failed`` (how many of its runs failed).
    """

    design: Design
    point: dict
    run: dict
    margin: float
    binding: str
    evaluations: int
    seed: int
    budget: int
    noise_seed: int = 0
    monte_carlo: dict = field(default_factory=dict)

    @property
    def found_failure(self) -> bool:
        return self.margin < 0

    @property
    def judged(self) -> bool:
        """False when the worst point found has no admissible trim: no point the search flew could be judged (an
        INFEASIBLE one scores :data:`INFEASIBLE_SCORE`, above any judged run's margin), so nothing was verified."""
        return self.run.get("status") != "INFEASIBLE"

    @property
    def passed(self) -> bool:
        """No violating point found, among points that were judged."""
        return self.judged and not self.found_failure

    def to_dict(self) -> dict:
        return {
            "worst_case": {
                "budget": self.budget,
                "seed": self.seed,
                "evaluations": self.evaluations,
                "margin": self.margin,
                "binding": self.binding,
                "point": {k: Exact(v) for k, v in self.point.items()},
                "noise_seed": self.noise_seed,
                "run": self.run,
                "monte_carlo_same_budget": self.monte_carlo,
            }
        }

    def table(self) -> str:
        mc = self.monte_carlo
        verdict = (
            "FAIL: a violating point exists"
            if self.found_failure
            else "no violating point found"
            if self.judged
            else "FAIL: nothing judged, no point the search flew had an admissible trim"
        )
        lines = [
            f"worst-case search of {self.design.name}: differential evolution, {self.evaluations} runs, seed {self.seed}",
            f"  worst point: margin {self.margin:+.4g} ({self.binding}) -> {verdict}",
            "  " + ", ".join(f"{k} = {v:.4g}" for k, v in self.point.items()),
        ]
        if mc:
            lines.append(
                f"  Monte Carlo, same budget ({mc['runs']} runs, seed {self.seed}): worst margin {mc['margin']:+.4g} "
                f"(run {mc['index']}, {mc['binding']}); {mc['failed']} failed"
            )
        return "\n".join(lines)


def _binding(run: dict) -> str:
    if run["status"] == "INFEASIBLE" or run["error"]:
        return run["error"] or run["status"]
    row = binding_row(run)
    return row["requirement"] if row is not None else "none"


def _map(jobs: int):
    if jobs <= 1:
        return None, 1
    from .executors import process_pool

    pool = process_pool(jobs)
    return pool, pool.map


def worst_case(
    design_file,
    *,
    budget: int = 200,
    seed: int = 0,
    jobs: int = 1,
    ranges: dict | None = None,
    compare_monte_carlo: bool = True,
) -> WorstCase:
    """Search the design's uncertainty box for the run with the smallest robustness margin.

    Parameters
    ----------
    design_file : path
    budget : int
        Runs the search may fly (the population and the generations are sized to it).
    seed : int
        Seed of the search and of the sensor noise (the same seed gives the same result).
    jobs : int
        Worker processes evaluating the population.
    ranges : dict, optional
        ``[uncertainty]`` ranges to change, file units (``--range``).
    compare_monte_carlo : bool
        Also fly a Monte Carlo campaign of the same budget and seed and report its worst run.
    """
    if not (isinstance(budget, int) and 10 <= budget <= MAX_BUDGET):
        raise ArgumentError(f"must be an integer in [10, {MAX_BUDGET:,}], got {budget!r}", where="budget")
    design = load_design(file_path(design_file, "design_file", "a design file's path"))
    path, digest = str(Path(design_file).resolve()), design.digest
    rng = tuple(sorted((k, tuple(v)) for k, v in (ranges or {}).items()))
    d, ap, box = _context(path, digest, rng)
    dim = len(box)
    # the population is a seeded Latin hypercube of our own size (scipy's popsize would make it a
    # multiple of the dimension, 20 runs at least); generations fill the rest of the budget
    population = max(5, min(5 * dim, budget // 4))
    maxiter = max(0, budget // population - 1)
    init = LatinHypercube(dim, seed=seed).random(population)
    noise_seed = int(np.random.default_rng([seed, 2**20]).integers(0, 2**31 - 1))
    pool, workers = _map(jobs)
    if pool is not None:
        from .closedloop import prepare

        prepare(ap)  # forked workers inherit the compiled loop (each flies one candidate at a time: no lanes)
    res = None
    try:
        res = differential_evolution(
            _objective,
            [(0.0, 1.0)] * dim,
            args=(path, digest, rng, noise_seed),
            seed=seed,
            maxiter=maxiter,
            tol=0,
            polish=False,
            init=init,
            updating="deferred" if pool is not None else "immediate",
            workers=workers,
        )
    finally:
        if pool is not None:
            pool.stop(res is not None)  # searched to its end: every map's results are in
    point = _point(box, res.x)
    run = fly(d, ap, scenario_at(d, point, "worst case", noise_seed=noise_seed))
    margin = slack(run) if run["status"] != "INFEASIBLE" else math.inf
    out = WorstCase(d, point, run, float(margin), _binding(run), int(res.nfev), seed, budget, noise_seed)
    if compare_monte_carlo:
        from .executors import run_campaign
        from .scenarios import MonteCarlo

        runs = run_campaign(path, MonteCarlo(int(res.nfev), seed, rng), jobs=jobs)
        judged = [r for r in runs if r["status"] != "INFEASIBLE"]
        worst = min(judged, key=slack) if judged else None
        out.monte_carlo = {
            "runs": len(runs),
            "margin": float(slack(worst)) if worst else math.inf,
            "index": worst["index"] if worst else None,
            "binding": _binding(worst) if worst else "none",
            "failed": sum(r["status"] in ("FAIL", "ERROR") for r in runs),
            "infeasible": len(runs) - len(judged),
        }
    return out
