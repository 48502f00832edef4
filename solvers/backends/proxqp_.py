"""ProxQP backend: a new ``proxsuite.proxqp.dense.QP`` per QP, from ProxQP's own
equality-constrained initial guess (a cold start, see :class:`~.base.Backend`: a kept
object started from the previous primal-dual point, and on the weighted QP of a
redundant arm it stopped within its tolerance of the optimum from there, keeping a
self-motion of 7e-3 rad/s after the target was met).

ProxQP's default termination ignores the duality gap: it reports PROXQP_SOLVED at
points with primal and dual residuals of 1e-10 whose objective is 3e-4 above the
optimum (complementarity violated, a bound left while its multiplier is non-zero).
``check_duality_gap`` is therefore on, with the gap tolerances equal to ``eps_abs`` and
``eps_rel``. Its default ``eps_primal_inf = 1e-4`` declares some feasible, degenerate
levels "PROXQP_PRIMAL_INFEASIBLE" (a primal residual of 4e-3 after nine iterations,
and still at 1e-12): 1e-14 here, and the same for ``eps_dual_inf`` (the weighted QP,
whose Hessian has eigenvalues of 1e-12, came back "PROXQP_DUAL_INFEASIBLE"); truly
infeasible QPs then end at ``max_iter`` and contopt's LP decides. The retry after a
failed attempt starts from no initial guess (zero) instead.

Iterations are capped: ``max_iter`` outer iterations (10 000) of at most ``max_iter_in``
inner ones each (100 here; ProxQP's default, 1 500, let one QP of the default report run
11.8 million inner iterations and 31 s before ``PROXQP_MAX_ITER_REACHED``). The worst
call is then 10^6 inner iterations, about 3 s at the stacks' sizes on this project's
machine, and ends in the backend's status, which contopt names in a ``SolverError``.
The run of that report ended the same way, at the same step, in 6 s instead of 46 s.
"""

from __future__ import annotations

from typing import Any

from contopt.solvers.backends.base import Backend, BackendSpec
from contopt.solvers.qp import LevelQP, QPResult, quadratic


class ProxqpBackend(Backend):
    """Dense ProxQP, cold at every QP (``eps_abs`` and ``eps_rel`` default 1e-9)."""

    name = "proxqp"

    def __init__(
        self,
        eps_abs: float = 1e-9,
        eps_rel: float = 1e-9,
        max_iter: int = 10_000,
        max_iter_in: int = 100,
        **settings: Any,
    ) -> None:
        from proxsuite import proxqp  # the wrapped package: imported when the adapter is built

        self._proxqp = proxqp
        self._solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        self._infeasible = proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE
        self.settings = {
            "check_duality_gap": True,
            "eps_primal_inf": 1e-14,
            "eps_dual_inf": 1e-14,
            "eps_duality_gap_abs": eps_abs,
            "eps_duality_gap_rel": eps_rel,
            "eps_abs": eps_abs,
            "eps_rel": eps_rel,
            "max_iter": max_iter,
            "max_iter_in": max_iter_in,
            "verbose": False,
            **settings,
        }

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        H, g = quadratic(qp)
        nz, neq, nin = H.shape[0], qp.meq, qp.K.shape[0] - qp.meq
        A, b = (qp.Aeq, qp.beq) if neq else (None, None)
        C, l, u = (qp.G, qp.l, qp.u) if nin else (None, None, None)
        proxqp = self._proxqp
        solver = proxqp.dense.QP(nz, neq, nin)
        for k, v in self.settings.items():
            setattr(solver.settings, k, v)
        if retry:  # set before init(): setting it afterwards crashes proxsuite 0.8.0
            solver.settings.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
        solver.init(H, g, A, b, C, l, u)
        solver.solve()
        res = solver.results
        st = res.info.status
        ok, infeasible = st == self._solved, st == self._infeasible
        return QPResult(res.x.copy(), ok, infeasible, int(res.info.iter), st.name, res)


BACKEND = BackendSpec(
    name="proxqp",
    requires=(("proxsuite", "proxsuite"),),
    extra="qp",
    factory=ProxqpBackend,
    tolerance=1e-6,
    agreement=1e-6,
    high_accuracy={"eps_abs": 1e-12, "eps_rel": 1e-12, "max_iter": 100_000},
    rank=1,
)
