"""The QP solver inside an exported linear MPC: DAQP's C sources, inlined, on a fixed static arena.

casadi generates the MPC step with calls into DAQP's C API (``setup_daqp``,
``daqp_solve``, ...). :func:`daqp_c` returns the text that replaces the generated
``#include <daqp/api.h>``: the vendored DAQP 0.5.1 sources (``vendor/daqp``, MIT; the
version casadi bundles) with every ``#include "..."`` resolved once, in order, and its
heap allocation redirected to a static arena. Every QP of a sample sets its workspace
up, solves and frees it again (casadi's interface starts DAQP cold each call), so the
arena is empty after each QP and its size is that of the largest QP's workspace, which
depends on the problem's dimensions only (:func:`arena_cells`, an upper bound the
export check holds against the measured peak).
"""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca

__all__ = ["DAQP_VERSION", "DAQP_DIR", "qp_sizes", "arena_cells", "daqp_c", "daqp_licence"]

DAQP_VERSION = "0.5.1"
DAQP_DIR = Path(__file__).resolve().parent / "vendor" / "daqp"
#: DAQP's translation units, in the order they are inlined
_SOURCES = ("api.c", "auxiliary.c", "bnb.c", "daqp.c", "daqp_prox.c", "factorization.c", "utils.c")
_LOCAL_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')


def qp_sizes(f: ca.Function) -> list[tuple[int, int]]:
    """``(variables, linear constraints)`` of every DAQP QP that ``f`` calls (depth first, as generated)."""
    if f.class_name() == "DaqpInterface":
        return [(int(f.size1_in("h")), int(f.size1_in("a")))]
    out: list[tuple[int, int]] = []
    if f.is_a("MXFunction"):
        seen = set()
        for k in range(f.n_instructions()):
            node = f.instruction_MX(k)
            if node.is_call():
                g = node.which_function()
                if g.name() not in seen:
                    seen.add(g.name())
                    out += qp_sizes(g)
    return out


def arena_cells(n: int, na: int) -> int:
    """Upper bound of DAQP 0.5.1's workspace for ``n`` variables and ``na`` constraints, in 8-byte cells.

    From its allocations (``allocate_daqp_workspace``, ``setup_daqp_ldp``): ``M`` (n x na),
    ``Rinv`` and ``L`` (triangles of n + 1), vectors of n + 1 and of m = n + na, plus one
    cell of rounding per allocation.
    """
    m = n + na
    return n * na + (n + 1) * (n + 2) + 8 * (n + 1) + 8 * m + 32


def _inline(name: str, done: set) -> str:
    """A DAQP file with its local includes inlined (each header once)."""
    out = []
    for line in (DAQP_DIR / name).read_text(encoding="utf-8").splitlines():
        m = _LOCAL_INCLUDE.match(line)
        if m:
            header = m.group(1)
            if header not in done:
                done.add(header)
                out.append(f"/* ---- daqp/{header} ---- */")
                out.append(_inline(header, done))
            continue
        out.append(line)
    return "\n".join(out)


def daqp_licence() -> str:
    """DAQP's MIT licence text (to ship beside the export)."""
    return (DAQP_DIR / "LICENSE").read_text(encoding="utf-8")


def daqp_c(prefix: str, cells: int) -> str:
    """DAQP inlined for an export with C prefix ``prefix`` and an arena of ``cells`` 8-byte cells.

    Defines ``<prefix>_solver_memory`` (peak, capacity and in-use bytes of the arena).
    """
    done: set = set()
    body = "\n".join(f"/* ---- daqp/{src} ---- */\n{_inline(src, done)}" for src in _SOURCES)
    a = f"{prefix}_arena"
    return f"""/* ==== DAQP {DAQP_VERSION}: dual active-set QP solver by Daniel Arnstrom, MIT licence (DAQP-LICENSE.txt
 * beside this file). Its sources follow verbatim, with malloc/free redirected to a fixed static arena of
 * {cells * 8} bytes: every QP of a sample sets its workspace up and frees it, so the arena is empty after
 * each QP; its size bounds the largest QP's workspace (sizes depend on the QP's dimensions only). ==== */
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include <math.h>
typedef union {{ double d; long long i; void *p; }} {a}_cell;
static {a}_cell {a}[{cells}];
static size_t {a}_used = 0, {a}_live = 0, {a}_peak = 0;
static void *{a}_malloc(size_t n) {{
    size_t k = (n + sizeof({a}_cell) - 1) / sizeof({a}_cell);
    void *p;
    if (k == 0) k = 1;
    if ({a}_used + k > {cells}) return NULL;  /* not reached: {cells} cells bound the largest QP (export --check) */
    p = &{a}[{a}_used];
    {a}_used += k;
    {a}_live += 1;
    if ({a}_used > {a}_peak) {a}_peak = {a}_used;
    return p;
}}
static void {a}_free(void *p) {{
    if (p != NULL && {a}_live > 0 && --{a}_live == 0) {a}_used = 0;
}}
void {prefix}_solver_memory(size_t *peak_bytes, size_t *capacity_bytes, size_t *in_use_bytes) {{
    *peak_bytes = {a}_peak * sizeof({a}_cell);
    *capacity_bytes = {cells} * sizeof({a}_cell);
    *in_use_bytes = {a}_used * sizeof({a}_cell);
}}
#define malloc(n) {a}_malloc(n)
#define free(p) {a}_free(p)
{body}
#undef malloc
#undef free
/* ==== end of DAQP ==== */
"""
