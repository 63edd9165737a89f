"""The pages of a verification campaign: its histograms as a PNG (:mod:`~remus_control.campaign_figures`) and one
self-contained HTML page.

Presentation only: it takes a :class:`~remus_control.campaign.CampaignResult` (and,
for a replay, re-flies the one run) and writes through an
:class:`~remus_control.fileio.OutputFolder`.
"""

from __future__ import annotations

import base64
import datetime
from pathlib import Path

from ..campaign import CampaignResult, failed_requirements, fly_run
from ..campaign_figures import KEY_FIGURES, histograms
from ..fileio import OutputFolder
from ..requirements import binding_row, slack
from ..version import __version__
from . import figures
from .environment import environment

__all__ = ["write_campaign_outputs", "campaign_page", "replay_title"]


def write_campaign_outputs(result: CampaignResult, scenarios, out: OutputFolder) -> list[Path]:
    """What ``verify --out`` writes: a replayed run's CSV and plot, or the histograms and the HTML page.

    ``out`` is checked (and made) before the campaign; files are written through it,
    so nothing lands outside it and nothing there that another program wrote is replaced.
    A replayed run with no admissible trim was not flown: nothing is written for it (an empty list).
    """
    design = result.design
    if not isinstance(out, OutputFolder):
        out = OutputFolder(out)
    if result.replay is not None and result.runs[0]["status"] == "INFEASIBLE":
        return []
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
    rows = [{**r, "failed": failed_requirements(r), "slack": slack(r), "binding": binding_row(r)} for r in rows]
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
