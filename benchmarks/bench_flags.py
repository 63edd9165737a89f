"""The compiled loops' flags: :data:`~remus_control.codegen.OPTIMISE` (shipped) against ``-O2`` alone (before), in one run.

Run: python benchmarks/bench_flags.py [--runs N]

For the open-loop RK4 (``horizontal_plane.toml``) and the compiled closed loop of each
linear design's nominal manoeuvre (its longest loop), the same loop body is compiled
twice, with the shipped flags and with ``-O2`` alone, and the two libraries are run in
turn ``N`` times on the same inputs (CPU time). Prints the minimum and median per plant
step, the ratio of medians, and whether the two give the same states bit for bit.
"""

import argparse
import time
from pathlib import Path

import numpy as np

import remus_control as rc
from remus_control.codegen import OPTIMISE, Loop
from remus_control.designs import load_design
from remus_control.manoeuvre import run_manoeuvre

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ("depth_lqr", "heading_pid", "depth_heading_lqr", "depth_heading_hinf")


def longest_loop(run) -> tuple:
    """``(loop, s0, seq, fixed)`` of the longest compiled loop ``run()`` runs."""
    seen = {}
    original = Loop.run

    def record(self, s0, seq, fixed):
        if "args" not in seen or len(seq) > len(seen["args"][2]):
            seen["args"] = (self, np.copy(s0), np.copy(seq), np.copy(fixed))
        return original(self, s0, seq, fixed)

    Loop.run = record
    try:
        run()
    finally:
        Loop.run = original
    return seen["args"]


def compare(name: str, args: tuple, runs: int) -> None:
    loop, s0, seq, fixed = args
    loops = {"-O2 alone": Loop(loop.body, optimise=("-O2",)), "shipped": Loop(loop.body)}
    if not all(lp.is_compiled for lp in loops.values()):
        print(f"  {name}: not compiled (no C compiler?)")
        return
    times, states = {k: [] for k in loops}, {}
    for _ in range(runs):
        for k, lp in loops.items():
            t = time.process_time()
            states[k] = lp.run(s0, seq, fixed)[0]
            times[k].append((time.process_time() - t) / len(seq) * 1e6)
    before, shipped = (np.array(times[k]) for k in loops)
    same = np.array_equal(states["-O2 alone"], states["shipped"])
    print(
        f"  {name:20s} -O2 alone {before.min():5.3f} / {np.median(before):5.3f} us,"
        f" shipped {shipped.min():5.3f} / {np.median(shipped):5.3f} us,"
        f" ratio {np.median(shipped) / np.median(before):.3f}, same bits {same}"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=60)
    runs = ap.parse_args().runs
    print(f"CPU time per plant step, min / median of {runs} alternated runs; shipped flags {' '.join(OPTIMISE)}:")
    sc = rc.load_scenario(ROOT / "designs/scenarios/horizontal_plane.toml")
    v = sc.make_vehicle()
    t, u = sc.times(), sc.inputs(v)
    compare("open loop RK4", longest_loop(lambda: rc.simulate(v, sc.x0, t, u)), runs)
    for name in DESIGNS:
        d = load_design(ROOT / f"designs/{name}.toml")
        ap_ = d.build_flown()
        compare(name, longest_loop(lambda d=d, ap_=ap_: run_manoeuvre(d, autopilot=ap_)), runs)


if __name__ == "__main__":
    main()
