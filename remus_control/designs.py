"""Autopilot design files (``designs/*.toml``): schema, validation, building the autopilot.

See ``designs/README.md`` for the annotated schema. Units in the file are the ones
a person writes (m, s, degrees); they are converted to SI and radians once, by the
method's declared parameters. The method list and each method's parameter schema come
from the registry :data:`remus_control.autopilots.METHODS`; this module holds only
the generic validator and the :class:`Design` type. Every error names the file, the
key and the allowed range.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import DesignError, ParameterError, TrimError
from .fileio import check_name, read_toml
from .loops import LOOPS
from .parameters import is_number
from .requirements import REQUIREMENTS
from .vehicle import Vehicle, load_vehicle

__all__ = ["Design", "load_design", "schema", "method_names", "TOP", "ACTUATOR", "MANOEUVRE"]

INF = math.inf
DEG = math.pi / 180

# key -> (kind, low, high, default); kind: "float", "float>" (low bound excluded), "int", "bool",
# "str:<choices>", "list:<n>" (n weights, each > low), "table"
TOP = {
    "name": ("str", None, None, None),
    "description": ("str", None, None, ""),
    "vehicle": ("str", None, None, "prestero2001"),
    "speed": ("float", 0.3, 3.0, None),
    "loop": ("str:" + "|".join([*LOOPS, "both"]), None, None, None),
    "method": ("str", None, None, None),  # one of the registry's names (checked against it at load time)
    "sample_time": ("float", 0.01, 2.0, None),
    "plant_dt": ("float", 0.001, 0.1, 0.01),
    **{loop: ("table", None, None, None) for loop in LOOPS},
    "actuator": ("table", None, None, None),
    "manoeuvre": ("table", None, None, None),
    "requirements": ("table", None, None, None),
    "tune": ("table", None, None, None),
}
ACTUATOR = {
    "fin_limit_deg": ("float", 0.5, None, None),  # high bound: the vehicle's limit
    "fin_rate_limit_deg_s": ("float", 1.0, INF, INF),
    "servo_time_constant_s": ("float", 0.0, 2.0, 0.0),
}
MANOEUVRE = {
    "depth_step_m": ("float", -50.0, 50.0, 0.0),
    "heading_step_deg": ("float", -180.0, 180.0, 0.0),
    "initial_heading_deg": ("float", -360.0, 360.0, 0.0),
    "duration_s": ("float", 1.0, 1800.0, 60.0),
    "settling_band_pct": ("float", 0.1, 50.0, 5.0),
    "large_depth_step_m": ("float", -50.0, 50.0, 20.0),
    "large_heading_step_deg": ("float", -180.0, 180.0, 150.0),
}


def _methods() -> dict:
    from .autopilots import METHODS  # the registry (imported when a design is read, not with the package)

    return METHODS


def method_names() -> list[str]:
    """The design methods a file may name (the registry's keys)."""
    return sorted(_methods())


def schema(method: str, loop: str) -> dict:
    """The validator's schema of a method's loop table: key -> (kind, low, high, default)."""
    return _methods()[method].schema(loop)


def _check(where: str, table: dict, schema: dict, section: str) -> dict:
    out = {}
    prefix = f"{section}." if section else ""
    if not isinstance(table, dict):
        raise DesignError(f"[{section}] must be a table, got {table!r}", where=where)
    for key in table:
        if key not in schema:
            raise DesignError(f"unknown key {prefix + str(key)!r} (allowed: {', '.join(sorted(schema))})", where=where)
    for key, (kind, lo, hi, default) in schema.items():
        if key not in table:
            if default is None and kind != "table":
                raise DesignError(f"missing key {prefix}{key!r}", where=where)
            out[key] = default
            continue
        val = table[key]
        name = f"{prefix}{key}"
        if kind == "table":
            if not isinstance(val, dict):
                raise DesignError(f"{name!r} must be a table", where=where)
        elif kind.startswith("str"):
            if not isinstance(val, str):
                raise DesignError(f"key {name!r} must be a string, got {val!r}", where=where)
            if ":" in kind and val not in kind.split(":")[1].split("|"):
                raise DesignError(f"key {name!r} = {val!r}; allowed: {kind.split(':')[1].replace('|', ', ')}", where=where)
        elif kind == "bool":
            if not isinstance(val, bool):
                raise DesignError(f"key {name!r} must be true or false, got {val!r}", where=where)
        elif kind.startswith("list"):
            n = int(kind.split(":")[1])
            if not isinstance(val, list) or len(val) != n or not all(_is_num(v) for v in val):
                raise DesignError(f"key {name!r} must be a list of {n} numbers, got {val!r}", where=where)
            if not all(math.isfinite(v) for v in val):
                raise DesignError(f"key {name!r}: weights must be finite, got {val!r}", where=where)
            if any(not v > lo for v in val):
                raise DesignError(f"key {name!r}: weights must be positive (> 0), got {val!r}", where=where)
            val = [float(v) for v in val]
        else:
            if kind == "int" and not (isinstance(val, int) and not isinstance(val, bool)):
                raise DesignError(f"key {name!r} must be an integer, got {val!r}", where=where)
            if not _is_num(val):
                raise DesignError(f"key {name!r} must be a number, got {val!r}", where=where)
            val = int(val) if kind == "int" else float(val)
            open_low = kind.endswith(">")  # "float>": the lower bound itself is excluded (a weight > 0)
            lo_ok = lo is None or (val > lo if open_low else val >= lo)
            if not math.isfinite(val) and not (val == INF and hi == INF):
                raise DesignError(f"key {name!r} must be a finite number, got {val}", where=where)
            if not lo_ok or (hi is not None and val > hi):
                rng = f"{'(' if open_low else '['}{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
                raise DesignError(f"key {name!r} = {val} is out of range {rng}", where=where)
        out[key] = val
    return out


def _is_num(v) -> bool:
    return is_number(v)


@dataclass
class Design:
    """A validated design (file units kept in ``params``; SI conversions by the builders).

    Attributes
    ----------
    name, description, path : str
    vehicle_ref : str
        Parameter set name or path (relative paths are resolved against the file).
    speed : float
        Trim speed (m/s).
    loop : str
        ``depth``, ``heading`` or ``both``.
    method : str
    sample_time, plant_dt : float
        s.
    params : dict
        ``{"depth": {...}, "heading": {...}}``: method parameters in file units.
    actuator, manoeuvre, requirements, tune : dict
    digest : str
        SHA-256 of the file's bytes.
    """

    name: str
    description: str
    path: str
    vehicle_ref: str
    speed: float
    loop: str
    method: str
    sample_time: float
    plant_dt: float
    params: dict
    actuator: dict
    manoeuvre: dict
    requirements: dict
    tune: dict = field(default_factory=dict)
    digest: str = ""
    raw: dict = field(default_factory=dict)

    @property
    def loops(self) -> tuple:
        """The loops the design closes, in the order of :data:`~remus_control.loops.LOOPS`."""
        return tuple(LOOPS) if self.loop == "both" else (self.loop,)

    def vehicle(self) -> Vehicle:
        """The design's vehicle parameter set."""
        ref = self.vehicle_ref
        p = Path(ref)
        if ref.endswith(".toml") and not p.is_absolute():
            p = Path(self.path).parent / p
            ref = str(p)
        try:
            return load_vehicle(ref)
        except ParameterError as exc:
            raise DesignError(f"key 'vehicle': {exc}", where=self.path) from None

    def trim_point(self, vehicle: Vehicle | None = None):
        """Level trim at the design speed."""
        from .trim import trim

        v = vehicle or self.vehicle()
        try:
            return trim(v, self.speed)
        except TrimError as exc:
            raise DesignError(f"key 'speed' = {self.speed} m/s: {exc}", where=self.path) from None

    def actuator_model(self, offset=(0.0, 0.0)):
        """The design's fin servos (limit, rate limit, lag) with a misalignment ``offset`` (rad)."""
        from .actuators import Actuator

        a = self.actuator
        return Actuator(
            limit=a["fin_limit_deg"] * DEG,
            rate_limit=a["fin_rate_limit_deg_s"] * DEG,
            time_constant=a["servo_time_constant_s"],
            offset=tuple(offset),
        )

    def build(self, vehicle: Vehicle | None = None, trim_point=None):
        """The autopilot, designed by its method on the loops' decoupled linear models at the design's trim.

        Parameters
        ----------
        vehicle : Vehicle, optional
            Design vehicle (default: the file's).
        trim_point : TrimPoint, optional
            Trim to design at (default: level flight at ``speed``).
        """
        from .autopilots import Combined, DesignSetup
        from .linearize import decouple_loop, linearize

        v = vehicle or self.vehicle()
        tp = trim_point or self.trim_point(v)
        full = linearize(v, tp)
        setup = DesignSetup(
            trim=tp,
            models={loop: decouple_loop(full, loop) for loop in self.loops},
            full=full,
            dt=self.sample_time,
            fin_limit=self.actuator["fin_limit_deg"] * DEG,
            fin_rate=self.actuator["fin_rate_limit_deg_s"] * DEG,
            where=self.path,
        )
        method = _methods()[self.method]
        built = [method.build(loop, setup, method.settings(loop, self.params[loop])) for loop in self.loops]
        return Combined(*built) if len(built) == 2 else built[0]

    def with_params(self, changes: dict[str, float]) -> Design:
        """A copy with method parameters changed: keys ``"depth.kp_theta"``, ``"heading.Q[2]"`` ..."""
        import copy

        raw = copy.deepcopy(self.raw)
        for key, value in changes.items():
            loop, _, name = key.partition(".")
            raw.setdefault(loop, {})
            if name.endswith("]"):
                base, idx = name[:-1].split("[")
                raw[loop][base][int(idx)] = value
            else:
                raw[loop][name] = value
        return _from_dict(raw, self.path, self.digest)


def load_design(path: str | Path) -> Design:
    """Load and validate a design file.

    Raises
    ------
    DesignError
        Unknown keys, wrong types, out-of-range values (negative sample time,
        non-positive weights, a fin limit above the vehicle's); the message names
        the file and the key.
    """
    data, blob = read_toml(Path(path), DesignError, "design")
    where = str(path)
    return _from_dict(data, where, hashlib.sha256(blob).hexdigest())


def _from_dict(data: dict[str, Any], where: str, digest: str) -> Design:
    top = _check(where, data, TOP, "")
    why = check_name(top["name"])
    if why:
        raise DesignError(f"key 'name' {why}; it names the report folder and output files", where=where)
    d = Design(
        name=top["name"],
        description=top["description"],
        path=where,
        vehicle_ref=top["vehicle"],
        speed=top["speed"],
        loop=top["loop"],
        method=top["method"],
        sample_time=top["sample_time"],
        plant_dt=top["plant_dt"],
        params={},
        actuator={},
        manoeuvre={},
        requirements={},
        digest=digest,
        raw=data,
    )
    ratio = d.sample_time / d.plant_dt
    if abs(ratio - round(ratio)) > 1e-9:
        raise DesignError(f"key 'sample_time' = {d.sample_time} s must be a multiple of plant_dt = {d.plant_dt} s", where=where)
    vehicle = d.vehicle()
    vlim = math.degrees(vehicle.delta_max)
    act = data.get("actuator", {})
    schema = dict(ACTUATOR, fin_limit_deg=("float", 0.5, round(vlim, 9), round(vlim, 9)))
    d.actuator = _check(where, act, schema, "actuator")
    methods = _methods()
    if d.method not in methods:
        raise DesignError(f"key 'method' = {d.method!r}; allowed: {', '.join(sorted(methods))}", where=where)
    method = methods[d.method]
    for loop in LOOPS:
        if loop in d.loops:
            if loop not in method.loops():
                raise DesignError(f"method {d.method!r} has no {loop} loop (it has: {', '.join(method.loops())})", where=where)
            if loop not in data:
                raise DesignError(f"missing table [{loop}] of the {d.method} {loop} loop", where=where)
            d.params[loop] = _check(where, data[loop], method.schema(loop), loop)
        elif loop in data:
            raise DesignError(f"table [{loop}] given but loop = {d.loop!r}", where=where)
    d.manoeuvre = _check(where, data.get("manoeuvre", {}), MANOEUVRE, "manoeuvre")
    req = data.get("requirements", {})
    if not isinstance(req, dict):
        raise DesignError("[requirements] must be a table", where=where)
    for key, value in req.items():
        if key not in REQUIREMENTS:
            raise DesignError(f"unknown key {'requirements.' + key!r} (allowed: {', '.join(sorted(REQUIREMENTS))})", where=where)
        if not _is_num(value) or not math.isfinite(value) or (value < 0 and not key.endswith("_min")):
            raise DesignError(
                f"key {'requirements.' + key!r} must be a finite number{' >= 0' if key.endswith('_max') else ''}, got {value!r}",
                where=where,
            )
    d.requirements = {k: float(v) for k, v in req.items()}
    d.tune = _check_tune(where, data.get("tune", {}), d)
    return d


def _check_tune(where: str, table: dict, d: Design) -> dict:
    if not isinstance(table, dict):
        raise DesignError("[tune] must be a table", where=where)
    if not table:
        return {}
    allowed = {"free", "objective", "max_evaluations"}
    for key in table:
        if key not in allowed:
            raise DesignError(f"unknown key {'tune.' + key!r} (allowed: {', '.join(sorted(allowed))})", where=where)
    free = table.get("free", {})
    if not isinstance(free, dict) or not free:
        raise DesignError("'tune.free' must be a table of parameter = [low, high]", where=where)
    out = {}
    for key, rng in free.items():
        loop, _, name = key.partition(".")
        base, bracket, index = name.partition("[")
        if loop not in d.params or base not in d.params[loop]:
            raise DesignError(f"{'tune.free.' + key!r}: no such parameter of this design", where=where)
        value = d.params[loop][base]
        if bracket:
            n = len(value) if isinstance(value, list) else 0
            if not (index.endswith("]") and index[:-1].isdigit() and int(index[:-1]) < n):
                raise DesignError(f"{'tune.free.' + key!r}: index out of range (the list has {n} entries)", where=where)
        elif not _is_num(value):
            raise DesignError(
                f"{'tune.free.' + key!r}: not a number (a whole list is tuned entry by entry, e.g. Q[2])", where=where
            )
        ok = isinstance(rng, list) and len(rng) == 2 and all(_is_num(v) and math.isfinite(v) for v in rng)
        if not (ok and rng[0] < rng[1]):
            raise DesignError(f"{'tune.free.' + key!r} must be [low, high] with low < high, got {rng!r}", where=where)
        out[key] = (float(rng[0]), float(rng[1]))
    objective = table.get("objective", "settling_time")
    if objective not in ("settling_time", "overshoot", "fin_usage"):
        raise DesignError(f"'tune.objective' = {objective!r}; allowed: settling_time, overshoot, fin_usage", where=where)
    n = table.get("max_evaluations", 60)
    if not (isinstance(n, int) and not isinstance(n, bool) and 5 <= n <= 5000):
        raise DesignError(f"'tune.max_evaluations' must be an integer in [5, 5000], got {n!r}", where=where)
    return {"free": out, "objective": objective, "max_evaluations": n}
