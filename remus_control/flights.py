"""Flights: a closed-loop run as a generator that yields its compiled loop's call, and what drives them.

A flight (:func:`~remus_control.closedloop.closed_loop_flight`,
:func:`~remus_control.manoeuvre.manoeuvre_flight`, :func:`~remus_control.campaign.run_flight`,
:func:`~remus_control.campaign.fly_flight`) runs its Python up to its compiled loop, yields a
:class:`LoopCall`, is sent the loop's result and goes on to its end. :func:`drive` flies one,
each call on its own loop; :func:`drive_many` flies many, their calls of one lane loop side by
side (:mod:`remus_control.lanes`). The Python of a flight is the same either way.
"""

from __future__ import annotations

import functools
from collections.abc import Generator, Iterable
from dataclasses import dataclass

import numpy as np

from .codegen import Loop
from .lanes import LaneLoop, lanes_enabled

__all__ = ["LoopCall", "drive", "drive_many", "driven"]


@dataclass(frozen=True)
class LoopCall:
    """A flight's request to run its compiled loop: ``loop.run(s0, seq, fixed)``, or in lanes with others of ``lanes``."""

    loop: Loop
    lanes: LaneLoop | None
    s0: np.ndarray
    seq: np.ndarray
    fixed: np.ndarray

    def run(self):
        """The loop's result for this call alone."""
        return self.loop.run(self.s0, self.seq, self.fixed)


def _resume(flight: Generator, call: LoopCall | None, result=None, error: BaseException | None = None):
    """The flight's next call (or StopIteration): started (``call`` None), sent ``result``, or ``error`` raised at its yield."""
    if call is None:
        return next(flight)
    if error is not None:
        return flight.throw(error)
    return flight.send(result)


def _run_alone(call: LoopCall):
    """``(result, None)`` of the call on its own loop, or ``(None, error)``: the flight's to raise where it yields."""
    try:
        return call.run(), None
    except Exception as exc:  # noqa: BLE001 - handed to the flight, which raises or handles it
        return None, exc


def driven(flight, name: str, summary: str):
    """The function that flies ``flight(*args, **kwargs)`` to its end (:func:`drive`) and returns its value.

    Its signature is ``flight``'s; its docstring is ``summary`` followed by ``flight``'s from its
    ``Parameters`` section on, so the two never drift apart.
    """

    @functools.wraps(flight)
    def run(*args, **kwargs):
        return drive(flight(*args, **kwargs))

    run.__name__ = run.__qualname__ = name
    doc = flight.__doc__ or ""
    at = doc.find("Parameters\n")
    start = doc.rfind("\n", 0, at) + 1 if at >= 0 else len(doc)
    run.__doc__ = summary + ("\n\n" + doc[start:] if at >= 0 else "")
    return run


def drive(flight: Generator):
    """Run one flight generator to its end, each :class:`LoopCall` it yields on its own loop; its return value."""
    try:
        call = _resume(flight, None)
        while True:
            call = _resume(flight, call, *_run_alone(call))
    except StopIteration as stop:
        return stop.value


def drive_many(flights: Iterable[Generator]) -> list:
    """The return values of ``flights``, in order; their loop calls of one lane loop run ``width`` at a time.

    A few flights are in progress at once (when more than 12 wait for partners, the
    oldest runs on its own), so memory does not grow with the number of flights. An exception
    from a flight goes on at once, as from a loop over them.
    """
    results: dict[int, object] = {}
    waiting: list[tuple[int, Generator, LoopCall]] = []
    use_lanes = lanes_enabled()

    def advance(i: int, flight: Generator, call: LoopCall | None, result=None, error=None) -> None:
        try:
            nxt = _resume(flight, call, result, error)
        except StopIteration as stop:
            results[i] = stop.value
            return
        waiting.append((i, flight, nxt))

    def run_first(force: bool) -> bool:
        """Run the oldest waiting call, in lanes with partners if it has them; False if it waits for one instead."""
        call = waiting[0][2]
        lanes = call.lanes if use_lanes and call.lanes is not None and call.lanes.is_compiled else None
        group = [w for w in waiting if lanes is not None and w[2].lanes is lanes]
        if lanes is not None and (len(group) >= lanes.width or (force and len(group) >= 2)):
            # the oldest with the runs closest to it in length: the shortest sets the steps flown side by side
            group = [group[0], *sorted(group[1:], key=lambda w: abs(len(w[2].seq) - len(call.seq)))[: lanes.width - 1]]
            outs = [(out, None) for out in lanes.run([w[2] for w in group])]
        elif lanes is not None and not force:
            return False
        else:
            group, outs = [waiting[0]], [_run_alone(call)]
        for w in group:
            waiting.remove(w)
        for (j, flight, c), out in zip(group, outs):
            advance(j, flight, c, *out)
        return True

    count = 0
    for i, flight in enumerate(flights):
        count += 1
        advance(i, flight, None)
        while waiting and run_first(force=len(waiting) > 12):
            pass
    while waiting:
        run_first(force=True)
    return [results[i] for i in range(count)]
