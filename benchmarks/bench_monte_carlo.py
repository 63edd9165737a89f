"""Wall time of a 1000-run Monte Carlo of a 60 s depth step with a linear autopilot (figures, not a test).

Run: python benchmarks/bench_monte_carlo.py [--runs 1000] [--jobs 2] [--design designs/depth_lqr.toml] [--profile]
     [--lane-rounds N] [--ceiling-rounds N] [--tail DESIGN RUNS]
     [--before REV [--pairs N] [--rounds N [--round-runs K] [--round-jobs J]]] [--only-before]
Targets (issue 14): <= 2 ms per run all-in, the whole ``verify --monte-carlo 1000`` <= 3 s on
2 cores. Prints the campaign alone (in-process, warm) and the whole CLI command (process
start, imports, design build, margins) for 1 and 2 jobs, and what the compiled closed loop
alone costs per run (6000 plant steps with sensors, filter and companion: the floor of a
run's cost on one core, whatever the Python around it). Before those, the in-process
campaign with its runs side by side in SIMD lanes against one at a time
(``REMUS_CONTROL_NO_LANES=1``), ``--lane-rounds`` rounds in turn, and whether the results agree.
After them, ``--ceiling-rounds`` rounds of the pool's speed-up against the machine's own: the
throughput of ``--jobs`` independent processes flying at once against one alone, in turn.
``--tail DESIGN RUNS`` instead compares a pool's chunks shrinking over the last runs with chunks of
one size (``--lane-rounds``/2 rounds in turn): how long a worker sat idle at the end.

With ``--before REV`` the whole command (``--jobs`` workers) and its one-run form (the fixed
cost: start-up, imports, design build, margins) also run on a git worktree of revision REV,
in turn with this tree's (``--pairs`` pairs; ratios pair by pair), and the script says
whether the two trees' ``--json`` results are the same bytes. ``--only-before`` runs that alone.
``--rounds N`` adds an in-process comparison fine enough for a few per cent: a long-lived
process per tree, taking turns at campaigns of ``--round-runs`` runs N times, with the same
comparison of this tree against itself beside it (on this machine the quartiles of that A/A
ratio spanned +-2 % in a quiet spell and +-5 % in a busy one, its median within 1 % of 1 after
160 rounds).
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import interleaved, ratio_summary, timed_cli, worktree

from remus_control.designs import load_design
from remus_control.executors import run_campaign
from remus_control.reproducibility import one_blas_thread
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

    def cum(file: str, func: str, caller: tuple[str, str] | None = None) -> float:
        """Cumulative seconds in ``file:func`` (only its calls from ``caller``'s function if given)."""
        out = 0.0
        for (f, _, fn), v in st.items():
            if f.endswith(file) and fn == func:
                if caller is None:
                    out += v[3]
                else:
                    out += sum(c[3] for (cf, _, cfn), c in v[4].items() if cf.endswith(caller[0]) and cfn == caller[1])
        return out

    # a lane call's longer runs finish on their own loop (codegen's run called from lanes' run): counted once
    loop = cum("codegen.py", "run") + cum("lanes.py", "run") - cum("codegen.py", "run", ("lanes.py", "run"))
    noise = cum("sensors.py", "noise")
    parts = {
        "compiled closed loop": loop,
        "metrics": cum("metrics.py", "loop_metrics"),
        "sensor noise": noise,
        "trim of the run's plant": cum("trim.py", "trim"),
        # the flight generator's own time: its loop call runs outside it (lanes.drive_many)
        "closed-loop set-up (Python)": cum("closedloop.py", "closed_loop_flight") - noise,
    }
    missing = [name for name, t in parts.items() if t <= 0.0]
    if missing:
        print(f"where the time goes: not measured (no time found in {', '.join(missing)}: renamed?)")
        return
    print(f"where {runs} runs' {total:.2f} s go (cProfile, in process):")
    for name, t in parts.items():
        print(f"  {name:<30} {100 * t / total:5.1f} %")


def limit_cycle_lengths() -> None:
    """The fin limit cycle's cost per run: the shipped transform (padded to a 5-smooth length >= 8n) against the
    exact 8n one it replaced, for a 60 s run's tail (1501 samples) and tails of runs stretched for a slow speed."""
    import timeit

    import numpy as np

    from remus_control.metrics import limit_cycle

    def exact(x, pad=8):
        n = len(x)
        k = np.arange(n) - (n - 1) / 2.0
        c = x - x.mean(axis=0)
        return 4.0 * float(np.abs(np.fft.rfft(c - np.outer(k, (k @ c) / (k @ k)), pad * n, axis=0))[1:].max()) / n

    for n in (1501, 1801, 2251):  # 19 x 79, 1801 and 2251 prime
        x = np.random.default_rng(n).standard_normal((n, 2))
        now, before = (min(timeit.repeat(lambda f=f, x=x: f(x), number=20, repeat=5)) / 20 * 1e3 for f in (limit_cycle, exact))
        print(f"limit cycle of a {n}-sample tail: {now:.3f} ms, exact 8n transform {before:.3f} ms ({before / now:.1f}x)")


def shortcut_timings() -> None:
    """The per-run shortcuts of metrics.py against the plain numpy they stand for, on a 60 s run's 6001 samples."""
    import timeit

    import numpy as np

    from remus_control.metrics import steps_at_limit, unwrapped

    rng = np.random.default_rng(0)
    heading = np.cumsum(rng.normal(0.0, 0.01, 6001))
    servo = rng.normal(0.0, 0.1, (6001, 2))
    pairs = {
        "heading unwrap": (lambda: unwrapped(heading), lambda: np.unwrap(heading)),
        "fin steps at the limit": (
            lambda: steps_at_limit(servo, 0.2),
            lambda: int(np.sum(np.any(np.abs(servo) >= 0.2 - 1e-9, axis=1))),
        ),
    }
    for name, (fast, plain) in pairs.items():
        assert np.array_equal(fast(), plain())
        now, before = (min(timeit.repeat(f, number=200, repeat=5)) / 200 * 1e3 for f in (fast, plain))
        print(f"{name}: {now:.3f} ms, plain numpy {before:.3f} ms ({before / now:.1f}x)")


def versus(rev: str, design: str, runs: int, jobs: int, pairs: int) -> None:
    """The whole command and its one-run form on REV's worktree and this tree, in turn; whether the results agree."""
    with worktree(rev) as tree, tempfile.TemporaryDirectory() as tmp:
        for n in (runs, 1):
            t = {"before": [], "now": []}
            for k in range(pairs):
                for label, src in (("before", tree), ("now", ROOT)):
                    out = Path(tmp) / f"{label}{n}_{k}.json"
                    cmd = ["verify", design, "--monte-carlo", n, "--jobs", jobs, "--quiet", "--json", out]
                    wall, cpu, proc = timed_cli(cmd, src)
                    t[label].append((wall, cpu, proc.returncode, out))
            a, b = t["before"][-1][3], t["now"][-1][3]
            same = a.exists() and b.exists() and a.read_bytes() == b.read_bytes()
            med = {label: [statistics.median(r[i] for r in rs) for i in (0, 1)] for label, rs in t.items()}
            ratio = [statistics.median(x[i] / y[i] for x, y in zip(t["now"], t["before"])) for i in (0, 1)]
            print(f"verify --monte-carlo {n} --jobs {jobs}, {pairs} pair(s) in turn, median:")
            print(f"    {rev}: {med['before'][0]:6.2f} s wall, {med['before'][1]:6.2f} s CPU (exit {t['before'][-1][2]})")
            print(
                f"    now:     {med['now'][0]:6.2f} s wall, {med['now'][1]:6.2f} s CPU (exit {t['now'][-1][2]})"
                f"   now/{rev}: {ratio[0]:.3f} wall, {ratio[1]:.3f} CPU; --json the same bytes: {same}"
            )


def versus_in_process(rev: str, design: str, rounds: int, runs: int, jobs: int = 1) -> None:
    """A campaign's CPU a run in process, REV's worktree against this tree, a long-lived process each taking turns.

    Also this tree against itself (a second process of the same code, the A/A figure): the
    spread a ratio has on this machine when nothing differs. With ``jobs`` > 1 each round's
    campaign runs on that many workers and its wall time is taken (their pool made and stopped
    within the round).
    """
    setup = (
        "from remus_control.executors import run_campaign\n"
        "from remus_control.scenarios import MonteCarlo\n"
        f"run_campaign({design!r}, MonteCarlo(8, 0))"
    )
    step = f"run_campaign({design!r}, MonteCarlo({runs}, k), jobs={jobs})"
    clock = "process_time" if jobs == 1 else "perf_counter"
    with worktree(rev) as tree:
        spent = interleaved({"before": tree, "now": ROOT, "now again": ROOT}, setup, step, rounds, clock)
    ms = {label: statistics.median(v) / runs * 1e3 for label, v in spent.items()}
    how = "CPU a run" if jobs == 1 else f"wall time a run on {jobs} workers"
    print(f"campaign in process, {rounds} rounds of {runs} runs in turn ({Path(design).name}), {how}, median:")
    print(f"    {rev}: {ms['before']:.3f} ms; now: {ms['now']:.3f} ms")
    print(f"    now/{rev}: {ratio_summary(spent['now'], spent['before'])}")
    print(f"    now/now (the same code, the noise): {ratio_summary(spent['now again'], spent['now'])}")


def lanes_in_turn(design: str, rounds: int, runs: int = 100) -> None:
    """The in-process campaign with its runs side by side in SIMD lanes against one at a time, in turn (CPU, same results)."""
    import os

    from remus_control.lanes import lane_width
    from remus_control.scenarios import MonteCarlo

    if rounds <= 0:
        return
    times: dict[str, list[float]] = {"lanes": [], "alone": []}
    same = True
    for k in range(rounds):
        out = {}
        for label in ("lanes", "alone") if k % 2 == 0 else ("alone", "lanes"):
            os.environ["REMUS_CONTROL_NO_LANES"] = "1" if label == "alone" else "0"
            t0 = time.process_time()
            out[label] = repr(run_campaign(design, MonteCarlo(runs, 0)))
            times[label].append(time.process_time() - t0)
        same &= out["lanes"] == out["alone"]
    os.environ.pop("REMUS_CONTROL_NO_LANES", None)
    print(
        f"campaign of {runs} runs in process, one at a time against {lane_width()} side by side in SIMD lanes (CPU): "
        f"{ratio_summary(times['alone'], times['lanes'])}; lanes {statistics.median(times['lanes']) / runs * 1e3:.2f} ms a run, "
        f"alone {statistics.median(times['alone']) / runs * 1e3:.2f}; results the same: {same}"
    )


#: A process that flies ``runs`` Monte Carlo runs on ``jobs`` workers once told to (a line on stdin), and prints its wall time.
CEILING_CHILD = """
import sys, time
from remus_control.executors import run_campaign
from remus_control.reproducibility import one_blas_thread
from remus_control.scenarios import MonteCarlo
one_blas_thread()
design, runs, jobs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
run_campaign(design, MonteCarlo(8, 0))
print("ready", flush=True)
sys.stdin.readline()
t0 = time.perf_counter()
run_campaign(design, MonteCarlo(runs, 0), jobs=jobs)
print(time.perf_counter() - t0, flush=True)
"""


def _together(design: str, runs: int, jobs: int, copies: int) -> list[float]:
    """Wall times of ``copies`` processes flying their campaigns at once (started together once all are warm)."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CEILING_CHILD, design, str(runs), str(jobs)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(copies)
    ]
    for p in procs:
        assert p.stdout.readline().strip() == "ready"
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    walls = [float(p.stdout.readline()) for p in procs]
    for p in procs:
        p.wait()
    return walls


def ceiling(design: str, jobs: int, rounds: int, runs: int = 300) -> None:
    """The pool's speed-up against what this machine gives ``jobs`` independent processes, in turn (throughput).

    Each round: one process flying ``runs`` runs alone; ``jobs`` processes each flying their
    own ``runs`` at once (no pool: the machine's ceiling, its cores shared with whatever else
    runs on it); one process flying ``jobs x runs`` on a pool of ``jobs`` workers.
    """
    if rounds <= 0 or jobs <= 1:
        return
    apart, pooled = [], []
    for _ in range(rounds):
        alone = _together(design, runs, 1, 1)[0]
        apart.append(alone / max(_together(design, runs, 1, jobs)) * jobs)
        pooled.append(alone / _together(design, jobs * runs, jobs, 1)[0] * jobs)
    print(
        f"{jobs} processes at once, each its own {runs} runs, against one alone: {statistics.median(apart):.2f}x the "
        f"throughput (the machine's ceiling for {jobs} jobs; rounds {', '.join(f'{x:.2f}' for x in apart)}); "
        f"the pool of {jobs} workers, {jobs * runs} runs: {statistics.median(pooled):.2f}x "
        f"({', '.join(f'{x:.2f}' for x in pooled)}); pool / ceiling {statistics.median(p / a for p, a in zip(pooled, apart)):.2f}"
    )


def tail_idle(design: str, runs: int, jobs: int, rounds: int) -> None:
    """A pool's chunks shrinking over the campaign's last runs against all of one size, in turn (``--tail``).

    Prints the wall time, how long one worker sat idle at the end while the other flew its
    last chunk, and the share of the workers' time spent flying; the results compared.
    """
    import math
    import os

    import remus_control.executors as ex
    from remus_control.lanes import lane_width
    from remus_control.scenarios import MonteCarlo

    fixed = math.ceil(min(64, math.ceil(runs / (jobs * 4))) / lane_width()) * lane_width()  # the size before guided chunks
    real = ex.fly_many

    def spans(design, autopilot, scenarios):  # forked workers inherit this: each chunk's span rides with its results
        t0 = time.time()
        out = real(design, autopilot, scenarios)
        return [{"span": (os.getpid(), t0, time.time())}, *out]

    ex.fly_many = spans
    run_campaign(design, MonteCarlo(8, 0))
    got: dict[str, list] = {"shrinking": [], f"all {fixed}": []}
    results = {}
    try:
        for k in range(rounds):
            for label in list(got) if k % 2 == 0 else list(got)[::-1]:
                t0 = time.time()
                out = run_campaign(design, MonteCarlo(runs, 0), jobs=jobs, **({} if label == "shrinking" else {"chunk": fixed}))
                wall = time.time() - t0
                marks = [r["span"] for r in out if "span" in r]
                last: dict[int, float] = {}
                for pid, _, b in marks:
                    last[pid] = max(last.get(pid, 0.0), b)
                busy = sum(b - a for _, a, b in marks) / (jobs * wall)
                got[label].append((wall, max(last.values()) - min(last.values()), busy))
                results[label] = repr([r for r in out if "span" not in r])
    finally:
        ex.fly_many = real
    print(f"{Path(design).stem}, {runs} runs on {jobs} workers, {rounds} rounds in turn (medians):")
    for label, v in got.items():
        wall, idle, busy = (statistics.median(x[i] for x in v) for i in range(3))
        print(f"    chunks {label:<10} {wall:6.2f} s wall, a worker idle {idle:.3f} s at the end, flying {busy:.3f} of the time")
    print(f"    the same results: {len(set(results.values())) == 1}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--design", default=str(ROOT / "designs/depth_lqr.toml"))
    ap.add_argument("--profile", action="store_true", help="also print where a run's time goes (cProfile, 200 runs)")
    ap.add_argument("--before", default=None, metavar="REV", help="also run the whole command on a worktree of this revision")
    ap.add_argument("--pairs", type=int, default=1, help="REV/now pairs (default 1)")
    ap.add_argument("--only-before", action="store_true", help="run the REV/now comparison alone")
    ap.add_argument(
        "--rounds", type=int, default=0, help="with --before: also REV/now in process, this many interleaved rounds (e.g. 160)"
    )
    ap.add_argument("--round-runs", type=int, default=20, help="runs a round with --rounds (default 20)")
    ap.add_argument("--round-jobs", type=int, default=1, help="workers of a round's campaign with --rounds (>1: wall time)")
    ap.add_argument("--lane-rounds", type=int, default=9, help="rounds of the lanes / one-at-a-time comparison (0: none)")
    ap.add_argument(
        "--ceiling-rounds", type=int, default=3, help="rounds of the pool against independent processes at once (0: none)"
    )
    ap.add_argument(
        "--tail",
        nargs=2,
        metavar=("DESIGN", "RUNS"),
        default=None,
        help="only compare a pool's shrinking last chunks with chunks of one size on DESIGN's campaign of RUNS runs",
    )
    args = ap.parse_args()
    one_blas_thread()  # as the command line runs (its workers inherit it)
    if args.tail:
        tail_idle(str(Path(args.tail[0]).resolve()), int(args.tail[1]), args.jobs, max(1, args.lane_rounds // 2))
        return
    if args.only_before and not args.before:
        ap.error("--only-before needs --before REV")
    if args.before:
        versus(args.before, str(Path(args.design).resolve()), args.runs, args.jobs, max(1, args.pairs))
        if args.rounds > 0:
            rounds_of = (args.before, str(Path(args.design).resolve()), args.rounds, max(1, args.round_runs))
            versus_in_process(*rounds_of, max(1, args.round_jobs))
    if args.only_before:
        return
    d = load_design(args.design)
    limit_cycle_lengths()
    shortcut_timings()
    if args.profile:
        profile(args.design)
    scenarios = [sample_scenario(d, 0, k) for k in range(args.runs)]
    run_campaign(args.design, scenarios[:8])  # warm: compile / load the closed loop and its lanes
    lanes_in_turn(args.design, args.lane_rounds)
    from remus_control import codegen, lanes

    spent, depth = [0.0], [0]
    originals = {codegen.Loop: codegen.Loop.run, lanes.LaneLoop: lanes.LaneLoop.run}

    def timing(original):
        def timed(self, *a):  # outermost calls only: a lane call finishes its longer runs on their own loop
            depth[0] += 1
            t0 = time.perf_counter()
            try:
                return original(self, *a)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    spent[0] += time.perf_counter() - t0

        return timed

    for jobs in sorted({1, args.jobs}):
        for cls, original in originals.items():  # the loops' own time, in this process
            cls.run = timing(original) if jobs == 1 else original
        t0 = time.perf_counter()
        res = run_campaign(args.design, scenarios, jobs=jobs)
        wall = time.perf_counter() - t0
        steps = sum(int(round(d.manoeuvre["duration_s"] / d.plant_dt)) for _ in res)
        print(
            f"campaign, {args.runs} runs x {d.manoeuvre['duration_s']:g} s, jobs={jobs}: {wall:.2f} s "
            f"({wall / args.runs * 1e3:.2f} ms per run, {wall / steps * 1e6 * jobs:.2f} core-us per plant step); "
            f"{sum(r['passed'] for r in res)} passed"
        )
        if jobs == 1:
            print(f"  of which the compiled closed loop: {spent[0] / args.runs * 1e3:.2f} ms per run (target: 2 ms all-in)")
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
    ceiling(args.design, args.jobs, args.ceiling_rounds)
    print(f"target: <= 3 s for the whole command, {args.runs} runs on 2 cores")


if __name__ == "__main__":
    main()
