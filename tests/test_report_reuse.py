"""Reports reused when their inputs are unchanged: the same bytes, and rebuilt as soon as any input or file changes."""

import hashlib
import json
import re
import shutil
from pathlib import Path

import pytest

from remus_control.cli import main
from remus_control.report import build_all, build_report, freshness

ROOT = Path(__file__).resolve().parents[1]
#: the tests share a module fixture (one report build): one worker runs them all, the build made once
pytestmark = pytest.mark.xdist_group("report-reuse-batch")


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _images(index: Path) -> list[str]:
    return re.findall(r'src="data:image/png;base64,([^"]+)"', index.read_text())


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """Two designs (one single-loop with a companion file of its own, one combined vehicle file of its own), built once."""
    root = tmp_path_factory.mktemp("reuse")
    designs = root / "designs"
    designs.mkdir()
    shutil.copy(ROOT / "remus_control/companions/hold_depth.toml", root / "hold_depth.toml")
    text = (ROOT / "designs/heading_pid.toml").read_text()
    (designs / "heading_pid.toml").write_text(re.sub(r"(?m)^\[", 'companion = "../hold_depth.toml"\n\n[', text, count=1))
    shutil.copy(ROOT / "remus_control/vehicles/prestero2001.toml", root / "vehicle.toml")
    text = (ROOT / "designs/depth_pid.toml").read_text()
    text, n = re.subn(r'(?m)^vehicle = ".*"$', 'vehicle = "../vehicle.toml"', text)
    if n == 0:
        text = re.sub(r"(?m)^\[", 'vehicle = "../vehicle.toml"\n\n[', text, count=1)
    (designs / "depth_pid.toml").write_text(text)
    out = root / "reports"
    first = build_all(designs, out, jobs=1)
    assert [r.error for r in first] == ["", ""] and not any(r.reused for r in first)
    return root, designs, out, first


def test_an_unchanged_batch_is_reused_byte_for_byte(batch):
    root, designs, out, first = batch
    before = {name: _files(out / name) for name in ("depth_pid", "heading_pid")}
    images = _images(out / "index.html")
    again = build_all(designs, out, jobs=1)
    assert [r.reused for r in again] == [True, True]
    assert [r.metrics for r in again] == [r.metrics for r in first]  # metrics.json as read back, either way
    for name, files in before.items():
        assert _files(out / name) == files  # not rewritten, not even the page's time stamp
    assert _images(out / "index.html") == images  # the comparison figures from the recorded curves: same bytes
    index = (out / "index.html").read_text()
    assert "2 of 2 reports reused" in index and "--rebuild" in index


def test_the_comparison_figures_are_drawn_only_when_their_inputs_changed(batch, monkeypatch):
    """All reused: the page's figures are taken from the page written last (matplotlib is not needed); a figure
    whose inputs' digest differs is drawn, and gives the bytes it had."""
    import matplotlib.pyplot as plt

    from remus_control.report import comparison_figures, palette

    assert palette.PALETTE == tuple(plt.get_cmap("tab10").colors)  # the page's colours are the figures' own
    root, designs, out, first = batch
    images = _images(out / "index.html")
    assert len(images) == 3 and len(re.findall(r'data-inputs="[0-9a-f]{64}"', (out / "index.html").read_text())) == 3

    def never(*args):
        raise AssertionError("a comparison figure was drawn again")

    with monkeypatch.context() as m:
        m.setattr(comparison_figures, "comparison", never)
        m.setattr(comparison_figures, "envelope_comparison", never)
        build_all(designs, out, jobs=1)
    assert _images(out / "index.html") == images
    drawn = []
    for kind in ("comparison", "envelope_comparison"):
        real = getattr(comparison_figures, kind)
        monkeypatch.setattr(comparison_figures, kind, lambda *a, _real=real, _kind=kind: drawn.append(_kind) or _real(*a))
    monkeypatch.setattr(freshness, "figure_digest", lambda *parts: "f" * 64)  # as if the drawing code had changed
    build_all(designs, out, jobs=1)
    assert drawn == ["comparison", "comparison", "envelope_comparison"] and _images(out / "index.html") == images


def test_a_batch_of_reused_reports_imports_neither_python_control_nor_matplotlib(batch):
    import subprocess
    import sys

    root, designs, out, first = batch
    build_all(designs, out, jobs=1)  # current again after any test before
    code = (
        "import sys; from remus_control.report import build_all; "
        f"r = build_all({str(designs)!r}, {str(out)!r}, jobs=1); assert all(x.reused for x in r); "
        "print(','.join(m for m in ('control', 'matplotlib', 'scipy.signal') if m in sys.modules))"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == ""


def test_a_rebuild_writes_what_was_reused(batch, tmp_path):
    """The record's promise: a reused report is the bytes a rebuild writes (figures and numbers)."""
    root, designs, out, first = batch
    fresh = build_report(designs / "heading_pid.toml", tmp_path, rebuild=True)
    assert not fresh.reused
    new, old = _files(fresh.path), _files(out / "heading_pid")
    assert sorted(new) == sorted(old) and len(new) > 10
    stamp = re.compile(r"Generated \d{4}-\d\d-\d\d \d\d:\d\d UTC")
    for name in new:
        if name == "index.html":  # the page's time stamp is the one difference
            assert stamp.sub("", new[name].decode()) == stamp.sub("", old[name].decode())
        elif name != "build.json":  # it lists the page's digest
            assert new[name] == old[name], name
    a, b = (json.loads((p / "build.json").read_text()) for p in (fresh.path, out / "heading_pid"))
    assert a["inputs_sha256"] == b["inputs_sha256"] and a["curves"] == b["curves"]  # the pages' digests carry a time stamp


@pytest.mark.parametrize("change", ["design comment", "companion file", "vehicle file", "package source", "deleted figure"])
def test_any_changed_input_or_file_rebuilds_that_report_only(batch, change, monkeypatch):
    root, designs, out, first = batch
    target = "depth_pid" if change in ("vehicle file", "deleted figure") else "heading_pid"
    other = ({"depth_pid", "heading_pid"} - {target}).pop()
    undo = []
    if change == "design comment":
        f = designs / f"{target}.toml"
        undo.append((f, f.read_text()))
        f.write_text(f.read_text() + "\n# a comment changes the file's SHA-256\n")
    elif change == "companion file":
        f = root / "hold_depth.toml"
        undo.append((f, f.read_text()))
        f.write_text(f.read_text() + "\n# edited\n")
    elif change == "vehicle file":
        f = root / "vehicle.toml"
        undo.append((f, f.read_text()))
        text, n = re.subn(r"(?m)^B = \{ value = 306\.0", "B = { value = 306.5", f.read_text())
        assert n == 1
        f.write_text(text)
    elif change == "package source":
        monkeypatch.setattr(freshness, "package_digest", lambda: "0" * 64)
    else:
        (out / target / "bode_depth.png").unlink()
    kept = _files(out / other)
    try:
        again = {r.name: r for r in build_all(designs, out, jobs=1)}
    finally:
        for f, text in undo:
            f.write_text(text)
    assert not again[target].reused and again[target].error == ""
    if change == "package source":  # every report depends on the package: all rebuilt
        assert not again[other].reused
    else:
        assert again[other].reused and _files(out / other) == kept
    record = json.loads((out / target / "build.json").read_text())
    for name, digest in record["files"].items():  # the rebuilt folder is whole again
        assert hashlib.sha256((out / target / name).read_bytes()).hexdigest() == digest
    if change == "vehicle file":
        assert again[target].metrics["vehicle"]["net_buoyancy_N"] == pytest.approx(7.5)
    # back to the inputs the batch was built with: rebuilt once more for this test's change, then current
    monkeypatch.undo()
    restored = {r.name: r.reused for r in build_all(designs, out, jobs=1)}
    assert restored == {target: change == "deleted figure", other: change != "package source"}


def test_cli_rebuild_flag_and_single_report(batch, capsys):
    root, designs, out, first = batch
    assert main(["report", str(designs / "heading_pid.toml"), "--out", str(out)]) == 0
    assert "is current: its inputs are unchanged" in capsys.readouterr().out
    assert main(["report", str(designs / "heading_pid.toml"), "--out", str(out), "--rebuild"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert main(["report", str(designs), "--out", str(out), "--rebuild"]) == 0
    text = capsys.readouterr().out
    assert "reused 0" in text and "(reused" not in text


@pytest.mark.parametrize("name", ["/dev/zero", "../reports", "index.html/../../x"])
def test_a_record_naming_a_file_outside_its_folder_is_not_opened(batch, name):
    """build.json is data anyone may edit: a listed name that is not a plain file of the folder (a device that
    never ends, a path out of it) is not read, and the report is rebuilt."""
    root, designs, out, first = batch
    record = out / "heading_pid" / "build.json"
    data = json.loads(record.read_text())
    data["files"][name] = "0" * 64
    record.write_text(json.dumps(data))
    r = build_report(designs / "heading_pid.toml", out)
    assert not r.reused and r.error == ""
    assert name not in json.loads(record.read_text())["files"]


def test_the_page_marks_each_row_as_its_curves_are_drawn(batch):
    """The table's swatch of a design is a line in its colour and dash pattern (solid for the first ten)."""
    from remus_control.report import palette

    root, designs, out, first = batch
    page = (out / "index.html").read_text()
    palette.set_designs(["depth_pid", "heading_pid"])  # as the build fixed them
    try:
        for name in ("depth_pid", "heading_pid"):
            swatch = re.search(rf'<svg class="swatch"[^>]*>(.*?)</svg><a href="{name}/index.html"', page)
            assert swatch and f'stroke="{palette.hex_colour(name)}"' in swatch.group(1)
            assert "stroke-dasharray" not in swatch.group(1)  # two designs: both solid
    finally:
        palette.set_designs([])


def test_the_summary_and_the_headline_name_every_check_a_design_fails(batch, capsys):
    """depth_pid passes none of its three checks: the command's line, the page's headline and the Markdown say FAIL and why."""
    from remus_control.report.checks import report_verdict
    from remus_control.report.environment import md_escape

    root, designs, out, first = batch
    assert main(["report", str(designs), "--out", str(out)]) == 0  # a FAIL verdict is a report, not an error
    lines = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  ")}
    for name in ("depth_pid", "heading_pid"):
        passed, words = report_verdict(json.loads((out / name / "metrics.json").read_text()))
        assert lines[name].split(None, 1)[1].startswith(words)
        h1 = re.search(r"<h1>(.*?)</h1>", (out / name / "index.html").read_text()).group(1)
        assert h1.endswith("PASS</span>" if passed else "FAIL</span>")
        assert (out / name / "report.md").read_text().splitlines()[0] == f"# {md_escape(name)} — {words}"
    depth = lines["depth_pid"]
    assert "FAIL: design manoeuvre" in depth and "every step size" in depth and "speed envelope" in depth
    assert lines["heading_pid"].split()[1] == "PASS"
    page = (out / "index.html").read_text()  # the comparison table's "report" column: the same verdicts
    for name, word in (("depth_pid", "FAIL"), ("heading_pid", "PASS")):
        assert re.search(rf'<a href="{name}/index.html">{name}</a></td><td class="l {word.lower()}">{word}</td>', page)
