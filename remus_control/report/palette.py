"""The colour of each design on the report pages, without matplotlib.

The comparison page colours its table rows as the figures colour their curves; holding the
palette here lets a batch whose reports are all reused colour its page without importing
matplotlib (about 0.3 s).
"""

from __future__ import annotations

import zlib

__all__ = ["PALETTE", "colour", "hex_colour", "set_designs"]

#: matplotlib's ``tab10`` colours as RGB in [0, 1] (``tests/test_report_reuse.py`` checks they are its own).
PALETTE = tuple(
    tuple(int(h[i : i + 2], 16) / 255 for i in (0, 2, 4))
    for h in ("1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd", "8c564b", "e377c2", "7f7f7f", "bcbd22", "17becf")
)

_ORDER: list[str] = []


def set_designs(names) -> None:
    """Fix the colours of a set of designs (sorted names take the palette in order)."""
    _ORDER[:] = sorted(names)


def colour(name: str) -> tuple[float, float, float]:
    """The colour of a design, the same on every page of one build (a lone design: from its name)."""
    if name in _ORDER:
        return PALETTE[_ORDER.index(name) % len(PALETTE)]
    return PALETTE[zlib.crc32(name.encode()) % len(PALETTE)]


def hex_colour(name: str) -> str:
    """:func:`colour` as ``#rrggbb``."""
    r, g, b = colour(name)
    return f"#{int(r * 255):02x}{int(g * 255):02x}{int(b * 255):02x}"
