"""The comparison page's figures: every design of a batch overlaid, each in its colour and dash pattern.

The patterns tell designs apart where the ten colours come back (:mod:`~remus_control.report.palette`);
the other figures, one design's, are :mod:`~remus_control.report.figures`.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .figures import fixed_layout  # noqa: E402
from .palette import colour, dashes  # noqa: E402

__all__ = ["envelope_comparison", "comparison"]


def envelope_comparison(entries):
    """Margins and step figures at each speed's own trim for every design, overlaid (scheduled and unscheduled
    side by side).

    ``entries``: (name, envelope rows of its report). A speed without trim, or a figure the
    run does not have (a step that never settles), is left out of a design's line (NaN breaks it).
    """
    keys = (
        ("margins", "gain_margin_db", "gain margin (dB)"),
        ("margins", "phase_margin_deg", "phase margin (deg)"),
        ("margins", "delay_margin_s", "delay margin (s)"),
        ("metrics", "depth_settling_time_s", "depth settling time (s)"),
        ("metrics", "depth_overshoot_m", "depth overshoot (m)"),
        ("metrics", "heading_settling_time_s", "heading settling time (s)"),
    )
    fig, axs = plt.subplots(2, 3, figsize=(15, 7.2))
    fixed_layout(fig, top=0.65, right=2.2, hspace=0.35, wspace=0.3)
    axs = axs.ravel()
    for name, rows in entries:
        s = [r["speed_m_s"] for r in rows]
        for ax, (part, key, _) in zip(axs, keys):
            y = [(r.get(part) or {}).get(key, np.nan) if r["status"] != "INFEASIBLE" else np.nan for r in rows]
            y = [np.nan if isinstance(v, str) or v is None else v for v in y]
            if not np.all(np.isnan(np.asarray(y, float))):
                ax.plot(s, y, "o-", color=colour(name), dashes=dashes(name), label=name, ms=3)
    for ax, (_, _, label) in zip(axs, keys):
        ax.set_xlabel("speed (m/s)")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.4)
    handles = {}
    for ax in axs:  # every design once, whichever figures it has
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    fig.legend(handles.values(), handles.keys(), loc="center right", fontsize=8, frameon=False)  # beside the axes
    fig.suptitle(
        "at each speed's own trim, every design (its gains, or its schedule frozen there): margins (top), "
        "the design step on the nonlinear model (bottom; a gap: never settles)",
        fontsize=10,
    )
    return fig


def comparison(loop, entries):
    """Overlaid nonlinear design-step responses, normalised by the step, one colour and dash pattern per design."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    fixed_layout(fig)
    for name, c in entries:
        y0 = c["nl"][0]
        ax.plot(c["t"], (c["nl"] - y0) / (c["ref"] - y0), color=colour(name), dashes=dashes(name), label=name)
    ax.axhline(1.0, color="0.5", ls=":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("response / step (-)")
    ax.set_title(f"{loop} step on the nonlinear 6-DOF model, all designs")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8)
    return fig
