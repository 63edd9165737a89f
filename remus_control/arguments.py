"""Checks of Python API arguments: shape, finiteness, range; one :class:`ArgumentError` naming the argument.

The public functions call these at their entry, so a wrong shape or a NaN is
reported as what it is (``x0 must have shape (12,), got (11,)``) instead of surfacing
as a numpy or casadi error deep inside.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .parameters import is_number

__all__ = ["vector", "number", "file_path", "instance"]


def vector(value, name: str, shape: tuple, *, finite: bool = True, allow_inf: bool = False) -> np.ndarray:
    """``value`` as a float array of ``shape`` (``-1`` matches any length), checked.

    Raises
    ------
    ArgumentError
        Not numeric, wrong shape, or (``finite``) containing NaN or infinity.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(f"must be numeric with shape {_shape(shape)}, got {type(value).__name__}", where=name) from None
    if arr.ndim != len(shape) or any(s != -1 and s != a for s, a in zip(shape, arr.shape)):
        raise ArgumentError(f"must have shape {_shape(shape)}, got {arr.shape}", where=name)
    if finite:
        bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
        if bad.any():
            k = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ArgumentError(f"must be finite, entry {k if len(k) > 1 else k[0]} is {arr[k]}", where=name)
    return arr


def number(value, name: str, low: float = -math.inf, high: float = math.inf, *, open_low: bool = False) -> float:
    """A finite real number within ``[low, high]`` (``(low, high]`` with ``open_low``)."""
    if not is_number(value) or not math.isfinite(float(value)):
        raise ArgumentError(f"must be a finite number, got {value!r}", where=name)
    v = float(value)
    if (v <= low if open_low else v < low) or v > high:
        lo = "(" if open_low else "["
        raise ArgumentError(f"must be in {lo}{low:g}, {high:g}], got {v:g}", where=name)
    return v


def file_path(value, name: str, what: str = "a file's path") -> Path:
    """``value`` as a :class:`~pathlib.Path`: a ``str`` or an ``os.PathLike``; else an ArgumentError saying ``what`` it
    must be."""
    if isinstance(value, (str, os.PathLike)):
        return Path(value)
    raise ArgumentError(f"must be {what} (str or os.PathLike), got {type(value).__name__}", where=name)


def instance(value, cls: type, name: str, made_by: str):
    """``value`` if it is a ``cls``; else an ArgumentError naming ``name``, the type it needs and what ``made_by`` it."""
    if isinstance(value, cls):
        return value
    raise ArgumentError(f"must be a {cls.__name__} ({made_by}), got {type(value).__name__}", where=name)


def _shape(shape: tuple) -> str:
    inner = ", ".join("n" if s == -1 else str(s) for s in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"
