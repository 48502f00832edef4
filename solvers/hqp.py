r"""Hierarchical QP baseline ``hqp-<backend>``: the lexicographic cascade of Kanoun,
Lamiraux and Wieber (2011), one QP per priority level.

Level :math:`i` (rows :math:`E_i, e_i, C_i, lo_i, up_i` of :mod:`.qpstack`) solves,
over :math:`z = (x, s)` with one slack per inequality row,

.. math::

    \min_{x,s}\ \|E_i x - e_i\|^2 + \|s\|^2 \quad\text{s.t.}\quad
    lo_i - s \le C_i x \le up_i + s,\qquad
    V x = V x_{i-1},\qquad lo'_j \le C_j x \le up'_j\ (j < i),

so an inequality is a true inequality at any level (its slack is non-zero only where
the level above leaves no room). An infeasible inequality level is therefore not an
error: the answer is its least violation, and ``Solution.info["relaxed_levels"]``
lists the levels it violates (``info["violations"]`` gives by how much).

At the optimum :math:`E_i x` and the violation
:math:`w_i^* = \max(0, lo_i - C_i x, C_i x - up_i)` are unique, and the level is kept by
the lower ones through

* its equality rows, as :math:`V x = V x^*`: :math:`V` has orthonormal rows spanning the
  stacked :math:`E_j` of every level above. It grows level by level with the SVD of
  :math:`E_i N` (:math:`N` an orthonormal basis of the null space of :math:`V`), which is
  the SVD of the stacked rows with the same rank decisions as the ``pinv`` hierarchy
  (singular values below ``rcond * ||A_i||_F`` dropped), and is full row rank, as
  quadprog and others require;
* its inequality rows, as :math:`lo_j - w_j^* \le C_jx \le up_j + w_j^*`. After each level
  the bounds of the levels above are widened, if needed, to contain the new point (by
  at most the backend's tolerance, which is checked), so that every QP of the cascade
  is feasible by construction, with a relative margin of :math:`10^{-10}` around the
  point: it lies exactly on such bounds, some of them in the span of :math:`V`, and
  quadprog reports these degenerate, feasible sets as "inconsistent".

After the last level, if the equality rows leave freedom (``rank V < n``), a final level
minimises :math:`\|x\|^2` (velocity) or :math:`\ddot q^\top A\ddot q = \|L^\top\ddot q\|^2`
(torque) under all the constraints: on equality-only stacks the answer is the
least-norm one of the ``pinv`` hierarchy. At torque level :math:`x = \ddot q` and
:math:`\tau = A\ddot q + b`.

Shortcuts that give the QP's own answer without calling it: a level with no rows is
skipped; an inequality-only level already met by the current point has optimum 0; a
level without inequality rows whose least-squares minimiser over the remaining freedom
(least-norm increment, or damped) meets the rows kept from the levels above is that
minimiser (the QP's optimum, computed exactly; this is how an active-set HQP treats a
level whose constraints are inactive); once ``rank V = n`` the point is fixed and the
remaining levels are only evaluated. ``Solution.info["status"]`` says, per level, which
of them applied (``"least squares"``, ``"satisfied"``, ...) or the backend's status.

Every level's rows are first scaled by one factor giving them a unit root-mean-square
norm (:class:`~.qpstack.StackRows` with ``normalise=True``): the level's optimum set is
the same, and the backends' absolute tolerances then mean the same thing whatever the
units of the tasks. Without it, a level whose Jacobian and target are of order 1e-5 is
"solved" by the starting point (every backend here returned 0 for it) and passes every
check. Costs and violations in ``Solution.info`` are in the tasks' own units.

Accuracy: a level solved by the backend has its residual met to the backend's
tolerance (``tolerance``, relative to the normalised rows), so in a direction of
singular value :math:`\sigma` the answer is determined only to about tolerance /
:math:`\sigma`. Before the least-squares shortcut, a consistent 4 x 7 top task with
:math:`\sigma_{min} = 10^{-7}` over a posture came out 40-65 % from the lexicographic
optimum, and DAQP stopped at its iteration limit (``exitflag -4``) at
:math:`10^{-6}`; such levels are now solved exactly while their kept rows hold (3e-10
from the optimum at :math:`10^{-7}`, every backend). Where a constraint is active the
backend solves the level, and its answer is then *refined* (``refine="auto"``, the
default) when the level is ill conditioned, :math:`\kappa >` :data:`REFINE_KAPPA`
(:math:`10^3`, :math:`\kappa` the condition number of the level's free rows
:math:`E_iN`; the backend's answer is then determined only to tolerance
:math:`\times\,\kappa`): :func:`~.qp.polish` solves the level exactly on the backend's active
set and keeps that point only if it is feasible and a KKT point (the QP's optimum).
Without it, a near-singular level under an active constraint came out 16-58 % from the
lexicographic optimum with DAQP, quadprog, PIQP and HiGHS at
:math:`\sigma_{min} = 10^{-6}`-:math:`10^{-8}`, every check passed.

What each answer guarantees is in ``Solution.info``: ``conditioning`` (per level,
:math:`\kappa` at the lock's rank; None for a level without task rows),
``accuracy`` (the bound on the level's relative error: :math:`\epsilon\kappa` where
the level was solved exactly, by least squares or refined, ``tolerance`` :math:`\kappa`
where the backend's answer stands) and ``inaccurate_levels`` (the ill-conditioned levels
whose refinement failed or was turned off: the answer is what the backend could give,
named, not silent). So the guarantee of ``hqp-*`` is: every level within the backend's
tolerance :math:`\times\,\kappa` of the lexicographic optimum, and within about
:math:`\epsilon\kappa` on every level of :math:`\kappa > 10^3` not listed in
``inaccurate_levels`` (``accuracy`` states that figure; a refined level also carries
the rank decisions of its active set, singular values below ``rcond`` relative, and a
constraint within the backend's tolerance of its bound is taken as active).
Refinement costs about 0.15 ms per refined level (two SVDs and an NNLS); a
well-conditioned level does not pay it.
A singular value below ``rcond * ||E_i||_F`` is a rank decision, not an accuracy
loss: that direction is treated as singular, as by ``pinv``.

Checks (never trusting a backend's status): a backend call that fails (an iteration
limit, a point the checks refuse) is retried cold and, with ``rescue=True``, rescued when
its optimum can be certified from the point it left or from the level above's point
(status ``"..., certified"`` / ``"..., refined"``; off by default, see
:class:`~.qpstack.QPStackSolver`); a backend's point that costs more than the level
above's is replaced by :func:`~.qp.polish`'s certified optimum when there is one
(status ``"..., refined"``: quadprog's and ProxQP's points on exp2 and the obstacle);
each QP's point must be finite, meet its
constraints within the backend's declared tolerance and cost no more than the previous level's
point (which is feasible for it); at the end each level's cost must be within tolerance
of its optimum.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from scipy.linalg.lapack import dgesdd

from contopt._validate import FloatArray, as_positive
from contopt.compile import CompiledLevel
from contopt.exceptions import InputError, SolverError
from contopt.inverse import DEFAULT
from contopt.prepared import PreparedStack
from contopt.solvers import compiled
from contopt.solvers.qp import LevelQP, make_qp, polish
from contopt.solvers.qprows import QPRows
from contopt.solvers.qpstack import Info, QPStackSolver, StackRows
from contopt.stack import Level

#: Condition number of a task level's free rows above which a backend's answer to it is
#: refined (``refine="auto"``), or else listed in ``info["inaccurate_levels"]``: the
#: backend's tolerance then leaves the answer three digits less accurate than it.
REFINE_KAPPA = 1e3
_EPS = float(np.finfo(float).eps)


class HqpSolver(QPStackSolver):
    """Lexicographic cascade of QPs, one per level (see the module docstring).

    Parameters
    ----------
    tolerance : float, optional
        Relative tolerance of the checks (default: the backend's declared ``tolerance``).
    rcond : float
        Rank tolerance of the equality rows kept from one level to the next.
    margin : float
        Relative margin added to the inequality bounds kept from the levels above (see
        the module docstring).
    damping : float
        :math:`\\lambda \\ge 0`: each level minimises
        :math:`\\|E_ix - e_i\\|^2 + \\|s\\|^2 + \\lambda^2\\|M(x - x_{i-1})\\|^2`
        (:math:`M = I`, or :math:`L^\\top` at torque level): the damped least-squares
        increment of the ``pinv`` and ``continuous`` laws with the same ``damping``
        (:class:`~contopt.inverse.InverseOptions`), whose answer it equals on task
        stacks; the rows kept for the levels below are the exact ones, as their
        projectors are.
    refine : {"auto", True, False}
        Refine a backend's answer to a task level on its active set (:func:`.qp.polish`):
        where the level's condition number exceeds :data:`REFINE_KAPPA` (``"auto"``),
        always, or never (see the module docstring).
    path : {"auto", "numpy", "compiled"}
        The steps in which no level needs the backend (levels met by the current point,
        task levels solved by their least squares, see the module docstring) run on one
        compiled kernel (:mod:`._hqp_kernel`, Numba) with ``"compiled"``, or with
        ``"auto"`` (default) when Numba is installed; the first level that needs the
        backend hands the step to the Python cascade (``"numpy"``: always), the
        reference, whose answers the kernel's equal to round-off (``tests/test_hqp.py``).
    **settings
        Backend settings.
    """

    family = "hqp"
    splits_velocity_limits = True

    def __init__(
        self,
        tolerance: float | None = None,
        rcond: float = DEFAULT.rcond,
        margin: float = 1e-10,
        damping: float = 0.0,
        path: str = "auto",
        refine: bool | str = "auto",
        **settings: Any,
    ) -> None:
        super().__init__(tolerance, **settings)
        if not (isinstance(refine, bool) or (isinstance(refine, str) and refine == "auto")):
            raise InputError("refine", '"auto", True or False', repr(refine))
        #: When a backend's answer to a task level is refined (:func:`.qp.polish`).
        self.refine = refine
        self.damping = as_positive(damping, "damping", allow_zero=True)
        self.rcond = as_positive(rcond, "rcond", allow_zero=True)
        self.margin = as_positive(margin, "margin", allow_zero=True)
        #: Whether the steps that call no backend run on the compiled kernel.
        self.compiled = compiled.use_compiled(path, "the compiled path of the hqp cascade")
        self.path = path
        self._eye: FloatArray | None = None
        if self.compiled:
            _warm_up()  # compiles (or loads) the kernel now, not in the first step
            self._compiled_checks()

    def _prepared_solve(
        self, prepared: PreparedStack, level: Level, L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]] | None:
        """The cascade on the prepared stack's kept block of QP rows
        (:class:`~contopt.solvers.qprows.QPRows`, no compiled level built): the compiled
        kernel, or the Python cascade from the first level that needs the backend; None
        without the compiled path, or when a level's rows no longer fit the block (the
        general path then solves the step)."""
        if not self.compiled:
            return None
        rows = prepared.kept.get("qp")
        if rows is None:
            rows = prepared.kept["qp"] = QPRows(prepared.groups, prepared.n)
        if not rows.fill(level):
            return None
        return self._cascade(rows, L)

    def _solve(
        self, levels: list[CompiledLevel], L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]]:
        return self._cascade(StackRows(levels, normalise=True, compiled=self.compiled), L)

    def _cascade(
        self, S: StackRows | QPRows, L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]]:
        """The cascade on the normalised rows ``S``: the compiled kernel when no level
        needs the backend, else the Python cascade, level by level."""
        if self.compiled:
            fast = self._compiled_cascade(S, L)
            if fast is not None:
                return fast
        n, nlev = S.n, len(S.factors)
        x = np.zeros(n)
        V, N = np.zeros((0, n)), np.eye(n)  # locked row space (r, n), its complement (n, n - r)
        la, ua = S.lo[S.me :].copy(), S.up[S.me :].copy()  # bounds of C, widened level by level
        optimum = np.zeros(nlev)
        iters: list[int | None] = [None] * nlev
        status = ["empty"] * nlev
        kappa: list[float | None] = [None] * nlev
        exact = [True] * nlev
        solved = 0
        for i in range(nlev):
            E, e, C, lo, up = S.level(i)
            me, mo = E.shape[0], C.shape[0]
            if me == 0 and mo == 0:
                continue
            if N.shape[1] == 0:
                status[i] = "determined"
                continue
            c0, c1 = S.c_off[i], S.c_off[i + 1]
            if me == 0:
                Cx = C @ x
                if bool(((lo <= Cx) & (Cx <= up)).all()):
                    status[i] = "satisfied"
                    self._widen(Cx, la[c0:c1], ua[c0:c1])
                    continue
            D = None
            if self.damping > 0.0:  # rows lam M (x - x_prev), in the level's scaled units
                D = (self.damping * S.factors[i]) * (np.eye(n) if L is None else L.T)
            qp: LevelQP | None = None
            res: Any = None
            x_new = None
            svd = None
            if me:
                # one SVD of E N for the least squares below and the lock after the level;
                # the tolerance on ||E|| of the normalised rows (f ||A|| in exact
                # arithmetic), not f * ||A||: the norm of rows of 1e-200 underflows to 0
                svd = _svd(E @ N, self.rcond * float(np.linalg.norm(E)))
                kappa[i] = _condition(svd)
            if mo == 0:  # a task level: its least squares, if the kept rows allow it
                assert svd is not None
                x_ls = _free_least_squares(E, e, N, x, D, svd)
                Cx = S.C[:c0] @ x_ls
                if bool(((la[:c0] <= Cx) & (Cx <= ua[:c0])).all()):
                    x_new, its, how = x_ls, 0, "least squares"
            if x_new is None:
                qp = _level_qp(E, e, C, lo, up, V, x, S.C[:c0], la[:c0], ua[:c0])
                if D is not None:
                    qp = _damped(qp, D, x)
                # a feasible point to rescue from, only where a rescue may be asked for
                start = _feasible_start(x, C, lo, up, qp.F.shape[1]) if self.rescue else None
                res = self._solve_qp(("level", i), qp, i, f"level {i}", start)
                z: FloatArray = res.z  # type: ignore[assignment]
                its, how = res.iterations, res.status
                exact[i] = False
                if self._refines(kappa[i]):
                    z_ref = polish(qp, z, self.tol, self.rcond)
                    if z_ref is not None:
                        z, how, exact[i] = z_ref, "refined", True
                x_new = z[:n]
            while True:
                X = np.empty((n, 2))
                X[:, 0], X[:, 1] = x, x_new
                rho, scale = _level_cost(E, e, C, lo, up, X)
                dx = x_new - x
                cost_new = rho[1] if D is None else float(np.hypot(rho[1], np.linalg.norm(D @ dx)))
                if cost_new <= rho[0] + self.tol * scale:  # NaN fails too
                    break
                # a backend's point worse than the feasible one: its optimum, if polish
                # certifies one from that point (once), else the named error
                z_ref = None if qp is None or exact[i] else polish(qp, z, self.tol, self.rcond)
                if z_ref is None:
                    u = 1.0 / S.factors[i]
                    raise SolverError(
                        f"{self.name}: level {i}: the backend's point costs {cost_new * u:.6g}, "
                        f"more than the feasible point of the level above ({rho[0] * u:.6g})",
                        problem=None if qp is None else qp.as_dict(),
                        result=res,
                    )
                z, x_new, how, exact[i] = z_ref, z_ref[:n], f"{how}, refined", True
            x = x_new
            optimum[i], iters[i], status[i] = rho[1], its, how
            solved += 1
            if c1:
                self._widen(S.C[:c1] @ x, la[:c1], ua[:c1])
            if svd is not None:
                V, N = _lock(svd, N, V)
        final: dict[str, Any] | None = None
        if solved and N.shape[1]:
            x, final = self._least_norm(x, V, S.C, la, ua, L)
            solved += 1
        eq, vi, scales, acts = S.evaluate(x, self.tol)
        rho = np.hypot(eq, vi)
        for i in range(nlev):
            if status[i] == "determined":
                optimum[i] = rho[i]
        bad = np.flatnonzero(~(rho <= optimum + self.tol * scales))  # NaN is bad too
        unit = 1.0 / S.factors  # back to the units of the tasks
        if bad.size:
            i = int(bad[0])
            raise SolverError(
                f"{self.name}: level {i} ends with residual {rho[i] * unit[i]:.6g}, worse than "
                f"its optimum {optimum[i] * unit[i]:.6g}: a lower level degraded it",
                result={"x": x, "optimum": optimum * unit, "status": status},
            )
        info = self._info(rho, eq, vi, optimum, unit, scales, iters, status, final, solved)
        info.update(self._accuracy(kappa, exact))
        return x, info, acts

    def _refines(self, kappa: float | None) -> bool:
        """Whether a backend's answer to a level of condition number ``kappa`` is refined:
        always (``refine=True``), never (False), or (``"auto"``) above
        :data:`REFINE_KAPPA`."""
        if kappa is None or self.refine is False:
            return False
        return self.refine is True or kappa > REFINE_KAPPA

    def _accuracy(self, kappa: list[float | None], exact: list[bool]) -> dict[str, Any]:
        """``conditioning``, ``accuracy`` and ``inaccurate_levels`` of ``Solution.info``
        (see the module docstring)."""
        eps = _EPS
        pairs = list(zip(kappa, exact, strict=True))
        return {
            "conditioning": kappa,
            "accuracy": [None if k is None else (eps if ex else self.tol) * k for k, ex in pairs],
            "inaccurate_levels": [
                i
                for i, (k, ex) in enumerate(pairs)
                if k is not None and not ex and k > REFINE_KAPPA
            ],
        }

    def _info(
        self,
        rho: FloatArray,
        eq: FloatArray,
        vi: FloatArray,
        optimum: FloatArray,
        unit: FloatArray,
        scales: FloatArray,
        iterations: list[Any],
        status: list[str],
        final: Any,
        qp_solves: int,
    ) -> dict[str, Any]:
        """``Solution.info`` of a cascade, per level in the units of the tasks."""
        tol = self.tol
        return {
            "backend": self.backend.name,
            "residuals": (rho * unit).tolist(),
            "task_residuals": (eq * unit).tolist(),
            "violations": (vi * unit).tolist(),
            # the levels whose inequalities the answer violates (least violation: the
            # levels above left no room), so that no caller mistakes it for a feasible one
            "relaxed_levels": [
                k
                for k, (v, sc) in enumerate(zip(vi.tolist(), scales.tolist(), strict=True))
                if v > tol * sc
            ],
            "optimum": (optimum * unit).tolist(),
            "iterations": iterations,
            "status": status,
            "final": final,
            "qp_solves": qp_solves,
        }

    def _compiled_cascade(
        self, S: StackRows | QPRows, L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]] | None:
        """The step by the compiled kernel (:mod:`._hqp_kernel`) when no level needs the
        backend; None otherwise (the Python cascade then computes it)."""
        from contopt.solvers import _hqp_kernel as hk

        n = S.n
        if self._eye is None or self._eye.shape[0] != n:
            self._eye = np.eye(n)
        M = self._eye if L is None else np.ascontiguousarray(L.T)
        st, x, codes, per_level, act = hk.cascade(
            S.W, S.lo, S.up, *S.offsets, S.me, S.factors,
            self.rcond, self.tol, self.margin, self.damping, M,
        )  # fmt: skip
        if st != hk.OK:
            return None
        unit = 1.0 / S.factors  # now: a prepared stack's block changes at the next step

        def info() -> dict[str, Any]:
            # built at the first read of Solution.info (the kernel's arrays are this
            # step's own); _accuracy with every level exact, written out
            optimum, eq, vi, scales, cond = per_level
            ls = hk.LEAST_SQUARES
            codes_ = codes.tolist()  # Python ints: a loop over NumPy scalars costs more
            status = [_STATUS[c] for c in codes_]
            iterations = [0 if c == ls else None for c in codes_]
            out = self._info(
                np.hypot(eq, vi), eq, vi, optimum, unit, scales, iterations, status, None,
                codes_.count(ls),
            )  # fmt: skip
            kappa = [c if c > 0.0 else None for c in cond.tolist()]
            out["conditioning"] = kappa
            out["accuracy"] = [None if k is None else _EPS * k for k in kappa]
            out["inaccurate_levels"] = []
            return out

        return x, info, S.level_activations(act)

    def _widen(self, Cx: FloatArray, la: FloatArray, ua: FloatArray) -> None:
        """Widen the kept bounds ``la, ua`` (in place) to contain ``Cx`` with the margin."""
        t = self.margin * (1.0 + np.abs(Cx))
        np.minimum(la, Cx - t, out=la)
        np.maximum(ua, Cx + t, out=ua)

    def _least_norm(
        self,
        x: FloatArray,
        V: FloatArray,
        Ca: FloatArray,
        la: FloatArray,
        ua: FloatArray,
        L: FloatArray | None,
    ) -> tuple[FloatArray, dict[str, Any]]:
        """The least-norm point under every kept constraint, and the QP's iterations/status."""
        n = x.size
        F = np.eye(n) if L is None else np.ascontiguousarray(L.T)
        qp = make_qp(F, np.zeros(n), V, V @ x, Ca, la, ua)
        res = self._solve_qp(("final",), qp, None, "final least-norm level")
        z: FloatArray = res.z  # type: ignore[assignment]
        norms = np.linalg.norm(F @ np.column_stack([x, z]), axis=0)
        if not norms[1] <= norms[0] + self.tol * max(1.0, norms[0]):
            raise SolverError(
                f"{self.name}: final level: norm {norms[1]:.6g} above that of a feasible point "
                f"({norms[0]:.6g})",
                problem=qp.as_dict(),
                result=res,
            )
        return z, {"iterations": res.iterations, "status": res.status}


_WARM: list[bool] = []


def _warm_up() -> None:
    """Run the compiled cascade once on a tiny stack (compiling it, or loading it from
    Numba's cache: 0.1 s), so that no control step pays for it."""
    if not _WARM:
        from contopt.solvers import _hqp_kernel as hk

        W = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
        lo, up = np.array([0.5, 0.2, -1.0]), np.array([0.5, 0.2, 1.0])
        hk.cascade(
            W, lo, up, np.array([0, 1, 2, 2]), np.array([0, 0, 0, 1]), 2, np.ones(3),
            1e-10, 1e-9, 1e-10, 0.0, np.eye(2),
        )  # fmt: skip
        _WARM.append(True)


#: The kernel's level codes (:mod:`._hqp_kernel`) as the Python cascade names them.
_STATUS = ("empty", "determined", "satisfied", "least squares")


class _SVD(NamedTuple):
    """Full SVD of a level's free rows ``E N`` and their rank at the lock tolerance."""

    u: FloatArray
    s: FloatArray
    vt: FloatArray
    k: int


def _condition(svd: _SVD) -> float | None:
    """Condition number of a level's free rows at the lock's rank (None: no rank)."""
    return float(svd.s[0] / svd.s[svd.k - 1]) if svd.k else None


def _svd(M: FloatArray, tol: float) -> _SVD:
    u, s, vt, info = dgesdd(M, compute_uv=1, full_matrices=1)
    if info != 0:
        raise SolverError(f"SVD of the locked rows failed (LAPACK info {info})")
    return _SVD(u, s, vt, int((s > tol).sum()))


def _free_least_squares(
    E: FloatArray,
    e: FloatArray,
    N: FloatArray,
    x: FloatArray,
    D: FloatArray | None,
    svd: _SVD,
) -> FloatArray:
    """The level's minimiser over ``x + N z`` (the freedom the levels above leave), with
    the least-norm increment: ``z = (E N)^+ (e - E x)`` at the rank ``svd.k`` of the lock,
    or the damped least squares of ``[E N; D N] z = [e - E x; 0]``.

    When the kept inequality rows of the levels above hold there, this is the level's QP
    optimum (a convex QP whose unconstrained minimiser is feasible), computed exactly:
    an iterative or proximal backend meets the residual only to its tolerance, which
    leaves the answer undetermined by tolerance / sigma in the directions of small
    singular values sigma (40-65 % off the optimum at sigma = 1e-7), and DAQP's proximal
    iterations stopped at their limit at sigma = 1e-6."""
    b = e - E @ x
    if D is None:
        k = svd.k
        z = svd.vt[:k].T @ ((svd.u[:, :k].T @ b) / svd.s[:k])
    else:
        DN = D @ N
        A = np.vstack([E @ N, DN])
        z = np.linalg.lstsq(A, np.concatenate([b, np.zeros(DN.shape[0])]))[0]
    out: FloatArray = x + N @ z
    return out


def _level_cost(
    E: FloatArray, e: FloatArray, C: FloatArray, lo: FloatArray, up: FloatArray, X: FloatArray
) -> tuple[FloatArray, float]:
    """Costs of one level at the columns of ``X`` (n, k), and their tolerance scale."""
    sq = np.zeros(X.shape[1])
    big = 0.0
    if E.shape[0]:
        RE = E @ X
        RE -= e[:, None]
        sq += (RE * RE).sum(axis=0)
        big = float(np.abs(RE).max())
    if C.shape[0]:
        RC = C @ X
        d = np.maximum(lo[:, None] - RC, RC - up[:, None])
        np.maximum(d, 0.0, out=d)
        sq += (d * d).sum(axis=0)
        big = max(big, float(np.abs(RC).max()))
    return np.sqrt(sq), float(np.sqrt(E.shape[0] + C.shape[0])) * (1.0 + big)


def _level_qp(
    E: FloatArray,
    e: FloatArray,
    C: FloatArray,
    lo: FloatArray,
    up: FloatArray,
    V: FloatArray,
    x: FloatArray,
    Ca: FloatArray,
    la: FloatArray,
    ua: FloatArray,
) -> LevelQP:
    """The QP of one level over ``z = (x, s)``, constraints stacked as ``[V; G]``.

    ``G`` holds ``C x + s >= lo`` for the finite ``lo``, ``C x - s <= up`` for the finite
    ``up`` (no vacuous row: PIQP warns on stdout about them), then the rows kept from
    the levels above.
    """
    n = x.size
    me, mo, ma, r = E.shape[0], C.shape[0], Ca.shape[0], V.shape[0]
    beq = V @ x
    if mo == 0:  # no slack: z = x
        return LevelQP(
            E, e, np.vstack([V, Ca]), np.concatenate([beq, la]), np.concatenate([beq, ua]), r
        )
    il = np.flatnonzero(np.isfinite(lo))
    iu = np.flatnonzero(np.isfinite(up))
    nl, nu = il.size, iu.size
    nz = n + mo
    F = np.zeros((me + mo, nz))
    F[:me, :n] = E
    k = np.arange(mo)
    F[me + k, n + k] = 1.0
    f = np.zeros(me + mo)
    f[:me] = e
    K = np.zeros((r + nl + nu + ma, nz))
    K[:r, :n] = V
    g0 = r + nl + nu
    K[r : r + nl, :n] = C[il]
    K[r + np.arange(nl), n + il] = 1.0
    K[r + nl : g0, :n] = C[iu]
    K[r + nl + np.arange(nu), n + iu] = -1.0
    K[g0:, :n] = Ca
    kl = np.concatenate([beq, lo[il], np.full(nu, -np.inf), la])
    ku = np.concatenate([beq, np.full(nl, np.inf), up[iu], ua])
    return LevelQP(F, f, K, kl, ku, r)


def _feasible_start(
    x: FloatArray, C: FloatArray, lo: FloatArray, up: FloatArray, nz: int
) -> FloatArray:
    """A feasible point of a level's QP (:func:`_level_qp`): the point of the level above
    (it meets the rows kept from the levels above, by construction) with the slacks that
    make the level's own inequality rows hold, ``max(0, lo - C x, C x - up)``."""
    if nz == x.size:
        return x
    Cx = C @ x
    with np.errstate(invalid="ignore"):  # infinite bounds
        s = np.maximum(0.0, np.fmax(lo - Cx, Cx - up))
    return np.concatenate([x, s])


def _damped(qp: LevelQP, D: FloatArray, x: FloatArray) -> LevelQP:
    """``qp`` with the damping rows ``D (x' - x)`` added to its least squares (``D`` acts
    on the first ``n`` variables, the joints; the slacks are not damped)."""
    n, nz = D.shape[1], qp.F.shape[1]
    Dz = np.zeros((n, nz))
    Dz[:, :n] = D
    return qp._replace(F=np.vstack([qp.F, Dz]), f=np.concatenate([qp.f, D @ x]))


def _lock(svd: _SVD, N: FloatArray, V: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Add the row space of ``E N`` (its SVD; in the coordinates of ``N``) to ``V``."""
    k, vt = svd.k, svd.vt
    if k == 0:
        return V, N
    return np.vstack([V, vt[:k] @ N.T]), N @ vt[k:].T
