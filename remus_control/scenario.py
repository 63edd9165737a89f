"""Open-loop manoeuvre files (``designs/scenarios/*.toml``): the paper's experiments.

Schema::

    name = "pitch_up"
    description = "..."        # say which buoyancy and why
    duration = 10.0            # s, > 0
    dt = 0.01                  # s, RK4 step, 0 < dt <= 0.1
    vehicle = "prestero2001"   # optional: set name or path
    [vehicle_overrides]        # optional, SI units: e.g. B = 299.0 (neutral)
    [initial]                  # state; angles and rates may be given as <name>_deg
    u = 1.54
    phi_deg = -5.0
    [propeller]                # optional: X_prop (N), K_prop (N m); default: the vehicle's
    [[fins]]                   # piecewise-constant fin schedule, degrees
    start = 0.0                # s
    delta_s_deg = 0.0
    delta_r_deg = 0.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .arguments import file_path
from .errors import ParameterError, ScenarioError
from .fileio import check_name
from .inputs import read_toml
from .model import STATE_INDEX, STATE_NAMES
from .parameters import PARAMETERS, is_number
from .simulate import Trajectory, simulate
from .vehicle import Vehicle, load_vehicle

__all__ = ["OpenLoopScenario", "load_scenario", "run_scenario", "trajectory_summary"]

_ANGLE_STATES = ("p", "q", "r", "phi", "theta", "psi")


@dataclass(frozen=True)
class OpenLoopScenario:
    """A validated open-loop manoeuvre (SI units, radians)."""

    name: str
    description: str
    duration: float
    dt: float
    x0: np.ndarray
    fins: tuple  # ((start, delta_s, delta_r), ...)
    vehicle: str = "prestero2001"
    vehicle_overrides: dict = field(default_factory=dict)
    propeller: dict = field(default_factory=dict)
    path: str = ""

    def times(self) -> np.ndarray:
        n = int(round(self.duration / self.dt))
        return np.arange(n + 1) * self.dt

    def make_vehicle(self, vehicle: str | Path | Vehicle | None = None) -> Vehicle:
        """The scenario's vehicle (or ``vehicle``) with the scenario's overrides applied.

        An unknown or invalid vehicle raises :class:`ParameterError` (it names the vehicle
        or its file); invalid ``[vehicle_overrides]`` raise :class:`ScenarioError`.
        """
        base = load_vehicle(vehicle if vehicle is not None else self.vehicle)
        try:
            return base.replace(**self.vehicle_overrides) if self.vehicle_overrides else base
        except ParameterError as exc:
            raise ScenarioError(f"[vehicle_overrides]: {exc.why}", where=self.path) from None

    def inputs(self, vehicle: Vehicle) -> np.ndarray:
        """Input array (n, 4) of the fin schedule and the propeller."""
        t = self.times()
        u = np.zeros((len(t), 4))
        for start, ds, dr in self.fins:
            sel = t >= start - 1e-12
            u[sel, 0] = ds
            u[sel, 1] = dr
        u[:, 2] = self.propeller.get("X_prop", vehicle.X_prop)
        u[:, 3] = self.propeller.get("K_prop", vehicle.K_prop)
        return u


def _num(where, key, value):
    if not is_number(value) or not math.isfinite(value):
        raise ScenarioError(f"key {key!r} must be a finite number, got {value!r}", where=where)
    return float(value)


def load_scenario(path: str | Path) -> OpenLoopScenario:
    """Load and validate a scenario file; errors name the file and the key.

    Raises
    ------
    ScenarioError
    """
    path = file_path(path, "path")
    where = str(path)
    data, _ = read_toml(path, ScenarioError, "scenario")
    if "method" in data and "fins" not in data:  # the other kind of file a user holds
        raise ScenarioError(
            "is an autopilot design file, not an open-loop scenario: remus-control run, verify, report, tune and export take it",
            where=where,
        )
    allowed = {"name", "description", "duration", "dt", "vehicle", "vehicle_overrides", "initial", "propeller", "fins"}
    for key in data:
        if key not in allowed:
            raise ScenarioError(f"unknown key {key!r} (allowed: {', '.join(sorted(allowed))})", where=where)
    for key in ("duration", "fins"):
        if key not in data:
            raise ScenarioError(f"missing key {key!r}", where=where)
    duration = _num(where, "duration", data["duration"])
    if not 0 < duration <= 3600:
        raise ScenarioError(f"key 'duration' must be in (0, 3600] s, got {duration}", where=where)
    dt = _num(where, "dt", data.get("dt", 0.01))
    if not 0 < dt <= 0.1:
        raise ScenarioError(f"key 'dt' must be in (0, 0.1] s, got {dt}", where=where)
    for table in ("initial", "vehicle_overrides", "propeller"):
        if not isinstance(data.get(table, {}), dict):
            raise ScenarioError(f"[{table}] must be a table", where=where)
    x0 = np.zeros(12)
    for key, value in data.get("initial", {}).items():
        name, factor = key, 1.0
        if key.endswith("_deg") and key[:-4] in _ANGLE_STATES:
            name, factor = key[:-4], math.pi / 180
        if name not in STATE_INDEX:
            raise ScenarioError(
                f"[initial]: unknown state {key!r} (states: {', '.join(STATE_NAMES)}; angles also as <name>_deg)", where=where
            )
        x0[STATE_INDEX[name]] = _num(where, f"initial.{key}", value) * factor
    overrides = {}
    for key, value in data.get("vehicle_overrides", {}).items():
        if key not in PARAMETERS:
            raise ScenarioError(f"[vehicle_overrides]: unknown parameter {key!r}", where=where)
        overrides[key] = _num(where, f"vehicle_overrides.{key}", value)
    propeller = {}
    for key, value in data.get("propeller", {}).items():
        if key not in ("X_prop", "K_prop"):
            raise ScenarioError(f"[propeller]: unknown key {key!r} (allowed: X_prop, K_prop)", where=where)
        propeller[key] = _num(where, f"propeller.{key}", value)
    vehicle_name = data.get("vehicle", "prestero2001")
    if not isinstance(vehicle_name, str):
        raise ScenarioError("key 'vehicle' must be a string", where=where)
    if vehicle_name.endswith(".toml") and not Path(vehicle_name).is_absolute():
        vehicle_name = str(path.parent / vehicle_name)  # a path in the file is relative to the file
    name = data.get("name", path.stem)
    why = check_name(name)
    if why:
        raise ScenarioError(f"key 'name' {why}", where=where)
    if not isinstance(data.get("description", ""), str):
        raise ScenarioError("key 'description' must be a string", where=where)
    scenario = OpenLoopScenario(
        name=name,
        description=data.get("description", ""),
        duration=duration,
        dt=dt,
        x0=x0,
        fins=(),
        vehicle=vehicle_name,
        vehicle_overrides=overrides,
        propeller=propeller,
        path=where,
    )
    try:
        vehicle = scenario.make_vehicle()
    except ParameterError as exc:
        raise ScenarioError(f"key 'vehicle': {exc}", where=where) from None
    limit = vehicle.delta_max
    fins = []
    if not isinstance(data["fins"], list) or not data["fins"]:
        raise ScenarioError("'fins' must be a non-empty array of tables [[fins]]", where=where)
    for i, seg in enumerate(data["fins"]):
        if not isinstance(seg, dict):
            raise ScenarioError(f"fins[{i}] must be a table [[fins]]", where=where)
        for key in seg:
            if key not in ("start", "delta_s_deg", "delta_r_deg"):
                raise ScenarioError(f"fins[{i}]: unknown key {key!r} (allowed: start, delta_s_deg, delta_r_deg)", where=where)
        start = _num(where, f"fins[{i}].start", seg.get("start", 0.0))
        if not 0 <= start <= duration:
            raise ScenarioError(f"fins[{i}].start must be in [0, {duration}] s, got {start}", where=where)
        angles = []
        for key in ("delta_s_deg", "delta_r_deg"):
            a = _num(where, f"fins[{i}].{key}", seg.get(key, 0.0))
            if abs(math.radians(a)) > limit + 1e-12:
                raise ScenarioError(
                    f"fins[{i}].{key} = {a} deg is beyond the fin limit "
                    f"+-{math.degrees(limit):.1f} deg of vehicle {vehicle.name}",
                    where=where,
                )
            angles.append(math.radians(a))
        fins.append((start, *angles))
    fins.sort(key=lambda s: s[0])
    return OpenLoopScenario(**{**scenario.__dict__, "fins": tuple(fins)})


def run_scenario(scenario: OpenLoopScenario | str | Path, vehicle: str | Path | Vehicle | None = None) -> Trajectory:
    """Simulate a scenario open loop; returns the :class:`Trajectory`."""
    if not isinstance(scenario, OpenLoopScenario):
        scenario = load_scenario(scenario)
    v = scenario.make_vehicle(vehicle)
    return simulate(v, scenario.x0, scenario.times(), scenario.inputs(v))


def trajectory_summary(traj: Trajectory) -> dict[str, float]:
    """Figures a person checks first: final depth, extreme pitch, steady yaw rate ..."""
    n = len(traj.t)
    late = slice(max(0, n - max(2, n // 20)), n)
    return {
        "duration_s": float(traj.t[-1]),
        "final_depth_m": float(traj.z[-1]),
        "depth_change_m": float(traj.z[-1] - traj.z[0]),
        "max_abs_pitch_deg": float(np.max(np.abs(traj.deg("theta")))),
        "pitch_range_deg": float(np.ptp(traj.deg("theta"))),
        "final_roll_deg": float(traj.deg("phi")[-1]),
        "final_yaw_rate_deg_s": float(np.mean(traj.deg("r")[late])),
        "final_speed_m_s": float(traj.x[-1, 0]),
    }
