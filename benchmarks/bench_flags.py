"""The compiled loops' flags: :data:`~remus_control.codegen.OPTIMISE` (shipped) against other flags, in one run.

Run: python benchmarks/bench_flags.py [--runs N] [--against="-O3 -fno-semantic-interposition"] [--designs NAME ...]

For the open-loop RK4 (``horizontal_plane.toml``) and the compiled closed loop of each
design's nominal manoeuvre (its longest loop; by default the linear designs, ``--designs``
adds e.g. ``depth_heading_mpc depth_heading_nmpc``), the same loop body is compiled
twice, with the shipped flags and with ``--against`` (default ``-O2`` alone, the flags
before the shipped ones), and the two libraries are run in turn ``N`` times on the same
inputs (CPU time). Prints each library's compile time (casadi's C generation, gcc and
loading; a cold compile each: the script compiles into a temporary cache of its own, and the
two variants carry a define of this run so that neither is found compiled), the minimum and median per plant step, the
ratio of medians, and whether the two give the same states bit for bit. The compile time
is what a fresh machine's first ``report designs/`` pays once per loop before the cache holds it.
"""

import argparse
import os
import shutil
import tempfile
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


def compare(name: str, args: tuple, runs: int, against: tuple[str, ...]) -> None:
    loop, s0, seq, fixed = args
    nonce = f"-DREMUS_BENCH_FLAGS_RUN={os.getpid()}_{time.time_ns()}"  # a define no source reads: a fresh library
    loops, compile_s = {}, {}
    for k, flags in (("against", against), ("shipped", OPTIMISE)):
        t = time.perf_counter()
        loops[k] = Loop(loop.body, optimise=(*flags, nonce))
        compile_s[k] = time.perf_counter() - t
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
    same = np.array_equal(states["against"], states["shipped"])
    print(
        f"  {name:20s} compile {compile_s['against']:5.2f} / {compile_s['shipped']:5.2f} s;"
        f" against {before.min():6.3f} / {np.median(before):6.3f} us,"
        f" shipped {shipped.min():6.3f} / {np.median(shipped):6.3f} us,"
        f" ratio {np.median(shipped) / np.median(before):.3f}, same bits {same}"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=60)
    ap.add_argument(
        "--against", default="-O2", help='flags to compare the shipped ones with, written --against="-O3 ..." (default -O2)'
    )
    ap.add_argument("--designs", nargs="+", default=list(DESIGNS), help="designs/<NAME>.toml whose manoeuvre loop is compiled")
    args = ap.parse_args()
    against = tuple(args.against.split())
    print(
        f"compile time (C generation, gcc, loading; against / shipped), then CPU time per plant step,"
        f" min / median of {args.runs} alternated runs;"
        f" shipped flags {' '.join(OPTIMISE)}, against {' '.join(against)}:"
    )
    # a cache of this run's own, set before anything is compiled (the cache folder is read at the first compile):
    # every library below is a cold compile, and the user's cache is left as it was
    cache = tempfile.mkdtemp(prefix="bench_flags_")
    os.environ["REMUS_CONTROL_CACHE"] = cache
    try:
        sc = rc.load_scenario(ROOT / "designs/scenarios/horizontal_plane.toml")
        v = sc.make_vehicle()
        t, u = sc.times(), sc.inputs(v)
        compare("open loop RK4", longest_loop(lambda: rc.simulate(v, sc.x0, t, u)), args.runs, against)
        for name in args.designs:
            d = load_design(ROOT / f"designs/{name}.toml")
            ap_ = d.build_flown()
            compare(name, longest_loop(lambda d=d, ap_=ap_: run_manoeuvre(d, autopilot=ap_)), args.runs, against)
    finally:
        shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    main()
