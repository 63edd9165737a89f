"""The commands that write a design's artefacts: a tuned design file, a C export.

Like :mod:`remus_control.commands`: each ``cmd_<name>(args)`` calls the Python API,
prints what a person reads and returns the exit code (0 done, 1 a requirement or check failed).
"""

from __future__ import annotations

from .formatting import format_value

__all__ = ["cmd_tune", "cmd_export"]


def cmd_tune(args) -> int:
    from .executors import available_cores
    from .tune import tune

    res = tune(
        args.design,
        args.out,
        max_evaluations=args.max_evaluations,
        seed=args.seed,
        scenarios=args.scenarios,
        monte_carlo=args.monte_carlo,
        force=args.force,
        jobs=args.jobs if args.jobs is not None else available_cores(),  # the same result with any number
    )
    d = res.design
    print(
        f"tune {d.name}: objective {d.tune['objective']}, {res.evaluations} linear and "
        f"{res.nonlinear_evaluations} nonlinear evaluations, judged on {res.judged_on}"
    )
    if res.start_failed:
        shown = ", ".join(res.start_failed[:6]) + (", ..." if len(res.start_failed) > 6 else "")
        print(f"  the starting design fails its requirements there: {shown}")
    if res.kept_start:
        print(
            f"  the starting design meets every requirement and no candidate beat its objective "
            f"({format_value(res.objective_before)}): nothing written"
        )
        return 0
    if not res.passed:
        print(f"  no candidate met every requirement on the nonlinear model; binding: {', '.join(res.binding[:5])}")
        return 1
    for k, v in res.values.items():
        print(f"  {k:<32} -> {v:.6g}")
    keys = [k for k in res.before if k in res.after]
    print(f"  {'figure':<32} {'before':>12} {'after':>12}")
    for k in keys:
        print(f"  {k:<32} {format_value(res.before[k]):>12} {format_value(res.after[k]):>12}")
    print(f"  objective {format_value(res.objective_before)} -> {format_value(res.objective_after)}")
    print(f"wrote {res.path}")
    return 0


def cmd_export(args) -> int:
    from .designs import load_design
    from .export import export_design
    from .export_check import check_export

    d = load_design(args.design)
    e = export_design(d, args.out)
    print(
        f"wrote {', '.join(str(p) for p in e.files.values())}: {d.name} as C99 "
        f"({len(e.signals)} measured signals: {' '.join(e.signals)}; {e.n_state} controller states)"
    )
    if not args.check:
        return 0
    result = check_export(e)
    print(result.text())
    return 0 if result.passed else 1
