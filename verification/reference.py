r"""Literal reference forms, used by the verification suite only (never by a controller).

* :func:`coupling_matrices` builds the coupling matrices of eq. (8) by their
  recursion :math:`X_P = J_P^+ - \sum_{Q \subsetneq P} X_Q`, over all :math:`2^m`
  subsets. ``method="recursion"`` is the printed recursion term by term
  (:math:`O(3^m)` sums, small m only); ``method="mobius"`` evaluates the same recursion
  with the subset-sum transform (:math:`O(m 2^m)`), for m up to about 16.
* :func:`literal_continuous_inverse` is the sum (7) over all :math:`2^m` subsets.
* :func:`literal_left`/:func:`literal_right` are eqs. (12)-(14) with their coupling
  matrices, the eigenbasis taken from ``numpy.linalg.eigh``.
  :func:`literal_left_as_printed`/:func:`literal_right_as_printed` use eq. (13) as
  printed (U for U^T).
* :func:`pinv_activated` is the known-discontinuous operator ``pinv(diag(h) J) diag(h)``.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from contopt.inverse import RCOND, batched_pinv, subset_masks

FloatArray = np.ndarray


def subset_pinvs(J: FloatArray, rcond: float = RCOND, damping: float = 0.0) -> FloatArray:
    """``pinv(H_P J)`` for every subset P (bit i of the index = row i), shape (2^m, n, m)."""
    m = J.shape[0]
    tol = rcond * float(np.linalg.norm(J))
    masks = subset_masks(m)
    return batched_pinv(masks[:, :, None] * J[None], tol, damping)


def coupling_matrices(
    J: FloatArray, rcond: float = RCOND, damping: float = 0.0, method: str = "mobius"
) -> FloatArray:
    """Coupling matrices X_P of eq. (8), indexed by the bit mask of P, shape (2^m, n, m)."""
    m = J.shape[0]
    Jp = subset_pinvs(J, rcond, damping)
    if method == "recursion":
        if m > 10:
            raise ValueError("the term-by-term recursion is for m <= 10")
        X = np.zeros_like(Jp)
        order = sorted(range(1 << m), key=lambda s: bin(s).count("1"))
        for P in order:
            if P == 0:
                continue  # X_empty = 0
            acc = Jp[P].copy()
            sub = (P - 1) & P
            while True:  # every proper subset Q of P
                acc -= X[sub]
                if sub == 0:
                    break
                sub = (sub - 1) & P
            X[P] = acc
        return X
    if method != "mobius":
        raise ValueError(f"unknown method {method!r}")
    X = Jp.copy()
    X[0] = 0.0
    for i in range(m):  # Möbius transform over the subset lattice
        bit = 1 << i
        idx = np.arange(1 << m)
        has = (idx & bit) != 0
        X[idx[has]] -= X[idx[has] ^ bit]
    return X


def literal_continuous_inverse(
    J: FloatArray,
    h: FloatArray,
    rcond: float = RCOND,
    damping: float = 0.0,
    method: str = "mobius",
) -> FloatArray:
    """Eq. (7): the sum over all 2^m subsets of (prod_{i in P} h_i) X_P."""
    m = J.shape[0]
    X = coupling_matrices(J, rcond, damping, method)
    masks = subset_masks(m)
    coef = np.prod(np.where(masks > 0, h[None, :], 1.0), axis=1)
    return np.tensordot(coef, X, axes=1)


def literal_left(Q: FloatArray, W: FloatArray, rcond: float = RCOND) -> FloatArray:
    """Eq. (13), corrected: Q^{(+)W} = (U^T Q)^{S(+)} U^T with W = U S U^T."""
    sigma, U = np.linalg.eigh(0.5 * (W + W.T))
    sigma = np.clip(sigma, 0.0, 1.0)
    Qu = U.T @ Q
    tol_scale = float(np.linalg.norm(Q)) / max(float(np.linalg.norm(Qu)), 1e-300)
    return literal_continuous_inverse(Qu, sigma, rcond * tol_scale) @ U.T


def literal_left_as_printed(Q: FloatArray, W: FloatArray, rcond: float = RCOND) -> FloatArray:
    """Eq. (13) exactly as printed, with the trailing factor U instead of U^T."""
    sigma, U = np.linalg.eigh(0.5 * (W + W.T))
    sigma = np.clip(sigma, 0.0, 1.0)
    return literal_continuous_inverse(U.T @ Q, sigma, rcond) @ U


def literal_right(J: FloatArray, W: FloatArray, rcond: float = RCOND) -> FloatArray:
    """Eq. (14): J^{W(+)} = ((J^T)^{(+)W})^T."""
    return literal_left(J.T, W, rcond).T


def literal_right_as_printed(J: FloatArray, W: FloatArray, rcond: float = RCOND) -> FloatArray:
    """Eq. (14) on eq. (13) as printed: ((J^T)^{(+)W})^T with U for U^T in (13)."""
    return literal_left_as_printed(J.T, W, rcond).T


def pinv_activated(J: FloatArray, h: FloatArray, rcond: float = RCOND) -> FloatArray:
    """The classical operator of eq. (3), ``pinv(diag(h) J) diag(h)``: discontinuous.

    Its rank tolerance is the library's (``rcond * ||J||_F``), so that a comparison
    isolates the discontinuity and not numpy's default cut-off (which on a row of
    1e-84 returns entries of 1e84).
    """
    HJ = h[:, None] * J
    return batched_pinv(HJ, rcond * float(np.linalg.norm(J)), 0.0) * h[None, :]


def binary_reference(J: FloatArray, h: FloatArray, rcond: float = RCOND) -> FloatArray:
    """``(H J)^+ H`` for binary h, computed from the selected rows only."""
    m, n = J.shape
    out = np.zeros((n, m))
    sel = np.flatnonzero(h > 0.5)
    if sel.size:
        tol = rcond * float(np.linalg.norm(J))
        out[:, sel] = batched_pinv(J[sel], tol, 0.0)
    return out


def all_subsets(m: int) -> list[tuple[int, ...]]:
    """Every subset of range(m), as tuples, smallest first."""
    return [c for r in range(m + 1) for c in combinations(range(m), r)]
