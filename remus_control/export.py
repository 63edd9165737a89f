"""Autopilots as embeddable C99: the step that was verified, as code a vehicle can run.

:func:`export_design` writes, for a design's autopilot *as it flies* (companion,
Kalman filter, gain schedule and saturations included), three files into a folder:

``<name>.h``
    Plain structs for the measured signals (one named field per signal the autopilot
    reads, SI units, the sensor that provides it), the references and the fin
    commands; the autopilot's state (fixed size: controller state, the last command
    and casadi's work arrays); ``init``/``reset``/``step``.
``<name>.c``
    casadi's C code generation of the autopilot step (the very casadi Function that
    runs inside the compiled closed loop of every verification), its gain table (every
    entry named: schedule grid, member gains, filter matrices, trim, limits) and the
    initial controller state, written with round-trip precision; no allocation, no
    dependency beyond ``libm``.
``README.md``
    How to call it, what each signal is, the limits the design was verified under and
    the SHA-256 of the design file (the one its report shows).

:func:`remus_control.export_check.check_export` proves the export is the verified autopilot.

A linear MPC's step calls DAQP (its QP): the export then carries DAQP's C sources,
inlined into ``<name>.c`` on a fixed static arena (:mod:`remus_control.export_qp`), and
``DAQP-LICENSE.txt`` (MIT). A method whose step is not a casadi Function (the nonlinear
MPC: an SQP iteration per sample from Python), or calls a solver casadi cannot generate
C for (qpOASES), cannot be exported; the error says so.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from .autopilots.base import symbol_kind
from .codegen import generates_c
from .designs import Design
from .errors import ExportError
from .export_qp import arena_cells, daqp_c, daqp_licence, qp_sizes
from .export_text import COMMANDS, REFERENCES, SIGNALS, readme, sensor_of
from .fileio import OutputFolder
from .loops import REFERENCE_NAMES
from .model import STATE_INDEX, STATE_NAMES
from .version import __version__

__all__ = ["Export", "export_design", "c_identifier", "gain_labels", "SIGNALS", "REFERENCES", "COMMANDS"]


def c_identifier(name: str) -> str:
    """A C identifier prefix from a design name (lower case, ``[a-z0-9_]``, not starting with a digit)."""
    ident = re.sub(r"[^0-9a-zA-Z_]", "_", name).lower().strip("_") or "autopilot"
    return f"ap_{ident}" if ident[0].isdigit() else ident[:48]


def _leaf_labels(layout) -> list[str]:
    out = []
    for name in layout.names:
        s = layout.slice(name)
        n = s.stop - s.start
        out += [name] if n == 1 else [f"{name}[{k}]" for k in range(n)]
    return out


def gain_labels(ap) -> list[str]:
    """A name for every entry of an autopilot's gain vector (``schedule.speed[0]``, ``u_1.50.inner.depth.kp``, ...)."""
    if hasattr(ap, "members"):  # scheduled: the speed grid, then each member's gains
        head = [f"schedule.speed_m_s[{i}]" for i in range(len(ap.speeds))]
        if getattr(ap, "varying_index", None) is not None:  # interpolated: the entries all share once, then the rest
            labels = gain_labels(ap.members[0])
            shared = [f"every_speed.{labels[k]}" for k in ap.shared_index]
            return head + shared + [f"at_{s:.2f}_m_s.{labels[k]}" for s in ap.speeds for k in ap.varying_index]
        return head + [f"at_{s:.2f}_m_s.{lab}" for s, m in zip(ap.speeds, ap.members) for lab in gain_labels(m)]
    if hasattr(ap, "filter_layout") and ap.casadi_step is not None:  # Kalman filter in front
        inner, leaves = [f"inner.{lab}" for lab in gain_labels(ap.inner)], _leaf_labels(ap.filter_layout)
        if getattr(ap, "filter_speeds", ()):  # the filter at every speed, then the speeds: read at the measured one
            table = [f"filter.at_{s:.2f}_m_s.{lab}" for s in ap.filter_speeds for lab in leaves]
            return inner + table + [f"filter.speed_m_s[{i}]" for i in range(len(ap.filter_speeds))]
        return inner + [f"filter.{lab}" for lab in leaves]
    if hasattr(ap, "shaper_gains") and ap.casadi_step is not None:  # depth (or heading) reference model in front
        from .autopilots.shaper import SHAPER_LAYOUT

        prefix = "reference" if ap.loop == "depth" else f"reference_{ap.loop}"
        return [f"inner.{lab}" for lab in gain_labels(ap.inner)] + [f"{prefix}.{lab}" for lab in SHAPER_LAYOUT.names]
    if hasattr(ap, "depth") and hasattr(ap, "heading"):
        return [f"depth.{lab}" for lab in gain_labels(ap.depth)] + [f"heading.{lab}" for lab in gain_labels(ap.heading)]
    labels = _leaf_labels(ap.gain_layout)
    return labels if len(labels) == len(ap.gains) else [f"gains[{k}]" for k in range(len(ap.gains))]


@dataclass
class Export:
    """What :func:`export_design` wrote."""

    design: Design
    folder: Path
    c_name: str
    files: dict
    signals: tuple
    n_state: int
    sizes: dict
    autopilot: object = field(repr=False, default=None)
    #: (variables, constraints) of each DAQP QP the step solves (linear MPC; empty otherwise)
    qps: tuple = ()


def _core(ap, c_name: str) -> ca.Function:
    step = ap.casadi_step
    if step is None:
        raise ExportError(
            f"method {ap.method!r} has no casadi step to generate C from: with qp_solver osqp or qrqp the nonlinear "
            "MPC's sparse iteration runs from Python (and OSQP's generated code needs OSQP's library); set "
            'qp_solver = "daqp" (the condensed iteration) to export it',
            where="depth.qp_solver",
        )
    if not generates_c(step):
        raise ExportError(
            'the autopilot calls a QP solver casadi cannot generate C for (qpOASES); set solver = "daqp" to export',
            where="solver",
        )
    kind = symbol_kind(step)
    xc, y = kind.sym("xc", ap.n_state), kind.sym("y", len(STATE_NAMES))
    ref, g = kind.sym("ref", len(REFERENCE_NAMES)), kind.sym("gains", len(ap.gains))
    xn, cmd = step(xc, y, ref, g)
    return ca.Function(f"{c_name}_core", [xc, y, ref, g], [xn, cmd], ["xc", "y", "ref", "gains"], ["xc_next", "cmd"])


def _used_signals(core: ca.Function) -> tuple:
    """The measured states the step reads: the columns of ``y`` its outputs' Jacobian sparsity touches."""
    cols = set()
    for out in range(core.n_out()):
        cols.update(core.jac_sparsity(out, 1).get_col())
    return tuple(s for s in STATE_NAMES if STATE_INDEX[s] in cols)


def _num(v: float) -> str:
    """A double literal that reads back to the same bits."""
    r = repr(float(v))
    return r if any(c in r for c in ".eEn") else r + ".0"


def _header(design: Design, c: str, signals, n_state: int, sizes: dict, qps: list) -> str:
    C = c.upper()
    field_lines = "\n".join(f"    double {s};  /* {SIGNALS[s][0]}: {SIGNALS[s][1]} ({sensor_of(design, s)}) */" for s in signals)
    ref_lines = "\n".join(f"    double {k};  /* {u}: {what} */" for k, (u, what) in REFERENCES.items())
    cmd_lines = "\n".join(f"    double {k};  /* {u}: {what} */" for k, (u, what) in COMMANDS.items())
    return f"""/* {c}.h: the {design.name!s} autopilot as C99, generated by remus-control {__version__}.
 * Design file SHA-256 {design.digest}. Do not edit: export the design again.
 * Call {c}_step once every {C}_SAMPLE_TIME_S seconds. No allocation; depends on libm only. */
#ifndef {C}_H
#define {C}_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {{
#endif

#define {C}_SAMPLE_TIME_S {_num(design.sample_time)}
#define {C}_FIN_LIMIT_RAD {_num(design.actuator["fin_limit_deg"] * math.pi / 180)}
#define {C}_N_STATE {n_state}

/* The latest value of every signal the autopilot reads (hold a value between sensor updates). */
typedef struct {{
{field_lines}
}} {c}_measured;

typedef struct {{
{ref_lines}
}} {c}_reference;

typedef struct {{
{cmd_lines}
}} {c}_command;

/* Everything the autopilot keeps between samples: fixed size, owned by the caller. */
typedef struct {{
    double xc[{max(n_state, 1)}];  /* controller state (integrators, filter, estimator) */
    double last[2];  /* last command given, rad */
    long long int iw[{max(sizes["iw"], 1)}];  /* work (casadi) */
    double w[{max(sizes["w"], 1)}];  /* work (casadi) */
}} {c}_state;

/* Initialise a state (work arrays cleared, controller at its initial state). */
void {c}_init({c}_state *s);
/* Back to the initial controller state (integrators, filter estimate, last command = trim fins). */
void {c}_reset({c}_state *s);
/* One sample: measurements and references in, fin commands out. Returns 0; returns 1, holds the
 * last command and leaves the state untouched if any input is not finite; returns 2, likewise,
 * if a solver inside the step fails (a linear MPC's QP). */
int {c}_step({c}_state *s, const {c}_measured *m, const {c}_reference *ref, {c}_command *cmd);
{_solver_declaration(c, qps)}
#ifdef __cplusplus
}}
#endif

#endif /* {C}_H */
"""


def _solver_declaration(c: str, qps: list) -> str:
    if not qps:
        return ""
    return f"""
/* The QP solver's scratch memory (DAQP, {len(qps)} QP(s) per sample): a static arena, not the heap.
 * Bytes used at most so far, the arena's size, and in use now (0 between samples). Not reentrant:
 * step one autopilot of this export at a time. */
void {c}_solver_memory(size_t *peak_bytes, size_t *capacity_bytes, size_t *in_use_bytes);
"""


def _source(design: Design, ap, core: ca.Function, c: str, signals, sizes: dict, qps: list) -> str:
    gen = ca.CodeGenerator(
        f"{c}.c", {"with_header": False, "prefix": f"{c}_", "casadi_real": "double", "casadi_int": "long long int"}
    )
    gen.add(core)
    casadi_code = gen.dump()
    if qps:  # the step calls DAQP: its sources, inlined where casadi includes its header
        include = "#include <daqp/api.h>"
        if include not in casadi_code:
            raise ExportError("casadi's generated MPC step does not include DAQP's header as expected", where="method")
        cells = max(arena_cells(n, na) for n, na in qps)
        casadi_code = casadi_code.replace(include, daqp_c(c, cells), 1)
    labels = gain_labels(ap)
    if len(labels) != len(ap.gains):  # every number is written, and named: a label short would have dropped numbers
        raise AssertionError(f"{len(labels)} gain labels for {len(ap.gains)} gains")
    gains = "\n".join(f"    {_num(v)},  /* {k}: {lab} */" for k, (v, lab) in enumerate(zip(ap.gains, labels)))
    xc0 = ", ".join(_num(v) for v in ap.xc0) or "0.0"
    trim = ap.trim_command()
    inputs = [f"m->{s}" for s in signals] + ["ref->z_ref", "ref->psi_ref"]
    finite = " && ".join(f"isfinite({v})" for v in inputs) or "1"
    y_fill = "\n".join(f"    y[{STATE_INDEX[s]}] = m->{s};" for s in signals)
    n = ap.n_state
    loops = "/".join(ap.loops)
    return f"""/* {c}.c: the {design.name} autopilot ({ap.method}, loops {loops}), generated by remus-control {__version__}.
 * Design file SHA-256 {design.digest}. Do not edit: export the design again.
 * The step below is casadi's code generation of the autopilot step that the verification flew. */
#include <stddef.h>
#include <math.h>
#include "{c}.h"

/* ---- casadi code generation of {c}_core: (xc, y[12], ref[2], gains) -> (xc_next, cmd[2]) ---- */
{casadi_code}
/* ---- the design's numbers ---- */
static const double {c}_gains[{max(len(ap.gains), 1)}] = {{
{gains if len(ap.gains) else "    0.0,"}
}};
static const double {c}_xc0[{max(n, 1)}] = {{{xc0}}};
static const double {c}_trim_fins[2] = {{{_num(trim[0])}, {_num(trim[1])}}};  /* delta_s, delta_r at the design trim, rad */

/* ---- the API ---- */
void {c}_reset({c}_state *s) {{
    int i;
    for (i = 0; i < {n}; ++i) s->xc[i] = {c}_xc0[i];
    s->last[0] = {c}_trim_fins[0];
    s->last[1] = {c}_trim_fins[1];
}}

void {c}_init({c}_state *s) {{
    int i;
    for (i = 0; i < {max(sizes["iw"], 1)}; ++i) s->iw[i] = 0;
    for (i = 0; i < {max(sizes["w"], 1)}; ++i) s->w[i] = 0.0;
    for (i = 0; i < {max(n, 1)}; ++i) s->xc[i] = 0.0;
    {c}_reset(s);
}}

int {c}_step({c}_state *s, const {c}_measured *m, const {c}_reference *ref, {c}_command *cmd) {{
    double y[{len(STATE_NAMES)}] = {{0.0}};
    double r[2];
    double xn[{max(n, 1)}];
    double u[2];
    const double *arg[{max(sizes["arg"], 4)}];
    double *res[{max(sizes["res"], 2)}];
    int i;
    if (!({finite})) {{
        cmd->delta_s = s->last[0];
        cmd->delta_r = s->last[1];
        return 1;
    }}
{y_fill}
    r[0] = ref->z_ref;
    r[1] = ref->psi_ref;
    arg[0] = s->xc;
    arg[1] = y;
    arg[2] = r;
    arg[3] = {c}_gains;
    res[0] = xn;
    res[1] = u;
    if ({c}_core(arg, res, s->iw, s->w, 0) != 0) {{  /* a solver inside the step failed (MPC: the QP) */
        cmd->delta_s = s->last[0];
        cmd->delta_r = s->last[1];
        return 2;
    }}
    for (i = 0; i < {n}; ++i) s->xc[i] = xn[i];
    s->last[0] = u[0];
    s->last[1] = u[1];
    cmd->delta_s = u[0];
    cmd->delta_r = u[1];
    return 0;
}}
"""


def export_design(design: Design, out, *, autopilot=None) -> Export:
    """Write the C99 export of a design's autopilot (as flown) into ``out/<name>/``.

    Parameters
    ----------
    design : Design
    out : str or Path or OutputFolder
        The output folder; the export goes into a sub-folder named after the design,
        which this package owns (it replaces only what it wrote).
    autopilot : Autopilot, optional
        Default ``design.build_flown()``.

    Raises
    ------
    ExportError
        The method has no casadi step (the nonlinear MPC), or its step calls a solver
        casadi cannot generate C for (qpOASES).
    """
    folder = out if isinstance(out, OutputFolder) else OutputFolder(out)
    folder.check(design.name)  # refuse a folder that is not ours before the work
    ap = autopilot if autopilot is not None else design.build_flown()
    c = c_identifier(design.name)
    try:
        core = _core(ap, c)
    except ExportError as exc:
        raise ExportError(exc.why, where=f"{design.path}: key '{exc.where}'") from None
    sizes = {"arg": core.sz_arg(), "res": core.sz_res(), "iw": core.sz_iw(), "w": core.sz_w()}
    signals = _used_signals(core)
    qps = qp_sizes(core)
    texts = {
        f"{c}.h": _header(design, c, signals, ap.n_state, sizes, qps),
        f"{c}.c": _source(design, ap, core, c, signals, sizes, qps),
        "README.md": readme(design, ap, core, c, signals, ap.n_state, sizes),
    }
    if qps:
        texts["DAQP-LICENSE.txt"] = daqp_licence()
    sub = folder.subfolder(design.name, "export")
    sub.check(*texts)
    files = {name: sub.write(name, text) for name, text in texts.items()}
    return Export(design, sub.path, c, files, signals, ap.n_state, sizes, ap, tuple(qps))
