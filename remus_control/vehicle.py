"""Vehicle parameter sets: loading, validation and the immutable :class:`Vehicle`.

A parameter file is TOML::

    name = "prestero2001"
    description = "..."
    [parameters]
    Zuuds = { value = -9.64, unit = "kg/(m rad)", source = "Table 4.3" }

Every key of :data:`PARAMETERS` must be present, with the unit given there (angles
may be written in ``deg`` where the schema says ``rad``; they are converted once,
here). A file may instead name a ``base`` set and list only the parameters it
changes.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from .errors import ParameterError

__all__ = ["PARAMETERS", "Vehicle", "load_vehicle", "available_vehicles"]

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
POSITIVE = ("W", "B", "g", "Ixx", "Iyy", "Izz", "delta_max", "delta_rate_max", "X_prop_max")

_DEG = math.pi / 180.0
_ANGLE_UNITS = {"rad": {"deg": _DEG, "rad": 1.0}, "rad/s": {"deg/s": _DEG, "rad/s": 1.0}}


def available_vehicles() -> list[str]:
    """Names of the parameter sets shipped with the package."""
    folder = resources.files("remus_control") / "vehicles"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


@dataclass(frozen=True)
class Vehicle:
    """An immutable, validated REMUS parameter set.

    Coefficients are readable by the paper's names (``vehicle.Zuuds``), in SI units
    and radians. Use :func:`load_vehicle` to make one and :meth:`replace` to derive
    a modified copy.

    Attributes
    ----------
    name : str
        Name of the parameter set (file stem, or the ``name`` key of the file).
    params : Mapping[str, float]
        All parameters of :data:`PARAMETERS`, SI units.
    source : str
        Where it was loaded from (file path) and which overrides were applied.
    sources : Mapping[str, str]
        Per parameter, the table of the thesis (or other reference) it comes from.
    """

    name: str
    params: Mapping[str, float]
    source: str = ""
    sources: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "sources", MappingProxyType(dict(self.sources)))

    def __getattr__(self, key: str) -> float:
        params = object.__getattribute__(self, "params")
        try:
            return params[key]
        except KeyError:
            raise AttributeError(f"Vehicle has no parameter {key!r}") from None

    def __hash__(self) -> int:
        return hash((self.name, tuple(self.vector())))

    def __eq__(self, other) -> bool:
        return isinstance(other, Vehicle) and np.array_equal(self.vector(), other.vector())

    @property
    def mass(self) -> float:
        """Mass m = W / g (kg)."""
        return self.params["W"] / self.params["g"]

    def vector(self) -> np.ndarray:
        """Parameters as a float vector in the order of :data:`PARAMETERS`."""
        return np.array([self.params[k] for k in PARAMETERS], dtype=float)

    def digest(self) -> str:
        """SHA-256 of the parameter values (reports use it to identify the set)."""
        return hashlib.sha256(self.vector().tobytes()).hexdigest()

    def replace(self, name: str | None = None, **overrides: float) -> Vehicle:
        """A validated copy with some parameters changed (SI units)."""
        params = dict(self.params)
        _apply_overrides(params, overrides, f"overrides of {self.name}")
        desc = ", ".join(f"{k}={v:g}" for k, v in overrides.items())
        new = Vehicle(name or self.name, params, f"{self.source} + {{{desc}}}", self.sources)
        validate(new.params, f"{self.name} with overrides")
        return new

    def mass_matrix(self) -> np.ndarray:
        """The constant 6x6 rigid-body plus added-mass matrix (SI units)."""
        from .model import mass_matrix_numeric

        return mass_matrix_numeric(self)

    def summary(self) -> str:
        """A few lines a person reads: name, masses, buoyancy, fin limit."""
        p = self.params
        return (
            f"vehicle {self.name}: m = {self.mass:.2f} kg, W = {p['W']:g} N, B = {p['B']:g} N "
            f"(net buoyancy {p['B'] - p['W']:+.2f} N), zg = {p['zg']:g} m, "
            f"fin limit {math.degrees(p['delta_max']):.1f} deg"
        )


def _apply_overrides(params: dict, overrides: Mapping[str, float], where: str) -> None:
    for key, value in overrides.items():
        if key not in PARAMETERS:
            raise ParameterError(f"{where}: unknown parameter {key!r}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{where}: parameter {key!r} must be a number, got {value!r}")
        params[key] = float(value)


def validate(params: Mapping[str, float], where: str) -> None:
    """Check a complete parameter mapping; raise :class:`ParameterError` naming the key."""
    missing = [k for k in PARAMETERS if k not in params]
    if missing:
        raise ParameterError(f"{where}: missing parameter(s) {', '.join(missing)}")
    for key, value in params.items():
        if not math.isfinite(value) and not (key == "delta_rate_max" and value == math.inf):
            raise ParameterError(f"{where}: parameter {key!r} must be finite, got {value}")
    for key in POSITIVE:
        if not params[key] > 0:
            raise ParameterError(f"{where}: parameter {key!r} must be > 0, got {params[key]}")
    if params["delta_max"] >= math.pi / 2:
        raise ParameterError(
            f"{where}: parameter 'delta_max' must be below 90 deg, got {math.degrees(params['delta_max']):g} deg"
        )
    from .model import mass_matrix_from_params

    M = mass_matrix_from_params(params)
    eig = np.linalg.eigvalsh(0.5 * (M + M.T))
    if eig.min() <= 0:
        raise ParameterError(
            f"{where}: mass matrix is not positive definite (smallest eigenvalue {eig.min():.4g}); "
            "check the mass (W, g), inertias (Ixx, Iyy, Izz), zg and the added-mass "
            "coefficients (Xudot, Yvdot, Zwdot, Kpdot, Mqdot, Nrdot, Yrdot, Zqdot, Mwdot, Nvdot)"
        )


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"{path}: no such vehicle file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from None


def _parse_file(path: Path, seen: tuple[str, ...] = ()) -> Vehicle:
    data = _read_toml(path)
    where = str(path)
    allowed = {"name", "description", "base", "parameters"}
    for key in data:
        if key not in allowed:
            raise ParameterError(f"{where}: unknown top-level key {key!r} (allowed: {', '.join(sorted(allowed))})")
    table = data.get("parameters")
    if not isinstance(table, dict):
        raise ParameterError(f"{where}: missing table [parameters]")
    name = data.get("name", path.stem)
    if not isinstance(name, str):
        raise ParameterError(f"{where}: key 'name' must be a string")
    params: dict[str, float] = {}
    sources: dict[str, str] = {}
    if "base" in data:
        base_name = data["base"]
        if not isinstance(base_name, str) or base_name in seen:
            raise ParameterError(f"{where}: key 'base' must name another parameter set (no cycles)")
        base = _load_named_or_path(base_name, seen + (str(path),), relative_to=path.parent)
        params.update(base.params)
        sources.update(base.sources)
    for key, entry in table.items():
        if key not in PARAMETERS:
            raise ParameterError(f"{where}: unknown parameter {key!r} in [parameters]")
        unit = PARAMETERS[key][0]
        if isinstance(entry, dict):
            extra = set(entry) - {"value", "unit", "source", "note"}
            if extra:
                raise ParameterError(f"{where}: parameter {key!r}: unknown field(s) {', '.join(sorted(extra))}")
            if "value" not in entry:
                raise ParameterError(f"{where}: parameter {key!r}: missing 'value'")
            value, given_unit = entry["value"], entry.get("unit", unit)
            sources[key] = str(entry.get("source", ""))
        else:
            value, given_unit = entry, unit
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{where}: parameter {key!r} must be a number, got {value!r}")
        factor = 1.0
        if given_unit != unit:
            conv = _ANGLE_UNITS.get(unit, {})
            if given_unit not in conv:
                raise ParameterError(
                    f"{where}: parameter {key!r} has unit {given_unit!r}; expected {unit!r}"
                    + (f" or one of {sorted(conv)}" if conv else "")
                )
            factor = conv[given_unit]
        params[key] = float(value) * factor
    validate(params, where)
    return Vehicle(name, params, where, sources)


def _load_named_or_path(name_or_path: str | Path, seen=(), relative_to: Path | None = None) -> Vehicle:
    text = str(name_or_path)
    if not seen and relative_to is None:
        path = Path(text)
        stamp = path.stat().st_mtime_ns if path.is_file() else None
        return _cached_load(text, stamp)
    return _load_uncached(text, seen, relative_to)


@lru_cache(maxsize=64)
def _cached_load(text: str, stamp) -> Vehicle:
    """Loads are cached by name (shipped sets) or by path and modification time (user files)."""
    return _load_uncached(text, (), None)


def _load_uncached(text: str, seen, relative_to) -> Vehicle:
    if text in available_vehicles():
        with resources.as_file(resources.files("remus_control") / "vehicles" / f"{text}.toml") as p:
            return _parse_file(Path(p), seen)
    path = Path(text)
    if relative_to is not None and not path.is_absolute() and not path.exists():
        path = relative_to / path
    if path.suffix != ".toml" and not path.exists():
        raise ParameterError(f"unknown vehicle {text!r}: not a shipped set ({', '.join(available_vehicles())}) nor a file")
    return _parse_file(path, seen)


def load_vehicle(name_or_path: str | Path | Vehicle = "prestero2001", **overrides: float) -> Vehicle:
    """Load and validate a vehicle parameter set.

    Parameters
    ----------
    name_or_path : str or Path or Vehicle
        A shipped set (``prestero2001``, the default; ``prestero2001-unadjusted``;
        ``prestero2001-table8.2``), or the path of a TOML file of the same schema.
        A :class:`Vehicle` is passed through (overrides applied).
    **overrides : float
        Parameters to change, SI units (e.g. ``B=299.0`` for neutral buoyancy).

    Returns
    -------
    Vehicle

    Raises
    ------
    ParameterError
        Unknown or missing keys, non-numbers, non-positive mass/inertia/weight, a
        mass matrix that is not positive definite; the message names file and key.
    """
    vehicle = name_or_path if isinstance(name_or_path, Vehicle) else _load_named_or_path(name_or_path)
    return vehicle.replace(**overrides) if overrides else vehicle
