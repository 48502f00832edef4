r"""The continuous inverse of Mansard & Khatib (ICRA 2008), eqs. (7)-(14).

Definition (eqs. (7)-(8)). For :math:`J \in \mathbb{R}^{m\times n}` and
:math:`h \in [0,1]^m`, with :math:`J_{\mathcal P} = H_{\mathcal P} J` (rows outside
:math:`\mathcal P` zeroed) and the coupling matrices
:math:`X_{\mathcal P} = J_{\mathcal P}^+ - \sum_{\mathcal Q \subsetneq \mathcal P} X_{\mathcal Q}`,

.. math:: J^{H\oplus} = \sum_{\mathcal P} \Big(\prod_{i\in\mathcal P} h_i\Big) X_{\mathcal P}.

Möbius inversion of (8) gives :math:`X_{\mathcal P} = \sum_{\mathcal Q\subseteq\mathcal P}
(-1)^{|\mathcal P|-|\mathcal Q|} J_{\mathcal Q}^+`, and substituting in (7):

.. math::

    J^{H\oplus} = \sum_{\mathcal Q} w_{\mathcal Q}(h)\, J_{\mathcal Q}^+, \qquad
    w_{\mathcal Q}(h) = \prod_{i\in\mathcal Q} h_i \prod_{j\notin\mathcal Q} (1-h_j).

This is the form computed here. The weights are those of independent Bernoulli
draws: a subset missing a row with :math:`h_i = 1`, or holding one with
:math:`h_i = 0`, has weight 0, so only the :math:`2^k` subsets of the :math:`k`
partially active rows are formed (rows at 1 are always in, rows at 0 never).
When the active rows split into groups with mutually orthogonal row spaces, every
:math:`J_{\mathcal Q}^+` is the concatenation of the groups' pseudo-inverses and the
weights of each group sum to 1, so the sum factorises into a sum over groups: the
cost is :math:`\sum_g 2^{k_g}`, not :math:`2^{\sum_g k_g}`. A group made of one row
:math:`j` gives :math:`h_j j^\top/\|j\|^2`: orthonormal rows make the inverse linear in h.

Non-diagonal activations (eqs. (12)-(14)). For a symmetric
:math:`W = U\,\mathrm{diag}(\sigma)\,U^\top` with :math:`\sigma\in[0,1]`,
:math:`(WQ)^+W = (S Q_u)^+ S U^\top` with :math:`Q_u = U^\top Q`; eq. (12) prints the
last factor as :math:`U`, which is a typesetting error (it is :math:`U^\top`; the
check is :func:`contopt.verification.properties.check_left_projector`). Hence
:math:`Q^{\oplus W} = Q_u^{S\oplus}\,U^\top` (eq. (13), same correction) and the
column form :math:`J^{W\oplus} = ((J^\top)^{\oplus W})^\top =
\sum_{\mathcal Q} w_{\mathcal Q}(\sigma)\, U (J U D_{\mathcal Q})^+` (eq. (14)).

Departure, documented: where :math:`W` has a *repeated* eigenvalue strictly inside
(0, 1), the sum depends on the basis chosen inside that eigenspace (the paper's
definition is not a function of W there), so it is not continuous in W across
eigenvalue crossings. A diagonal W always uses the canonical basis, so paths of
diagonal activations (joint limits) stay continuous.

Rank tolerance. Every subset pseudo-inverse treats singular values below
``rcond * ||J||_F`` as zero. The threshold uses the Frobenius norm of the whole
matrix, not of the subset, so the rank decisions do not depend on h (a threshold
that moved with h would itself create jumps). ``damping = lam > 0`` replaces each
:math:`1/s` by :math:`s/(s^2+\lambda^2)`, the singularity-robust (damped
least-squares) inverse; at binary h it equals :math:`(HJ)^\top(HJJ^\top H +
\lambda^2 I)^{-1} H`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dgesdd as _dgesdd
from scipy.linalg.lapack import dsyevd as _dsyevd

from contopt._signature import checked, checked_init
from contopt._validate import FloatArray, as_activation, as_matrix, as_symmetric_activation
from contopt.exceptions import EnumerationTooLarge, InputError

#: Default relative rank tolerance (of ``||J||_F``) of every subset pseudo-inverse.
RCOND = 1e-10
#: Default tolerance on the symmetry of an activation matrix W (relative to max|W|).
SYM_TOL = 1e-9
#: Default tolerance on the eigenvalues of W outside [0, 1] before clipping.
EIG_TOL = 1e-9
#: Eigenvalues of W within this distance of 0 or 1 are taken as exactly 0 or 1.
SNAP_TOL = 1e-10
#: Default cap on the number of subsets one inverse may enumerate.
MAX_SUBSETS = 1 << 16
#: Two rows are treated as orthogonal when |<a, b>| <= COUPLING_TOL * |a| |b|.
COUPLING_TOL = 1e-12


@checked_init
@dataclass(frozen=True)
class InverseOptions:
    """Numerical options shared by every continuous inverse.

    Attributes
    ----------
    rcond : float
        Singular values at or below ``rcond * ||J||_F`` are treated as zero, on every
        path: a posture (orthonormal columns, singular values 1) is dropped once
        ``rcond * ||J||_F >= 1``, also where the laws take its shortcut.
    damping : float
        Damping :math:`\\lambda \\ge 0` of the singularity-robust inverse (0: none).
    max_subsets : int
        Largest number of subset factorisations allowed in one call, 1 to 2^62.
    """

    rcond: float = RCOND
    damping: float = 0.0
    max_subsets: int = MAX_SUBSETS

    def __post_init__(self) -> None:
        # reals (numbers.Real: Fraction, numpy scalars, ints) are kept as floats, the
        # type every path computes with (a Fraction reached np.isfinite: TypeError)
        for name in ("rcond", "damping"):
            v = getattr(self, name)
            ok = isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)
            try:
                f = float(v) if ok else math.nan
            except (OverflowError, ValueError, TypeError):
                f = math.nan
            if not (math.isfinite(f) and f >= 0.0):
                raise InputError(name, "a finite real number >= 0", _short(v))
            object.__setattr__(self, name, f)
        k = self.max_subsets
        if not (
            isinstance(k, numbers.Integral)
            and not isinstance(k, bool | np.bool_)
            and 1 <= k <= MAX_SUBSETS_LIMIT
        ):
            raise InputError("max_subsets", "an integer in 1..2^62", _short(self.max_subsets))
        object.__setattr__(self, "max_subsets", int(k))


def _short(v: object) -> str:
    """``repr(v)``, cut to 60 characters (an integer of 400 digits)."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


#: Largest ``max_subsets`` accepted: the compiled kernels take it as a 64-bit integer
#: (2^63 raised OverflowError there), and 2^62 leaves them room to compare ``2^k``.
MAX_SUBSETS_LIMIT = 1 << 62


DEFAULT = InverseOptions()


# --------------------------------------------------------------------------- kernels


def batched_pinv(M: FloatArray, tol: float, damping: float) -> FloatArray:
    """Pseudo-inverses of a stack ``M`` of shape (..., r, c), returned as (..., c, r).

    Singular values ``<= tol`` are dropped; ``damping > 0`` filters the others as
    ``s / (s^2 + damping^2)``.
    """
    if M.ndim == 2 and M.size:
        # one matrix: LAPACK's dgesdd directly (half the cost of numpy's wrapper)
        u, s, vt, info = _dgesdd(M, full_matrices=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"dgesdd failed (info={info})")
    else:
        u, s, vt = np.linalg.svd(M, full_matrices=False)
    inv = _filtered(s, tol, damping)
    return np.matmul(np.swapaxes(vt, -1, -2) * inv[..., None, :], np.swapaxes(u, -1, -2))


def _filtered(s: FloatArray, tol: float, damping: float) -> FloatArray:
    """The inverse's singular values: ``1/s`` (or ``s / (s^2 + damping^2)``), 0 at or
    below ``tol``."""
    if damping > 0.0:
        with np.errstate(divide="ignore", invalid="ignore"):  # 0 / 0 where s = 0: masked
            return np.where(s > tol, s / (s * s + damping * damping), 0.0)
    with np.errstate(divide="ignore"):
        return np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)


#: What a mixture's projector is: None (not wanted), ``"cols"`` (the mixture of the
#: projectors onto the subset matrices' column spaces, r x r) or ``"rows"`` (onto their
#: row spaces, c x c).
Proj = str | None


def svd_mixture(
    M: FloatArray, w: FloatArray, tol: float, damping: float, proj: Proj
) -> tuple[FloatArray, FloatArray | None]:
    r"""``(sum_s w_s M_s^#, sum_s w_s P_s)`` from one batched SVD of a stack ``M`` (S, r, c).

    The inverse is :func:`batched_pinv`'s; each projector is taken from the orthonormal
    singular vectors kept at the rank tolerance, :math:`U_k U_k^\top` (``"cols"``) or
    :math:`V_k V_k^\top` (``"rows"``), exact to round-off. The products
    :math:`M M^+` or :math:`M^+ M` carry errors of eps * cond(M) in the directions they
    remove (2.8e-4 in a 6 x 3 mixture of singular values down to 1e-9)."""
    u, sv, vt = np.linalg.svd(M, full_matrices=False)
    inv = _filtered(sv, tol, damping)
    X = _wsum(w, np.matmul(np.swapaxes(vt, -1, -2) * inv[..., None, :], np.swapaxes(u, -1, -2)))
    if proj is None:
        return X, None
    keep = (sv > tol)[..., None, :]
    if proj == "cols":
        B = u * keep
        return X, _wsum(w, B @ np.swapaxes(B, -1, -2))
    Vk = np.swapaxes(vt, -1, -2) * keep
    return X, _wsum(w, Vk @ np.swapaxes(Vk, -1, -2))


def pinv_and_row_space(M: FloatArray, tol: float, damping: float) -> tuple[FloatArray, FloatArray]:
    """``(M^#, V_k)`` from one SVD of a matrix ``M`` (r, c): the inverse of
    :func:`batched_pinv` and the orthonormal rows ``V_k`` (k, c) spanning M's row space at
    that rank, so that ``V_k^T V_k`` is the projector ``M^+ M`` exact to round-off (the
    product ``M^+ M`` carries errors of eps * cond(M) near a singularity)."""
    if M.size == 0:
        return np.zeros((M.shape[1], M.shape[0])), np.zeros((0, M.shape[1]))
    u, s, vt, info = _dgesdd(M, full_matrices=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgesdd failed (info={info})")
    return (vt.T * _filtered(s, tol, damping)) @ u.T, vt[s > tol]


def pinv_and_null_space(M: FloatArray, tol: float, damping: float) -> tuple[FloatArray, FloatArray]:
    """``(M^#, V_perp)`` from one full SVD of a matrix ``M`` (r, c) with r, c > 0: the
    inverse of :func:`batched_pinv` and the orthonormal rows ``V_perp`` (c - k, c)
    spanning M's null space at the rank k of the cut-off ``tol`` (absolute)."""
    u, s, vt, info = _dgesdd(M, full_matrices=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgesdd failed (info={info})")
    k = min(M.shape)
    inv = _filtered(s, tol, damping)
    X = (vt[:k].T * inv) @ u[:, :k].T
    return X, vt[int(np.count_nonzero(s > tol)) :]


@lru_cache(maxsize=32)
def _masks(k: int) -> FloatArray:
    s = np.arange(1 << k)[:, None]
    out = ((s >> np.arange(k)[None, :]) & 1).astype(float)
    out.flags.writeable = False
    return out


def subset_masks(k: int) -> FloatArray:
    """Matrix of shape (2^k, k) whose row s holds the bits of s (1 = in the subset)."""
    return _masks(k) if k <= 20 else _masks.__wrapped__(k)


def subset_weights(masks: np.ndarray, h: FloatArray) -> FloatArray:
    r"""Weights :math:`\prod_{i\in Q} h_i \prod_{j\notin Q}(1-h_j)` of every subset
    (``masks`` as :func:`subset_masks`, float or boolean)."""
    return np.multiply.reduce(np.where(masks, h, 1.0 - h), axis=1)


def _wsum(w: FloatArray, P: FloatArray) -> FloatArray:
    """``sum_s w[s] P[s]`` for a stack P of shape (S, a, b)."""
    return (w @ P.reshape(P.shape[0], -1)).reshape(P.shape[1:])


def frobenius(B: FloatArray) -> float:
    """``||B||_F`` (``vdot``: a quarter of the cost of ``einsum`` or ``norm`` here)."""
    return math.sqrt(float(np.vdot(B, B)))


def eigh(S: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (ascending) and eigenvectors of a symmetric matrix, by LAPACK's
    ``dsyevd`` directly (numpy's wrapper costs as much as the decomposition here)."""
    w, v, info = _dsyevd(S, compute_v=1, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dsyevd failed (info={info})")
    return w, v


def eigvalsh(S: FloatArray) -> FloatArray:
    """Eigenvalues (ascending) of a symmetric matrix, by LAPACK's ``dsyevd``."""
    w, _, info = _dsyevd(S, compute_v=0, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dsyevd failed (info={info})")
    return w


class _Pattern:
    """The masks of the subsets of k partial rows among r (cached per pattern).

    ``rowmask`` (2^k, r) holds 1 for the rows of each subset (rows always in
    included); ``bits`` (2^k, k) the partial rows' membership. The (2^k, r, r) stacks of
    the row Gram kernel are built on first use: ``outer`` (the products
    ``rowmask_i rowmask_j``), ``inside`` and ``outside`` (the diagonal matrices of
    ``rowmask`` and ``1 - rowmask``).
    """

    __slots__ = ("rowmask", "bits", "_stacks")

    def __init__(self, r: int, pidx: np.ndarray) -> None:
        k = pidx.size
        self.bits = subset_masks(k) > 0
        self.rowmask = np.ones((1 << k, r))
        self.rowmask[:, pidx] = self.bits
        self.bits.flags.writeable = False
        self.rowmask.flags.writeable = False
        self._stacks: tuple[FloatArray, FloatArray, FloatArray] | None = None

    def stacks(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(outer, inside, outside)``."""
        if self._stacks is None:
            rm = self.rowmask
            eye = np.eye(rm.shape[1])[None]
            out = (
                rm[:, :, None] * rm[:, None, :],
                rm[:, :, None] * eye,
                (1.0 - rm)[:, :, None] * eye,
            )
            for x in out:
                x.flags.writeable = False
            self._stacks = out
        return self._stacks


@lru_cache(maxsize=128)
def _cached_pattern(r: int, key: bytes) -> _Pattern:
    return _Pattern(r, np.frombuffer(key, dtype=np.intp))


#: Patterns of at most PATTERN_CACHE_K partial rows among at most PATTERN_CACHE_R rows
#: are cached (at most 2^6 x 32 x 32 x 3 floats, 1.5 MB, each).
PATTERN_CACHE_K = 6
PATTERN_CACHE_R = 32


def _pattern(r: int, pidx: np.ndarray) -> _Pattern:
    if pidx.size <= PATTERN_CACHE_K and r <= PATTERN_CACHE_R:
        return _cached_pattern(r, pidx.astype(np.intp).tobytes())
    return _Pattern(r, pidx)


def _enumerate(
    Ca: FloatArray,
    ha: FloatArray,
    partial: np.ndarray,
    tol: float,
    opts: InverseOptions,
    proj: Proj,
    K: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray | None]:
    """Mixture over the subsets of the partial rows of ``Ca`` (the others always in), and
    the mixture of their projectors (``proj``, see :data:`Proj`).

    ``K`` is the Gram matrix ``Ca Ca^T`` when the caller has it. The subset inverses
    go through one of three kernels, each a single batched LAPACK call: the row Gram
    matrices when the rows are independent, the column Gram matrices when the rows
    always in already have full column rank, the SVD otherwise (see
    :func:`_gram_rows`, :func:`_gram_cols`).
    """
    pidx = np.flatnonzero(partial)
    k = pidx.size
    if (1 << k) > opts.max_subsets:
        raise EnumerationTooLarge(
            f"{k} coupled partially active rows need 2^{k} subsets "
            f"(max_subsets={opts.max_subsets}); use damping or fewer partial rows"
        )
    r, c = Ca.shape
    pat = _pattern(r, pidx)
    w = subset_weights(pat.bits, ha[pidx])
    M = pat.rowmask[:, :, None] * Ca  # (2^k, r, c)
    out: tuple[FloatArray, FloatArray | None] | None = None
    if r <= c:
        out = _gram_rows(M, Ca @ Ca.T if K is None else K, pat, w, tol, opts.damping, proj)
    elif r - k >= c:
        out = _gram_cols(M, w, tol, opts.damping, proj)
    if out is not None:
        return out
    return svd_mixture(M, w, tol, opts.damping, proj)


#: The Gram kernels are used when the smallest eigenvalue of the worst-conditioned
#: subset Gram matrix exceeds GRAM_COND times a bound of the largest eigenvalue of
#: every subset's (every subset matrix then has a condition number below 1e3): their
#: round-off, eps * cond^2, stays below 1e-10 relative, and every singular value is far
#: above the rank tolerance, so the rank decisions are those of the SVD.
GRAM_COND = 1e-6


def _gram_accepted(inv_worst: FloatArray, top: float, tol: float) -> bool:
    r"""The guard of the Gram kernels, from the inverse of the worst-conditioned subset
    Gram matrix ``G``: :math:`\lambda_{min}(G) \ge 1/\|G^{-1}\|_F`, so
    ``||G^-1||_F * max(GRAM_COND * top, tol^2) < 1`` gives
    :math:`\lambda_{min} > GRAM\_COND \cdot top` and :math:`\sigma_{min} > tol`
    (``top`` bounds every subset's largest eigenvalue; a NaN fails the test).
    """
    g = math.sqrt(float(np.vdot(inv_worst, inv_worst)))
    return bool(g * max(GRAM_COND * top, tol * tol) < 1.0)


def _well_conditioned(G: FloatArray, tol: float, top: float | None = None) -> bool:
    """Whether the Gram matrix ``G`` is safely positive definite (see GRAM_COND).

    ``top`` bounds the largest eigenvalue of every subset Gram matrix (default: the
    largest of ``G`` itself, which bounds its principal submatrices). Used when the
    kernels are damped, where the inverses computed do not show the conditioning.
    """
    ev = eigvalsh(G)
    hi = float(ev[-1]) if top is None else top
    return bool(ev[0] > GRAM_COND * hi and ev[0] > tol * tol)


def _inverses(A: FloatArray) -> FloatArray | None:
    """Batched inverse, None where LAPACK finds a matrix singular."""
    try:
        return np.asarray(np.linalg.inv(A), dtype=float)
    except np.linalg.LinAlgError:
        return None


def _gram_rows(
    M: FloatArray,
    K: FloatArray,
    pat: _Pattern,
    w: FloatArray,
    tol: float,
    damping: float,
    proj: Proj,
) -> tuple[FloatArray, FloatArray | None] | None:
    r"""Subset inverses of independent rows through their Gram matrix ``K = C C^T``.

    With every subset of rows independent, :math:`(DC)^+ = C^\top D A^{-1}` with
    :math:`A = DKD + \lambda^2 D + (I - D)` (block diagonal: :math:`(K_{SS} +
    \lambda^2 I)^{-1}` on the subset, identity elsewhere), and
    :math:`(DC)(DC)^+ = DKDA^{-1}`: one batched inverse of r x r matrices instead of
    an SVD of every r x c subset matrix. Returns None when the rows are not safely
    independent (:data:`GRAM_COND`; by interlacing, the subset of all rows is the
    worst conditioned): the caller then takes the SVD.
    """
    if damping > 0.0 and not _well_conditioned(K, tol):
        return None
    outer, inside, outside = pat.stacks()
    DKD = K * outer
    fill = outside if damping == 0.0 else outside + (damping * damping) * inside
    Ainv = _inverses(DKD + fill)
    if Ainv is None or (damping == 0.0 and not _gram_accepted(Ainv[-1], float(K.trace()), tol)):
        return None
    P = np.swapaxes(M, 1, 2) @ Ainv  # (2^k, c, r): C^T D A^-1
    if proj is None:
        return _wsum(w, P), None
    # well conditioned (the guard above): the products are exact to about 1e-13
    return _wsum(w, P), _wsum(w, DKD @ Ainv if proj == "cols" else P @ M)


def _gram_cols(
    M: FloatArray, w: FloatArray, tol: float, damping: float, proj: Proj
) -> tuple[FloatArray, FloatArray | None] | None:
    r"""Subset inverses of full-column-rank subset matrices through ``G = M^T M``.

    When the rows always in have full column rank, so has every subset matrix
    :math:`M = DC`, and :math:`M^+ = (M^\top M + \lambda^2 I)^{-1} M^\top` (the damped
    form for :math:`\lambda > 0`): one batched inverse of c x c matrices. Returns None
    when the rows always in are not safely of full rank (the subset of those rows
    alone, the first, is the worst conditioned; adding rows only raises the Gram
    matrix): the caller then takes the SVD.
    """
    c = M.shape[2]
    top = float(np.vdot(M[-1], M[-1]))
    if damping > 0.0 and not _well_conditioned(M[0].T @ M[0], tol, top):
        return None
    Mt = np.swapaxes(M, 1, 2)
    G = Mt @ M
    if damping > 0.0:
        G = G + (damping * damping) * np.eye(c)[None]
    Ginv = _inverses(G)
    if Ginv is None or (damping == 0.0 and not _gram_accepted(Ginv[0], top, tol)):
        return None
    P = Ginv @ Mt  # (2^k, c, r)
    if proj is None:
        return _wsum(w, P), None
    return _wsum(w, P), _wsum(w, M @ P if proj == "cols" else P @ M)


def coupling_components(C: FloatArray) -> np.ndarray:
    """Label the rows of ``C`` by connected component of the coupling graph.

    Rows ``i`` and ``j`` are coupled when ``|<c_i, c_j>| > COUPLING_TOL |c_i| |c_j|``;
    rows in different components have mutually orthogonal spans. Returns an integer
    label per row (the smallest row index of its component).
    """
    r = C.shape[0]
    if r <= 1:
        return np.zeros(r, dtype=int)
    G = C @ C.T
    d = np.sqrt(np.diag(G))
    R = np.abs(G) > COUPLING_TOL * np.outer(d, d)
    R |= np.eye(r, dtype=bool)
    # transitive closure by repeated squaring: ceil(log2 r) boolean products
    for _ in range(int(np.ceil(np.log2(r))) + 1):
        R2 = (R.astype(np.uint8) @ R.astype(np.uint8)) > 0
        if (R2 == R).all():
            break
        R = R2
    return np.argmax(R, axis=1)


#: Below this many partial rows the coupling components are not looked for: one
#: batched kernel call over the 2^k subsets costs less than the search.
COMPONENT_MIN = 5


def _closed_form_gains(n2: FloatArray, tol: float, damping: float) -> FloatArray:
    """``1 / |c|^2`` (or ``1 / (|c|^2 + damping^2)``) of rows of squared norms n2, 0 below tol."""
    if damping > 0.0:
        return np.where(n2 > tol * tol, 1.0 / (n2 + damping * damping), 0.0)
    return np.where(n2 > tol * tol, 1.0 / np.where(n2 > 0, n2, 1.0), 0.0)


def _row_mixture(
    C: FloatArray, h: FloatArray, tol: float, opts: InverseOptions, proj: Proj
) -> tuple[FloatArray, FloatArray | None]:
    r"""Row-activated mixture of ``C`` (r, c) by ``h`` (r,).

    Returns ``X = sum_Q w_Q pinv(D_Q C)`` of shape (c, r) and the mixture of the subset
    matrices' projectors (``proj``): onto their column spaces,
    ``sum_Q w_Q (D_Q C) pinv(D_Q C)`` (r, r), or onto their row spaces,
    ``sum_Q w_Q pinv(D_Q C) (D_Q C)`` (c, c); each from an orthonormal basis where the
    subsets go through the SVD (:func:`svd_mixture`).
    """
    r, c = C.shape
    pos = h > 0.0
    if pos.all():
        active, Ca, ha = None, C, h
    else:
        active = np.flatnonzero(pos)
        if active.size == 0:
            return np.zeros((c, r)), _no_projector(proj, r, c)
        Ca, ha = C[active], h[active]
    partial = ha < 1.0
    if not partial.any():
        Xa, Ya = svd_mixture(Ca[None], _ONE, tol, opts.damping, proj)
        return _scatter(Xa, Ya, active, r, c, proj)
    K = None
    ra = Ca.shape[0]
    if ra <= c:
        # mutually orthogonal active rows (joint limits): X = sum_i h_i c_i^T / |c_i|^2.
        # Tested as max |<c_i, c_j>| <= COUPLING_TOL min |c_i|^2 (which implies the
        # pairwise test of coupling_components, in four calls instead of ten)
        K = Ca @ Ca.T
        d2 = np.diagonal(K)
        off2 = K * K
        off2.flat[:: ra + 1] = 0.0
        if float(off2.max()) <= (COUPLING_TOL * float(d2.min())) ** 2:
            g = _closed_form_gains(d2, tol, opts.damping)
            Xa = Ca.T * (ha * g)
            return _scatter(Xa, _closed_form_projector(Ca, ha, g, d2, proj), active, r, c, proj)
    if int(np.count_nonzero(partial)) < COMPONENT_MIN:
        Xa, Ya = _enumerate(Ca, ha, partial, tol, opts, proj, K)
        return _scatter(Xa, Ya, active, r, c, proj)
    return _by_components(Ca, ha, partial, tol, opts, proj, active, r, c)


_ONE = np.ones(1)
_ONE.flags.writeable = False


def _no_projector(proj: Proj, r: int, c: int) -> FloatArray | None:
    if proj is None:
        return None
    return np.zeros((r, r) if proj == "cols" else (c, c))


def _closed_form_projector(
    rows: FloatArray, h: FloatArray, g: FloatArray, n2: FloatArray, proj: Proj
) -> FloatArray | None:
    """The projector mixture of mutually orthogonal rows: ``diag(h g |c|^2)`` onto the
    column spaces, ``sum_i h_i g_i c_i c_i^T`` onto the row spaces."""
    if proj is None:
        return None
    if proj == "cols":
        return np.diag(h * g * n2)
    return (rows.T * (h * g)) @ rows


def _scatter(
    Xa: FloatArray,
    Ya: FloatArray | None,
    active: np.ndarray | None,
    r: int,
    c: int,
    proj: Proj = "cols",
) -> tuple[FloatArray, FloatArray | None]:
    """Place the mixture of the active rows into the full (c, r) and (r, r) results (a
    row-space projector, (c, c), needs no placing)."""
    if active is None:
        return Xa, Ya
    X = np.zeros((c, r))
    X[:, active] = Xa
    if Ya is None or proj == "rows":
        return X, Ya
    Y = np.zeros((r, r))
    Y[np.ix_(active, active)] = Ya
    return X, Y


def _by_components(
    Ca: FloatArray,
    ha: FloatArray,
    partial: np.ndarray,
    tol: float,
    opts: InverseOptions,
    proj: Proj,
    active: np.ndarray | None,
    r: int,
    c: int,
) -> tuple[FloatArray, FloatArray | None]:
    """The mixture as a sum over the coupling components (their costs add; so do their
    row-space projectors, the components' row spaces being orthogonal)."""
    ra = Ca.shape[0]
    Xa = np.zeros((c, ra))
    Ya = _no_projector(proj, ra, c)
    labels = coupling_components(Ca)
    comps = np.unique(labels)
    # components without partial rows: one pinv for all of them together (they are
    # mutually orthogonal, so the pinv of their stack is the concatenation)
    has_partial = np.zeros(ra, dtype=bool)
    for lab in comps:
        sel = labels == lab
        if partial[sel].any():
            has_partial[sel] = True

    def place(idx: np.ndarray, Xc: FloatArray, Yc: FloatArray | None) -> None:
        Xa[:, idx] = Xc
        if Ya is not None and Yc is not None:
            if proj == "cols":
                Ya[np.ix_(idx, idx)] = Yc
            else:
                Ya[...] += Yc

    fixed = np.flatnonzero(~has_partial)
    if fixed.size:
        place(fixed, *svd_mixture(Ca[fixed][None], _ONE, tol, opts.damping, proj))
    # single partial rows forming a component alone: closed form h c^T / |c|^2
    sizes = np.bincount(labels, minlength=ra)
    single = has_partial & (sizes[labels] == 1)
    if single.any():
        idx = np.flatnonzero(single)
        rows = Ca[idx]
        n2 = np.einsum("ij,ij->i", rows, rows)
        g = _closed_form_gains(n2, tol, opts.damping)
        place(idx, rows.T * (ha[idx] * g), _closed_form_projector(rows, ha[idx], g, n2, proj))
    # coupled components with partial rows: enumerate the partial rows of each
    for lab in comps:
        sel = np.flatnonzero(labels == lab)
        if not has_partial[sel[0]] or sel.size == 1:
            continue
        place(sel, *_enumerate(Ca[sel], ha[sel], partial[sel], tol, opts, proj))
    return _scatter(Xa, Ya, active, r, c, proj)


def _joint_mixture(
    B: FloatArray,
    hr: FloatArray,
    hc: FloatArray,
    tol: float,
    opts: InverseOptions,
) -> tuple[FloatArray, FloatArray]:
    r"""Rows and columns both activated.

    ``X = sum_{R,S} w_R(hr) w_S(hc) pinv(D_R B D_S)`` of shape (c, r) and
    ``Z = sum w pinv(M) M`` of shape (c, c) with ``M = D_R B D_S``, each projector from
    its SVD basis (:func:`svd_mixture`).
    """
    r, c = B.shape
    pr = np.flatnonzero((hr > 0) & (hr < 1))
    pc = np.flatnonzero((hc > 0) & (hc < 1))
    k = pr.size + pc.size
    if (1 << k) > opts.max_subsets:
        raise EnumerationTooLarge(
            f"{pr.size} partial rows and {pc.size} partial columns need 2^{k} subsets "
            f"(max_subsets={opts.max_subsets}); use damping or fewer partial rows"
        )
    masks = subset_masks(k)
    w = subset_weights(masks, np.concatenate([hr[pr], hc[pc]]))
    keep = w > 0.0
    masks, w = masks[keep], w[keep]
    rm = np.broadcast_to((hr >= 1.0).astype(float), (masks.shape[0], r)).copy()
    rm[:, pr] = masks[:, : pr.size]
    cm = np.broadcast_to((hc >= 1.0).astype(float), (masks.shape[0], c)).copy()
    cm[:, pc] = masks[:, pr.size :]
    M = rm[:, :, None] * B[None, :, :] * cm[:, None, :]
    X, Z = svd_mixture(M, w, tol, opts.damping, "rows")
    assert Z is not None
    return X, Z


def activated_inverse(
    B: FloatArray,
    h_rows: FloatArray | None,
    h_cols: FloatArray | None,
    opts: InverseOptions = DEFAULT,
    scale: float | None = None,
    want_proj: bool = True,
) -> tuple[FloatArray, FloatArray | None]:
    r"""Doubly activated continuous inverse, without argument checks (hot path).

    With :math:`D_R` the row selection of subset R (weights from ``h_rows``) and
    :math:`D_S` the column selection of subset S (weights from ``h_cols``),

    .. math::

        X = \sum_{R,S} w_R w_S\, (D_R B D_S)^+, \qquad
        Z = \sum_{R,S} w_R w_S\, (D_R B D_S)^+ (D_R B D_S).

    ``X`` (c, r) is the inverse; ``Z`` (c, c) the mixture of the row-space projectors,
    symmetric with ``0 <= Z <= diag(h_cols)`` (each projector lies under its
    :math:`D_S`, and :math:`\sum_S w_S D_S = \mathrm{diag}(h_{cols})`), each taken from
    its subset's SVD basis where the subset goes through the SVD (``X B`` carried errors of
    eps * cond^2 near a singularity: 2.8e-4 on a 6 x 3 J of singular values down to 1e-9).
    ``None`` stands for all ones. ``scale`` is the norm the rank tolerance is relative
    to (default ``||B||_F``).
    """
    r, c = B.shape
    tol = opts.rcond * (frobenius(B) if scale is None else scale)
    col_partial = h_cols is not None and _any_partial(h_cols)
    row_partial = h_rows is not None and _any_partial(h_rows)
    if col_partial and row_partial:
        assert h_rows is not None and h_cols is not None
        return _joint_mixture(B, h_rows, h_cols, tol, opts)
    if col_partial:
        assert h_cols is not None
        Bm = B if h_rows is None else B * (h_rows >= 1.0)[:, None]
        # columns activated: transpose, row-activate, transpose back (the column
        # spaces of the transposed subsets are the row spaces of the subsets)
        Xt, Y = _row_mixture(Bm.T, h_cols, tol, opts, "cols" if want_proj else None)
        return Xt.T, Y
    Bm = B if h_cols is None else B * (h_cols >= 1.0)[None, :]
    proj = "rows" if want_proj else None
    if h_rows is None:
        # no partial activation anywhere: one pseudo-inverse
        if not want_proj:
            return batched_pinv(Bm, tol, opts.damping), None
        X, Z = svd_mixture(Bm[None], _ONE, tol, opts.damping, proj)
        return X, Z
    return _row_mixture(Bm, h_rows, tol, opts, proj)


def _any_partial(h: FloatArray) -> bool:
    """Whether some entry of h lies strictly between 0 and 1."""
    return bool(np.count_nonzero(h * (1.0 - h)))


# --------------------------------------------------------------------------- public API


def unit_exponent(top: float) -> int:
    """The power of two ``k`` that brings ``top > 0`` into [0.5, 1) (0 for 0 or a value
    that is not finite): ``2^k x`` is exact, unlike a division by ``top``."""
    if top == 0.0 or not math.isfinite(top):
        return 0
    return -int(np.frexp(top)[1])


def _scaled(M: FloatArray, opts: InverseOptions) -> tuple[FloatArray, int, InverseOptions]:
    r"""``(2^k M, k, opts')`` with the power of two ``k`` that brings ``max |M|`` into
    [0.5, 1) (``k = 0`` for a zero matrix).

    The undamped inverses are homogeneous, :math:`(cJ)^{H\oplus} = J^{H\oplus}/c`, and the
    projectors invariant; factorising ``2^k M`` and scaling the inverse back by ``2^k``
    is exact (powers of two) and keeps every intermediate away from overflow and
    underflow, so the operators hold over the whole double range (without it the
    squared norms underflow below about 1e-154). The damped inverse is not homogeneous
    (``damping`` has the units of ``J``), but
    :math:`X_\lambda(J) = c\,X_{c\lambda}(cJ)` (each singular value's filter
    :math:`s / (s^2 + \lambda^2)`), so it is computed on ``2^k M`` with the damping
    ``2^k lambda`` (``opts'``; the damped projector likewise): its squares overflowed
    past entries of about 1e150, and entries of 1e-200 under a damping of 1e-10 gave 0
    for an inverse of 1e-180. With damping, ``k`` brings the larger of ``max |M|`` and
    ``lambda`` to about 1."""
    if M.size == 0:
        return M, 0, opts
    # the larger of the rows and the damping brought to about 1: the smaller one's
    # squares may underflow, negligibly beside the larger's
    k = unit_exponent(max(float(np.abs(M).max()), opts.damping))
    if k == 0:
        return M, 0, opts
    return np.ldexp(M, k), k, scaled_damping(opts, k)


def scaled_damping(opts: InverseOptions, k: int) -> InverseOptions:
    r"""``opts`` with its damping times ``2^k`` (unchanged when undamped), for rows scaled
    by ``2^k``: :math:`X_\lambda(J) = c\,X_{c\lambda}(cJ)`. The scaled damping never
    underflows to 0, which would select the undamped path."""
    if opts.damping == 0.0 or k == 0:
        return opts
    lam = math.ldexp(opts.damping, max(k, -1074 - math.frexp(opts.damping)[1]))
    return dataclasses.replace(opts, damping=max(lam, 5e-324))


def _unscaled(X: FloatArray, k: int, argument: str) -> FloatArray:
    """``2^k X``, refused when it is not representable (an inverse beyond 1.8e308)."""
    if k == 0:
        return X
    with np.errstate(over="ignore"):
        out = np.ldexp(X, k)
    if not np.isfinite(out).all():
        raise InputError(
            argument,
            "a matrix whose inverse is representable in double precision",
            f"entries of order {2.0 ** (-k):.3g} with an inverse beyond 1.8e308",
        )
    return out


def _options(rcond: float | None, damping: float, max_subsets: int | None) -> InverseOptions:
    return InverseOptions(
        rcond=RCOND if rcond is None else rcond,
        damping=damping,
        max_subsets=MAX_SUBSETS if max_subsets is None else max_subsets,
    )


@checked
def continuous_inverse(
    J: ArrayLike,
    h: ArrayLike,
    *,
    rcond: float | None = None,
    damping: float = 0.0,
    max_subsets: int | None = None,
) -> FloatArray:
    r"""Continuous inverse :math:`J^{H\oplus}` of eq. (7), activated by ``diag(h)``.

    Parameters
    ----------
    J : array_like, shape (m, n)
    h : array_like, shape (m,)
        Activations in [0, 1].
    rcond : float, optional
        Relative rank tolerance (of ``||J||_F``) of every subset pseudo-inverse
        (default :data:`RCOND`).
    damping : float
        Damping of the singularity-robust inverse (default 0: exact pseudo-inverses).
    max_subsets : int, optional
        Cap on the number of subset factorisations (default :data:`MAX_SUBSETS`).

    Returns
    -------
    ndarray, shape (n, m)
        Equal to ``pinv(diag(h) @ J) @ diag(h)`` when h is binary, continuous in h.
    """
    Jm = as_matrix(J, "J")
    hv = as_activation(h, "h", Jm.shape[0])
    opts = _options(rcond, damping, max_subsets)  # checks damping before its use
    Js, k, opts = _scaled(Jm, opts)
    X, _ = activated_inverse(Js, hv, None, opts, want_proj=False)
    return _unscaled(X, k, "J")


@checked
def continuous_inverse_left(
    Q: ArrayLike,
    W: ArrayLike,
    *,
    rcond: float | None = None,
    damping: float = 0.0,
    max_subsets: int | None = None,
    sym_tol: float = SYM_TOL,
    eig_tol: float = EIG_TOL,
) -> FloatArray:
    r"""Inverse of ``Q`` (m, n) activated on its rows by a symmetric ``W`` (m, m), eq. (13).

    :math:`Q^{\oplus W} = (U^\top Q)^{S\oplus}\,U^\top` with :math:`W = U S U^\top`
    (the printed eq. (12)-(13) has :math:`U` for :math:`U^\top`; see the module notes).
    Equal to ``pinv(W @ Q) @ W`` when W is an orthogonal projector. W must be symmetric
    within ``sym_tol`` and have eigenvalues in [0, 1] within ``eig_tol``.

    Returns
    -------
    ndarray, shape (n, m)
    """
    Qm = as_matrix(Q, "Q")
    _, U, sigma = as_symmetric_activation(W, "W", Qm.shape[0], sym_tol, eig_tol)
    opts = _options(rcond, damping, max_subsets)
    Qm, k, opts = _scaled(Qm, opts)
    scale = float(np.linalg.norm(Qm))
    if U is None:
        X, _ = activated_inverse(Qm, sigma, None, opts, scale=scale, want_proj=False)
        return _unscaled(X, k, "Q")
    sigma = snap(sigma)
    X, _ = activated_inverse(U.T @ Qm, sigma, None, opts, scale=scale, want_proj=False)
    return _unscaled(X @ U.T, k, "Q")


@checked
def continuous_inverse_right(
    J: ArrayLike,
    W: ArrayLike,
    *,
    rcond: float | None = None,
    damping: float = 0.0,
    max_subsets: int | None = None,
    sym_tol: float = SYM_TOL,
    eig_tol: float = EIG_TOL,
) -> FloatArray:
    r"""Inverse of ``J`` (m, n) activated on its columns by a symmetric ``W`` (n, n), eq. (14).

    :math:`J^{W\oplus} = ((J^\top)^{\oplus W})^\top = \sum_S w_S(\sigma)\,U (J U D_S)^+`.
    Equal to ``W @ pinv(J @ W)`` when W is an orthogonal projector; with a diagonal W it
    activates the columns of J directly.

    Returns
    -------
    ndarray, shape (n, m)
    """
    Jm = as_matrix(J, "J")
    _, U, sigma = as_symmetric_activation(W, "W", Jm.shape[1], sym_tol, eig_tol)
    opts = _options(rcond, damping, max_subsets)
    Jm, k, opts = _scaled(Jm, opts)
    scale = float(np.linalg.norm(Jm))
    if U is None:
        X, _ = activated_inverse(Jm, None, sigma, opts, scale=scale, want_proj=False)
        return _unscaled(X, k, "J")
    sigma = snap(sigma)
    X, _ = activated_inverse(Jm @ U, None, sigma, opts, scale=scale, want_proj=False)
    return _unscaled(U @ X, k, "J")


def snap(sigma: FloatArray, tol: float = SNAP_TOL) -> FloatArray:
    """Eigenvalues within ``tol`` of 0 or 1 set to exactly 0 or 1 (round-off of eigh)."""
    out = np.where(sigma < tol, 0.0, sigma)
    return np.where(out > 1.0 - tol, 1.0, out)


@checked
def null_space_projector(
    J: ArrayLike, h: ArrayLike, *, rcond: float | None = None, damping: float = 0.0
) -> FloatArray:
    r""":math:`P_\oplus = I - J^{H\oplus} J` of eq. (10): symmetric, eigenvalues in [0, 1].

    It is the convex combination :math:`\sum_Q w_Q (I - J_Q^+ J_Q)` of the null-space
    projectors of the subset matrices.
    """
    Jm = as_matrix(J, "J")
    hv = as_activation(h, "h", Jm.shape[0])
    opts = _options(rcond, damping, None)
    Jm, _, opts = _scaled(Jm, opts)  # the projector is scale-invariant: on 2^k J
    if opts.damping == 0.0:
        return _projector_mixture(Jm, hv, opts)
    X, _ = activated_inverse(Jm, hv, None, opts, want_proj=False)
    P = np.eye(Jm.shape[1]) - X @ Jm
    return 0.5 * (P + P.T)


def _projector_mixture(J: FloatArray, h: FloatArray, opts: InverseOptions) -> FloatArray:
    """``sum_Q w_Q (I - V_Q^T V_Q)`` with ``V_Q`` the orthonormal rows (SVD, rank
    tolerance ``rcond * ||J||_F``) spanning each subset matrix's row space: the undamped
    projector of eq. (10), each term exact to round-off.

    ``I - X J`` with the mixed inverse ``X`` carries errors of eps * cond^2 near a
    singularity (entries of 39 for a 6 x 3 J of singular values down to 1e-9, where the
    mixture is a projector); the subsets are enumerated over the partial rows only (rows
    at 1 are in every subset, rows at 0 in none)."""
    m, n = J.shape
    tol = opts.rcond * frobenius(J)
    part = np.flatnonzero((h > 0.0) & (h < 1.0))
    if (1 << part.size) > opts.max_subsets:
        raise EnumerationTooLarge(
            f"null_space_projector: {part.size} partial activations need {1 << part.size} "
            f"subsets, more than max_subsets = {opts.max_subsets}"
        )
    masks = subset_masks(part.size)
    w = subset_weights(masks, h[part])
    rows = np.broadcast_to((h >= 1.0).astype(float), (masks.shape[0], m)).copy()
    rows[:, part] = masks
    B = rows[:, :, None] * J[None]
    _, sv, vt = np.linalg.svd(B, full_matrices=False)
    keep = (sv > tol)[:, :, None]
    R = np.einsum("sij,sik->sjk", vt * keep, vt)  # row-space projector of each subset
    P = np.eye(n) - _wsum(w, R)
    return 0.5 * (P + P.T)
