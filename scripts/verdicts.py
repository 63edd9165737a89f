"""The verdict of every shipped design on every check (the table in the README comes from here).

Run: python scripts/verdicts.py [--jobs N] [--budget N] [--json FILE] [design ...]

``--json FILE`` also writes the records (each with its design file's SHA-256) for
``remus-control report designs/ --verdicts FILE``; an existing verdicts file keeps the
records of the designs not re-run (a partial re-run updates it).

For each design in designs/: the ``steps`` set, the ``envelope`` set, the ``default`` set (steps, envelope,
one sample of computation delay, misalignment, initial conditions, coefficients,
current, buoyancy, actuators, sensor noise) with its linear margins across the speed
envelope, a worst-case search of the uncertainty box beside a Monte Carlo campaign
of the same budget and seed, and a worst-case search with only the hydrodynamic coefficients
uncertain (``verify --worst-case --coefficients-only``: the envelope issue's "+-20 %
coefficients" target). Each cell is what ``remus-control verify`` prints.
"""

import argparse
import json
import sys
from pathlib import Path

from remus_control.campaign import MARGIN_SETS, CampaignResult, margin_rows
from remus_control.designs import load_design
from remus_control.executors import flown_autopilot, run_campaign
from remus_control.fileio import atomic_write
from remus_control.reproducibility import one_blas_thread
from remus_control.scenarios import coefficients_only, scenario_set
from remus_control.verdicts import FORMAT, read_verdicts
from remus_control.version import __version__
from remus_control.worst_case import worst_case

ROOT = Path(__file__).resolve().parents[1]


def campaign(path: Path, name: str, jobs: int) -> CampaignResult:
    d = load_design(path)
    runs = run_campaign(path, scenario_set(d, name), jobs=jobs)
    speeds = d.envelope_speeds() if name in MARGIN_SETS else None
    margins = margin_rows(d, flown_autopilot(d), speeds)  # the autopilot the runs flew, not a second build
    return CampaignResult(design=d, label=name, runs=runs, margins=margins, scenario_set=name)


def cell(result: CampaignResult) -> str:
    s = result.summary()
    verdict = "PASS" if result.passed else "FAIL"
    infeasible = f", {s['infeasible']} infeasible" if s["infeasible"] else ""
    margins = "" if s["margins_passed"] else ", margins FAIL"
    return f"{verdict} {s['passed']}/{s['runs'] - s['infeasible']}{infeasible}{margins}"


def binding(result: CampaignResult, k: int = 3) -> str:
    """The requirements failed most often (and the margins that fail) of a campaign."""
    count: dict[str, int] = {}
    for r in result.runs:
        for req in (x["requirement"] for x in r["rows"] if not x["passed"]):
            count[req] = count.get(req, 0) + 1
        if r["status"] == "ERROR":
            count["diverged"] = count.get("diverged", 0) + 1
    for m in result.margins:
        if not m["passed"] and m["status"] != "INFEASIBLE":
            key = f"{m['metric']} at {m['speed']:g} m/s"
            count[key] = count.get(key, 0) + 1
    top = sorted(count.items(), key=lambda kv: (-kv[1], kv[0]))[:k]
    return ", ".join(f"{name} ({n})" for name, n in top) or "-"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--budget", type=int, default=200)
    ap.add_argument("--json", default=None, help="also write the records here (merged into an existing verdicts file)")
    ap.add_argument("designs", nargs="*", help="design names (default: every file in designs/)")
    args = ap.parse_args(argv)
    one_blas_thread()  # the command line's BLAS thread count, so its figures are the command line's
    records = read_verdicts(args.json) if args.json and Path(args.json).exists() else {}
    head = (
        "| design | steps | default | envelope | failed most (default) "
        f"| worst case (budget {args.budget}) | Monte Carlo, same budget | worst case, coefficients +-20 % only |"
    )
    print(head)
    print("|---|---|---|---|---|---|---|---|")
    paths = [ROOT / f"designs/{n}.toml" for n in args.designs] or sorted((ROOT / "designs").glob("*.toml"))
    for path in paths:
        steps = campaign(path, "steps", args.jobs)
        default = campaign(path, "default", args.jobs)
        envelope = campaign(path, "envelope", args.jobs)
        w = worst_case(path, budget=args.budget, seed=0, jobs=args.jobs)
        mc = w.monte_carlo
        wc = f"{'PASS' if w.passed else 'FAIL'} {w.margin:+.2g} ({w.binding})"
        mcc = f"{mc['failed']}/{mc['runs']} failed, worst {mc['margin']:+.2g}"
        d = load_design(path)
        c = worst_case(path, budget=args.budget, seed=0, jobs=args.jobs, ranges=coefficients_only(d), compare_monte_carlo=False)
        wcc = f"{'PASS' if c.passed else 'FAIL'} {c.margin:+.2g} ({c.binding})"
        print(f"| {path.stem} | {cell(steps)} | {cell(default)} | {cell(envelope)} | {binding(default)} | {wc} | {mcc} | {wcc} |")
        sys.stdout.flush()
        records[d.name] = {
            "design": d.name,
            "file_sha256": d.digest,
            "budget": args.budget,
            "steps": cell(steps),
            "default": cell(default),
            "envelope": cell(envelope),
            "failed_most": binding(default),
            "worst_case": wc,
            "monte_carlo": mcc,
            "worst_case_coefficients": wcc,
        }
        if args.json:  # after every design: a long run stopped early keeps what it finished
            out = {
                "format": FORMAT,
                "written_by": f"remus-control {__version__}",
                "designs": sorted(records.values(), key=lambda r: r["design"]),
            }
            atomic_write(Path(args.json), lambda fh, out=out: fh.write(json.dumps(out, indent=1) + "\n"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
