"""Time of one trim, one linearisation and a 13-speed sweep (figures, not a test).

Run: python benchmarks/bench_trim.py
"""

import time

import numpy as np
from _timing import best_of

import remus_control as rc
from remus_control.linearize import linearize
from remus_control.sweep import sweep
from remus_control.trim import trim


def main():
    v = rc.load_vehicle()
    t0 = time.perf_counter()
    tp = trim(v, 1.5)
    linearize(v, tp)
    first = time.perf_counter() - t0
    t_trim = best_of(lambda: trim(v, 1.5))
    t_lin = best_of(lambda: linearize(v, tp))
    speeds = np.linspace(0.5, 2.0, 13)
    t_sweep = best_of(lambda: sweep(v, speeds), repeat=3)
    print(f"first trim + linearise in a fresh process (builds casadi functions): {first * 1e3:8.1f} ms")
    print(f"trim (1.5 m/s):                                                        {t_trim * 1e3:8.2f} ms")
    print(f"linearise:                                                             {t_lin * 1e3:8.2f} ms")
    print(
        f"trim + linearise:                                                      {(t_trim + t_lin) * 1e3:8.2f} ms"
        "  (target < 50 ms)"
    )
    print(f"13-speed sweep 0.5..2.0 m/s (infeasible speeds solve a bounded NLP):  {t_sweep * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
