"""A single report's work on forked workers: its figures, and an MPC's flights while it computes the rest.

The same bytes as the report built in one process; the workers are counted where the
report makes them (``executors.process_pool``).
"""

import json
from pathlib import Path

import pytest

import remus_control.executors as ex
from remus_control.designs import load_design
from remus_control.report import build_report, compute

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def pools(monkeypatch):
    """The worker counts of every pool made, in order."""
    made = []
    real = ex.process_pool
    monkeypatch.setattr(ex, "process_pool", lambda workers: made.append(workers) or real(workers))
    return made


def _files(folder: Path) -> dict[str, bytes]:
    """A report's figures and metrics (its pages carry the generation time)."""
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.suffix == ".png" or p.name == "metrics.json"}


def test_a_reports_figures_drawn_on_workers_are_the_same_bytes(tmp_path, pools):
    """report --jobs 2 of one design computes its envelope margins and draws its figures on two forked
    workers: every PNG and metrics.json is the bytes of the report made in this process (a linear
    design's flights stay here, in SIMD lanes)."""
    one = build_report(ROOT / "designs/heading_pid.toml", tmp_path / "one", jobs=1)
    assert pools == []
    two = build_report(ROOT / "designs/heading_pid.toml", tmp_path / "two", jobs=2)
    assert pools == [2, 2]  # the envelope margins', the figures'
    a, b = _files(one.path), _files(two.path)
    assert len(a) == 10 and sorted(a) == sorted(b)
    assert all(a[k] == b[k] for k in a), [k for k in a if a[k] != b[k]]


def test_forked_map_gives_the_calls_results_in_order_and_stops_on_an_error(pools):
    """forked_map's workers inherit a closure (not picklable: a lambda over a local) and return its results
    in order, as the calls in this process do; a call that raises raises here."""
    table = {k: k * k for k in range(7)}
    with ex.forked_map(lambda k: (k, table[k], ex.can_fork()), 7, jobs=2) as results:
        assert pools == [2]  # started before anything waits for it
        assert results() == [(k, k * k, False) for k in range(7)]  # a pool's worker may not fork: they ran there
    with ex.forked_map(lambda k: (k, table[k], ex.can_fork()), 7, jobs=1) as results:
        assert results() == [(k, k * k, True) for k in range(7)]  # here
    assert pools == [2]

    def fails(k):
        if k == 3:
            raise ValueError("call 3")
        return k

    with pytest.raises(ValueError, match="call 3"), ex.forked_map(fails, 5, jobs=2) as results:
        results()
    with ex.forked_map(lambda k: -k, 3, jobs=2) as results:  # and the next pool's workers find theirs
        assert results() == [0, -1, -2]


def test_an_mpc_reports_flights_go_while_it_computes_the_rest(pools, monkeypatch):
    """compute_report starts an MPC's steps set and envelope on workers, computes its margins (at the design
    trim and every envelope speed) and only then waits for the flights; the metrics are those of the report
    computed in one process."""
    from contextlib import contextmanager

    design = load_design(ROOT / "designs/depth_mpc.toml")
    events = []
    real_margins, real_map = compute.design_margins, ex.forked_map

    @contextmanager
    def forked_map(func, n, jobs=1):
        with real_map(func, n, jobs) as done:
            events.append(f"{len(pools)} pool, {n} tasks")
            yield lambda: events.append("waited") or done()

    monkeypatch.setattr(compute, "design_margins", lambda *a, **kw: events.append("margins") or real_margins(*a, **kw))
    monkeypatch.setattr(ex, "forked_map", forked_map)
    two = compute.compute_report(design, jobs=2)
    speeds, runs = len(two["metrics"]["envelope"]), two["metrics"]["verification"]["runs"]
    assert (speeds, runs) == (3, 15) and pools == [2]
    assert events == [f"1 pool, {speeds + runs} tasks"] + ["margins"] * (1 + speeds) + ["waited"], events
    one = compute.compute_report(design, jobs=1)
    assert pools == [2]
    text = lambda r: json.dumps(r["metrics"], sort_keys=True)  # noqa: E731
    assert text(two) == text(one)


def test_a_linear_reports_envelope_margins_go_to_workers_as_its_runs_fly_here(pools, monkeypatch):
    """A linear autopilot's runs fly here (in SIMD lanes) while the workers compute the margins at the envelope
    speeds: this process computes the design trim's margins only."""
    design = load_design(ROOT / "designs/depth_lqr.toml")
    here = []
    real_margins = compute.design_margins
    monkeypatch.setattr(compute, "design_margins", lambda *a, **kw: here.append(ex.can_fork()) or real_margins(*a, **kw))
    two = compute.compute_report(design, jobs=2)
    assert pools == [2] and here == [True], (pools, here)  # a pool's worker may not fork: those calls were not here
    one = compute.compute_report(design, jobs=1)
    assert pools == [2] and len(here) == 2 + len(one["metrics"]["envelope"])
    text = lambda r: json.dumps(r["metrics"], sort_keys=True)  # noqa: E731
    assert text(two) == text(one)
