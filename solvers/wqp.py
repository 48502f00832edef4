r"""Weighted-QP baseline ``wqp-<backend>``: the single QP of pink and mink.

.. math::

    \min_x\ \sum_k c_k\,\|E_k x - e_k\|^2 + \delta\,\|Mx\|^2
    \quad\text{s.t.}\quad lo_k \le C_k x \le up_k\ \text{for every level } k,

with :math:`M = I` (velocity) or :math:`L^\top` (torque, so the damping is
:math:`\delta\,\ddot q^\top A\ddot q`). Priorities become weights, and the user's
weights multiply them, always:

.. math:: c_k = r^k\,\text{weight}_k^2

for the level :math:`k` below the top (``level_ratio`` :math:`r`, default
:math:`10^{-4}`; ``Task(weight=...)``, default 1; tasks sharing a level keep their own
weights: task t costs :math:`\text{weight}_t^2\|J_t x - r_t\|^2` within its level's
factor). The two are separate options: a weight's value never changes what the other
means (before, any weight other than 1 replaced the priority factors by the weights, so
a weight of 1 + 1e-9 changed dq by 0.81 rad/s). pink's and mink's single QP of tasks
with costs is one level with those weights, or ``level_ratio=1``. The factors are
divided by the largest one of a level with task rows
(the minimiser is unchanged). The damping :math:`\delta` (default :math:`10^{-12}`, as
in pink) is relative to that largest factor: a damping relative to the smallest factor
(:math:`10^{-24}` with four levels) leaves the Hessian so nearly singular that ProxQP
calls the QP unbounded. Every inequality of every level is a hard constraint:
contradictory ones raise :class:`~contopt.exceptions.InfeasibleProblem` naming the
first level whose rows, with those above, have no common point.

With the default ratio the levels below the second weigh :math:`10^{-8}`,
:math:`10^{-12}`, ... : below the tolerance of iterative backends (ProxQP, OSQP, PIQP,
SCS, Clarabel stop on gradients of about 1e-9), so the directions that only those
levels determine come out arbitrary, and backends disagree there by O(1). That is the
weighted baseline's loss of priority, not a defect of a backend.

Units: unlike the ``hqp-*`` cascade (which normalises each level), the weighted QP is
solved as defined, and its damping is absolute: with task Jacobians and targets of
order 1e-5, the terms :math:`c_k\|E_kx - e_k\|^2` (1e-10 and below) fall under
:math:`\delta\|x\|^2` and the answer shrinks towards 0. Express the tasks in units of
order 1, or set ``damping`` accordingly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from contopt._validate import FloatArray, as_positive
from contopt.compile import CompiledLevel
from contopt.exceptions import InfeasibleProblem, SolverError
from contopt.prepared import PreparedStack
from contopt.solvers import compiled
from contopt.solvers.qp import LevelQP, is_feasible
from contopt.solvers.qprows import QPRows
from contopt.solvers.qpstack import Info, QPStackSolver, StackRows
from contopt.stack import Level


class WqpSolver(QPStackSolver):
    """One weighted QP with every inequality hard (see the module docstring).

    Parameters
    ----------
    level_ratio : float
        Cost ratio :math:`r` between a level and the one above it.
    damping : float
        Damping :math:`\\delta`, relative to the largest level factor (the largest
        among the levels with task rows, see :meth:`factors`).
    tolerance : float, optional
        Relative tolerance of the checks (default: the backend's declared ``tolerance``).
    path : {"auto", "numpy", "compiled"}
        The residuals and activations of the answer by one compiled call (``compiled``,
        and ``auto`` when Numba is installed) or by NumPy (``numpy``, the reference).
    **settings
        Backend settings.
    """

    family = "wqp"
    #: Backend settings that differ from the cascade's: DAQP's own proximal defaults
    #: (the cascade's ``eps_prox = 1e-2`` crawls on the tiny weights of the lower levels).
    BACKEND_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {
        "daqp": {"eps_prox": -1e-6, "eta_prox": -1.0},
    }

    def __init__(
        self,
        level_ratio: float = 1e-4,
        damping: float = 1e-12,
        tolerance: float | None = None,
        path: str = "auto",
        **settings: Any,
    ) -> None:
        super().__init__(
            tolerance, **{**self.BACKEND_DEFAULTS.get(self.backend_name, {}), **settings}
        )
        self.level_ratio = as_positive(level_ratio, "level_ratio")
        self.damping = as_positive(damping, "damping", allow_zero=True)
        self._sqrt_damping = float(np.sqrt(self.damping))
        #: Whether the answer's residuals and activations are evaluated by the compiled
        #: kernel (:func:`._hqp_kernel.evaluate`).
        self.compiled = compiled.use_compiled(path, "the compiled path of wqp")
        self.path = path
        self._eye: FloatArray | None = None
        if self.compiled:
            self._compiled_checks()

    def factors(self, levels: list[CompiledLevel]) -> list[float]:
        """Cost factors :math:`c_k` of the levels, divided by the largest among the levels
        with task rows (the minimiser is unchanged; absolute solver tolerances then
        apply to a cost of order one: HiGHS does not converge on this QP scaled by 1e-4)."""
        c = [self.level_ratio**k * lv.weight**2 for k, lv in enumerate(levels)]
        top = max((ck for ck, lv in zip(c, levels, strict=True) if lv.A.shape[0]), default=1.0)
        return [ck / top for ck in c]

    def _row_weights(self, levels: list[CompiledLevel], c: list[float]) -> FloatArray:
        """``sqrt(c_k)`` on each equality row of level k, times its task's relative
        weight where tasks of different weights share a level."""
        sq = np.repeat(np.sqrt(c), [lv.A.shape[0] for lv in levels])
        if any(lv.task_weights is not None for lv in levels):
            # tasks of different weights in one level: each row its task's weight
            sq = sq * np.concatenate(
                [
                    np.ones(lv.A.shape[0]) if lv.task_weights is None else lv.task_weights
                    for lv in levels
                ]
            )
        return sq

    def _solve(
        self, levels: list[CompiledLevel], L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]]:
        c = self.factors(levels)
        return self._solve_rows(
            StackRows(levels, compiled=self.compiled), c, self._row_weights(levels, c), L,
            lambda: levels,
        )  # fmt: skip

    def _fast_rows(self, prepared: PreparedStack) -> tuple[QPRows, list[float], FloatArray]:
        """The prepared stack's kept block of raw QP rows (:class:`~.qprows.QPRows`,
        not normalised: the weighted QP is solved as defined) and this solver's factors
        and row weights for it (they depend on the structure only)."""
        rows = prepared.kept.get("qp-raw")
        if rows is None:
            rows = prepared.kept["qp-raw"] = QPRows(prepared.groups, prepared.n, normalise=False)
        key = ("wqp", self.level_ratio)
        weights = prepared.kept.get(key)
        if weights is None:
            levels = prepared.levels("velocity")
            c = self.factors(levels)
            weights = prepared.kept[key] = (c, self._row_weights(levels, c))
        return rows, weights[0], weights[1]

    def _least_squares_rows(
        self, S: StackRows | QPRows, sq: FloatArray, M: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``F = [diag(sq) E; sqrt(damping) M]``, ``f = [diag(sq) e; 0]``: the weighted
        least squares of every level and the damping rows."""
        n, me = S.n, S.me
        F = np.empty((me + n, n))
        f = np.zeros(me + n)
        np.multiply(sq[:, None], S.E, out=F[:me])
        np.multiply(self._sqrt_damping, M, out=F[me:])
        np.multiply(sq, S.lo[:me], out=f[:me])
        return F, f

    def _prepared_solve(
        self, prepared: PreparedStack, level: Level, L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]] | None:
        """The weighted QP on the prepared stack's kept rows (no compiled level built);
        None without the compiled evaluation (the general path then solves it)."""
        if not self.compiled:
            return None
        rows, c, sq = self._fast_rows(prepared)
        if not rows.fill(level):
            return None
        return self._solve_rows(rows, c, sq, L, lambda: prepared.levels(level))

    def _solve_rows(
        self,
        S: StackRows | QPRows,
        c: list[float],
        sq: FloatArray,
        L: FloatArray | None,
        levels: Callable[[], list[CompiledLevel]],
    ) -> tuple[FloatArray, Info, list[FloatArray | None]]:
        """The weighted QP of the rows ``S`` (``levels``: the compiled levels, asked for
        only where rows of 1e154 overflow the residuals' squares)."""
        n = S.n
        if L is None:
            if self._eye is None or self._eye.shape[0] != n:
                self._eye = np.eye(n)
            M = self._eye
        else:
            M = L.T
        F, f = self._least_squares_rows(S, sq, M)
        qp = LevelQP(*_in_range(F, f, S.C, S.lo[S.me :], S.up[S.me :], self._extent), 0)
        try:
            res = self._solve_qp(("wqp",), qp, None, "weighted QP")
        except InfeasibleProblem as exc:
            try:
                exc.level = _first_infeasible(S)
            except Exception:  # the LP failed: the level stays unknown
                exc.level = None
            exc.args = (f"{exc.args[0]}; first conflicting level: {exc.level}",)
            raise
        x: FloatArray = res.z  # type: ignore[assignment]
        eq, vi, _, acts = S.evaluate(x, self.tol)
        # norms: their sum is finite when each is (an overflowing sum only takes the
        # guarded branch, which gives the same residuals)
        finite = math.isfinite(float(eq.sum() + vi.sum()))
        if not finite and np.isfinite(x).all():
            # the squares of rows beyond about 1e154 overflow: the residuals on the
            # levels' normalised rows, brought back to the tasks' units (no square)
            Sn = StackRows(levels(), normalise=True, compiled=self.compiled)
            eq, vi, _, acts = Sn.evaluate(x, self.tol)
            eq, vi = eq / Sn.factors, vi / Sn.factors
            finite = bool(np.isfinite(eq).all() and np.isfinite(vi).all())
        if not finite:
            raise SolverError(
                f"{self.name}: the residuals of the backend's point are not finite",
                problem=qp.as_dict(),
                result=res,
            )
        backend, iterations, status = self.backend.name, res.iterations, res.status

        def info() -> dict[str, Any]:  # at the first read of Solution.info
            return {
                "backend": backend,
                "factors": list(c),  # not the list kept with the prepared stack
                "residuals": np.hypot(eq, vi).tolist(),
                "task_residuals": eq.tolist(),
                "violations": vi.tolist(),
                "iterations": iterations,
                "status": status,
                "qp_solves": 1,
            }

        return x, info, acts


def _first_infeasible(S: StackRows | QPRows) -> int | None:
    """Index of the first level whose inequalities, with those above, are infeasible."""
    none = np.zeros((0, S.n))
    for k in range(len(S.c_off) - 1):
        c = S.c_off[k + 1]
        if c and not is_feasible(
            none, np.zeros(0), S.C[:c], S.lo[S.me : S.me + c], S.up[S.me : S.me + c]
        ):
            return k
    return None


_LOW, _HIGH = 2.0**-64, 2.0**64


def _power_of_two(top: FloatArray) -> FloatArray:
    """Exponents ``k`` bringing each ``top > 0`` into [0.5, 1); 0 where ``top`` is in
    [2^-64, 2^64], zero or not finite (those are left as they are)."""
    k = -np.frexp(top)[1]
    keep = (top == 0.0) | ~np.isfinite(top) | ((top >= _LOW) & (top <= _HIGH))
    return np.where(keep, 0, k)


def _in_range(
    F: FloatArray,
    f: FloatArray,
    C: FloatArray,
    lo: FloatArray,
    up: FloatArray,
    extent: Callable[..., tuple[float, float, float]] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The same QP with its numbers in a range the backends' absolute tolerances suit.

    The least squares ``||F x - f||^2`` (damping rows included) times one power of two
    squared, and each constraint row (with its bounds) times its own power of two,
    define the same minimiser and feasible set, exactly (powers of two); without it a
    stack of rows of 1e20 was reported infeasible by DAQP. Only numbers outside
    [2^-64, 2^64] are scaled: the problems of usual units are passed as they are.
    ``extent``: :func:`._qp_checks.extent`, which tells in one pass that nothing needs
    scaling (the common case); the rest is the same either way."""
    if extent is not None:
        top, c_min, c_max = extent(F, C)
        if (F.size == 0 or _LOW <= top <= _HIGH) and (
            C.shape[0] == 0 or (_LOW <= c_min and c_max <= _HIGH)
        ):
            return F, f, C, lo, up
    if F.size:
        top = max(float(F.max()), -float(F.min()))  # |F|_max without a temporary
        kF = 0 if _LOW <= top <= _HIGH else int(_power_of_two(np.array([top]))[0])
        if kF:
            F, f = np.ldexp(F, kF), np.ldexp(f, kF)
    if C.shape[0]:
        tops = np.abs(C).max(axis=1)
        if _LOW <= tops.min() and tops.max() <= _HIGH:  # every row in range: none scaled
            return F, f, C, lo, up
        kC = _power_of_two(tops)
        if kC.any():
            C = np.ldexp(C, kC[:, None])
            lo, up = np.ldexp(lo, kC), np.ldexp(up, kC)
    return F, f, C, lo, up
