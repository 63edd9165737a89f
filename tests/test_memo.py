"""DigestMemo: what the H-infinity synthesis and NMPC KKT memos keep, and what they drop."""

import pytest

from remus_control.memo import DigestMemo


def test_a_failure_keeps_nothing_and_the_least_recently_used_goes_first():
    memo = DigestMemo(2)
    made = []

    def make(v):
        made.append(v)
        return v

    def fail():
        raise ValueError("no solution")

    with pytest.raises(ValueError):
        memo.get("a", fail)
    assert memo.get("a", lambda: make("A")) == "A"  # tried again after the failure
    assert memo.get("b", lambda: make("B")) == "B"
    assert memo.get("a", lambda: make("A2")) == "A"  # kept: not made again, and now the most recent
    memo.get("c", lambda: make("C"))  # over the size: "b", the least recently used, goes
    assert memo.get("a", lambda: make("A3")) == "A" and memo.get("b", lambda: make("B2")) == "B2"
    assert made == ["A", "B", "C", "B2"]
