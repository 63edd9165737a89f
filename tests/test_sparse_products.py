"""casadi's sparse product with contiguous columns updated without their row index gives the bits of casadi's own."""

import casadi as ca
import numpy as np
import pytest
from helpers import assert_same_flight
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from shipped import ROOT

from remus_control.codegen import Loop, compiler_available
from remus_control.qp_setup import keep_setup
from remus_control.sparse_products import contiguous_columns

pytestmark = pytest.mark.skipif(compiler_available() is None, reason="no C compiler: no compiled loops")

# x (7 x 6): columns with one contiguous run (0-3, 4-6), a gap (rows 0, 2, 5), a single entry, none, all rows
X_ROWS = [[0, 1, 2, 3], [4, 5, 6], [0, 2, 5], [3], [], list(range(7))]
# y (6 x 3): a full column, one with gaps, an empty one
Y_ROWS = [list(range(6)), [1, 3, 4], []]


def pattern(rows_by_column, nrow) -> ca.Sparsity:
    cols = [c for c, rows in enumerate(rows_by_column) for _ in rows]
    return ca.Sparsity.triplet(nrow, len(rows_by_column), [r for rows in rows_by_column for r in rows], cols)


SP_X, SP_Y = pattern(X_ROWS, 7), pattern(Y_ROWS, 6)


def product_body() -> ca.Function:
    """``s' = 0.5 s + x y`` (7 x 3, dense), ``x``'s nonzeros from ``fixed``, ``y``'s from the sequence row."""
    s, q, fixed = ca.MX.sym("s", 21), ca.MX.sym("q", SP_Y.nnz()), ca.MX.sym("fixed", SP_X.nnz())
    z = ca.mtimes(ca.MX(SP_X, fixed), ca.MX(SP_Y, q))
    out = 0.5 * s + ca.vec(ca.densify(z))
    return ca.Function("product_body", [s, q, fixed], [out, out])


@pytest.fixture(scope="module")
def loops():
    body = product_body()
    rewritten, as_is = Loop(body, rewrites=(contiguous_columns,)), Loop(body, rewrites=())
    assert rewritten.is_compiled and as_is.is_compiled
    return rewritten, as_is


def test_the_rewrite_applies_to_casadis_product_and_only_there():
    cg = ca.CodeGenerator("t.c", {"with_header": False})
    cg.add(product_body())
    source = cg.dump()
    out = contiguous_columns(source)
    assert out != source and "REMUS_VECTORISE void casadi_mtimes(" in out and "wr[kk1] += xr[kk1]*yk;" in out
    assert contiguous_columns("int main(void) { return 0; }") == "int main(void) { return 0; }"
    other = source.replace("w[row_x[kk1]] += x[kk1]*y[kk];", "w[row_x[kk1]] += y[kk]*x[kk1];")  # another casadi's text
    assert contiguous_columns(other) == other


values = st.one_of(
    st.floats(-1e3, 1e3, allow_nan=False, allow_subnormal=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, 5e-324]),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    x=arrays(np.float64, SP_X.nnz(), elements=values),
    y=arrays(np.float64, (5, SP_Y.nnz()), elements=values),
    s0=arrays(np.float64, 21, elements=values),
)
def test_the_same_bits_as_casadis_product(loops, x, y, s0):
    rewritten, as_is = loops
    a, b = rewritten.run(s0, y, x), as_is.run(s0, y, x)
    assert a[2] == b[2]
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()


@pytest.mark.xdist_group("mpc")
def test_the_shipped_nonlinear_mpc_flies_the_same_bits():
    """depth_heading_nmpc's compiled loop (its condensed Hessian is the product the rewrite speeds up) against one with
    the DAQP rewrite alone: only the product differs."""
    assert_same_flight(ROOT / "designs" / "depth_heading_nmpc.toml", (keep_setup,), duration=20.0)
