"""remus-control: a control-design workbench for the REMUS 100 AUV.

The public API: parameters -> model -> simulate / trim / linearise -> autopilots
-> verify -> report.
"""

from .closedloop import Reference, simulate_closed_loop
from .designs import Design, load_design
from .errors import (
    ArgumentError,
    DesignError,
    OutputError,
    ParameterError,
    RemusControlError,
    ScenarioError,
    SimulationError,
    SolverError,
    TrimError,
)
from .linearize import coupling_report, decouple, linearize, sweep, validate_linear
from .manoeuvre import run_manoeuvre
from .model import INPUT_NAMES, STATE_NAMES, forces, state_derivative
from .scenario import Scenario, load_scenario, run_scenario
from .simulate import Trajectory, simulate
from .trim import TrimPoint, trim
from .vehicle import Vehicle, available_vehicles, load_vehicle

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "RemusControlError",
    "ArgumentError",
    "OutputError",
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
    "TrimPoint",
    "trim",
    "linearize",
    "decouple",
    "coupling_report",
    "sweep",
    "validate_linear",
    "Reference",
    "simulate_closed_loop",
    "Design",
    "load_design",
    "run_manoeuvre",
]
