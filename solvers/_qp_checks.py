"""Numba kernels of the QP laws' per-step checks, one pass each instead of five NumPy
reductions: the extent of a QP's numbers (:func:`~.wqp._in_range`) and the constraint
residual of a backend's answer (:func:`~.qp.primal_error`).

Imported on the compiled path only (it imports Numba); ``nopython``, cached on disk. The
NumPy functions they replace stay the reference: ``tests/test_qprows.py`` compares them.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def extent(F, C):  # type: ignore[no-untyped-def]
    """``(max |F|, min_i max_j |C_ij|, max_i max_j |C_ij|)``: NaN from the first NaN on
    (as NumPy's ``max`` propagates it); ``0`` for an empty ``F``, ``(inf, 0)`` for an
    empty ``C``."""
    top = 0.0
    for i in range(F.shape[0]):
        for j in range(F.shape[1]):
            a = abs(F[i, j])
            if a != a:
                return a, a, a
            top = max(top, a)
    lo, hi = np.inf, 0.0
    for i in range(C.shape[0]):
        r = 0.0
        for j in range(C.shape[1]):
            a = abs(C[i, j])
            if a != a:
                return top, a, a
            r = max(r, a)
        lo = min(lo, r)
        hi = max(hi, r)
    return top, lo, hi


@njit(cache=True)
def primal_error(K, kl, ku, z):  # type: ignore[no-untyped-def]
    """Largest violation of ``kl <= K z <= ku`` relative to ``1 + |K z|_inf`` (inf for a
    NaN), as :func:`contopt.solvers.qp.primal_error`."""
    m = K.shape[0]
    if m == 0:
        return 0.0
    worst = -np.inf
    big = 0.0
    for i in range(m):
        s = 0.0
        for j in range(z.size):
            s += K[i, j] * z[j]
        v = max(kl[i] - s, s - ku[i])
        if v != v or s != s:
            return np.inf
        worst = max(worst, v)
        big = max(big, abs(s))
    err = worst / (1.0 + big)
    return err if err == err else np.inf


_WARM: list[bool] = []


def warm_up() -> None:
    """Run both kernels once on tiny arrays (compiling them, or loading them from
    Numba's cache), so that no control step pays for it."""
    if not _WARM:
        K = np.eye(2)
        extent(K, K)
        primal_error(K, np.zeros(2), np.ones(2), np.zeros(2))
        _WARM.append(True)
