"""The method registry: a new method is one class, one registry line and one design file.

The toy method here is defined in the test only: a static heading law
``delta_r = trim - kp * error + kr * r`` run by the generic LTI autopilot. It is
validated, built, flown and reported through the CLI without touching ``designs.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np
import pytest

from remus_control.autopilots import METHODS, LTIAutopilot, Method, Param
from remus_control.cli import main
from remus_control.designs import load_design, method_names
from remus_control.loops import LOOPS

ROOT = Path(__file__).resolve().parents[1]


class ToyMethod(Method):
    """A static heading law: rudder = trim - kp * (psi_ref - psi) + kr * r (it reads the sensors: no filter)."""

    name = "toy"
    estimator = "none"
    parameters = {
        "heading": (
            Param("kp", "float", 0.0, 10.0, None, doc="rad of rudder per rad of heading error"),
            Param("kr_s", "float", 0.0, 10.0, 0.0, attr="kr", doc="rad of rudder per rad/s of yaw rate"),
        )
    }

    @classmethod
    def build(cls, loop, setup, settings):
        K = control.ss([], [], [], [[-settings["kp"], settings["kr"]]], setup.dt, inputs=["error", "r"], outputs=["delta_r"])
        ap = LTIAutopilot(setup.trim, setup.dt, setup.fin_limit, spec=LOOPS[loop], controller=K, method="toy")
        ap.declared, ap.settings = cls.parameters[loop], dict(settings)
        return ap


TOY = """name = "heading_toy"
description = "a static heading law registered by a test"
speed = 1.5
loop = "heading"
method = "toy"
sample_time = 0.1

[heading]
kp = KP
kr_s = 1.0

[manoeuvre]
heading_step_deg = 20.0
duration_s = 40.0

[requirements]
heading_error_deg_max = 0.5
"""


@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setitem(METHODS, "toy", ToyMethod)  # the one registry line
    return ToyMethod


def test_a_method_added_to_the_registry_flies_through_the_cli(toy, tmp_path, capsys):
    path = tmp_path / "heading_toy.toml"
    path.write_text(TOY.replace("KP", "2.0"))
    assert "toy" in method_names()
    d = load_design(path)
    assert d.params["heading"] == {"kp": 2.0, "kr_s": 1.0}
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "toy heading autopilot" in out and "PASS  heading_error_deg" in out
    assert (tmp_path / "out" / "heading_toy" / "heading_toy.csv").exists()
    # the schema, the ranges and the error messages come from the toy's own declaration
    path.write_text(TOY.replace("KP", "99.0"))
    assert main(["run", str(path)]) == 2
    assert "key 'heading.kp' = 99.0 is out of range [0.0, 10.0]" in capsys.readouterr().err
    # a loop the method does not declare is refused by name
    path.write_text(TOY.replace("KP", "2.0").replace('loop = "heading"', 'loop = "depth"').replace("[heading]", "[depth]"))
    assert main(["run", str(path)]) == 2
    assert "method 'toy' has no depth loop (it has: heading)" in capsys.readouterr().err


def test_the_toy_law_is_the_linear_model_the_analysis_sees(toy, tmp_path):
    """linear() of the generic LTI autopilot is exactly the controller given (limits relaxed)."""
    path = tmp_path / "heading_toy.toml"
    path.write_text(TOY.replace("KP", "2.0"))
    ap = load_design(path).build()
    K = ap.linear()
    i_psi_ref, i_psi, i_r = (list(K.input_labels).index(n) for n in ("psi_ref", "psi", "r"))
    row = list(K.output_labels).index("delta_r")
    assert K.D[row, i_psi_ref] == pytest.approx(-2.0) and K.D[row, i_psi] == pytest.approx(2.0)
    assert K.D[row, i_r] == pytest.approx(1.0)
    y = ap.trim.x.copy()
    cmd = ap.step(y, np.array([y[8], y[11] + math.radians(1.0)]))
    assert cmd[1] == pytest.approx(ap.trim.u[1] - 2.0 * math.radians(1.0))


def test_shipped_methods_are_registered():
    assert set(METHODS) >= {"pid", "lqr", "mpc", "prestero-pd", "hinf"}
    for name, method in METHODS.items():
        assert method.name == name and method.loops()
        for loop in method.loops():
            keys = [p.key for p in method.parameters[loop]]
            assert len(keys) == len(set(keys)), (name, loop)
