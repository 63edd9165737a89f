"""Start-up of `import remus_control` and of the light commands, against `python -c pass` (figures, not a test).

Run: python benchmarks/bench_startup.py [--before REV] [--exit-of ARGS]    Target: import and --help <= 0.3 s; trim, sweep and
linearize (which need no python-control) stay light.

With ``--before REV`` the same commands also run on a git worktree of revision REV (for
example the commit before the lazy imports, e9ce2d8), so before and after print in one run.
Each figure is the best of 5 fresh processes (wall time). The last command, a one-run
verification, is no start-up target: it shows what a command that imports python-control and
builds a design pays, its exit included. Then the exit of ``--exit-of ARGS`` (default that
verification; e.g. ``"report designs/depth_lqr.toml --rebuild --out /tmp/r"``) alone, from its
last line to its end, and the whole command, six times per tree in turn (the order swapped each time): what
:func:`remus_control.cli.console_main` shortens.
"""

import argparse
import os
import shlex
import subprocess
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np
from _timing import ROOT, worktree

COMMANDS = {
    "python -c pass": ["-c", "pass"],
    "import remus_control": ["-c", "import remus_control"],
    "remus-control --help": ["-m", "remus_control.cli", "--help"],
    "remus-control trim --speed 1.5": ["-m", "remus_control.cli", "trim", "--speed", "1.5"],
    "remus-control sweep --speeds 0.5:2:0.25": ["-m", "remus_control.cli", "sweep", "--speeds", "0.5:2:0.25"],
    "remus-control linearize --speed 1.5": ["-m", "remus_control.cli", "linearize", "--speed", "1.5"],
    # not a start-up target: python-control, a design and one run, then the exit over the ~128,000 objects left
    "verify depth_lqr.toml --monte-carlo 1": [
        "-m",
        "remus_control.cli",
        "verify",
        "designs/depth_lqr.toml",
        "--monte-carlo",
        "1",
    ],
}


def best_wall(args, src: Path, repeat: int = 5) -> float:
    env = dict(os.environ, PYTHONPATH=str(src), PYTHONDONTWRITEBYTECODE="1")
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, *args], env=env, cwd=src, capture_output=True, check=True)
        best = min(best, time.perf_counter() - t0)
    return best


def exit_after_output(args, src: Path) -> tuple[float, float]:
    """``(exit, whole)``: seconds from the command's last line on stdout to its end (the interpreter's exit, after
    :func:`main`), and from its start to its end."""
    env = dict(os.environ, PYTHONPATH=str(src), PYTHONDONTWRITEBYTECODE="1", PYTHONUNBUFFERED="1")
    start = time.perf_counter()
    p = subprocess.Popen([sys.executable, *args], env=env, cwd=src, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    last = start
    for _ in p.stdout:
        last = time.perf_counter()
    p.wait()
    end = time.perf_counter()
    return end - last, end - start


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=None, metavar="REV", help="also time a worktree of this git revision")
    ap.add_argument(
        "--exit-of",
        default="verify designs/depth_lqr.toml --monte-carlo 1",
        metavar="ARGS",
        help="the command line whose exit is timed (run in each tree; paths relative to it, or absolute)",
    )
    args = ap.parse_args(argv)
    heavy = ["-m", "remus_control.cli", *shlex.split(args.exit_of)]
    with worktree(args.before) if args.before else nullcontext(None) as tmp:
        trees = {args.before: tmp, "now": ROOT} if tmp else {"now": ROOT}
        for name in COMMANDS:  # compile the loops once so the figures are start-up, not code generation
            for src in trees.values():
                best_wall(COMMANDS[name], src, repeat=1)
        print(f"{'command':<42}" + "".join(f"{k:>14}" for k in trees) + ("   before/now" if args.before else ""))
        for name, cmd in COMMANDS.items():
            t = {k: best_wall(cmd, src) for k, src in trees.items()}
            ratio = f"   {t[args.before] / t['now']:.2f}x" if args.before else ""
            print(f"{name:<42}" + "".join(f"{v:>12.3f} s" for v in t.values()) + ratio)
        gone = {k: [] for k in trees}
        for i in range(6):  # in turn, first one tree then the other, so that the machine's drift falls on both
            for k, src in list(trees.items())[:: 1 if i % 2 == 0 else -1]:
                gone[k].append(exit_after_output(heavy, src))
        print(f"remus-control {args.exit_of}: medians of 6 in turn, its exit after its last line / the whole command:")
        for k, v in gone.items():
            print(f"  {k:>12}  {np.median([e for e, _ in v]):.3f} s / {np.median([w for _, w in v]):.2f} s")
        print("target: import remus_control and --help <= 0.3 s; trim, sweep and linearize stay light (no python-control)")


if __name__ == "__main__":
    main()
