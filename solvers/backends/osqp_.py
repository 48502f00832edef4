"""OSQP backend: a native ``osqp.OSQP`` per slot and shape with a constant dense pattern.

``P`` (upper triangle) and ``A = [A_eq; G]`` are stored as CSC matrices whose pattern
is every entry, explicit zeros included, so that each step only calls
``update(q=, l=, u=, Px=, Ax=)``; OSQP then starts from its previous primal-dual
iterate (``warm_starting``). Polishing is off by default: OSQP 1.1.3 prints
"Polishing not needed" to stdout whenever no constraint is active, even with
``verbose=False``. The retry after a failed attempt (OSQP ends "solved inaccurate" at
its iteration limit on degenerate levels) polishes and allows ten times the iterations.
``adaptive_rho_interval = 25``: OSQP 1.x's default (0) adapts :math:`\rho` on a timing
basis, which makes answers depend on the machine's load and, here, left a final
least-norm level "solved inaccurate" after 200000 iterations.

With osqp >= 1.0 the step calls the compiled solver held by ``OSQP._solver``
directly when it has the expected methods: the public ``update``/``solve`` wrap it
in Python that costs more than the solve at these sizes (a namespace of every info
field per solve; the timings are in the bench reports); otherwise
the public API is used.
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


class _Entry:
    __slots__ = ("prob", "raw", "rows", "cols")

    def __init__(self, prob: Any, rows: np.ndarray, cols: np.ndarray) -> None:
        self.prob = prob
        raw = getattr(prob, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "solve", "solution", "info")
        self.raw = raw if raw is not None and all(hasattr(raw, a) for a in needed) else None
        self.rows, self.cols = rows, cols


class OsqpBackend(Backend):
    """OSQP with warm starts (``eps_abs = eps_rel = 1e-7`` by default)."""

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

        super().__init__()
        self._osqp = osqp.OSQP
        polish_key = "polishing" if int(osqp.__version__.split(".")[0]) >= 1 else "polish"
        self.settings = {
            "eps_abs": eps_abs,
            "eps_rel": eps_rel,
            "max_iter": max_iter,
            polish_key: polish,
            "verbose": False,
            "warm_starting": True,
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
        key = (slot, nz, qp.meq, A.shape[0])
        ent: _Entry | None = self._cached(key)
        Ax = A.ravel(order="F")
        if ent is None or retry:
            rows, cols = np.triu_indices(nz)
            order = np.lexsort((rows, cols))
            rows, cols = rows[order], cols[order]
            indptr = np.concatenate([[0], np.cumsum(np.arange(1, nz + 1))])
            P = sp.csc_matrix((H[rows, cols], rows, indptr), shape=(nz, nz))
            Acsc = _dense_csc(A.shape[0], nz)
            Acsc.data[:] = Ax
            prob = self._osqp()
            prob.setup(P, g, Acsc, l, u, **(self.retry_settings if retry else self.settings))
            ent = _Entry(prob, rows, cols)
            self._store(key, ent)
        elif ent.raw is not None:
            ent.raw.update_data_vec(q=g, l=l, u=u)
            ent.raw.update_data_mat(
                P_x=H[ent.rows, ent.cols], P_i=None, A_x=Ax if Ax.size else None, A_i=None
            )
        else:
            ent.prob.update(
                q=g, l=l, u=u, Px=H[ent.rows, ent.cols], **({"Ax": Ax} if Ax.size else {})
            )
        if ent.raw is not None:
            ent.raw.solve()
            info, x = ent.raw.info, ent.raw.solution.x
        else:
            res = ent.prob.solve(raise_error=False)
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
