r"""DAQP backend: one call of ``daqp.solve`` per QP (a cold start, the fastest form).

``daqp.solve`` sets up, solves and frees its workspace in one call: 12 us on a
14-variable QP with 14 bounds here, against 48 us for a new ``daqp.Model`` with its
``setup`` and 15 us for ``update`` + ``solve`` of a kept one, whose working set would
then carry over from the last QP (see :class:`~.base.Backend`: no state is kept).
Equality rows are marked ``sense = 5`` (active and immutable), infinite bounds become
``+-1e30`` (DAQP's infinity).

Proximal iterations (``eps_prox``). The cascade's Hessians are mostly semidefinite
(a level with fewer rows than joints); DAQP handles those by proximal-point iterations,
whose defaults (``eps_prox = -1e-6``, automatic, ``eta_prox`` loose) stop early, e.g. a
level residual of 6.8e-6 where the optimum is 0, and 1.2e-4 from ``hqp-quadprog`` over
400 random and pink-derived stacks; ``eps_prox = 1e-2`` with ``eta_prox = 1e-13`` agrees
with quadprog to 1.2e-7 there. On a positive definite Hessian the same proximal
iterations crawl: a level of the force scenario at torque level (a posture on every
joint, 14 variables with the slacks, :math:`\lambda_{\min}(H) = 2.5\cdot10^{-6}`) ran into
``iter_limit`` (100 000 iterations, exit flag -4) where DAQP without them solves it in two.
So ``eps_prox`` is chosen per QP unless given: 0 (no proximal iterations) when the
Cholesky factorisation of :math:`H` succeeds with its smallest pivot above
:data:`PD_PIVOT` relative to the largest (a condition number below 1e8), 1e-2 otherwise.
The retry after a failed attempt uses DAQP's own defaults (``eps_prox = -1e-6``,
``eta_prox = -1``). ``regularisation`` :math:`\epsilon` adds
:math:`\epsilon\max(1, \max_i H_{ii})\,I` to the Hessian (0 by default: regularising by
1e-12 makes DAQP's LDP transform so ill-conditioned that 61 of these 400 stacks
fail, a level "infeasible", exit flag -1).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg.lapack import dpotrf

from contopt.solvers.backends.base import Backend, BackendSpec, check_setting_names
from contopt.solvers.qp import LevelQP, QPResult, quadratic

_INF = 1e30
_INFEASIBLE = -1
#: Smallest squared Cholesky pivot of ``H``, relative to the largest, with which a QP is
#: solved without proximal iterations (see the module docstring).
PD_PIVOT = 1e-8
#: DAQP's own proximal settings, for the retry after a failed attempt.
_RETRY = {"eps_prox": -1e-6, "eta_prox": -1.0}


class DaqpBackend(Backend):
    """DAQP, cold at every QP (``primal_tol`` 1e-9; ``eps_prox`` None: chosen per QP, see
    the module docstring; ``regularisation`` relative, 0: none)."""

    name = "daqp"

    def __init__(
        self,
        primal_tol: float = 1e-9,
        eps_prox: float | None = None,
        eta_prox: float = 1e-13,
        iter_limit: int = 100_000,
        regularisation: float = 0.0,
        **settings: Any,
    ) -> None:
        import daqp  # the wrapped package: imported when the adapter is built

        self._solve = daqp.solve
        self.regularisation = float(regularisation)
        #: Whether ``eps_prox`` is chosen per QP (not given).
        self.auto_prox = eps_prox is None
        self.settings = {
            "primal_tol": primal_tol,
            "eps_prox": 1e-2 if eps_prox is None else eps_prox,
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
        settings = self.settings
        if retry:
            settings = {**settings, **_RETRY}
        elif self.auto_prox:
            c, fail = dpotrf(H, lower=1, clean=0)
            if fail == 0:
                d = np.abs(c.diagonal())
                if d.min() ** 2 > PD_PIVOT * d.max() ** 2:
                    settings = {**settings, "eps_prox": 0.0}
        x, _, flag, info = self._solve(H, g, A, bu, bl, sense, **settings)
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
