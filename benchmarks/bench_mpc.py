"""Linear MPC cost per sample: inside the compiled closed loop against stepped from Python, in one run.

Run: python benchmarks/bench_mpc.py [--horizon 30] [--repeat 5]

For each shipped linear-MPC design and QP solver the design may name, the design's
manoeuvre is flown (a) with the MPC step inside the compiled closed loop (DAQP: casadi
generates the step with its QP call and the loop links casadi's own DAQP), and (b) with
the same step called from Python once per sample (what every MPC loop paid before;
qpOASES has no C generation, so it always runs this way). The trajectories of (a) and
(b) are compared (they agree to rounding). Also printed: the autopilot's step called
from Python on the recorded measurements (median / p95 / p99: the QP solve plus the
Kalman filter and a few expressions). For DAQP, the compiled loop alone is also run on the
manoeuvre's inputs with each QP's DAQP set-up kept between solves (as shipped,
``remus_control.qp_setup``) and set up afresh every solve (casadi's C as it is), in turn, and
the two loops' states compared bit for bit. Figures for this machine, not a test.
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from _timing import replay_in_turn, round_ratio

from remus_control.closedloop import SteppedFromPython, loop_step, prepare
from remus_control.codegen import Loop
from remus_control.designs import load_design
from remus_control.manoeuvre import run_manoeuvre
from remus_control.sparse_products import contiguous_columns

ROOT = Path(__file__).resolve().parents[1]


def best(fn, repeat):
    out, t = None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t.append(time.perf_counter() - t0)
    return out, min(t)


def kept_setup_ratio(loop: Loop, autopilot, d, repeat: int) -> str:
    """The compiled loop alone on one manoeuvre's inputs: DAQP's set-up kept against made every solve, in turn."""
    with loop.recorded() as seen:
        run_manoeuvre(d, autopilot=autopilot)
    times, same = replay_in_turn({"kept": loop, "afresh": Loop(loop.body, rewrites=(contiguous_columns,))}, seen, 2 * repeat + 1)
    kept, fresh = (statistics.median(times[k]) for k in ("kept", "afresh"))
    return (
        f"; the compiled loop alone {kept * 1e3:.1f} ms CPU with the QP set-up kept, {fresh * 1e3:.1f} ms set up every "
        f"solve (medians; {round_ratio(times, 'afresh', 'kept')}), states the same bits: {same}"
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizon", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    for name in ("depth_mpc", "heading_mpc", "depth_heading_mpc"):
        for solver in ("daqp", "qpoases"):
            d = load_design(ROOT / f"designs/{name}.toml")
            d = d.with_params({f"{lp}.{k}": v for lp in d.loops for k, v in (("solver", solver), ("horizon", args.horizon))})
            autopilot = d.build_flown()
            prepare(autopilot)  # compile (or load) outside the timing
            python = SteppedFromPython(autopilot)
            r_py, t_py = best(lambda: run_manoeuvre(d, autopilot=python), args.repeat)  # noqa: B023
            samples = len(python.y) // args.repeat
            plant_steps = len(r_py.trajectory.t) - 1
            y, ref = python.y[:samples], python.ref[:samples]
            autopilot.reset()
            step_t = []
            for yk, rk in zip(y, ref):
                t0 = time.perf_counter()
                autopilot.step(yk, rk)
                step_t.append(time.perf_counter() - t0)
            st = np.array(step_t[1:]) * 1e3
            line = (
                f"{name:18s} {solver:8s} N={args.horizon}: step from Python median {np.median(st):.3f} ms, "
                f"p95 {np.percentile(st, 95):.3f}, p99 {np.percentile(st, 99):.3f}; closed loop stepped from Python "
                f"{t_py / samples * 1e3:.3f} ms per sample all-in ({t_py / plant_steps * 1e6:.1f} us per plant step)"
            )
            if loop_step(autopilot) is not None:
                r_c, t_c = best(lambda: run_manoeuvre(d, autopilot=autopilot), args.repeat)  # noqa: B023
                diff = float(np.nanmax(np.abs(r_c.trajectory.x - r_py.trajectory.x)))
                line += (
                    f"; compiled {t_c / samples * 1e3:.3f} ms per sample all-in ({t_c / plant_steps * 1e6:.1f} us per "
                    f"plant step), {t_py / t_c:.1f}x; largest state difference {diff:.2g}"
                )
                line += kept_setup_ratio(prepare(autopilot), autopilot, d, args.repeat)
            else:
                line += "; not compiled (casadi has no C generation for this solver)"
            print(line, flush=True)
    print(f"{samples} samples, {plant_steps} plant steps per run; best of {args.repeat} runs")


if __name__ == "__main__":
    main()
