"""The ``remus-control`` command line: parses, calls the Python API, maps errors.

Exit codes: 0 done (every requirement met); 1 ran, and a requirement failed (or a
design of a report batch could not be built; it is listed); 2 any expected failure
(bad input, a file that cannot be read or written, no trim, a diverged run), as one
line ``remus-control: <what> (<where>): <why>`` on stderr; 130 interrupted (Ctrl-C);
3 an unexpected exception, which is a bug: the one case that prints a traceback.
Warnings are one line each, ``remus-control: warning: ...``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import traceback
import warnings
from pathlib import Path

import numpy as np

from .errors import ParameterError, RemusControlError, UsageError

EXIT_OK, EXIT_FAILED, EXIT_ERROR, EXIT_BUG, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def _print_table(rows: dict, fmt: str = "{:>12.5g}") -> None:
    width = max(len(k) for k in rows)
    for k, v in rows.items():
        text = fmt.format(v) if isinstance(v, float) else str(v)
        print(f"  {k:<{width}}  {text}")


def cmd_simulate(args) -> int:
    from .fileio import OutputFolder
    from .scenario import load_scenario, run_scenario, summarize

    sc = load_scenario(args.scenario)
    vehicle = _vehicle(args.vehicle) if args.vehicle is not None else None
    out = OutputFolder(args.out).subfolder(sc.name, "simulate")
    traj = run_scenario(sc, vehicle=vehicle)
    csv_path = out.write(f"{sc.name}.csv", traj.csv_text())
    png = out.write(f"{sc.name}.png", _png(traj.plot()))
    print(f"scenario {sc.name}: {len(traj.t) - 1} RK4 steps of {sc.dt:g} s, vehicle {traj.vehicle}")
    _print_table(summarize(traj))
    print(f"wrote {csv_path} and {png}")
    return 0


def _png(fig) -> bytes:
    """PNG bytes of a figure (closed afterwards)."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _parse_speeds(text: str) -> np.ndarray:
    """``START:STOP:STEP`` (inclusive) or a comma list of speeds (m/s), checked."""
    from .linearize import MAX_SWEEP_POINTS

    where = f"--speeds {text}"
    try:
        parts = [float(v) for v in text.split(":")] if ":" in text else None
        listed = None if parts else np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise UsageError("expected START:STOP:STEP or a comma list of speeds (m/s)", where=where) from None
    if parts is not None:
        if len(parts) != 3 or not all(math.isfinite(v) for v in parts):
            raise UsageError("expected three finite numbers START:STOP:STEP (m/s)", where=where)
        a, b, c = parts
        if c <= 0:
            raise UsageError(f"STEP must be > 0, got {c:g}", where=where)
        if b < a:
            raise UsageError(f"STOP ({b:g}) must not be below START ({a:g})", where=where)
        count = math.floor((b - a) / c + 1e-9) + 1
        if count > MAX_SWEEP_POINTS:
            raise UsageError(f"{count:,} speeds; at most {MAX_SWEEP_POINTS} (use a larger STEP)", where=where)
        speeds = np.round(a + c * np.arange(count), 10)
    else:
        speeds = listed
    if len(speeds) > MAX_SWEEP_POINTS:
        raise UsageError(f"{len(speeds):,} speeds; at most {MAX_SWEEP_POINTS}", where=where)
    if not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise UsageError("every speed must be a finite number > 0 m/s", where=where)
    return speeds


def _vehicle(name_or_path: str):
    """The vehicle a ``--vehicle`` flag names; an unknown one is blamed on the flag."""
    from .vehicle import load_vehicle

    try:
        return load_vehicle(name_or_path)
    except ParameterError as exc:
        if exc.where is None:
            exc.where = f"--vehicle {name_or_path}"
        raise


def cmd_trim(args) -> int:
    from .trim import trim

    tp = trim(
        _vehicle(args.vehicle),
        args.speed,
        thrust=args.thrust,
        depth_rate=args.depth_rate,
        yaw_rate=math.radians(args.yaw_rate),
        depth=args.depth,
    )
    print(tp.to_json() if args.json else tp.summary())
    return 0


def _system_dict(sys) -> dict:
    import control

    zeros = {}
    for j, i in enumerate(sys.input_labels):
        for k, o in enumerate(sys.output_labels):
            if o in ("z", "theta", "psi", "r"):
                zeros[f"{i}->{o}"] = [[float(z.real), float(z.imag)] for z in control.zeros(sys[k, j])]
    poles = np.linalg.eigvals(sys.A)
    return {
        "states": list(sys.state_labels),
        "inputs": list(sys.input_labels),
        "outputs": list(sys.output_labels),
        "A": sys.A.tolist(),
        "B": sys.B.tolist(),
        "C": sys.C.tolist(),
        "D": sys.D.tolist(),
        "poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=lambda p: (p.real, p.imag))],
        "zeros": zeros,
    }


def _matrix_text(name, M, rows, cols) -> str:
    out = [f"{name} (rows: {' '.join(rows)}; columns: {' '.join(cols)})"]
    out.append("  " + " " * 8 + "".join(f"{c:>12}" for c in cols))
    for r, row in zip(rows, M):
        out.append(f"  {r:<8}" + "".join(f"{v:>12.5g}" for v in row))
    return "\n".join(out)


def cmd_linearize(args) -> int:
    from .fileio import atomic_write, output_file
    from .linearize import decouple, linearize
    from .trim import trim

    v = _vehicle(args.vehicle)
    if args.out:
        output_file(args.out, "--out")
    tp = trim(v, args.speed)
    sys = linearize(v, tp)
    if args.subsystem != "full":
        pitch, yaw = decouple(sys)
        sys = pitch if args.subsystem == "pitch" else yaw
    d = _system_dict(sys)
    d["trim"] = tp.to_dict()
    if args.format == "json":
        text = json.dumps(d, indent=2, sort_keys=True)
        if args.out:
            atomic_write(Path(args.out), lambda fh: fh.write(text))
            print(f"wrote {args.out}")
        else:
            print(text)
    elif args.format == "npz":
        out = Path(args.out or f"remus_{args.subsystem}_{args.speed:g}.npz")

        def write(fh):
            np.savez(
                fh,
                A=sys.A,
                B=sys.B,
                C=sys.C,
                D=sys.D,
                states=np.array(d["states"]),
                inputs=np.array(d["inputs"]),
                outputs=np.array(d["outputs"]),
                x_trim=tp.x,
                u_trim=tp.u,
            )

        atomic_write(out, write, mode="wb")
        print(f"wrote {out}")
    else:
        print(tp.summary())
        print(f"\n{args.subsystem} linear model about the trim (deviation variables, SI units and radians)")
        print(_matrix_text("A", sys.A, d["states"], d["states"]))
        print(_matrix_text("B", sys.B, d["states"], d["inputs"]))
        print(_matrix_text("C", sys.C, d["outputs"], d["states"]))
        print(_matrix_text("D", sys.D, d["outputs"], d["inputs"]))
        print("poles: " + ", ".join(f"{p[0]:+.4f}{p[1]:+.4f}j" for p in d["poles"]))
        for k, zs in d["zeros"].items():
            print(f"zeros {k}: " + (", ".join(f"{z[0]:+.4f}{z[1]:+.4f}j" for z in zs) or "none"))
    return 0


def cmd_sweep(args) -> int:
    from .fileio import OutputFolder
    from .linearize import sweep

    speeds = _parse_speeds(args.speeds)
    vehicle = _vehicle(args.vehicle)
    out = OutputFolder(args.out) if args.out else None
    if out is not None:
        out.check("sweep.csv", "sweep.png")
    table = sweep(vehicle, speeds)
    print(table.text())
    if out is not None:
        csv_path = out.write("sweep.csv", table.csv_text())
        png = out.write("sweep.png", _png(table.plot()))
        print(f"wrote {csv_path} and {png}")
    return 0


def _fmt_value(v) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return "never" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def cmd_run(args) -> int:
    from .designs import load_design
    from .fileio import OutputFolder
    from .manoeuvre import check_requirements, margin_metrics, run_manoeuvre

    d = load_design(args.design)
    out = OutputFolder(args.out).subfolder(d.name, "run")
    res = run_manoeuvre(d)
    m = dict(res.metrics)
    m.update({k: v for k, v in margin_metrics(d, res.autopilot).items() if not isinstance(v, dict)})
    csv_path = out.write(f"{d.name}.csv", res.trajectory.csv_text())
    png = out.write(f"{d.name}.png", _png(res.trajectory.plot()))
    print(
        f"design {d.name}: {d.method} {d.loop} autopilot at {d.speed} m/s, sample time {d.sample_time} s; "
        f"manoeuvre: depth step {res.depth_step:+g} m, heading step {math.degrees(res.heading_step):+g} deg, "
        f"{d.manoeuvre['duration_s']:g} s on the nonlinear 6-DOF model"
    )
    for k, v in m.items():
        print(f"  {k:<26} {_fmt_value(v)}")
    rows = check_requirements(d, m)
    failed = [r for r in rows if not r["passed"]]
    for r in rows:
        op = "<=" if r["kind"] == "max" else ">="
        print(f"  {'PASS' if r['passed'] else 'FAIL'}  {r['metric']} = {_fmt_value(r['value'])} {op} {r['bound']:g} {r['unit']}")
    print(f"wrote {csv_path} and {png}")
    return 1 if failed else 0


def cmd_report(args) -> int:
    from .report import build_all, build_report

    target = Path(args.target)
    if target.is_dir():  # a folder of designs: one report each and the comparison page
        results = build_all(target, args.out)
        failed = [r for r in results if r.error]
        for r in results:
            status = "FAILED: " + r.error if r.error else ("PASS" if r.metrics["passed"] else "FAIL (requirements)")
            print(f"  {r.name:<22} {status}")
        print(f"wrote {len(results) - len(failed)} report(s) and {Path(args.out) / 'index.html'}")
        return 1 if failed else 0
    r = build_report(target, args.out)
    print(f"wrote {r.path} ({'PASS' if r.metrics['passed'] else 'FAIL'} on its requirements)")
    return 0


def _figures_line(result: dict, loops) -> str:
    m = result["metrics"]
    parts = []
    for loop, unit in (("depth", "m"), ("heading", "deg")):
        if loop in loops and f"{loop}_settling_time_s" in m:
            parts.append(
                f"{loop}: settle {_fmt_value(m[f'{loop}_settling_time_s'])} s, "
                f"overshoot {_fmt_value(m[f'{loop}_overshoot_pct'])} %, "
                f"error {_fmt_value(m[f'{loop}_error_{unit}'])} {unit}"
            )
    if m:
        parts.append(f"fin {_fmt_value(m['fin_angle_deg'])} deg")
    return "; ".join(parts)


def cmd_verify(args) -> int:
    from .designs import load_design
    from .fileio import OutputFolder, atomic_write, output_file
    from .verify import (
        MonteCarlo,
        design_margins,
        failed_requirements,
        run_campaign,
        sample_scenario,
        scenario_set,
        summarize,
    )

    d = load_design(args.design)
    if args.executor == "dask" and not args.scheduler:
        raise UsageError("needs --scheduler ADDRESS", where="--executor dask")
    if args.monte_carlo and args.replay is not None:
        raise UsageError("give --monte-carlo N or --replay K, not both", where="--replay")
    if args.replay is not None:
        scenarios = [sample_scenario(d, args.seed, args.replay)]
    elif args.monte_carlo:
        scenarios = MonteCarlo(args.monte_carlo, args.seed)
    else:
        scenarios = scenario_set(d, args.scenarios)
    # every output is checked (and its folder made) before the campaign starts
    json_path = output_file(args.json, "--json") if args.json else None
    out = OutputFolder(args.out) if args.out else None
    if out is not None:
        stem = f"{d.name}_run{args.replay}" if args.replay is not None else None
        out.check(*((f"{stem}.csv", f"{stem}.png") if stem else (f"{d.name}_histograms.png", f"{d.name}_verify.html")))
    progress = sys.stderr.isatty() and not args.quiet
    results = run_campaign(
        args.design, scenarios, jobs=args.jobs, executor=args.executor, scheduler=args.scheduler, progress=progress
    )
    margins = design_margins(d, d.build())
    summary = summarize(results, margins)
    label = (
        f"monte carlo, {len(scenarios)} runs, seed {args.seed}"
        if args.monte_carlo
        else (
            f"replay of monte carlo run {args.replay}, seed {args.seed}"
            if args.replay is not None
            else f"scenario set {args.scenarios}"
        )
    )
    print(f"verify {d.name} ({d.method} {d.loop}) on the nonlinear 6-DOF model: {label}")
    show = results if not args.monte_carlo else [r for r in results if not r["passed"]][:20]
    for r in show:
        status = "PASS" if r["passed"] else "FAIL"
        why = r["error"] or ", ".join(failed_requirements(r))
        print(f"  {status}  {r['scenario']:<44} {_figures_line(r, d.loops)}{'  <- ' + why if why else ''}")
    for r in margins:
        op = ">=" if r["kind"] == "min" else "<="
        verdict = "PASS" if r["passed"] else "FAIL"
        print(f"  {verdict}  linear margin {r['metric']} = {_fmt_value(r['value'])} {op} {r['bound']:g} {r['unit']}")
    lo, hi = summary["pass_rate_ci95"]
    print(
        f"{summary['passed']}/{summary['runs']} runs passed (pass rate {summary['pass_rate']:.3f}, 95 % CI {lo:.3f}-{hi:.3f}); "
        f"margins {'PASS' if summary['margins_passed'] else 'FAIL'}"
    )
    if args.monte_carlo:
        print("worst runs (replay with --replay K --seed S):")
        for w in summary["worst"][:5]:
            print(f"  K={w['index']}  slack {w['slack']:.3g}  {w['error'] or ', '.join(w['failed']) or 'all met'}")
    payload = {
        "design": d.name,
        "design_sha256": d.digest,
        "scenario_set": None if args.monte_carlo else args.scenarios,
        "seed": args.seed,
        "monte_carlo": args.monte_carlo,
        "replay": args.replay,
        "results": [{**r, "passed": bool(r["passed"])} for r in results],
        "margins": margins,
        "summary": summary,
    }
    if json_path is not None:
        from .fileio import json_ready

        text = json.dumps(json_ready(payload), indent=2, sort_keys=True) + "\n"
        atomic_write(json_path, lambda fh: fh.write(text))
        print(f"wrote {json_path}")
    if out is not None:
        from .verify import write_campaign_outputs

        for path in write_campaign_outputs(
            d, scenarios, results, margins, summary, label, out, bool(args.monte_carlo), args.replay is not None
        ):
            print(f"wrote {path}")
    return 0 if summary["all_passed"] else 1


def cmd_tune(args) -> int:
    from .tune import tune

    res = tune(
        args.design, args.out, max_evaluations=args.max_evaluations, seed=args.seed, scenarios=args.scenarios, force=args.force
    )
    d = res.design
    print(
        f"tune {d.name}: objective {d.tune['objective']}, {res.evaluations} linear and "
        f"{res.nonlinear_evaluations} nonlinear evaluations"
    )
    if not res.passed:
        print(f"  no candidate met every requirement on the nonlinear model; binding: {', '.join(res.binding[:5])}")
        return 1
    for k, v in res.values.items():
        print(f"  {k:<32} -> {v:.6g}")
    keys = [k for k in res.before if k in res.after]
    print(f"  {'figure':<32} {'before':>12} {'after':>12}")
    for k in keys:
        print(f"  {k:<32} {_fmt_value(res.before[k]):>12} {_fmt_value(res.after[k]):>12}")
    print(f"  objective {_fmt_value(res.objective_before)} -> {_fmt_value(res.objective_after)}")
    print(f"wrote {res.path}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: a bad flag raises :class:`UsageError` instead of printing usage."""

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)", where=self.prog)


def _int_in(low: int, high: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer in [{low:,}, {high:,}], got {text!r}") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low:,}, {high:,}], got {v:,}")
        return v

    return parse


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    from .verify import MAX_MONTE_CARLO

    p = _Parser(prog="remus-control", description="REMUS 100 control-design workbench")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="run an open-loop scenario file")
    s.add_argument("scenario")
    s.add_argument("--vehicle", default=None, help="parameter set name or TOML path (default: the scenario's)")
    s.add_argument("--out", default="out", help="output folder (default: out/)")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("trim", help="trim the nonlinear model")
    s.add_argument("--speed", type=_finite, default=None, help="surge speed u (m/s); default: the 1500 rpm thrust")
    s.add_argument("--thrust", type=_finite, default=None, help="propeller thrust (N), instead of --speed")
    s.add_argument("--vehicle", default="prestero2001", help="parameter set name or TOML path")
    s.add_argument("--yaw-rate", type=_finite, default=0.0, help="steady turn rate (deg/s)")
    s.add_argument("--depth-rate", type=_finite, default=0.0, help="steady depth rate (m/s, positive down)")
    s.add_argument("--depth", type=_finite, default=20.0, help="depth of the trim state (m)")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_trim)

    s = sub.add_parser("linearize", help="linear model about a trim point")
    s.add_argument("--speed", type=_finite, default=1.5, help="trim speed (m/s)")
    s.add_argument("--vehicle", default="prestero2001")
    s.add_argument("--subsystem", choices=("full", "pitch", "yaw"), default="full")
    s.add_argument("--format", choices=("text", "json", "npz"), default="text")
    s.add_argument("--out", default=None, help="file for json/npz output")
    s.set_defaults(func=cmd_linearize)

    s = sub.add_parser("sweep", help="trim and linearise over a range of speeds")
    s.add_argument("--speeds", default="0.5:2.0:0.25", help="START:STOP:STEP or a comma list (m/s)")
    s.add_argument("--vehicle", default="prestero2001")
    s.add_argument("--out", default=None, help="folder for sweep.csv and sweep.png")
    s.set_defaults(func=cmd_sweep)

    s = sub.add_parser("run", help="fly a design's manoeuvre on the nonlinear model")
    s.add_argument("design")
    s.add_argument("--out", default="out", help="output folder (default: out/)")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("report", help="design report(s): HTML, Markdown, metrics.json")
    s.add_argument("target", help="a design file, or a folder of designs (adds the comparison page)")
    s.add_argument("--out", default="reports", help="output folder (default: reports/)")
    s.set_defaults(func=cmd_report)

    s = sub.add_parser("verify", help="closed-loop verification campaign on the nonlinear model (exit 0: all pass)")
    s.add_argument("design")
    s.add_argument("--scenarios", default="default", help="scenario set: nominal, steps, default, seed")
    s.add_argument(
        "--monte-carlo",
        type=_int_in(1, MAX_MONTE_CARLO),
        default=0,
        metavar="N",
        help="N random draws instead of the scenario set",
    )
    s.add_argument("--seed", type=_int_in(0, 2**63 - 1), default=0, help="seed of the Monte Carlo draws")
    s.add_argument(
        "--replay", type=_int_in(0, MAX_MONTE_CARLO - 1), default=None, metavar="K", help="fly Monte Carlo run K again"
    )
    s.add_argument("--jobs", type=_int_in(1, 256), default=1, help="worker processes")
    s.add_argument("--executor", choices=("process", "dask"), default="process")
    s.add_argument("--scheduler", default=None, help="dask scheduler address (with --executor dask)")
    s.add_argument("--json", default=None, metavar="PATH", help="write the results as JSON")
    s.add_argument("--out", default=None, metavar="DIR", help="write histograms (Monte Carlo) or the replayed run")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_verify)

    s = sub.add_parser("tune", help="tune a design's free parameters against its requirements")
    s.add_argument("design")
    s.add_argument("--out", default=None, help="new design file (default: <design>_tuned.toml beside it)")
    s.add_argument(
        "--max-evaluations", type=_int_in(5, 5000), default=None, help="linear-model evaluations (default: the file's)"
    )
    s.add_argument("--seed", type=_int_in(0, 2**32 - 1), default=0)
    s.add_argument("--scenarios", default="steps", help="scenario set of the nonlinear confirmation")
    s.add_argument("--force", action="store_true", help="replace an existing output file")
    s.set_defaults(func=cmd_tune)
    return p


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings on the command line: one line each."""
    text = _one_line(message)
    print(f"remus-control: warning: {text.removeprefix('remus-control: ')}", file=sys.stderr)


def error_line(exc: BaseException) -> str:
    """The one line the CLI prints for an expected failure: ``remus-control: <what> (<where>): <why>``."""
    if isinstance(exc, RemusControlError):
        what, where, why = exc.what, exc.where, exc.why
    elif isinstance(exc, OSError):
        what = "cannot use a file"
        where = exc.filename if exc.filename is not None else None
        why = exc.strerror or str(exc)
    elif isinstance(exc, UnicodeError):
        what, where, why = "not UTF-8 text", None, str(exc)
    else:
        what, where, why = "error", None, str(exc)
    where = f" ({_one_line(where)})" if where else ""
    return f"remus-control: {what}{where}: {_one_line(why)}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``remus-control`` script; returns the exit code (see the module docstring)."""
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("remus-control: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_ERROR  # the reader of our output went away; nothing to say to it
    except (RemusControlError, OSError, UnicodeError) as exc:
        print(error_line(exc), file=sys.stderr)
        return EXIT_ERROR
    except Exception as exc:  # a bug: the only traceback the CLI prints
        traceback.print_exc()
        print(
            f"remus-control: internal error ({type(exc).__name__}): this is a bug in remus-control, not in your input; "
            "please report it on the project's issue tracker with the command line and the traceback above",
            file=sys.stderr,
        )
        return EXIT_BUG
    finally:
        warnings.showwarning = previous


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
