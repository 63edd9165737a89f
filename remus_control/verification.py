"""A verification campaign in one call from Python: what ``remus-control verify`` flies and checks.

:func:`verify` flies a design file against a scenario set, a Monte Carlo campaign or scenarios
of your own on the nonlinear 6-DOF model, checks its linear-margin requirements, and returns
the typed :class:`~remus_control.campaign.CampaignResult` the command prints (``.table()``),
writes (``.to_json()``) and exits on (``.passed``). The runs go through
:func:`~remus_control.executors.iter_campaign`, so their results are the same bytes for any
number of workers or executor.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from .arguments import vector
from .campaign import MARGIN_SETS, CampaignResult, margin_rows
from .designs import Design, as_design, load_design
from .errors import ArgumentError
from .executors import flown_autopilot, iter_campaign
from .scenarios import MonteCarlo, Scenario, at_speeds, check_set_name, scenario_set

__all__ = ["verify", "SPEED_SETS"]

#: The scenario sets :func:`verify` flies at other speeds (``speeds``; the command line's ``--speeds``).
SPEED_SETS = ("steps", "envelope", "default", "seed")


def verify(
    design_file: str | Path | Design,
    scenarios: str | MonteCarlo | Scenario | list = "default",
    *,
    speeds=None,
    ranges: dict | None = None,
    strict: bool = False,
    label: str | None = None,
    jobs: int = 1,
    executor="process",
    scheduler: str | None = None,
    scheduler_timeout: float = 10.0,
    progress: bool = False,
) -> CampaignResult:
    """Fly a design against scenarios on the nonlinear 6-DOF model and check every requirement.

    Parameters
    ----------
    design_file : path or Design
        The design file (workers load it by path; it must not change during the campaign), or a
        :class:`~remus_control.designs.Design` you hold: one changed in Python
        (``Design.with_params``) flies as held, on any executor: its table goes to the workers
        (forked ones inherit the autopilot built here, Dask's build it once each). Its record keeps the
        file's SHA-256 and says ``design_changed_in_python``; one as its file is, is the file's campaign, the same bytes.
    scenarios : str, MonteCarlo, Scenario or list of Scenario
        A scenario set's name (``nominal``, ``steps``, ``envelope``, ``default``, ``seed``;
        :func:`~remus_control.scenarios.scenario_set`), a :class:`~remus_control.scenarios.MonteCarlo`
        campaign (``MonteCarlo(1000, seed=0)``), or scenarios flown as given.
    speeds : sequence of float, optional
        m/s, with the ``steps``, ``envelope``, ``default`` or ``seed`` set: ``steps`` flies
        every step at each of these speeds, the others fly their envelope at these speeds
        instead of the design's grid; the margins are checked at these speeds.
    ranges : dict, optional
        ``[uncertainty]`` entries to change, in file units (``{"speed_m_s": (1.0, 2.5)}``): a
        Monte Carlo campaign draws from them, and the result records them.
    strict : bool
        A run with no admissible trim (``INFEASIBLE``) counts as a failure.
    label : str, optional
        What the result says was flown (default: the set, the campaign or the scenarios' count).
    jobs, executor, scheduler, scheduler_timeout, progress
        As :func:`~remus_control.executors.iter_campaign`.

    Returns
    -------
    CampaignResult
        Every run in scenario order, and the linear-margin rows: at the design trim, or for the
        ``default``, ``envelope`` and ``seed`` sets (and with ``speeds``) at each speed's own trim.
        It holds every run's figures (a few kB each): for millions of runs, fold them as
        :func:`~remus_control.executors.iter_campaign` yields them (docs/scale.md).

    Examples
    --------
    >>> from remus_control.scenarios import MonteCarlo
    >>> r = verify("designs/depth_heading_lqr.toml", MonteCarlo(100, seed=0), jobs=2)  # doctest: +SKIP
    >>> r.summary()["pass_rate"], r.passed  # doctest: +SKIP
    """
    held = isinstance(design_file, Design)
    d = as_design(design_file, "design_file")
    changed = held and (not Path(d.path).is_file() or load_design(d.path).raw != d.raw)
    if isinstance(scenarios, Scenario):
        scenarios = [scenarios]
    if isinstance(scenarios, str):
        check_set_name(scenarios, ArgumentError, "scenarios")
    if speeds is not None and not (isinstance(scenarios, str) and scenarios in SPEED_SETS):
        raise ArgumentError(f"go with the scenario sets {', '.join(SPEED_SETS)}, got {scenarios!r}", where="speeds")
    if ranges is not None and not isinstance(ranges, dict):
        raise ArgumentError(f"must be a dict of [uncertainty] key -> [low, high], got {type(ranges).__name__}", where="ranges")
    box = {**dict(scenarios.ranges if isinstance(scenarios, MonteCarlo) else ()), **(ranges or {})}
    if box:
        d = d.with_uncertainty(box)  # validated here, before anything flies (ArgumentError naming the ranges)
        if isinstance(scenarios, MonteCarlo):  # its draws follow the changed box
            scenarios = replace(
                scenarios, ranges=tuple((k, tuple(v) if isinstance(v, (list, tuple)) else v) for k, v in box.items())
            )
    margin_speeds = None
    scenario_set_name = None
    if isinstance(scenarios, str):
        scenario_set_name = scenarios
        what = f"scenario set {scenarios}"
        flown = scenario_set(d, scenarios)
        if scenarios in MARGIN_SETS:
            margin_speeds = d.envelope_speeds()
        if speeds is not None:
            speeds = [float(s) for s in vector(speeds, "speeds", (-1,))]
            if not speeds:
                raise ArgumentError("give at least one speed (m/s)", where="speeds")
            margin_speeds = speeds
            if scenarios == "steps":  # every step at each of these speeds, margins there
                flown = at_speeds(flown, speeds)
                what += f" at {', '.join(f'{s:g}' for s in speeds)} m/s"
            else:  # the envelope at these speeds instead of the design's grid
                flown = [sc for sc in flown if sc.group != "envelope"]
                flown += [Scenario(f"speed {s:g} m/s", "envelope", speed=s) for s in speeds]
    elif isinstance(scenarios, MonteCarlo):
        flown = scenarios
        what = f"monte carlo, {len(scenarios)} runs, seed {scenarios.seed}"
    else:
        try:
            flown = list(scenarios)
        except TypeError:  # not iterable
            flown = []
        if not flown or not all(isinstance(sc, Scenario) for sc in flown):
            raise ArgumentError(
                f"must be a scenario set's name, a MonteCarlo, or a non-empty list of Scenario objects, got {scenarios!r:.80}",
                where="scenarios",
            )
        what = f"{len(flown)} scenario{'s' if len(flown) != 1 else ''}"
    runs_of = iter_campaign(
        d if changed else d.path if held else design_file,  # a changed design's table goes to the workers
        flown,
        jobs=jobs,
        executor=executor,
        scheduler=scheduler,
        scheduler_timeout=scheduler_timeout,
        progress=progress,
    )
    try:
        # the first result sets the workers going on the first chunks; the linear margins are computed meanwhile
        runs = [first] if (first := next(runs_of, None)) is not None else []
        margins = margin_rows(d, flown_autopilot(d, held=changed), margin_speeds)  # the autopilot the runs flew
        runs.extend(runs_of)
    finally:
        runs_of.close()
    return CampaignResult(
        design=d,
        label=label or what,
        runs=runs,
        margins=margins,
        monte_carlo=isinstance(flown, MonteCarlo),
        seed=flown.seed if isinstance(flown, MonteCarlo) else None,
        scenario_set=scenario_set_name,
        strict=strict,
        extra={"design_changed_in_python": True} if changed else {},
    )
