"""The schema of a vehicle parameter set: every parameter's name, SI unit and meaning, and its sane ranges.

A leaf module: the model reads the parameter order from here, the vehicle loader
validates against it, and the verification's coefficient uncertainty scales the
hydrodynamic entries. Names follow the paper (``Zuuds`` is Z_{uu delta_s}).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Protocol

import numpy as np

__all__ = ["PARAMETERS", "PARAMETER_INDEX", "POSITIVE", "SANITY", "HYDRODYNAMIC", "ParameterSet", "is_number"]

#: Parameter name -> (SI unit, meaning). The one schema of a vehicle file.
#: Names follow the paper (Zuuds is Z_{uu delta_s}); units are the thesis's.
PARAMETERS: dict[str, tuple[str, str]] = {
    # mass properties and hydrostatics
    "W": ("N", "weight"),
    "B": ("N", "buoyancy"),
    "g": ("m/s^2", "gravitational acceleration"),
    "xg": ("m", "centre of gravity, x (body frame, from the CB)"),
    "yg": ("m", "centre of gravity, y"),
    "zg": ("m", "centre of gravity, z"),
    "xb": ("m", "centre of buoyancy, x (0: the body origin is the CB)"),
    "yb": ("m", "centre of buoyancy, y"),
    "zb": ("m", "centre of buoyancy, z"),
    "Ixx": ("kg m^2", "roll inertia"),
    "Iyy": ("kg m^2", "pitch inertia"),
    "Izz": ("kg m^2", "yaw inertia"),
    # surge
    "Xuu": ("kg/m", "axial drag"),
    "Xudot": ("kg", "added mass"),
    "Xwq": ("kg/rad", "added mass cross term"),
    "Xqq": ("kg m/rad", "added mass cross term"),
    "Xvr": ("kg/rad", "added mass cross term"),
    "Xrr": ("kg m/rad", "added mass cross term"),
    # sway
    "Yvv": ("kg/m", "cross-flow drag"),
    "Yrr": ("kg m/rad^2", "cross-flow drag"),
    "Yuv": ("kg/m", "body lift and fin lift"),
    "Yvdot": ("kg", "added mass"),
    "Yrdot": ("kg m/rad", "added mass"),
    "Yur": ("kg/rad", "added mass cross term and fin lift"),
    "Ywp": ("kg/rad", "added mass cross term"),
    "Ypq": ("kg m/rad", "added mass cross term"),
    "Yuudr": ("kg/(m rad)", "rudder lift"),
    # heave
    "Zww": ("kg/m", "cross-flow drag"),
    "Zqq": ("kg m/rad^2", "cross-flow drag"),
    "Zuw": ("kg/m", "body lift and fin lift"),
    "Zwdot": ("kg", "added mass"),
    "Zqdot": ("kg m/rad", "added mass"),
    "Zuq": ("kg/rad", "added mass cross term and fin lift"),
    "Zvp": ("kg/rad", "added mass cross term"),
    "Zrp": ("kg/rad", "added mass cross term"),
    "Zuuds": ("kg/(m rad)", "stern-plane lift"),
    # roll
    "Kpp": ("kg m^2/rad^2", "rolling resistance"),
    "Kpdot": ("kg m^2/rad", "added mass"),
    # pitch
    "Mww": ("kg", "cross-flow drag"),
    "Mqq": ("kg m^2/rad^2", "cross-flow drag"),
    "Muw": ("kg", "body and fin lift, Munk moment"),
    "Mwdot": ("kg m", "added mass"),
    "Mqdot": ("kg m^2/rad", "added mass"),
    "Muq": ("kg m/rad", "added mass cross term and fin lift"),
    "Mvp": ("kg m/rad", "added mass cross term"),
    "Mrp": ("kg m^2/rad^2", "added mass cross term"),
    "Muuds": ("kg/rad", "stern-plane lift moment"),
    # yaw
    "Nvv": ("kg", "cross-flow drag"),
    "Nrr": ("kg m^2/rad^2", "cross-flow drag"),
    "Nuv": ("kg", "body and fin lift, Munk moment"),
    "Nvdot": ("kg m", "added mass"),
    "Nrdot": ("kg m^2/rad", "added mass"),
    "Nur": ("kg m/rad", "added mass cross term and fin lift"),
    "Nwp": ("kg m/rad", "added mass cross term"),
    "Npq": ("kg m^2/rad^2", "added mass cross term"),
    "Nuudr": ("kg/rad", "rudder lift moment"),
    # propeller and fins
    "X_prop": ("N", "propeller thrust at 1500 rpm"),
    "K_prop": ("N m", "propeller torque at 1500 rpm"),
    "X_prop_max": ("N", "largest thrust the propeller can give (trim bound)"),
    "delta_max": ("rad", "fin deflection limit"),
    "delta_rate_max": ("rad/s", "fin rate limit (inf: none)"),
    # geometry (documentation and drawing; not in the equations of motion)
    "fin_area": ("m^2", "planform area of one fin"),
    "fin_span": ("m", "fin span"),
    "x_fin": ("m", "fin post position from the CB"),
    "length": ("m", "hull length"),
    "diameter": ("m", "hull diameter"),
}

#: Parameters that must be strictly positive.
POSITIVE = ("W", "B", "g", "Ixx", "Iyy", "Izz", "delta_max", "delta_rate_max", "X_prop_max", "length", "diameter")
#: Physical sanity of a parameter set: (low, high) of each checked quantity, SI units.
#: A file outside them is almost certainly a typo (a unit slip, an extra digit).
SANITY = {
    "W": (1.0, 1.0e5),  # N: a 0.1 kg to 10 t vehicle
    "B/W": (0.9, 1.1),  # buoyancy within 10 % of the weight (REMUS: 306 / 299 = 1.023)
    "g": (9.7, 9.9),  # m/s^2, on Earth
    "delta_max": (0.0, math.pi / 2),  # rad, open interval
}
#: Position of each parameter in :data:`PARAMETERS` (and in the model's parameter vector).
PARAMETER_INDEX = {name: i for i, name in enumerate(PARAMETERS)}
#: The hydrodynamic coefficients (scaled by coefficient uncertainty): every X*, Y*, Z*, K*, M*, N* but the propeller.
HYDRODYNAMIC = tuple(k for k in PARAMETERS if k[0] in "XYZKMN" and k not in ("X_prop", "K_prop", "X_prop_max"))


def is_number(value) -> bool:
    """A real number (Python or numpy), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


class ParameterSet(Protocol):
    """What the model reads of a vehicle: its parameters by name and as a vector in :data:`PARAMETERS` order."""

    name: str
    params: Mapping[str, float]

    def vector(self) -> np.ndarray: ...
