"""remus-control: a control-design workbench for the REMUS 100 AUV.

The public API: parameters -> model -> simulate / trim / linearise -> autopilots
-> verify -> report. Names are imported on first use (PEP 562): ``import remus_control``
loads no numerics, so the command line starts at once and ``remus_control.trim`` does
not pull in python-control or matplotlib (``tests/test_structure.py`` holds that).
"""

from __future__ import annotations

import importlib
import sys
import types

from .allocator import keep_freed_memory
from .reproducibility import pin_blas_kernel
from .version import __version__

pin_blas_kernel()  # before numpy loads: one BLAS kernel on every x86-64 machine (reproducibility.py)
keep_freed_memory()  # a run's freed arrays are reused by the next, not faulted in again (allocator.py)

#: Public name -> the module that defines it.
_WHERE = {
    "Reference": "closedloop",
    "simulate_closed_loop": "closedloop",
    "Design": "designs",
    "load_design": "designs",
    "ArgumentError": "errors",
    "DesignError": "errors",
    "OutputError": "errors",
    "ParameterError": "errors",
    "RemusControlError": "errors",
    "ScenarioError": "errors",
    "SimulationError": "errors",
    "SolverError": "errors",
    "TrimError": "errors",
    "WorkerError": "errors",
    "CouplingReport": "linear_quality",
    "coupling_report": "linear_quality",
    "validate_linear": "linear_quality",
    "LinearModel": "linearize",
    "decouple": "linearize",
    "linearize": "linearize",
    "run_manoeuvre": "manoeuvre",
    "CampaignResult": "campaign",
    "INPUT_NAMES": "model",
    "STATE_NAMES": "model",
    "forces": "model",
    "state_derivative": "model",
    "MonteCarlo": "scenarios",
    "Scenario": "scenarios",
    "OpenLoopScenario": "scenario",
    "load_scenario": "scenario",
    "run_scenario": "scenario",
    "Trajectory": "simulate",
    "simulate": "simulate",
    "SweepTable": "sweep",
    "sweep": "sweep",
    "TrimPoint": "trim",
    "trim": "trim",
    "Vehicle": "vehicle",
    "available_vehicles": "vehicle",
    "load_vehicle": "vehicle",
    "verify": "verification",
    "build_report": "report",
    "__version__": "version",
}


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'remus_control' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # the next access is a plain lookup
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


class _Package(types.ModuleType):
    """``trim``, ``simulate``, ``linearize``, ``sweep`` name a function and the module that holds it.

    Importing the module sets the package attribute to the module; the public name is the
    function, so a same-named submodule attribute resolves to its function (use
    ``from remus_control.trim import ...`` for the module's other names).
    """

    def __getattribute__(self, name):
        value = super().__getattribute__(name)
        if isinstance(value, types.ModuleType) and _WHERE.get(name) == name:
            return getattr(value, name)
        return value


sys.modules[__name__].__class__ = _Package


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
    "WorkerError",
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
    "Scenario",
    "MonteCarlo",
    "verify",
    "CampaignResult",
    "build_report",
]
