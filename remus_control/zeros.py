"""Transmission zeros of a linear model, by the QZ algorithm (scipy), without python-control.

:mod:`remus_control.analysis` (the reports) and ``remus-control linearize`` read a loop's
zeros here, so that their numbers do not depend on which optional library is installed.
"""

from __future__ import annotations

import numpy as np

__all__ = ["transmission_zeros", "matrix_zeros"]


def matrix_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Zeros of the square system ``(A, B, C, D)``: the finite eigenvalues of ``[A B; C D] - lambda [I 0; 0 0]``.

    python-control's ``zeros`` switches to slycot's routine when slycot is installed,
    which orders (and rounds) the zeros differently; this one is scipy's QZ algorithm alone.
    """
    import scipy.linalg

    n = A.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    L = np.block([[A, B], [C, D]])
    M = np.pad(np.eye(n), ((0, C.shape[0]), (0, B.shape[1])))
    z = scipy.linalg.eigvals(L, M)
    return np.array([x for x in z if np.isfinite(x)], dtype=complex)


def transmission_zeros(sys) -> np.ndarray:
    """:func:`matrix_zeros` of a system with ``A``, ``B``, ``C`` and ``D`` (a python-control ``StateSpace``)."""
    return matrix_zeros(sys.A, sys.B, sys.C, sys.D)
