"""Closed-loop cost per plant step for linear autopilots, against the open-loop RK4 cost.

Run: python benchmarks/bench_closed_loop.py
Target: a linear autopilot's closed loop within 2x the open-loop cost per step.
"""

from pathlib import Path

import numpy as np
from _timing import best_of

import remus_control as rc
from remus_control.closedloop import Reference, simulate_closed_loop
from remus_control.designs import load_design

ROOT = Path(__file__).resolve().parents[1]


def main():
    v = rc.load_vehicle()
    T, dt = 60.0, 0.01
    n = int(T / dt)
    t = np.arange(n + 1) * dt
    for name in ("depth_pid", "depth_lqr", "heading_pid", "depth_heading_lqr"):
        d = load_design(ROOT / f"designs/{name}.toml")
        ap = d.build()
        x0 = ap.trim.x
        ref = Reference(x0[8] + 5.0, 0.5)
        simulate_closed_loop(v, ap, x0, T, ref)  # compile / load
        closed = best_of(lambda ap=ap, x0=x0, ref=ref: simulate_closed_loop(v, ap, x0, T, ref)) / n * 1e6
        u = np.tile(ap.trim.u, (n + 1, 1))
        rc.simulate(v, x0, t, u)
        open_ = best_of(lambda x0=x0, u=u: rc.simulate(v, x0, t, u)) / n * 1e6
        print(
            f"{name:18s} closed loop {closed:6.2f} us/step, open loop {open_:6.2f} us/step, ratio {closed / open_:.2f}"
            f"  ({n} steps of {dt} s, autopilot at {d.sample_time} s)"
        )
    print("target: closed / open <= 2")


if __name__ == "__main__":
    main()
