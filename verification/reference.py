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


# ------------------------------------------------------------------ whole hierarchies


def _svd_inverse(
    M: FloatArray,
    tol: float,
    stats: dict[str, float] | None = None,
    norm: float = 0.0,
    weight: float = 1.0,
) -> tuple[FloatArray, FloatArray]:
    r"""``(M^+, V_k)`` of one matrix by numpy's SVD, singular values ``<= tol`` (absolute)
    dropped: the pseudo-inverse and the orthonormal rows spanning M's row space.

    ``stats`` gathers the conditioning of the decisions: ``kappa``, the largest
    :math:`\|J\|_F / (s_{min}\,\sigma_{min})` over the matrices inverted (``norm`` =
    :math:`\|J\|_F`, ``weight`` = :math:`\sigma_{min}`, the smallest eigenvalue of
    :math:`P` among the matrix's columns: an eigenvector of eigenvalue :math:`\sigma`
    is known to :math:`\epsilon/\sigma` only, so a column :math:`Ju` carries round-off
    of :math:`\epsilon\|J\|/\sigma`); ``margin``, the smallest distance of a singular
    value to the cut-off in units of that round-off (below 1 the rank decision is taken
    by round-off: the law's pole, see PITFALLS.md)."""
    if M.size == 0:
        return np.zeros((M.shape[1], M.shape[0])), np.zeros((0, M.shape[1]))
    u, s, vt = np.linalg.svd(M, full_matrices=False)
    keep = s > tol
    if stats is not None and norm > 0.0:
        eps = float(np.finfo(float).eps)
        floor = 10.0 * eps * norm / weight
        if keep.any():
            k = norm / (float(s[keep][-1]) * weight)
            stats["kappa"] = max(stats.get("kappa", 1.0), k)
        if s.size:
            d = float(np.abs(s - tol).min()) / floor
            stats["margin"] = min(stats.get("margin", np.inf), d)
    return (vt[keep].T / s[keep]) @ u[:, keep].T, vt[keep]


def nullspace_hierarchy(
    Js: list[FloatArray],
    refs: list[FloatArray],
    hs: list[FloatArray | None],
    rcond: float = RCOND,
    stats: dict[str, float] | None = None,
) -> FloatArray:
    r"""The pseudo-inverse hierarchy (eq. (6)) in null-space coordinates, independently
    of the laws' code: :math:`Z_{i-1}` an orthonormal basis of the freedom the levels
    above leave (``scipy.linalg.null_space`` of the stacked activated rows above, at an
    absolute rank tolerance),
    :math:`\dot q_i = \dot q_{i-1} + Z_{i-1}(H_iJ_iZ_{i-1})^+H_i(r_i - J_i\dot q_{i-1})`,
    each inverse at the cut-off ``rcond * ||J_i||_F`` of the laws. The stacked rows'
    null space is cut at ``rcond`` times the largest of the levels' norms (scipy's
    ``null_space`` is relative to the largest singular value): the same decisions as the
    laws' per-level ones wherever no projected singular value lies within a few orders
    of the threshold (the stacks this is used on: duplicated rows exact, or with noise
    of 1e-9 or more). ``stats``: see :func:`_svd_inverse`."""
    from scipy.linalg import null_space

    n = Js[0].shape[1]
    dq = np.zeros(n)
    above: list[FloatArray] = []
    top = 0.0
    for J, r, h in zip(Js, refs, hs, strict=True):
        HJ = J if h is None else h[:, None] * J
        if above:
            A = np.vstack(above)
            smax = float(np.linalg.norm(A, 2))
            Z = null_space(A, rcond=rcond * top / smax if smax > 0 else 0.0)
        else:
            Z = np.eye(n)
        if Z.shape[1]:
            nJ = float(np.linalg.norm(J))
            Mp, _ = _svd_inverse(HJ @ Z, rcond * nJ, stats, nJ)
            e = r - J @ dq
            dq = dq + Z @ (Mp @ (e if h is None else h * e))
        above.append(HJ)
        top = max(top, float(np.linalg.norm(J)))
    return dq


def literal_hierarchy(
    Js: list[FloatArray],
    refs: list[FloatArray],
    hs: list[FloatArray | None],
    rcond: float = RCOND,
    snap_tol: float | None = None,
    stats: dict[str, float] | None = None,
) -> tuple[FloatArray, list[FloatArray]]:
    r"""The continuous hierarchy (eqs. (11), (14)-(16), with the corrected projector of
    departure 1 of :mod:`contopt.solvers.continuous`) by its literal sums, independently
    of the laws' kernels: at each level, with :math:`P^{i-1} = U\Sigma U^\top` (the
    canonical basis while P is diagonal, ``numpy.linalg.eigh`` once it is not; eigenvalues
    within ``snap_tol`` of 0 or 1 taken as 0 or 1, default ``SNAP_TOL``),

    .. math::

        X = \sum_{R,S} w_R(h)\,w_S(\sigma)\,U(D_RJUD_S)^+, \qquad
        P^i = U\Big(\Sigma - \sum_{R,S} w_Rw_S\,V_{RS}^\top V_{RS}\Big)U^\top,

    over every subset R of the partial rows and S of the partial eigen-directions (rows
    and directions at 1 always in, at 0 never), :math:`V_{RS}` the orthonormal rows of
    :math:`D_RJUD_S`'s row space, every pseudo-inverse by numpy's SVD at the absolute
    cut-off ``rcond * ||J||_F``. Exponential in the partial rows and directions: small
    stacks only. ``stats``: see :func:`_svd_inverse`."""
    from contopt.inverse import SNAP_TOL

    snap_tol = SNAP_TOL if snap_tol is None else snap_tol
    n = Js[0].shape[1]
    dq = np.zeros(n)
    P = np.eye(n)
    projs: list[FloatArray] = []
    for J, r, h in zip(Js, refs, hs, strict=True):
        m = J.shape[0]
        hv = np.ones(m) if h is None else h
        diagonal = np.count_nonzero(P - np.diag(np.diagonal(P))) == 0
        if diagonal:
            sigma, U = np.diagonal(P).copy(), np.eye(n)
        else:
            sigma, U = np.linalg.eigh(0.5 * (P + P.T))
        sigma = np.where(sigma < snap_tol, 0.0, np.where(sigma > 1.0 - snap_tol, 1.0, sigma))
        B = J @ U
        nJ = float(np.linalg.norm(J))
        tol = rcond * nJ
        pr = [i for i in range(m) if 0.0 < hv[i] < 1.0]
        pc = [j for j in range(n) if 0.0 < sigma[j] < 1.0]
        X = np.zeros((n, m))
        Z = np.zeros((n, n))
        for R in all_subsets(len(pr)):
            rows = (hv >= 1.0).astype(float)
            rows[[pr[i] for i in R]] = 1.0
            wR = float(np.prod([hv[i] if k in R else 1.0 - hv[i] for k, i in enumerate(pr)]))
            for S in all_subsets(len(pc)):
                cols = (sigma >= 1.0).astype(float)
                cols[[pc[j] for j in S]] = 1.0
                wS = float(
                    np.prod([sigma[j] if k in S else 1.0 - sigma[j] for k, j in enumerate(pc)])
                )
                w = wR * wS
                if w == 0.0:
                    continue
                sel = cols > 0.0
                wmin = float(sigma[sel].min()) if sel.any() and not diagonal else 1.0
                Mp, Vk = _svd_inverse(rows[:, None] * B * cols[None, :], tol, stats, nJ, wmin)
                X += w * Mp
                Z += w * (Vk.T @ Vk)
        dq = dq + U @ (X @ (r - J @ dq))
        P = U @ (np.diag(sigma) - Z) @ U.T
        P = 0.5 * (P + P.T)
        projs.append(P)
    return dq, projs
