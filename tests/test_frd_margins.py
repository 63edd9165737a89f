"""The vectorised FRD margins (remus_control/frd_margins.py): python-control's ``stability_margins`` to the last bit,
its ``disk_margins`` to rounding."""

import warnings
from pathlib import Path

import control
import numpy as np
import pytest

from remus_control.analysis import frequency_response, loop_grid
from remus_control.designs import load_design
from remus_control.frd_margins import disk_margins_frd, stability_margins_frd
from remus_control.manoeuvre import design_margins

ROOT = Path(__file__).resolve().parents[1]
H = 0.1


def _python_control(Lw, w):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return control.stability_margins(control.frd(Lw, w, dt=H), returnall=True)


def _same(Lw, w):
    ref, mine = _python_control(Lw, w), stability_margins_frd(Lw, w)
    for a, b in zip(ref, mine):
        np.testing.assert_array_equal(np.atleast_1d(a), np.atleast_1d(b))
    return ref


def _loops():
    s = control.tf("s")
    yield "integrator, lag and delay", control.c2d(control.ss(2.0 / (s * (s + 1)) * control.tf(*control.pade(0.3, 2))), H)
    # a lightly damped mode on the flank of the crossover: three gain crossings and two phase crossings
    yield "resonance", control.c2d(control.ss(1.5 / (s * (0.5 * s + 1)) * (s**2 + 0.5 * s + 25) / (s**2 + 0.05 * s + 25)), H)
    yield "unstable plant", control.c2d(control.ss(3.0 * (s + 0.5) / ((s - 0.4) * (s + 2) * (0.1 * s + 1))), H)


@pytest.mark.parametrize("label,L", list(_loops()), ids=[label for label, _ in _loops()])
def test_every_crossing_is_python_controls(label, L):
    w = loop_grid(L, H)
    gm, pm, sm, w180, wc, ws = _same(frequency_response(L, w, H), w)
    assert len(wc) >= 1 and len(w180) >= 1  # the check compares crossings, not two empty lists
    if label == "resonance":
        assert len(wc) >= 3


def test_a_loop_without_a_phase_crossing_is_python_controls():
    L = control.c2d(control.ss(control.tf([0.5], [1, 1])), H)  # first order: the phase never reaches -180 deg
    w = loop_grid(L, H)
    gm, pm, sm, w180, wc, ws = _same(frequency_response(L, w, H), w)
    assert len(w180) == 0 and len(gm) == 0


def test_a_shipped_loop_on_the_full_model_is_python_controls():
    d = load_design(ROOT / "designs/depth_heading_lqr.toml")
    m = design_margins(d, d.build())
    for a in m.loops.values():
        gm, pm, *_ = _same(a.Lw, a.w)
        assert len(np.atleast_1d(pm)) >= 1


def _disk_same(L, Lw, w):
    ref = control.disk_margins(L, w, returnall=True)
    mine = disk_margins_frd(Lw)
    np.testing.assert_allclose(mine[0], ref[0], rtol=1e-9)  # alpha at every frequency
    for a, b in zip(ref, mine):  # the figures a report shows: the smallest over the grid
        np.testing.assert_allclose(np.min(b), np.min(a), rtol=1e-9)
    return mine


@pytest.mark.parametrize("label,L", list(_loops()), ids=[label for label, _ in _loops()])
def test_disk_margins_are_python_controls(label, L):
    w = loop_grid(L, H)
    DM, DGM, DPM = _disk_same(L, frequency_response(L, w, H), w)
    assert 0 < np.min(DM) < 2 and np.isfinite(np.min(DGM)) and np.isfinite(np.min(DPM))


def test_a_shipped_loops_disk_margins_are_python_controls():
    d = load_design(ROOT / "designs/depth_heading_lqr.toml")
    for a in design_margins(d, d.build()).loops.values():
        _disk_same(a.L, a.Lw, a.w)
        assert a.disk_margin == float(np.min(disk_margins_frd(a.Lw)[0]))


def _direct(L, w):
    I = np.eye(L.nstates)
    return np.array([(L.C @ np.linalg.solve(z * I - L.A, L.B) + L.D)[0, 0] for z in np.exp(1j * w * H)])


def test_the_response_is_exact_where_the_eigenvectors_are_ill_conditioned():
    """An eigendecomposition of a nearly defective A loses digits: on ``depth_hinf``'s depth loop (eigenvector
    condition number 2e9) it was 5e-4 off somewhere on the grid and 1.5e-7 at the disk margin's frequency, and its
    margins moved by 1e-5. The response is checked and, there, solved at every frequency."""
    rng = np.random.default_rng(0)
    J = np.array([[0.9, 1.0, 0.0], [0.0, 0.9, 1.0], [1e-9, 0.0, 0.9]])  # a perturbed Jordan block
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    synthetic = control.ss(Q @ J @ Q.T, rng.normal(size=(3, 1)), rng.normal(size=(1, 3)), [[0.0]], H)
    assert np.linalg.cond(np.linalg.eig(synthetic.A)[1]) > 1e5
    d = load_design(ROOT / "designs/depth_hinf.toml")
    shipped = design_margins(d, d.build()).loops["depth"].L
    for L in (synthetic, shipped):
        w = loop_grid(L, H)
        exact = _direct(L, w)
        np.testing.assert_allclose(frequency_response(L, w, H), exact, rtol=1e-9, atol=1e-12)  # checked to 1e-10 at 24
