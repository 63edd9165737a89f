"""The numbers in the docs come from running the code."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_replay_table_in_model_doc_matches_the_code():
    out = subprocess.run([sys.executable, str(ROOT / "scripts/replays.py")], capture_output=True, text=True, check=True).stdout
    doc = (ROOT / "docs/model.md").read_text()
    for line in out.strip().splitlines():
        assert line in doc, line


def test_readme_python_example_runs(monkeypatch):
    """The README's Python example runs as printed (from the repository root)."""
    import re

    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["result"].metrics["depth_error_m"] < 0.05
    assert namespace["tp"].residual < 1e-9
    check = namespace["check"]  # the nominal run of depth_lqr passes, as `verify --scenarios nominal` says
    assert check.passed and [r["status"] for r in check.runs] == ["PASS"] and check.margins


def test_the_python_guide_runs_as_printed(monkeypatch):
    """docs/python.md's blocks, in order, in one namespace, from the repository root."""
    import re

    import matplotlib

    matplotlib.use("Agg")
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "python.md").read_text(), re.S)
    assert len(blocks) == 5
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    for k, code in enumerate(blocks):
        exec(compile(code, f"docs/python.md block {k + 1}", "exec"), namespace)
    assert namespace["pitch"].sys.state_labels == ["w", "q", "z", "theta"]
    steps = namespace["steps"]
    assert namespace["failed"] and not steps.passed  # the guide's words: the small steps overshoot
    for r in steps.runs:
        if not r["passed"]:
            assert {x["requirement"] for x in r["rows"] if not x["passed"]} <= {
                "depth_overshoot_pct_max",
                "depth_overshoot_m_max",
            }
            assert abs(float(r["scenario"].split()[2])) <= 1.0, r["scenario"]  # "depth step +0.5 m"
    assert namespace["again"].to_dict()["design_changed_in_python"] is True
    assert len(namespace["mc"].runs) == 40 and namespace["histograms"].axes


def test_thesis_figures_that_the_model_reproduces():
    """Published numbers where thesis and model agree (docs/model.md): +-4 deg of rudder at W = B
    turns at 8.9 deg/s (thesis: about 10); the pitch-down pulse read at the thesis figure's 4 s,
    with the buoyant set, gives about 0.6 m and 30 deg of pitch (ours 0.54 m, -30.5 deg)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import replays

    turn = replays.figures("horizontal_plane", buoyant=False)
    assert 8.0 < abs(turn["yaw rate 30-35 s (deg/s)"]) < 10.5
    down = replays.figures("pitch_down", buoyant=True)
    assert down["depth change at 4 s (m)"] == __import__("pytest").approx(0.6, abs=0.1)
    assert abs(down["pitch at 4 s (deg)"]) == __import__("pytest").approx(30.0, abs=3.0)


def test_every_registered_method_and_its_keys_are_in_the_design_readme():
    """designs/README.md documents every method of the registry and every key it declares."""
    from remus_control.autopilots import METHODS

    text = (ROOT / "designs/README.md").read_text()
    for name, method in METHODS.items():
        assert f"`{name}`" in text, name
        for loop in method.loops():
            for p in method.parameters[loop]:
                assert f"`{p.key}`" in text, (name, loop, p.key)


def test_every_design_file_key_and_requirement_is_in_the_design_readme():
    """designs/README.md documents every key of the schema and every requirement name."""
    import re

    from remus_control import schema
    from remus_control.requirements import REQUIREMENTS

    text = (ROOT / "designs/README.md").read_text()
    for table in (schema.TOP, schema.ACTUATOR, schema.MANOEUVRE, schema.ENVELOPE, schema.UNCERTAINTY):
        for key in table:
            if key in ("depth", "heading"):
                continue
            assert re.search(rf"\b{key}\b", text), key
    for metric, _, _ in REQUIREMENTS.values():
        base = re.sub(r"^(depth|heading)_(?=(overshoot|settling|rise|error))", "", metric)
        assert f"`{base}`" in text or f"`{metric}`" in text, metric


def test_every_relative_link_in_the_docs_reaches_its_file_and_heading():
    """README.md, docs/*.md and designs/README.md: each relative link names a file that exists and, with ``#anchor``,
    one of its headings (GitHub's anchors: lower case, punctuation dropped, spaces as hyphens)."""
    import re

    def anchor(heading: str) -> str:
        return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")

    broken = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "designs" / "README.md"]:
        for link in re.findall(r"\]\(([^)\s]+)\)", doc.read_text()):
            if link.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, tag = link.partition("#")
            target = (doc.parent / path).resolve() if path else doc.resolve()
            if not target.exists():
                broken.append(f"{doc.relative_to(ROOT)}: {link} (no such file)")
            elif (
                tag
                and target.suffix == ".md"
                and tag not in {anchor(h) for h in re.findall(r"^#+ (.*)$", target.read_text(), re.M)}
            ):
                broken.append(f"{doc.relative_to(ROOT)}: {link} (no such heading)")
    assert not broken, broken
