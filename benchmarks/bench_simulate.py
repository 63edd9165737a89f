"""Microseconds per RK4 step: compiled trajectory vs a per-step Python loop (same casadi step).

Run: python benchmarks/bench_simulate.py
Prints figures for this machine; not a test (machines are shared and noisy: compare
the ratio within one run).
"""

import importlib
from pathlib import Path

import numpy as np
from _timing import best_of

import remus_control as rc

sim = importlib.import_module("remus_control.simulate")  # the module itself: rk4_step_function, open_loop
ROOT = Path(__file__).resolve().parents[1]


def main():
    sc = rc.load_scenario(ROOT / "designs/scenarios/horizontal_plane.toml")
    v = sc.make_vehicle()
    t, u = sc.times(), sc.inputs(v)
    n = len(t) - 1
    rc.simulate(v, sc.x0, t, u)  # warm up: compile / load the library
    compiled = best_of(lambda: rc.simulate(v, sc.x0, t, u)) / n * 1e6

    step = sim.rk4_step_function()
    p = sim.model_parameters(v)
    vc = np.zeros(3)

    def loop():
        x = sc.x0
        for k in range(n):
            x = step(x, u[k], u[k + 1], p, vc, sc.dt)

    python_loop = best_of(loop, repeat=3) / n * 1e6
    print(f"scenario: {sc.name}, {n} RK4 steps of {sc.dt} s")
    print(f"compiled trajectory (generated C loop): {compiled:8.2f} us/step  (native: {sim.open_loop().is_compiled})")
    print(f"Python loop over the same casadi step:  {python_loop:8.2f} us/step  (ratio {python_loop / compiled:.0f}x)")
    print("target: <= 1.5 us/step compiled")


if __name__ == "__main__":
    main()
