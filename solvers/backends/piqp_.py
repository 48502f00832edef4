"""PIQP backend: a new ``piqp.DenseSolver`` per QP (a cold start, see
:class:`~.base.Backend`).

PIQP is an interior-point method without warm start; a kept solver, ``setup`` once then
``update``, saved the allocations and the setup, not iterations, and its answers differed
from a fresh solver's (``wqp-piqp``: 2 of 300 stacks of a random sequence by more than
1e-9, up to 8.6e-9). On a degenerate active bound (a task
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
        neq, nin = qp.meq, qp.K.shape[0] - qp.meq
        P = np.asfortranarray(H)
        A, b = (np.asfortranarray(qp.Aeq), qp.beq) if neq else (None, None)
        G, l, u = (np.asfortranarray(qp.G), qp.l, qp.u) if nin else (None, None, None)
        solver = self._solver()
        for k, v in (self.retry_settings if retry else self.settings).items():
            setattr(solver.settings, k, v)
        solver.setup(P, g, A, b, G, l, u)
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
