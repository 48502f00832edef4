r"""Backends reached through ``qpsolvers.solve_problem``: quadprog, Clarabel, HiGHS, SCS.

These keep no solver object between calls (qpsolvers builds one per call); SCS gets the
previous step's point of the same slot and shape as ``initvals``. Two-sided rows
:math:`l \le Gz \le u` become :math:`Gz \le u`, :math:`-Gz \le -l` on their finite
sides. quadprog needs :math:`H \succ 0`, and HiGHS 1.16 reports a convex QP whose
Hessian is singular "Unbounded" (it takes a flat direction for a descent ray): both get
:math:`H + 10^{-12}\max(1, \max_i H_{ii}) I` (the only regularisation of the
cascade; it leaves the level's optimum unchanged up to that relative amount). On the
retry after a failed attempt every backend here gets :math:`10^{-10}` instead: quadprog
calls some QPs of inequality-only levels, whose Hessian is zero on :math:`x`,
"inconsistent" at :math:`10^{-12}`. Sparse backends get CSC matrices (qpsolvers warns otherwise).
A QP without constraints gets one vacuous row so that the backend is really called.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from .qpdata_ import Backend, LevelQP, QPResult, check_setting_names, quadratic

#: Relative regularisation added to the Hessian for backends that need it positive
#: definite, and (larger) on the retry after a failed attempt.
REGULARISATION = 1e-12
RETRY_REGULARISATION = 1e-10

_DEFAULTS: dict[str, dict[str, Any]] = {
    "quadprog": {},
    # duality gap 1e-12: with the default 1e-8, a degenerate active bound is left 3e-4
    # inside (an interior point stops at about the square root of the gap tolerance)
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12},
    # HiGHS 1.16: its QP solver sometimes cycles on these small degenerate QPs (tighter
    # feasibility tolerances than the default 1e-7 make it worse): a 50 ms time limit
    # bounds the cost of a failure (a step takes it 2-10 ms)
    "highs": {"output_flag": False, "time_limit": 0.05, "qp_regularization_value": 0.0},
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 20_000},
}
#: Settings of the retry after a failed attempt. HiGHS's own ``qp_regularization_value``
#: (default 1e-7) biases its answers by up to 2e-3 on ill-conditioned levels and turns
#: some QPs "Unbounded"; without it some QPs end "Solve error": the first attempt goes
#: without, the retry with the default.
_RETRY: dict[str, dict[str, Any]] = {
    "highs": {"qp_regularization_value": 1e-7},
    "clarabel": {"tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8},  # tighter ends "AlmostSolved"
}
_NEEDS_PD = {"quadprog", "highs"}
_SPARSE = {"clarabel", "highs", "scs"}
_WARM = {"scs"}


class QpsolversBackend(Backend):
    """One qpsolvers backend, called through :func:`qpsolvers.solve_problem`."""

    def __init__(self, solver: str, **settings: Any) -> None:
        super().__init__()
        self.name = solver
        self.settings = {**_DEFAULTS.get(solver, {}), **settings}
        if solver == "highs":  # HiGHS reports an unknown option on stdout and goes on
            import highspy

            options = highspy.HighsOptions()
            known = lambda k: hasattr(options, k)  # noqa: E731
            check_setting_names("highs", self.settings, known, "highspy.HighsOptions")

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz = H.shape[0]
        if self.name in _NEEDS_PD or retry:
            reg = RETRY_REGULARISATION if retry else REGULARISATION
            H = H + reg * max(1.0, float(H.diagonal().max())) * np.eye(nz)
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
        if self.name in _SPARSE:
            Hm = sp.csc_matrix(H)
            Gm = None if Gm is None else sp.csc_matrix(G)
            A = None if A is None else sp.csc_matrix(A)
        problem = qpsolvers.Problem(Hm, g, Gm, h if Gm is not None else None, A, b)
        key = (slot, nz, qp.Aeq.shape[0], G.shape[0])
        x0 = self._cached(key) if self.name in _WARM else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            settings = {**self.settings, **_RETRY.get(self.name, {})} if retry else self.settings
            sol = qpsolvers.solve_problem(problem, solver=self.name, initvals=x0, **settings)
        z = None if sol.x is None else np.array(sol.x, dtype=float)
        if z is not None and self.name in _WARM:
            self._store(key, z)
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
