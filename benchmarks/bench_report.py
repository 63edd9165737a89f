"""Wall time of `remus-control report designs/` for the shipped designs, 1 worker vs one per core (figures, not a test).

Run: python benchmarks/bench_report.py    Target (issue 14): <= 8 s on a 2-core machine.
Both runs write the same reports; the script checks that every metrics.json and PNG is
the same bytes whatever the number of workers, then prints the wall times and the ratio.
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def build(out: str, jobs: int) -> tuple[float, int]:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "remus_control.cli", "report", str(ROOT / "designs"), "--out", out, "--jobs", str(jobs)],
        capture_output=True,
        text=True,
    )
    return time.perf_counter() - t0, proc.returncode


def main():
    n = len(list((ROOT / "designs").glob("*.toml")))
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
        t1, rc1 = build(a, 1)
        tn, rcn = build(b, cores)
        files = [p.relative_to(a) for p in Path(a).rglob("*") if p.suffix in (".png", ".json") and p.parent != Path(a)]
        same = all((Path(a) / f).read_bytes() == (Path(b) / f).read_bytes() for f in files)
    print(f"report designs/ ({n} designs), 1 worker:    {t1:6.1f} s wall (exit {rc1})")
    print(f"report designs/ ({n} designs), {cores} workers:   {tn:6.1f} s wall (exit {rcn})   speed-up {t1 / tn:.2f}x")
    print(f"{len(files)} metrics.json and PNG files identical across worker counts: {same}")
    print("target: <= 8 s wall on 2 cores")


if __name__ == "__main__":
    main()
