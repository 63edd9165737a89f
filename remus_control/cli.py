"""The ``remus-control`` command line: parses, calls the Python API, maps errors.

Exit codes: 0 done (every requirement met); 1 ran, and a requirement failed (or a
design of a report batch could not be built; it is listed); 2 any expected failure
(bad input, a file that cannot be read or written, no trim, a diverged run), as one
line ``remus-control: <what> (<where>): <why>`` on stderr; 130 interrupted (Ctrl-C); 143 terminated (SIGTERM,
its workers stopped as for Ctrl-C);
3 an unexpected exception, which is a bug: the one case that prints a traceback.
Warnings are one line each, ``remus-control: warning: ...``.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import math
import re
import signal
import sys
import threading
import traceback
import warnings

from .commands import cmd_linearize, cmd_report, cmd_run, cmd_simulate, cmd_sweep, cmd_trim, cmd_verify
from .commands_design import cmd_export, cmd_tune
from .errors import RemusControlError, UsageError
from .reproducibility import one_blas_thread

EXIT_OK, EXIT_FAILED, EXIT_ERROR, EXIT_BUG, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 3, 130, 143


class Terminated(KeyboardInterrupt):
    """A SIGTERM (a batch scheduler's stop, ``kill``) during a command: stopped as Ctrl-C stops it, workers included."""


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


def _seconds_in(low: float, high: float):
    """A number of seconds in ``(low, high]``."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number of seconds in ({low:g}, {high:g}], got {text!r}") from None
        if not low < v <= high:
            raise argparse.ArgumentTypeError(f"must be in ({low:g}, {high:g}] s, got {v:g}")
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
    from .scenarios import MAX_MONTE_CARLO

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
    s.add_argument(
        "--jobs",
        type=_int_in(1, 256),
        default=None,
        help="worker processes (default: one per core): a folder's reports side by side, "
        "or one report's flights, margins and figures",
    )
    s.add_argument("--verdicts", default=None, help="verdicts file of scripts/verdicts.py --json: the comparison page shows them")
    s.add_argument(
        "--rebuild",
        action="store_true",
        help="build every report again (default: a report whose inputs are unchanged since it was built is reused)",
    )
    s.set_defaults(func=cmd_report)

    s = sub.add_parser("verify", help="closed-loop verification campaign on the nonlinear model (exit 0: all pass)")
    s.add_argument("design")
    s.add_argument("--scenarios", default="default", help="scenario set: nominal, steps, envelope, default, seed")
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
    s.add_argument(
        "--jobs",
        type=_int_in(1, 256),
        default=None,
        help="worker processes (default: one per core; --worst-case: 1, since its search's order depends on it)",
    )
    s.add_argument("--executor", choices=("process", "dask"), default="process")
    s.add_argument("--scheduler", default=None, help="dask scheduler address (with --executor dask)")
    s.add_argument(
        "--scheduler-timeout",
        type=_seconds_in(0.0, 600.0),
        default=10.0,
        metavar="S",
        help="seconds to wait for the dask scheduler (default 10)",
    )
    s.add_argument("--json", default=None, metavar="PATH", help="write the results as JSON")
    s.add_argument("--out", default=None, metavar="DIR", help="write histograms (Monte Carlo) or the replayed run")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--strict", action="store_true", help="count INFEASIBLE (no admissible trim) as a failure")
    s.add_argument(
        "--worst-case", action="store_true", help="search the [uncertainty] box for the worst point (exit 1: it fails)"
    )
    s.add_argument("--budget", type=_int_in(10, 100_000), default=200, help="runs the worst-case search may fly (200)")
    s.add_argument("--point", default=None, metavar="JSON", help="fly the worst point of a --worst-case --json file again")
    s.add_argument(
        "--range", action="append", metavar="KEY=LO:HI", help="change an [uncertainty] range, e.g. speed_m_s=1.0:2.5 (repeatable)"
    )
    s.add_argument(
        "--coefficients-only",
        action="store_true",
        help="only the hydrodynamic coefficients uncertain, every other axis at the nominal run (--range still applies)",
    )
    s.add_argument(
        "--speeds",
        default=None,
        metavar="A:B:STEP",
        help="the envelope at these speeds (m/s) instead of the design's; with --scenarios steps: every step at each",
    )
    s.set_defaults(func=cmd_verify)

    s = sub.add_parser("tune", help="tune a design's free parameters against its requirements")
    s.add_argument("design")
    s.add_argument("--out", default=None, help="new design file (default: <design>_tuned.toml beside it)")
    s.add_argument(
        "--max-evaluations", type=_int_in(5, 5000), default=None, help="linear-model evaluations (default: the file's)"
    )
    s.add_argument("--seed", type=_int_in(0, 2**32 - 1), default=0)
    s.add_argument("--scenarios", default="steps", help="scenario set of the nonlinear confirmation (steps, default, ...)")
    s.add_argument("--monte-carlo", type=_int_in(1, 10_000), default=0, metavar="N", help="judge on N Monte Carlo runs instead")
    s.add_argument("--force", action="store_true", help="replace an existing output file")
    s.add_argument(
        "--jobs",
        type=_int_in(1, 256),
        default=None,
        help="worker processes for each candidate's runs (default: one per core; the result is the same)",
    )
    s.set_defaults(func=cmd_tune)

    s = sub.add_parser("export", help="the design's autopilot as self-contained C99 (header, source, README)")
    s.add_argument("design")
    s.add_argument("--out", default="export", help="output folder (default: export/); the files go into <out>/<name>/")
    s.add_argument("--check", action="store_true", help="compile it and require the Python autopilot's commands and trajectory")
    s.set_defaults(func=cmd_export)
    return p


#: Characters a terminal acts on rather than shows (C0 and C1 controls: ESC starts a colour, a title, a cursor move)
#: and the bidirectional overrides that reorder what follows: escaped in every line the command prints of its own.
_UNSHOWN = re.compile("[\x00-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def _one_line(text) -> str:
    """``text`` on one line, with what a terminal would act on (a design file's ``vehicle = "\\u001b[2J"``) escaped."""
    line = " ".join(str(text).split())
    return _UNSHOWN.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), line)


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
    elif isinstance(exc, UnicodeDecodeError):
        what, where, why = "not UTF-8 text", None, str(exc)
    elif isinstance(exc, UnicodeError):
        what, where, why = "cannot encode text", None, str(exc)
    else:
        what, where, why = "error", None, str(exc)
    where = f" ({_one_line(where)})" if where else ""
    return f"remus-control: {what}{where}: {_one_line(why)}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``remus-control`` script; returns the exit code (see the module docstring).

    A command (not ``--help``) leaves this process on one BLAS thread from then on, unless a count was chosen
    (:func:`~remus_control.reproducibility.one_blas_thread`): called from Python, it does so to the caller's process.
    """
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    shown = _printable(sys.stdout)
    restore = _terminate_cleanly()
    try:
        args = build_parser().parse_args(argv)
        one_blas_thread()  # this process is the command's: no BLAS threads spinning beside its workers
        return int(args.func(args) or 0)
    except Terminated:
        print("remus-control: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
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
        shown()
        restore()


def console_main() -> int:
    """The ``remus-control`` script's entry point (and ``python -m remus_control``): :func:`main`, then an exit
    that does not sweep the heap.

    On its way out the interpreter collects garbage several times over every object the command left (a
    verification leaves about 128,000 of them, with python-control, scipy and casadi's models): 0.49 s after the
    last line of ``verify designs/depth_lqr.toml --monte-carlo 1`` in a slow spell, 0.07 s with the freeze
    (``benchmarks/bench_startup.py --before REV``). :func:`gc.freeze` moves them out of the collector's reach
    just before. Everything the command wrote is closed by then (its writers use ``with``, and the interpreter
    still flushes stdout and stderr and runs the ``atexit`` functions: temporary folders are removed); what the
    freeze skips is only the freeing of garbage cycles, which the operating system takes back with the process.
    For the process's exit only: from Python, call :func:`main`, which leaves the collector as it was.
    """
    try:
        return main()
    finally:
        gc.freeze()


def _terminate_cleanly():
    """Make a SIGTERM raise :class:`Terminated` in this (main) thread, so a campaign's workers are stopped and the
    command ends with one line; returns the undo. Before, the command died at once and its pool workers flew on,
    orphaned, until their chunk was done, then each printed a traceback of a broken pipe."""
    if not hasattr(signal, "SIGTERM") or threading.current_thread() is not threading.main_thread():
        return lambda: None

    def stop(signum, frame):
        raise Terminated

    previous = signal.signal(signal.SIGTERM, stop)
    return lambda: signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def _printable(stream):
    """Let ``stream`` print what its encoding cannot show as backslash escapes, as Python's stderr does; returns the undo.

    A design path or name with a letter an ASCII terminal cannot show stopped the command after its
    work was done (``report`` wrote the report, then printing its folder failed: exit 2).
    """
    errors = getattr(stream, "errors", None)
    try:
        stream.reconfigure(errors="backslashreplace")
    except (AttributeError, ValueError, OSError):  # not a text stream we may change
        return lambda: None

    def undo():
        with contextlib.suppress(AttributeError, ValueError, OSError):
            stream.reconfigure(errors=errors)

    return undo


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console_main())
