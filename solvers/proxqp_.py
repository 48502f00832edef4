"""ProxQP backend: one ``proxsuite.proxqp.dense.QP`` per slot and shape, updated in place.

The QP object is built with ``initial_guess = WARM_START_WITH_PREVIOUS_RESULT`` set
*before* ``init()`` (setting it afterwards crashes proxsuite 0.8.0); later steps call
``update()`` then ``solve()``, which starts from the previous primal-dual point.
"""

from __future__ import annotations

from typing import Any

from proxsuite import proxqp

from .qpdata_ import Backend, LevelQP, QPResult, quadratic

_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
_INFEASIBLE = proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE


class ProxqpBackend(Backend):
    """Dense ProxQP with warm starts (``eps_abs`` default 1e-9, ``eps_rel`` 0)."""

    name = "proxqp"

    def __init__(
        self, eps_abs: float = 1e-9, eps_rel: float = 0.0, max_iter: int = 10_000, **settings: Any
    ) -> None:
        super().__init__()
        self.settings = {
            "eps_abs": eps_abs,
            "eps_rel": eps_rel,
            "max_iter": max_iter,
            "verbose": False,
            **settings,
        }

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz, neq, nin = H.shape[0], qp.meq, qp.K.shape[0] - qp.meq
        A, b = (qp.Aeq, qp.beq) if neq else (None, None)
        C, l, u = (qp.G, qp.l, qp.u) if nin else (None, None, None)
        key = (slot, nz, neq, nin)
        solver = self._cached(key)
        if solver is None:
            solver = proxqp.dense.QP(nz, neq, nin)
            for k, v in self.settings.items():
                setattr(solver.settings, k, v)
            solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            solver.init(H, g, A, b, C, l, u)
            self._store(key, solver)
        else:
            solver.update(H, g, A, b, C, l, u)
        solver.solve()
        res = solver.results
        st = res.info.status
        return QPResult(
            res.x.copy(), st == _SOLVED, st == _INFEASIBLE, int(res.info.iter), st.name, res
        )
