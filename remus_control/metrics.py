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

__all__ = ["step_figures", "settling_time", "limit_cycle", "unwrapped", "steps_at_limit", "loop_metrics"]


def step_figures(
    t: np.ndarray, y: np.ndarray, y0: float, y_final: float, band_pct: float = 5.0, band_abs: float = 0.0, tail_s: float = 5.0
) -> dict:
    """``step_info``-style figures of a response ``y`` from ``y0`` to the reference ``y_final``.

    Returns
    -------
    dict
        ``rise_time_s`` (10 % to 90 %), ``settling_time_s`` (last entry into the
        band of ``max(band_pct % of the step, band_abs)`` around the reference),
        ``overshoot_pct`` (beyond the reference, % of the step) and ``overshoot``
        (the same in the units of ``y``), ``final_error`` (mean |y - ref| over the
        last ``tail_s``), ``peak``. Times are NaN when never reached.
    """
    step = y_final - y0
    out = {"step": float(step)}
    if abs(step) < 1e-12:
        err = np.abs(y - y_final)
        out.update(rise_time_s=0.0, settling_time_s=0.0, overshoot_pct=0.0, overshoot=0.0, peak=float(np.max(err)))
    else:
        s = np.sign(step)
        frac = (y - y0) / step
        i10 = np.flatnonzero(frac >= 0.1)
        i90 = np.flatnonzero(frac >= 0.9)
        out["rise_time_s"] = float(t[i90[0]] - t[i10[0]]) if len(i10) and len(i90) else math.nan
        beyond = float(max(0.0, np.max(s * (y - y_final))))
        out["overshoot_pct"] = float(beyond / abs(step) * 100)
        out["overshoot"] = beyond
        out["peak"] = float(y[np.argmax(s * (y - y0))])
    band = max(abs(step) * band_pct / 100.0, band_abs)
    out["settling_time_s"] = settling_time(t, y, y_final, band)
    tail = t >= t[-1] - tail_s
    out["final_error"] = float(np.mean(np.abs(y[tail] - y_final)))
    out["band"] = float(band)
    return out


def settling_time(t: np.ndarray, y: np.ndarray, y_final: float, band: float) -> float:
    """Time of the last entry into ``|y - y_final| <= band`` (NaN: still outside at the end)."""
    outside = np.flatnonzero(np.abs(y - y_final) > band)
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return math.nan
    return float(t[outside[-1] + 1])


def limit_cycle(signals: np.ndarray, pad: int = 8) -> float:
    """Peak-to-peak amplitude of the strongest sinusoid in each column, the largest of them (same unit).

    Each column has its straight-line trend removed and is zero-padded to at least ``pad``
    times its length (the amplitude of a tone between bins is then found within about 1 %), to the
    next length with no prime factor above 5 (``scipy.fft.next_fast_len``: a tail of a prime
    number of samples took a 6.5x slower figure: bench_monte_carlo.py); the amplitude of a tone is ``2 |X_k| / N``.
    A limit cycle is a tone and shows at its amplitude; sensor noise
    spreads over every bin and shows at a small fraction of its own size, so this tells
    an oscillation from noise (that is :func:`loop_metrics`' ``fin_activity_deg``).
    """
    n = len(signals)
    if n < 4:
        return 0.0
    cols = np.asarray(signals, float).reshape(n, -1)
    k = np.arange(n) - (n - 1) / 2.0  # the least-squares line in closed form, every column at once
    centred = cols - cols.mean(axis=0)
    slope = (k @ centred) / (k @ k)
    from scipy.fft import next_fast_len

    spectrum = np.abs(np.fft.rfft(centred - np.outer(k, slope), next_fast_len(pad * n, real=True), axis=0))[1:]
    return 2.0 * 2.0 * float(spectrum.max()) / n


def unwrapped(angle: np.ndarray) -> np.ndarray:
    """``numpy.unwrap(angle)`` (rad), the same bits, at an eighth of its cost when no step exceeds pi.

    A flown heading is continuous (the state is integrated, never wrapped): then every
    correction ``numpy.unwrap`` adds is zero, and its result is ``angle[1:] + 0.0`` after
    ``angle[0]``. A 6001-sample heading: 0.012 ms against 0.098 ms (``benchmarks/bench_monte_carlo.py``).
    """
    angle = np.asarray(angle)
    if angle.ndim == 1 and len(angle) > 1 and np.all(np.abs(np.diff(angle)) < np.pi):
        return np.concatenate((angle[:1], angle[1:] + 0.0))
    return np.unwrap(angle)  # numpy's own: other shapes (along the last axis) and headings that jump


def steps_at_limit(servo: np.ndarray, limit: float) -> int:
    """Rows of ``servo`` (steps x fins, rad) in which any fin is at ``limit`` (within 1e-9 rad).

    Column by column: ``np.any(..., axis=1)`` over the two fins of a 60 s run costs about 7-8x as much
    (``benchmarks/bench_monte_carlo.py`` prints both).
    """
    at_limit = np.abs(servo) >= limit - 1e-9
    return int(np.count_nonzero(np.logical_or.reduce(list(at_limit.T))))


def loop_metrics(
    traj: Trajectory,
    loops,
    trim_x,
    fin_limit: float,
    depth_step: float,
    heading_step: float,
    band_pct: float = 5.0,
    bands: dict | None = None,
) -> dict:
    """All figures of a manoeuvre, flat, keys with units (the requirement names add ``_max``/``_min``).

    Per loop flown: rise time; settling time within the design's band (``band_pct`` of
    the step, at least the absolute band of ``bands[loop]`` in the loop's unit, by
    default the loop's least band), and also within 2 % and 5 % of the step alone
    (``*_settling_time_2pct_s``, ``*_settling_time_5pct_s``: a slow tail shows there);
    overshoot in % of the step and in the loop's unit (``depth_overshoot_m``,
    ``heading_overshoot_deg``); steady error. Per loop not flown: its excursion (the
    heading change during a depth manoeuvre, the depth change during a turn). Fin angle,
    saturated time and rate; over the last quarter of the run, when the manoeuvre is over,
    the fins' limit cycle (:func:`limit_cycle`: a loop destabilised at high frequency
    oscillates there while depth and heading look settled) and their activity (the
    largest standard deviation of a fin: what sensor noise makes them do); roll excursion
    from trim; largest pitch.
    """
    bands = bands or {}
    t = traj.t
    m: dict[str, float] = {}
    steps = {"depth": depth_step, "heading": heading_step}
    signals = traj.signals  # built once: the property makes a new dict at every call
    tracked = {name: unwrapped(signals[spec.tracked]) if spec.wraps else signals[spec.tracked] for name, spec in LOOPS.items()}
    for name, spec in LOOPS.items():
        y = tracked[name]
        y0 = y[0]
        if name in loops:
            yd, y0d, ref = spec.display(y), spec.display(y0), spec.display(y0 + steps[name])
            f = step_figures(t, yd, y0d, ref, band_pct, band_abs=bands.get(name, spec.band))
            m[f"{name}_rise_time_s"] = f["rise_time_s"]
            m[f"{name}_settling_time_s"] = f["settling_time_s"]
            big = abs(ref - y0d)
            for pct in (2, 5):
                m[f"{name}_settling_time_{pct}pct_s"] = settling_time(t, yd, ref, big * pct / 100) if big > 1e-12 else 0.0
            m[f"{name}_overshoot_pct"] = f["overshoot_pct"]
            m[f"{name}_overshoot_{spec.unit}"] = f["overshoot"]
            m[f"{name}_error_{spec.unit}"] = f["final_error"]
    servo = np.column_stack([signals.get(f"{f}_servo", signals[f]) for f in FIN_NAMES])
    dt = t[1] - t[0]
    m["fin_angle_deg"] = float(np.degrees(np.max(np.abs(servo))))
    m["fin_saturated_time_s"] = float(steps_at_limit(servo, fin_limit) * dt)
    m["fin_rate_deg_s"] = float(np.degrees(np.max(np.abs(np.diff(servo, axis=0)))) / dt) if len(t) > 1 else 0.0
    tail = servo[t >= t[0] + 0.75 * (t[-1] - t[0])]
    m["fin_limit_cycle_deg"] = float(np.degrees(limit_cycle(tail)))
    m["fin_activity_deg"] = float(np.degrees(np.max(np.std(tail, axis=0)))) if len(tail) else 0.0
    for name, spec in LOOPS.items():
        if name not in loops:
            y = tracked[name]
            m[f"{name}_excursion_{spec.unit}"] = float(spec.display(np.max(np.abs(y - y[0]))))
    m["roll_excursion_deg"] = float(np.degrees(np.max(np.abs(signals["phi"] - trim_x[STATE_INDEX["phi"]]))))
    m["pitch_deg"] = float(np.degrees(np.max(np.abs(signals["theta"]))))
    return m
