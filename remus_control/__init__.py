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
from .linear_quality import CouplingReport, coupling_report, validate_linear
from .linearize import LinearModel, decouple, linearize
from .manoeuvre import run_manoeuvre
from .model import INPUT_NAMES, STATE_NAMES, forces, state_derivative
from .scenario import OpenLoopScenario, load_scenario, run_scenario
from .simulate import Trajectory, simulate
from .sweep import SweepTable, sweep
from .trim import TrimPoint, trim
from .vehicle import Vehicle, available_vehicles, load_vehicle
from .version import __version__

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
    "OpenLoopScenario",
    "load_scenario",
    "run_scenario",
    "TrimPoint",
    "trim",
    "linearize",
    "decouple",
    "LinearModel",
    "CouplingReport",
    "SweepTable",
    "coupling_report",
    "sweep",
    "validate_linear",
    "Reference",
    "simulate_closed_loop",
    "Design",
    "load_design",
    "run_manoeuvre",
]
