"""OSQP backend: a new ``osqp.OSQP`` per QP, set up with dense CSC matrices.

A kept object, updated in place, started from its previous primal-dual iterate
(``warm_starting``) and kept its adapted :math:`\rho`: on the weighted QP of a redundant
arm it stopped within its tolerance of the optimum from there (a self-motion of 7e-3
rad/s after the target was met; 211 of 300 random sequences differed from a fresh
solver's answers). Each QP now starts cold (see :class:`~.base.Backend`).

``P`` (upper triangle) and ``A = [A_eq; G]`` are CSC matrices storing every entry,
explicit zeros included. Polishing is off by default: OSQP 1.1.3 prints
"Polishing not needed" to stdout whenever no constraint is active, even with
``verbose=False``. The retry after a failed attempt (OSQP ends "solved inaccurate" at
its iteration limit on degenerate levels) polishes and allows ten times the iterations.
``adaptive_rho_interval = 25``: OSQP 1.x's default (0) adapts :math:`\rho` on a timing
basis, which makes answers depend on the machine's load and, here, left a final
least-norm level "solved inaccurate" after 200000 iterations.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from contopt.solvers.backends.base import Backend, BackendSpec
from contopt.solvers.qp import LevelQP, QPResult, quadratic

_OK = {"solved"}
_INFEASIBLE = {"primal infeasible", "primal infeasible inaccurate"}
_INF = 1e30


def _dense_csc(m: int, n: int) -> sp.csc_matrix:
    """CSC matrix of shape (m, n) storing every entry (column-major data order)."""
    indices = np.tile(np.arange(m, dtype=np.int64), n)
    indptr = np.arange(n + 1, dtype=np.int64) * m
    return sp.csc_matrix((np.zeros(m * n), indices, indptr), shape=(m, n))


class OsqpBackend(Backend):
    """OSQP, cold at every QP (``eps_abs = eps_rel = 1e-7`` by default)."""

    name = "osqp"

    def __init__(
        self,
        eps_abs: float = 1e-7,
        eps_rel: float = 1e-7,
        max_iter: int = 20_000,
        polish: bool = False,
        **settings: Any,
    ) -> None:
        import osqp  # the wrapped package: imported when the adapter is built

        self._osqp = osqp.OSQP
        polish_key = "polishing" if int(osqp.__version__.split(".")[0]) >= 1 else "polish"
        self.settings = {
            "eps_abs": eps_abs,
            "eps_rel": eps_rel,
            "max_iter": max_iter,
            polish_key: polish,
            "verbose": False,
            "warm_starting": False,
            "adaptive_rho_interval": 25,
            **settings,
        }
        self.retry_settings = {**self.settings, polish_key: True, "max_iter": 10 * max_iter}

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz = H.shape[0]
        A = qp.K
        l = np.maximum(qp.kl, -_INF)
        u = np.minimum(qp.ku, _INF)
        rows, cols = np.triu_indices(nz)
        order = np.lexsort((rows, cols))
        rows, cols = rows[order], cols[order]
        indptr = np.concatenate([[0], np.cumsum(np.arange(1, nz + 1))])
        P = sp.csc_matrix((H[rows, cols], rows, indptr), shape=(nz, nz))
        Acsc = _dense_csc(A.shape[0], nz)
        Acsc.data[:] = A.ravel(order="F")
        prob = self._osqp()
        prob.setup(P, g, Acsc, l, u, **(self.retry_settings if retry else self.settings))
        res = prob.solve(raise_error=False)
        info, x = res.info, res.x
        status = str(info.status)
        z = None if x is None else np.array(x, dtype=float)
        return QPResult(z, status in _OK, status in _INFEASIBLE, int(info.iter), status, info)


BACKEND = BackendSpec(
    name="osqp",
    requires=(("osqp", "osqp"),),
    extra="qp",
    factory=OsqpBackend,
    tolerance=1e-4,
    agreement=2e-3,
    high_accuracy={"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": True, "max_iter": 200_000},
    rank=2,
)
