r"""The adapter shared by the backends reached through ``qpsolvers.solve_problem``.

qpsolvers keeps no solver object between calls (it builds one per call), and no
previous point is passed as ``initvals``: every QP starts cold (see
:class:`~.base.Backend`). Two-sided rows :math:`l \le Gz \le u` become :math:`Gz \le u`,
:math:`-Gz \le -l` on their finite sides. A backend with ``needs_pd = True`` gets
:math:`H` as it is when its Cholesky factorisation succeeds (LAPACK ``dpotrf``, then
the backend's own: quadprog refuses some that LAPACK passed on pivots of round-off),
else :math:`H + 10^{-12}\max(1, \max_i H_{ii}) I` (the cascade's
semidefinite levels). Regularising a positive definite :math:`H` too moved the optimum
by :math:`10^{-12}\max_i H_{ii} / \lambda_{\min}(H)`: ``wqp-quadprog`` on a pose task
with a posture (:math:`\lambda_{\min} = 10^{-4}`) was 1.3e-8 from the exact weighted
least squares at its 99th percentile (233 of 450 cases beyond 1e-9), 1e-12 without. On
the retry after a failed attempt every backend here gets :math:`10^{-10}` (quadprog calls
some QPs of inequality-only levels, whose Hessian is zero on :math:`x`, "inconsistent"
at :math:`10^{-12}`). Sparse backends get CSC matrices (qpsolvers warns otherwise). A QP
without constraints gets one vacuous row so that the backend is really called.

A backend module subclasses :class:`QpsolversBackend`, sets the class attributes and
declares itself (``quadprog_.py`` is the smallest example).
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from scipy.linalg.lapack import dpotrf

from contopt._validate import FloatArray
from contopt.solvers.backends.base import Backend
from contopt.solvers.qp import LevelQP, QPResult, quadratic

#: Relative regularisation added to the Hessian for backends that need it positive
#: definite, and (larger) on the retry after a failed attempt.
REGULARISATION = 1e-12
RETRY_REGULARISATION = 1e-10


def _regularised(H: FloatArray, reg: float) -> FloatArray:
    r""":math:`H + \text{reg}\max(1, \max_i H_{ii})\,I`."""
    return H + reg * max(1.0, float(H.diagonal().max())) * np.eye(H.shape[0])


class QpsolversBackend(Backend):
    """One qpsolvers backend, called through :func:`qpsolvers.solve_problem`.

    Class attributes: ``defaults`` (settings of the first attempt), ``retry`` (settings
    replaced on the retry), ``needs_pd`` (regularise the Hessian), ``sparse`` (CSC
    matrices).
    """

    defaults: ClassVar[dict[str, Any]] = {}
    retry: ClassVar[dict[str, Any]] = {}
    needs_pd: ClassVar[bool] = False
    sparse: ClassVar[bool] = False

    def __init__(self, **settings: Any) -> None:
        import qpsolvers  # imported when the adapter is built

        if self.name not in qpsolvers.available_solvers:
            raise ImportError(f"qpsolvers {qpsolvers.__version__} cannot reach {self.name!r}")
        self._qpsolvers = qpsolvers
        self.settings = {**self.defaults, **settings}
        self.check_settings(self.settings)

    def _call(self, H: FloatArray, g: FloatArray, qp: LevelQP, retry: bool) -> Any:
        """``qpsolvers.solve_problem`` on the QP with Hessian ``H`` (its solution)."""
        nz = H.shape[0]
        fu, fl = np.isfinite(qp.u), np.isfinite(qp.l)
        G = np.vstack([qp.G[fu], -qp.G[fl]])
        h = np.concatenate([qp.u[fu], -qp.l[fl]])
        A, b = (qp.Aeq, qp.beq) if qp.Aeq.shape[0] else (None, None)
        if G.shape[0] == 0 and A is None:
            # one vacuous row 0 <= 1: without constraints qpsolvers bypasses the backend
            # for its own least squares, which rejects a nearly singular P as unbounded
            G, h = np.zeros((1, nz)), np.ones(1)
        Gm: Any = G if G.shape[0] else None
        Hm: Any = H
        if self.sparse:
            Hm = sp.csc_matrix(H)
            Gm = None if Gm is None else sp.csc_matrix(G)
            A = None if A is None else sp.csc_matrix(A)
        qps = self._qpsolvers
        problem = qps.Problem(Hm, g, Gm, h if Gm is not None else None, A, b)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            settings = {**self.settings, **self.retry} if retry else self.settings
            return qps.solve_problem(problem, solver=self.name, **settings)

    def check_settings(self, settings: dict[str, Any]) -> None:
        """Refuse unknown setting names where the backend would ignore them (default: no
        check; qpsolvers passes them on)."""

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        reg = RETRY_REGULARISATION if retry else REGULARISATION
        if retry or (self.needs_pd and dpotrf(H, lower=1)[1] != 0):
            sol = self._call(_regularised(H, reg), g, qp, retry)
        else:
            try:
                sol = self._call(H, g, qp, retry)
            except Exception as exc:
                # LAPACK's factorisation passed on round-off pivots (1e-17) that the
                # backend's own one refuses: the semidefinite case after all
                if not (self.needs_pd and "positive definite" in str(exc)):
                    raise
                sol = self._call(_regularised(H, reg), g, qp, retry)
        z = None if sol.x is None else np.array(sol.x, dtype=float)
        extras = sol.extras or {}
        it = extras.get("iterations", extras.get("iter"))
        if isinstance(it, np.ndarray):
            it = int(it.ravel()[0])
        default = "found" if sol.found else "not found"
        status = str(extras.get("status", extras.get("status_val", default)))
        return QPResult(
            z,
            bool(sol.found),
            "infeas" in status.lower(),
            None if it is None else int(it),
            status,
            sol,
        )
