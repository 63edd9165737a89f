"""Shortcuts taken for speed give the same bits as the plain computation they stand for.

A campaign's per-run work takes a few shortcuts (``benchmarks/bench_monte_carlo.py``): the
heading's unwrap skipped when it has no jump, the fins' saturated time counted column by column,
the closed loop's sensor noise drawn straight into its sequence. Each is checked here against the
plain computation, on values chosen to break it (Hypothesis).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from remus_control.closedloop import SEQ, sequence_template
from remus_control.metrics import loop_metrics, unwrapped
from remus_control.model import STATE_NAMES
from remus_control.sensors import IDEAL, REMUS_SUITE, capture_flags

angles = arrays(
    np.float64,
    st.integers(0, 40),
    elements=st.one_of(
        st.floats(-10.0, 10.0),
        st.sampled_from([0.0, -0.0, np.pi, -np.pi, 2 * np.pi, np.nan, np.inf, -np.inf]),
    ),
)


@settings(max_examples=300, deadline=None, database=None)
@given(angles)
def test_unwrapped_is_numpys_unwrap_bit_for_bit(angle):
    with np.errstate(invalid="ignore"):  # inf - inf: numpy's own warning, as before
        fast, plain = unwrapped(angle), np.unwrap(angle)
    assert fast.dtype == plain.dtype and fast.shape == plain.shape
    assert fast.tobytes() == plain.tobytes()


def test_unwrapped_of_other_shapes_is_numpys_too():
    rows = np.cumsum(np.random.default_rng(4).normal(0.0, 0.05, (3, 50)), axis=1)
    for angle in (rows, rows.T, [0.0, 0.1, 0.2]):
        assert np.asarray(unwrapped(angle)).tobytes() == np.unwrap(angle).tobytes()


def test_unwrapped_of_a_continuous_heading_takes_the_shortcut_and_keeps_signed_zeros():
    heading = np.cumsum(np.random.default_rng(3).normal(0.0, 0.05, 6001))
    heading[[0, 7]] = -0.0  # numpy's unwrap turns a -0.0 after the first sample into +0.0; so must the shortcut
    assert unwrapped(heading).tobytes() == np.unwrap(heading).tobytes()
    assert np.signbit(unwrapped(heading)[0]) and not np.signbit(unwrapped(heading)[7])


def _saturated_steps(servo, limit):
    """The plain count the metric stood for: steps at which any fin is at its limit."""
    return int(np.sum(np.any(np.abs(servo) >= limit - 1e-9, axis=1)))


@settings(max_examples=200, deadline=None, database=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 30), st.just(2)), elements=st.floats(-0.5, 0.5) | st.just(np.nan)))
def test_fin_saturated_time_counts_the_steps_any_fin_is_at_its_limit(servo):
    t = np.arange(len(servo)) * 0.01
    z = np.zeros(len(t))

    class Flown:  # the signals loop_metrics reads
        signals = {"z": z, "psi": z, "phi": z, "theta": z, "delta_s": servo[:, 0], "delta_r": servo[:, 1]}

    Flown.t = t
    m = loop_metrics(Flown, ("depth",), np.zeros(12), 0.2, 0.5, 0.0)
    assert m["fin_saturated_time_s"] == _saturated_steps(servo, 0.2) * (t[1] - t[0])


@pytest.mark.parametrize("suite", [REMUS_SUITE.with_seed(5), REMUS_SUITE.with_seed(6, 0.0), IDEAL])
@pytest.mark.parametrize("m_delay", [0, 3])
def test_the_sequence_template_and_the_noise_drawn_into_it_are_the_plain_sequence(suite, m_delay):
    n, n_sub, dt = 600, 10, 0.01
    plan = suite.plan(n, n_sub, dt)
    plain = np.zeros((n, SEQ.size))
    plain[::n_sub, SEQ.index("sample")] = 1.0
    if m_delay:
        plain[m_delay::n_sub, SEQ.index("apply")] = 1.0
    plain[:, SEQ.slice("capture")], plain[:, SEQ.slice("release")] = plan.capture, plan.release
    seq = sequence_template(suite.channels, n, n_sub, dt, m_delay)
    assert seq.tobytes() == plain.tobytes()  # noise, references and thrust left at zero
    assert sequence_template(suite.channels, n, n_sub, dt, m_delay) is not seq  # each run its own
    suite.noise(n, n_sub, dt, out=seq[:, SEQ.slice("noise")])
    plain[:, SEQ.slice("noise")] = plan.noise
    assert seq.tobytes() == plain.tobytes()
    assert np.shares_memory(capture_flags(suite.channels, n, n_sub, dt)[0], plan.capture)  # made once, shared by the runs


@pytest.mark.parametrize("n", [1, 7, 599, 600, 601, 1024, 1025, 6001])
def test_capture_flags_of_any_length_are_each_steps_own(n):
    # the flags are sliced from a longer array made once: each row must still be its own step's
    n_sub, dt = 10, 0.01
    channels = REMUS_SUITE.channels
    capture, release = capture_flags(channels, n, n_sub, dt)
    want_c, want_r = np.ones((n, 12)), np.ones((n, 12))
    for c in channels:
        every = n_sub if c.period_s is None else max(1, round(c.period_s / dt))
        lag = min(every, round(c.latency_s / dt))
        cols = [STATE_NAMES.index(s) for s in c.states]
        want_c[:, cols] = (np.arange(n) % every == 0)[:, None]
        want_r[:, cols] = ((np.arange(n) >= lag) & ((np.arange(n) - lag) % every == 0))[:, None]
    assert capture.shape == release.shape == (n, 12)
    assert capture.tobytes() == want_c.tobytes() and release.tobytes() == want_r.tobytes()
    assert not capture.flags.writeable and not release.flags.writeable
