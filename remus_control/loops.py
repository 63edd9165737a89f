"""The control loops as data: what each loop drives, measures, tracks, and how a person reads it.

Every module that treats a loop (decoupling, autopilots, analysis, metrics, tuning,
reports) takes its facts from a :class:`LoopSpec` in :data:`LOOPS` instead of
branching on ``loop == "depth"`` or indexing states by number. A further loop (e.g.
surge on ``X_prop``) is one more entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import INPUT_INDEX, STATE_INDEX

__all__ = ["LoopSpec", "LOOPS", "REFERENCE_NAMES", "FIN_NAMES", "loop_spec"]


@dataclass(frozen=True)
class LoopSpec:
    """One control loop.

    Attributes
    ----------
    name : str
        ``"depth"`` or ``"heading"``.
    fin : str
        The input it drives (``delta_s``, ``delta_r``).
    states : tuple of str
        States of its decoupled plant model, in the model's order.
    tracked : str
        The state that follows the reference (``z``, ``psi``).
    reference : str
        Name of the reference signal (``z_ref``, ``psi_ref``).
    wraps : bool
        The tracked state is an angle: errors are wrapped to (-pi, pi].
    unit : str
        Unit a person reads the tracked state in (``m``, ``deg``).
    scale : float
        SI value times ``scale`` is the value in ``unit`` (1, or 180/pi).
    band : float
        Least settling band, in ``unit`` (5 cm, 0.5 deg): a step settles within
        ``max(band_pct % of the step, band)``.
    band_si : float
        The same band in SI units (m, rad).
    soft_state : str
        State an MPC limits softly (pitch for depth, yaw rate for heading).
    step_key : str
        Key of the design's ``[manoeuvre]`` table with this loop's step (file units).
    large_step_key : str
        Key of the report's large step.
    """

    name: str
    fin: str
    states: tuple
    tracked: str
    reference: str
    wraps: bool
    unit: str
    scale: float
    band: float
    band_si: float
    soft_state: str
    step_key: str
    large_step_key: str

    @property
    def fin_index(self) -> int:
        """Position of the fin in the model's input vector and in an autopilot's command."""
        return INPUT_INDEX[self.fin]

    @property
    def tracked_index(self) -> int:
        """Position of the tracked state in the 12-state vector."""
        return STATE_INDEX[self.tracked]

    @property
    def state_indices(self) -> tuple[int, ...]:
        """Positions of the plant states in the 12-state vector."""
        return tuple(STATE_INDEX[s] for s in self.states)

    @property
    def reference_index(self) -> int:
        """Position of this loop's reference in ``[z_ref, psi_ref]``."""
        return REFERENCE_NAMES.index(self.reference)

    def to_si(self, value: float) -> float:
        """A value in ``unit`` (file and display units) in SI."""
        return math.radians(value) if self.unit == "deg" else float(value)

    def display(self, value):
        """An SI value (or array) of the tracked state in ``unit``."""
        return np.degrees(value) if self.unit == "deg" else value

    def step(self, manoeuvre: dict, large: bool = False) -> float:
        """The design manoeuvre's step of this loop (or the report's large step), SI."""
        return self.to_si(manoeuvre[self.large_step_key if large else self.step_key])


LOOPS: dict[str, LoopSpec] = {
    "depth": LoopSpec(
        name="depth",
        fin="delta_s",
        states=("w", "q", "z", "theta"),
        tracked="z",
        reference="z_ref",
        wraps=False,
        unit="m",
        scale=1.0,
        band=0.05,
        band_si=0.05,
        soft_state="theta",
        step_key="depth_step_m",
        large_step_key="large_depth_step_m",
    ),
    "heading": LoopSpec(
        name="heading",
        fin="delta_r",
        states=("v", "r", "psi"),
        tracked="psi",
        reference="psi_ref",
        wraps=True,
        unit="deg",
        scale=180 / math.pi,
        band=0.5,
        band_si=math.radians(0.5),
        soft_state="r",
        step_key="heading_step_deg",
        large_step_key="large_heading_step_deg",
    ),
}


#: The references an autopilot takes, one per loop, in the order of :data:`LOOPS`.
REFERENCE_NAMES = tuple(spec.reference for spec in LOOPS.values())
#: The commands an autopilot gives, one per loop, in the order of :data:`LOOPS`.
FIN_NAMES = tuple(spec.fin for spec in LOOPS.values())


def loop_spec(loop: str | LoopSpec) -> LoopSpec:
    """The :class:`LoopSpec` of a loop name (a spec passes through)."""
    return loop if isinstance(loop, LoopSpec) else LOOPS[loop]
