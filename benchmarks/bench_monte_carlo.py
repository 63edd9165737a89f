"""Wall time of a 1000-run Monte Carlo of a 60 s depth step with a linear autopilot (figures, not a test).

Run: python benchmarks/bench_monte_carlo.py [--runs 1000] [--jobs 2] [--design designs/depth_lqr.toml]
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--design", default=str(ROOT / "designs/depth_lqr.toml"))
    args = ap.parse_args()
    d = load_design(args.design)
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
