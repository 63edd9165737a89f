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
from ..requirements import slack
from ..version import __version__
from . import figures
from .environment import environment

__all__ = ["write_campaign_outputs", "histograms", "campaign_page", "KEY_FIGURES"]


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
        run = fly_run(design, design.build(), sc)
        stem = f"{design.name}_run{sc.index}"
        csv = out.write(f"{stem}.csv", run.trajectory.csv_text())
        png = out.write(f"{stem}.png", figures.png_bytes(run.trajectory.plot()))
        return [csv, png]
    hist = figures.png_bytes(histograms(design, result.runs))
    paths = [out.write(f"{design.name}_histograms.png", hist)]
    paths.append(campaign_page(result, out, hist if result.monte_carlo else None))
    return paths


KEY_FIGURES = (
    "depth_settling_time_s",
    "depth_overshoot_pct",
    "depth_error_m",
    "heading_settling_time_s",
    "heading_overshoot_pct",
    "heading_error_deg",
    "fin_angle_deg",
    "fin_saturated_time_s",
    "pitch_deg",
    "roll_excursion_deg",
)


def histograms(design: Design, results: list[dict]):
    """Distributions of the key figures over the runs, with the requirement bounds."""
    import matplotlib.pyplot as plt

    keys = [k for k in KEY_FIGURES if any(k in r["metrics"] for r in results)]
    ncol = 3
    nrow = max(1, math.ceil(len(keys) / ncol))
    fig, axs = plt.subplots(nrow, ncol, figsize=(12, 3 * nrow), squeeze=False)
    for ax, k in zip(axs.flat, keys):
        vals = np.array([r["metrics"][k] for r in results if k in r["metrics"]], float)
        vals = vals[np.isfinite(vals)]
        ax.hist(
            vals, bins=30 if len(vals) and np.ptp(vals) > 1e-9 * max(1.0, abs(vals).max()) else 1, color="tab:blue", alpha=0.8
        )
        bound = design.requirements.get(f"{k}_max")
        if bound is not None:
            ax.axvline(bound, color="r", ls="--", label=f"requirement {bound:g}")
            ax.legend(fontsize=8)
        ax.set_xlabel(k.replace("_", " "))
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
            generated=generated,
            version=__version__,
        )
    )
    return out.write(f"{design.name}_verify.html", html)
