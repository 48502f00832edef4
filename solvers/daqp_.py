"""DAQP backend: one native ``daqp.Model`` per slot and shape (the qpsolvers wrapper
rebuilds the problem every call and ignores warm starts).

A ``Model`` kept between steps restarts from the previous working set. Equality
rows are marked ``sense = 5`` (active and immutable), infinite bounds become
``+-1e30`` (DAQP's infinity). DAQP 0.11 accepts a semidefinite Hessian (its default
``eps_prox < 0`` switches proximal iterations on when needed), so no regularisation
is added. Its hierarchical mode is not used: the cascade is contopt's, one QP per level.
"""

from __future__ import annotations

from typing import Any

import daqp
import numpy as np

from .qpdata_ import Backend, LevelQP, QPResult, quadratic

_INF = 1e30
_INFEASIBLE = -1


class DaqpBackend(Backend):
    """DAQP with warm starts (``primal_tol`` default 1e-9)."""

    name = "daqp"

    def __init__(self, primal_tol: float = 1e-9, **settings: Any) -> None:
        super().__init__()
        self.settings = {"primal_tol": primal_tol, **settings}

    def solve(self, slot: Any, qp: LevelQP) -> QPResult:
        H, g = quadratic(qp)
        nz, neq, nin = H.shape[0], qp.meq, qp.K.shape[0] - qp.meq
        A = qp.K
        bu = np.minimum(qp.ku, _INF)
        bl = np.maximum(qp.kl, -_INF)
        key = (slot, nz, neq, nin)
        model = self._cached(key)
        if model is None:
            model = daqp.Model()
            model.settings = self.settings
            sense = np.zeros(neq + nin, dtype=np.int32)
            sense[:neq] = 5
            flag, _ = model.setup(H, g, A, bu, bl, sense)
            if flag < 0:
                return QPResult(None, False, False, None, f"setup exitflag {flag}", flag)
            self._store(key, model)
        else:
            model.update(H=H, f=g, A=A, bupper=bu, blower=bl)
        x, _, flag, info = model.solve()
        z = None if x is None else np.array(x, dtype=float)
        return QPResult(z, flag > 0, flag == _INFEASIBLE, int(info["iterations"]),
                        f"exitflag {flag}", info)
