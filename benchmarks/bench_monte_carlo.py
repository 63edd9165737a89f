"""Wall time of a 1000-run Monte Carlo of a 60 s depth step with a linear autopilot (figures, not a test).

Run: python benchmarks/bench_monte_carlo.py [--runs 1000] [--jobs 2] [--design designs/depth_lqr.toml] [--profile]
Target: under 5 s on a 2-core machine. Prints the campaign alone (in-process, warm) and the
whole CLI command (process start, imports, design build, margins) for 1 and 2 jobs.
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

from remus_control.designs import load_design
from remus_control.executors import run_campaign
from remus_control.scenarios import sample_scenario

ROOT = Path(__file__).resolve().parents[1]


def profile(design: str, runs: int = 200) -> None:
    """Shares of one in-process campaign's time (cumulative, cProfile) in the parts a run is made of."""
    import cProfile
    import pstats

    from remus_control.scenarios import MonteCarlo

    run_campaign(design, MonteCarlo(4, 0))  # warm
    pr = cProfile.Profile()
    pr.enable()
    run_campaign(design, MonteCarlo(runs, 0))
    pr.disable()
    st = pstats.Stats(pr).stats
    total = max(v[3] for v in st.values())
    parts = {
        "compiled closed loop": ("codegen.py", "run"),
        "metrics": ("metrics.py", "loop_metrics"),
        "sensor noise plan": ("sensors.py", "plan"),
        "trim of the run's plant": ("trim.py", "trim"),
        "closed-loop set-up (Python)": ("closedloop.py", "simulate_closed_loop"),
    }
    cum = {
        name: sum(v[3] for (f, _, fn), v in st.items() if f.endswith(file) and fn == func) for name, (file, func) in parts.items()
    }
    own_setup = cum["closed-loop set-up (Python)"] - cum["compiled closed loop"] - cum["sensor noise plan"]
    print(f"where {runs} runs' {total:.2f} s go (cProfile, in process):")
    for name, t in cum.items():
        t = own_setup if name.startswith("closed-loop set-up") else t
        print(f"  {name:<30} {100 * t / total:5.1f} %")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--design", default=str(ROOT / "designs/depth_lqr.toml"))
    ap.add_argument("--profile", action="store_true", help="also print where a run's time goes (cProfile, 200 runs)")
    args = ap.parse_args()
    d = load_design(args.design)
    if args.profile:
        profile(args.design)
    scenarios = [sample_scenario(d, 0, k) for k in range(args.runs)]
    run_campaign(args.design, scenarios[:4])  # warm: compile / load the closed loop
    for jobs in sorted({1, args.jobs}):
        t0 = time.perf_counter()
        res = run_campaign(args.design, scenarios, jobs=jobs)
        wall = time.perf_counter() - t0
        steps = sum(int(round(d.manoeuvre["duration_s"] / d.plant_dt)) for _ in res)
        print(
            f"campaign, {args.runs} runs x {d.manoeuvre['duration_s']:g} s, jobs={jobs}: {wall:.2f} s "
            f"({wall / args.runs * 1e3:.2f} ms per run, {wall / steps * 1e6 * jobs:.2f} core-us per plant step); "
            f"{sum(r['passed'] for r in res)} passed"
        )
    for jobs in sorted({1, args.jobs}):
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "remus_control.cli",
                "verify",
                args.design,
                "--monte-carlo",
                str(args.runs),
                "--jobs",
                str(jobs),
                "--quiet",
            ],
            capture_output=True,
        )
        print(f"whole CLI command, jobs={jobs}: {time.perf_counter() - t0:.2f} s")
    print("target: < 5 s for 1000 runs on 2 cores")


if __name__ == "__main__":
    main()
