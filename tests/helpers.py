"""Helpers shared by the tests (states the thesis used, random states away from the model's kinks, edited design copies)."""

import math
import re
from pathlib import Path

import numpy as np


def thesis_x0():
    """The thesis's initial conditions: u = 1.54 m/s, phi = -5 deg, rest zero."""
    x0 = np.zeros(12)
    x0[0] = 1.54
    x0[9] = math.radians(-5.0)
    return x0


def random_states(rng, n):
    """States well away from zero in every velocity (away from the kinks of x|x|)."""
    xs = []
    for _ in range(n):
        x = np.empty(12)
        x[0] = rng.uniform(0.8, 2.0)
        x[1:3] = rng.uniform(0.05, 0.3, 2) * rng.choice([-1, 1], 2)
        x[3:6] = rng.uniform(0.05, 0.4, 3) * rng.choice([-1, 1], 3)
        x[6:9] = rng.uniform(-10, 10, 3)
        x[9] = rng.uniform(-0.5, 0.5)
        x[10] = rng.uniform(-0.6, 0.6)
        x[11] = rng.uniform(-3, 3)
        xs.append(x)
    return xs


def edited_copy(path: Path, folder: Path, pattern: str, replacement: str) -> Path:
    """``path`` written into ``folder`` under its own name with the one line matching ``pattern`` (a multi-line regex)
    replaced; fails if it does not match exactly once."""
    text, n = re.subn(pattern, replacement, Path(path).read_text())
    assert n == 1, (pattern, n)
    out = Path(folder) / Path(path).name
    out.write_text(text)
    return out


def assert_same_flight(design_file, rewrites, **manoeuvre):
    """The shipped design's manoeuvre in its compiled loop (all of ``codegen.REWRITES``), every run replayed on a loop of
    the same body compiled with ``rewrites`` alone: the same states, outputs and iterations, byte for byte."""
    from remus_control.closedloop import prepare
    from remus_control.codegen import Loop
    from remus_control.designs import load_design
    from remus_control.manoeuvre import run_manoeuvre

    d = load_design(design_file)
    autopilot = d.build_flown()
    loop = prepare(autopilot)
    with loop.recorded() as seen:
        run_manoeuvre(d, autopilot=autopilot, **manoeuvre)
    other = Loop(loop.body, rewrites=rewrites)
    assert seen and loop.is_compiled and other.is_compiled
    for args in seen:
        a, b = loop.run(*args), other.run(*args)
        assert a[2] == b[2] and a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
