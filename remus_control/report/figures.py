"""Figures of a design report (matplotlib, Agg backend: runs headless).

Every figure has axis labels with units, angles in degrees, a legend and a grid;
a design keeps its colour on every page (chosen from its name).
"""

from __future__ import annotations

import io
import zlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["colour", "png_bytes", "bode", "sensitivity", "nyquist", "steps", "fins", "off_axis", "pole_zero", "comparison"]

PALETTE = plt.get_cmap("tab10").colors


_ORDER: list[str] = []


def set_designs(names) -> None:
    """Fix the colours of a set of designs (sorted names take the palette in order)."""
    _ORDER[:] = sorted(names)


def colour(name: str):
    """The colour of a design, the same on every page of one build (a lone design: from its name)."""
    if name in _ORDER:
        return PALETTE[_ORDER.index(name) % len(PALETTE)]
    return PALETTE[zlib.crc32(name.encode()) % len(PALETTE)]


def png_bytes(fig) -> bytes:
    """PNG of a figure, without metadata that changes between runs; closes the figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-300))


def bode(name, loop, a, outer, fin="fin", out="output"):
    """Loop transfer at the plant input (and at the measured output) with the margins annotated."""
    w = a.w
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    c = colour(name)
    for resp, label, style in (
        (a.Lw, f"L at the plant input ({fin})", "-"),
        (outer["response"], f"L at the measured output ({out})", "--"),
    ):
        ax1.semilogx(w, _db(resp), style, color=c, label=label)
        ax2.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), style, color=c, label=label)
    ax1.axhline(0, color="k", lw=0.8)
    for k in range(-3, 3):
        ax2.axhline(-180 + 360 * k, color="k", lw=0.6, ls=":")
    wgc, wpc = a.gain_crossover_rad_s, a.phase_crossover_rad_s
    if np.isfinite(wgc):
        ax1.axvline(wgc, color="tab:green", lw=0.8)
        ax2.axvline(wgc, color="tab:green", lw=0.8)
        ax2.annotate(
            f"PM = {a.phase_margin_deg:.1f} deg at {wgc:.3g} rad/s",
            (wgc, 0.05),
            xycoords=("data", "axes fraction"),
            fontsize=8,
            color="tab:green",
        )
    if np.isfinite(wpc):
        ax1.axvline(wpc, color="tab:red", lw=0.8)
        ax1.annotate(
            f"GM = {a.gain_margin_db:.1f} dB at {wpc:.3g} rad/s",
            (wpc, 0.05),
            xycoords=("data", "axes fraction"),
            fontsize=8,
            color="tab:red",
        )
    ax1.set_title(f"{name}: {loop} loop, disk margin {a.disk_margin:.2f}, delay margin {a.delay_margin_s:.3g} s")
    ax1.set_ylabel("magnitude (dB)")
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency (rad/s)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.4)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def sensitivity(name, loop, a):
    w = a.w
    S = 1 / (1 + a.Lw)
    T = a.Lw / (1 + a.Lw)
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ax.semilogx(w, _db(S), color=colour(name), label=f"S (Ms = {a.Ms:.2f}, {float(_db(a.Ms)):.1f} dB)")
    ax.semilogx(w, _db(T), "--", color=colour(name), label=f"T (Mt = {a.Mt:.2f}, {float(_db(a.Mt)):.1f} dB)")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("magnitude (dB)")
    ax.set_title(f"{name}: S and T at the plant input, {loop} loop")
    ax.grid(True, which="both", alpha=0.4)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def nyquist(name, loop, a):
    L = a.Lw
    r = np.abs(L)
    Lc = np.where(r > 5, L / r * (5 + np.log(r / 5)), L)  # compress large values to keep -1 readable
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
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
    fig.tight_layout()
    return fig


def steps(name, loop, curves, unit):
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, title in ((axs[0], "design_step", "design step"), (axs[1], "large_step", "large step")):
        c = curves[key]
        ax.plot(c["t"], c["nl"], color=colour(name), label="nonlinear 6-DOF")
        ax.plot(c["t"], c["lin"], "--", color="k", lw=1, label="linear (decoupled model)")
        ax.axhline(c["ref"], color="0.5", ls=":", label="reference")
        ax.set_title(f"{name}: {loop} {title}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{'depth z' if loop == 'depth' else 'heading psi'} ({unit})")
        if loop == "depth":
            ax.invert_yaxis()
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def fins(name, traj, limit_deg, rate_deg_s):
    t = traj.t
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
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
    fig.tight_layout()
    return fig


def off_axis(name, traj, loops):
    t = traj.t
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.5))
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
    fig.tight_layout()
    return fig


def pole_zero(name, loop, poles, zeros):
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    th = np.linspace(0, 2 * np.pi, 300)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8, label="unit circle")
    p = np.array([complex(*x) for x in poles])
    z = np.array([complex(*x) for x in zeros])
    ax.plot(p.real, p.imag, "x", color=colour(name), ms=8, label="closed-loop poles")
    if len(z):
        ax.plot(z.real, z.imag, "o", mfc="none", color=colour(name), ms=7, label="zeros (ref -> output)")
    ax.set_xlabel("real")
    ax.set_ylabel("imaginary")
    ax.set_title(f"{name}: closed-loop pole-zero map ({loop}, z-plane)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def comparison(loop, entries):
    """Overlaid nonlinear design-step responses, normalised by the step, one colour per design."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for name, c in entries:
        y0 = c["nl"][0]
        ax.plot(c["t"], (c["nl"] - y0) / (c["ref"] - y0), color=colour(name), label=name)
    ax.axhline(1.0, color="0.5", ls=":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("response / step (-)")
    ax.set_title(f"{loop} step on the nonlinear 6-DOF model, all designs")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
