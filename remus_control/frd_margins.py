"""Stability margins of sampled frequency response data: python-control's FRD algorithm, vectorised.

``control.stability_margins(control.frd(Lw, w), returnall=True)`` fits an interpolating
parametric spline through the real and imaginary parts of the response (``splprep``,
``s = 0``, weights ``1 / (|L| + 0.001)``), finds the sign changes of the phase about
-180 deg, of ``|L| - 1`` and of the slope of ``|L + 1|`` on the grid, and refines each by
``brentq`` (or ``minimize_scalar``) on the spline. Its frequency response data object
evaluates the spline one frequency at a time (one ``splev`` call per point): on the loop
grids here (2000-3000 points, three passes) that was a quarter of a second per loop and
most of ``tune`` and ``report``'s margin time. :func:`stability_margins_frd` is the same
algorithm with the spline evaluated over the grid in one call; FITPACK evaluates each point
alike either way, so the figures are python-control's to the last bit
(``tests/test_frd_margins.py`` compares them).
"""

from __future__ import annotations

import numpy as np
import scipy.interpolate
import scipy.optimize

__all__ = ["stability_margins_frd", "disk_margins_frd"]


def stability_margins_frd(Lw: np.ndarray, w: np.ndarray):
    """``(GM, PM, SM, w_180, wc, wstab)`` of the loop response ``Lw`` on the grid ``w`` (rad/s), all crossings.

    As ``control.stability_margins(control.frd(Lw, w), returnall=True)``: gain margins
    (absolute), phase margins (deg, ``angle mod 360 - 180``), stability margins
    ``|1 + L|`` at their local minima, and the frequencies of each.
    """
    Lw = np.asarray(Lw, complex).ravel()
    w = np.asarray(w, float).ravel()
    degree = 3 if w.size > 3 else w.size - 1
    tck, _ = scipy.interpolate.splprep(u=w, x=[Lw.real, Lw.imag], w=1.0 / (np.abs(Lw) + 0.001), s=0.0, k=degree)

    def response(x) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, float))
        if x.size == 0:  # no crossing of that kind (FITPACK refuses an empty grid)
            return np.zeros(0, complex)
        re, im = scipy.interpolate.splev(x, tck, der=0)
        return np.asarray(re) + 1j * np.asarray(im)

    def mod(x):
        return np.abs(response(x)) - 1

    def arg(x):
        return np.angle(-response(x))

    def dstab(x):
        return np.abs(response(x) + 1.0)

    def scalar(f):
        return lambda x: float(f(x)[0])

    on_grid = response(w)
    widx = np.where(np.diff(np.sign(np.angle(-on_grid))))[0]
    widx = widx[np.real(on_grid[widx]) <= 0]
    w_180 = np.array([scipy.optimize.brentq(scalar(arg), w[i], w[i + 1]) for i in widx])
    widx = np.where(np.diff(np.sign(np.abs(on_grid) - 1)))[0]
    wc = np.array([scipy.optimize.brentq(scalar(mod), w[i], w[i + 1]) for i in widx])
    (widx,) = np.where(np.diff(np.sign(np.diff(np.abs(on_grid + 1.0)))) > 0)
    wstab = np.array([scipy.optimize.minimize_scalar(scalar(dstab), bracket=(w[i], w[i + 1])).x for i in widx])
    wstab = wstab[(wstab >= w[0]) * (wstab <= w[-1])]
    w180_resp, wc_resp, ws_resp = response(w_180), response(wc), response(wstab)
    with np.errstate(all="ignore"):  # |L| = 0 is fine and gives an infinite margin
        GM = 1.0 / np.abs(w180_resp)
    PM = np.remainder(np.angle(wc_resp, deg=True), 360.0) - 180.0
    SM = np.abs(ws_resp + 1.0)
    return GM, PM, SM, w_180, wc, wstab


def disk_margins_frd(Lw: np.ndarray):
    """Symmetric disk margins ``(DM, DGM, DPM)`` of a SISO loop at each point of its response ``Lw``.

    ``control.disk_margins(L, w, skew=0, returnall=True)``'s formulas (Seiler, Packard and
    Gahinet, 2020): ``alpha = 1 / |S - 1/2|`` with ``S = 1 / (1 + L)``, the gain range
    ``[(1 - alpha/2) / (1 + alpha/2), (1 + alpha/2) / (1 - alpha/2)]`` (dB, the nearer end) and
    the phase ``arccos((1 + g_min g_max) / (g_min + g_max))`` (deg; 90 when the range is
    unbounded, inf when nothing binds), vectorised over the grid from the response the
    margins are read on. python-control evaluates ``S`` again and, with slycot, takes each
    ``|S - 1/2|`` as a structured singular value (``ab13md``): the same figure for one loop
    (to 1e-9 in ``tests/test_frd_margins.py``; 4e-11 on the shipped loops), at 100 times the cost.
    """
    Lw = np.asarray(Lw, complex).ravel()
    with np.errstate(divide="ignore", invalid="ignore"):
        DM = 1.0 / np.abs(1.0 / (1.0 + Lw) - 0.5)
        g_min = (1 - 0.5 * DM) / (1 + 0.5 * DM)
        g_max = (1 + 0.5 * DM) / (1 - 0.5 * DM)
        DGM = 20 * np.log10(np.minimum(1 / g_min, g_max))
        DGM[np.isnan(DGM)] = np.inf
        c = (1 + g_min * g_max) / (g_min + g_max)
        DPM = np.where(np.abs(c) >= 1.0, np.inf, np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
        DPM[np.isinf(g_max)] = 90.0
    return DM, DGM, DPM
