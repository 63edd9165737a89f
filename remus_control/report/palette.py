"""The colour and dash pattern of each design on the report pages, without matplotlib.

The comparison page marks its table rows as the figures draw their curves; holding the
palette here lets a batch whose reports are all reused mark its page without importing
matplotlib (about 0.3 s). ``tab10`` has ten colours: from the eleventh design on, a colour
comes back with another dash pattern, so no two designs of a page look alike (the 13
shipped designs overlaid two blue, two orange and two green solid curves before).
"""

from __future__ import annotations

import zlib

__all__ = ["PALETTE", "DASHES", "colour", "dashes", "dasharray", "hex_colour", "set_designs"]

#: matplotlib's ``tab10`` colours as RGB in [0, 1] (``tests/test_report_reuse.py`` checks they are its own).
PALETTE = tuple(
    tuple(int(h[i : i + 2], 16) / 255 for i in (0, 2, 4))
    for h in ("1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd", "8c564b", "e377c2", "7f7f7f", "bcbd22", "17becf")
)

#: Dash patterns (on, off, ... in points; matplotlib's ``dashes``): the first ``len(PALETTE)`` designs of a
#: page solid, the next as many dashed, then dash-dotted; 30 designs before a colour and pattern come back.
DASHES = ((), (6.0, 2.5), (6.0, 2.0, 1.5, 2.0))

_ORDER: list[str] = []


def set_designs(names) -> None:
    """Fix the colours of a set of designs (sorted names take the palette in order)."""
    _ORDER[:] = sorted(names)


def _index(name: str) -> int:
    """A design's place in the build (sorted names), or for a lone design a colour picked from its name."""
    return _ORDER.index(name) if name in _ORDER else zlib.crc32(name.encode()) % len(PALETTE)


def colour(name: str) -> tuple[float, float, float]:
    """The colour of a design, the same on every page of one build (a lone design: from its name)."""
    return PALETTE[_index(name) % len(PALETTE)]


def dashes(name: str) -> tuple[float, ...]:
    """The dash pattern of a design's curve where designs are overlaid (``()``: solid), with :func:`colour`."""
    return DASHES[(_index(name) // len(PALETTE)) % len(DASHES)]


def dasharray(name: str) -> str:
    """:func:`dashes` as an SVG ``stroke-dasharray`` (empty: solid), for the page's swatches."""
    return ",".join(f"{d:g}" for d in dashes(name))


def hex_colour(name: str) -> str:
    """:func:`colour` as ``#rrggbb``."""
    r, g, b = colour(name)
    return f"#{int(r * 255):02x}{int(g * 255):02x}{int(b * 255):02x}"
