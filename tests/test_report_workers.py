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
    """report --jobs 2 of one design draws its figures on two forked workers: every PNG and metrics.json
    is the bytes of the report drawn in this process; a linear design's flights make no pool."""
    one = build_report(ROOT / "designs/heading_pid.toml", tmp_path / "one", jobs=1)
    assert pools == []
    two = build_report(ROOT / "designs/heading_pid.toml", tmp_path / "two", jobs=2)
    assert pools == [2]  # the figures' only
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
    real_margins, real_across = compute.design_margins, compute.flights_across

    @contextmanager
    def across(*a, **kw):
        with real_across(*a, **kw) as results:
            events.append(f"{len(pools)} pool")
            yield lambda: events.append("wait") or results()

    monkeypatch.setattr(compute, "design_margins", lambda *a, **kw: events.append("margins") or real_margins(*a, **kw))
    monkeypatch.setattr(compute, "flights_across", across)
    two = compute.compute_report(design, jobs=2)
    assert pools == [2]
    margins = 1 + len(two["metrics"]["envelope"])  # the design trim's, then each speed's
    assert events == ["1 pool"] + ["margins"] * margins + ["wait"], events
    one = compute.compute_report(design, jobs=1)
    assert pools == [2]
    text = lambda r: json.dumps(r["metrics"], sort_keys=True)  # noqa: E731
    assert text(two) == text(one)
    assert two["metrics"]["verification"]["runs"] == 15 and len(two["metrics"]["envelope"]) == 3
