"""Bad input, hostile or careless: every case ends in one line and exit 2; nothing is lost or written outside.

Each case runs the CLI in a scratch tree::

    tmp/victim/keep.txt        a folder the user keeps (targets of absolute and ../ names)
    tmp/w1/w2/                 the working directory
    tmp/w1/w2/R/keep.txt       the folder given as --out (the user keeps a file there too)

and asserts: the exit code; exactly one line on stderr, starting ``remus-control:``
and matching the case's pattern; no traceback; every file that existed is byte for
byte as it was; no file was created anywhere (an output folder may be made, empty).
Cases that must fail *before* the work name the function that must not be reached.
"""

from __future__ import annotations

import importlib
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from remus_control.cli import main

ROOT = Path(__file__).resolve().parents[1]
HEADING_PID = (ROOT / "designs/heading_pid.toml").read_text()
DEPTH_MPC = (ROOT / "designs/depth_mpc.toml").read_text()
DEPTH_LQR = (ROOT / "designs/depth_lqr.toml").read_text()
SCENARIO = (ROOT / "designs/scenarios/pitch_up.toml").read_text()
VEHICLE = (ROOT / "remus_control/vehicles/prestero2001.toml").read_text()


def sub(text: str, *pairs: tuple[str, str]) -> str:
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def with_name(name_toml: str, text: str = HEADING_PID) -> str:
    first = text.splitlines()[0]
    assert first.startswith("name = ")
    return text.replace(first, f"name = {name_toml}", 1)


@dataclass
class Case:
    id: str
    argv: list
    files: dict = field(default_factory=dict)
    match: str = ""
    code: int = 2
    forbid: tuple = ()  # "module:function" that must not be reached (the check comes before the work)
    setup: object = None  # setup(tmp, work) for what files cannot say (symlinks, folders)
    needs: str = ""  # a module the case needs (skipped without it)


def _mkdir_user(path: str):
    def setup(tmp: Path, work: Path):
        p = work / path
        p.mkdir(parents=True)
        (p / "mine.txt").write_text("the user's own file\n")

    return setup


def _symlink_loop(tmp: Path, work: Path):
    os.symlink("loop_b.toml", work / "loop_a.toml")
    os.symlink("loop_a.toml", work / "loop_b.toml")


def _file_at(rel: str, text: str = "not a folder\n"):
    def setup(tmp: Path, work: Path):
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        (work / rel).write_text(text)

    return setup


LONG = "x" * 300
DASK = "dask.distributed"

CASES = [
    # --- 1. a design's name used as a path -------------------------------------------------------------
    Case("name-dot-report", ["report", "d.toml", "--out", "R"], {"d.toml": with_name('"."')}, r"key 'name' '\.' is not a valid"),
    Case("name-empty-report", ["report", "d.toml", "--out", "R"], {"d.toml": with_name('""')}, r"key 'name' '' is not a valid"),
    Case("name-absolute-report", ["report", "d.toml", "--out", "R"], {"d.toml": with_name('"{tmp}/victim"')}, r"not a valid"),
    Case("name-dotdot-report", ["report", "d.toml", "--out", "R"], {"d.toml": with_name('"../../x"')}, r"not a valid"),
    Case("name-dotdot-run", ["run", "d.toml", "--out", "R"], {"d.toml": with_name('"../x"')}, r"not a valid"),
    Case(
        "name-dotdot-verify",
        ["verify", "d.toml", "--scenarios", "nominal", "--out", "R"],
        {"d.toml": with_name('"../x"')},
        r"not a valid",
    ),
    Case("name-slash", ["run", "d.toml"], {"d.toml": with_name('"a/b"')}, r"not a valid"),
    Case("name-nul", ["run", "d.toml"], {"d.toml": with_name('"a\\u0000b"')}, r"not a valid"),
    Case("name-300-chars", ["run", "d.toml"], {"d.toml": with_name(f'"{LONG}"')}, r"not a valid name"),
    Case("name-markup", ["run", "d.toml"], {"d.toml": with_name('"<script>x</script>"')}, r"not a valid"),
    Case("name-not-a-string", ["run", "d.toml"], {"d.toml": with_name("3")}, r"key 'name' must be a string"),
    Case(
        "duplicate-names-in-batch",
        ["report", "batch", "--out", "R"],
        {"batch/a.toml": HEADING_PID, "batch/b.toml": HEADING_PID},
        r"two designs are named 'heading_pid': .*a\.toml and .*b\.toml",
        forbid=("remus_control.report:build_report",),
    ),
    Case(
        "report-verdicts-not-json",
        ["report", "batch", "--out", "R", "--verdicts", "v.json"],
        {"batch/a.toml": HEADING_PID, "v.json": "{not json"},
        r"v\.json\): not valid JSON",
        forbid=("remus_control.report:build_report",),
    ),
    Case(
        "report-verdicts-wrong-format",
        ["report", "batch", "--out", "R", "--verdicts", "v.json"],
        {"batch/a.toml": HEADING_PID, "v.json": '{"format": "x", "designs": []}'},
        r"key 'format' must be 'remus-control verdicts 2'",
        forbid=("remus_control.report:build_report",),
    ),
    Case(
        "report-verdicts-bad-record",
        ["report", "batch", "--out", "R", "--verdicts", "v.json"],
        {"batch/a.toml": HEADING_PID, "v.json": '{"format": "remus-control verdicts 2", "designs": [{"design": "a"}]}'},
        r"key 'designs\[0\]\.file_sha256' must be a string",
        forbid=("remus_control.report:build_report",),
    ),
    Case(
        "report-verdicts-for-one-design",
        ["report", "d.toml", "--out", "R", "--verdicts", "v.json"],
        {"d.toml": HEADING_PID, "v.json": "{}"},
        r"--verdicts\): is for a folder of designs",
        forbid=("remus_control.report:build_report",),
    ),
    Case(
        "report-over-users-folder",
        ["report", "d.toml", "--out", "R"],
        {"d.toml": HEADING_PID},
        r"R/heading_pid\): exists and was not made by remus-control",
        setup=_mkdir_user("R/heading_pid"),
        forbid=("remus_control.report.compute:compute_report",),
    ),
    Case(
        "report-batch-over-users-index",
        ["report", "batch", "--out", "R"],
        {"batch/a.toml": HEADING_PID},
        r"R/index\.html\): exists and was not written by remus-control",
        setup=_file_at("R/index.html", "<html>the user's page</html>\n"),
        forbid=("remus_control.report:build_report",),
    ),
    Case(
        "run-over-users-folder",
        ["run", "d.toml", "--out", "R"],
        {"d.toml": HEADING_PID},
        r"R/heading_pid\): exists and was not made by remus-control",
        setup=_mkdir_user("R/heading_pid"),
        forbid=("remus_control.manoeuvre:run_manoeuvre",),
    ),
    Case(
        "sweep-over-users-csv",
        ["sweep", "--speeds", "1.5", "--out", "R"],
        {},
        r"R/sweep\.csv\): exists and was not written by remus-control",
        setup=_file_at("R/sweep.csv", "my,data\n"),
        forbid=("remus_control.sweep:sweep",),
    ),
    Case(
        "verify-over-users-page",
        ["verify", "d.toml", "--scenarios", "nominal", "--out", "R"],
        {"d.toml": HEADING_PID},
        r"heading_pid_verify\.html\): exists and was not written",
        setup=_file_at("R/heading_pid_verify.html", "mine\n"),
        forbid=("remus_control.executors:run_campaign",),
    ),
    Case(
        "scenario-name-dotdot",
        ["simulate", "s.toml", "--out", "R"],
        {"s.toml": SCENARIO.replace('name = "pitch_up"', 'name = "../x"')},
        r"bad scenario file .*key 'name' '\.\./x' is not a valid",
    ),
    Case(
        "vehicle-name-markup",
        ["trim", "--speed", "1.5", "--vehicle", "v.toml"],
        {"v.toml": VEHICLE.replace('name = "prestero2001"', 'name = "$\\\\frac{a}{b}$"')},
        r"key 'name' .* is not a valid name",
    ),
    # --- 4. the OSError family, decoding, cycles ---------------------------------------------------------
    Case("design-is-a-folder", ["run", "R"], {}, r"bad design \(R\): is a folder"),
    Case("design-missing", ["run", "nosuch.toml"], {}, r"bad design \(nosuch\.toml\): no such design file"),
    Case(
        "design-symlink-loop",
        ["run", "loop_a.toml"],
        {},
        r"cannot read the design file: Too many levels of symbolic links",
        setup=_symlink_loop,
    ),
    Case("design-name-too-long", ["run", f"{LONG}.toml"], {}, r"cannot read the design file: File name too long"),
    Case("design-not-utf8", ["run", "d.toml"], {"d.toml": b'name = "a\xff"\n'}, r"not a UTF-8 text file"),
    Case("design-not-toml", ["run", "d.toml"], {"d.toml": "name = [\n"}, r"not valid TOML"),
    Case("design-path-nul", ["run", "d\0.toml"], {}, r"cannot contain a NUL character"),
    Case("vehicle-not-utf8", ["trim", "--speed", "1.5", "--vehicle", "v.toml"], {"v.toml": b"\xfe\xff"}, r"not a UTF-8"),
    Case("vehicle-not-toml", ["trim", "--speed", "1.5", "--vehicle", "v.toml"], {"v.toml": "x = = 1"}, r"not valid TOML"),
    Case(
        "vehicle-base-cycle",
        ["trim", "--speed", "1.5", "--vehicle", "a.toml"],
        {"a.toml": 'base = "b.toml"\n[parameters]\n', "b.toml": 'base = "a.toml"\n[parameters]\n'},
        r"key 'base' makes a cycle: .*a\.toml -> .*b\.toml -> .*a\.toml",
    ),
    Case(
        "vehicle-base-self",
        ["trim", "--speed", "1.5", "--vehicle", "a.toml"],
        {"a.toml": 'base = "a.toml"\n[parameters]\n'},
        r"makes a cycle",
    ),
    Case("vehicle-is-a-folder", ["trim", "--speed", "1.5", "--vehicle", "R"], {}, r"unknown vehicle 'R'|is a folder"),
    Case("vehicle-unknown-trim", ["trim", "--speed", "1.5", "--vehicle", "nosuch"], {}, r"\(--vehicle nosuch\): unknown vehicle"),
    Case(
        "vehicle-unknown-simulate",
        ["simulate", "s.toml", "--vehicle", "nosuch", "--out", "R"],
        {"s.toml": SCENARIO},
        r"\(--vehicle nosuch\): unknown vehicle 'nosuch'",
    ),
    Case(
        "scenario-vehicle-unknown",
        ["simulate", "s.toml", "--out", "R"],
        {"s.toml": sub(SCENARIO, ('vehicle = "prestero2001"', 'vehicle = "nosuch"'))},
        r"key 'vehicle': unknown vehicle 'nosuch'",
    ),
    Case("scenario-not-utf8", ["simulate", "s.toml"], {"s.toml": b"\x80"}, r"not a UTF-8"),
    Case("scenario-is-a-folder", ["simulate", "R"], {}, r"is a folder"),
    Case(
        "out-is-a-file-run",
        ["run", "d.toml", "--out", "f.txt"],
        {"d.toml": HEADING_PID, "f.txt": "x"},
        r"\(--out f\.txt\): exists and is not a folder",
    ),
    Case(
        "out-is-a-file-report",
        ["report", "d.toml", "--out", "f.txt"],
        {"d.toml": HEADING_PID, "f.txt": "x"},
        r"exists and is not a folder",
    ),
    Case("out-is-a-file-sweep", ["sweep", "--speeds", "1.5", "--out", "f.txt"], {"f.txt": "x"}, r"exists and is not a folder"),
    Case(
        "out-is-a-file-verify",
        ["verify", "d.toml", "--scenarios", "nominal", "--out", "f.txt"],
        {"d.toml": HEADING_PID, "f.txt": "x"},
        r"exists and is not a folder",
        forbid=("remus_control.executors:run_campaign",),
    ),
    Case(
        "out-under-a-file",
        ["run", "d.toml", "--out", "f.txt/sub"],
        {"d.toml": HEADING_PID, "f.txt": "x"},
        r"cannot use the output folder",
    ),
    Case(
        "out-not-creatable",
        ["run", "d.toml", "--out", "/proc/remus-control-test"],
        {"d.toml": HEADING_PID},
        r"cannot use the output folder",
    ),
    Case(
        "json-is-a-folder",
        ["verify", "d.toml", "--monte-carlo", "10", "--json", "R"],
        {"d.toml": HEADING_PID},
        r"\(--json R\): is a folder",
        forbid=("remus_control.executors:run_campaign",),
    ),
    Case(
        "json-under-a-file",
        ["verify", "d.toml", "--monte-carlo", "10", "--json", "f.txt/out.json"],
        {"d.toml": HEADING_PID, "f.txt": "x"},
        r"--json f\.txt/out\.json",
        forbid=("remus_control.executors:run_campaign",),
    ),
    Case(
        "json-not-writable",
        ["verify", "d.toml", "--monte-carlo", "10", "--json", "/proc/remus.json"],
        {"d.toml": HEADING_PID},
        r"--json /proc/remus\.json",
        forbid=("remus_control.executors:run_campaign",),
    ),
    Case(
        "linearize-out-is-a-folder",
        ["linearize", "--format", "npz", "--out", "R"],
        {},
        r"\(--out R\): is a folder",
        forbid=("remus_control.trim:trim",),
    ),
    Case(
        "export-over-a-user-file",
        ["export", "d.toml", "--out", "R"],
        {"d.toml": HEADING_PID},
        r"not (made|written) by remus-control",
        setup=_file_at("R/heading_pid/README.md", "the user's notes\n"),
    ),
    Case("export-out-is-a-file", ["export", "d.toml", "--out", "f.txt"], {"d.toml": HEADING_PID, "f.txt": "x"}, r"not a folder"),
    Case(
        "export-mpc-qpoases",
        ["export", "d.toml", "--out", "R"],
        {"d.toml": DEPTH_MPC.replace('solver = "daqp"', 'solver = "qpoases"')},
        r"cannot generate C for \(qpOASES\)",
    ),
    Case("export-name-dotdot", ["export", "d.toml", "--out", "R"], {"d.toml": with_name('"../x"')}, r"not a valid"),
    Case("tune-out-is-a-folder", ["tune", "d.toml", "--out", "R"], {"d.toml": DEPTH_LQR}, r"exists; choose another --out"),
    Case(
        "tune-out-exists",
        ["tune", "d.toml", "--out", "f.toml"],
        {"d.toml": DEPTH_LQR, "f.toml": "x"},
        r"\(f\.toml\): exists; choose another",
    ),
    Case(
        "tune-out-under-a-file",
        ["tune", "d.toml", "--out", "f.txt/t.toml"],
        {"d.toml": DEPTH_LQR, "f.txt": "x"},
        r"--out f\.txt/t\.toml",
    ),
    Case(
        "tune-no-section",
        ["tune", "d.toml", "--out", "t.toml"],
        {"d.toml": HEADING_PID.split("[tune]")[0]},
        r"no \[tune\] section",
    ),
    # --- flags ---------------------------------------------------------------------------------------------
    Case("sweep-step-zero", ["sweep", "--speeds", "0.5:2:0"], {}, r"\(--speeds 0\.5:2:0\): STEP must be > 0"),
    Case("sweep-stop-below-start", ["sweep", "--speeds", "2:1:0.5"], {}, r"STOP \(1\) must not be below START \(2\)"),
    Case("sweep-too-many", ["sweep", "--speeds", "0.5:2:1e-9"], {}, r"1,500,000,001 speeds; at most 1000"),
    Case("sweep-garbage", ["sweep", "--speeds", "abc"], {}, r"expected START:STOP:STEP or a comma list"),
    Case("sweep-empty-entry", ["sweep", "--speeds", "1,,2"], {}, r"expected START:STOP:STEP"),
    Case("sweep-negative", ["sweep", "--speeds=-1,1"], {}, r"every speed must be a finite number > 0"),
    Case("sweep-inf", ["sweep", "--speeds", "0.5:inf:0.5"], {}, r"must be finite|three finite numbers"),
    Case("sweep-four-parts", ["sweep", "--speeds", "1:2:3:4"], {}, r"three finite numbers"),
    Case(
        "verify-seed-negative", ["verify", "d.toml", "--seed", "-1"], {"d.toml": HEADING_PID}, r"argument --seed: must be in \[0,"
    ),
    Case(
        "verify-replay-negative",
        ["verify", "d.toml", "--replay", "-1"],
        {"d.toml": HEADING_PID},
        r"argument --replay: must be in",
    ),
    Case(
        "verify-jobs-zero",
        ["verify", "d.toml", "--jobs", "0"],
        {"d.toml": HEADING_PID},
        r"argument --jobs: must be in \[1, 256\]",
    ),
    Case(
        "verify-mc-negative",
        ["verify", "d.toml", "--monte-carlo", "-5"],
        {"d.toml": HEADING_PID},
        r"--monte-carlo: must be in \[1,",
    ),
    Case(
        "verify-mc-huge",
        ["verify", "d.toml", "--monte-carlo", "100000000"],
        {"d.toml": HEADING_PID},
        r"must be in \[1, 10,000,000\]",
    ),
    Case("verify-mc-not-int", ["verify", "d.toml", "--monte-carlo", "1e3"], {"d.toml": HEADING_PID}, r"must be an integer"),
    Case(
        "verify-range-beyond-schema",  # the flag's fault, not the file's: named as the command line's
        ["verify", "d.toml", "--monte-carlo", "5", "--range", "speed_m_s=0.05:0.1"],
        {"d.toml": HEADING_PID},
        r"bad command line \(--range\): key 'uncertainty.speed_m_s' = \[0.05, 0.1\] is outside \[0.3, 3.0\]",
        forbid=("remus_control.executors:iter_campaign",),
    ),
    Case(
        "worst-case-range-beyond-schema",
        ["verify", "d.toml", "--worst-case", "--budget", "10", "--range", "current_m_s=0:3"],
        {"d.toml": HEADING_PID},
        r"bad command line \(--range\): key 'uncertainty.current_m_s'",
        forbid=("remus_control.worst_case:worst_case",),
    ),
    Case(
        "verify-mc-and-replay", ["verify", "d.toml", "--monte-carlo", "5", "--replay", "1"], {"d.toml": HEADING_PID}, r"not both"
    ),
    Case(
        "verify-unknown-set",
        ["verify", "d.toml", "--scenarios", "nosuch"],
        {"d.toml": HEADING_PID},
        r"\(--scenarios\): unknown scenario set 'nosuch'",
    ),
    Case(
        "verify-dask-no-scheduler",
        ["verify", "d.toml", "--executor", "dask"],
        {"d.toml": HEADING_PID},
        r"\(--executor dask\): needs --scheduler",
    ),
    Case(
        "verify-dask-garbage-scheduler",
        ["verify", "d.toml", "--scenarios", "nominal", "--executor", "dask", "--scheduler", "nonsense://x:y:z"],
        {"d.toml": HEADING_PID},
        r"\(--scheduler nonsense://x:y:z\): cannot reach a dask scheduler",
        needs=DASK,
    ),
    Case(
        "verify-dask-unreachable-scheduler",
        ["verify", "d.toml", "--scenarios", "nominal", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1"]
        + ["--scheduler-timeout", "1"],
        {"d.toml": HEADING_PID},
        r"\(--scheduler tcp://127\.0\.0\.1:1\): cannot reach a dask scheduler there: Timed out",
        needs=DASK,
    ),
    Case(
        "verify-dask-timeout-negative",
        ["verify", "d.toml", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "-2"],
        {"d.toml": HEADING_PID},
        r"--scheduler-timeout: must be in \(0, 600\] s, got -2",
    ),
    Case(
        "tune-evaluations-negative",
        ["tune", "d.toml", "--max-evaluations", "-3"],
        {"d.toml": DEPTH_LQR},
        r"--max-evaluations: must be in \[5, 5,000\]",
    ),
    Case("argparse-unknown-command", ["frobnicate"], {}, r"invalid choice: 'frobnicate'"),
    Case("argparse-missing-argument", ["run"], {}, r"the following arguments are required: design"),
    Case("argparse-unknown-flag", ["trim", "--sped", "1.5"], {}, r"unrecognized arguments: --sped"),
    Case("argparse-not-a-number", ["trim", "--speed", "fast"], {}, r"argument --speed: must be a number, got 'fast'"),
    Case("argparse-bad-choice", ["linearize", "--format", "xml"], {}, r"invalid choice: 'xml'"),
    Case("trim-speed-inf", ["trim", "--speed", "inf"], {}, r"argument --speed: must be finite"),
    Case("trim-speed-nan", ["trim", "--speed", "nan"], {}, r"must be finite"),
    Case("trim-speed-zero", ["trim", "--speed", "0"], {}, r"bad argument \(speed\): must be in \(0, 10\]"),
    Case("trim-speed-negative", ["trim", "--speed=-1"], {}, r"must be in \(0, 10\]"),
    Case("trim-speed-and-thrust", ["trim", "--speed", "1.5", "--thrust", "3"], {}, r"give speed or thrust, not both"),
    Case(
        "trim-none-exists", ["trim", "--speed", "1.0"], {}, r"no trim: no trim for speed 1\.0 m/s, .*: delta_s beyond fin limit"
    ),
    Case("trim-thrust-too-much", ["trim", "--thrust", "50"], {}, r"\(thrust\): must be in \(0, 10\.7\]"),
    Case("trim-yaw-rate-huge", ["trim", "--speed", "1.5", "--yaw-rate", "1e6"], {}, r"\(yaw_rate\): must be in"),
    Case("linearize-no-trim", ["linearize", "--speed", "0.2"], {}, r"no trim"),
    # --- 8. design validation --------------------------------------------------------------------------------
    Case(
        "design-Q-inf",
        ["run", "d.toml"],
        {"d.toml": sub(DEPTH_LQR, ("Q = [2.0,", "Q = [inf,"))},
        r"key 'depth\.Q': weights must be finite",
    ),
    Case(
        "design-R-inf",
        ["run", "d.toml"],
        {"d.toml": sub(DEPTH_LQR, ("R = 1.47", "R = inf"))},
        r"key 'depth\.R' must be a finite number",
    ),
    Case(
        "design-S-inf", ["run", "d.toml"], {"d.toml": sub(DEPTH_MPC, ("S = 10.4", "S = inf"))}, r"key 'depth\.S' must be a finite"
    ),
    Case(
        "design-soft-weight-inf",
        ["run", "d.toml"],
        {"d.toml": sub(DEPTH_MPC, ("soft_weight = 1e4", "soft_weight = inf"))},
        r"soft_weight' must be a finite",
    ),
    Case(
        "design-speed-nan",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ("speed = 1.5", "speed = nan"))},
        r"key 'speed' must be a finite",
    ),
    Case(
        "design-requirement-nan",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ("[requirements]", "[requirements]\nroll_excursion_deg_max = nan"))},
        r"requirements\.roll_excursion_deg_max' must be a finite number",
    ),
    Case(
        "design-requirement-inf",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ("[requirements]", "[requirements]\nroll_excursion_deg_max = inf"))},
        r"must be a finite number",
    ),
    Case(
        "design-requirement-string",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ("[requirements]", '[requirements]\nroll_excursion_deg_max = "ten"'))},
        r"must be a finite number",
    ),
    Case(
        "design-sample-time-negative",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ("sample_time = 0.1", "sample_time = -1"))},
        r"sample_time' = -1\.0 is out of range",
    ),
    Case("design-unknown-key", ["run", "d.toml"], {"d.toml": "colour = 1\n" + HEADING_PID}, r"unknown key 'colour'"),
    Case(
        "design-unknown-method",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ('method = "pid"', 'method = "magic"'))},
        r"key 'method' = 'magic'; allowed",
    ),
    Case(
        "design-section-not-table",
        ["run", "d.toml"],
        {"d.toml": HEADING_PID.replace("[actuator]", "actuator = 3\n[x_actuator]")},
        r"unknown key|must be a table",
    ),
    Case(
        "design-vehicle-unknown",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ('vehicle = "prestero2001"', 'vehicle = "nosuch"'))},
        r"key 'vehicle': unknown vehicle 'nosuch'",
    ),
    Case(
        "design-Q-wrong-length",
        ["run", "d.toml"],
        {"d.toml": sub(DEPTH_LQR, ("Q = [2.0,", "Q = ["))},
        r"must be a list of 5 numbers",
    ),
    Case(
        "design-tune-evaluations",
        ["tune", "d.toml"],
        {"d.toml": sub(DEPTH_LQR, ("max_evaluations = 80", "max_evaluations = -3"))},
        r"tune\.max_evaluations' must be an integer in \[5, 5000\]",
    ),
    Case(
        "design-tune-range-inverted",
        ["tune", "d.toml"],
        {"d.toml": sub(DEPTH_LQR, ('"depth.R" = [1.0, 100.0]', '"depth.R" = [100.0, 1.0]'))},
        r"low < high",
    ),
    Case(
        "design-tune-index-out-of-range",
        ["tune", "d.toml"],
        {"d.toml": sub(DEPTH_LQR, ('"depth.Q[1]"', '"depth.Q[9]"'))},
        r"index out of range",
    ),
    Case(
        "design-fin-limit-above-vehicle",
        ["run", "d.toml"],
        {"d.toml": sub(HEADING_PID, ("fin_limit_deg = 13.6", "fin_limit_deg = 30.0"))},
        r"fin_limit_deg' = 30\.0 is out of range",
    ),
    # --- vehicle validation ------------------------------------------------------------------------------------
    Case(
        "vehicle-buoyancy-absurd",
        ["trim", "--speed", "1.5", "--vehicle", "v.toml"],
        {"v.toml": 'base = "prestero2001"\n[parameters]\nB = 3000.0\n'},
        r"B / W = 3000 / 299 = 10\.033 is outside \[0\.9, 1\.1\]",
    ),
    Case(
        "vehicle-weight-negative",
        ["trim", "--speed", "1.5", "--vehicle", "v.toml"],
        {"v.toml": 'base = "prestero2001"\n[parameters]\nW = -1.0\n'},
        r"'W' must be > 0",
    ),
    Case(
        "vehicle-unknown-parameter",
        ["trim", "--speed", "1.5", "--vehicle", "v.toml"],
        {"v.toml": 'base = "prestero2001"\n[parameters]\nFoo = 1.0\n'},
        r"unknown parameter 'Foo'",
    ),
    Case(
        "vehicle-gravity",
        ["trim", "--speed", "1.5", "--vehicle", "v.toml"],
        {"v.toml": 'base = "prestero2001"\n[parameters]\ng = 1.62\n'},
        r"'g' = 1\.62 m/s\^2 is outside",
    ),
    # --- scenario validation -------------------------------------------------------------------------------------
    # the two kinds of TOML file, each given to the other's command: which file it is, and which command takes it
    Case(
        "design-to-simulate", ["simulate", "d.toml"], {"d.toml": HEADING_PID}, r"is an autopilot design file, .*remus-control run"
    ),
    Case("scenario-to-run", ["run", "s.toml"], {"s.toml": SCENARIO}, r"is an open-loop scenario file, .*remus-control simulate"),
    Case("scenario-to-verify", ["verify", "s.toml"], {"s.toml": SCENARIO}, r"is an open-loop scenario file"),
    Case(
        "scenario-dt-zero",
        ["simulate", "s.toml"],
        {"s.toml": sub(SCENARIO, ("dt = 0.01", "dt = 0.0"))},
        r"key 'dt' must be in \(0, 0\.1\]",
    ),
    Case(
        "scenario-duration-inf",
        ["simulate", "s.toml"],
        {"s.toml": sub(SCENARIO, ("duration = 10.0", "duration = inf"))},
        r"key 'duration' must be a finite number",
    ),
    Case(
        "scenario-fin-beyond-limit",
        ["simulate", "s.toml"],
        {"s.toml": sub(SCENARIO, ("delta_s_deg = -4.0", "delta_s_deg = -40.0"))},
        r"beyond the fin limit",
    ),
    Case(
        "scenario-initial-not-table",
        ["simulate", "s.toml"],
        {"s.toml": sub(SCENARIO, ("[initial]", "initial = 3\n[x_initial]"))},
        r"unknown key|must be a table",
    ),
]


def _snapshot(root: Path) -> dict:
    out = {}
    for dirpath, _dirs, files in os.walk(root, followlinks=False):
        for f in files:
            p = Path(dirpath) / f
            out[str(p.relative_to(root))] = p.read_bytes() if not p.is_symlink() else b"->" + os.readlink(p).encode()
    return out


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_and_loses_nothing(case, tmp_path, capsys, monkeypatch):
    if case.needs:
        pytest.importorskip(case.needs)
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("the user's data\n")
    work = tmp_path / "w1" / "w2"
    (work / "R").mkdir(parents=True)
    (work / "R" / "keep.txt").write_text("kept in R\n")
    for rel, content in case.files.items():
        p = work / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content.replace("{tmp}", str(tmp_path)))
    if case.setup:
        case.setup(tmp_path, work)
    for target in case.forbid:
        module, _, fn = target.partition(":")

        def reached(*a, _t=target, **k):
            raise AssertionError(f"{_t} was reached: the check must come before the work")

        monkeypatch.setattr(importlib.import_module(module), fn, reached)
    before = _snapshot(tmp_path)
    monkeypatch.chdir(work)
    code = main([a.replace("{tmp}", str(tmp_path)) for a in case.argv])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == case.code, (code, captured.err)
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("remus-control: "), lines[0]
    assert re.search(case.match, lines[0]), lines[0]
    after = _snapshot(tmp_path)
    assert {k: v for k, v in after.items() if k in before} == before, "a file that existed was changed or removed"
    assert sorted(set(after) - set(before)) == [], "a file was written by a command that failed"


def test_the_corpus_covers_each_class_of_the_issue():
    """At least 60 cases, and every class of the hardening issue has some."""
    assert len(CASES) >= 60
    ids = " ".join(c.id for c in CASES)
    for word in ("name-", "duplicate", "over-users", "not-utf8", "cycle", "symlink", "too-long", "is-a-file", "json-",
                 "sweep-", "seed", "replay", "dask", "argparse-", "inf", "nan", "buoyancy", "tune-evaluations"):  # fmt: skip
        assert word in ids, word


@pytest.mark.parametrize("available, refused", [(10**9, True), (10**12, False), (None, False)])
def test_a_monte_carlo_too_big_to_keep_is_refused_before_it_flies(available, refused, capsys, monkeypatch):
    """``verify --monte-carlo N`` keeps every run (about 11 kB each, its JSON included): a campaign whose results
    exceed the machine's available memory is one line before any run, not an out-of-memory kill hours later.
    Where the machine does not say (None), nothing is refused."""
    import remus_control.executors as executors
    import remus_control.verification as verification

    monkeypatch.setattr(executors, "available_memory", lambda: available)

    class Started(BaseException):  # not an Exception: main() does not map it to a line
        pass

    def flown(*a, **k):
        raise Started

    monkeypatch.setattr(verification, "verify", flown)
    if refused:
        assert main(["verify", str(ROOT / "designs/depth_lqr.toml"), "--monte-carlo", "100000"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "bad command line (--monte-carlo): keeping every run's result would take about 1.6 GB" in err[0]
        assert "more than the 1 GB this machine has available" in err[0] and "iter_campaign" in err[0]
    else:
        with pytest.raises(Started):
            main(["verify", str(ROOT / "designs/depth_lqr.toml"), "--monte-carlo", "100000"])


@pytest.mark.parametrize(
    "value, shown",
    [
        ("\\u001b[2J\\u001b]0;owned\\u0007/x.toml", r"\x1b[2J\x1b]0;owned\x07/x.toml"),  # clear screen, set the title
        ("safe\\u202egnp.toml", r"safe\u202egnp.toml"),  # a right-to-left override: 'safe' then the rest reversed
    ],
)
def test_a_design_files_text_cannot_drive_the_terminal(value, shown, tmp_path, capsys, monkeypatch):
    """A path in a design file reaches the error line as it is: its escape sequences are printed escaped, not acted on."""
    text = HEADING_PID.replace('vehicle = "prestero2001"', f'vehicle = "{value}"')
    assert text != HEADING_PID
    (tmp_path / "d.toml").write_text(text)
    monkeypatch.chdir(tmp_path)
    assert main(["run", "d.toml"]) == 2
    err = capsys.readouterr().err
    assert f"key 'vehicle': {shown}: no such vehicle file" in err, err
    assert not re.search("[\x00-\x09\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]", err), repr(err)
