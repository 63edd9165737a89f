"""Closed-loop verification campaigns on the nonlinear 6-DOF model, and Monte Carlo robustness.

A campaign flies a design against a set of :class:`Scenario` s (step sizes,
off-design speed, fin misalignment, initial conditions, coefficient uncertainty and
the other published parameter sets, current, buoyancy, servo and sensor models)
and checks the design file's requirements in every one. Time requirements scale
with the step when a scenario's step is larger than the design's (pitch and fin
rate limits make a larger step take proportionally longer); the linear-margin
requirements are checked once, on the design trim.

Monte Carlo scenarios are drawn from :class:`Ranges` with ``numpy``'s generator
seeded by ``(seed, k)`` for run ``k``: a run is the same whatever the number of
jobs, the executor or the order, and ``--replay k`` flies it again.
"""

from __future__ import annotations

import math
import os
import signal
from collections import deque
from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .actuators import Actuator, Environment, Sensors
from .designs import REQUIREMENTS, Design, load_design
from .errors import ArgumentError, DesignError, RemusControlError, UsageError
from .fileio import OutputFolder
from .manoeuvre import check_requirements, margin_metrics, run_manoeuvre
from .vehicle import PARAMETERS, load_vehicle

__all__ = [
    "Scenario",
    "Ranges",
    "MonteCarlo",
    "scenario_set",
    "sample_scenario",
    "run_campaign",
    "summarize",
    "SCENARIO_SETS",
    "HYDRODYNAMIC",
    "MAX_MONTE_CARLO",
]

DEG = math.pi / 180
#: The hydrodynamic coefficients (scaled by coefficient uncertainty): everything named X*, Y*, Z*, K*, M*, N*
#: except the propeller.
HYDRODYNAMIC = tuple(k for k in PARAMETERS if k[0] in "XYZKMN" and k not in ("X_prop", "K_prop", "X_prop_max"))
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


def _steps(design: Design) -> tuple[float, float]:
    return design.manoeuvre["depth_step_m"], math.radians(design.manoeuvre["heading_step_deg"])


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
    ic = np.zeros(12)
    ic[[1, 2, 4, 5, 9]] = [0.1, 0.1, 5 * DEG, 5 * DEG, 10 * DEG]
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
    x0 = np.zeros(12)
    x0[[1, 2, 4, 5, 9]] = rng.uniform(-1, 1, 5) * [ranges.v, ranges.w, ranges.q, ranges.r, ranges.roll]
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


def _scaled_requirements(design: Design, sc: Scenario) -> dict:
    dz, dpsi = _steps(design)
    f_depth = max(1.0, abs(sc.depth_step) / abs(dz)) if sc.depth_step is not None and dz else 1.0
    f_head = max(1.0, abs(sc.heading_step) / abs(dpsi)) if sc.heading_step is not None and dpsi else 1.0
    req = {}
    for key, bound in design.requirements.items():
        metric, kind, _ = REQUIREMENTS[key]
        if kind == "min" and metric in ("gain_margin_db", "phase_margin_deg", "disk_margin", "delay_margin_s"):
            continue  # linear margins: checked once on the design
        if metric.endswith("_time_s") and metric != "fin_saturated_time_s":
            bound *= f_depth if metric.startswith("depth") else f_head
        req[key] = bound
    return req, max(f_depth, f_head)


def fly_run(design: Design, autopilot, sc: Scenario):
    """Build the scenario's plant, actuator, sensors and current and fly it (a :class:`RunResult`)."""
    base = load_vehicle(sc.vehicle) if sc.vehicle else design.vehicle()
    changes = dict(sc.overrides)
    for c, f in sc.scales:
        changes[c] = base.params[c] * f
    plant = base.replace(**changes) if changes else base
    act = design.actuator_model(plant)
    act = Actuator(
        act.limit,
        sc.rate_limit if sc.rate_limit is not None else act.rate_limit,
        sc.servo_lag if sc.servo_lag is not None else act.time_constant,
        tuple(sc.fin_offset),
    )
    _, factor = _scaled_requirements(design, sc)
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
        req, _ = _scaled_requirements(design, sc)
        res = fly_run(design, autopilot, sc)
        out["metrics"] = res.metrics
        d = Design(**{**design.__dict__, "requirements": req})
        out["rows"] = check_requirements(d, res.metrics)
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


#: Largest Monte Carlo campaign one command runs (10 million runs: hours on a workstation, minutes on a cluster).
MAX_MONTE_CARLO = 10_000_000


@lru_cache(maxsize=4)
def _worker_design(path: str, digest: str):
    d = load_design(path)
    if d.digest != digest:
        raise DesignError("the design file changed during the campaign", where=path)
    return d, d.build()


def _run_chunk(path: str, digest: str, source, start: int, stop: int) -> list[dict]:
    """Fly runs ``start..stop-1`` of ``source`` (a :class:`MonteCarlo` or the chunk's own scenarios)."""
    design, ap = _worker_design(path, digest)
    scenarios = source.draw(design, start, stop) if isinstance(source, MonteCarlo) else source
    return [fly(design, ap, sc) for sc in scenarios]


def _tasks(path: str, digest: str, source, size: int):
    """The chunks of a campaign, made one at a time as they are submitted."""
    n = len(source)
    for a in range(0, n, size):
        b = min(n, a + size)
        yield (path, digest, source if isinstance(source, MonteCarlo) else list(source[a:b]), a, b)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops them."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _in_order(submit, tasks, window: int, cancel):
    """Submit tasks keeping at most ``window`` in flight; yield their results in task order.

    ``submit(task)`` returns a future (``.result()``) or a multiprocessing
    ``AsyncResult`` (``.get()``); on any exception, Ctrl-C included, ``cancel(pending)``
    stops the rest before the exception goes on.
    """
    pending: deque = deque()
    try:
        for task in tasks:
            pending.append(submit(task))
            if len(pending) >= window:
                yield _result(pending.popleft())
        while pending:
            yield _result(pending.popleft())
    except BaseException:
        cancel(list(pending))
        raise


def _result(handle):
    return handle.result() if hasattr(handle, "result") else handle.get()


class _DaskExecutor:
    """The campaign's executor interface over a dask.distributed cluster."""

    def __init__(self, address: str, timeout: float = 10.0):
        try:
            from dask.distributed import Client
        except ImportError:
            raise UsageError(
                "the dask executor needs dask.distributed: pip install 'remus-control[dask]'", where="--executor dask"
            ) from None
        try:
            self.client = Client(address, timeout=timeout)
        except (OSError, ValueError, TypeError) as exc:
            raise UsageError(f"cannot reach a dask scheduler there: {exc}", where=f"--scheduler {address}") from None

    def submit(self, task):
        return self.client.submit(_run_chunk, *task, pure=False)

    def cancel(self, futures) -> None:
        if futures:
            self.client.cancel(futures)

    def close(self) -> None:
        self.client.close()


def run_campaign(
    design_file: str | Path,
    scenarios,
    *,
    jobs: int = 1,
    executor: str | Executor = "process",
    scheduler: str | None = None,
    progress: bool = False,
    chunk: int | None = None,
) -> list[dict]:
    """Fly every scenario; results in scenario order, identical for any ``jobs`` or executor.

    Parameters
    ----------
    design_file : path
    scenarios : list of Scenario, or MonteCarlo
        A list is shipped to the workers chunk by chunk; a :class:`MonteCarlo` is
        drawn inside the workers, so nothing per run exists up front.
    jobs : int
        Worker processes (``executor="process"``); 1 runs in this process.
    executor : ``"process"``, ``"dask"`` or a ``concurrent.futures.Executor``
    scheduler : str
        Address of the dask scheduler (``executor="dask"``).
    progress : bool
        Show a progress bar (tqdm).

    Ctrl-C stops the workers at once (process pool: terminated; dask and a given
    executor: pending work cancelled) and re-raises ``KeyboardInterrupt``.
    """
    from tqdm import tqdm

    if not (isinstance(jobs, int) and jobs >= 1):
        raise ArgumentError(f"must be an integer >= 1, got {jobs!r}", where="jobs")
    design = load_design(design_file)
    path, digest = str(Path(design_file).resolve()), design.digest
    n = len(scenarios)
    workers = jobs
    size = chunk or max(1, min(64, math.ceil(n / (workers * 4))))
    tasks = _tasks(path, digest, scenarios, size)
    window = 2 * workers + 2
    results: list[dict] = []
    bar = tqdm(total=n, desc=f"verify {design.name}", unit="run", disable=not progress)
    try:
        if executor == "dask":
            if not scheduler:
                raise UsageError("needs --scheduler ADDRESS", where="--executor dask")
            ex = _DaskExecutor(scheduler)
            try:
                for res in _in_order(ex.submit, tasks, max(window, 16), ex.cancel):
                    results.extend(res)
                    bar.update(len(res))
            finally:
                ex.close()
        elif isinstance(executor, Executor):
            submit = lambda task: executor.submit(_run_chunk, *task)  # noqa: E731
            cancel = lambda futs: [f.cancel() for f in futs]  # noqa: E731
            for res in _in_order(submit, tasks, window, cancel):
                results.extend(res)
                bar.update(len(res))
        elif executor != "process":
            raise ArgumentError(f"must be 'process', 'dask' or a concurrent.futures.Executor, got {executor!r}", where="executor")
        elif workers > 1:
            from .closedloop import prepare

            prepare(_worker_design(path, digest)[1])  # forked workers inherit the compiled loop
            pool = _process_pool(workers)
            try:
                submit = lambda task: pool.apply_async(_run_chunk, task)  # noqa: E731
                for res in _in_order(submit, tasks, window, lambda _: pool.terminate()):
                    results.extend(res)
                    bar.update(len(res))
                pool.close()
            finally:
                pool.terminate()
                pool.join()
        else:
            for task in tasks:
                res = _run_chunk(*task)
                results.extend(res)
                bar.update(len(res))
    finally:
        bar.close()
    return results


def _process_pool(workers: int):
    import multiprocessing as mp

    method = "fork" if "fork" in mp.get_all_start_methods() and os.name == "posix" else "spawn"
    return mp.get_context(method).Pool(workers, initializer=_ignore_sigint)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a pass rate."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


def slack(result: dict) -> float:
    """Worst normalised distance to a requirement bound (negative: violated); -inf for a failed run."""
    if result["error"]:
        return -math.inf
    worst = math.inf
    for r in result["rows"]:
        v, b = r["value"], r["bound"]
        if isinstance(v, float) and math.isnan(v):
            return -math.inf
        scale = abs(b) if b else 1.0
        s = (b - v) / scale if r["kind"] == "max" else (v - b) / scale
        worst = min(worst, s)
    return worst


def design_margins(design: Design, autopilot) -> list[dict]:
    """The margin requirements, checked once on the linear loops at the design trim."""
    keys = {
        k: b
        for k, b in design.requirements.items()
        if REQUIREMENTS[k][0] in ("gain_margin_db", "phase_margin_deg", "disk_margin", "delay_margin_s")
    }
    if not keys:
        return []
    m = {k: v for k, v in margin_metrics(design, autopilot).items() if not isinstance(v, dict)}
    d = Design(**{**design.__dict__, "requirements": keys})
    return check_requirements(d, m)


def summarize(results: list[dict], margin_rows: list[dict]) -> dict:
    n = len(results)
    k = sum(r["passed"] for r in results)
    lo, hi = wilson(k, n)
    worst = sorted(results, key=slack)[:10]
    return {
        "runs": n,
        "passed": k,
        "failed": n - k,
        "pass_rate": k / n if n else 0.0,
        "pass_rate_ci95": [lo, hi],
        "margins_passed": all(r["passed"] for r in margin_rows),
        "all_passed": k == n and all(r["passed"] for r in margin_rows),
        "worst": [
            {
                "scenario": r["scenario"],
                "index": r["index"],
                "slack": slack(r),
                "error": r["error"],
                "failed": [x["requirement"] for x in r["rows"] if not x["passed"]],
            }
            for r in worst
        ],
    }


def failed_requirements(result: dict) -> list[str]:
    """Names of the requirements a run failed."""
    return [r["requirement"] for r in result["rows"] if not r["passed"]]


def write_campaign_outputs(
    design: Design,
    scenarios: list[Scenario],
    results: list[dict],
    margins: list[dict],
    summary: dict,
    label: str,
    out: OutputFolder,
    monte_carlo: bool,
    replay: bool,
) -> list[Path]:
    """What ``verify --out`` writes: a replayed run's CSV and plot, or the histograms and the HTML page.

    ``out`` is checked (and made) before the campaign; files are written through it,
    so nothing lands outside it and nothing there that another program wrote is replaced.
    """
    from .report import figures

    if not isinstance(out, OutputFolder):
        out = OutputFolder(out)
    if replay:
        sc = scenarios[0]
        run = fly_run(design, design.build(), sc)
        stem = f"{design.name}_run{sc.index}"
        csv = out.write(f"{stem}.csv", run.trajectory.csv_text())
        png = out.write(f"{stem}.png", figures.png_bytes(run.trajectory.plot()))
        return [csv, png]
    hist = figures.png_bytes(_histograms(design, results))
    paths = [out.write(f"{design.name}_histograms.png", hist)]
    paths.append(_campaign_page(design, results, margins, summary, label, out, monte_carlo, hist if monte_carlo else None))
    return paths


KEY_FIGURES = (
    "depth_settling_time_s",
    "depth_overshoot_pct",
    "depth_error_m",
    "heading_settling_time_s",
    "heading_overshoot_pct",
    "heading_error_deg",
    "fin_angle_deg",
    "fin_saturated_time_s",
    "pitch_deg",
    "roll_excursion_deg",
)


def _histograms(design: Design, results: list[dict]):
    """Distributions of the key figures over the runs, with the requirement bounds."""
    import matplotlib.pyplot as plt

    keys = [k for k in KEY_FIGURES if any(k in r["metrics"] for r in results)]
    ncol = 3
    nrow = max(1, math.ceil(len(keys) / ncol))
    fig, axs = plt.subplots(nrow, ncol, figsize=(12, 3 * nrow), squeeze=False)
    for ax, k in zip(axs.flat, keys):
        vals = np.array([r["metrics"][k] for r in results if k in r["metrics"]], float)
        vals = vals[np.isfinite(vals)]
        ax.hist(
            vals, bins=30 if len(vals) and np.ptp(vals) > 1e-9 * max(1.0, abs(vals).max()) else 1, color="tab:blue", alpha=0.8
        )
        bound = design.requirements.get(f"{k}_max")
        if bound is not None:
            ax.axvline(bound, color="r", ls="--", label=f"requirement {bound:g}")
            ax.legend(fontsize=8)
        ax.set_xlabel(k.replace("_", " "))
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.4)
    for ax in list(axs.flat)[len(keys) :]:
        ax.set_visible(False)
    fig.suptitle(f"{design.name}: {len(results)} runs on the nonlinear 6-DOF model")
    fig.tight_layout()
    return fig


def _campaign_page(
    design: Design,
    results: list[dict],
    margins: list[dict],
    summary: dict,
    label: str,
    out: OutputFolder,
    monte_carlo: bool,
    histograms: bytes | None,
) -> Path:
    """The campaign as one self-contained HTML page (jinja2): summary, histograms, scenario table."""
    import base64
    import datetime

    from . import __version__
    from .report import _env

    figs = []
    if histograms is not None:
        figs.append({"alt": "distributions of the key figures", "b64": base64.b64encode(histograms).decode()})
    if monte_carlo:
        worst = {w["index"] for w in summary["worst"]}
        rows = [r for r in results if r["index"] in worst]
        rows.sort(key=slack)
    else:
        rows = results
    rows = [{**r, "failed": failed_requirements(r)} for r in rows]
    keys = [k for k in KEY_FIGURES if any(k in r["metrics"] for r in results)]
    generated = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    html = (
        _env()
        .get_template("verify.html.j2")
        .render(
            design=design.name,
            rows=rows,
            keys=keys,
            margins=margins,
            summary=summary,
            label=label,
            figs=figs,
            monte_carlo=monte_carlo,
            generated=generated,
            version=__version__,
        )
    )
    return out.write(f"{design.name}_verify.html", html)
