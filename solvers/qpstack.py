r"""What the QP stack solvers (``hqp-*``, ``wqp-*``) share: the rows of a stack, their
costs, the active rows, and one guarded call into a backend.

Level :math:`k` gives equality rows :math:`E_k = \mathrm{diag}(w)A_k`,
:math:`e_k = \mathrm{diag}(w)b_k` (``w`` the task activations, all ones when ``None``)
and inequality rows :math:`lo_k \le C_kx \le up_k`; rows of ``C`` with both bounds
infinite are dropped. The cost of a level at :math:`x` is

.. math::

    \rho_k(x)^2 = \|E_kx - e_k\|^2 + \|\max(0,\ lo_k - C_kx,\ C_kx - up_k)\|^2.

All rows of a step are stacked once, :math:`W = [E_0; \dots; E_K; C_0; \dots; C_K]`,
so that every level's cost comes from one product :math:`Wx` (at these sizes each numpy
call costs microseconds; fewer calls is what makes a step fast).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from contopt._validate import FloatArray, as_flag, as_positive
from contopt.compile import CompiledLevel
from contopt.exceptions import ContoptError, InputError, SolverError
from contopt.interface import StackSolver, inertia_factor
from contopt.inverse import DEFAULT, unit_exponent
from contopt.prepared import PreparedStack
from contopt.solution import Solution
from contopt.solvers.backends import get as backend_spec
from contopt.solvers.backends import make_backend
from contopt.solvers.backends.base import Backend
from contopt.solvers.qp import (
    LevelQP,
    QPResult,
    diagnose,
    kkt_error,
    make_qp,
    polish,
    primal_error,
)
from contopt.stack import Level

#: A step's ``Solution.info``, or the function that builds it at its first read.
Info = dict[str, Any] | Callable[[], dict[str, Any]]


def level_rows(
    lv: CompiledLevel,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray | None]:
    """``(E, e, C, lo, up, keep)`` of one level: the activated equality rows and the
    inequality rows with a finite bound (``keep``: their mask, None when all are)."""
    E, e = (lv.A, lv.b) if lv.w is None else (lv.w[:, None] * lv.A, lv.w * lv.b)
    C, lo, up, keep = lv.C, lv.lo, lv.up, None
    if C.shape[0]:
        fin = np.isfinite(lo) | np.isfinite(up)
        if not fin.all():
            keep, C, lo, up = fin, C[fin], lo[fin], up[fin]
    return E, e, C, lo, up, keep


class LevelViews:
    """What the cascade reads of a block of rows level by level (:class:`StackRows` and
    :class:`~contopt.solvers.qprows.QPRows`: ``W``, ``E``, ``lo``, ``up``, ``me``,
    ``e_off``, ``c_off``)."""

    __slots__ = ()
    W: FloatArray
    E: FloatArray
    lo: FloatArray
    up: FloatArray
    me: int
    e_off: Any
    c_off: Any

    def level(self, k: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(E_k, e_k, C_k, lo_k, up_k)`` (views)."""
        e0, e1 = int(self.e_off[k]), int(self.e_off[k + 1])
        c0, c1 = self.me + int(self.c_off[k]), self.me + int(self.c_off[k + 1])
        return self.E[e0:e1], self.lo[e0:e1], self.W[c0:c1], self.lo[c0:c1], self.up[c0:c1]


class StackRows(LevelViews):
    """The QP rows of every level of a stack, stacked.

    Attributes
    ----------
    W : ndarray (me + mc, n)
        ``[E_0; ...; E_K; C_0; ...; C_K]``; ``E`` and ``C`` are views of its two blocks.
    lo, up : ndarray (me + mc,)
        Bounds of the rows of ``W``: ``e`` for equality rows, ``lo``/``up`` for the others.
    e_off, c_off : list of int
        Offsets of each level's rows in ``E`` and in ``C``.
    keep : list
        For each level, the mask of the rows of ``CompiledLevel.C`` kept (None: all).
    """

    __slots__ = (
        "n",
        "W",
        "E",
        "C",
        "lo",
        "up",
        "e_off",
        "c_off",
        "keep",
        "me",
        "levels",
        "factors",
        "compiled",
    )

    def __init__(
        self, levels: list[CompiledLevel], normalise: bool = False, compiled: bool = False
    ) -> None:
        """``normalise``: scale each level's rows (equality and inequality rows, bounds
        and targets alike) by one factor that gives them a unit root-mean-square norm,
        ``factors[k]`` (1 for a level without rows). One positive factor per level
        leaves that level's optimum set unchanged, and the backends, whose tolerances are
        absolute, then see the same problem whatever the units of the tasks (a task
        Jacobian of 1e-5 would otherwise be solved by the starting point). ``compiled``:
        :meth:`evaluate` by the compiled kernel (:func:`._hqp_kernel.evaluate`, the same
        sums in one call)."""
        self.levels = levels
        self.compiled = compiled
        self.n = n = levels[0].J.shape[1]
        self.factors = np.ones(len(levels))
        Es: list[FloatArray] = []
        es: list[FloatArray] = []
        Cs: list[FloatArray] = []
        los: list[FloatArray] = []
        ups: list[FloatArray] = []
        self.keep: list[np.ndarray | None] = []
        e_off, c_off = [0], [0]
        for k, lv in enumerate(levels):
            E, e, C, lo, up, keep = level_rows(lv)
            if normalise:
                f = _rms_factor(E, C)
                if f != 1.0:
                    self.factors[k] = f
                    E, e, C, lo, up = f * E, f * e, f * C, f * lo, f * up
            Es.append(E)
            es.append(e)
            Cs.append(C)
            los.append(lo)
            ups.append(up)
            self.keep.append(keep)
            e_off.append(e_off[-1] + lv.A.shape[0])
            c_off.append(c_off[-1] + C.shape[0])
        self.me = me = e_off[-1]
        self.W = np.vstack(Es + Cs) if me + c_off[-1] else np.zeros((0, n))
        self.E, self.C = self.W[:me], self.W[me:]
        self.lo = np.concatenate(es + los)
        self.up = np.concatenate(es + ups)
        self.e_off, self.c_off = e_off, c_off

    @property
    def _labels(self) -> tuple[np.ndarray, np.ndarray]:
        """The level of each row of ``E`` and of ``C``."""
        e, c = self.offsets
        lev = np.arange(len(self.levels))
        return np.repeat(lev, np.diff(e)), np.repeat(lev, np.diff(c))

    @property
    def offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """``(e_off, c_off)`` as integer arrays (what the kernels take)."""
        return np.asarray(self.e_off), np.asarray(self.c_off)

    def evaluate(
        self, x: FloatArray, tol: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, list[FloatArray | None]]:
        """Per level at ``x``: ``(||E x - e||, ||violation||, scale, activations)``.

        ``scale`` is what a tolerance on a level's cost is relative to,
        ``sqrt(rows) * (1 + |W x|_inf)``; the activations are 1.0 for each row of
        ``CompiledLevel.C`` at (or beyond) a bound within ``tol``, else 0.0 (None for a
        level without inequality rows).
        """
        if self.compiled:
            from contopt.solvers import _hqp_kernel

            eq, vi, scale, act = _hqp_kernel.evaluate(
                self.W, self.lo, self.up, *self.offsets, self.me, x, tol
            )
            return eq, vi, scale, self.level_activations(act)
        R = self.W @ x
        lo, up = self.lo, self.up
        gap = np.minimum(R - lo, up - R)  # < 0: violated, ~0: at a bound
        # each level's sum of squares on its own (bincount: one pass, no cancellation;
        # differences of one cumulative sum lost a violation of 1e-9 below a task
        # residual of 10, and reported 0)
        sq = np.square(np.minimum(gap, 0.0))
        nlev = len(self.levels)
        eq = np.sqrt(np.bincount(self._labels[0], sq[: self.me], nlev))
        vi = np.sqrt(np.bincount(self._labels[1], sq[self.me :], nlev))
        e_idx, c_idx = np.asarray(self.e_off), np.asarray(self.c_off)
        absR = np.abs(R)
        scale = np.sqrt(np.diff(e_idx) + np.diff(c_idx)) * (1.0 + float(absR.max(initial=0.0)))
        m = self.me
        act = (gap[m:] <= tol * (1.0 + absR[m:])).astype(float)
        return eq, vi, scale, self.level_activations(act)

    def level_activations(self, act: FloatArray) -> list[FloatArray | None]:
        """The indicators ``act`` of the rows of ``C`` split by level, each over the rows
        of its ``CompiledLevel.C`` (0 for a row dropped, None for a level without
        inequality rows)."""
        acts: list[FloatArray | None] = [None] * len(self.levels)
        if self.C.shape[0]:
            for k, lv in enumerate(self.levels):
                if lv.C.shape[0] == 0:
                    continue
                a = act[self.c_off[k] : self.c_off[k + 1]]
                keep = self.keep[k]
                if keep is not None:
                    a, full = np.zeros(lv.C.shape[0]), a
                    a[keep] = full
                acts[k] = a
        return acts


class QPStackSolver(StackSolver):
    """Base of the QP stack solvers: a backend object kept between steps, a tolerance.

    Parameters
    ----------
    tolerance : float, optional
        Relative tolerance of contopt's checks; default the backend's declared ``tolerance``.
    check_kkt : bool
        Also check each QP's KKT conditions (:func:`~.qp.kkt_error`, an NNLS per QP):
        off by default for speed, on in the tests.
    rescue : bool
        Rescue a backend call that fails (after its cold retry) when its optimum can be
        certified (:meth:`_rescue`) instead of raising. Off by default: a backend that
        fails at one step of a run usually fails at the next ones too, each time after its
        whole iteration limit, so a rescued run can take minutes (hqp-proxqp on exp2
        undamped at torque level: 254 s for 7000 steps, where the unrescued run stopped
        at t = 1.6 s); with it, such runs complete with certified answers (the quick
        report's two failed runs among them).
    defaults_fallback : bool
        After the backend fails twice with contopt's settings, solve the QP once more
        with the backend's own defaults through ``qpsolvers`` (what its users would
        write) and keep that answer when it passes the same checks. On by default: a
        failure that the backend's own settings avoid is not the backend's.
    **settings
        Passed to the backend (e.g. ``eps_abs`` for ProxQP or OSQP).
    """

    backend_name: ClassVar[str] = ""

    def __init__(
        self,
        tolerance: float | None = None,
        check_kkt: bool = False,
        rescue: bool = False,
        defaults_fallback: bool = True,
        **settings: Any,
    ) -> None:
        check_settings(settings, f"{self.backend_name} backend")
        try:
            self.backend: Backend = make_backend(self.backend_name, **settings)
        except InputError as exc:  # an unknown name: say what the solver itself takes too
            raise InputError(
                f"options of solver {self.name!r}",
                f"its own ({self._own_options()}) or {exc.expected}",
                exc.got,
            ) from exc
        if settings:
            self._try_settings(settings)
        default = backend_spec(self.backend_name).tolerance
        self.tol = default if tolerance is None else as_positive(tolerance, "tolerance")
        self.check_kkt = as_flag(check_kkt, "check_kkt")
        self.rescue = as_flag(rescue, "rescue")
        self.defaults_fallback = as_flag(defaults_fallback, "defaults_fallback")

    def _own_options(self) -> str:
        """The names of the options of the solver itself (not its backend's)."""
        own = [
            p
            for c in type(self).__mro__
            if "__init__" in vars(c) and c is not object
            for p in inspect.signature(vars(c)["__init__"]).parameters
            if p not in ("self", "settings")
        ]
        return ", ".join(dict.fromkeys(own))

    def _try_settings(self, settings: dict[str, Any]) -> None:
        """Solve one 1-variable QP with the backend's settings now, so that a setting the
        backend refuses is an :class:`InputError` when the solver is built, not a
        :class:`SolverError` at the first step that calls the backend (most backends
        check their settings' names only then, and a stack whose levels are all solved
        without them would never tell). It costs about a millisecond (cvxpy: ten) when
        settings are given, once per solver built; ``contopt.solve_velocity(...,
        **options)`` builds one per call, a loop should build its solver once."""
        # min (z - 2)^2 on [-1, 1]: the bound active at the optimum (a QP with nothing
        # to polish makes OSQP print "Polishing not needed" with polish=True)
        one, none = np.ones((1, 1)), np.zeros((0, 1))
        qp = make_qp(one, np.array([2.0]), none, np.zeros(0), one, -one[0], one[0])
        try:
            self.backend.solve(("settings",), qp, False)
        except Exception as exc:
            raise InputError(
                f"options of solver {self.name!r}",
                f"its own ({self._own_options()}) or settings that the "
                f"{self.backend.name} backend accepts",
                f"{settings}: {type(exc).__name__}: {exc}",
            ) from exc

    def _solve(
        self, levels: list[CompiledLevel], L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]]:
        """The answer (dq, or qdd when ``L`` is given), its info and the activations."""
        raise NotImplementedError

    #: Whether the law's compiled path (and so its prepared fast path) is on.
    compiled: bool = False
    #: The compiled checks (:mod:`._qp_checks`) on the compiled path
    #: (:meth:`_compiled_checks`), else None: the check of a backend's answer
    #: (:func:`.qp.primal_error`) and the extent of a QP's numbers (wqp's ``_in_range``).
    _primal_kernel: Callable[..., float] | None = None
    _extent: Callable[..., tuple[float, float, float]] | None = None

    def _compiled_checks(self) -> None:
        """Take the compiled checks (called by a law whose compiled path is on)."""
        from contopt.solvers import _qp_checks

        _qp_checks.warm_up()
        self._primal_kernel = _qp_checks.primal_error
        self._extent = _qp_checks.extent

    def _prepared_solve(
        self, prepared: PreparedStack, level: Level, L: FloatArray | None
    ) -> tuple[FloatArray, Info, list[FloatArray | None]] | None:
        """:meth:`_solve` on a prepared stack's kept block of rows
        (:class:`~contopt.solvers.qprows.QPRows`), or None (the general path)."""
        return None

    def _solution(
        self,
        answer: tuple[FloatArray, Info, list[FloatArray | None]],
        L: FloatArray | None,
        bias: FloatArray | None = None,
    ) -> Solution:
        """The Solution of ``(x, info, activations)``: ``dq = x`` at velocity level
        (``L`` and ``bias`` None), else ``qdd = x`` and ``tau = L L^T qdd + bias``.
        ``info`` may be the function that builds it (:meth:`Solution.defer_info`)."""
        x, info, act = answer
        if L is None or bias is None:
            sol = Solution(solver=self.name, level="velocity", dq=x, activations=act)
        else:
            sol = Solution(
                solver=self.name, level="torque", tau=L @ (L.T @ x) + bias, qdd=x, activations=act
            )
        if callable(info):
            sol.defer_info(info)
        else:
            sol.info = info
        return sol

    def velocity(self, levels: list[CompiledLevel]) -> Solution:
        return self._solution(self._solve(levels, None), None)

    def torque(self, levels: list[CompiledLevel], L: FloatArray, bias: FloatArray) -> Solution:
        return self._solution(self._solve(levels, L), L, bias)

    def prepared_velocity(self, prepared: PreparedStack) -> Solution | None:
        fast = self._prepared_solve(prepared, "velocity", None)
        return None if fast is None else self._solution(fast, None)

    def prepared_torque(
        self, prepared: PreparedStack, A: FloatArray, b: FloatArray
    ) -> Solution | None:
        if not self.compiled:  # no fast path: the inertia is factored by the general one
            return None
        L = inertia_factor(A)
        fast = self._prepared_solve(prepared, "torque", L)
        return None if fast is None else self._solution(fast, L, b)

    def _solve_qp(
        self,
        slot: Any,
        qp: LevelQP,
        level: int | None,
        what: str,
        start: FloatArray | None = None,
    ) -> QPResult:
        """Solve one QP and check its answer; raise a contopt error on any failure.

        A failed attempt is retried once with the backend's robust settings
        (``retry=True``; every attempt starts cold, see :class:`~.backends.base.Backend`):
        OSQP stops "inaccurate" at its iteration limit on degenerate levels; quadprog calls
        some feasible sets "inconsistent". A second failure is rescued when asked
        (:meth:`_rescue`), else tried once more with the backend's own defaults, through
        ``qpsolvers`` as its users would call it (:attr:`defaults_fallback`; the answer
        passes the same checks and is a KKT point to the tolerance): DAQP at
        ``primal_tol`` 1e-9 calls the least-norm level of an undamped exp2 step
        infeasible (exit flag -1, 6 iterations) that its default 1e-6 solves to a
        residual of 4e-17, so a failure that the backend's own settings would not have
        stays out of the comparison (issue 27: no failure of contopt's making).
        ``start``: a feasible point of the QP for the rescue to polish from as well.
        """
        res, reason = self._attempt(slot, qp, what, False)
        if reason is not None:
            res, reason = self._attempt(slot, qp, what, True)
        if reason is not None:
            rescued = self._rescue(qp, res, start) if self.rescue else None
            if rescued is not None:
                return rescued
            alt = self._with_defaults(qp) if self.defaults_fallback else None
            if alt is not None:
                return alt
            raise diagnose(f"{self.name}: {what}", level, qp, res, reason)
        return res

    def _with_defaults(self, qp: LevelQP) -> QPResult | None:
        """``qp`` solved with the backend's own defaults through qpsolvers, when the
        answer passes contopt's checks (:meth:`_check`) *and* is a KKT point of the QP to
        the tolerance (:func:`.qp.kkt_error`, whatever ``check_kkt``: a backend's
        defaults may stop at feasible points that are not the optimum, OSQP's and
        ProxQP's looser tolerances); None otherwise. Its status says it came from the
        backend's defaults."""
        from contopt.solvers.replay import solve_with_defaults

        x, found, status = solve_with_defaults(qp, self.backend.name)
        if x is None or not found:
            return None
        z = np.asarray(x, dtype=float)
        res = QPResult(z, True, False, 0, f"{status} (backend's defaults)", None)
        if self._check(qp, res) is not None or not kkt_error(qp, z, self.tol) <= self.tol:
            return None
        return res

    def _rescue(
        self, qp: LevelQP, res: QPResult, start: FloatArray | None = None
    ) -> QPResult | None:
        """The QP's optimum from the point a failed backend call left (an iteration limit,
        a status the checks refused): the point itself when it is feasible and a KKT point
        (:func:`.qp.kkt_error`), else the exact least squares on its active set when
        :func:`.qp.polish` certifies it; either is the convex QP's optimum whatever the
        backend's status said; failing that, the same from ``start``. None: the failure
        stands."""
        rcond = getattr(self, "rcond", DEFAULT.rcond)
        z = res.z
        if z is not None and np.isfinite(z).all():
            if primal_error(qp, z) <= self.tol and kkt_error(qp, z, self.tol) <= self.tol:
                # the point itself is a KKT point (DAQP's iteration limit, cycling at the
                # optimum): certified as it is
                return res._replace(ok=True, status=f"{res.status}, certified")
            z1 = polish(qp, z, self.tol, rcond)
            if z1 is not None:
                return res._replace(z=z1, ok=True, status=f"{res.status}, refined")
        if start is not None:
            z1 = polish(qp, start, self.tol, rcond)
            if z1 is not None:
                return res._replace(z=z1, ok=True, status=f"{res.status}, refined")
        return None

    def _attempt(
        self, slot: Any, qp: LevelQP, what: str, retry: bool
    ) -> tuple[QPResult, str | None]:
        """One backend call: its result and why it fails contopt's checks (None: passes)."""
        try:
            res = self.backend.solve(slot, qp, retry)
        except ContoptError:
            raise
        except Exception as exc:
            raise SolverError(
                f"{self.name}: {what}: backend {self.backend.name!r} raised "
                f"{type(exc).__name__}: {exc}",
                problem=qp.as_dict(),
                result=exc,
            ) from exc
        return res, self._check(qp, res)

    def _check(self, qp: LevelQP, res: QPResult) -> str | None:
        """Why a backend's result fails contopt's checks (None: it passes)."""
        z = res.z
        finite = z is not None and bool(np.isfinite(z).all())
        if not res.ok or not finite:
            return f"backend status {res.status!r}" + (
                "" if finite or z is None else " with a non-finite point"
            )
        pk = self._primal_kernel
        err = primal_error(qp, z) if pk is None else pk(qp.K, qp.kl, qp.ku, z)  # type: ignore[arg-type]
        if not err <= self.tol:  # NaN fails too
            return (
                f"constraint residual {err:.3g} above the tolerance {self.tol:g} "
                f"although the backend reported {res.status!r}"
            )
        if self.check_kkt:
            err = kkt_error(qp, z, self.tol)  # type: ignore[arg-type]
            if not err <= self.tol:
                return (
                    f"stationarity error {err:.3g} above the tolerance {self.tol:g}: not an "
                    f"optimum although the backend reported {res.status!r}"
                )
        return None


def check_settings(settings: dict[str, Any], what: str) -> dict[str, Any]:
    """Refuse backend settings whose value is a non-finite number (a NaN tolerance
    turns a backend's stopping test off: some then return their starting point)."""
    for key, v in settings.items():
        if isinstance(v, float | np.floating) and not np.isfinite(v):
            raise InputError(f"{what} setting {key!r}", "a finite number", repr(v))
    return settings


def _rms_factor(E: FloatArray, C: FloatArray) -> float:
    """The factor that gives the rows of ``[E; C]`` a unit root-mean-square norm (1 for
    no rows or zero rows).

    The sum of squares is taken on the rows scaled by a power of two (exact) that brings
    their largest entry into [0.5, 1): entries of 1e-200 (or 1e40) have squares that
    underflow (overflow), and the level would be left unnormalised."""
    rows = E.shape[0] + C.shape[0]
    if rows == 0:
        return 1.0
    sq = float(np.vdot(E, E)) + float(np.vdot(C, C))  # two reductions, no copy
    if _LOW2 <= sq <= _HIGH2:  # the common case: no square under- or overflows
        # the value below: scaling by 2^k is exact, and sqrt(4^-k x) is 2^-k sqrt(x)
        return float(np.sqrt(rows / sq))
    top = max(float(np.abs(E).max()) if E.size else 0.0, float(np.abs(C).max()) if C.size else 0.0)
    if top == 0.0 or not np.isfinite(top):
        return 1.0
    k = unit_exponent(top)
    Es, Cs = np.ldexp(E, k), np.ldexp(C, k)
    sq = float(np.vdot(Es, Es)) + float(np.vdot(Cs, Cs))
    return float(np.ldexp(np.sqrt(rows / sq), k))


# squared norms inside which no square of an entry can have under- or overflowed
_LOW2, _HIGH2 = 2.0**-128, 2.0**128
