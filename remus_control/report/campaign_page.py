"""The pages of a verification campaign: histograms of the key figures and one self-contained HTML page.

Presentation only: it takes a :class:`~remus_control.campaign.CampaignResult` (and,
for a replay, re-flies the one run) and writes through an
:class:`~remus_control.fileio.OutputFolder`.
"""

from __future__ import annotations

import base64
import datetime
import math
from pathlib import Path

import numpy as np

from ..campaign import CampaignResult, failed_requirements, fly_run
from ..designs import Design
from ..fileio import OutputFolder
from ..manoeuvre import RESERVE_METRIC
from ..requirements import slack
from ..version import __version__
from . import figures
from .environment import environment

__all__ = ["write_campaign_outputs", "histograms", "campaign_page", "replay_title", "robust_range", "axis_label", "KEY_FIGURES"]


def write_campaign_outputs(result: CampaignResult, scenarios, out: OutputFolder) -> list[Path]:
    """What ``verify --out`` writes: a replayed run's CSV and plot, or the histograms and the HTML page.

    ``out`` is checked (and made) before the campaign; files are written through it,
    so nothing lands outside it and nothing there that another program wrote is replaced.
    """
    design = result.design
    if not isinstance(out, OutputFolder):
        out = OutputFolder(out)
    if result.replay is not None:
        sc = scenarios[0]
        run = fly_run(design, design.build_flown(), sc)
        if sc.index is not None:
            stem, what = f"{design.name}_run{sc.index}", f"Monte Carlo run {sc.index}, seed {result.seed}"
        else:
            stem, what = f"{design.name}_point", result.label
        csv = out.write(f"{stem}.csv", run.trajectory.csv_text())
        fig = run.trajectory.plot()
        fig.suptitle(replay_title(design.name, what, dict(sc.draws)), fontsize=8)
        png = out.write(f"{stem}.png", figures.png_bytes(fig))
        return [csv, png]
    hist = figures.png_bytes(histograms(design, result.runs))
    paths = [out.write(f"{design.name}_histograms.png", hist)]
    paths.append(campaign_page(result, out, hist if result.monte_carlo else None))
    return paths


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


def replay_title(name: str, what: str, draws: dict) -> str:
    """The title of a replayed run: which run, and every drawn value (file units)."""
    values = ", ".join(f"{k} = {v:.4g}" for k, v in draws.items())
    lines, line = [], ""
    for part in values.split(", "):  # wrap at about 150 characters
        if line and len(line) + len(part) > 150:
            lines.append(line + ",")
            line = part
        else:
            line = f"{line}, {part}" if line else part
    return f"{name}: {what}" + ("\n" + "\n".join(lines + [line]) if values else "")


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
            ax.axvline(bound, color="r", ls="--", label=f"requirement {bound:g}")
            ax.legend(fontsize=7, loc="upper right")
        ax.set_title("; ".join(notes), fontsize=7)
        ax.set_xlabel(axis_label(k))
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.4)
    for ax in list(axs.flat)[len(keys) :]:
        ax.set_visible(False)
    fig.suptitle(f"{design.name}: {len(results)} runs on the nonlinear 6-DOF model")
    fig.tight_layout()
    return fig


def campaign_page(result: CampaignResult, out: OutputFolder, histograms_png: bytes | None) -> Path:
    """The campaign as one self-contained HTML page (jinja2): summary, histograms, scenario table."""
    design, results, margins, summary = result.design, result.runs, result.margins, result.summary()
    label, monte_carlo = result.label, result.monte_carlo
    figs = []
    if histograms_png is not None:
        figs.append({"alt": "distributions of the key figures", "b64": base64.b64encode(histograms_png).decode()})
    if monte_carlo:
        worst = {w["index"] for w in summary["worst"]}
        rows = [r for r in results if r["index"] in worst]
        rows.sort(key=slack)
    else:
        rows = results
    rows = [{**r, "failed": failed_requirements(r)} for r in rows]
    axes = list(rows[0]["draws"]) if monte_carlo and rows else []
    keys = [k for k in KEY_FIGURES if any(k in r["metrics"] for r in results)]
    generated = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    html = (
        environment()
        .get_template("verify.html.j2")
        .render(
            design=design.name,
            rows=rows,
            keys=keys,
            margins=margins,
            summary=summary,
            label=label,
            figs=figs,
            monte_carlo=monte_carlo,
            seed=result.seed,
            strict=result.strict,
            axes=axes,
            generated=generated,
            version=__version__,
        )
    )
    return out.write(f"{design.name}_verify.html", html)
