r"""The QP handed to a backend, what a backend returns, and contopt's own checks of it.

Every QP of the ``hqp-*`` cascade and the ``wqp-*`` baseline is written in one
least-squares form over a variable :math:`z`,

.. math::

    \min_z \|Fz - f\|^2 \quad\text{s.t.}\quad A_{eq} z = b_{eq},\qquad l \le Gz \le u,

with infinite entries of :math:`l, u` for absent bounds. Backends that take a Hessian
use :math:`H = F^\top F`, :math:`g = -F^\top f` (:func:`quadratic`); cvxpy takes
:math:`F, f` as they are. A backend's answer is never trusted: :func:`primal_error`
measures the constraint residual with contopt's own arithmetic, against the tolerance
each backend declares (:class:`~contopt.solvers.backends.base.BackendSpec`), and
:func:`diagnose` decides with an independent LP (HiGHS through scipy) whether a failed
QP had no feasible point at all.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from contopt._validate import FloatArray
from contopt.exceptions import InfeasibleProblem, SolverError


class LevelQP(NamedTuple):
    """One QP in least-squares form over ``nz`` variables.

    The constraints are stored stacked, ``kl <= K z <= ku`` with the ``meq`` equality
    rows first (``kl = ku`` there); ``Aeq, beq, G, l, u`` are views of them.
    """

    F: FloatArray  # (mf, nz)
    f: FloatArray  # (mf,)
    K: FloatArray  # (meq + mg, nz)
    kl: FloatArray  # (meq + mg,), -inf where absent
    ku: FloatArray  # (meq + mg,), +inf where absent
    meq: int

    @property
    def Aeq(self) -> FloatArray:
        return self.K[: self.meq]

    @property
    def beq(self) -> FloatArray:
        return self.kl[: self.meq]

    @property
    def G(self) -> FloatArray:
        return self.K[self.meq :]

    @property
    def l(self) -> FloatArray:  # noqa: E743
        return self.kl[self.meq :]

    @property
    def u(self) -> FloatArray:
        return self.ku[self.meq :]

    def as_dict(self) -> dict[str, FloatArray]:
        """The matrices, with the Hessian form, for an exception's ``problem`` (copies: a
        law's kept block of rows, of which these may be views, changes at the next step)."""
        H, g = quadratic(self)
        return {
            "F": self.F.copy(),
            "f": self.f.copy(),
            "H": H,
            "g": g,
            "Aeq": self.Aeq.copy(),
            "beq": self.beq.copy(),
            "G": self.G.copy(),
            "l": self.l.copy(),
            "u": self.u.copy(),
        }


def make_qp(
    F: FloatArray,
    f: FloatArray,
    Aeq: FloatArray,
    beq: FloatArray,
    G: FloatArray,
    l: FloatArray,
    u: FloatArray,
) -> LevelQP:
    """Build a :class:`LevelQP` from separate equality and inequality rows."""
    return LevelQP(
        F, f, np.vstack([Aeq, G]), np.concatenate([beq, l]), np.concatenate([beq, u]), Aeq.shape[0]
    )


class QPResult(NamedTuple):
    """What a backend returned, in contopt's terms."""

    z: FloatArray | None
    ok: bool  # the backend itself reports success
    infeasible: bool  # the backend itself reports primal infeasibility
    iterations: int | None
    status: str
    raw: Any = None


def quadratic(qp: LevelQP) -> tuple[FloatArray, FloatArray]:
    r"""Hessian form: :math:`\|Fz - f\|^2 = 2(\tfrac12 z^\top Hz + g^\top z) + c`
    with :math:`H = F^\top F`, :math:`g = -F^\top f`."""
    return qp.F.T @ qp.F, -(qp.F.T @ qp.f)


def primal_error(qp: LevelQP, z: FloatArray) -> float:
    """Largest constraint violation of ``z``, relative to ``1 + |K z|_inf``."""
    if qp.K.shape[0] == 0:
        return 0.0
    Kz = qp.K @ z
    err = float(np.maximum(qp.kl - Kz, Kz - qp.ku).max()) / (1.0 + float(np.abs(Kz).max()))
    return err if err == err else np.inf  # NaN (from NaN data) is an infinite violation


def is_feasible(
    Aeq: FloatArray, beq: FloatArray, G: FloatArray, l: FloatArray, u: FloatArray
) -> bool:
    """Whether ``{Aeq z = beq, l <= G z <= u}`` is non-empty (an LP solved by HiGHS)."""
    from scipy.optimize import linprog  # only on failures: keeps the import of contopt light

    fu, fl = np.isfinite(u), np.isfinite(l)
    A_ub = np.vstack([G[fu], -G[fl]])
    b_ub = np.concatenate([u[fu], -l[fl]])
    nz = G.shape[1] if G.ndim == 2 else Aeq.shape[1]
    res = linprog(
        np.zeros(nz),
        A_ub=A_ub if A_ub.shape[0] else None,
        b_ub=b_ub if A_ub.shape[0] else None,
        A_eq=Aeq if Aeq.shape[0] else None,
        b_eq=beq if Aeq.shape[0] else None,
        bounds=(None, None),
        method="highs",
    )
    return bool(res.status != 2)


def diagnose(what: str, level: int | None, qp: LevelQP, result: Any, reason: str) -> SolverError:
    """The exception for a failed QP: :class:`InfeasibleProblem` if its constraints
    have no common point, :class:`SolverError` otherwise."""
    problem = qp.as_dict()
    try:
        feasible = is_feasible(qp.Aeq, qp.beq, qp.G, qp.l, qp.u)
    except Exception as exc:  # the LP itself failed: say so, do not guess
        return SolverError(f"{what}: {reason} (feasibility LP failed: {exc})", problem, result)
    if not feasible:
        return InfeasibleProblem(
            f"{what}: the constraints have no feasible point ({reason})",
            level=level,
            problem=problem,
            result=result,
        )
    return SolverError(f"{what}: {reason}", problem=problem, result=result)


def active_rows(qp: LevelQP, z: FloatArray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the inequality rows of ``K`` at their lower / upper bound at ``z``
    (within ``tol`` relative to ``1 + |K z|_inf``); the equality rows are in neither."""
    Kz = qp.K @ z
    scale = 1.0 + np.abs(Kz).max(initial=0.0)
    with np.errstate(invalid="ignore"):
        lo = (Kz - qp.kl) <= tol * scale
        up = (qp.ku - Kz) <= tol * scale
    lo[: qp.meq] = up[: qp.meq] = False
    return lo, up


def kkt_error(qp: LevelQP, z: FloatArray, tol: float) -> float:
    r"""Stationarity error of ``z``, relative to ``1 + |H z|_inf + |g|_inf``.

    With :math:`r = Hz + g` and the rows active at ``z`` (within ``tol``), the smallest
    :math:`\|r - A_{eq}^\top\mu - A_{lo}^\top\lambda_{lo} + A_{up}^\top\lambda_{up}\|_\infty`
    over free :math:`\mu` and :math:`\lambda \ge 0` (an NNLS): zero at a KKT point, so it
    tells an optimum from a feasible point a backend called optimal.
    """
    from scipy.optimize import nnls

    H, g = quadratic(qp)
    Hz = H @ z
    r = Hz + g
    lo, up = active_rows(qp, z, tol)
    eq = qp.K[: qp.meq]
    M = np.vstack([eq, -eq, qp.K[lo], -qp.K[up]]).T
    if M.shape[1]:
        lam, _ = nnls(M, r)
        r = r - M @ lam
    return float(np.abs(r).max()) / (1.0 + float(np.abs(Hz).max()) + float(np.abs(g).max()))


def _svd_solve(A: FloatArray, b: FloatArray, rcond: float) -> tuple[FloatArray, FloatArray, int]:
    """``(A^+ b, V, k)``: the least-norm least-squares solution at the rank ``k`` of the
    singular values above ``rcond * s_max``, and the right singular vectors ``V`` (the
    rows ``V[k:]`` span A's null space)."""
    u, s, vt = np.linalg.svd(A, full_matrices=True)
    k = int((s > rcond * s[0]).sum()) if s.size and s[0] > 0.0 else 0
    return vt[:k].T @ ((u[:, :k].T @ b) / s[:k]), vt, k


def polish(
    qp: LevelQP, z: FloatArray, tol: float, rcond: float, max_rounds: int = 4
) -> FloatArray | None:
    r"""The exact optimum of ``qp`` on the active set of a backend's point ``z``, or None.

    The rows of ``K`` active at ``z`` (within ``tol``, as :func:`kkt_error` takes them)
    and the equality rows are held as equalities, ``A z' = b``, and the least squares
    solved exactly on them by the null-space method, the step kept closest to ``z``:
    :math:`z_0 = z + A^+(b - Az)`, :math:`z' = z_0 + Z (FZ)^+ (f - Fz_0)` with :math:`Z`
    an orthonormal basis of A's null space (SVDs, singular values below
    ``rcond * s_max`` dropped). This is an active-set method's step from the backend's
    active set: exact to :math:`\epsilon\,\kappa`, where the backend meets the
    residual to its tolerance only, which leaves the answer undetermined by
    tolerance / :math:`\sigma` in the directions of small singular values :math:`\sigma`.
    Rows that the step violates are added to the active set and the step taken again
    (at most ``max_rounds`` times): a backend's point inside a bound, along a direction
    of small singular value, may leave it when the residual is met exactly.

    ``z'`` is returned only if it meets every constraint to ``tol``, costs no more than
    ``z`` (to ``tol``: ``z`` may lie outside by as much) and is a KKT point
    (:func:`kkt_error` within ``tol``: the multipliers of its active rows have the right
    signs), so that it is the QP's optimum (the QP is convex); otherwise (a wrong active
    set) None and the backend's point stands.
    """
    F, f, K = qp.F, qp.f, qp.K
    lo, up = active_rows(qp, z, tol)
    lo[: qp.meq] = True  # the equality rows, held with their (equal) lower bounds
    for _ in range(max_rounds):
        A = np.vstack([K[lo], K[up]])
        b = np.concatenate([qp.kl[lo], qp.ku[up]])
        if A.shape[0]:
            dz, vt, k = _svd_solve(A, b - A @ z, rcond)
            z0 = z + dz
            Z = vt[k:].T
        else:
            z0, Z = z, np.eye(z.size)
        z1: FloatArray = z0
        if Z.shape[1]:
            w, _, _ = _svd_solve(F @ Z, f - F @ z0, rcond)
            z1 = z0 + Z @ w
        if not np.isfinite(z1).all():
            return None
        K1 = K @ z1
        t = tol * (1.0 + np.abs(K1).max(initial=0.0))
        with np.errstate(invalid="ignore"):
            below, above = qp.kl - K1 > t, K1 - qp.ku > t
        if not (below.any() or above.any()):
            break
        lo |= below
        up |= above
    else:
        return None
    cost = np.linalg.norm(F @ np.column_stack([z, z1]) - f[:, None], axis=0)
    if not cost[1] <= cost[0] + tol * (1.0 + cost[0]):  # z may be infeasible by tol
        return None
    if not kkt_error(qp, z1, tol) <= tol:
        return None
    return z1
