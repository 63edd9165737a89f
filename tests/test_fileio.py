"""The writers' promises: atomic, inside their folder, never replacing what remus-control did not write."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import remus_control as rc
from remus_control.errors import NotEquilibriumWarning, OutputError
from remus_control.fileio import MANIFEST, OutputFolder, check_name


@pytest.mark.parametrize("name", ["depth_lqr", "a", "A-1_b", "x" * 64])
def test_valid_names(name):
    assert check_name(name) is None


@pytest.mark.parametrize(
    "name", ["", ".", "..", "../x", "/etc", "a/b", "a\\b", "a\0b", "-a", "_a", "a b", "x" * 65, "<b>", 3, None]
)
def test_invalid_names(name):
    assert check_name(name)


def test_a_file_is_replaced_only_while_it_is_what_we_wrote(tmp_path):
    out = OutputFolder(tmp_path)
    out.write("a.csv", "one\n")
    out.write("a.csv", "two\n")  # ours and unchanged: replaced
    assert (tmp_path / "a.csv").read_text() == "two\n"
    (tmp_path / "a.csv").write_text("edited by the user\n")
    with pytest.raises(OutputError, match="was not written by remus-control"):
        out.write("a.csv", "three\n")
    assert (tmp_path / "a.csv").read_text() == "edited by the user\n"
    (tmp_path / "b.csv").write_text("the user's\n")
    with pytest.raises(OutputError, match="was not written by remus-control"):
        out.write("b.csv", "x")
    assert json.loads((tmp_path / MANIFEST).read_text())["files"].keys() == {"a.csv"}


def test_read_own_returns_only_what_this_package_wrote_unchanged(tmp_path):
    out = OutputFolder(tmp_path)
    out.write("page.html", "ours")
    assert out.read_own("page.html") == b"ours"
    (tmp_path / "page.html").write_text("edited")
    (tmp_path / "theirs.html").write_text("theirs")
    (tmp_path / "link.html").symlink_to(tmp_path / "theirs.html")
    assert [out.read_own(n) for n in ("page.html", "theirs.html", "link.html", "missing.html")] == [None] * 4


@pytest.mark.parametrize("name", ["../x.csv", "/tmp/x.csv", "sub/x.csv", ".hidden", "..", ""])
def test_writes_stay_inside_the_folder(tmp_path, name):
    out = OutputFolder(tmp_path / "R")
    with pytest.raises(OutputError):
        out.write(name, "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]


def test_a_symlink_out_of_the_folder_is_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    out = OutputFolder(tmp_path / "R")
    (tmp_path / "R" / "a.csv").symlink_to(victim)
    with pytest.raises(OutputError):
        out.write("a.csv", "x")
    assert victim.read_text() == "keep"


def test_replace_dir_keeps_the_old_folder_on_failure_and_refuses_a_foreign_one(tmp_path):
    out = OutputFolder(tmp_path)
    with out.replace_dir("rep") as tmp:
        (tmp / "metrics.json").write_text("{}")
    with pytest.raises(RuntimeError), out.replace_dir("rep") as tmp:
        (tmp / "metrics.json").write_text("half")
        raise RuntimeError("interrupted")
    assert (tmp_path / "rep" / "metrics.json").read_text() == "{}"
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "x.txt").write_text("user data")
    with pytest.raises(OutputError, match="not made by remus-control"), out.replace_dir("mine"):
        pass
    assert (tmp_path / "mine" / "x.txt").read_text() == "user data"
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST, "mine", "rep"]


def test_linearising_about_a_point_that_is_not_an_equilibrium_warns_with_the_residual(vehicle):
    tp = rc.trim(vehicle, 1.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rc.linearize(vehicle, tp)  # its own trim: silent
    with pytest.warns(NotEquilibriumWarning, match=r"residual 0\.1\d+"):
        rc.linearize(vehicle.replace(B=vehicle.W), tp)


def test_numpy_numbers_are_numbers():
    v = rc.load_vehicle(B=np.float32(299.0), W=np.int64(299))
    assert v.B == 299.0 and v.W == 299.0
    with pytest.raises(rc.ParameterError, match="must be a number"):
        rc.load_vehicle(B=np.bool_(True))
