"""The commands of ``remus-control``: each parses nothing and calls the Python API (the parser is :mod:`cli`).

Each ``cmd_<name>(args)`` checks its inputs and outputs before the work, runs it, and
prints what a person reads; it returns the exit code (0 done, 1 a requirement failed).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from .errors import ArgumentError, ParameterError, UsageError
from .formatting import format_value

#: What ``verify`` keeps of a Monte Carlo run, its JSON included while it is written (bytes): 6.8 kB held and 4.1 kB
#: of JSON a run (``depth_lqr``, 1000 runs, tracemalloc, 2026-12-25), with room for the text being assembled.
KEPT_PER_RUN = 16_000

__all__ = ["cmd_simulate", "cmd_trim", "cmd_linearize", "cmd_sweep", "cmd_run", "cmd_report", "cmd_verify"]


def _print_table(rows: dict, fmt: str = "{:>12.5g}") -> None:
    width = max(len(k) for k in rows)
    for k, v in rows.items():
        text = fmt.format(v) if isinstance(v, float) else str(v)
        print(f"  {k:<{width}}  {text}")


def cmd_simulate(args) -> int:
    from .fileio import OutputFolder
    from .scenario import load_scenario, run_scenario, trajectory_summary

    sc = load_scenario(args.scenario)
    vehicle = _vehicle(args.vehicle) if args.vehicle is not None else None
    out = OutputFolder(args.out).subfolder(sc.name, "simulate")
    traj = run_scenario(sc, vehicle=vehicle)
    csv_path = out.write(f"{sc.name}.csv", traj.csv_text())
    png = out.write(f"{sc.name}.png", _png(traj.plot()))
    print(f"scenario {sc.name}: {len(traj.t) - 1} RK4 steps of {sc.dt:g} s, vehicle {traj.vehicle}")
    _print_table(trajectory_summary(traj))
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
    from .sweep import MAX_SWEEP_POINTS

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


def _system_dict(A, B, C, D, states, inputs, outputs) -> dict:
    """A linear model as the JSON ``remus-control linearize`` prints: matrices, poles, and the zeros to z, theta, psi, r."""
    from .zeros import matrix_zeros

    zeros = {}
    for j, i in enumerate(inputs):
        for k, o in enumerate(outputs):
            if o in ("z", "theta", "psi", "r"):
                siso = matrix_zeros(A, B[:, [j]], C[[k], :], D[[k], :][:, [j]])
                zeros[f"{i}->{o}"] = [[float(z.real), float(z.imag)] for z in siso]
    poles = np.linalg.eigvals(A)
    return {
        "states": list(states),
        "inputs": list(inputs),
        "outputs": list(outputs),
        "A": A.tolist(),
        "B": B.tolist(),
        "C": C.tolist(),
        "D": D.tolist(),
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
    from .linearize import MODEL_NAMES, linear_matrices, loop_matrices
    from .loops import LOOPS
    from .model import INPUT_NAMES, STATE_NAMES
    from .trim import trim

    v = _vehicle(args.vehicle)
    if args.out:
        output_file(args.out, "--out")
    tp = trim(v, args.speed)
    # the matrices of linearize() and decouple(), without python-control's import (about 1.5 s)
    A, B = linear_matrices(v, tp)
    states, inputs = list(STATE_NAMES), list(INPUT_NAMES)
    if args.subsystem != "full":
        spec = LOOPS[next(loop for loop, model in MODEL_NAMES.items() if model == args.subsystem)]
        A, B = loop_matrices(A, B, spec)
        states, inputs = list(spec.states), [spec.fin]
    C, D = np.eye(len(states)), np.zeros((len(states), len(inputs)))
    d = _system_dict(A, B, C, D, states, inputs, states)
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
                A=A,
                B=B,
                C=C,
                D=D,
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
        print(_matrix_text("A", A, d["states"], d["states"]))
        print(_matrix_text("B", B, d["states"], d["inputs"]))
        print(_matrix_text("C", C, d["outputs"], d["states"]))
        print(_matrix_text("D", D, d["outputs"], d["inputs"]))
        print("poles: " + ", ".join(f"{p[0]:+.4f}{p[1]:+.4f}j" for p in d["poles"]))
        for k, zs in d["zeros"].items():
            print(f"zeros {k}: " + (", ".join(f"{z[0]:+.4f}{z[1]:+.4f}j" for z in zs) or "none"))
    return 0


def cmd_sweep(args) -> int:
    from .fileio import OutputFolder
    from .sweep import sweep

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


def cmd_run(args) -> int:
    from .designs import load_design
    from .fileio import OutputFolder
    from .manoeuvre import check_design, design_margins, run_manoeuvre

    d = load_design(args.design)
    out = OutputFolder(args.out).subfolder(d.name, "run")
    res = run_manoeuvre(d)
    m = dict(res.metrics)
    m.update(design_margins(d, res.autopilot).worst)
    csv_path = out.write(f"{d.name}.csv", res.trajectory.csv_text())
    png = out.write(f"{d.name}.png", _png(res.trajectory.plot()))
    print(
        f"design {d.name}: {d.method} {d.loop} autopilot at {d.speed} m/s, sample time {d.sample_time} s; "
        f"manoeuvre: depth step {res.depth_step:+g} m, heading step {math.degrees(res.heading_step):+g} deg, "
        f"{d.manoeuvre['duration_s']:g} s on the nonlinear 6-DOF model"
    )
    for k, v in m.items():
        print(f"  {k:<26} {format_value(v)}")
    rows = check_design(d, m)
    failed = [r for r in rows if not r["passed"]]
    for r in rows:
        op = "<=" if r["kind"] == "max" else ">="
        print(
            f"  {'PASS' if r['passed'] else 'FAIL'}  {r['metric']} = {format_value(r['value'])} {op} {r['bound']:g} {r['unit']}"
        )
    print(f"wrote {csv_path} and {png}")
    return 1 if failed else 0


def cmd_report(args) -> int:
    from .report import build_all, build_report
    from .report.checks import report_verdict

    target = Path(args.target)
    if target.is_dir():  # a folder of designs: one report each and the comparison page
        results = build_all(target, args.out, jobs=args.jobs, verdicts=args.verdicts, rebuild=args.rebuild)
        failed = [r for r in results if r.error]
        for r in results:
            status = "FAILED: " + r.error if r.error else report_verdict(r.metrics)[1]
            print(f"  {r.name:<22} {status}{'  (reused: inputs unchanged)' if r.reused else ''}")
        reused = sum(r.reused for r in results)
        print(
            f"wrote {len(results) - len(failed) - reused} report(s), reused {reused} and wrote {Path(args.out) / 'index.html'}"
            + (" (--rebuild builds every report again)" if reused else "")
        )
        return 1 if failed else 0
    if args.verdicts is not None:
        raise UsageError("is for a folder of designs (the comparison page carries the verdicts)", where="--verdicts")
    from .executors import available_cores

    r = build_report(target, args.out, rebuild=args.rebuild, jobs=args.jobs if args.jobs is not None else available_cores())
    verdict = report_verdict(r.metrics)[1]
    if r.reused:
        print(f"{r.path} is current: its inputs are unchanged since it was built ({verdict}; --rebuild builds it again)")
    else:
        print(f"wrote {r.path}: {verdict}")
    return 0


def _ranges(items) -> dict:
    """``--range KEY=LO:HI`` flags as ``{key: [lo, hi]}`` (checked against the schema by the design)."""
    from .schema import UNCERTAINTY

    out = {}
    for item in items or []:
        key, eq, rng = item.partition("=")
        parts = rng.split(":")
        try:
            lo, hi = (float(v) for v in parts)
        except ValueError:
            raise UsageError(f"expected KEY=LO:HI, got {item!r}", where="--range") from None
        if not eq or key not in UNCERTAINTY or UNCERTAINTY[key][0] != "range":
            keys = ", ".join(k for k, v in UNCERTAINTY.items() if v[0] == "range")
            raise UsageError(f"unknown uncertainty range {key!r} (ranges: {keys})", where=f"--range {item}")
        out[key] = [lo, hi]
    return out


def cmd_verify(args) -> int:
    from .designs import load_design
    from .executors import available_cores, available_memory
    from .fileio import OutputFolder, atomic_write, output_file
    from .scenarios import MonteCarlo, check_set_name, coefficients_only, sample_scenario
    from .verification import SPEED_SETS, verify

    d = load_design(args.design)
    ranges = {**(coefficients_only(d) if args.coefficients_only else {}), **_ranges(args.range)}
    if ranges:
        try:
            d = d.with_uncertainty(ranges)
        except ArgumentError as exc:  # a --range beyond what the schema allows is the command line's fault, not the file's
            raise UsageError(exc.why, where="--range") from None
    if args.executor == "dask" and not args.scheduler:
        raise UsageError("needs --scheduler ADDRESS", where="--executor dask")
    if args.monte_carlo and args.replay is not None:
        raise UsageError("give --monte-carlo N or --replay K, not both", where="--replay")
    if args.point and (args.monte_carlo or args.replay is not None or args.worst_case):
        raise UsageError("flies one stored point: give it without --monte-carlo, --replay and --worst-case", where="--point")
    if args.worst_case:
        return _worst_case(args, d, ranges)
    speeds = [float(v) for v in _parse_speeds(args.speeds)] if args.speeds else None
    if speeds is not None and (args.monte_carlo or args.replay is not None or args.point):
        raise UsageError("goes with a scenario set, not --monte-carlo, --replay or --point", where="--speeds")
    if speeds is not None and args.scenarios not in SPEED_SETS:
        raise UsageError("goes with --scenarios steps, envelope or default", where="--speeds")
    label = replay = None
    if args.point:
        scenarios = [_stored_point(d, args.point)]
        label, replay = f"replay of the worst case in {args.point}", "point"
    elif args.replay is not None:
        scenarios = [sample_scenario(d, args.seed, args.replay)]
        label, replay = f"replay of monte carlo run {args.replay}, seed {args.seed}", args.replay
    elif args.monte_carlo:
        need, have = args.monte_carlo * KEPT_PER_RUN, available_memory()
        if have is not None and need > have:  # refused now, not after hours of flying
            raise UsageError(
                f"keeping every run's result would take about {need / 1e9:.3g} GB, more than the {have / 1e9:.3g} GB "
                "this machine has available; fold the runs as they come with remus_control.executors.iter_campaign "
                "(docs/scale.md)",
                where="--monte-carlo",
            )
        scenarios = MonteCarlo(args.monte_carlo, args.seed)  # verify() draws it from the changed box
    else:
        check_set_name(args.scenarios)  # the flag's own line, before any output is made
        scenarios = args.scenarios
    # every output is checked (and its folder made) before the campaign starts
    json_path = output_file(args.json, "--json") if args.json else None
    out = OutputFolder(args.out) if args.out else None
    if out is not None:
        stem = f"{d.name}_run{args.replay}" if args.replay is not None else f"{d.name}_point" if args.point else None
        out.check(*((f"{stem}.csv", f"{stem}.png") if stem else (f"{d.name}_histograms.png", f"{d.name}_verify.html")))
    result = verify(
        args.design,
        scenarios,
        speeds=speeds,
        ranges=ranges,
        strict=args.strict,
        label=label,
        jobs=args.jobs if args.jobs is not None else available_cores(),  # the same results with any number
        executor=args.executor,
        scheduler=args.scheduler,
        scheduler_timeout=args.scheduler_timeout,
        progress=sys.stderr.isatty() and not args.quiet,
    )
    result = dataclasses.replace(result, seed=args.seed, replay=replay)  # the record names the seed given, and what was replayed
    print(result.table())
    if json_path is not None:
        text = result.to_json()
        atomic_write(json_path, lambda fh: fh.write(text))
        print(f"wrote {json_path}")
    if out is not None:
        from .report.campaign_page import write_campaign_outputs

        written = write_campaign_outputs(result, scenarios, out)
        for path in written:
            print(f"wrote {path}")
        if not written:
            print(f"wrote nothing in {out.path}: the replayed run has no admissible trim, so it was not flown")
    return 0 if result.passed else 1


def _stored_point(d, path: str):
    """The scenario at the worst point a ``verify --worst-case --json`` file holds (``--point``)."""
    from .inputs import read_json
    from .scenarios import scenario_at, uncertainty_box

    data = read_json(path, UsageError, "worst-case JSON")
    try:
        wc = data["worst_case"]
        point, noise_seed = {k: float(v) for k, v in wc["point"].items()}, int(wc["noise_seed"])
    except (KeyError, TypeError, ValueError, AttributeError):
        raise UsageError("is not a worst-case JSON of verify --worst-case --json (no worst_case.point)", where=path) from None
    if data.get("design") != d.name:
        raise UsageError(f"holds a worst case of design {data.get('design')!r}, not of {d.name!r}", where=path)
    missing = sorted({a.name for a in uncertainty_box(d)} - set(point))
    if missing:
        raise UsageError(f"the point lacks {', '.join(missing)}", where=path)
    return scenario_at(d, point, "worst case (stored point)", noise_seed=noise_seed)


def _worst_case(args, d, ranges: dict) -> int:
    """``verify --worst-case``: search the uncertainty box for the worst point; exit 1 when it violates a requirement."""
    from .fileio import OutputFolder, atomic_write, json_ready, output_file
    from .worst_case import worst_case

    if args.monte_carlo or args.replay is not None:
        raise UsageError("searches on its own: give it without --monte-carlo and --replay", where="--worst-case")
    json_path = output_file(args.json, "--json") if args.json else None
    out = OutputFolder(args.out) if args.out else None
    if out is not None:
        out.check(f"{d.name}_worst_case.csv", f"{d.name}_worst_case.png")
    w = worst_case(args.design, budget=args.budget, seed=args.seed, jobs=args.jobs or 1, ranges=ranges)
    print(w.table())
    if json_path is not None:
        text = json.dumps(json_ready({"design": d.name, "design_sha256": d.digest, **w.to_dict()}), indent=2, sort_keys=True)
        atomic_write(json_path, lambda fh: fh.write(text + "\n"))
        print(f"wrote {json_path}")
    if out is not None:
        from .campaign import fly_run
        from .report.campaign_page import replay_title
        from .report.figures import png_bytes
        from .scenarios import scenario_at

        sc = scenario_at(w.design, w.point, "worst case", noise_seed=w.noise_seed)
        run = fly_run(w.design, w.design.build_flown(), sc)
        fig = run.plot()
        fig.suptitle(replay_title(d.name, f"worst case found, margin {w.margin:+.3g} ({w.binding})", w.point), fontsize=8)
        print(f"wrote {out.write(f'{d.name}_worst_case.csv', run.trajectory.csv_text())}")
        print(f"wrote {out.write(f'{d.name}_worst_case.png', png_bytes(fig))}")
    return 0 if w.passed else 1
