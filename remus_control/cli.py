"""The ``remus-control`` command line: parses, calls the Python API, maps errors.

Every error of the package's hierarchy becomes one line on stderr and exit code 2
(bad input) or 1 (a run or requirement that failed); no traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import (
    DesignError,
    ParameterError,
    RemusControlError,
    ScenarioError,
)

BAD_INPUT = (ParameterError, ScenarioError, DesignError)


def _print_table(rows: dict, fmt: str = "{:>12.5g}") -> None:
    width = max(len(k) for k in rows)
    for k, v in rows.items():
        text = fmt.format(v) if isinstance(v, float) else str(v)
        print(f"  {k:<{width}}  {text}")


def cmd_simulate(args) -> int:
    from .scenario import load_scenario, run_scenario, summarize

    sc = load_scenario(args.scenario)
    traj = run_scenario(sc, vehicle=args.vehicle)
    out = Path(args.out) / sc.name
    csv_path = traj.to_csv(out / f"{sc.name}.csv")
    png = _save_figure(traj.plot(), out / f"{sc.name}.png")
    print(f"scenario {sc.name}: {len(traj.t) - 1} RK4 steps of {sc.dt:g} s, vehicle {traj.vehicle}")
    _print_table(summarize(traj))
    print(f"wrote {csv_path} and {png}")
    return 0


def _save_figure(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    from .fileio import atomic_write

    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110), mode="wb")
    plt.close(fig)
    return path


def _parse_speeds(text: str) -> np.ndarray:
    try:
        if ":" in text:
            a, b, c = (float(s) for s in text.split(":"))
            return np.round(np.arange(a, b + 0.5 * c, c), 10)
        return np.array([float(s) for s in text.split(",")])
    except ValueError:
        raise ParameterError(f"--speeds: expected START:STOP:STEP or a comma list, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="remus-control", description="REMUS 100 control-design workbench")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="run an open-loop scenario file")
    s.add_argument("scenario")
    s.add_argument("--vehicle", default=None, help="parameter set name or TOML path (default: the scenario's)")
    s.add_argument("--out", default="out", help="output folder (default: out/)")
    s.set_defaults(func=cmd_simulate)
    _add_later_commands(sub)
    return p


def _add_later_commands(sub) -> None:
    """Commands of the trim/linearise, autopilot, report and verify layers."""
    for register in _REGISTRY:
        register(sub)


_REGISTRY: list = []


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``remus-control`` script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BAD_INPUT as exc:
        print(f"remus-control: error: {exc}", file=sys.stderr)
        return 2
    except RemusControlError as exc:
        print(f"remus-control: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("remus-control: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
