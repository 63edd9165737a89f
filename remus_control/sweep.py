"""Trim and linearise over a range of speeds: the table, its CSV and its figure.

``remus-control sweep`` prints this table; a speed with no admissible trim gets a row
that says why.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .arguments import instance, vector
from .errors import ArgumentError, TrimError
from .formatting import format_value
from .linear_quality import complex_list
from .linearize import linear_matrices, loop_matrices
from .trim import trim
from .vehicle import Vehicle

__all__ = ["SweepTable", "sweep", "MAX_SWEEP_POINTS"]

#: Most speeds one sweep may trim.
MAX_SWEEP_POINTS = 1000


@dataclass
class SweepTable:
    """Trim and linear-model figures over a range of speeds (one row per speed)."""

    rows: list

    def columns(self) -> list[str]:
        cols = []
        for r in self.rows:
            for k in r:
                if k not in cols and not isinstance(r[k], list):
                    cols.append(k)
        return cols

    def csv_text(self) -> str:
        """The table as CSV text (one row per speed)."""
        cols = self.columns()
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        w.writerow(cols)
        for r in self.rows:
            w.writerow([_fmt(r.get(c, "")) for c in cols])
        return buf.getvalue()

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`csv_text` to ``path``, atomically."""
        from .fileio import atomic_write

        text = self.csv_text()
        return atomic_write(Path(path), lambda fh: fh.write(text))

    def text(self) -> str:
        cols = [
            "speed_m_s",
            "thrust_N",
            "theta_deg",
            "phi_deg",
            "delta_s_deg",
            "delta_r_deg",
            "pitch_unstable_poles",
            "yaw_unstable_poles",
            "max_pitch_pole_real",
            "max_yaw_pole_real",
        ]
        lines = ["  ".join(f"{c:>20}" for c in cols)]
        for r in self.rows:
            if "error" in r:
                lines.append(f"{r['speed_m_s']:>20.3f}  no trim: {r['error']}")
            else:
                lines.append("  ".join(f"{_fmt(r[c]):>20}" for c in cols))
        return "\n".join(lines)

    def plot(self):
        import matplotlib.pyplot as plt

        ok = [r for r in self.rows if "error" not in r]
        fig, axs = plt.subplots(1, 2, figsize=(11, 4))
        s = [r["speed_m_s"] for r in ok]
        every = [r["speed_m_s"] for r in self.rows]
        for key, lab in (("delta_s_deg", "delta_s"), ("delta_r_deg", "delta_r"), ("theta_deg", "theta"), ("phi_deg", "phi")):
            # NaN where a speed has no trim: the line breaks there instead of bridging it
            axs[0].plot(every, [r.get(key, np.nan) for r in self.rows], "o-", label=lab)
        for k, r in enumerate(r for r in self.rows if "error" in r):
            axs[0].axvline(r["speed_m_s"], color="0.6", lw=6, alpha=0.3, label="no trim" if k == 0 else None)
        axs[0].set_xlabel("speed u (m/s)")
        axs[0].set_ylabel("trim angle (deg)")
        axs[0].set_title("trim fin angles and attitude")
        for r in ok:
            for label, marker in (("pitch_poles", "o"), ("yaw_poles", "x")):
                pts = np.array(r[label])
                axs[1].scatter(pts[:, 0], pts[:, 1], marker=marker, c=[[r["speed_m_s"] / max(s) * 0.8] * 3], label=None)
        axs[1].scatter([], [], marker="o", c="k", label="pitch model")
        axs[1].scatter([], [], marker="x", c="k", label="yaw model")
        axs[1].axvline(0, color="r", lw=0.8)
        axs[1].set_xlabel("real (1/s)")
        axs[1].set_ylabel("imaginary (rad/s)")
        axs[1].set_title("poles vs speed (darker: slower)")
        for ax in axs:
            ax.grid(True)
            ax.legend(fontsize="small")
        fig.tight_layout()
        return fig


def _fmt(v):
    return format_value(v, 6)


def sweep(vehicle: Vehicle, speeds, **trim_kwargs) -> SweepTable:
    """Trim and linearise over ``speeds`` (m/s); a speed with no trim gets a row with ``error``.

    The poles are those of the decoupled pitch and yaw models (:func:`~remus_control.linearize.decouple`),
    computed from the Jacobians without python-control, so a sweep does not pay its import.

    Raises
    ------
    ArgumentError
        No speeds, more than :data:`MAX_SWEEP_POINTS`, or a speed that is not a finite number > 0.
    """
    instance(vehicle, Vehicle, "vehicle", "rc.load_vehicle()")
    speeds = vector(speeds, "speeds", (-1,))
    if not 1 <= len(speeds) <= MAX_SWEEP_POINTS:
        raise ArgumentError(f"needs 1 to {MAX_SWEEP_POINTS} speeds, got {len(speeds)}", where="speeds")
    if np.any(speeds <= 0):
        raise ArgumentError(f"speeds must be > 0 m/s, got {float(np.min(speeds)):g}", where="speeds")
    rows = []
    for s in speeds:
        s = float(s)
        try:
            tp = trim(vehicle, s, **trim_kwargs)
        except TrimError as exc:
            rows.append({"speed_m_s": s, "error": exc.condition or str(exc)})
            continue
        A, B = linear_matrices(vehicle, tp)  # the decoupled models' poles need no python-control
        pp, yp = (np.linalg.eigvals(loop_matrices(A, B, loop)[0]) for loop in ("depth", "heading"))
        d = tp.to_dict()
        rows.append(
            {
                "speed_m_s": s,
                "thrust_N": tp.thrust,
                "theta_deg": d["theta_deg"],
                "phi_deg": d["phi_deg"],
                "alpha_deg": d["alpha_deg"],
                "delta_s_deg": d["delta_s_deg"],
                "delta_r_deg": d["delta_r_deg"],
                "residual": tp.residual,
                "pitch_poles": complex_list(pp),
                "yaw_poles": complex_list(yp),
                "max_pitch_pole_real": float(max(pp.real)),
                "max_yaw_pole_real": float(max(yp.real)),
                "pitch_unstable_poles": int(np.sum(pp.real > 1e-9)),
                "yaw_unstable_poles": int(np.sum(yp.real > 1e-9)),
            }
        )
    return SweepTable(rows)
