"""What one step of an exported C autopilot costs, in a bare C loop (no Python): PID, LQR, linear and nonlinear MPC exports.

Run: python benchmarks/bench_export.py [--passes 20] [--designs a,b,...]

Exports each design, compiles its C with a small driver (``-O2``), steps it on a recorded
sensor sequence of the design's manoeuvre (the Python autopilot's own measurements: one
pass flies the whole manoeuvre from ``init``) and prints microseconds per step (mean over
the best pass). Figures for this
machine, not a test.
"""

import argparse
import subprocess
import tempfile
from pathlib import Path

from remus_control.closedloop import SteppedFromPython
from remus_control.codegen import compiler_available
from remus_control.designs import load_design
from remus_control.export import export_design
from remus_control.manoeuvre import run_manoeuvre
from remus_control.model import STATE_INDEX

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = "depth_heading_pid,depth_heading_lqr,depth_mpc,depth_heading_mpc,depth_heading_nmpc"

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "{c}.h"
static const double Y[{n}][{k}] = {{ {rows} }};
static const double R[{n}][2] = {{ {refs} }};
int main(void) {{
    static {c}_state s;
    {c}_measured m;
    {c}_reference r;
    {c}_command u;
    double best = 1e30, sink = 0.0;
    int pass, i, bad = 0;
    for (pass = 0; pass < {passes}; ++pass) {{
        struct timespec t0, t1;
        double dt;
        {c}_init(&s);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (i = 0; i < {steps}; ++i) {{
            const double *y = Y[i];
{fill}
            r.z_ref = R[i][0];
            r.psi_ref = R[i][1];
            bad += {c}_step(&s, &m, &r, &u);
            sink += u.delta_s + u.delta_r;
        }}
        clock_gettime(CLOCK_MONOTONIC, &t1);
        dt = (t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec);
        if (dt < best) best = dt;
    }}
    printf("%.1f %d %g\n", best / {steps}, bad, sink);
    return 0;
}}
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--passes", type=int, default=20)
    ap.add_argument("--designs", default=DESIGNS)
    args = ap.parse_args()
    cc = compiler_available()
    if cc is None:
        raise SystemExit("no C compiler")
    for name in args.designs.split(","):
        d = load_design(ROOT / f"designs/{name}.toml")
        with tempfile.TemporaryDirectory() as tmp:
            e = export_design(d, tmp)
            rec = SteppedFromPython(e.autopilot)
            run_manoeuvre(d, autopilot=rec)
            sig = e.signals
            rows = ",\n".join("{" + ", ".join(repr(float(y[STATE_INDEX[s]])) for s in sig) + "}" for y in rec.y)
            refs = ",\n".join("{" + ", ".join(repr(float(v)) for v in r) + "}" for r in rec.ref)
            fill = "\n".join(f"            m.{s} = y[{k}];" for k, s in enumerate(sig))
            c = e.c_name
            drv = Path(tmp) / "bench_main.c"
            drv.write_text(
                DRIVER.format(
                    c=c, n=len(rec.y), k=len(sig), rows=rows, refs=refs, fill=fill, steps=len(rec.y), passes=args.passes
                )
            )
            exe = Path(tmp) / "bench"
            subprocess.run(
                [cc, "-std=c99", "-O2", f"-I{e.folder}", str(drv), str(e.folder / f"{c}.c"), "-o", str(exe), "-lm"],
                check=True,
                capture_output=True,
            )
            ns, bad, _ = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
            qps = f", {len(e.qps)} QP(s) of {e.qps[0][0]} variables / {e.qps[0][1]} constraints" if e.qps else ""
            print(
                f"{name:18s} {float(ns) / 1e3:8.2f} us per step in C ({len(sig)} signals, {e.n_state} states{qps}; "
                f"{bad} steps returned non-zero)",
                flush=True,
            )


if __name__ == "__main__":
    main()
