"""PIQP backend: one ``piqp.DenseSolver`` per slot and shape, ``setup`` once then ``update``.

PIQP is an interior-point method: reusing the solver saves the allocations and the
setup, not iterations (it has no warm start).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import piqp

from .qpdata_ import Backend, LevelQP, QPResult, quadratic

_SOLVED = piqp.Status.PIQP_SOLVED
_INFEASIBLE = piqp.Status.PIQP_PRIMAL_INFEASIBLE


class PiqpBackend(Backend):
    """Dense PIQP (``eps_abs`` default 1e-9, ``eps_rel`` 1e-10)."""

    name = "piqp"

    def __init__(self, eps_abs: float = 1e-9, eps_rel: float = 1e-10, **settings: Any) -> None:
        super().__init__()
        self.settings = {"eps_abs": eps_abs, "eps_rel": eps_rel, "verbose": False, **settings}

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz, neq, nin = H.shape[0], qp.meq, qp.K.shape[0] - qp.meq
        P = np.asfortranarray(H)
        A, b = (np.asfortranarray(qp.Aeq), qp.beq) if neq else (None, None)
        G, l, u = (np.asfortranarray(qp.G), qp.l, qp.u) if nin else (None, None, None)
        key = (slot, nz, neq, nin)
        solver = self._cached(key)
        if solver is None:
            solver = piqp.DenseSolver()
            for k, v in self.settings.items():
                setattr(solver.settings, k, v)
            solver.setup(P, g, A, b, G, l, u)
            self._store(key, solver)
        else:
            solver.update(P=P, c=g, A=A, b=b, G=G, h_l=l, h_u=u)
        st = solver.solve()
        res = solver.result
        return QPResult(
            np.array(res.x, dtype=float),
            st == _SOLVED,
            st == _INFEASIBLE,
            int(res.info.iter),
            st.name,
            res,
        )
