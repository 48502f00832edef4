r"""DAQP backend: one call of ``daqp.solve`` per QP (a cold start, the fastest form).

``daqp.solve`` sets up, solves and frees its workspace in one call: 12 us on a
14-variable QP with 14 bounds here, against 48 us for a new ``daqp.Model`` with its
``setup`` and 15 us for ``update`` + ``solve`` of a kept one, whose working set would
then carry over from the last QP (see :class:`~.base.Backend`: no state is kept).
Equality rows are marked ``sense = 5`` (active and immutable), infinite bounds become
``+-1e30`` (DAQP's infinity).

The cascade's Hessians are semidefinite. DAQP handles them by proximal-point
iterations, whose defaults (``eps_prox = -1e-6``, automatic, ``eta_prox`` loose) stop
early, e.g. a level residual of 6.8e-6 where the optimum is 0. ``regularisation``
:math:`\epsilon` instead adds :math:`\epsilon\max(1, \max_i H_{ii})\,I` to the
Hessian, as a controller writer does (pink adds 1e-12), and lets DAQP factorise it
without proximal iterations; the family chooses (``hqp-*`` and ``wqp-*`` pass their
own defaults, see :class:`~contopt.solvers.hqp.HqpSolver`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt.solvers.backends.base import Backend, BackendSpec, check_setting_names
from contopt.solvers.qp import LevelQP, QPResult, quadratic

_INF = 1e30
_INFEASIBLE = -1


class DaqpBackend(Backend):
    """DAQP, cold at every QP (``primal_tol`` 1e-9; ``regularisation`` relative, 0: none)."""

    name = "daqp"

    def __init__(
        self,
        primal_tol: float = 1e-9,
        eps_prox: float = 1e-2,
        eta_prox: float = 1e-13,
        iter_limit: int = 100_000,
        regularisation: float = 0.0,
        **settings: Any,
    ) -> None:
        import daqp  # the wrapped package: imported when the adapter is built

        self._solve = daqp.solve
        self.regularisation = float(regularisation)
        self.settings = {
            "primal_tol": primal_tol,
            "eps_prox": eps_prox,
            "eta_prox": eta_prox,
            "iter_limit": iter_limit,
            **settings,
        }
        # daqp 0.11 ignores unknown keys of a Model's settings dict: a misspelt one would
        # be lost; the names are those of daqp.solve's keywords
        known = set(daqp.Model().settings)
        check_setting_names("daqp", self.settings, known.__contains__, f"{sorted(known)}")

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz, neq, nin = H.shape[0], qp.meq, qp.K.shape[0] - qp.meq
        if self.regularisation > 0.0:
            H[np.diag_indices(nz)] += self.regularisation * max(1.0, float(H.diagonal().max()))
        sense = np.zeros(neq + nin, dtype=np.int32)
        sense[:neq] = 5
        A = qp.K if neq + nin else np.zeros((0, nz))
        bu = np.minimum(qp.ku, _INF)
        bl = np.maximum(qp.kl, -_INF)
        x, _, flag, info = self._solve(H, g, A, bu, bl, sense, **self.settings)
        z = None if x is None else np.array(x, dtype=float)
        return QPResult(
            z, flag > 0, flag == _INFEASIBLE, int(info["iterations"]), f"exitflag {flag}", info
        )


BACKEND = BackendSpec(
    name="daqp",
    requires=(("daqp", "daqp"),),
    extra="fast",
    factory=DaqpBackend,
    tolerance=1e-7,
    agreement=1e-7,
    high_accuracy={"primal_tol": 1e-12},
    probe_setting="primal_tol",
    rank=3,
)
