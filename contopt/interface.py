r"""The controller interface: a law for a prioritised stack, called once per control step.

:class:`StackSolver` is what every solver implements and what a user holds in a control
loop (built once with :func:`contopt.make_solver`, called every step): its public
entry points :meth:`~StackSolver.solve_velocity` and :meth:`~StackSolver.solve_torque`
check and compile the stack (:func:`contopt.compile.compile_stack`), factor the inertia
at torque level (:func:`inertia_factor`, :math:`A = LL^\top`), call the law, time it and
refuse a non-finite command. A law implements :meth:`~StackSolver.velocity` and
:meth:`~StackSolver.torque` on compiled levels.
"""

from __future__ import annotations

import inspect
import re
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dpocon, dpotrf

from contopt._signature import checked
from contopt._validate import FloatArray, as_matrix, as_vector
from contopt.compile import CompiledLevel, compile_stack
from contopt.exceptions import InfeasibleProblem, InputError, SolverError
from contopt.prepared import PreparedStack
from contopt.solution import Solution
from contopt.stack import (
    TORQUE_REFUSAL,
    Inequality,
    StackEntry,
    VelocityLimit,
    top_velocity_limits,
)


class StackSolver:
    """A control law for a prioritised stack.

    Subclasses implement :meth:`velocity` (and :meth:`torque` when ``supports_torque``):
    they receive compiled levels and return a :class:`~contopt.solution.Solution`.
    An instance keeps what speeds a loop up (the kept prepared stack of
    :meth:`_shadow_of`, compiled kernels), never what changes an answer: every QP starts
    cold, and the answer to a stack is the answer a fresh instance gives. Create it once
    and call it every control step.
    """

    name: ClassVar[str] = ""
    family: ClassVar[str] = ""
    supports_torque: ClassVar[bool] = True
    #: Whether the law honours a :class:`~contopt.stack.VelocityLimit` by scaling its
    #: command (the projection laws); the QP laws hold it as a constraint.
    scales_velocity: ClassVar[bool] = False

    def __new__(cls, *args: Any, **options: Any) -> StackSolver:
        """Check the options against the constructor's signature before building.

        An unknown or missing option raises :class:`~contopt.exceptions.InputError`
        naming the solver and the options it takes (Python's own ``TypeError`` would
        leave the registry's callers, :func:`~contopt.solvers.make_solver`, with a
        foreign exception).
        """
        try:
            inspect.signature(cls.__init__).bind(None, *args, **options)
        except TypeError as exc:
            params = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
            raise InputError(
                f"options of solver {cls.name or cls.__name__!r}",
                f"some of ({', '.join(params)})",
                str(exc).removeprefix("got "),
            ) from exc
        return super().__new__(cls)

    def velocity(self, levels: list[CompiledLevel]) -> Solution:
        raise NotImplementedError

    def torque(self, levels: list[CompiledLevel], L: FloatArray, bias: FloatArray) -> Solution:
        """``L`` is the lower Cholesky factor of the inertia ``A = L L^T``."""
        raise SolverError(f"solver {self.name!r} has no torque-level variant")

    # public entry points ---------------------------------------------------------
    def prepared_velocity(self, prepared: PreparedStack) -> Solution | None:
        """A law's fast path on a prepared stack, or None (the default: none, the stack
        is compiled as any other). A law that has one returns the same answer as
        :meth:`velocity` on the compiled levels."""
        return None

    def prepared_torque(
        self, prepared: PreparedStack, A: FloatArray, b: FloatArray
    ) -> Solution | None:
        """:meth:`prepared_velocity` at torque level (``A``, ``b`` checked)."""
        return None

    _shadow: PreparedStack | None = None

    def _shadow_of(self, tasks: list[StackEntry]) -> PreparedStack | None:
        """The solver's kept prepared stack holding ``tasks``, or None (not a list: then
        the stack is compiled as given and refused with a named error).

        A control loop that builds its entries anew at every step would otherwise pay
        the whole stack's checks and compilation at every step; here the structure is
        checked once and each step's entries are adopted into the kept stack
        (:meth:`PreparedStack.adopt`: their structure compared, their numbers checked
        by one sum per array), which every law then solves as it solves a prepared
        stack (its fast path where it has one: ``continuous``, ``pinv``, ``hqp-*``).
        A new structure is prepared again (every check, with the named errors of
        :func:`~contopt.compile.compile_stack`). Every list goes this one way, adopted
        or prepared anew, so that a solver's answer to a stack does not depend on the
        stacks it solved before: a step compiled as given after a change of structure
        (the earlier rule, to halve the cost of a structure changing at every step)
        took the general path, whose round-off differs from the fast path's (1e-12
        relative for ``continuous``), and a fresh solver took the fast one."""
        if not isinstance(tasks, list | tuple):
            return None
        shadow = self._shadow
        if shadow is not None and shadow.adopt(tasks):
            return shadow
        self._shadow = shadow = PreparedStack(tasks)  # every check, named errors
        return shadow

    #: Whether a :class:`~contopt.stack.VelocityLimit` sharing the top level with other
    #: entries is solved as a level of its own above them (``hqp-*``: a level's
    #: inequalities are soft against its own tasks, see :func:`_split_velocity_limits`).
    splits_velocity_limits: ClassVar[bool] = False

    @checked
    def solve_velocity(self, tasks: list[StackEntry] | PreparedStack) -> Solution:
        t0 = time.perf_counter()
        if self.splits_velocity_limits:
            split = _split_velocity_limits(tasks)
            if split is not None:
                try:
                    sol = self.solve_velocity(split[0])
                except InputError:
                    # named in the caller's stack, whose indices the split shifted
                    if not isinstance(tasks, PreparedStack):
                        compile_stack(tasks, "velocity")
                    raise
                except SolverError as exc:
                    _shift_levels(exc)
                    raise
                _merge_top_levels(sol, split[1])
                sol.time_s = time.perf_counter() - t0
                return sol
        if not isinstance(tasks, PreparedStack):
            shadow = self._shadow_of(tasks)
            if shadow is not None:
                tasks = shadow
        levels: list[CompiledLevel] | None = None
        if isinstance(tasks, PreparedStack):
            limits = tasks.velocity_limits
            fast = self.prepared_velocity(tasks)
            if fast is None:
                levels = tasks.levels("velocity")
                fast = self._velocity_of(levels)
            sol = fast
        else:
            levels = compile_stack(tasks, "velocity")
            sol = self._velocity_of(levels)
            limits = top_velocity_limits(tasks)
        if limits and self.scales_velocity:
            prepared = tasks if isinstance(tasks, PreparedStack) else None
            self._saturate(sol, limits, levels, prepared)
        sol.time_s = time.perf_counter() - t0
        _check_finite(sol, self.name)
        return sol

    def _saturate(
        self,
        sol: Solution,
        limits: list[VelocityLimit],
        levels: list[CompiledLevel] | None,
        prepared: PreparedStack | None,
    ) -> None:
        r"""Saturate a projection law's command in priority order (see
        :class:`~contopt.stack.VelocityLimit`).

        The law is linear in the levels' references (activations and projectors depend
        on the state, not on them), so its command is the sum of one contribution per
        level, :math:`\dot q = \sum_i c_i`, :math:`c_i` the command with every
        reference but level :math:`i`'s set to 0. From the top down, each level gets the
        largest :math:`s_i \in [0, 1]` for which :math:`\sum_{j \le i} s_j c_j` keeps
        within the limits: the level realises :math:`s_i` of its own motion and the
        levels below give way first (Flacco, De Luca and Khatib's task scaling, 2012).
        The factors go to ``info["velocity_scales"]`` (one per level, 1 for a level
        with no motion of its own) and ``info["velocity_scale"]`` (that of the
        highest level with a motion). A command within the limits is left as it is:
        the contributions are computed only when it is not (one solve per level with a
        non-zero reference).
        """
        dq = sol.dq
        assert dq is not None
        if min(lim.scale(dq) for lim in limits) >= 1.0:
            count = len(levels) if levels is not None else len(prepared or [])
            sol.info["velocity_scales"] = [1.0] * count
            sol.info["velocity_scale"] = 1.0
            return
        if levels is None:
            assert prepared is not None
            levels = prepared.levels("velocity")
        total = np.zeros_like(dq)
        scales: list[float] = []
        first: float | None = None
        for i, lv in enumerate(levels):
            if not (lv.ref.any() or lv.b.any()):
                scales.append(1.0)
                continue
            alone = [lv if j == i else _without_reference(o) for j, o in enumerate(levels)]
            c = self._velocity_of(alone).dq
            assert c is not None
            if not c.any():  # no motion of its own (an inequality out of its band)
                scales.append(1.0)
                continue
            s = min(lim.step_scale(total, c) for lim in limits)
            total = total + s * c
            scales.append(s)
            if first is None:
                first = s
        sol.dq = total
        sol.info["velocity_scales"] = scales
        sol.info["velocity_scale"] = 1.0 if first is None else first

    def _velocity_of(self, levels: list[CompiledLevel]) -> Solution:
        with _linalg_failures(self.name, levels):
            return self.velocity(levels)

    @checked
    def solve_torque(
        self,
        tasks: list[StackEntry] | PreparedStack,
        inertia: ArrayLike,
        *,
        bias: ArrayLike | None = None,
    ) -> Solution:
        """Torque ``tau = A qdd + bias`` realising the stack (``bias`` keyword-only)."""
        t0 = time.perf_counter()
        if not isinstance(tasks, PreparedStack) and self.supports_torque:
            shadow = self._shadow_of(tasks)
            if shadow is not None:
                tasks = shadow
        if isinstance(tasks, PreparedStack) and tasks.velocity_limits:
            raise InputError("tasks[0]", TORQUE_REFUSAL, "a VelocityLimit")
        if isinstance(tasks, PreparedStack) and self.supports_torque:
            n = tasks.n
            A = as_matrix(inertia, "inertia", n, n)
            b = np.zeros(n) if bias is None else as_vector(bias, "bias", n)
            fast = self.prepared_torque(tasks, A, b)
            if fast is not None:
                fast.time_s = time.perf_counter() - t0
                _check_finite(fast, self.name)
                return fast
        levels = (
            tasks.levels("torque")
            if isinstance(tasks, PreparedStack)
            else compile_stack(tasks, "torque")
        )
        n = levels[0].J.shape[1]
        A = as_matrix(inertia, "inertia", n, n)
        b = np.zeros(n) if bias is None else as_vector(bias, "bias", n)
        if not self.supports_torque:
            raise SolverError(f"solver {self.name!r} has no torque-level variant")
        L = inertia_factor(A)
        with _linalg_failures(self.name, levels):
            sol = self.torque(levels, L, b)
        sol.time_s = time.perf_counter() - t0
        _check_finite(sol, self.name)
        return sol

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


#: Largest condition number (1-norm estimate) of an inertia matrix accepted as positive
#: definite. A matrix singular to working precision can pass a Cholesky factorisation on
#: round-off; the mass-normalised Jacobians ``J L^-T`` are then round-off too and the
#: solvers disagree by orders of magnitude. A robot's inertia has a condition number of
#: some 1e3 (the PA10 here: at most 1.4e3).
MAX_INERTIA_CONDITION = 1e12


def inertia_factor(A: FloatArray) -> FloatArray:
    """Lower Cholesky factor of a symmetric positive definite inertia matrix.

    The 1-norm condition number is estimated from the factor at every call (LAPACK
    ``dpocon``, a few microseconds at 7 x 7): the pivots' spread, which once decided
    whether to estimate it, is only a lower bound, and inertias of condition 1e13-1e18
    with equal pivots (``Q diag Q^T``) passed.
    """
    if not np.isfinite(A).all():
        raise InputError("inertia", "finite entries", "NaN or inf")
    # relative to the matrix's own size (an absolute floor let 1e-12 * (I + upper ones)
    # pass as symmetric while the same matrix times 1e12 was refused)
    asym = float(np.abs(A - A.T).max(initial=0.0))
    if asym > 1e-9 * float(np.abs(A).max(initial=0.0)):
        raise InputError(
            "inertia", "a symmetric matrix", f"an asymmetric one (max |A - A^T| = {asym:.3g})"
        )
    # LAPACK's dpotrf directly: scipy's cho_factor wrapper costs five times the
    # factorisation at these sizes
    c, info = dpotrf(A, lower=1, clean=1)
    if info != 0:
        raise InputError("inertia", "a positive definite matrix", "a non positive definite one")
    if c.size:
        rcond, _ = dpocon(c, float(np.abs(A).sum(axis=0).max()), uplo="L")
        if not rcond * MAX_INERTIA_CONDITION > 1.0:
            raise InputError(
                "inertia",
                f"a positive definite matrix (condition number below {MAX_INERTIA_CONDITION:g})",
                f"a numerically singular one (condition estimate {1.0 / max(rcond, 1e-300):.3g})",
            )
    return c


@contextmanager
def _linalg_failures(name: str, levels: list[CompiledLevel]) -> Iterator[None]:
    """Re-raise a LAPACK failure (NaN or inf reached a factorisation) as SolverError."""
    try:
        yield
    except np.linalg.LinAlgError as exc:
        raise SolverError(
            f"solver {name!r}: linear algebra failed ({exc}); a NaN or inf in a "
            "Jacobian or reference is the usual cause",
            problem=levels,
        ) from exc


def _split_velocity_limits(
    tasks: list[StackEntry] | PreparedStack,
) -> tuple[list[Any], list[tuple[bool, int]]] | None:
    """``tasks`` with the :class:`~contopt.stack.VelocityLimit` entries of a shared top
    level moved to a level of their own above it, and for each of the top level's
    inequality entries (in their order) whether it was moved and its rows; None when
    there is nothing to move.

    In the cascade a level's inequalities are soft against that level's own tasks (one
    slack per row, traded against the task's residual): a velocity limit beside a task
    on the top level was exceeded up to 29x (``[[VelocityLimit.joints(0.2), task],
    posture]``). Alone on the top level it is a hard constraint for every level below,
    and x = 0 meets it, which is what a velocity limit means.
    """
    groups = tasks.groups if isinstance(tasks, PreparedStack) else tasks
    if not isinstance(groups, list | tuple) or not groups:
        return None
    top = groups[0]
    if not isinstance(top, list | tuple) or len(top) < 2:
        return None
    limits = [t for t in top if isinstance(t, VelocityLimit)]
    if not limits or len(limits) == len(top):
        return None
    rest = [t for t in top if not isinstance(t, VelocityLimit)]
    moved = [(isinstance(t, VelocityLimit), t.J.shape[0]) for t in top if isinstance(t, Inequality)]
    return [limits, rest, *groups[1:]], moved


def _shift_levels(exc: SolverError) -> None:
    """Name the levels of a split stack's error as the caller's stack numbers them
    (the split's levels 0 and 1 are the caller's 0, its level k > 1 the caller's k - 1)."""
    if exc.args and isinstance(exc.args[0], str):
        msg = re.sub(r"\blevel (\d+)", lambda m: f"level {max(0, int(m[1]) - 1)}", exc.args[0])
        exc.args = (msg, *exc.args[1:])
    if isinstance(exc, InfeasibleProblem) and exc.level is not None:
        exc.level = max(0, exc.level - 1)


def _merge_top_levels(sol: Solution, moved: list[tuple[bool, int]]) -> None:
    """Give ``sol`` (of the split stack of :func:`_split_velocity_limits`) the shape of
    the caller's stack: levels 0 and 1 of its per-level info and activations become one
    (norms combined, iterations summed, level indices shifted; the activations of the
    caller's top level in its own order of inequality entries)."""
    info = sol.info
    count = len(sol.activations)
    norms = ("residuals", "task_residuals", "violations", "optimum")
    for key, value in list(info.items()):
        if isinstance(value, list) and len(value) == count and count >= 2:
            a, b = value[0], value[1]
            if key in norms:
                top: Any = float(np.hypot(a, b))
            elif key == "iterations":
                top = None if a is None and b is None else (a or 0) + (b or 0)
            elif key == "status":
                top = b if a in ("empty", "satisfied") else f"{a}; {b}"
            else:  # conditioning, accuracy: the level with tasks
                top = b if b is not None else a
            info[key] = [top, *value[2:]]
        elif key in ("relaxed_levels", "inaccurate_levels") and isinstance(value, list):
            info[key] = sorted({max(0, int(k) - 1) for k in value})
    acts = sol.activations
    if len(acts) >= 2:
        a0, a1 = acts[0], acts[1]
        if a0 is None or a1 is None:
            merged = a0 if a1 is None else a1
        elif a0.size + a1.size == sum(m for _, m in moved):
            i0 = i1 = 0
            parts = []
            for is_limit, m in moved:
                if is_limit:
                    parts.append(a0[i0 : i0 + m])
                    i0 += m
                else:
                    parts.append(a1[i1 : i1 + m])
                    i1 += m
            merged = np.concatenate(parts)
        else:  # rows not one per entry row: the limits' first
            merged = np.concatenate([a0, a1])
        sol.activations = [merged, *acts[2:]]


def _without_reference(level: CompiledLevel) -> CompiledLevel:
    """``level`` with its references (task form and QP form) set to 0."""
    return replace(level, ref=np.zeros_like(level.ref), b=np.zeros_like(level.b))


def _check_finite(sol: Solution, name: str) -> None:
    if not sol.is_finite():
        raise SolverError(
            f"solver {name!r} returned a non-finite command (NaN or inf in the inputs or "
            "the factorisations); it is not passed on",
            result=sol,
        )
