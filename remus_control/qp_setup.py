"""DAQP's set-up of a QP kept from one solve to the next while its Hessian and constraint matrix stay the same.

casadi's DAQP plugin sets every QP up from scratch (``setup_daqp``): it densifies the
Hessian ``H`` and the constraint matrix ``A``, factors ``H`` (``update_Rinv``), forms and
normalises ``M = A R^-1`` (``update_M``, ``normalize_M``), then the linear term and the
bounds, solves, and frees it all. A linear MPC's ``H`` and ``A`` are constants of its
step, so in a compiled closed loop that work was the same every sample: about three
quarters of the loop's time for ``depth_heading_mpc`` (``perf``: ``update_M`` alone 21 %
of the process).

:func:`keep_setup` rewrites casadi's generated C so that each QP's DAQP workspace is kept
after a solve, with a copy of the ``H``, ``A`` and constraint senses it was set up for and
the Cholesky factor before ``normalize_Rinv`` scaled it. A later solve whose
``H``, ``A`` and senses are the same bytes redoes only what depends on the sample: the
workspace reset, the senses (with the zero rows ``normalize_M`` marked immutable), the
linear term ``v`` from the unscaled factor, and the bounds and the sense checks
(``update_ldp(UPDATE_d)``), in the order ``setup_daqp`` does them and with DAQP's own
functions. So the solver starts from the same numbers and the solution is the same bits
(``tests/test_qp_setup.py``). A solve with other matrices is set up afresh and kept for
them; a QP whose matrices change at two solves running (the nonlinear MPC's, one per
linearisation) is set up from scratch every solve from then on, as casadi does.

The rewrite relies on DAQP 0.5.1's internals (the sources in ``vendor/daqp``, whose
headers casadi ships). It is applied only when casadi's DAQP headers are those bytes and
casadi's generated C has the expected lines; otherwise the source is left as casadi wrote it.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

__all__ = ["keep_setup", "verified_daqp"]

_VENDOR = Path(__file__).parent / "vendor" / "daqp"

#: The DAQP headers whose declarations and structures the kept set-up uses.
_HEADERS = ("api.h", "utils.h", "types.h", "constants.h", "daqp.h", "auxiliary.h")

_FIELDS = """  int bnb_itercount;
  /* remus_control (qp_setup.py): the set-up kept from the last solve */
  int remus_state, remus_misses, remus_n, remus_m, remus_ms;
  c_float *remus_H, *remus_A, *remus_Rinv;
  int *remus_sense, *remus_zero;
};
"""

_HELPERS = r"""
/* remus_control (qp_setup.py): DAQP's set-up kept while H, A and the senses are the same bytes */
#include <stdlib.h>
#include <string.h>
#include <daqp/utils.h>
#include <daqp/auxiliary.h>
#define REMUS_FRESH 0
#define REMUS_KEPT 1
#define REMUS_OFF 2

static void remus_daqp_release(struct casadi_daqp_data* d) {
  DAQPSettings* s = d->work.settings;
  if (d->remus_state == REMUS_KEPT) {
    d->work.settings = 0; /* casadi's, not the workspace's: not freed */
    free_daqp_workspace(&d->work);
    free_daqp_ldp(&d->work);
    d->work.settings = s;
  }
  free(d->remus_H); free(d->remus_A); free(d->remus_Rinv); free(d->remus_sense); free(d->remus_zero);
  d->remus_H = d->remus_A = d->remus_Rinv = 0;
  d->remus_sense = d->remus_zero = 0;
}

/* after a successful setup_daqp: copy what it was set up for, and the factor before normalize_Rinv */
static int remus_daqp_keep(struct casadi_daqp_data* d) {
  DAQPWorkspace* w = &d->work;
  const DAQPProblem* q = &d->daqp;
  int n = q->n, m = q->m, ms = q->ms, i, j, flag;
  size_t nh = (size_t)n * n, na = (size_t)n * (m - ms), nr = (size_t)(n + 1) * n / 2;
  c_float* scaled = w->Rinv;
  if (w->Rinv == 0 || w->RinvD != 0 || w->v == 0 || w->bnb != 0 || w->settings->eps_prox != 0) return 0;
  d->remus_H = malloc(sizeof(c_float) * (nh ? nh : 1));
  d->remus_A = malloc(sizeof(c_float) * (na ? na : 1));
  d->remus_Rinv = malloc(sizeof(c_float) * (nr ? nr : 1));
  d->remus_sense = malloc(sizeof(int) * (m ? m : 1));
  d->remus_zero = malloc(sizeof(int) * (m ? m : 1));
  if (!d->remus_H || !d->remus_A || !d->remus_Rinv || !d->remus_sense || !d->remus_zero) {
    remus_daqp_release(d);
    return 0;
  }
  memcpy(d->remus_H, q->H, sizeof(c_float) * nh);
  memcpy(d->remus_A, q->A, sizeof(c_float) * na);
  memcpy(d->remus_sense, q->sense, sizeof(int) * m);
  d->remus_n = n; d->remus_m = m; d->remus_ms = ms;
  w->Rinv = d->remus_Rinv; /* the same Cholesky of the same H, into the copy */
  flag = update_Rinv(w);
  w->Rinv = scaled;
  if (flag < 0 || w->RinvD != 0) {
    remus_daqp_release(d);
    return 0;
  }
  for (i = 0; i < m; i++) d->remus_zero[i] = 0;
  for (i = ms; i < m; i++) { /* normalize_M's test: a row it left unscaled and marked immutable */
    c_float s = 0;
    for (j = 0; j < n; j++) s += w->M[(size_t)(i - ms) * n + j] * w->M[(size_t)(i - ms) * n + j];
    d->remus_zero[i] = s < w->settings->zero_tol;
  }
  return 1;
}

static int remus_daqp_same(const struct casadi_daqp_data* d) {
  const DAQPProblem* q = &d->daqp;
  if (q->n != d->remus_n || q->m != d->remus_m || q->ms != d->remus_ms) return 0;
  return !memcmp(q->H, d->remus_H, sizeof(c_float) * q->n * q->n)
      && !memcmp(q->A, d->remus_A, sizeof(c_float) * q->n * (q->m - q->ms))
      && !memcmp(q->sense, d->remus_sense, sizeof(int) * q->m);
}

/* what setup_daqp does that depends on the sample, in its order, with DAQP's own functions */
static int remus_daqp_reuse(struct casadi_daqp_data* d) {
  DAQPWorkspace* w = &d->work;
  DAQPProblem* q = &d->daqp;
  c_float* scaled = w->Rinv;
  int i, flag;
  w->qp = q;
  reset_daqp_workspace(w);
  for (i = 0; i < q->m; i++) w->sense[i] = d->remus_zero[i] ? IMMUTABLE : q->sense[i];
  w->Rinv = d->remus_Rinv;
  update_v(q->f, w, UPDATE_Rinv); /* as in set-up: v from the factor before normalize_Rinv */
  w->Rinv = scaled;
  flag = update_ldp(UPDATE_d, w); /* the sense checks and d, with the scaled factor and M */
  if (flag < 0) return flag;
  flag = activate_constraints(w);
  return flag < 0 ? flag : 1;
}

static int remus_daqp_setup(struct casadi_daqp_data* d) {
  int flag;
  if (d->remus_state == REMUS_KEPT) {
    if (remus_daqp_same(d)) {
      d->remus_misses = 0;
      return remus_daqp_reuse(d);
    }
    remus_daqp_release(d); /* other matrices: set up afresh and kept for them; changed twice running, */
    d->remus_state = ++d->remus_misses >= 2 ? REMUS_OFF : REMUS_FRESH; /* never kept again (casadi's way) */
  }
  flag = setup_daqp(&d->daqp, &d->work, &(d->res.setup_time));
  if (flag >= 0 && d->remus_state == REMUS_FRESH && remus_daqp_keep(d)) d->remus_state = REMUS_KEPT;
  return flag;
}

"""

#: (casadi's text, what replaces it): each must occur exactly once in the generated source.
_EDITS = (
    ("  int bnb_itercount;\n};\n", _FIELDS),
    (
        "int casadi_daqp_init_mem(struct casadi_daqp_data* d) {\n",
        _HELPERS + "int casadi_daqp_init_mem(struct casadi_daqp_data* d) {\n",
    ),
    (
        "void casadi_daqp_free_mem(struct casadi_daqp_data* d) {\n}\n",
        "void casadi_daqp_free_mem(struct casadi_daqp_data* d) {\n  remus_daqp_release(d);\n  d->remus_state = REMUS_FRESH;\n}\n",
    ),
    (
        "  flag = setup_daqp(&d->daqp,&d->work,&(d->res.setup_time));\n",
        "  flag = remus_daqp_setup(d);\n",
    ),
    (
        "  d->work.settings = 0;\n  free_daqp_workspace(&d->work);\n  free_daqp_ldp(&d->work);\n",
        "  d->work.settings = 0;\n  if (d->remus_state != REMUS_KEPT) {\n"
        "    free_daqp_workspace(&d->work);\n    free_daqp_ldp(&d->work);\n  }\n",
    ),
)


@lru_cache(maxsize=1)
def verified_daqp() -> bool:
    """True when casadi's DAQP headers are the bytes of the DAQP whose internals :func:`keep_setup` relies on."""
    import casadi

    include = Path(casadi.__file__).parent / "include" / "daqp"
    try:
        return all((include / h).read_bytes() == (_VENDOR / h).read_bytes() for h in _HEADERS)
    except OSError:
        return False


def keep_setup(source: str) -> str:
    """``source`` (casadi's generated C) with every DAQP QP's set-up kept between solves of the same matrices.

    Returned unchanged when it calls no DAQP, when casadi's DAQP is not the verified one
    (:func:`verified_daqp`), or when any of the lines rewritten is not there exactly once.
    """
    if "casadi_daqp_solve" not in source or not verified_daqp():
        return source
    if any(source.count(old) != 1 for old, _ in _EDITS):
        return source
    for old, new in _EDITS:
        source = source.replace(old, new)
    return source
