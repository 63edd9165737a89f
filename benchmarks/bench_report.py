"""Wall time of `remus-control report designs/` for the shipped designs (figures, not a test).

Run: python benchmarks/bench_report.py [--before REV [--pairs N]] [--only-before] [--phases] [--single NAME ...]
Target (issue 14): <= 8 s on a 2-core machine.
In one run, on a copy of ``designs/``: a cold build with 1 worker and with one per core
(the script checks that every metrics.json and PNG is the same bytes whatever the number
of workers); the same command again with nothing changed (every report reused: its
inputs are unchanged, ``remus_control.report.freshness``); and after one design file is
edited (a comment appended to ``depth_lqr.toml``: that report alone is rebuilt).

With ``--before REV`` a cold build with one worker per core also runs on a git worktree of
revision REV, in turn with this tree's (REV, now, REV, now ... for ``--pairs`` pairs: the
ratio is taken pair by pair, so a shared machine's drift moves both), and the script says
whether every PNG, metrics.json and report.md the two trees wrote is the same bytes.
``--only-before`` runs that comparison alone. ``--phases`` alone prints where each design's cold
report spends its time (flights, margins, figures), built in this process. ``--single NAME ...`` alone
times those designs' own reports, cold, with 1 worker and with one per core (its sets of flights or
envelope margins, and its figures, on workers), in turn for ``--pairs`` rounds, and REV's at one per core with ``--before``.
CPU is the whole process tree's (its workers included), from ``getrusage``.
"""

import argparse
import os
import shutil
import statistics
import tempfile
from pathlib import Path

from _timing import ROOT, timed_cli, worktree


def build(designs: Path, out: str, jobs: int, *extra: str, src: Path = ROOT) -> tuple[float, float, int, str]:
    """``(wall s, CPU s of the process and its workers, exit code, last line printed)`` of one ``report`` command,
    run with the package of the tree ``src``."""
    wall, cpu, proc = timed_cli(["report", designs, "--out", out, "--jobs", jobs, *extra], src)
    return wall, cpu, proc.returncode, proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""


def report_files(folder: str) -> list[Path]:
    """The files of a batch whose bytes must not depend on how it was built (the pages carry a timestamp)."""
    return sorted(
        p.relative_to(folder) for p in Path(folder).rglob("*") if p.suffix == ".png" or p.name in ("metrics.json", "report.md")
    )


def versus(rev: str, designs: Path, root: Path, cores: int, pairs: int) -> None:
    """Cold builds of REV and of this tree in turn; per-pair ratios and whether the bytes agree."""
    with worktree(rev) as tree:
        runs = {"before": [], "now": []}
        for k in range(pairs):
            for label, src in (("before", tree), ("now", ROOT)):
                out = str(root / f"{label}{k}")
                runs[label].append((*build(designs, out, cores, src=src), out))
        for label in runs:
            bad = [r[2] for r in runs[label] if r[2] not in (0, 1)]
            if bad:
                print(f"{label}: report exited {bad[0]}; no comparison")
                return
        a, b = runs["before"][-1][-1], runs["now"][-1][-1]
        files = report_files(b)
        differ = [f for f in files if not (Path(a) / f).exists() or (Path(a) / f).read_bytes() != (Path(b) / f).read_bytes()]
        med = {label: (statistics.median(r[0] for r in rs), statistics.median(r[1] for r in rs)) for label, rs in runs.items()}
        wall = statistics.median(n[0] / o[0] for n, o in zip(runs["now"], runs["before"]))
        cpu = statistics.median(n[1] / o[1] for n, o in zip(runs["now"], runs["before"]))
        print(f"cold, {cores} workers, {pairs} pair(s) in turn, median:")
        print(f"    {rev}: {med['before'][0]:6.1f} s wall, {med['before'][1]:6.1f} s CPU")
        print(f"    now:     {med['now'][0]:6.1f} s wall, {med['now'][1]:6.1f} s CPU   now/{rev}: {wall:.3f} wall, {cpu:.3f} CPU")
        print(f"    {len(files)} PNG, metrics.json and report.md files: {len(files) - len(differ)} the same bytes in both trees")
        for f in differ[:10]:
            print(f"        differs: {f}")


def phases(designs: Path, root: Path, cores: int) -> None:
    """Where each design's cold report spends its time, built one after another in this process (one worker).

    The flights are every ``run_manoeuvre`` (the design manoeuvre, its large and small-signal
    steps, the steps set, the envelope: the compiled closed loops with their trims and metrics),
    the margins every ``design_margins`` (the linear analysis at the design trim and at each
    envelope speed), the figures and pages what ``build_report`` spends outside
    ``compute_report``. The wall time of a cold build on ``cores`` workers cannot be below the
    longest design nor below the sum over the workers.
    """
    import contextlib
    import functools
    import time

    import matplotlib

    matplotlib.use("Agg")
    from remus_control.report import build_report, compute
    from remus_control.reproducibility import one_blas_thread

    spent: dict[str, float] = {}
    calls: dict[str, int] = {}

    def timed(f, key):
        @functools.wraps(f)
        def g(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[key] = spent.get(key, 0.0) + time.perf_counter() - t0
                calls[key] = calls.get(key, 0) + 1

        return g

    one_blas_thread()  # as the command line runs
    # patched where the report looks them up: its own manoeuvres (run_manoeuvre), its steps set and envelope
    # (flights_across: flown when its results are asked for, in this one process)
    saved = [
        (compute, name, getattr(compute, name))
        for name in ("run_manoeuvre", "flights_across", "design_margins", "compute_report")
    ]
    real_across = compute.flights_across

    @contextlib.contextmanager
    def across(*a, **k):
        with real_across(*a, **k) as results:
            yield timed(results, "flights")

    compute.run_manoeuvre = timed(compute.run_manoeuvre, "flights")
    compute.flights_across = across
    compute.design_margins = timed(compute.design_margins, "margins")
    compute.compute_report = timed(compute.compute_report, "compute")
    files = sorted(designs.glob("*.toml"))
    rows = []
    try:
        build_report(files[0], root / "phases-warm")  # the compiled loops loaded, the NMPC's KKT functions not yet
        for f in files:
            spent.clear()
            calls.clear()
            t0 = time.perf_counter()
            build_report(f, root / f"phases-{f.stem}")
            total = time.perf_counter() - t0
            if not calls.get("flights") or not calls.get("compute"):
                print(f"{f.stem}: no flights or no compute_report timed; the phase split is not measured")
                return
            rows.append((f.stem, total, spent["flights"], spent.get("margins", 0.0), total - spent["compute"]))
    finally:
        for mod, name, value in saved:
            setattr(mod, name, value)
    print("where a cold report's time goes, each design in this process one after another (s):")
    print(f"    {'design':<22} {'total':>6} {'flights':>8} {'margins':>8} {'figures':>8} {'other':>6}")
    for name, total, fl, mg, fig in rows:
        print(f"    {name:<22} {total:6.2f} {fl:8.2f} {mg:8.2f} {fig:8.2f} {total - fl - mg - fig:6.2f}")
    sums = [sum(r[k] for r in rows) for k in range(1, 5)]
    rest = sums[0] - sum(sums[1:])
    print(f"    {'all ' + str(len(rows)):<22} {sums[0]:6.2f} {sums[1]:8.2f} {sums[2]:8.2f} {sums[3]:8.2f} {rest:6.2f}")
    shares = ", ".join(f"{k} {100 * v / sums[0]:.0f} %" for k, v in zip(("flights", "margins", "figures and pages"), sums[1:]))
    print(f"    shares: {shares}")
    longest = max(rows, key=lambda r: r[1])
    print(
        f"    a cold build on {cores} workers takes at least {max(longest[1], sums[0] / cores):.1f} s: the longest design "
        f"({longest[0]}) {longest[1]:.1f} s, the sum over {cores} workers {sums[0] / cores:.1f} s"
    )


def single(names: list[str], designs: Path, root: Path, cores: int, pairs: int, rev: str | None) -> None:
    """One design's cold report (``report designs/NAME.toml --rebuild``) with 1 worker and with one per core in turn,
    and with REV's tree at one per core when given: the medians, the per-pair ratios, and whether the bytes agree."""
    import contextlib

    with worktree(rev) if rev else contextlib.nullcontext() as tree:
        for name in names:
            design = designs / f"{name}.toml"
            kinds = [("1 worker", 1, ROOT), (f"{cores} workers", cores, ROOT)] + (
                [(f"{rev}, {cores}", cores, tree)] if rev else []
            )
            runs = {label: [] for label, _, _ in kinds}
            for _ in range(pairs):
                for label, jobs, src in kinds:
                    out = root / f"single-{name}-{jobs}-{'rev' if src != ROOT else 'now'}"
                    wall, cpu, rc, _ = build(design, str(out), jobs, "--rebuild", src=src)
                    if rc not in (0, 1):
                        print(f"{name}: report exited {rc} ({label}); no comparison")
                        return
                    runs[label].append((wall, cpu, out / name))
            first = runs[kinds[0][0]][-1][2]
            files = [f for f in report_files(str(first)) if f.suffix == ".png" or f.name == "metrics.json"]
            print(f"report designs/{name}.toml --rebuild, {pairs} round(s) in turn, median:")
            for label, _, _ in kinds:
                rs = runs[label]
                same = all((rs[-1][2] / f).read_bytes() == (first / f).read_bytes() for f in files)
                ratio = statistics.median(r[0] / o[0] for r, o in zip(rs, runs[kinds[0][0]]))
                print(
                    f"    {label:<14} {statistics.median(r[0] for r in rs):6.2f} s wall, "
                    f"{statistics.median(r[1] for r in rs):6.2f} s CPU   /1 worker: {ratio:.3f} wall   "
                    f"{len(files)} PNG and metrics.json the same bytes: {same}"
                )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=None, metavar="REV", help="also build cold with a worktree of this git revision")
    ap.add_argument("--pairs", type=int, default=1, help="REV/now pairs of cold builds (default 1)")
    ap.add_argument("--only-before", action="store_true", help="run the REV/now comparison alone")
    ap.add_argument("--phases", action="store_true", help="only where each design's cold report spends its time, in process")
    ap.add_argument(
        "--single", nargs="+", metavar="NAME", help="only these designs' single reports, 1 worker and one per core (and REV's)"
    )
    args = ap.parse_args(argv)
    if args.only_before and not args.before:
        ap.error("--only-before needs --before REV")
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        designs = root / "designs"
        shutil.copytree(ROOT / "designs", designs)
        n = len(list(designs.glob("*.toml")))
        if args.phases:
            phases(designs, root, cores)
            return
        if args.single:
            single(args.single, designs, root, cores, max(1, args.pairs), args.before)
            return
        if args.before:
            versus(args.before, designs, root, cores, max(1, args.pairs))
        if args.only_before:
            return
        a, b = str(root / "one"), str(root / "many")
        t1, c1, rc1, _ = build(designs, a, 1)
        tn, cn, rcn, _ = build(designs, b, cores)
        files = report_files(a)
        same = all((Path(a) / f).read_bytes() == (Path(b) / f).read_bytes() for f in files)
        tw, _, rcw, says_w = build(designs, b, cores)
        edited = designs / "depth_lqr.toml"
        edited.write_text(edited.read_text() + "\n# edited: this design's report is rebuilt, the others reused\n")
        te, _, rce, says_e = build(designs, b, cores)
    print(f"report designs/ ({n} designs), cold, 1 worker:        {t1:6.1f} s wall, {c1:6.1f} s CPU (exit {rc1})")
    print(
        f"report designs/ ({n} designs), cold, {cores} workers:       {tn:6.1f} s wall, {cn:6.1f} s CPU (exit {rcn})"
        f"   speed-up {t1 / tn:.2f}x"
    )
    print(f"{len(files)} metrics.json, report.md and PNG files identical across worker counts: {same}")
    print(
        f"again, nothing changed, {cores} workers:               {tw:6.1f} s wall (exit {rcw})   {tn / tw:.1f}x faster than cold"
    )
    print(f"    {says_w}")
    print(
        f"again after editing depth_lqr.toml, {cores} workers:   {te:6.1f} s wall (exit {rce})   {tn / te:.1f}x faster than cold"
    )
    print(f"    {says_e}")
    print("target: <= 8 s wall on 2 cores")


if __name__ == "__main__":
    main()
