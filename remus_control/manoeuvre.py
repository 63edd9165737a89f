"""Fly a design's manoeuvre on the nonlinear model and check its requirements.

``run_manoeuvre`` is what ``remus-control run`` does, what the reports show and
what every verification scenario varies (plant vehicle, speed, initial state,
fin misalignment, current, sensors, step sizes).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field

import numpy as np

from .actuators import Actuator, Environment, Sensors
from .closedloop import Reference, simulate_closed_loop
from .designs import Design
from .errors import TrimError
from .formatting import format_value
from .metrics import loop_metrics
from .model import STATE_INDEX
from .requirements import Margins, check_requirements
from .simulate import Trajectory
from .trim import trim
from .vehicle import Vehicle

__all__ = ["RunResult", "run_manoeuvre", "design_margins", "check_design"]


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


def run_manoeuvre(
    design: Design,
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
    sensors: Sensors | None = None,
    environment: Environment | None = None,
) -> RunResult:
    """Fly the design's step manoeuvre (or a variation) on the full nonlinear model.

    Parameters
    ----------
    design : Design
    autopilot : Autopilot, optional
        Built from the design if not given (designed on the design's vehicle).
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
        Servo model (default: the design's), noise, current.
    """
    plant = vehicle or design.vehicle()
    ap = autopilot or design.build()
    m = design.manoeuvre
    dz = m["depth_step_m"] if depth_step is None else depth_step
    dpsi = math.radians(m["heading_step_deg"]) if heading_step is None else heading_step
    psi0 = math.radians(m["initial_heading_deg"]) if initial_heading is None else initial_heading
    T = m["duration_s"] if duration is None else duration
    fly_speed = design.speed if speed is None else speed
    z, psi = STATE_INDEX["z"], STATE_INDEX["psi"]
    try:
        start = trim(plant, fly_speed, depth=ap.trim.x[z])
    except TrimError as exc:
        raise TrimError(f"the plant has no trim at {fly_speed} m/s: {exc}", exc.condition, exc.closest) from None
    x0 = start.x.copy()
    x0[psi] = psi0
    if x0_offset is not None:
        x0 = x0 + np.asarray(x0_offset, float)
    act = actuator or design.actuator_model()
    if fin_offset is not None and any(fin_offset):
        act = Actuator(act.limit, act.rate_limit, act.time_constant, tuple(fin_offset))
    ref = Reference(start.x[z] + dz, psi0 + dpsi)
    traj = simulate_closed_loop(
        plant,
        ap,
        x0,
        T,
        ref,
        dt=design.plant_dt,
        actuator=act,
        sensors=sensors,
        environment=environment,
        thrust=(start.u[2], plant.K_prop),
        fins0=start.u[:2],
    )
    metrics = loop_metrics(traj, design.loops, start.x, act.limit, dz, dpsi, m["settling_band_pct"])
    return RunResult(design, traj, metrics, ap, plant, dz, dpsi, {"trim": start, "actuator": act})


def design_margins(design: Design, autopilot, vehicle: Vehicle | None = None) -> Margins:
    """The linear margins of each of the design's loops at the autopilot's trim (a :class:`Margins`)."""
    from .analysis import analyse_loop

    v = vehicle or design.vehicle()
    subs = {loop: autopilot if len(design.loops) == 1 else getattr(autopilot, loop) for loop in design.loops}
    return Margins({loop: analyse_loop(v, sub, loop) for loop, sub in subs.items()})


def check_design(design: Design, metrics: dict) -> list[dict]:
    """The design's requirements checked against ``metrics`` (a run's, with or without the margins)."""
    return check_requirements(design.requirements, metrics, where=design.path)
