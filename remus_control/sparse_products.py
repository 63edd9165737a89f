"""casadi's sparse matrix product, with the updates of a column whose rows are contiguous written without the index.

casadi's generated ``casadi_mtimes`` computes ``z += x y`` column by column: for each entry
``y[k]`` of a column of ``y`` it adds ``x[:, r] y[k]`` into a dense work column, one entry of
``x``'s column at a time through its row index (``w[row_x[kk1]] += x[kk1]*y[kk]``). The
index blocks the compiler from vectorising the update. The nonlinear MPC's condensed
Hessian (a 60 x 312 by 312 x 60 product each sample, about a third of its compiled loop's
time) has columns whose rows are one contiguous run; for such a column the rewritten loop
adds ``x[k0 + i] y[k]`` into ``w[row0 + i]`` for ``i`` in order, the same multiplications
and additions into the same entries in the same order, and gcc vectorises it (entry by
entry: no sum is reordered, and the loops are built without fused multiply-adds). So the
result is the same bits (``tests/test_sparse_products.py``); a column whose rows have gaps
takes casadi's loop as it was.

:func:`contiguous_columns` rewrites casadi's C only when its product has exactly the
expected lines; otherwise the source is left as casadi wrote it.
"""

from __future__ import annotations

__all__ = ["contiguous_columns"]

_CASADI = """        for (kk1=colind_x[rr]; kk1<colind_x[rr+1]; ++kk1) {
          w[row_x[kk1]] += x[kk1]*y[kk];
        }
"""

_CONTIGUOUS = """        casadi_int k0 = colind_x[rr], n1 = colind_x[rr+1] - k0;
        if (n1 > 0 && row_x[k0 + n1 - 1] - row_x[k0] == n1 - 1) {
          /* remus_control (sparse_products.py): rows row_x[k0].. contiguous, the same updates without the index */
          casadi_real* REMUS_RESTRICT wr = w + row_x[k0];
          const casadi_real* REMUS_RESTRICT xr = x + k0;
          casadi_real yk = y[kk];
          for (kk1 = 0; kk1 < n1; ++kk1) wr[kk1] += xr[kk1]*yk;
        } else {
          for (kk1=colind_x[rr]; kk1<colind_x[rr+1]; ++kk1) {
            w[row_x[kk1]] += x[kk1]*y[kk];
          }
        }
"""

_SIGNATURE = "void casadi_mtimes(const casadi_real* x, const casadi_int* sp_x, const casadi_real* y, const casadi_int* sp_y,"

# gcc vectorises this loop at -O2 only with a cost model above -O2's very cheap one; other compilers get plain C
_PRELUDE = """#if defined(__GNUC__) || defined(__clang__)
#define REMUS_RESTRICT __restrict
#else
#define REMUS_RESTRICT
#endif
#if defined(__GNUC__) && !defined(__clang__)
#define REMUS_VECTORISE __attribute__((optimize("tree-vectorize", "vect-cost-model=cheap")))
#else
#define REMUS_VECTORISE
#endif
"""


def contiguous_columns(source: str) -> str:
    """``source`` (casadi's generated C) with its sparse product's contiguous columns updated without the row index.

    Returned unchanged when it has no ``casadi_mtimes`` or not exactly one of the lines rewritten.
    """
    if source.count(_SIGNATURE) != 1 or source.count(_CASADI) != 1:
        return source
    source = source.replace(_CASADI, _CONTIGUOUS)
    return source.replace(_SIGNATURE, _PRELUDE + "REMUS_VECTORISE " + _SIGNATURE)
