"""Named layouts of packed vectors: the one place that says where each entry of a vector lives.

The compiled functions take flat vectors (casadi needs them); code addresses their
entries by name through a :class:`Layout` instead of hand-computed offsets such as
``fixed[NPARAM + 6 : NPARAM + 11]`` or ``g[6 + i]``, where an off-by-one silently
corrupts a simulation, a ``linear()`` model and every margin. The same layout packs the
numbers (numpy) and splits the symbols (casadi).

Examples
--------
>>> L = Layout("h", ("K", 5), "lim")
>>> L.size, L.slice("K"), L.index("lim")
(7, slice(1, 6, None), 6)
>>> L.pack(h=0.1, K=[1, 2, 3, 4, 5], lim=0.2).tolist()
[0.1, 1.0, 2.0, 3.0, 4.0, 5.0, 0.2]
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["Layout"]


class Layout:
    """An ordered set of named entries of a flat vector, each of a fixed size.

    Parameters
    ----------
    *entries : str or (str, int)
        A name (size 1) or a name and its size.
    """

    def __init__(self, *entries):
        self._slices: dict[str, slice] = {}
        pos = 0
        for e in entries:
            name, size = (e, 1) if isinstance(e, str) else e
            if name in self._slices:
                raise ValueError(f"layout entry {name!r} given twice")
            self._slices[name] = slice(pos, pos + int(size))
            pos += int(size)
        self.size = pos

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._slices)

    def __contains__(self, name: str) -> bool:
        return name in self._slices

    def __len__(self) -> int:
        return self.size

    def __repr__(self) -> str:
        parts = [n if s.stop - s.start == 1 else f"{n}[{s.stop - s.start}]" for n, s in self._slices.items()]
        return f"Layout({', '.join(parts)})"

    def slice(self, name: str) -> slice:
        """Where entry ``name`` lies."""
        return self._slices[name]

    def index(self, name: str) -> int:
        """Position of a size-1 entry."""
        s = self._slices[name]
        if s.stop - s.start != 1:
            raise ValueError(f"layout entry {name!r} has size {s.stop - s.start}; use slice()")
        return s.start

    def split(self, vector) -> dict:
        """The entries of a packed vector (numpy or casadi) by name; size-1 entries as scalars."""
        out = {}
        for name, s in self._slices.items():
            out[name] = vector[s.start] if s.stop - s.start == 1 else vector[s]
        return out

    def pack(self, values: Mapping | None = None, **kw) -> np.ndarray:
        """A float vector from every entry's value (scalars or sequences of the entry's size)."""
        values = {**(values or {}), **kw}
        missing = [n for n in self._slices if n not in values]
        extra = [n for n in values if n not in self._slices]
        if missing or extra:
            raise ValueError(f"layout {self!r}: missing {missing}, unknown {extra}")
        out = np.empty(self.size)
        for name, s in self._slices.items():
            v = np.asarray(values[name], float).ravel()
            if v.size != s.stop - s.start:
                raise ValueError(f"layout entry {name!r} has size {s.stop - s.start}, got {v.size} values")
            out[s] = v
        return out

    def indices(self, names) -> list[int]:
        """Positions of several size-1 entries."""
        return [self.index(n) for n in names]
