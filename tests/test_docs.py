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
