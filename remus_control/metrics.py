"""Figures of a closed-loop step: rise, settling, overshoot, steady error, fin usage, off-axis motion.

All computed from a :class:`~remus_control.simulate.Trajectory` of a depth and/or
heading step; units are the ones a person reads (m, s, degrees, percent).
"""

from __future__ import annotations

import math

import numpy as np

from .loops import FIN_NAMES, LOOPS
from .model import STATE_INDEX
from .simulate import Trajectory

__all__ = ["step_figures", "loop_metrics"]


def step_figures(
    t: np.ndarray, y: np.ndarray, y0: float, y_final: float, band_pct: float = 5.0, band_abs: float = 0.0, tail_s: float = 5.0
) -> dict:
    """``step_info``-style figures of a response ``y`` from ``y0`` to the reference ``y_final``.

    Returns
    -------
    dict
        ``rise_time_s`` (10 % to 90 %), ``settling_time_s`` (last entry into the
        band of ``max(band_pct % of the step, band_abs)`` around the reference),
        ``overshoot_pct`` (beyond the reference, % of the step), ``final_error``
        (mean |y - ref| over the last ``tail_s``), ``peak``. Times are NaN when
        never reached.
    """
    step = y_final - y0
    out = {"step": float(step)}
    if abs(step) < 1e-12:
        err = np.abs(y - y_final)
        out.update(rise_time_s=0.0, settling_time_s=0.0, overshoot_pct=0.0, peak=float(np.max(err)))
    else:
        s = np.sign(step)
        frac = (y - y0) / step
        i10 = np.flatnonzero(frac >= 0.1)
        i90 = np.flatnonzero(frac >= 0.9)
        out["rise_time_s"] = float(t[i90[0]] - t[i10[0]]) if len(i10) and len(i90) else math.nan
        out["overshoot_pct"] = float(max(0.0, np.max(s * (y - y_final))) / abs(step) * 100)
        out["peak"] = float(y[np.argmax(s * (y - y0))])
    band = max(abs(step) * band_pct / 100.0, band_abs)
    outside = np.flatnonzero(np.abs(y - y_final) > band)
    if len(outside) == 0:
        out["settling_time_s"] = 0.0
    elif outside[-1] == len(t) - 1:
        out["settling_time_s"] = math.nan
    else:
        out["settling_time_s"] = float(t[outside[-1] + 1])
    tail = t >= t[-1] - tail_s
    out["final_error"] = float(np.mean(np.abs(y[tail] - y_final)))
    out["band"] = float(band)
    return out


def loop_metrics(
    traj: Trajectory, loops, trim_x, fin_limit: float, depth_step: float, heading_step: float, band_pct: float = 5.0
) -> dict:
    """All figures of a manoeuvre, flat, keys with units (the requirement names add ``_max``/``_min``).

    Per loop flown: rise, settling (band: ``band_pct`` of the step, at least the loop's
    least band), overshoot and steady error of its tracked state; per loop not flown:
    its excursion (e.g. the heading change during a depth manoeuvre); fin angle,
    saturated time and rate; roll excursion from trim; largest pitch.
    """
    t = traj.t
    m: dict[str, float] = {}
    steps = {"depth": depth_step, "heading": heading_step}
    for name, spec in LOOPS.items():
        y = traj.signals[spec.tracked]
        y = np.unwrap(y) if spec.wraps else y
        y0 = y[0]
        if name in loops:
            f = step_figures(t, spec.display(y), spec.display(y0), spec.display(y0 + steps[name]), band_pct, band_abs=spec.band)
            m[f"{name}_rise_time_s"] = f["rise_time_s"]
            m[f"{name}_settling_time_s"] = f["settling_time_s"]
            m[f"{name}_overshoot_pct"] = f["overshoot_pct"]
            m[f"{name}_error_{spec.unit}"] = f["final_error"]
    servo = np.column_stack([traj.signals.get(f"{f}_servo", traj.signals[f]) for f in FIN_NAMES])
    dt = t[1] - t[0]
    m["fin_angle_deg"] = float(np.degrees(np.max(np.abs(servo))))
    m["fin_saturated_time_s"] = float(np.sum(np.any(np.abs(servo) >= fin_limit - 1e-9, axis=1)) * dt)
    m["fin_rate_deg_s"] = float(np.degrees(np.max(np.abs(np.diff(servo, axis=0)))) / dt) if len(t) > 1 else 0.0
    for name, spec in LOOPS.items():
        if name not in loops:
            y = traj.signals[spec.tracked]
            y = np.unwrap(y) if spec.wraps else y
            m[f"{name}_excursion_{spec.unit}"] = float(spec.display(np.max(np.abs(y - y[0]))))
    m["roll_excursion_deg"] = float(np.degrees(np.max(np.abs(traj.phi - trim_x[STATE_INDEX["phi"]]))))
    m["pitch_deg"] = float(np.degrees(np.max(np.abs(traj.theta))))
    return m
