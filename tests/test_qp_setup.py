"""A compiled loop that keeps each DAQP QP's set-up between solves gives the bits of one that sets it up every solve."""

import casadi as ca
import numpy as np
import pytest
from helpers import assert_same_flight
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shipped import ROOT

from remus_control.codegen import Loop, compiler_available
from remus_control.errors import SolverError
from remus_control.qp_setup import keep_setup, verified_daqp
from remus_control.sparse_products import contiguous_columns

pytestmark = [
    pytest.mark.skipif(compiler_available() is None, reason="no C compiler: no compiled loops"),
    pytest.mark.skipif(not verified_daqp(), reason="casadi's DAQP headers are not the vendored DAQP 0.5.1's"),
]

INF = 1e30  # DAQP's infinity; a bound beyond it is no bound


def qp_body() -> ca.Function:
    """One 2-variable QP an iteration, every number of it from the sequence row ``q``.

    ``H = [[2 + q0, 0.5], [0.5, 1]]`` and ``A = [[1, 1], [q1, 1], [0, 0]]`` (the zero row is
    one ``normalize_M`` marks immutable, so DAQP ignores its bounds ``[q7, 1]`` even when they
    exclude 0); the first row's bounds ``[q2, q3]`` make it an equality when they meet; the
    linear term ``[q5 + s0, q6]``. The state is the solution.
    """
    s, q, fixed = ca.MX.sym("s", 2), ca.MX.sym("q", 8), ca.MX.sym("fixed", 1)
    H = ca.vertcat(ca.horzcat(2 + q[0], 0.5), ca.horzcat(0.5, 1.0))
    A = ca.vertcat(ca.horzcat(1.0, 1.0), ca.horzcat(q[1], 1.0), ca.horzcat(0.0 * q[1], 0.0 * q[1]))
    solver = ca.conic("remus_test_qp", "daqp", {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(3, 2)})
    sol = solver(
        h=H,
        g=ca.vertcat(q[5] + s[0], q[6]),
        a=A,
        lba=ca.vertcat(q[2], -INF, q[7]),
        uba=ca.vertcat(q[3], q[4], 1.0),
        lbx=ca.vertcat(-fixed, -fixed),
        ubx=ca.vertcat(fixed, fixed),
    )
    return ca.Function("qp_body", [s, q, fixed], [sol["x"], ca.vertcat(sol["x"], sol["lam_a"])])


@pytest.fixture(scope="module")
def loops():
    body = qp_body()
    kept, afresh = Loop(body), Loop(body, rewrites=(contiguous_columns,))
    assert kept.is_compiled and afresh.is_compiled
    return kept, afresh


def rows(segments, n_each: int, seed: int) -> np.ndarray:
    """A sequence whose H and A are constant within each segment (``(q0, q1, equality, zero row's lower bound)``),
    the rest drawn at random."""
    rng = np.random.default_rng(seed)
    out = []
    for q0, q1, equality, q7 in segments:
        for _ in range(n_each):
            lo = rng.uniform(-1.5, 0.0)  # x = (lo/2, lo/2) is feasible: every QP has a solution
            hi = lo if equality else rng.uniform(0.0, 1.5)
            out.append([q0, q1, lo, hi, rng.uniform(0.0, 2.0), *rng.normal(0, 3, 2), q7])
    return np.array(out)


def same_runs(loops, seq, fixed=(0.8,)):
    kept, afresh = loops
    for s0 in ([0.0, 0.0], [0.3, -0.2]):
        a, b = kept.run(s0, seq, fixed), afresh.run(s0, seq, fixed)
        assert a[2] == b[2] == len(seq)
        assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()


def test_the_rewrite_applies_to_casadis_daqp_code_and_only_there():
    cg = ca.CodeGenerator("t.c", {"with_header": False})
    cg.add(qp_body())
    source = cg.dump()
    kept = keep_setup(source)
    assert kept != source and "remus_daqp_setup(d)" in kept and "setup_daqp(&d->daqp,&d->work" not in kept.split("static int")[0]
    assert keep_setup("int main(void) { return 0; }") == "int main(void) { return 0; }"
    broken = source.replace("  free_daqp_ldp(&d->work);\n", "")  # a casadi whose C differs: left as it is
    assert keep_setup(broken) == broken


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    segments=st.lists(
        st.tuples(
            st.sampled_from([0.0, 0.5, 3.0]), st.sampled_from([-1.0, 0.0, 2.0]), st.booleans(), st.sampled_from([-1.0, 0.5])
        ),
        min_size=1,
        max_size=4,
    ),
    seed=st.integers(0, 2**31),
)
def test_kept_set_up_gives_the_same_bits_whether_the_matrices_stay_or_change(loops, segments, seed):
    same_runs(loops, rows(segments, 12, seed))


def test_the_same_matrices_for_a_whole_run_and_from_run_to_run(loops):
    seq = rows([(0.5, 2.0, False, -1.0)], 30, 1)
    seq = np.vstack([seq, rows([(0.5, 2.0, False, 0.5)], 30, 4)])  # a zero row whose bounds exclude 0: ignored
    same_runs(loops, seq)
    same_runs(loops, seq[::-1].copy())


def test_an_infeasible_qp_fails_at_the_same_iteration_either_way(loops):
    seq = rows([(0.5, 2.0, False, -1.0)], 20, 2)
    seq[13, 2], seq[13, 3] = 1.7, 1.8  # x0 + x1 >= 1.7 with |x| <= 0.8: no solution (found by the solve, not the set-up)
    kept, afresh = loops
    for lp in (kept, afresh):
        with pytest.raises(SolverError, match="iteration 13"):
            lp.run([0.0, 0.0], seq, [0.8])
    same_runs(loops, rows([(0.5, 2.0, False, -1.0)], 20, 3))  # and the next run is as if nothing had failed


@pytest.mark.xdist_group("mpc")
def test_the_shipped_scheduled_mpc_flies_the_same_bits():
    """depth_heading_mpc: 12 QPs a sample (every scheduled speed's depth and heading MPC)."""
    assert_same_flight(ROOT / "designs" / "depth_heading_mpc.toml", (contiguous_columns,), duration=30.0)
