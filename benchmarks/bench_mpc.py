"""MPC solve time per sample (median, p95, p99) in the closed loop of the shipped depth MPC design.

Run: python benchmarks/bench_mpc.py [--horizon 30]
Compares the casadi QP plugins the design file may name; the first solve (cold)
is left out. Figures for this machine, not a test.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from remus_control.designs import load_design
from remus_control.manoeuvre import run_manoeuvre

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizon", type=int, default=30)
    args = ap.parse_args()
    for solver in ("qpoases", "daqp"):
        for name in ("depth_mpc", "heading_mpc"):
            d = load_design(ROOT / f"designs/{name}.toml")
            loop = d.loops[0]
            d = d.with_params({f"{loop}.solver": solver, f"{loop}.horizon": args.horizon})
            autopilot = d.build()
            t0 = time.perf_counter()
            r = run_manoeuvre(d, autopilot=autopilot)
            wall = time.perf_counter() - t0
            times = np.array(getattr(autopilot, "inner", autopilot).mpc.solve_times[1:]) * 1e3  # behind its Kalman filter
            n = len(r.trajectory.t) - 1
            print(
                f"{name:12s} {solver:8s} N={args.horizon}: solve median {np.median(times):.3f} ms, "
                f"p95 {np.percentile(times, 95):.3f} ms, p99 {np.percentile(times, 99):.3f} ms, "
                f"max {times.max():.3f} ms over {len(times)} samples; closed loop {wall / n * 1e6:.1f} us per plant step, "
                f"{wall / (len(times) + 1) * 1e3:.3f} ms per sample all-in (solve, Python, {n // (len(times) + 1)} plant steps)"
            )
    print("target: median <= 0.5 ms, p99 <= 2 ms at N = 30")


if __name__ == "__main__":
    main()
