"""No two designs of a comparison page look alike: each has its own colour and dash pattern.

``tab10`` has ten colours and 13 designs ship, so the comparison page used to overlay two
blue, two orange and two green solid curves, and its table's swatches could not tell them
apart. From the eleventh design on a colour comes back dashed (then dash-dotted).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
from matplotlib.colors import to_rgb  # noqa: E402

from remus_control.report import comparison_figures, figures, palette  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.stem for p in (ROOT / "designs").glob("*.toml"))


@pytest.fixture
def shipped_page():
    palette.set_designs(SHIPPED)
    yield SHIPPED
    palette.set_designs([])


def test_every_shipped_design_has_its_own_colour_and_dash_pattern(shipped_page):
    assert len(shipped_page) > len(palette.PALETTE)  # the case this guards: more designs than colours
    looks = [(palette.colour(n), palette.dashes(n)) for n in shipped_page]
    assert len(set(looks)) == len(looks)
    assert all(palette.dashes(n) == () for n in shipped_page[: len(palette.PALETTE)])  # the first ten as before
    assert [palette.dasharray(n) for n in shipped_page[len(palette.PALETTE) :]] == ["6,2.5"] * (len(shipped_page) - 10)


def test_thirty_designs_look_different_and_a_lone_design_is_solid():
    names = [f"design_{k:02d}" for k in range(30)]
    palette.set_designs(names)
    try:
        assert len({(palette.colour(n), palette.dashes(n)) for n in names}) == 30
    finally:
        palette.set_designs([])
    assert palette.dashes("not_in_a_batch") == () and palette.dasharray("not_in_a_batch") == ""


def test_overlaid_steps_draw_each_design_in_its_colour_and_pattern(shipped_page):
    t = np.linspace(0.0, 60.0, 61)
    entries = [(n, {"t": t, "nl": 1.0 - np.exp(-t / (5 + k)), "ref": 1.0}) for k, n in enumerate(shipped_page)]
    fig = comparison_figures.comparison("depth", entries)
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    for n in shipped_page:
        assert to_rgb(lines[n].get_color()) == pytest.approx(palette.colour(n))
        assert (lines[n].get_linestyle() == "-") == (palette.dashes(n) == ())
    figures.png_bytes(fig)


def test_the_envelope_legend_sits_beside_the_axes_and_names_every_design(shipped_page):
    rows = lambda k: [  # noqa: E731 - two speeds' figures of one design
        {"speed_m_s": s, "status": "PASS", "margins": {"gain_margin_db": 8.0 + k + s}, "metrics": {"depth_overshoot_m": 0.1 * k}}
        for s in (1.0, 1.5)
    ]
    fig = comparison_figures.envelope_comparison([(n, rows(k)) for k, n in enumerate(shipped_page)])
    fig.canvas.draw()
    assert all(ax.get_legend() is None for ax in fig.axes)  # no legend over the curves
    (legend,) = fig.legends
    assert [text.get_text() for text in legend.get_texts()] == shipped_page
    box = legend.get_window_extent()
    assert not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)
    figures.png_bytes(fig)
