"""Time drawing one report's figures: fixed margins, drawn once, vs tight_layout() before savefig (as before).

Run: python benchmarks/bench_figures.py [design]    (default designs/depth_heading_lqr.toml)
Target (issue 14): each figure drawn once. The report is built twice in this process, once
the way it is shipped and once with ``tight_layout()`` before every ``savefig`` (how the
figures were laid out before); the time inside the PNG writer (layout + draw + encode) is
summed per build, and the ratio printed. Figures, not a test.
"""

import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from remus_control.report import build_report, figures  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def timed_build(design: Path, tight: bool) -> tuple[float, int]:
    """Seconds inside the PNG writer over one report build, and the number of PNGs."""
    original = figures.png_bytes
    spent, count = [0.0], [0]

    def png_bytes(fig):
        t0 = time.perf_counter()
        if tight:
            fig.tight_layout()  # the layout pass tight_layout made before savefig drew the figure again
        out = original(fig)
        spent[0] += time.perf_counter() - t0
        count[0] += 1
        return out

    figures.png_bytes = png_bytes
    try:
        with tempfile.TemporaryDirectory() as out:
            build_report(design, out)
    finally:
        figures.png_bytes = original
    return spent[0], count[0]


def main(argv=None):
    args = sys.argv[1:] if argv is None else argv
    design = Path(args[0]) if args else ROOT / "designs" / "depth_heading_lqr.toml"
    timed_build(design, tight=False)  # warm caches (compiled loops, fonts)
    once, n = timed_build(design, tight=False)
    twice, _ = timed_build(design, tight=True)
    print(f"{design.name}: {n} figures")
    print(f"  fixed margins, drawn once:        {once:6.2f} s  ({1e3 * once / n:5.1f} ms per figure)")
    print(f"  tight_layout() then savefig:      {twice:6.2f} s  ({1e3 * twice / n:5.1f} ms per figure)")
    print(f"  ratio {twice / once:.2f}x")


if __name__ == "__main__":
    main()
