"""DAQP backend: one native ``daqp.Model`` per slot and shape (the qpsolvers wrapper
rebuilds the problem every call and ignores warm starts).

A ``Model`` kept between steps restarts from the previous working set. Equality
rows are marked ``sense = 5`` (active and immutable), infinite bounds become
``+-1e30`` (DAQP's infinity). The cascade's Hessians are semidefinite: DAQP handles
them by proximal-point iterations, but with its defaults (``eps_prox = -1e-6``, automatic,
``eta_prox`` loose) it stops early, e.g. a level residual of 6.8e-6 where the optimum is
0; regularising :math:`H` instead (``+1e-12`` relative, with ``zero_tol`` lowered so
that ``setup`` accepts it) makes its LDP transform so ill-conditioned that a fifth of
the levels come back "infeasible". The defaults here, ``eps_prox = 1e-2`` and
``eta_prox = 1e-13``, agree with the other backends to 1e-6 on random stacks; on
degenerate levels (flat directions) the proximal iterations are slow, hence
``iter_limit = 100000`` (a level took 75000 iterations, cold). Its
hierarchical mode is not used: the cascade is contopt's, one QP per level.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt.solvers.backends.base import Backend, BackendSpec, check_setting_names
from contopt.solvers.qp import LevelQP, QPResult, quadratic

_INF = 1e30
_INFEASIBLE = -1


class DaqpBackend(Backend):
    """DAQP with warm starts (``primal_tol`` 1e-9, proximal iterations as above)."""

    name = "daqp"

    def __init__(
        self,
        primal_tol: float = 1e-9,
        eps_prox: float = 1e-2,
        eta_prox: float = 1e-13,
        iter_limit: int = 100_000,
        **settings: Any,
    ) -> None:
        import daqp  # the wrapped package: imported when the adapter is built

        super().__init__()
        self._model = daqp.Model
        self.settings = {
            "primal_tol": primal_tol,
            "eps_prox": eps_prox,
            "eta_prox": eta_prox,
            "iter_limit": iter_limit,
            **settings,
        }
        # daqp 0.11 ignores unknown keys of its settings dict: a misspelt one would be lost
        known = set(daqp.Model().settings)
        check_setting_names("daqp", self.settings, known.__contains__, f"{sorted(known)}")

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz, neq, nin = H.shape[0], qp.meq, qp.K.shape[0] - qp.meq
        A = qp.K
        bu = np.minimum(qp.ku, _INF)
        bl = np.maximum(qp.kl, -_INF)
        key = (slot, nz, neq, nin)
        model = self._cached(key)
        if model is None:
            model = self._model()
            model.settings = self.settings
            sense = np.zeros(neq + nin, dtype=np.int32)
            sense[:neq] = 5
            flag, _ = model.setup(H, g, A, bu, bl, sense)
            if flag < 0:
                return QPResult(None, False, False, None, f"setup exitflag {flag}", flag)
            self._store(key, model)
        elif neq + nin:
            model.update(H=H, f=g, A=A, bupper=bu, blower=bl)
        else:  # daqp 0.11: update() with a (0, n) A raises IndexError
            model.update(H=H, f=g)
        x, _, flag, info = model.solve()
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
