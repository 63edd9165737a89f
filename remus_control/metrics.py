"""Figures of a closed-loop step: rise, settling, overshoot, steady error, fin usage, off-axis motion.

All computed from a :class:`~remus_control.simulate.Trajectory` of a depth and/or
heading step; units are the ones a person reads (m, s, degrees, percent).
"""

from __future__ import annotations

import math

import numpy as np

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
    """All figures of a manoeuvre, flat, keys with units (the requirement names add ``_max``/``_min``)."""
    t = traj.t
    m: dict[str, float] = {}
    z0 = traj.z[0]
    psi = np.unwrap(traj.psi)
    psi0 = psi[0]
    if "depth" in loops:
        f = step_figures(t, traj.z, z0, z0 + depth_step, band_pct, band_abs=0.05)
        m.update(
            depth_rise_time_s=f["rise_time_s"],
            depth_settling_time_s=f["settling_time_s"],
            depth_overshoot_pct=f["overshoot_pct"],
            depth_error_m=f["final_error"],
        )
    if "heading" in loops:
        ref = psi0 + heading_step
        f = step_figures(t, np.degrees(psi), math.degrees(psi0), math.degrees(ref), band_pct, band_abs=0.5)
        m.update(
            heading_rise_time_s=f["rise_time_s"],
            heading_settling_time_s=f["settling_time_s"],
            heading_overshoot_pct=f["overshoot_pct"],
            heading_error_deg=f["final_error"],
        )
    servo = np.column_stack([traj.signals.get("delta_s_servo", traj.delta_s), traj.signals.get("delta_r_servo", traj.delta_r)])
    dt = t[1] - t[0]
    m["fin_angle_deg"] = float(np.degrees(np.max(np.abs(servo))))
    m["fin_saturated_time_s"] = float(np.sum(np.any(np.abs(servo) >= fin_limit - 1e-9, axis=1)) * dt)
    m["fin_rate_deg_s"] = float(np.degrees(np.max(np.abs(np.diff(servo, axis=0)))) / dt) if len(t) > 1 else 0.0
    if "heading" not in loops:
        m["heading_excursion_deg"] = float(np.degrees(np.max(np.abs(psi - psi0))))
    if "depth" not in loops:
        m["depth_excursion_m"] = float(np.max(np.abs(traj.z - z0)))
    m["roll_excursion_deg"] = float(np.degrees(np.max(np.abs(traj.phi - trim_x[9]))))
    m["pitch_deg"] = float(np.degrees(np.max(np.abs(traj.theta))))
    return m
