"""Closed-loop cost per plant step for linear autopilots, against the open-loop RK4 cost.

Run: python benchmarks/bench_closed_loop.py [--bodies]
Target: a linear autopilot's closed loop within 2x the open-loop cost per step.

The same figures are then printed by a second process in which glibc's allocator keeps
its own thresholds (``GLIBC_TUNABLES`` set, so :mod:`remus_control.allocator` leaves them
alone): what each run cost before the package asked glibc to keep freed memory.

``--bodies``: the compiled loop of each shipped design's flown autopilot (companion, filter,
schedule) on its nominal manoeuvre, with the controller run only at the samples (the MX body
shipped) against the previous release's SX body that evaluated it at every plant step, in
one run, alternated; and that both give the same states bit for bit.
"""

import sys
import time
from pathlib import Path

import numpy as np
from _timing import best_of

import remus_control as rc
from remus_control import closedloop
from remus_control.closedloop import Reference, simulate_closed_loop
from remus_control.codegen import Loop
from remus_control.designs import load_design

ROOT = Path(__file__).resolve().parents[1]


def bodies(names) -> None:
    """CPU time of one nominal run's compiled loop, controller at samples vs at every plant step."""
    from remus_control.manoeuvre import run_manoeuvre

    print("compiled loop of a 60 s run, min / median CPU time of 30 alternated runs each:")
    for name in names:
        d = load_design(ROOT / f"designs/{name}.toml")
        ap = d.build_flown()
        ctrl = closedloop.loop_step(ap)
        if ctrl is None or not ctrl.is_a("SXFunction"):
            continue  # an MPC's step calls a solver: it always was an MX body
        seen = {}
        original = Loop.run

        def record(self, s0, seq, fixed, _run=original, seen=seen):
            seen["args"] = (s0.copy(), seq.copy(), fixed.copy())
            return _run(self, s0, seq, fixed)

        Loop.run = record
        try:
            run_manoeuvre(d, autopilot=ap)
        finally:
            Loop.run = original
        s0, seq, fixed = seen["args"]
        loops = {
            "at samples": Loop(closedloop.loop_body(ctrl, ap.n_state, len(ap.gains))),
            "every step": Loop(closedloop.loop_body(ctrl, ap.n_state, len(ap.gains), every_step=True)),
        }
        times, states = {k: [] for k in loops}, {}
        for _ in range(30):
            for k, loop in loops.items():
                t = time.process_time()
                states[k] = loop.run(s0, seq, fixed)[0]
                times[k].append(time.process_time() - t)
        a, b = (np.array(times[k]) * 1e3 for k in ("at samples", "every step"))
        same = np.array_equal(states["at samples"], states["every step"])
        print(
            f"  {name:20s} at samples {a.min():6.2f} / {np.median(a):6.2f} ms,"
            f" every step {b.min():6.2f} / {np.median(b):6.2f} ms, ratio {np.median(b) / np.median(a):.2f}, identical {same}"
        )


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
    dive_thrust_cost(ROOT / "designs/depth_heading_lqr.toml")


def dive_thrust_cost(path) -> None:
    """What ``[reference] dive_thrust`` adds to a run: the thrust profile (its reference model run compiled) and its use."""
    from remus_control.propulsion import thrust_profile

    d = load_design(path)
    ap, v = d.build_flown(), d.vehicle()
    tp = rc.trim(v, 1.25, depth=ap.trim.x[8])
    ref, T = (tp.x[8] + 5.0, tp.x[11] + 0.785), 72.0
    t = np.arange(0.0, T, d.plant_dt)

    def once():
        thrust_profile(d, ap, v, tp.x, ref, T, speed=1.25, thrust=tp.thrust)(t)

    once()
    print(f"{d.name} dive thrust per 72 s run at 1.25 m/s: {best_of(once, 30) * 1e3:.3f} ms (profile and its evaluation)")


def glibc_default() -> None:
    """The figures of :func:`main` again in a process that leaves glibc's allocator at its defaults."""
    import os
    import subprocess

    from remus_control.allocator import freed_memory_kept

    if not freed_memory_kept():
        return
    env = dict(os.environ, GLIBC_TUNABLES="glibc.malloc.check=0")
    out = subprocess.run([sys.executable, __file__, "--alone"], env=env, capture_output=True, text=True, check=True).stdout
    print("the same with glibc's own allocator thresholds (before remus_control.allocator):")
    print("".join(f"  {line}\n" for line in out.splitlines() if "closed loop" in line and "us/step" in line), end="")


if __name__ == "__main__":
    if "--bodies" in sys.argv:
        bodies(sorted(p.stem for p in (ROOT / "designs").glob("*.toml")))
    else:
        main()
        if "--alone" not in sys.argv:
            glibc_default()
