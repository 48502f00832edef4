"""PIQP backend: one ``piqp.DenseSolver`` per slot and shape, ``setup`` once then ``update``.

PIQP is an interior-point method: reusing the solver saves the allocations and the
setup, not iterations (it has no warm start). On a degenerate active bound (a task
asking exactly for the bound) an interior point stops at a distance of about the
square root of its duality-gap tolerance: 1.5e-4 with PIQP's default 1e-8, 3e-6 with
the 1e-12 used here. The retry after a failed attempt (PIQP may then end at its 250
iterations) allows 1000 with a gap tolerance of 1e-10.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt.solvers.backends.base import Backend, BackendSpec
from contopt.solvers.qp import LevelQP, QPResult, quadratic


class PiqpBackend(Backend):
    """Dense PIQP (``eps_abs`` 1e-9, ``eps_rel`` 1e-10, duality gap 1e-12)."""

    name = "piqp"

    def __init__(
        self, eps_abs: float = 1e-9, eps_rel: float = 1e-10, eps_gap: float = 1e-12, **settings: Any
    ) -> None:
        import piqp  # the wrapped package: imported when the adapter is built

        super().__init__()
        self._solver = piqp.DenseSolver
        self._solved = piqp.Status.PIQP_SOLVED
        self._infeasible = piqp.Status.PIQP_PRIMAL_INFEASIBLE
        self.settings = {
            "eps_abs": eps_abs,
            "eps_rel": eps_rel,
            "eps_duality_gap_abs": eps_gap,
            "eps_duality_gap_rel": eps_gap,
            "verbose": False,
            **settings,
        }
        gap = max(eps_gap, 1e-10)  # the retry: looser gap, four times the iterations
        self.retry_settings = {
            **self.settings,
            "eps_duality_gap_abs": gap,
            "eps_duality_gap_rel": gap,
            "max_iter": 1000,
        }

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz, neq, nin = H.shape[0], qp.meq, qp.K.shape[0] - qp.meq
        P = np.asfortranarray(H)
        A, b = (np.asfortranarray(qp.Aeq), qp.beq) if neq else (None, None)
        G, l, u = (np.asfortranarray(qp.G), qp.l, qp.u) if nin else (None, None, None)
        key = (slot, nz, neq, nin)
        solver = None if retry else self._cached(key)
        if solver is None:
            solver = self._solver()
            for k, v in (self.retry_settings if retry else self.settings).items():
                setattr(solver.settings, k, v)
            solver.setup(P, g, A, b, G, l, u)
            self._store(key, solver)
        else:
            solver.update(P=P, c=g, A=A, b=b, G=G, h_l=l, h_u=u)
        st = solver.solve()
        res = solver.result
        return QPResult(
            np.array(res.x, dtype=float),
            st == self._solved,
            st == self._infeasible,
            int(res.info.iter),
            st.name,
            res,
        )


BACKEND = BackendSpec(
    name="piqp",
    requires=(("piqp", "piqp"),),
    extra="fast",
    factory=PiqpBackend,
    tolerance=1e-5,
    agreement=1e-5,
    high_accuracy={"eps_abs": 1e-12, "eps_rel": 1e-12, "eps_gap": 1e-14},
    rank=5,
)
