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
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType

import numpy as np

from .errors import ParameterError
from .inputs import read_toml
from .parameters import PARAMETERS, POSITIVE, SANITY, is_number

__all__ = ["Vehicle", "load_vehicle", "available_vehicles", "validate"]

#: How many ``base`` files a parameter file may chain through.
MAX_BASE_DEPTH = 8
#: What a parameter set's name may be.
VEHICLE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")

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

    @cached_property
    def _values(self) -> np.ndarray:
        """The parameter vector, made once (``params`` is read-only): hashing, comparing and caches keyed on a vehicle read it."""
        vec = np.array([self.params[k] for k in PARAMETERS], dtype=float)
        vec.setflags(write=False)
        return vec

    @cached_property
    def _key(self) -> tuple:
        return (self.name, tuple(self._values))  # not its hash: a str's hash differs between processes

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other) -> bool:
        return isinstance(other, Vehicle) and np.array_equal(self._values, other._values)

    @property
    def mass(self) -> float:
        """Mass m = W / g (kg)."""
        return self.params["W"] / self.params["g"]

    def vector(self) -> np.ndarray:
        """Parameters as a float vector in the order of :data:`PARAMETERS`."""
        return self._values.copy()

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
            raise ParameterError(f"unknown parameter {key!r}", where=where)
        if not is_number(value):
            raise ParameterError(f"parameter {key!r} must be a number, got {value!r}", where=where)
        params[key] = float(value)


def validate(params: Mapping[str, float], where: str) -> None:
    """Check a complete parameter mapping; raise :class:`ParameterError` naming the key and the allowed range."""
    missing = [k for k in PARAMETERS if k not in params]
    if missing:
        raise ParameterError(f"missing parameter(s) {', '.join(missing)}", where=where)
    for key, value in params.items():
        if not math.isfinite(value) and not (key == "delta_rate_max" and value == math.inf):
            raise ParameterError(f"parameter {key!r} must be finite, got {value}", where=where)
    for key in POSITIVE:
        if not params[key] > 0:
            raise ParameterError(f"parameter {key!r} must be > 0, got {params[key]}", where=where)
    lo, hi = SANITY["W"]
    if not lo <= params["W"] <= hi:
        raise ParameterError(f"parameter 'W' = {params['W']:g} N is outside the sane range [{lo:g}, {hi:g}] N", where=where)
    lo, hi = SANITY["B/W"]
    ratio = params["B"] / params["W"]
    if not lo <= ratio <= hi:
        raise ParameterError(
            f"B / W = {params['B']:g} / {params['W']:g} = {ratio:.3f} is outside [{lo:g}, {hi:g}]: "
            f"net buoyancy {params['B'] - params['W']:+.4g} N is not a trimmable vehicle (check units and digits)",
            where=where,
        )
    lo, hi = SANITY["g"]
    if not lo <= params["g"] <= hi:
        raise ParameterError(f"parameter 'g' = {params['g']:g} m/s^2 is outside [{lo:g}, {hi:g}]", where=where)
    if params["delta_max"] >= SANITY["delta_max"][1]:
        raise ParameterError(
            f"parameter 'delta_max' must be below 90 deg, got {math.degrees(params['delta_max']):g} deg", where=where
        )
    if params["diameter"] > params["length"]:
        raise ParameterError(
            f"parameter 'diameter' = {params['diameter']:g} m exceeds 'length' = {params['length']:g} m", where=where
        )
    from .model import mass_matrix_from_params

    M = mass_matrix_from_params(params)
    with np.errstate(over="ignore", invalid="ignore"):
        sym = 0.5 * (M + M.T)
    if not np.all(np.isfinite(sym)):  # finite parameters whose products overflow (eigvalsh would not converge)
        big = max(params, key=lambda k: abs(params[k]) if math.isfinite(params[k]) else 0.0)
        raise ParameterError(
            f"the mass matrix overflows (an entry beyond {np.finfo(float).max:.3g}); the largest parameter is "
            f"{big!r} = {params[big]:g}: check units and digits",
            where=where,
        )
    eig = np.linalg.eigvalsh(sym)
    if eig.min() <= 0:
        raise ParameterError(
            f"mass matrix is not positive definite (smallest eigenvalue {eig.min():.4g}); "
            "check the mass (W, g), inertias (Ixx, Iyy, Izz), zg and the added-mass "
            "coefficients (Xudot, Yvdot, Zwdot, Kpdot, Mqdot, Nrdot, Yrdot, Zqdot, Mwdot, Nvdot)",
            where=where,
        )


def _read_toml(path: Path) -> dict:
    return read_toml(path, ParameterError, "vehicle")[0]


def _parse_file(path: Path, seen: tuple[str, ...] = ()) -> Vehicle:
    data = _read_toml(path)
    where = str(path)
    allowed = {"name", "description", "base", "parameters"}
    for key in data:
        if key not in allowed:
            raise ParameterError(f"unknown top-level key {key!r} (allowed: {', '.join(sorted(allowed))})", where=where)
    table = data.get("parameters")
    if not isinstance(table, dict):
        raise ParameterError("missing table [parameters]", where=where)
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not VEHICLE_NAME.fullmatch(name):
        raise ParameterError(
            f"key 'name' = {name!r} is not a valid name (1 to 64 letters, digits, '_', '-', '.', '+')", where=where
        )
    if not isinstance(data.get("description", ""), str):
        raise ParameterError("key 'description' must be a string", where=where)
    params: dict[str, float] = {}
    sources: dict[str, str] = {}
    if "base" in data:
        base_name = data["base"]
        if not isinstance(base_name, str):
            raise ParameterError("key 'base' must name another parameter set or file", where=where)
        here = _identity(path)
        if len(seen) >= MAX_BASE_DEPTH:
            raise ParameterError(f"key 'base': more than {MAX_BASE_DEPTH} files chained through 'base'", where=where)
        base = _load_named_or_path(base_name, seen + (here,), relative_to=path.parent)
        params.update(base.params)
        sources.update(base.sources)
    for key, entry in table.items():
        if key not in PARAMETERS:
            raise ParameterError(f"unknown parameter {key!r} in [parameters]", where=where)
        unit = PARAMETERS[key][0]
        if isinstance(entry, dict):
            extra = set(entry) - {"value", "unit", "source", "note"}
            if extra:
                raise ParameterError(f"parameter {key!r}: unknown field(s) {', '.join(sorted(map(repr, extra)))}", where=where)
            if "value" not in entry:
                raise ParameterError(f"parameter {key!r}: missing 'value'", where=where)
            value, given_unit = entry["value"], entry.get("unit", unit)
            sources[key] = str(entry.get("source", ""))
        else:
            value, given_unit = entry, unit
        if not is_number(value):
            raise ParameterError(f"parameter {key!r} must be a number, got {value!r}", where=where)
        factor = 1.0
        if given_unit != unit:
            conv = _ANGLE_UNITS.get(unit, {})
            if not isinstance(given_unit, str) or given_unit not in conv:
                raise ParameterError(
                    f"parameter {key!r} has unit {given_unit!r}; expected {unit!r}"
                    + (f" or one of {sorted(conv)}" if conv else ""),
                    where=where,
                )
            factor = conv[given_unit]
        params[key] = float(value) * factor
    validate(params, where)
    return Vehicle(name, params, where, sources)


def _identity(path: Path) -> str:
    """What makes two paths the same file (for the ``base`` cycle check)."""
    try:
        return str(Path(path).resolve())
    except OSError:
        return str(path)


def _load_named_or_path(name_or_path: str | Path, seen=(), relative_to: Path | None = None) -> Vehicle:
    text = str(name_or_path)
    if not seen and relative_to is None:
        path = Path(text)
        try:
            stamp = path.stat().st_mtime_ns if path.is_file() else None
        except (OSError, ValueError):
            stamp = None
        return _cached_load(text, stamp)
    return _load_uncached(text, seen, relative_to)


@lru_cache(maxsize=64)
def _cached_load(text: str, stamp) -> Vehicle:
    """Loads are cached by name (shipped sets) or by path and modification time (user files)."""
    return _load_uncached(text, (), None)


def _load_uncached(text: str, seen, relative_to) -> Vehicle:
    if "\0" in text:
        raise ParameterError("a vehicle name or path cannot contain a NUL character", where=repr(text))
    if text in available_vehicles():
        with resources.as_file(resources.files("remus_control") / "vehicles" / f"{text}.toml") as p:
            return _parse_file(Path(p), seen)
    path = Path(text)
    if relative_to is not None and not path.is_absolute() and not path.exists():
        path = relative_to / path
    if seen and _identity(path) in seen:
        raise ParameterError("key 'base' makes a cycle: " + " -> ".join(list(seen) + [_identity(path)]), where=seen[-1])
    if path.suffix != ".toml" and not path.exists():
        raise ParameterError(f"unknown vehicle {text!r}: neither a shipped set ({', '.join(available_vehicles())}) nor a file")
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
