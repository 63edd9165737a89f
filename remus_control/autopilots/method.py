"""How an autopilot method declares itself: its loops, its parameters (once, with units), and how it builds.

A design method is a :class:`Method` subclass registered in
:data:`remus_control.autopilots.METHODS`. It declares, per loop it supports, its
parameters as :class:`Param` (file key, kind, range, default, file unit -> SI factor,
the SI setting it fills) and builds an :class:`~remus_control.autopilots.base.Autopilot`
from a :class:`DesignSetup` (the trim, the loops' linear models, sample time, limits)
and the SI settings. The design-file validator, the unit conversion and the report's
parameter table all come from these declarations. See ``docs/adding-a-method.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

__all__ = ["Param", "Method", "DesignSetup", "DEG"]

DEG = math.pi / 180


@dataclass(frozen=True)
class Param:
    """One parameter of a method's loop, as a design file writes it.

    Attributes
    ----------
    key : str
        Key in the design file's loop table, with its unit in the name (``kp_z_deg_per_m``).
    kind : str
        ``"float"``, ``"float>"`` (the low bound excluded), ``"int"``, ``"bool"``,
        ``"str:a|b"`` (one of the choices), ``"list:n"`` (n weights, each > low).
    low, high : float or None
        Allowed range (file units); None: unbounded.
    default : object
        Value when the file omits the key; None: the key is required.
    factor : float
        File value x ``factor`` = SI value (``DEG`` for degrees; 1 otherwise).
    attr : str
        Name of the SI setting it fills (default: ``key``).
    doc : str
        One line for designs/README.md and the docs.
    """

    key: str
    kind: str
    low: float | None = None
    high: float | None = None
    default: Any = None
    factor: float = 1.0
    attr: str = ""
    doc: str = ""

    @property
    def name(self) -> str:
        """The SI setting this parameter fills."""
        return self.attr or self.key

    def schema(self) -> tuple:
        """The validator's ``(kind, low, high, default)``."""
        return (self.kind, self.low, self.high, self.default)

    def to_si(self, value):
        """File units -> SI (lists entry by entry; strings and bools as they are)."""
        if self.factor == 1.0 or isinstance(value, (str, bool)):
            return value
        if isinstance(value, list):
            return [v * self.factor for v in value]
        return value * self.factor

    def from_si(self, value):
        """SI -> file units (what reports show beside the file)."""
        if self.factor == DEG and isinstance(value, float):
            return math.degrees(value)
        if self.factor == 1.0 or isinstance(value, (str, bool)):
            return value
        return value / self.factor


@dataclass(frozen=True)
class DesignSetup:
    """What every method builds from: the design's trim, the loops' linear models, sample time and limits.

    Attributes
    ----------
    trim : TrimPoint
        The trim the design is made at.
    models : dict
        Loop name -> decoupled :class:`~remus_control.linearize.LinearModel` at that trim.
    full : LinearModel
        The full 12-state linear model.
    dt : float
        Sample time (s).
    fin_limit : float
        Fin deflection limit (rad).
    fin_rate : float
        Fin rate limit (rad/s; inf: none).
    where : str
        The design file (for error messages).
    design_speed : float or None
        The speed the file's gains and weights are meant at (None: the trim's). A gain
        schedule builds members at other trims; :attr:`pressure_ratio` tells a method how
        much more (or less) force its fins make there.
    """

    trim: Any
    models: dict
    full: Any
    dt: float
    fin_limit: float
    fin_rate: float = math.inf
    where: str = "design"
    design_speed: float | None = None
    #: The design vehicle (a method whose prediction model is the nonlinear one needs it).
    vehicle: Any = None
    #: ``[schedule] fin_weight_exponent``, loop -> exponent; see :meth:`fin_weight_ratio`.
    fin_weight_exponent: dict = field(default_factory=lambda: {"depth": 4.0, "heading": 4.0})

    @property
    def pressure_ratio(self) -> float:
        """Dynamic pressure at the trim over that at the design speed, ``(u / u_design)^2``: fin force per rad scales with it.

        Methods keep the loop's bandwidth across a schedule with it: the PID divides its
        fin gains by it (and its depth-to-pitch gains by its square root: depth rate per
        pitch grows with speed), LQR and MPC weigh the fin *force* (``R`` and ``S`` times its
        square), the H-infinity fin weight is multiplied by it.
        """
        if self.design_speed is None:
            return 1.0
        return (float(self.trim.x[0]) / self.design_speed) ** 2

    def fin_weight_ratio(self, loop: str) -> float:
        """``(u / u_design)^fin_weight_exponent``: what LQR and MPC multiply the fin weights of ``loop`` by at this trim.

        The PID divides its fin gains, and the H-infinity design multiplies its fin weight, by its
        square root. The default exponent 4 weighs the fin's *force* (the pressure ratio squared). The pitch
        and yaw dynamics also quicken with speed, so at that weight a member's bandwidth still
        grows and its delay margin shrinks; a larger exponent trades that back.
        """
        if self.design_speed is None:
            return 1.0
        return (float(self.trim.x[0]) / self.design_speed) ** self.fin_weight_exponent[loop]


class Method:
    """Base class of a design method (subclass it; register the subclass in ``METHODS``).

    Class attributes
    ----------------
    name : str
        The design file's ``method``.
    parameters : dict
        Loop name -> tuple of :class:`Param`. The loops a method supports are its keys.
    description : str
        One line for the docs.
    authority_keys : dict
        Loop -> file key of the command limit a gain schedule scales with the fin authority.
    estimator : str
        What a design of this method flies with unless its file says otherwise:
        ``"kalman"`` (a state-feedback method: its states come through a Kalman
        filter) or ``"none"`` (an output-feedback law that reads the sensors directly).
    """

    name: ClassVar[str] = ""
    parameters: ClassVar[dict] = {}
    description: ClassVar[str] = ""
    estimator: ClassVar[str] = "kalman"
    #: Loop -> the file key of the command limit a gain schedule scales with the fin authority left at
    #: each speed's trim (the depth error or pitch command a dive is flown at); see ``Design.scheduled``.
    authority_keys: ClassVar[dict] = {}
    #: One controller for every loop it lists (``build_joint``), instead of one per loop (``build``);
    #: a design of such a method must close all of them (``loop = "both"``).
    joint: ClassVar[bool] = False

    @classmethod
    def loops(cls) -> tuple:
        return tuple(cls.parameters)

    @classmethod
    def schema(cls, loop: str) -> dict:
        """The validator's schema of a loop table: key -> (kind, low, high, default)."""
        return {p.key: p.schema() for p in cls.parameters[loop]}

    @classmethod
    def settings(cls, loop: str, values: dict) -> dict:
        """The SI settings from validated file values: setting name -> value."""
        return {p.name: p.to_si(values[p.key]) for p in cls.parameters[loop]}

    @classmethod
    def file_values(cls, loop: str, settings: dict) -> dict:
        """File-unit values of the SI settings (the inverse of :meth:`settings`)."""
        return {p.key: p.from_si(settings[p.name]) for p in cls.parameters[loop]}

    @classmethod
    def build(cls, loop: str, setup: DesignSetup, settings: dict):
        """The autopilot of ``loop``; subclasses implement it."""
        raise NotImplementedError(f"method {cls.name!r} does not build a {loop} loop")

    @classmethod
    def build_joint(cls, setup: DesignSetup, settings: dict):
        """The one autopilot of every loop (``joint`` methods): ``settings`` maps loop -> its SI settings."""
        raise NotImplementedError(f"method {cls.name!r} does not build a joint autopilot")
