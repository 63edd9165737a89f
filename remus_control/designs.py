"""Autopilot design files (``designs/*.toml``): schema, validation, building the autopilot.

See ``designs/README.md`` for the annotated schema. Units in the file are the ones
a person writes (m, s, degrees); they are converted to SI and radians once, by the
method's declared parameters. The method list and each method's parameter schema come
from the registry :data:`remus_control.autopilots.METHODS`; this module holds only
the generic validator and the :class:`Design` type. Every error names the file, the
key and the allowed range.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import design_checks as checks
from .arguments import file_path
from .errors import ArgumentError, DesignError, ParameterError, TrimError
from .fileio import check_name
from .inputs import read_toml
from .loops import LOOPS
from .parameters import is_number
from .requirements import REQUIREMENTS
from .schema import ACTUATOR, MANOEUVRE, TOP, check_table
from .sensors import GROUND_REFERENCED, REMUS_SUITE, SensorSuite, suite_from_table
from .vehicle import Vehicle, load_vehicle

DEG = math.pi / 180
#: Where the shipped companion designs live (they hold the axis a single-loop design leaves free).
COMPANIONS = Path(__file__).resolve().parent / "companions"

__all__ = ["Design", "load_design", "as_design", "design_from_table", "method_names", "COMPANIONS"]


def _methods() -> dict:
    from .autopilots import METHODS  # the registry (imported when a design is read, not with the package)

    return METHODS


def method_names() -> list[str]:
    """The design methods a file may name (the registry's keys)."""
    return sorted(_methods())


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
        ``requirements`` holds the file's and the defaults (off-axis, roll, delay margin);
        ``default_requirements`` names the ones the file did not set.
    computation_delay : float
        s: a sample's command takes effect this much later (0 to one sample time).
    companion : str
        The design that holds the axis this one leaves free, as written in the file
        (``""``: the shipped companion; ``"none"``: fly the other axis free).
    envelope : dict
        ``speed_min_m_s``, ``speed_max_m_s``, ``speed_step_m_s``: the speeds it is meant for.
    uncertainty : dict
        Ranges (file units) the Monte Carlo draws and the worst-case search explore.
    sensors : SensorSuite
        What the autopilot sees when the design is flown (``[sensors]``; default REMUS 100-class).
    estimator : str
        ``"kalman"``: the autopilot gets its loop states from a Kalman filter
        (:mod:`remus_control.autopilots.estimator`); ``"none"``: from the sensors.
    estimator_options : dict
        The filter's settings (keywords of ``Estimated``): ``fin_noise`` (rad), ``depth_rate_noise``
        (m/s), ``depth_rate_bias`` (m/s: a constant depth rate estimated, 0: none) and
        ``ground_referenced`` (states not fed to it: the DVL's, unless ``estimator_uses_dvl``).
    schedule : tuple
        Scheduled speeds (m/s; ``[schedule] speeds_m_s``): the design is made at each one's
        trim and its gains interpolated on the measured surge speed (empty: one design).
    authority_exponent : float
        ``[schedule] authority_aware`` (and ``authority_exponent``): scale the depth command limit
        with the fin left at each trim to this power (0: not authority-aware).
    fin_weight_exponent : dict
        ``[schedule] fin_weight_exponent``, loop -> exponent: a member's LQR/MPC fin weights are the
        file's times ``(u / speed)^exponent`` (4: the fin's force is weighed).
    reference : dict
        ``[reference]``: ``depth_rate_m_s`` and ``depth_bandwidth_rad_s`` of the depth command's
        reference model (:mod:`remus_control.autopilots.shaper`); empty: the step goes to the law as it is.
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
    computation_delay: float = 0.0
    companion: str = ""
    envelope: dict = field(default_factory=dict)
    uncertainty: dict = field(default_factory=dict)
    default_requirements: tuple = ()
    sensors: SensorSuite = REMUS_SUITE
    estimator: str = "none"
    estimator_options: dict = field(default_factory=dict)
    schedule: tuple = ()
    authority_exponent: float = 0.0
    fin_weight_exponent: dict = field(default_factory=lambda: {"depth": 4.0, "heading": 4.0})
    reference: dict = field(default_factory=dict)

    def envelope_speeds(self) -> list[float]:
        """The speeds of the envelope grid (m/s), both ends included."""
        e = self.envelope
        n = int(math.floor((e["speed_max_m_s"] - e["speed_min_m_s"]) / e["speed_step_m_s"] + 1e-9))
        speeds = [round(e["speed_min_m_s"] + k * e["speed_step_m_s"], 10) for k in range(n + 1)]
        if e["speed_max_m_s"] - speeds[-1] > 1e-9:
            speeds.append(e["speed_max_m_s"])
        return speeds

    def with_uncertainty(self, ranges: dict) -> Design:
        """A copy whose ``[uncertainty]`` ranges are changed (file units, e.g. ``{"speed_m_s": [1.0, 2.5]}``), validated."""
        raw = copy.deepcopy(self.raw)
        if not isinstance(ranges, dict):
            raise ArgumentError(
                f"must be a dict of [uncertainty] key -> [low, high], got {type(ranges).__name__}", where="ranges"
            )
        raw.setdefault("uncertainty", {}).update({k: list(v) if isinstance(v, (list, tuple)) else v for k, v in ranges.items()})
        return self._changed(raw, "ranges")

    def companion_design(self):
        """The design that holds the axis this one leaves free (None for a both-loop design or ``"none"``)."""
        if len(self.loops) == len(LOOPS) or self.companion == "none":
            return None
        if self.companion:
            path = Path(self.companion)
            path = path if path.is_absolute() else Path(self.path).parent / path
        else:
            free = [loop for loop in LOOPS if loop not in self.loops][0]
            path = COMPANIONS / f"hold_{free}.toml"
        comp = load_design(path)
        if len(comp.loops) != 1 or comp.loops[0] in self.loops:
            raise DesignError(
                f"key 'companion': {path} closes {'/'.join(comp.loops)}; it must close the other loop only", where=self.path
            )
        return comp

    def build_flown(self, vehicle: Vehicle | None = None, trim_point=None):
        """The autopilot as it flies: this design's, with its companion holding the other axis (designed at the same trim)."""
        from .autopilots import Combined

        v = vehicle or self.vehicle()
        if self.schedule and trim_point is None:
            return self.scheduled(v, lambda d, tp: d.build_flown(v, tp))
        tp = trim_point or self.trim_point(v)
        comp = self.companion_design()
        if comp is None:
            return self.build(v, tp)
        # the companion is designed for the design it accompanies: its trim and its sample time
        comp = dataclasses.replace(comp, sample_time=self.sample_time, plant_dt=self.plant_dt)
        parts = {self.loops[0]: self.build(v, tp, estimated=False), comp.loops[0]: comp.build(v, tp, estimated=False)}
        flown = Combined(parts["depth"], parts["heading"])
        estimated = tuple(lp for lp, d in ((self.loops[0], self), (comp.loops[0], comp)) if d.estimator == "kalman")
        if estimated:
            from .autopilots.estimator import Estimated

            flown = Estimated(flown, v, self.sensors, loops=estimated, **self.estimator_options)
        flown.companion_of = self.loops[0]
        return flown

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

    def scheduled(self, vehicle: Vehicle, make):
        """The gain schedule: ``make(design, trim)`` at the trim of every scheduled speed, interpolated on the measured
        speed (:func:`~remus_control.autopilots.schedule.schedule_of`)."""
        from .autopilots.schedule import schedule_of

        return schedule_of(self, _methods()[self.method], vehicle, make)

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

    def build(self, vehicle: Vehicle | None = None, trim_point=None, estimated: bool = True):
        """The autopilot, designed by its method on the loops' decoupled linear models at the design's trim.

        Parameters
        ----------
        vehicle : Vehicle, optional
            Design vehicle (default: the file's).
        trim_point : TrimPoint, optional
            Trim to design at (default: level flight at ``speed``).
        estimated : bool
            Behind its Kalman filter when the design has one (False: the bare state-feedback law).
        """
        from .autopilots import Combined, DesignSetup
        from .linearize import decouple_loop, linearize

        v = vehicle or self.vehicle()
        if self.schedule and trim_point is None:
            return self.scheduled(v, lambda d, tp: d.build(v, tp, estimated))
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
            design_speed=self.speed,
            vehicle=v,
            fin_weight_exponent=self.fin_weight_exponent,
        )
        method = _methods()[self.method]
        if method.joint:
            ap = method.build_joint(setup, {loop: method.settings(loop, self.params[loop]) for loop in self.loops})
        else:
            built = [method.build(loop, setup, method.settings(loop, self.params[loop])) for loop in self.loops]
            ap = Combined(*built) if len(built) == 2 else built[0]
        if self.reference:
            from .autopilots.shaper import Shaped

            ap = Shaped(ap, self.reference["depth_rate_m_s"], self.reference["depth_bandwidth_rad_s"])
            if self.reference["heading_rate_deg_s"] and "heading" in self.loops:
                ap = Shaped(ap, self.reference["heading_rate_deg_s"] * DEG, self.reference["heading_bandwidth_rad_s"], "heading")
        if estimated and self.estimator == "kalman":
            from .autopilots.estimator import Estimated

            ap = Estimated(ap, v, self.sensors, **self.estimator_options)
        return ap

    def param(self, key: str) -> float | None:
        """The file's value of a method parameter by the key ``with_params`` takes (None: not in the file)."""
        loop, name, i = _parameter_key(key, "key")
        value = self.raw[loop].get(name) if isinstance(self.raw.get(loop), dict) else None
        if i is not None:
            value = value[i] if isinstance(value, list) and i < len(value) else None
        return None if value is None else float(value)

    def with_params(self, changes: dict[str, float]) -> Design:
        """A copy with method parameters changed: keys ``"depth.kp_theta"``, ``"heading.Q[2]"`` ... (an ArgumentError
        names ``changes`` when a key or a value is not one the design can take)."""
        if not isinstance(changes, dict):
            raise ArgumentError(f"must be a dict of parameter key -> value, got {type(changes).__name__}", where="changes")
        raw = copy.deepcopy(self.raw)
        for key, value in changes.items():
            loop, name, i = _parameter_key(key, "changes")
            table = raw.setdefault(loop, {})
            if not isinstance(table, dict) or (
                i is not None and not (isinstance(table.get(name), list) and i < len(table[name]))
            ):
                raise ArgumentError(f"key {key!r}: the design has no such {'table' if i is None else 'entry'}", where="changes")
            if i is None:
                table[name] = value
            else:
                table[name][i] = value
        return self._changed(raw, "changes")

    def _changed(self, raw: dict, where: str) -> Design:
        """The design of this one's table changed to ``raw``: what the change made invalid names the argument ``where``."""
        try:
            return design_from_table(raw, self.path, self.digest)
        except DesignError as exc:  # the argument's fault: the file itself is valid
            raise ArgumentError(exc.why, where=where) from None


def _parameter_key(key, where: str) -> tuple[str, str, int | None]:
    """``"heading.Q[2]"`` -> ``("heading", "Q", 2)``, ``"depth.kp"`` -> ``("depth", "kp", None)``."""
    m = re.fullmatch(r"(\w+)\.(\w+)(?:\[(\d+)\])?", key) if isinstance(key, str) else None
    if m is None:
        raise ArgumentError(f"a key is 'loop.name' or 'loop.name[i]', got {key!r}", where=where)
    return m[1], m[2], None if m[3] is None else int(m[3])


def load_design(path: str | Path) -> Design:
    """Load and validate a design file.

    Raises
    ------
    DesignError
        Unknown keys, wrong types, out-of-range values (negative sample time,
        non-positive weights, a fin limit above the vehicle's); the message names
        the file and the key.
    """
    data, blob = read_toml(file_path(path, "path"), DesignError, "design")
    if "method" not in data and {"duration", "fins"} <= set(data):  # the other kind of file a user holds
        raise DesignError(
            "is an open-loop scenario file, not an autopilot design: remus-control simulate flies it", where=str(path)
        )
    return design_from_table(data, str(path), hashlib.sha256(blob).hexdigest())


def as_design(source, name: str = "design") -> Design:
    """``source`` if a :class:`Design`, else the design file it names; else an ArgumentError naming ``name``."""
    return source if isinstance(source, Design) else load_design(file_path(source, name, "a Design or a design file's path"))


def design_from_table(data: dict[str, Any], where: str, digest: str) -> Design:
    """A design file's table as read (``Design.raw``), validated as :func:`load_design` does; ``where`` names it in
    messages (and is the folder relative references start from), ``digest`` is its file's SHA-256."""
    top = check_table(where, data, TOP, "")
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
    d.actuator = check_table(where, act, schema, "actuator")
    methods = _methods()
    if d.method not in methods:
        raise DesignError(f"key 'method' = {d.method!r}; allowed: {', '.join(sorted(methods))}", where=where)
    method = methods[d.method]
    if method.joint and set(d.loops) != set(method.loops()):
        raise DesignError(
            f"key 'loop' = {d.loop!r}: method {d.method!r} controls {' and '.join(method.loops())} together; use loop = \"both\"",
            where=where,
        )
    for loop in LOOPS:
        if loop in d.loops:
            if loop not in method.loops():
                raise DesignError(f"method {d.method!r} has no {loop} loop (it has: {', '.join(method.loops())})", where=where)
            if loop not in data:
                raise DesignError(f"missing table [{loop}] of the {d.method} {loop} loop", where=where)
            d.params[loop] = check_table(where, data[loop], method.schema(loop), loop)
        elif loop in data:
            raise DesignError(f"table [{loop}] given but loop = {d.loop!r}", where=where)
    d.manoeuvre = check_table(where, data.get("manoeuvre", {}), MANOEUVRE, "manoeuvre")
    req = data.get("requirements", {})
    if not isinstance(req, dict):
        raise DesignError("[requirements] must be a table", where=where)
    for key, value in req.items():
        if key not in REQUIREMENTS:
            raise DesignError(f"unknown key {'requirements.' + key!r} (allowed: {', '.join(sorted(REQUIREMENTS))})", where=where)
        if not is_number(value) or not math.isfinite(value) or (value < 0 and not key.endswith("_min")):
            raise DesignError(
                f"key {'requirements.' + key!r} must be a finite number{' >= 0' if key.endswith('_max') else ''}, got {value!r}",
                where=where,
            )
    d.computation_delay = top["computation_delay_s"]
    m_delay = d.computation_delay / d.plant_dt
    if d.computation_delay > d.sample_time + 1e-12 or abs(m_delay - round(m_delay)) > 1e-9:
        raise DesignError(
            f"key 'computation_delay_s' = {d.computation_delay} s must be a multiple of plant_dt = {d.plant_dt} s "
            f"within [0, sample_time = {d.sample_time}]",
            where=where,
        )
    given = {k: float(v) for k, v in req.items()}
    d.requirements, d.default_requirements = checks.design_requirements(where, d.loops, d.sample_time, d.computation_delay, given)
    d.companion = top["companion"]
    if d.companion and len(d.loops) == len(LOOPS) and d.companion != "none":
        raise DesignError("key 'companion' is for a single-loop design; this one closes both loops", where=where)
    d.envelope = checks.check_envelope(where, data.get("envelope", {}), d.speed)
    d.sensors = suite_from_table(where, data.get("sensors"), d.sample_time)
    d.estimator = method.estimator if top["estimator"] == "auto" else top["estimator"]
    d.schedule, d.authority_exponent, d.fin_weight_exponent = checks.check_schedule(where, data.get("schedule"), d.speed)
    d.estimator_options = checks.estimator_options(where, top, d.envelope_speeds(), bool(d.schedule), GROUND_REFERENCED)
    d.uncertainty = checks.check_uncertainty(where, data.get("uncertainty", {}), d.envelope, d.sample_time, vehicle.B - vehicle.W)
    d.tune = checks.check_tune(where, data.get("tune", {}), d.params)
    d.reference = checks.check_reference(where, data.get("reference"), d.loops)
    return d
