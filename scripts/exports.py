"""Export every shipped design as C99 and check it (the README's export paragraph comes from here).

Run: python scripts/exports.py
"""

import tempfile
from pathlib import Path

from remus_control.designs import load_design
from remus_control.errors import ExportError
from remus_control.export import export_design
from remus_control.export_check import check_export

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    with tempfile.TemporaryDirectory() as out:
        for path in sorted((ROOT / "designs").glob("*.toml")):
            d = load_design(path)
            try:
                e = export_design(d, out)
            except ExportError as exc:
                print(f"{d.name:<20} not exported: {exc.why.split(':')[0]}")
                continue
            r = check_export(e)
            print(
                f"{d.name:<20} {'PASS' if r.passed else 'FAIL'}  {len(e.signals)} signals, {e.n_state:>3} states, "
                f"{(e.folder / (e.c_name + '.c')).stat().st_size / 1024:6.0f} kB of C, {r.samples} samples: "
                f"command difference {r.command_error:.3g} rad, state difference {r.trajectory_error:.3g}"
            )


if __name__ == "__main__":
    main()
