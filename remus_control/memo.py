"""Results kept in this process by the digest of what made them (a few; the least recently used goes first).

For work that is a function of its inputs and costs seconds (an H-infinity synthesis, the NMPC's
differentiated KKT system): the same inputs, asked for again in one process, read the result
made the first time. The caller computes the digest of everything the work reads.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["DigestMemo"]

T = TypeVar("T")


class DigestMemo(Generic[T]):
    """At most ``size`` results by digest; the least recently used is dropped first.

    A result is kept only when ``make`` returns: a failure (an exception) keeps nothing, so it is tried again.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self._kept: OrderedDict[str, T] = OrderedDict()

    def get(self, digest: str, make: Callable[[], T]) -> T:
        """The result kept for ``digest``, or ``make()``'s, kept."""
        if digest in self._kept:
            self._kept.move_to_end(digest)
            return self._kept[digest]
        value = self._kept[digest] = make()
        while len(self._kept) > self.size:
            self._kept.popitem(last=False)
        return value
