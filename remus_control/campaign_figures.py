"""Figures of a verification campaign's runs: histograms of the key figures with the requirement bounds.

:meth:`CampaignResult.plot <remus_control.campaign.CampaignResult.plot>` draws them (matplotlib,
imported when first drawn); ``verify --out`` writes the same figure as a PNG beside its page.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .manoeuvre import RESERVE_METRIC
from .requirements import bound_label

if TYPE_CHECKING:
    from .designs import Design

__all__ = ["KEY_FIGURES", "axis_label", "robust_range", "histograms"]

#: The run figures the histograms show, in order (those the runs have).
KEY_FIGURES = (
    "depth_settling_time_s",
    "depth_settling_time_2pct_s",
    "depth_overshoot_pct",
    "depth_overshoot_m",
    "depth_error_m",
    "depth_excursion_m",
    "heading_settling_time_s",
    "heading_settling_time_2pct_s",
    "heading_overshoot_pct",
    "heading_overshoot_deg",
    "heading_error_deg",
    "heading_excursion_deg",
    "fin_angle_deg",
    "fin_saturated_time_s",
    "fin_limit_cycle_deg",
    "fin_activity_deg",
    "pitch_deg",
    "roll_excursion_deg",
    RESERVE_METRIC,
)


#: A figure's unit from its name's last part (``depth_settling_time_s``: s), the longest first.
_UNITS = (("_deg_s", "deg/s"), ("_pct", "%"), ("_deg", "deg"), ("_db", "dB"), ("_s", "s"), ("_m", "m"))


def axis_label(metric: str) -> str:
    """A figure's name as an axis reads it: words, and its unit in parentheses (``depth settling time to 2 % (s)``)."""
    for suffix, unit in _UNITS:
        if metric.endswith(suffix):
            words = metric[: -len(suffix)].replace("_", " ")
            return f"{words.replace(' 2pct', ' to 2 %').replace(' 5pct', ' to 5 %')} ({unit})"
    return metric.replace("_", " ")


def robust_range(vals: np.ndarray, bound: float | None) -> tuple[float, float, int]:
    """The histogram range and how many runs fall outside it.

    The 1st to 99th percentile, widened by half its width each way (Tukey's fences, on the
    percentiles): the tails of the bulk stay on the axis, runs far beyond them do not. The
    requirement bound is always on the axis.
    """
    p1, p99 = np.percentile(vals, [1, 99])
    half = 0.5 * (p99 - p1)
    lo, hi = max(float(vals.min()), p1 - half), min(float(vals.max()), p99 + half)
    if bound is not None and np.isfinite(bound):
        lo, hi = min(lo, bound), max(hi, bound)
    least = max(1e-9, 0.05 * max(abs(lo), abs(hi)))  # every run at one value (e.g. the fin limit): a readable axis
    if hi - lo < least:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - least / 2, mid + least / 2
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    outside = int(np.sum((vals < lo) | (vals > hi)))
    return float(lo), float(hi), outside


def histograms(design: Design, results: list[dict]):
    """Distributions of the key figures over the runs, with the requirement bounds.

    Each axis spans the 1st to 99th percentile of its runs (and the bound): a few runs
    far out (one that never settles, one that dives) do not squash the rest into one bar;
    how many fell outside the axis, and how many never reached the figure (NaN: never
    settled), is in the panel's title.
    """
    import matplotlib.pyplot as plt

    keys = [k for k in KEY_FIGURES if any(k in r["metrics"] for r in results)]
    ncol = 3
    nrow = max(1, math.ceil(len(keys) / ncol))
    fig, axs = plt.subplots(nrow, ncol, figsize=(12, 2.8 * nrow), squeeze=False)
    for ax, k in zip(axs.flat, keys):
        allv = np.array([r["metrics"][k] for r in results if k in r["metrics"]], float)
        vals = allv[np.isfinite(allv)]
        never = len(allv) - len(vals)
        bound = design.requirements.get(f"{k}_max")
        notes = []
        if len(vals):
            lo, hi, outside = robust_range(vals, bound)
            ax.hist(np.clip(vals, lo, hi), bins=30, range=(lo, hi), color="tab:blue", alpha=0.8)
            ax.set_xlim(lo, hi)
            if outside:
                notes.append(f"{outside} outside the axis (max {vals.max():.3g})")
        if never:
            notes.append(f"{never} never reached")
        if bound is not None:
            ax.axvline(bound, color="r", ls="--", label=bound_label(design.requirements, k, design.speed))
            ax.legend(fontsize=7, loc="upper right")
        ax.set_title("; ".join(notes), fontsize=7)
        ax.set_xlabel(axis_label(k))
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.4)
    for ax in list(axs.flat)[len(keys) :]:
        ax.set_visible(False)
    fig.suptitle(f"{design.name}: {len(results)} runs on the nonlinear 6-DOF model")
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_figheight()))  # 0.3 in above the panels for the title
    return fig
