"""C99 export: the generated autopilot is the verified one, to the bit, and the export stays in its folder."""

import ctypes
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

from remus_control.cli import main
from remus_control.codegen import compiler_available
from remus_control.designs import load_design
from remus_control.errors import ExportError, OutputError
from remus_control.export import c_identifier, export_design
from remus_control.export_check import COMMAND_TOL, TRAJECTORY_TOL, CompiledAutopilot, build_library, check_export

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"
needs_cc = pytest.mark.skipif(compiler_available() is None, reason="no C compiler")
#: What the generated code may call: libm (gcc folds sin+cos into sincos).
LIBM = {"atan2", "sin", "cos", "tan", "sincos", "fmin", "fmax", "fabs", "sqrt", "tanh", "exp", "log", "pow", "floor", "ceil"}


@needs_cc
@pytest.mark.parametrize(
    "name",
    [
        "depth_heading_lqr",  # scheduled on u, Kalman filter, both loops: LQG
        "depth_pid",  # PID with its LQR heading companion and the heading filter
        "depth_hinf",  # a generic discrete LTI controller
        "prestero_ch9_pd",  # the published baseline
    ],
)
def test_export_equals_the_python_autopilot(tmp_path, name):
    e = export_design(load_design(DESIGNS / f"{name}.toml"), tmp_path)
    assert sorted(p.name for p in e.folder.iterdir() if not p.name.startswith(".")) == sorted(
        [f"{e.c_name}.c", f"{e.c_name}.h", "README.md"]
    )
    r = check_export(e)
    assert r.samples >= 600
    assert r.command_error <= COMMAND_TOL, r.text()
    assert r.trajectory_error <= TRAJECTORY_TOL, r.text()
    assert r.passed
    assert set(r.undefined_symbols) <= LIBM, r.undefined_symbols  # no dependency beyond libm
    readme = (e.folder / "README.md").read_text()
    if name == "depth_heading_lqr":
        assert len(r.runs) == 2  # the speed change drives the schedule across its grid
        # the thrust it was verified with is the mission layer's: the README says which law, with its numbers
        v = e.design.vehicle()
        assert f"plus in a dive 0.75 x max(0, (B - W) w_r / u) N, with B - W = {v.B - v.W:.4g} N" in readme
    assert e.design.digest in readme and len(e.design.digest) == 64
    header = (e.folder / f"{e.c_name}.h").read_text()
    for s in e.signals:
        assert re.search(rf"double {s};  /\* (m|m/s|rad|rad/s): ", header), s


@needs_cc
def test_a_changed_gain_fails_the_check(tmp_path):
    """The check can fail: one digit of one gain in the generated C is enough."""
    e = export_design(load_design(DESIGNS / "depth_pid.toml"), tmp_path)
    src = e.folder / f"{e.c_name}.c"
    text = src.read_text()
    m = re.search(r"\n    (-?\d+\.\d+),  /\* \d+: inner\.depth\.kp", text) or re.search(
        r"\n    (-?[1-9]\d*\.\d+),  /\* \d+: ", text
    )
    assert m, "no gain table found"
    src.write_text(text[: m.start(1)] + repr(float(m.group(1)) * 1.001) + text[m.end(1) :])
    r = check_export(e)
    assert not r.passed and r.command_error > COMMAND_TOL


@needs_cc
def test_compiled_step_holds_on_a_non_finite_input_and_resets(tmp_path):
    e = export_design(load_design(DESIGNS / "depth_heading_pid.toml"), tmp_path)
    with tempfile.TemporaryDirectory() as tmp:
        lib, _, _ = build_library(e, compiler_available(), Path(tmp))
        ap = CompiledAutopilot(e, lib)
        y = e.autopilot.trim.x.copy()
        ref = np.array([y[8] + 0.05, y[11] + math.radians(0.5)])  # small: no fin saturates
        first = ap.step(y, ref)
        assert np.all(
            np.abs(first) <= load_design(DESIGNS / "depth_heading_pid.toml").actuator["fin_limit_deg"] * math.pi / 180 + 1e-15
        )
        y_bad = y.copy()
        y_bad[8] = float("nan")
        with pytest.raises(ExportError, match="non-finite"):
            ap.step(y_bad, ref)
        cmd = ap._C()  # noqa: SLF001
        rc = ap._step(ctypes.byref(ap._state), ctypes.byref(ap._m), ctypes.byref(ap._r), ctypes.byref(cmd))  # noqa: SLF001
        assert rc == 1 and [cmd.delta_s, cmd.delta_r] == list(first)  # the last good command is held
        second = ap.step(y, ref)
        ap.reset()
        assert np.array_equal(ap.step(y, ref), first)  # reset: the same first sample again
        assert not np.array_equal(second, first)  # the integrators moved in between


@needs_cc
def test_linear_mpc_exports_with_daqp_inlined_and_no_heap(tmp_path):
    """The MPC's QP is solved in the export by DAQP's own C (inlined), bit for bit the verified solve."""
    e = export_design(load_design(DESIGNS / "heading_mpc.toml"), tmp_path)
    assert sorted(p.name for p in e.folder.iterdir() if not p.name.startswith(".")) == sorted(
        [f"{e.c_name}.c", f"{e.c_name}.h", "README.md", "DAQP-LICENSE.txt"]
    )
    assert e.qps == ((31, 90),)  # N = 30 moves and the slack; 30 rate rows and 2 x 30 soft yaw-rate rows
    assert "MIT License" in (e.folder / "DAQP-LICENSE.txt").read_text()
    r = check_export(e)
    assert r.passed, r.text()
    assert set(r.undefined_symbols) <= LIBM | {"memset"}, r.undefined_symbols  # no malloc/free: the arena
    n, na = e.qps[0]
    m = n + na
    # DAQP 0.5.1's allocations for one QP, in 8-byte cells (its api.c): the arena's peak is exactly this
    exact = 5 * (n + 1) + math.ceil((n + 1) / 2) + (n + 1) * (n + 2) // 2 + 2 * n
    exact += 3 * m + math.ceil(m / 2) + n * na + n * (n + 1) // 2 + n
    assert r.solver_memory[0] == 8 * exact <= r.solver_memory[1], r.solver_memory
    assert "DAQP 0.5.1" in (e.folder / "README.md").read_text()


@needs_cc
def test_a_changed_qp_number_fails_the_mpc_check(tmp_path):
    """The check can fail for an MPC too: one entry of the QP's Hessian, embedded in the C, is enough."""
    e = export_design(load_design(DESIGNS / "depth_mpc.toml"), tmp_path)
    src = e.folder / f"{e.c_name}.c"
    text = src.read_text()
    h = float(e.autopilot.inner.depth.mpc.qp.H[0, 0])  # Kalman filter -> (MPC depth, LQR heading companion)
    literal = f"{h:.16e}"  # how casadi writes its constants
    assert literal in text, "the Hessian's first entry is not in the generated C"
    src.write_text(text.replace(literal, repr(h * 1.01), 1))
    r = check_export(e)
    assert not r.passed and r.command_error > COMMAND_TOL


def test_export_refuses_what_it_cannot_generate_and_says_why(tmp_path, capsys):
    """qpOASES has no C generation in casadi: one line naming the file and key, nothing written."""
    bad = tmp_path / "mpc.toml"
    bad.write_text((DESIGNS / "depth_mpc.toml").read_text().replace('solver = "daqp"', 'solver = "qpoases"'))
    rc = main(["export", str(bad), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "qpOASES" in err and "mpc.toml" in err and "'solver'" in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@needs_cc
def test_nonlinear_mpc_exports_its_condensed_iteration(tmp_path):
    """The NMPC's real-time iteration (linearisation of the 6-DOF model along the shifted guess, condensing,
    DAQP) is one casadi function: its C equals the Python autopilot to the bit."""
    e = export_design(load_design(DESIGNS / "depth_heading_nmpc.toml"), tmp_path)
    assert e.qps == ((60, 80),)  # 2 fins x 20 nodes and 20 slacks; 40 fin-rate rows and 2 x 20 soft pitch rows
    # its Kalman filter follows the speed: the table is in the C, every entry named, and the README says so
    c = (e.folder / f"{e.c_name}.c").read_text()
    assert "filter.at_2.50_m_s.M[0]" in c and "filter.speed_m_s[6]" not in c and "filter.speed_m_s[5]" in c
    assert "estimator_follows_speed" in (e.folder / "README.md").read_text()
    r = check_export(e)
    assert r.passed, r.text()
    assert len(r.runs) == 2  # and through a speed change across the envelope: its thrust and law follow u
    assert set(r.undefined_symbols) <= LIBM | {"memset", "memmove"}, r.undefined_symbols  # libc, gcc emits them
    assert r.solver_memory[0] <= r.solver_memory[1]


def test_export_never_replaces_a_file_it_did_not_write(tmp_path):
    d = load_design(DESIGNS / "depth_pid.toml")
    folder = tmp_path / d.name
    folder.mkdir()
    (folder / "README.md").write_text("my notes")
    with pytest.raises(OutputError):
        export_design(d, tmp_path)
    assert (folder / "README.md").read_text() == "my notes"


def test_export_twice_replaces_its_own_files(tmp_path):
    d = load_design(DESIGNS / "depth_pid.toml")
    a = export_design(d, tmp_path)
    first = {k: p.read_bytes() for k, p in a.files.items()}
    b = export_design(d, tmp_path)
    assert {k: p.read_bytes() for k, p in b.files.items()} == first  # reproducible, byte for byte


def test_c_identifier():
    assert c_identifier("depth-heading lqr") == "depth_heading_lqr"
    assert c_identifier("9lives") == "ap_9lives"
    assert re.fullmatch(r"[a-z_][a-z0-9_]*", c_identifier("Ünïcode ☃ name"))


@needs_cc
def test_cli_export_check(tmp_path, capsys):
    rc = main(["export", str(DESIGNS / "heading_pid.toml"), "--out", str(tmp_path), "--check"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "PASS  heading_pid" in out and "largest command difference C vs Python" in out


def test_a_design_file_name_cannot_break_the_readme_markup(tmp_path):
    """The file name is user data: a backquote in it does not end the README's code span."""
    evil = tmp_path / "a`<b>`.toml"
    evil.write_text((DESIGNS / "heading_pid.toml").read_text())
    e = export_design(load_design(evil), tmp_path / "out")
    readme = (e.folder / "README.md").read_text()
    assert "`a?<b>?.toml`" in readme and "a`<b>`" not in readme
