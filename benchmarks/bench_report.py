"""Wall time of `remus-control report designs/` for the shipped designs (figures, not a test).

Run: python benchmarks/bench_report.py    Target: under 60 s on a 2-core machine.
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main():
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "remus_control.cli", "report", str(ROOT / "designs"), "--out", out],
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
        n = len(list((ROOT / "designs").glob("*.toml")))
        print(proc.stdout.strip())
        print(f"report designs/ ({n} designs): {wall:.1f} s wall, exit code {proc.returncode}  (target < 60 s)")


if __name__ == "__main__":
    main()
