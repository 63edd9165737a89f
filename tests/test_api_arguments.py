"""The Python API given an object of the wrong kind: one ArgumentError naming the argument, before any work.

Each of these once surfaced as an ``AttributeError`` or ``TypeError`` from deep inside
(``'float' object has no attribute 'x'`` for ``linearize(vehicle, 1.5)``).
"""

from pathlib import Path

import numpy as np
import pytest

import remus_control as rc
from remus_control.cli import main
from remus_control.errors import ArgumentError
from remus_control.fileio import OutputFolder
from remus_control.tune import tune
from remus_control.worst_case import worst_case

ROOT = Path(__file__).resolve().parents[1]
DEPTH_LQR = ROOT / "designs" / "depth_lqr.toml"


@pytest.fixture(scope="module")
def made():
    v = rc.load_vehicle()
    tp = rc.trim(v, 1.5)
    t = np.arange(0, 0.05, 0.01)
    traj = rc.simulate(v, tp.x, t, np.tile(tp.u, (len(t), 1)))
    return {"vehicle": v, "trim": tp, "traj": traj, "design": rc.load_design(DEPTH_LQR)}


CASES = [
    # (what is called, the argument it must name, words of the message)
    (lambda m: rc.trim(123, 1.5), "vehicle", "must be a Vehicle (rc.load_vehicle()), got int"),
    (lambda m: rc.linearize(m["vehicle"], 1.5), "trim_point", "must be a TrimPoint (rc.trim(vehicle, speed)), got float"),
    (lambda m: rc.linearize("prestero2001", m["trim"]), "vehicle", "got str"),
    (lambda m: rc.decouple(m["trim"]), "model", "must be a LinearModel"),
    (lambda m: rc.coupling_report(None), "model", "got NoneType"),
    (lambda m: rc.simulate(None, m["trim"].x, [0, 0.01], np.zeros((2, 4))), "vehicle", "got NoneType"),
    (lambda m: rc.sweep("prestero2001", [1.5]), "vehicle", "got str"),
    (lambda m: rc.load_scenario(3), "path", "must be a file's path (str or os.PathLike), got int"),
    (lambda m: rc.load_design(3), "path", "got int"),
    (lambda m: m["traj"].to_csv(7), "path", "got int"),
    (lambda m: m["traj"].deg("depth"), "name", "no signal 'depth' (signals: u, v, w"),
    (lambda m: rc.run_manoeuvre(3), "design", "must be a Design or a design file's path"),
    (lambda m: rc.verify(None, "nominal"), "design_file", "must be a Design or a design file's path"),
    # a report, a tuning run and a worst-case search read the file itself (its digest, its [tune] table)
    (
        lambda m: rc.build_report(m["design"], "unused"),
        "design_file",
        "must be a design file's path (str or os.PathLike), got Design",
    ),
    (lambda m: tune(m["design"]), "design_file", "got Design"),
    (lambda m: worst_case(m["design"]), "design_file", "got Design"),
    (lambda m: OutputFolder(3), "--out", "must be a folder's path"),
    # a changed design: the change is at fault, not the file (which holds no such key)
    (lambda m: m["design"].with_params([("depth.R", 2.0)]), "changes", "must be a dict of parameter key -> value, got list"),
    (lambda m: m["design"].with_params({"depthR": 2.0}), "changes", "a key is 'loop.name' or 'loop.name[i]', got 'depthR'"),
    (lambda m: m["design"].with_params({"depth.nope": 2.0}), "changes", "unknown key 'depth.nope' (allowed: Q, R, error_max_m)"),
    (lambda m: m["design"].with_params({"depth.Q[9]": 2.0}), "changes", "key 'depth.Q[9]': the design has no such entry"),
    (lambda m: m["design"].with_params({"depth.R": float("nan")}), "changes", "must be a finite number, got nan"),
    (lambda m: m["design"].with_uncertainty(3), "ranges", "must be a dict of [uncertainty] key -> [low, high], got int"),
    (lambda m: rc.run_manoeuvre(m["design"], depth_step=float("nan")), "depth_step", "must be a finite number, got nan"),
    (lambda m: rc.run_manoeuvre(m["design"], heading_step="10"), "heading_step", "must be a finite number"),
    (lambda m: rc.run_manoeuvre(m["design"], duration=0), "duration", "must be in (0, 1e+06], got 0"),
    (lambda m: rc.run_manoeuvre(m["design"], x0_offset=[0.1, 0]), "x0_offset", "must have shape (12,), got (2,)"),
]


@pytest.mark.parametrize("call, where, words", CASES, ids=[c[1] + ": " + c[2][:40] for c in CASES])
def test_a_wrong_kind_of_argument_is_named(made, call, where, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written: a stray output would land here
    with pytest.raises(ArgumentError) as info:
        call(made)
    assert info.value.where == where and words in info.value.why
    assert list(tmp_path.iterdir()) == []


def test_a_changed_design_is_still_validated_and_flies(made):
    """``with_params`` keeps its keys' grammar: a scalar, a vector's entry, the reference model's rate."""
    d = made["design"]
    changed = d.with_params({"depth.R": 2.0, "depth.Q[1]": 5.0})
    assert changed.params["depth"]["R"] == 2.0 and changed.params["depth"]["Q"][1] == 5.0
    assert changed.param("depth.Q[1]") == 5.0 and changed.param("depth.nope") is None and d.param("depth.Q[1]") == 4.89
    assert d.raw["depth"]["Q"][1] == 4.89  # the original is untouched


def test_a_design_file_flies_as_its_design(made):
    """``run_manoeuvre`` takes a design file's path as ``verify`` does: the same run as the loaded design's."""
    by_design = rc.run_manoeuvre(made["design"]).metrics
    assert repr(rc.run_manoeuvre(str(DEPTH_LQR)).metrics) == repr(by_design)
    assert repr(rc.run_manoeuvre(DEPTH_LQR).metrics) == repr(by_design)


def test_a_replayed_run_with_no_trim_writes_nothing(tmp_path, capsys):
    """``--replay K --out DIR`` of a draw with no admissible trim: nothing flown, nothing written, one line, exit 1.

    It printed the campaign, then failed with the trim's error while writing the run's page (exit 2).
    """
    r = rc.verify(DEPTH_LQR, rc.MonteCarlo(6, 3))
    k = next(i for i, x in enumerate(r.runs) if x["status"] == "INFEASIBLE")  # a draw too heavy to trim
    out = tmp_path / "out"
    assert main(["verify", str(DEPTH_LQR), "--replay", str(k), "--seed", "3", "--out", str(out)]) == 1
    printed = capsys.readouterr()
    assert "no run judged, nothing verified" in printed.out
    assert "wrote nothing in" in printed.out and "has no admissible trim, so it was not flown" in printed.out
    assert printed.err == "" and list(out.iterdir()) == []
