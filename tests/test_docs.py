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
