"""Figures of a design report (matplotlib, Agg backend: runs headless).

Every figure has axis labels with units, angles in degrees, a legend and a grid;
a design keeps its colour on every page (chosen from its name). The comparison page's
figures, which overlay the designs, are :mod:`~remus_control.report.comparison_figures`.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..requirements import bound_label  # noqa: E402
from .palette import colour  # noqa: E402

__all__ = [
    "colour",
    "png_bytes",
    "open_figures",
    "close_opened_since",
    "fixed_layout",
    "bode",
    "gain_margin_words",
    "nichols",
    "sensitivity",
    "nyquist",
    "steps",
    "fins",
    "off_axis",
    "pole_zero",
    "envelope",
]


def fixed_layout(fig, left=0.85, right=0.25, bottom=0.6, top=0.4, wspace=0.2, hspace=0.2) -> None:
    """Fixed margins in inches (spacing between axes as a fraction of their size): no layout pass.

    ``savefig`` draws a figure with a layout engine twice (once to lay it out, once to
    render) and ``tight_layout()`` drew it once more before; a figure with fixed margins is
    drawn once, and its PNG does not depend on text extents measured at draw time.
    """
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h, wspace=wspace, hspace=hspace)


def png_bytes(fig) -> bytes:
    """PNG of a figure, without metadata that changes between runs; closes the figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def open_figures() -> set[int]:
    """The numbers of the figures pyplot holds open (see :func:`close_opened_since`)."""
    return set(plt.get_fignums())


def close_opened_since(before: set[int]) -> None:
    """Close every figure opened since :func:`open_figures` returned ``before`` (what a failed build drew)."""
    for num in open_figures() - before:
        plt.close(num)


def _db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-300))


def gain_margin_words(a) -> str:
    """Which way the gain margin goes: the smallest change that destabilises is an increase or a reduction."""
    up, down = a.upper_gain_margin_db, a.lower_gain_margin_db
    if np.isfinite(up) and (not np.isfinite(down) or abs(up) <= abs(down)):
        return f"GM = +{abs(up):.1f} dB (gain increase)"
    if np.isfinite(down):
        return f"GM = -{abs(down):.1f} dB (gain reduction)"
    return "GM = inf"


def _label(ax, x, text, colour, y=0.05):
    """A label at data x inside the axes: left of the line when x is in the right half of a log axis."""
    lo, hi = ax.get_xlim()
    right = np.log(x / lo) / np.log(hi / lo) > 0.55
    ax.annotate(
        text,
        (x, y),
        xycoords=("data", "axes fraction"),
        xytext=(-4 if right else 4, 0),
        textcoords="offset points",
        ha="right" if right else "left",
        fontsize=8,
        color=colour,
        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
        annotation_clip=True,
    )


def bode(name, loop, a, outer, fin="fin", out="output"):
    """Loop transfer at the plant input (and at the measured output) with the margins annotated.

    The phase axis spans the data (unwrapped), with the -180 + k 360 deg lines that fall in it.
    """
    w = a.w
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    fixed_layout(fig, top=0.35, hspace=0.08)
    c = colour(name)
    phases = []
    for resp, label, style in (
        (a.Lw, f"L at the plant input ({fin})", "-"),
        (outer["response"], f"L at the measured output ({out})", "--"),
    ):
        ph = np.degrees(np.unwrap(np.angle(resp)))
        phases.append(ph)
        ax1.semilogx(w, _db(resp), style, color=c, label=label)
        ax2.semilogx(w, ph, style, color=c, label=label)
    ph = np.concatenate(phases)
    lo, hi = float(np.min(ph)), float(np.max(ph))
    pad = max(10.0, 0.05 * (hi - lo))
    ax2.set_ylim(lo - pad, hi + pad)
    for k in range(int(np.floor((lo - pad + 180) / 360)), int(np.ceil((hi + pad + 180) / 360)) + 1):
        if lo - pad <= -180 + 360 * k <= hi + pad:
            ax2.axhline(-180 + 360 * k, color="k", lw=0.6, ls=":")
    ax1.axhline(0, color="k", lw=0.8)
    ax1.set_xlim(w[0], w[-1])
    wgc, wpc = a.gain_crossover_rad_s, a.phase_crossover_rad_s
    if np.isfinite(wgc):
        ax1.axvline(wgc, color="tab:green", lw=0.8)
        ax2.axvline(wgc, color="tab:green", lw=0.8)
        _label(ax2, wgc, f"PM = {a.phase_margin_deg:.1f} deg at {wgc:.3g} rad/s", "tab:green")
    if np.isfinite(wpc):
        ax1.axvline(wpc, color="tab:red", lw=0.8)
        _label(ax1, wpc, f"{gain_margin_words(a)} at {wpc:.3g} rad/s", "tab:red")
    ax1.set_title(f"{name}: {loop} loop, disk margin {a.disk_margin:.2f}, delay margin {a.delay_margin_s:.3g} s", fontsize=10)
    ax1.set_ylabel("magnitude (dB)")
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency (rad/s)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.4)
        ax.legend(fontsize=8, loc="upper right")
    return fig


def nichols(name, loop, a, fin="fin"):
    """Nichols chart of the loop at the plant input: open-loop phase vs gain, the critical points marked."""
    L = a.Lw
    ph = np.degrees(np.unwrap(np.angle(L)))
    mag = _db(L)
    fig, ax = plt.subplots(figsize=(6.5, 5))
    fixed_layout(fig)
    ax.plot(ph, mag, color=colour(name), label=f"L at the plant input ({fin})")
    for k in range(int(np.floor((ph.min() + 180) / 360)), int(np.ceil((ph.max() + 180) / 360)) + 1):
        x = -180 + 360 * k
        if ph.min() - 20 <= x <= ph.max() + 20:
            ax.plot([x], [0], "r+", ms=12, mew=2, label="critical point (-180 deg + k 360, 0 dB)" if k == 0 else None)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("open-loop phase (deg)")
    ax.set_ylabel("open-loop gain (dB)")
    ax.set_ylim(max(mag.min(), -80) - 5, min(mag.max(), 80) + 5)
    ax.set_title(f"{name}: Nichols chart, {loop} loop", fontsize=10)
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8, loc="best")
    return fig


def sensitivity(name, loop, a):
    w = a.w
    S = 1 / (1 + a.Lw)
    T = a.Lw / (1 + a.Lw)
    fig, ax = plt.subplots(figsize=(8, 3.8))
    fixed_layout(fig)
    ax.semilogx(w, _db(S), color=colour(name), label=f"S (Ms = {a.Ms:.2f}, {float(_db(a.Ms)):.1f} dB)")
    ax.semilogx(w, _db(T), "--", color=colour(name), label=f"T (Mt = {a.Mt:.2f}, {float(_db(a.Mt)):.1f} dB)")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("magnitude (dB)")
    ax.set_title(f"{name}: S and T at the plant input, {loop} loop")
    ax.grid(True, which="both", alpha=0.4)
    ax.legend(fontsize=8)
    return fig


def nyquist(name, loop, a):
    L = a.Lw
    r = np.abs(L)
    Lc = np.where(r > 5, L / r * (5 + np.log(r / 5)), L)  # compress large values to keep -1 readable
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    fixed_layout(fig)
    ax.plot(Lc.real, Lc.imag, color=colour(name), label="L(e^{jwh}), w > 0")
    ax.plot(Lc.real, -Lc.imag, ":", color=colour(name), label="w < 0")
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), color="0.7", lw=0.8, label="unit circle")
    ax.plot([-1], [0], "r+", ms=12, label="-1")
    ax.set_xlabel("real (magnitudes above 5 compressed logarithmically)")
    ax.set_ylabel("imaginary")
    ax.set_title(f"{name}: Nyquist, {loop} loop at the plant input")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8, loc="best")
    return fig


def steps(name, loop, curves, unit):
    """Nonlinear run vs the linear closed loop: a small step inside the linear region, the design step, a large step.

    The linear loop has no fin limit, rate limit or saturation; the bottom row draws its
    fin demand against the limit beside the nonlinear run's fin, so where the two depart
    it is plain that the fin saturated, not that the model is wrong.
    """
    keys = [k for k in ("small_step", "design_step", "large_step") if k in curves]
    fig, axs = plt.subplots(2, len(keys), figsize=(4.2 * len(keys), 6.2), sharex="col", squeeze=False)
    fixed_layout(fig, top=0.7, hspace=0.45, wspace=0.3)
    titles = {"small_step": "small step (linear region)", "design_step": "design step", "large_step": "large step"}
    for col, key in enumerate(keys):
        c = curves[key]
        ax, axf = axs[0, col], axs[1, col]
        ax.plot(c["t"], c["nl"], color=colour(name), label="nonlinear 6-DOF")
        ax.plot(c["t"], c["lin"], "--", color="k", lw=1, label="linear, no fin limit")
        ax.axhline(c["ref"], color="0.5", ls=":", label="reference")
        step = c["ref"] - c["nl"][0]
        ax.set_title(f"{loop} {titles[key]} {step:+.3g} {unit}", fontsize=9)
        ax.set_ylabel(f"{'depth z' if loop == 'depth' else 'heading psi'} ({unit})")
        if loop == "depth":
            ax.invert_yaxis()
        axf.plot(c["t"], c["fin_nl"], color=colour(name), label="fin, nonlinear run")
        axf.plot(c["t"], c["fin_lin"], "--", color="k", lw=1, label="fin demand, linear")
        for sgn in (-1, 1):
            axf.axhline(sgn * c["fin_limit"], color="r", lw=0.8, ls=":", label="fin limit" if sgn > 0 else None)
        peak = float(np.max(np.abs(c["fin_lin"])))
        if peak > 2 * c["fin_limit"]:  # keep the limit readable; say how far the demand went
            axf.set_ylim(-2 * c["fin_limit"], 2 * c["fin_limit"])
            axf.set_title(f"linear demand peaks at {peak:.0f} deg (off the axis)", fontsize=8)
        axf.set_xlabel("time (s)")
        axf.set_ylabel("fin (deg)")
        for a in (ax, axf):
            a.grid(True, alpha=0.4)
            a.legend(fontsize=7, loc="best")
    fig.suptitle(f"{name}: nonlinear 6-DOF vs linear closed loop", fontsize=10)
    return fig


def fins(name, traj, limit_deg, rate_deg_s):
    t = traj.t
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    fixed_layout(fig, hspace=0.1)
    for key, style in (("delta_s", "-"), ("delta_r", "--")):
        servo = traj.deg(f"{key}_servo")
        axs[0].plot(t, servo, style, label=f"{key} (servo)")
        axs[1].plot(t[1:], np.diff(servo) / (t[1] - t[0]), style, label=f"{key} rate")
    for sgn in (-1, 1):
        axs[0].axhline(sgn * limit_deg, color="r", lw=0.8, ls=":", label="fin limit" if sgn > 0 else None)
        if np.isfinite(rate_deg_s):
            axs[1].axhline(sgn * rate_deg_s, color="r", lw=0.8, ls=":", label="rate limit" if sgn > 0 else None)
    axs[0].set_ylabel("fin angle (deg)")
    axs[1].set_ylabel("fin rate (deg/s)")
    axs[1].set_xlabel("time (s)")
    axs[0].set_title(f"{name}: fins on the nonlinear run")
    for ax in axs:
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=8, loc="best")
    return fig


def off_axis(name, traj, loops):
    t = traj.t
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.5))
    fixed_layout(fig, top=0.5, wspace=0.35)
    axs[0].plot(t, np.degrees(np.unwrap(traj.psi)), color=colour(name))
    axs[0].set_ylabel("heading psi (deg)")
    axs[1].plot(t, traj.z, color=colour(name))
    axs[1].invert_yaxis()
    axs[1].set_ylabel("depth z (m)")
    axs[2].plot(t, traj.deg("phi"), color=colour(name), label="roll phi")
    axs[2].plot(t, traj.deg("theta"), "--", color=colour(name), label="pitch theta")
    axs[2].set_ylabel("attitude (deg)")
    axs[2].legend(fontsize=8)
    for ax in axs:
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.4)
    controlled = " and ".join(loops)
    fig.suptitle(f"{name}: all axes during the manoeuvre ({controlled} controlled)")
    return fig


def pole_zero(name, loop, poles, zeros):
    """Closed-loop poles and zeros in the z-plane, and a zoom on z = 1 where the slow modes crowd."""
    fig, axs = plt.subplots(1, 2, figsize=(10, 5))
    fixed_layout(fig, wspace=0.3)
    th = np.linspace(0, 2 * np.pi, 600)
    p = np.array([complex(*x) for x in poles])
    z = np.array([complex(*x) for x in zeros])
    near = np.abs(p - 1)
    near = near[near < 0.1]  # the slow modes: the zoom is sized to them
    r = max(0.005, 1.3 * float(np.max(near))) if len(near) else 0.1
    for ax, zoom in ((axs[0], False), (axs[1], True)):
        ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8, label="unit circle")
        ax.plot(p.real, p.imag, "x", color=colour(name), ms=8, label="closed-loop poles")
        if len(z):
            ax.plot(z.real, z.imag, "o", mfc="none", color=colour(name), ms=7, label="zeros (ref -> output)")
        ax.set_xlabel("real")
        ax.set_ylabel("imaginary")
        ax.grid(True, alpha=0.4)
        if zoom:
            ax.set_xlim(1 - r, 1 + r)
            ax.set_ylim(-r, r)
            ax.set_aspect("equal")
            ax.set_title(f"zoom on z = 1 (radius {r:.2g})", fontsize=9)
        else:
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{name}: closed-loop pole-zero map ({loop}, z-plane)", fontsize=9)
            ax.legend(fontsize=8, loc="lower left")
    return fig


def envelope(name, rows, requirements, design_speed: float):
    """Margins at each speed's own trim (design gains) and the nonlinear manoeuvre's figures vs speed.

    A requirement's dashed line is the bound each speed's run was judged by: a time bound is longer below
    ``design_speed`` (m/s), and the legend names an overshoot's other bound (either passes it).

    A speed with no admissible trim is marked INFEASIBLE on the speed axis and no line is
    drawn across it (NaN breaks the line); a flown speed whose figure has no point (a step
    that never settles, an infinite margin) is marked the same way in red, with what it is.
    """
    speeds = np.array([r["speed_m_s"] for r in rows])
    feasible = np.array([r["status"] != "INFEASIBLE" for r in rows])

    def series(get):
        return np.array([get(r) if ok else np.nan for r, ok in zip(rows, feasible)], float)

    panels = [
        ("gain_margin_db", "gain margin (dB)", lambda r: r["margins"].get("gain_margin_db", np.nan)),
        ("phase_margin_deg", "phase margin (deg)", lambda r: r["margins"].get("phase_margin_deg", np.nan)),
        ("delay_margin_s", "delay margin (s)", lambda r: r["margins"].get("delay_margin_s", np.nan)),
    ]
    metrics = rows[feasible.argmax()]["metrics"] if feasible.any() else {}
    for loop, unit in (("depth", "m"), ("heading", "deg")):
        if f"{loop}_settling_time_s" in metrics:
            panels.append(
                (
                    f"{loop}_settling_time_s",
                    f"{loop} settling time (s)",
                    lambda r, k=f"{loop}_settling_time_s": r["metrics"].get(k, np.nan),
                )
            )
            panels.append(
                (
                    f"{loop}_overshoot_{unit}",
                    f"{loop} overshoot ({unit})",
                    lambda r, k=f"{loop}_overshoot_{unit}": r["metrics"].get(k, np.nan),
                )
            )
    fig, axs = plt.subplots(1, len(panels), figsize=(3.1 * len(panels), 3.3), squeeze=False)
    fixed_layout(fig, top=0.55, wspace=0.55)
    for ax, (key, label, get) in zip(axs[0], panels):
        y = series(get)
        ax.plot(speeds, y, "o-", color=colour(name))
        for s, v in zip(speeds[feasible & ~np.isfinite(y)], y[feasible & ~np.isfinite(y)]):
            # no point to draw: a step that never settles, or an infinite margin; marked across the axes
            # like an infeasible speed (a label at the top edge sat on a requirement line drawn there)
            words = (
                ("never settles" if key.endswith("settling_time_s") else "no value")
                if np.isnan(v)
                else ("infinite" if v > 0 else "-infinite")
            )
            ax.axvline(s, color="tab:red", lw=0.8, ls=":")
            ax.annotate(
                words, (s, 0.5), xycoords=("data", "axes fraction"), rotation=90, ha="center", va="center", fontsize=7,
                color="tab:red", bbox={"boxstyle": "square,pad=0.15", "fc": "white", "ec": "none"},
            )  # fmt: skip
        bound = requirements.get(f"{key}_min", requirements.get(f"{key}_max"))
        if bound is not None:
            words = bound_label(requirements, key, design_speed, sep=",\n") or f"requirement {bound:g}"  # narrow panels
            judged = series(lambda r, k=f"{key}_max": r.get("bounds", {}).get(k, np.nan))
            if np.any(np.isfinite(judged) & (judged != bound)):  # scaled at some speed: the bound there
                ax.plot(speeds, judged, color="r", ls="--", lw=0.8, label=words)
            else:
                ax.axhline(bound, color="r", ls="--", lw=0.8, label=words)
            ax.legend(fontsize=7, loc="best")
        for s in speeds[~feasible]:
            ax.axvline(s, color="0.5", lw=0.8, ls=":")
            ax.annotate(
                "INFEASIBLE",
                (s, 0.5),
                xycoords=("data", "axes fraction"),
                rotation=90,
                ha="center",
                va="center",
                fontsize=7,
                color="0.3",
            )
        pad = 0.1 * max(speeds.max() - speeds.min(), 0.1)
        ax.set_xlim(speeds.min() - pad, speeds.max() + pad)
        ax.set_xlabel("speed (m/s)")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.4)
    fig.suptitle(f"{name}: margins at each speed's own trim, and the manoeuvre flown there", fontsize=10)
    return fig
