"""Which casadi QP plugins can the linear MPC's export generate as C, and how well and fast do they solve its QPs?

Run: python benchmarks/bench_qp_solvers.py [--design depth_mpc]

For each plugin: whether casadi's C for a step that calls it compiles with no header or
library beyond the C library (self-contained), needs the solver's own library (DAQP: its
sources, which the export inlines), or cannot be generated at all; then the design's QP
(its condensed Hessian and constraints, N = 30) solved at the states of its manoeuvre
(the true states of the flown run as deviations from trim, the depth error limited as the
MPC limits it, the integral at 0, the last fin command): failures, the largest
difference of the first move from DAQP's, and the time per solve called from Python.
Figures for this machine, not a test.
"""

import argparse
import dataclasses
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from remus_control.autopilots.mpc import LinearMPC
from remus_control.codegen import compiler_available
from remus_control.designs import load_design
from remus_control.manoeuvre import run_manoeuvre

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = ("daqp", "qrqp", "ipqp", "osqp", "qpoases")


def generated_c(mpc: LinearMPC) -> str:
    """How casadi's C of the first-move function compiles: self-contained, needs a library, or not at all."""
    cc = compiler_available()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("qp.c", {"with_header": False})
        cg.add(mpc.first_move)
        text = cg.dump()
        if "Code generation not supported" in text:
            return "no C generation"
        src = Path(tmp) / "qp.c"
        src.write_text(text)
        r = subprocess.run([cc, "-std=c99", "-c", str(src), "-o", str(Path(tmp) / "qp.o")], capture_output=True, text=True)
        if r.returncode == 0:
            return "self-contained C"
        include = next((ln for ln in text.splitlines() if ln.startswith("#include <") and "/" in ln), "")
        return f"C needs the solver's library ({include.split('<')[1].rstrip('>')})" if include else "C does not compile"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--design", default="depth_mpc")
    args = ap.parse_args()
    d = load_design(ROOT / f"designs/{args.design}.toml")
    flown = d.build_flown()
    res = run_manoeuvre(d, autopilot=flown)
    law = flown.inner.depth  # Kalman filter -> (MPC depth, companion heading)
    spec, s, trim = law.spec, law.mpc_settings, law.trim.x
    n_sub = int(round(d.sample_time / d.plant_dt))
    x, cmd = res.trajectory.x[::n_sub], res.trajectory.extra["delta_s_cmd"][::n_sub]
    ref = res.trajectory.extra["z_ref"][::n_sub]
    states = []
    for k in range(len(x) - 1):
        e = float(np.clip(x[k, spec.tracked_index] - ref[k], -s.error_max, s.error_max))
        dev = [e if i == spec.tracked_index else x[k, i] - trim[i] for i in spec.state_indices]
        states.append((np.array(dev + [0.0]), float(cmd[k] - law.fin_trim)))
    qp = law.mpc.qp
    base = {}
    print(f"{args.design}: {len(states)} QPs of {qp.H.shape[0]} variables and {qp.Acon.shape[0]} constraints")
    for plugin in PLUGINS:
        settings = dataclasses.replace(s, solver=plugin)
        try:
            mpc = LinearMPC(
                law.mpc.A, law.mpc.B, settings, u_min=qp.lbx[0], u_max=qp.ubx[0], du_max=qp.du_max, soft_index=qp.soft_index
            )
        except RuntimeError as exc:
            print(f"  {plugin:8s} not available: {str(exc).splitlines()[-1]}")
            continue
        fails, times, worst = 0, [], 0.0
        for k, (x0, u_prev) in enumerate(states):
            t0 = time.perf_counter()
            try:
                u0 = float(mpc.first_move(x0, u_prev))
            except RuntimeError:
                fails += 1
                continue
            finally:
                times.append(time.perf_counter() - t0)
            if plugin == "daqp":
                base[k] = u0
            elif k in base:
                worst = max(worst, abs(u0 - base[k]))
        t = np.array(times) * 1e3
        print(
            f"  {plugin:8s} {generated_c(mpc):48s} failed {fails:4d}/{len(states)}, first move vs DAQP <= {worst:.2g} rad, "
            f"median {np.median(t):.3f} ms, p99 {np.percentile(t, 99):.3f} ms",
            flush=True,
        )


if __name__ == "__main__":
    main()
