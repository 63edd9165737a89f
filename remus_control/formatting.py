"""One formatter for the numbers people read (CLI tables, reports, sweep files)."""

from __future__ import annotations

import math

__all__ = ["format_value"]


def format_value(v, digits: int = 4, *, symbols: bool = False) -> str:
    """A number as a person reads it: ``digits`` significant digits, NaN as ``never``.

    Parameters
    ----------
    v : object
        A float, int, bool, string or list of them; anything else as ``str(v)``.
    digits : int
        Significant digits of floats.
    symbols : bool
        Infinity as ``∞`` (reports) instead of ``inf`` (CLI, CSV); bools as yes/no;
        the JSON spellings ``"inf"``, ``"-inf"``, ``"nan"`` read as the numbers.
    """
    if isinstance(v, bool):
        return ("yes" if v else "no") if symbols else str(v)
    if isinstance(v, str):
        return {"inf": "∞", "-inf": "-∞", "nan": "never"}.get(v, v) if symbols else v
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "never"
        if math.isinf(v) and symbols:
            return "∞" if v > 0 else "-∞"
        return f"{v:.{digits}g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(format_value(x, digits, symbols=symbols) for x in v) + "]"
    return str(v)
