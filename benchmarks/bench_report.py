"""Wall time of `remus-control report designs/` for the shipped designs (figures, not a test).

Run: python benchmarks/bench_report.py    Target (issue 14): <= 8 s on a 2-core machine.
In one run, on a copy of ``designs/``: a cold build with 1 worker and with one per core
(the script checks that every metrics.json and PNG is the same bytes whatever the number
of workers); the same command again with nothing changed (every report reused: its
inputs are unchanged, ``remus_control.report.freshness``); and after one design file is
edited (a comment appended to ``depth_lqr.toml``: that report alone is rebuilt).
"""

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def build(designs: Path, out: str, jobs: int, *extra: str) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "remus_control.cli", "report", str(designs), "--out", out, "--jobs", str(jobs), *extra],
        capture_output=True,
        text=True,
    )
    return time.perf_counter() - t0, proc.returncode, proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""


def main():
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as root:
        designs = Path(root) / "designs"
        shutil.copytree(ROOT / "designs", designs)
        n = len(list(designs.glob("*.toml")))
        a, b = str(Path(root) / "one"), str(Path(root) / "many")
        t1, rc1, _ = build(designs, a, 1)
        tn, rcn, _ = build(designs, b, cores)
        files = [p.relative_to(a) for p in Path(a).rglob("*") if p.suffix == ".png" or p.name == "metrics.json"]
        same = all((Path(a) / f).read_bytes() == (Path(b) / f).read_bytes() for f in files)
        tw, rcw, says_w = build(designs, b, cores)
        edited = designs / "depth_lqr.toml"
        edited.write_text(edited.read_text() + "\n# edited: this design's report is rebuilt, the others reused\n")
        te, rce, says_e = build(designs, b, cores)
    print(f"report designs/ ({n} designs), cold, 1 worker:        {t1:6.1f} s wall (exit {rc1})")
    print(f"report designs/ ({n} designs), cold, {cores} workers:       {tn:6.1f} s wall (exit {rcn})   speed-up {t1 / tn:.2f}x")
    print(f"{len(files)} metrics.json and PNG files identical across worker counts: {same}")
    print(
        f"again, nothing changed, {cores} workers:               {tw:6.1f} s wall (exit {rcw})   {tn / tw:.1f}x faster than cold"
    )
    print(f"    {says_w}")
    print(
        f"again after editing depth_lqr.toml, {cores} workers:   {te:6.1f} s wall (exit {rce})   {tn / te:.1f}x faster than cold"
    )
    print(f"    {says_e}")
    print("target: <= 8 s wall on 2 cores")


if __name__ == "__main__":
    main()
