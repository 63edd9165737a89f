"""Margins read from a loop's frequency response: python-control's calls vs the vectorised ones, in one run.

Run: python benchmarks/bench_margins.py
Target (issue 14): frequency responses and what is read from them evaluated over the grid
at once. For every loop of the shipped combined designs (full model, the other loop closed,
at the design speed) this times ``control.stability_margins`` on the response data plus
``control.disk_margins`` (what ``analysis.analyse_loop`` called before) against
``frd_margins.stability_margins_frd`` plus ``disk_margins_frd`` (what it calls now), checks
that the stability margins are equal bit for bit and the disk margins to 1e-9, and prints
the totals and their ratio. Figures, not a test.
"""

import time
import warnings
from pathlib import Path

import control
import numpy as np

from remus_control.designs import load_design
from remus_control.frd_margins import disk_margins_frd, stability_margins_frd
from remus_control.manoeuvre import design_margins

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ("depth_heading_lqr", "depth_heading_pid", "depth_heading_mpc", "depth_heading_nmpc", "depth_heading_hinf")


def main() -> int:
    before = after = 0.0
    loops = 0
    for name in DESIGNS:
        d = load_design(ROOT / "designs" / f"{name}.toml")
        for a in design_margins(d, d.build()).loops.values():
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ref = control.stability_margins(control.frd(a.Lw, a.w, dt=d.sample_time), returnall=True)
            ref_disk = control.disk_margins(a.L, a.w, returnall=True)
            t1 = time.perf_counter()
            mine, mine_disk = stability_margins_frd(a.Lw, a.w), disk_margins_frd(a.Lw)
            t2 = time.perf_counter()
            before, after, loops = before + t1 - t0, after + t2 - t1, loops + 1
            for x, y in zip(ref, mine):
                assert np.array_equal(np.atleast_1d(x), np.atleast_1d(y)), (name, x, y)
            for x, y in zip(ref_disk, mine_disk):
                assert np.isclose(np.min(x), np.min(y), rtol=1e-9), (name, np.min(x), np.min(y))
            print(f"  {name:<22} {len(a.w):5d} frequencies: {1e3 * (t1 - t0):7.1f} ms -> {1e3 * (t2 - t1):5.1f} ms")
    print(
        f"{loops} loops: python-control {before:.2f} s, vectorised {after:.3f} s ({before / after:.0f}x); "
        "stability margins identical, disk margins equal to 1e-9"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
