"""remus-control: a control-design workbench for the REMUS 100 AUV.

The public API: parameters -> model -> simulate / trim / linearise -> autopilots
-> verify -> report.
"""

from .errors import (
    DesignError,
    ParameterError,
    RemusControlError,
    ScenarioError,
    SimulationError,
    SolverError,
    TrimError,
)
from .model import INPUT_NAMES, STATE_NAMES, forces, state_derivative
from .scenario import Scenario, load_scenario, run_scenario
from .simulate import Trajectory, simulate
from .vehicle import Vehicle, available_vehicles, load_vehicle

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "RemusControlError",
    "ParameterError",
    "ScenarioError",
    "DesignError",
    "SimulationError",
    "SolverError",
    "TrimError",
    "STATE_NAMES",
    "INPUT_NAMES",
    "Vehicle",
    "available_vehicles",
    "load_vehicle",
    "state_derivative",
    "forces",
    "simulate",
    "Trajectory",
    "Scenario",
    "load_scenario",
    "run_scenario",
]
