"""Fly a design's manoeuvre on the nonlinear model and check its requirements.

``run_manoeuvre`` is what ``remus-control run`` does, what the reports show and
what every verification scenario varies (plant vehicle, speed, initial state,
fin misalignment, current, sensors, step sizes).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .actuators import Actuator, Environment
from .arguments import number, vector
from .closedloop import Reference, closed_loop_flight
from .designs import Design, as_design
from .errors import TrimError
from .flights import driven
from .formatting import format_value
from .loops import FIN_NAMES, LOOPS
from .metrics import loop_metrics
from .model import INPUT_INDEX, STATE_INDEX
from .propulsion import reserve_speed, thrust_profile
from .requirements import Margins, check_requirements
from .sensors import SensorSuite
from .simulate import Trajectory
from .trim import trim
from .vehicle import Vehicle

__all__ = [
    "RunResult",
    "RESERVE_METRIC",
    "FLOWN_SPEED_METRIC",
    "run_manoeuvre",
    "manoeuvre_flight",
    "design_margins",
    "check_design",
    "loop_autopilot",
    "flies_both_loops",
]


@dataclass
class RunResult:
    """A closed-loop manoeuvre: trajectory, figures, and what was flown."""

    design: Design
    trajectory: Trajectory
    metrics: dict
    autopilot: object
    vehicle: Vehicle
    depth_step: float
    heading_step: float
    info: dict = field(default_factory=dict)

    def plot(self, fig=None):
        """Matplotlib figure of the run (the trajectory's four panels), titled with the design and the steps."""
        fig = self.trajectory.plot(fig)
        fig.suptitle(
            f"{self.design.name}: depth step {self.depth_step:+g} m, heading step {math.degrees(self.heading_step):+g} deg "
            f"on the nonlinear 6-DOF model ({self.vehicle.name})"
        )
        return fig

    def _repr_html_(self) -> str:
        """The run's figures as a table (notebooks)."""
        rows = "".join(
            f"<tr><th>{html.escape(k)}</th><td>{html.escape(format_value(v))}</td></tr>" for k, v in self.metrics.items()
        )
        return f"<table><caption>{html.escape(self.design.name)} on {html.escape(self.vehicle.name)}</caption>{rows}</table>"


#: The metric of the fin authority left at a run's trim (deg): see :func:`run_manoeuvre`.
RESERVE_METRIC = "trim_fin_reserve_deg"
#: The metric of the slowest speed a run's propulsion commanded (m/s): the scenario's, or faster where
#: ``[reference] fin_reserve_deg`` raised it (:func:`~remus_control.propulsion.reserve_speed`).
FLOWN_SPEED_METRIC = "flown_speed_m_s"


def manoeuvre_flight(
    design: Design | str | Path,
    *,
    autopilot=None,
    vehicle: Vehicle | None = None,
    depth_step: float | None = None,
    heading_step: float | None = None,
    initial_heading: float | None = None,
    duration: float | None = None,
    speed: float | None = None,
    x0_offset=None,
    fin_offset=(0.0, 0.0),
    actuator: Actuator | None = None,
    sensors: SensorSuite | None = None,
    environment: Environment | None = None,
    delay: float | None = None,
    speed_profile=None,
    closest_trim: bool = True,
):
    """Fly the design's step manoeuvre (or a variation) on the full nonlinear model, as a flight generator.

    It yields its compiled loop's call (:func:`~remus_control.closedloop.closed_loop_flight`), is
    sent the result and returns the :class:`RunResult`; :func:`run_manoeuvre` flies it to its end.

    Parameters
    ----------
    design : Design or path
        The design, or its file.
    autopilot : Autopilot, optional
        Default: the design's autopilot as it flies (``Design.build_flown``: with its
        companion holding the axis it leaves free), designed on the design's vehicle.
    vehicle : Vehicle, optional
        The plant flown (default: the design's vehicle).
    depth_step, heading_step : float, optional
        m and rad; default the design's manoeuvre.
    initial_heading : float, optional
        rad.
    duration : float, optional
        s.
    speed : float, optional
        Flight speed (m/s): the run starts at the plant's trim at this speed, with
        its thrust (off-design speed when it differs from the design's).
    x0_offset : array_like (12,), optional
        Added to the initial state (initial-condition uncertainty).
    fin_offset : (float, float)
        Fin misalignment (rad).
    actuator, sensors, environment : optional
        Servo model (default: the design's), sensors (default: the design's, noise seed 0), current.
    delay : float, optional
        Computation delay (s, default the design's ``computation_delay_s``).
    speed_profile : sequence of (t, speed), optional
        Commanded speed from each time on (s, m/s), the first at t = 0: the thrust is the
        trim thrust at the commanded speed (open loop, stepped at each change), the
        vehicle's speed follows with its own dynamics. The run starts at the first speed's trim.
    closest_trim : bool
        On a plant with no admissible trim, search the closest admissible point for the
        :class:`~remus_control.errors.TrimError` (``trim(closest=...)``); a campaign keeps only
        the error's detail and skips it.

    Returns
    -------
    RunResult
        Its ``metrics`` are :func:`~remus_control.metrics.loop_metrics`' and ``trim_fin_reserve_deg``:
        the fin authority the plant's trim leaves, the smaller over both fins of limit - |trim
        command| (the command is the trim fin less the misalignment). Not a requirement: it says
        how much fin a run had to manoeuvre with (a trim that leaves well under a degree of stern
        plane cannot reject the initial pitch rate of a Monte Carlo draw).
        And ``flown_speed_m_s``: the slowest speed the propulsion commanded, the scenario's or,
        where the design keeps fin in hand (``[reference] fin_reserve_deg``) and the start leaves
        less, the faster one it flies instead (its thrust from t = 0; the start is still the
        trim at the commanded speed).
    """
    design = as_design(design)
    for name, value in (("depth_step", depth_step), ("heading_step", heading_step), ("initial_heading", initial_heading)):
        if value is not None:
            number(value, name)  # m, rad, rad
    if duration is not None:
        number(duration, "duration", 0.0, 1e6, open_low=True)
    for name, value, shape in (("x0_offset", x0_offset, (12,)), ("fin_offset", fin_offset, (2,))):
        if value is not None:
            vector(value, name, shape)
    plant = vehicle or design.vehicle()
    ap = autopilot or design.build_flown()
    m = design.manoeuvre
    dz = m["depth_step_m"] if depth_step is None else depth_step
    dpsi = math.radians(m["heading_step_deg"]) if heading_step is None else heading_step
    psi0 = math.radians(m["initial_heading_deg"]) if initial_heading is None else initial_heading
    T = m["duration_s"] if duration is None else duration
    fly_speed = design.speed if speed is None else speed
    if speed_profile:
        fly_speed = float(speed_profile[0][1])
    z, psi = STATE_INDEX["z"], STATE_INDEX["psi"]
    try:
        start = trim(plant, fly_speed, depth=ap.trim.x[z], closest=closest_trim)
    except TrimError as exc:
        raise TrimError(
            f"the plant has no trim at {fly_speed:.4g} m/s: {exc}", exc.condition, exc.closest, detail=exc.detail
        ) from None
    x0 = start.x.copy()
    x0[psi] = psi0
    if x0_offset is not None:
        x0 = x0 + np.asarray(x0_offset, float)
    act = actuator or design.actuator_model()
    if fin_offset is not None and any(fin_offset):
        act = Actuator(act.limit, act.rate_limit, act.time_constant, tuple(fin_offset))
    reserve = math.inf
    for k, fin in enumerate(FIN_NAMES):  # the water sees command + misalignment: the command must reach the trim fin
        command = start.u[INPUT_INDEX[fin]] - act.offset[k]
        reserve = min(reserve, act.limit - abs(command))
        if abs(command) > act.limit:
            detail = (
                f"needs a {fin} command of {math.degrees(command):+.2f} deg for its trim of "
                f"{math.degrees(start.u[INPUT_INDEX[fin]]):+.2f} deg with {math.degrees(act.offset[k]):+.2f} deg of "
                f"misalignment, limit +-{math.degrees(act.limit):.1f} deg"
            )
            raise TrimError(
                f"no admissible steady condition at {fly_speed:.4g} m/s: {detail}",
                f"{fin} beyond fin limit",
                start,
                detail=detail,
            )
    floor = reserve_speed(design, fly_speed, math.degrees(reserve), start.x[z])  # fin kept in hand: propulsion.py
    if floor > fly_speed:
        speed_profile = tuple((t, max(float(s), floor)) for t, s in speed_profile) if speed_profile else ((0.0, floor),)
    ref = Reference(start.x[z] + dz, psi0 + dpsi)
    traj = yield from closed_loop_flight(
        plant,
        ap,
        x0,
        T,
        ref,
        dt=design.plant_dt,
        actuator=act,
        sensors=sensors if sensors is not None else design.sensors,
        environment=environment,
        thrust=(
            thrust_profile(
                design,
                ap,
                plant,
                x0,
                (start.x[z] + dz, psi0 + dpsi),
                T,
                speed_profile=speed_profile,
                speed=fly_speed,
                thrust=start.u[INPUT_INDEX["X_prop"]],
            ),
            plant.K_prop,
        ),
        fins0=[start.u[INPUT_INDEX[f]] for f in FIN_NAMES],
        delay=design.computation_delay if delay is None else delay,
    )
    bands = {name: m[f"settling_band_{spec.unit}"] for name, spec in LOOPS.items()}
    metrics = loop_metrics(traj, design.loops, start.x, act.limit, dz, dpsi, m["settling_band_pct"], bands)
    metrics[RESERVE_METRIC] = math.degrees(reserve)
    metrics[FLOWN_SPEED_METRIC] = min(float(v) for _, v in speed_profile) if speed_profile else float(fly_speed)
    return RunResult(design, traj, metrics, ap, plant, dz, dpsi, {"trim": start, "actuator": act})


run_manoeuvre = driven(
    manoeuvre_flight, "run_manoeuvre", "Fly the design's step manoeuvre (or a variation) on the full nonlinear model."
)


def design_margins(
    design: Design, autopilot, vehicle: Vehicle | None = None, plant_trim=None, full_model: bool | None = None
) -> Margins:
    """The linear margins of each of the design's own loops (a :class:`Margins`).

    At the autopilot's trim, or at ``plant_trim`` (another speed's trim: the design's
    gains on that speed's plant). An autopilot of both loops — a depth + heading design's,
    or a single-loop design's as it flies, with its companion (``Design.build_flown``) —
    has each of the design's loops broken at its fin on the full 12-state linearisation
    with the other loop closed (its estimator included): the loop the vehicle has, with the
    roll mode and the coupling of the axes, which the decoupled models leave out. A bare
    single-loop autopilot is analysed on its loop's decoupled model. Only the design's own
    loops are reported: a companion's loop is not the design's. ``full_model=False``
    analyses on the decoupled models in every case (the design view, for comparison).
    """
    from .analysis import analyse_loop

    v = vehicle or design.vehicle()
    # the law as it stands at the speed analysed: a schedule's frozen there, the NMPC's linearised at that trim
    both = flies_both_loops(design, autopilot)
    autopilot = autopilot.frozen(None if plant_trim is None else float(plant_trim.x[0]))
    if both and full_model is not False:
        return Margins({loop: analyse_loop(v, autopilot, loop, plant_trim=plant_trim, full_model=True) for loop in design.loops})
    subs = {loop: loop_autopilot(autopilot, loop) for loop in design.loops}
    return Margins({loop: analyse_loop(v, sub, loop, plant_trim=plant_trim) for loop, sub in subs.items()})


def flies_both_loops(design: Design, autopilot) -> bool:
    """True when ``autopilot`` closes both loops: a joint law, a depth + heading design's, or a single-loop
    design's as it flies (``Design.build_flown``, with its companion)."""
    joint = getattr(autopilot, "joint", False)
    return joint or set(design.loops) == set(LOOPS) or getattr(autopilot, "companion_of", None) is not None


def loop_autopilot(autopilot, loop: str):
    """The autopilot of one loop: itself, or its part of a depth + heading autopilot."""
    return getattr(autopilot, loop) if hasattr(autopilot, "depth") and hasattr(autopilot, "heading") else autopilot


def check_design(design: Design, metrics: dict) -> list[dict]:
    """The design's requirements checked against ``metrics`` (a run's, with or without the margins)."""
    return check_requirements(design.requirements, metrics, where=design.path)
