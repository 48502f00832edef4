r"""cvxpy backend: each slot's ``cvxpy.Problem`` is built once with ``Parameter`` data.

The problem :math:`\min_z \|Fz - f\|^2` s.t. :math:`A_{eq}z = b_{eq}`,
:math:`G_l z \ge l`, :math:`G_u z \le u` (the rows whose bound is finite) is DPP, so
cvxpy compiles it on the first call and later steps only assign the parameters'
values and re-solve. It is rebuilt when the shapes or the pattern of finite bounds
change. The kept problem is structure only (its compiled canonical form): it is solved
with ``warm_start=False``, so that no solver state crosses from one QP to the next (see
:class:`~.base.Backend`). The conic solver is chosen by ``solver`` (default Clarabel).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt.solvers.backends.base import Backend, BackendSpec
from contopt.solvers.qp import LevelQP, QPResult


class _Model:
    __slots__ = ("problem", "z", "params")

    def __init__(self, cp: Any, nz: int, mf: int, meq: int, kl: int, ku: int) -> None:
        self.z = z = cp.Variable(nz)
        F, f = cp.Parameter((mf, nz)), cp.Parameter(mf)
        self.params: list[Any] = [F, f]
        cons = []
        for rows, sense in ((meq, "eq"), (kl, "ge"), (ku, "le")):
            if rows:
                M, v = cp.Parameter((rows, nz)), cp.Parameter(rows)
                self.params += [M, v]
                if sense == "eq":
                    cons.append(M @ z == v)
                else:
                    cons.append(M @ z >= v if sense == "ge" else M @ z <= v)
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(F @ z - f)), cons)


class CvxpyBackend(Backend):
    """cvxpy with a parametrised problem per slot (``solver`` default ``"CLARABEL"``)."""

    name = "cvxpy"

    def __init__(self, solver: str = "CLARABEL", **settings: Any) -> None:
        import cvxpy  # the wrapped package: imported when the adapter is built

        self._cp = cvxpy
        self._models: dict[Any, _Model] = {}
        self.solver = solver
        # see clarabel_: Clarabel's default gap tolerance leaves degenerate bounds 3e-4 inside
        defaults = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12} if solver == "CLARABEL" else {}
        self.settings = {**defaults, **settings}

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        fl, fu = np.isfinite(qp.l), np.isfinite(qp.u)
        nz, mf, meq = qp.F.shape[1], qp.F.shape[0], qp.Aeq.shape[0]
        key = (slot, nz, mf, meq, fl.tobytes(), fu.tobytes())
        model = self._models.get(key)
        if model is None:
            if len(self._models) >= 64:
                self._models.clear()
            model = _Model(self._cp, nz, mf, meq, int(fl.sum()), int(fu.sum()))
            self._models[key] = model
        values = [qp.F, qp.f]
        if meq:
            values += [qp.Aeq, qp.beq]
        if fl.any():
            values += [qp.G[fl], qp.l[fl]]
        if fu.any():
            values += [qp.G[fu], qp.u[fu]]
        for p, v in zip(model.params, values, strict=True):
            p.value = v
        model.problem.solve(solver=self.solver, warm_start=False, **self.settings)
        status = str(model.problem.status)
        x = model.z.value
        z = None if x is None else np.array(x, dtype=float)
        stats = model.problem.solver_stats
        it = None if stats is None or stats.num_iters is None else int(stats.num_iters)
        cp = self._cp
        infeasible = status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
        return QPResult(z, status == cp.OPTIMAL, infeasible, it, status, stats)


BACKEND = BackendSpec(
    name="cvxpy",
    requires=(("cvxpy", "cvxpy"),),
    extra="extra",
    factory=CvxpyBackend,
    tolerance=1e-5,
    agreement=1e-5,
    high_accuracy={"tol_gap_abs": 1e-14, "tol_gap_rel": 1e-14, "tol_feas": 1e-12},
    probe_setting="tol_gap_abs",
    families=("hqp",),
    rank=50,
)
